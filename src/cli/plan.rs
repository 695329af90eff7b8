//! `nlls plan KIND FILE`: which measurements to make next, from the fit of the data so far.
//!
//! The file is fitted as `nlls fit` fits it; the candidates (`--candidates FILE` in the file's
//! format without the measured columns, or `--sample N` drawn around the data) are ranked at the
//! estimate by [`nlls::solvers::design`], and the chosen ones are printed with the standard
//! errors predicted after each addition, in the units of the fit's `std_errors`.

use super::CliError;
use super::fit::{self, Kind, Outcome, parse_fit_args};
use super::output::std_errors_json;
use clap::Args;
use nalgebra::Isometry3;
use nlls::problems::camera::{CameraData, INTRINSIC_NAMES};
use nlls::problems::hand_eye_poses::{HandEyePoses, Setup};
use nlls::problems::module::{
    CandidateSet, Module, ModuleOptions, Planning as Candidates, PointRows, StdError, Unit,
};
use nlls::problems::modules::Visitor;
use nlls::problems::observability::describe;
use nlls::problems::plan::{self, Design};
use nlls::problems::{FitError, io::DataError};
use nlls::solvers::design::{self, Criterion, Plan};
use nlls::solvers::{Covariance, chi2_quantile};
use serde_json::{Value, json};
use std::path::PathBuf;

/// The options of `nlls plan`.
#[derive(Debug, Clone, Args)]
pub struct PlanArgs {
    /// The problem module: registration, hand-eye, plane, sphere, pivot, camera or
    /// hand-eye-poses (bal is not planned).
    #[arg(value_enum)]
    pub kind: Kind,
    /// The measurements so far (the format of `nlls fit`).
    pub file: PathBuf,
    /// Candidate measurements: the file's format without the measured columns (hand-eye,
    /// pivot, hand-eye-poses: the arm pose tx,ty,tz,qw,qx,qy,qz; camera: the board pose cTt
    /// as tx,ty,tz,qw,qx,qy,qz; registration: bx,by,bz; plane, sphere: x,y,z), optionally
    /// with a sigma column (not for camera and hand-eye-poses).
    #[arg(long, conflicts_with = "sample")]
    pub candidates: Option<PathBuf>,
    /// Draw N candidates from the range the data span, widened by --margin.
    #[arg(long)]
    pub sample: Option<usize>,
    /// --sample: how far beyond the data's range, as a fraction of it (orientations: up to
    /// margin × 90° of extra tilt).
    #[arg(long, default_value_t = 0.2, allow_hyphen_values = true)]
    pub margin: f64,
    /// --sample: the random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How many to choose [default: 5; with --until: the most to choose, default 100].
    #[arg(long)]
    pub add: Option<usize>,
    /// Relative A-optimal on these unknowns only (comma-separated: c_T_arm.t, c_T_arm.r, h_p,
    /// a_T_b.t, a_T_b.r, normal, offset, center, radius, arm_p; camera: fx, fy, cx, cy, k1 …;
    /// hand-eye-poses: KEY.t, KEY.r of its two poses) [default: every unknown the fit reports].
    #[arg(long)]
    pub target: Option<String>,
    /// What the chosen measurements minimize.
    #[arg(long, value_enum, default_value = "relative-a")]
    pub criterion: CriterionArg,
    /// Add until the largest standard error of an unknown is at most a value, e.g.
    /// c_T_arm.t=0.5mm or c_T_arm.r=0.05deg (lengths in m or mm, angles in deg, camera
    /// focal lengths and principal point in px: fx=0.5px).
    #[arg(long)]
    pub until: Option<String>,
    /// hand-eye: the known marker offset h_p (ver.1), as for `nlls fit`.
    #[arg(long, allow_hyphen_values = true)]
    pub marker: Option<String>,
    /// hand-eye-poses: which frames the unknowns connect.
    #[arg(long, value_enum)]
    pub setup: Option<super::args::SetupArg>,
    /// camera: the image size WxH in pixels (which corners a candidate view shows).
    #[arg(long, value_parser = super::args::parse_image_size)]
    pub image_size: Option<[u32; 2]>,
    /// camera: intrinsics held, as for `nlls fit camera`.
    #[arg(long)]
    pub fix: Option<String>,
    /// camera: hold fx/fy, as for `nlls fit camera`.
    #[arg(long)]
    pub fix_aspect_ratio: bool,
    /// The file's sigma column is the true noise (as for `nlls fit`).
    #[arg(long)]
    pub known_sigma: bool,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `--criterion`.
///
/// The default is relative A-optimal on every unknown the fit reports (for the camera: its
/// focal lengths and principal point): the sum over them of each variance after the
/// additions divided by its variance now. Unit-free, it weighs a translation, a rotation and
/// a small offset alike; and since it sums the ratios, a group whose variance stays where it
/// is keeps its full weight, where D-optimal's determinant, a product, lets halving one
/// group's variance pay for doubling another's. With 8 measured hand-eye poses and 500
/// candidates, D-optimal's 5 left the camera translation's MSE 1.09× that of 10 random
/// candidates; the relative A-optimal 5 are measured against the 10 random on the translation,
/// the rotation and h_p of every seed in BENCHMARKS.md (`scripts/plan_figures.py`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CriterionArg {
    /// The summed variances of the unknowns (of `--target`, or all), each relative to its
    /// variance now.
    RelativeA,
    /// The increase of `log det` of the information: every unknown at once (`--target` is
    /// refused with it).
    DOptimal,
}

/// `nlls plan`'s arguments alone, for [`parse_plan_args`].
#[derive(clap::Parser)]
#[command(name = "nlls plan")]
struct PlanCommand {
    #[command(flatten)]
    args: PlanArgs,
}

/// Parses `nlls plan`'s arguments (without the program and subcommand names) as the command
/// line does: for callers that are not the binary, such as the Python package.
pub fn parse_plan_args<I, S>(words: I) -> Result<PlanArgs, CliError>
where
    I: IntoIterator<Item = S>,
    S: Into<std::ffi::OsString> + Clone,
{
    super::parse_words::<PlanCommand, _, _>("nlls plan", words).map(|c| c.args)
}

/// A named group of the fit's unknowns: its tangent coordinates and its unit.
struct Group {
    name: String,
    coordinates: Vec<usize>,
    unit: Unit,
}

/// A finished plan, ready to print.
pub struct PlanOutcome {
    problem: &'static str,
    rows: usize,
    criterion: String,
    candidates: usize,
    /// The sampled candidates (`--sample`), printed in the file's columns.
    sampled: Option<Sampled>,
    plan: Plan,
    current: Option<Predicted>,
    after: Vec<Option<Predicted>>,
    sigma: f64,
    /// The 90 % interval of the noise σ and the degrees of freedom σ̂ comes from.
    sigma_interval: Option<(f64, f64, usize)>,
    sigma_units: &'static str,
    noise: Option<(f64, f64)>,
    /// hand-eye-poses: the 90 % intervals of σ_t (m) and σ_r (rad) and their degrees of
    /// freedom, where the fit estimated them.
    noise_interval: Option<[((f64, f64), usize); 2]>,
    undetermined: Vec<String>,
    fix: Option<&'static str>,
    why_undetermined: Option<String>,
    until: Option<(String, f64, Unit, bool)>,
}

enum Sampled {
    Poses(Vec<Isometry3<f64>>),
    Points(PointRows, &'static [&'static str]),
}

/// The groups of a module of rows.
fn groups_of(groups: Vec<nlls::problems::module::Group>) -> Vec<Group> {
    groups
        .into_iter()
        .map(|g| Group {
            name: g.name,
            coordinates: g.coordinates.collect(),
            unit: g.unit,
        })
        .collect()
}

/// Predicted standard errors in the fit's units: a pose, plane, sphere or pivot fit's, or a
/// camera's intrinsics (`fx` … `k3`, 0 for held ones, as `nlls fit camera`).
#[derive(Debug, Clone, PartialEq)]
pub enum Predicted {
    /// As `nlls fit`'s `std_errors`, with each one's unit.
    Fit(Vec<StdError>, Vec<Unit>),
    /// As `nlls fit camera`'s `std_errors.camera`.
    Camera([f64; 9]),
    /// As `nlls fit hand-eye-poses`' `std_errors`: per key, translation (m) then rotation
    /// (rad).
    Poses([&'static str; 2], [f64; 12]),
}

impl Predicted {
    /// The standard errors of group `name`, in its unit.
    fn group(&self, name: &str) -> Vec<f64> {
        let suffix = name.rsplit('.').next().unwrap_or(name);
        match self {
            Predicted::Poses(keys, se) => {
                let k = usize::from(name.starts_with(keys[1]));
                let v = &se[6 * k..6 * k + 6];
                match suffix {
                    "t" => v[..3].to_vec(),
                    _ => v[3..].iter().map(|r| r.to_degrees()).collect(),
                }
            }
            Predicted::Camera(se) => INTRINSIC_NAMES
                .iter()
                .position(|n| *n == name)
                .map(|i| vec![se[i]])
                .unwrap_or_default(),
            Predicted::Fit(se, _) => se
                .iter()
                .find(|s| s.group == name)
                .map(|s| s.values.clone())
                .unwrap_or_default(),
        }
    }

    fn json(p: &Option<Predicted>) -> Value {
        match p {
            None => Value::Null,
            Some(Predicted::Fit(s, _)) => std_errors_json(Some(s)),
            Some(Predicted::Poses(keys, se)) => {
                let one = |v: &[f64]| {
                    json!({
                        "t": [v[0], v[1], v[2]],
                        "rot_deg": [v[3].to_degrees(), v[4].to_degrees(), v[5].to_degrees()],
                    })
                };
                json!({ keys[0]: one(&se[..6]), keys[1]: one(&se[6..]) })
            }
            Some(Predicted::Camera(se)) => {
                let mut v = json!({});
                for (name, s) in INTRINSIC_NAMES.iter().zip(se) {
                    v[*name] = json!(s);
                }
                json!({ "camera": v })
            }
        }
    }
}

fn find_group<'a>(groups: &'a [Group], name: &str) -> Result<&'a Group, CliError> {
    groups.iter().find(|g| g.name == name).ok_or_else(|| {
        CliError::BadInput(format!(
            "no unknown named {name:?}: this fit has {}",
            groups
                .iter()
                .map(|g| g.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })
}

/// `NAME=VALUE[mm|m|deg]` → (name, value in the group's unit: m or deg).
fn parse_until(s: &str, groups: &[Group]) -> Result<(String, f64, Unit), CliError> {
    let bad = || {
        CliError::BadInput(format!(
            "--until expects NAME=VALUE with a unit, e.g. c_T_arm.t=0.5mm or c_T_arm.r=0.05deg; got {s:?}"
        ))
    };
    let (name, value) = s.split_once('=').ok_or_else(bad)?;
    let group = find_group(groups, name.trim())?;
    let value = value.trim();
    let (number, unit, factor) = if let Some(v) = value.strip_suffix("mm") {
        (v, Unit::Metre, 1e-3)
    } else if let Some(v) = value.strip_suffix("deg") {
        (v, Unit::Degree, 1.0)
    } else if let Some(v) = value.strip_suffix("px") {
        (v, Unit::Pixel, 1.0)
    } else if let Some(v) = value.strip_suffix('m') {
        (v, Unit::Metre, 1.0)
    } else if group.unit == Unit::Unitless {
        (value, Unit::Unitless, 1.0)
    } else {
        return Err(bad());
    };
    let x: f64 = number.trim().parse().map_err(|_| bad())?;
    if !(x.is_finite() && x > 0.0) {
        return Err(CliError::BadInput(format!(
            "--until: the value must be positive, got {value:?}"
        )));
    }
    if unit != group.unit {
        return Err(CliError::BadInput(format!(
            "--until: {} is {}, not {}",
            group.name,
            unit_word(group.unit),
            unit_word(unit)
        )));
    }
    Ok((group.name.clone(), x * factor, unit))
}

fn unit_word(u: Unit) -> &'static str {
    match u {
        Unit::Metre => "a length (m or mm)",
        Unit::Degree => "an angle (deg)",
        Unit::Pixel => "in pixels (px)",
        Unit::Unitless => "a pure number (no unit)",
    }
}

/// The fit's words for `nlls fit`, from the plan's options.
fn fit_args(args: &PlanArgs) -> Result<fit::FitArgs, CliError> {
    if !args.kind.is_rows() {
        return Err(CliError::BadInput(
            "nlls plan covers the modules of rows, camera and hand-eye-poses; bal, rig, \
             hand-eye-corners and pose-graph are not planned"
                .into(),
        ));
    }
    let kind = clap::ValueEnum::to_possible_value(&args.kind)
        .expect("every kind has a name")
        .get_name()
        .to_string();
    if args.image_size.is_some() || args.fix.is_some() || args.fix_aspect_ratio {
        return Err(CliError::BadInput(
            "--image-size, --fix and --fix-aspect-ratio apply to camera only".into(),
        ));
    }
    let mut words = vec![kind, args.file.display().to_string(), "--quiet".into()];
    if let Some(m) = &args.marker {
        words.extend(["--marker".into(), m.clone()]);
    }
    if args.known_sigma {
        words.push("--known-sigma".into());
    }
    parse_fit_args(words)
}

/// With --until and no --add, at most this many additions: each costs a pass over every
/// candidate, and a target that 100 more measurements do not reach is better answered by
/// another kind of measurement than by more of these.
const UNTIL_DEFAULT_MAX: usize = 100;

/// What the plan needs from a fit: the design at its estimate and how to print it.
struct Prepared {
    problem: &'static str,
    rows: usize,
    design: Design,
    groups: Vec<Group>,
    /// The groups the default criterion weighs (relative A-optimal on them) where not every
    /// group: for the camera, the focal lengths and principal point.
    default_target: Option<Vec<&'static str>>,
    /// Names of the design's tangent coordinates (for undetermined directions).
    names: Vec<&'static str>,
    sigma2: f64,
    sigma_dof: Option<usize>,
    sigma_units: &'static str,
    /// hand-eye-poses: the fit's noise (σ_t m, σ_r rad) the design is whitened by.
    noise: Option<(f64, f64)>,
    /// hand-eye-poses: the degrees of freedom of σ_t and σ_r where the fit estimated them.
    noise_dof: Option<(usize, usize)>,
    fix: &'static str,
    why_undetermined: Option<String>,
    sampled: Option<Sampled>,
    /// `Λ⁻¹` → the standard errors in the fit's units.
    std_errors: ToStdErrors,
}

/// The 90 % interval of a noise σ estimated as `s` from `k` degrees of freedom
/// (`s²·k/σ² ~ χ²(k)`), which every prediction scales with.
fn interval_90(s: f64, k: usize) -> (f64, f64) {
    (
        s * (k as f64 / chi2_quantile(k, 0.05)).sqrt(),
        s * (k as f64 / chi2_quantile(k, 0.95)).sqrt(),
    )
}

/// `Λ⁻¹` → the predicted standard errors.
type ToStdErrors = Box<dyn Fn(&[f64]) -> Predicted>;

/// Runs `nlls plan`.
pub fn run(args: &PlanArgs) -> Result<PlanOutcome, CliError> {
    if args.candidates.is_none() && args.sample.is_none() {
        return Err(CliError::BadInput(
            "nlls plan needs --candidates FILE or --sample N".into(),
        ));
    }
    if args.add == Some(0) {
        return Err(CliError::BadInput("--add must be at least 1".into()));
    }
    let prepared = match args.kind {
        Kind::Camera => prepare_camera(args)?,
        Kind::HandEyePoses => prepare_poses(args)?,
        _ => prepare_fit(args)?,
    };
    finish(args, prepared)
}

fn prepare_fit(args: &PlanArgs) -> Result<Prepared, CliError> {
    struct PrepareRows<'a>(&'a PlanArgs, fit::FitArgs);
    impl Visitor for PrepareRows<'_> {
        type Output = Result<Prepared, CliError>;
        fn visit<M: Module>(self) -> Self::Output {
            prepare_rows::<M>(self.0, &self.1)
        }
    }
    fit::visit_rows(args.kind, PrepareRows(args, fit_args(args)?))
}

fn prepare_rows<M: Module>(args: &PlanArgs, fit_args: &fit::FitArgs) -> Result<Prepared, CliError> {
    let (data, _) = fit::load::<M>(fit_args)?;
    let (outcome, why_undetermined) = match fit::fit_typed(fit_args, &data, None, 0.0, true) {
        Ok(o) => (Some(o), None),
        Err(CliError::Failed(m)) => (None, Some(m)),
        Err(e) => return Err(e),
    };
    let options = fit::module_options(fit_args);
    let planning = start(
        &data,
        outcome.as_ref(),
        args,
        &options,
        why_undetermined.as_deref(),
    )?;
    let (candidates, sampled) = candidate_set(&data, args, &planning.estimate)?;
    let design = planning.design(&data, &candidates, &options)?;
    let n = design.candidates.tangent_size();
    let (estimate, sigma2) = (planning.estimate, planning.sigma2);
    let groups = groups_of(M::groups(&options));
    let units = move |se: &[StdError]| {
        se.iter()
            .map(|s| {
                groups
                    .iter()
                    .find(|g| g.name == s.group)
                    .map_or(Unit::Unitless, |g| g.unit)
            })
            .collect()
    };
    Ok(Prepared {
        problem: planning.problem,
        rows: planning.rows,
        default_target: None,
        groups: groups_of(M::groups(&options)),
        names: planning.names.to_vec(),
        design,
        sigma2,
        sigma_dof: planning.sigma_dof,
        sigma_units: planning.sigma_units,
        noise: None,
        noise_dof: None,
        fix: planning.fix,
        why_undetermined,
        sampled,
        std_errors: Box::new(move |inv: &[f64]| {
            let covariance = Covariance {
                matrix: inv.iter().map(|v| v * sigma2).collect(),
                size: n,
                sigma2,
                dof: 0,
            };
            let se = M::std_errors(&estimate, &covariance, &options);
            let u = units(&se);
            Predicted::Fit(se, u)
        }),
    })
}

fn prepare_camera(args: &PlanArgs) -> Result<Prepared, CliError> {
    let mut words = vec![
        "camera".to_string(),
        args.file.display().to_string(),
        "--quiet".into(),
    ];
    if let Some([w, h]) = args.image_size {
        words.extend(["--image-size".into(), format!("{w}x{h}")]);
    }
    if let Some(f) = &args.fix {
        words.extend(["--fix".into(), f.clone()]);
    }
    if args.fix_aspect_ratio {
        words.push("--fix-aspect-ratio".into());
    }
    if args.marker.is_some() || args.known_sigma {
        return Err(CliError::BadInput(
            "--marker and --known-sigma do not apply to camera".into(),
        ));
    }
    let fit_args = parse_fit_args(words)?;
    let image_size = args.image_size.ok_or_else(|| {
        CliError::BadInput(
            "camera planning needs --image-size WxH: which corners a candidate view shows".into(),
        )
    })?;
    // Views the calibration refuses (one view, parallel or fronto-parallel views): plan from
    // the degenerate start, whose information names what they leave free.
    let fitted = super::camera::run(&fit_args).and_then(|o| {
        let r = &o.fit.solution.report;
        if r.is_usable() {
            Ok(o)
        } else {
            Err(CliError::Failed(format!(
                "the calibration does not converge ({}): the views do not determine the \
                 intrinsics",
                r.termination
            )))
        }
    });
    let (data, fit, settings, why_undetermined) = match fitted {
        Ok(o) => (o.data, o.fit, o.settings, None),
        Err(CliError::Failed(why)) => {
            let data =
                CameraData::from_csv(&args.file).map_err(|e| CliError::BadInput(e.to_string()))?;
            let (_, settings) = super::camera::setup(&fit_args, None)?;
            let fit = data
                .degenerate_start(&settings)
                .map_err(|e| CliError::Failed(format!("{why}; {e}")))?;
            (data, fit, settings, Some(why))
        }
        Err(e) => return Err(e),
    };
    let (poses, sampled) = unweighted_pose_candidates(
        args,
        &fit.poses,
        "camera candidates are board poses cTt (tx,ty,tz,qw,qx,qy,qz)",
    )?;
    if fit.camera.model != nlls::problems::camera::CameraModel::OpenCv {
        return Err(CliError::BadInput(format!(
            "nlls plan camera plans the opencv model, not {}",
            fit.camera.model
        )));
    }
    let d = plan::camera(&data, &fit, &settings, &poses, image_size)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let free = d.free.clone();
    let names: Vec<&'static str> = free.iter().map(|&i| INTRINSIC_NAMES[i]).collect();
    let groups = names
        .iter()
        .enumerate()
        .map(|(c, name)| Group {
            name: name.to_string(),
            coordinates: vec![c],
            unit: if c < 4 && free[c] < 4 {
                Unit::Pixel
            } else {
                Unit::Unitless
            },
        })
        .collect();
    let (sigma2, dof, aspect) = (
        d.sigma2,
        d.dof,
        settings
            .fix_aspect_ratio
            .then(|| fit.camera.params[0] / fit.camera.params[1]),
    );
    let t = free.len();
    // The projection's focal lengths and principal point: weighing the distortion terms
    // alike, each relative to its variance now, buys views that chase k3 at the focal
    // length's expense (compare `--target fx,fy,cx,cy,k1,k2,p1,p2,k3` with the default).
    let default_target: Vec<&'static str> = names
        .iter()
        .copied()
        .filter(|n| ["fx", "fy", "cx", "cy"].contains(n))
        .collect();
    Ok(Prepared {
        problem: "camera",
        rows: data.len(),
        design: d.design,
        default_target: (!default_target.is_empty()).then_some(default_target),
        groups,
        names,
        sigma2,
        sigma_dof: Some(dof),
        sigma_units: "px",
        noise: None,
        noise_dof: None,
        fix: "views that tilt the target more and fill the image's corners",
        why_undetermined,
        sampled,
        std_errors: Box::new(move |inv: &[f64]| {
            let mut se = [0.0; 9];
            for (c, &i) in free.iter().enumerate() {
                se[i] = (sigma2 * inv[c * t + c]).max(0.0).sqrt();
            }
            if let Some(a) = aspect {
                se[0] = a * se[1];
            }
            Predicted::Camera(se)
        }),
    })
}

/// Candidate poses from `--candidates` (without a sigma column: `what` says what they are)
/// or `--sample` around `around`.
fn unweighted_pose_candidates(
    args: &PlanArgs,
    around: &[Isometry3<f64>],
    what: &str,
) -> Result<(Vec<Isometry3<f64>>, Option<Sampled>), CliError> {
    match (&args.candidates, args.sample) {
        (Some(path), _) => {
            let (p, sigmas) =
                plan::read_pose_candidates(path).map_err(|e| CliError::BadInput(e.to_string()))?;
            if sigmas.is_some() {
                return Err(CliError::BadInput(format!(
                    "{}: {what}, without sigma",
                    path.display()
                )));
            }
            Ok((p, None))
        }
        (None, Some(0)) => Err(CliError::BadInput("--sample must be at least 1".into())),
        (None, Some(n)) => {
            let p = plan::sample_poses(around, n, args.margin, args.seed)
                .map_err(|e| CliError::BadInput(e.to_string()))?;
            Ok((p.clone(), Some(Sampled::Poses(p))))
        }
        (None, None) => unreachable!("checked in run"),
    }
}

fn prepare_poses(args: &PlanArgs) -> Result<Prepared, CliError> {
    let Some(setup) = args.setup else {
        return Err(CliError::BadInput(
            "hand-eye-poses needs --setup eye-to-hand|eye-in-hand".into(),
        ));
    };
    if args.marker.is_some() || args.known_sigma || args.image_size.is_some() || args.fix.is_some()
    {
        return Err(CliError::BadInput(
            "--marker, --known-sigma, --image-size and --fix do not apply to hand-eye-poses".into(),
        ));
    }
    let name = clap::ValueEnum::to_possible_value(&setup)
        .expect("every setup has a name")
        .get_name()
        .to_string();
    let words = vec![
        "hand-eye-poses".to_string(),
        args.file.display().to_string(),
        "--quiet".into(),
        "--setup".into(),
        name,
    ];
    let fit_args = parse_fit_args(words)?;
    let setup = super::hand_eye_poses::setup(&fit_args, None)?;
    let data =
        HandEyePoses::from_csv(&args.file, setup).map_err(|e| CliError::BadInput(e.to_string()))?;
    let (poses, sampled) = unweighted_pose_candidates(
        args,
        &data.poses().0,
        "hand-eye-poses candidates are arm poses (tx,ty,tz,qw,qx,qy,qz) measured with the fit's noise",
    )?;
    // Poses the fit refuses (one hand orientation, one rotation axis): plan from the
    // degenerate start, whose information names what they leave free.
    let (design, noise, noise_dof, why_undetermined) =
        match super::hand_eye_poses::fit(&fit_args, &data, None, 0.0) {
            Ok(outcome) => (
                plan::hand_eye_poses(&data, &outcome.fit, &poses),
                outcome.fit.noise,
                outcome.fit.noise_dof,
                None,
            ),
            Err(CliError::Failed(why)) => {
                let s = data
                    .degenerate_start()
                    .map_err(|e| CliError::Failed(format!("{why}; {e}")))?;
                (
                    plan::hand_eye_poses_at(&data, &s.estimate, s.noise, &[], &poses),
                    s.noise,
                    Some(s.noise_dof),
                    Some(why),
                )
            }
            Err(e) => return Err(e),
        };
    let design = design.map_err(|e| CliError::Failed(e.to_string()))?;
    let keys = setup.keys();
    let group = |k: usize, part: &str, unit| Group {
        name: format!("{}.{part}", keys[k]),
        coordinates: (6 * k + if part == "t" { 0 } else { 3 }..)
            .take(3)
            .collect(),
        unit,
    };
    let groups = vec![
        group(0, "t", Unit::Metre),
        group(0, "r", Unit::Degree),
        group(1, "t", Unit::Metre),
        group(1, "r", Unit::Degree),
    ];
    Ok(Prepared {
        problem: "hand-eye-poses",
        rows: data.len(),
        design,
        default_target: None,
        groups,
        names: match setup {
            Setup::EyeToHand => POSES_NAMES[0].to_vec(),
            Setup::EyeInHand => POSES_NAMES[1].to_vec(),
        },
        // Whitened by the fit's noise: Λ⁻¹ is the covariance.
        sigma2: 1.0,
        sigma_dof: None,
        sigma_units: "sigma",
        noise: Some(noise),
        noise_dof: noise_dof.map(|(t, r)| (t.round() as usize, r.round() as usize)),
        fix: "a pose with the hand rotated about an axis it has not yet rotated about",
        why_undetermined,
        sampled,
        std_errors: Box::new(move |inv: &[f64]| {
            Predicted::Poses(keys, std::array::from_fn(|i| inv[i * 13].max(0.0).sqrt()))
        }),
    })
}

/// The output coordinates of each setup's two poses, for undetermined directions.
const POSES_NAMES: [[&str; 12]; 2] = [
    [
        "c_T_arm t x",
        "c_T_arm t y",
        "c_T_arm t z",
        "c_T_arm rotation x",
        "c_T_arm rotation y",
        "c_T_arm rotation z",
        "h_T_t t x",
        "h_T_t t y",
        "h_T_t t z",
        "h_T_t rotation x",
        "h_T_t rotation y",
        "h_T_t rotation z",
    ],
    [
        "h_T_c t x",
        "h_T_c t y",
        "h_T_c t z",
        "h_T_c rotation x",
        "h_T_c rotation y",
        "h_T_c rotation z",
        "arm_T_t t x",
        "arm_T_t t y",
        "arm_T_t t z",
        "arm_T_t rotation x",
        "arm_T_t rotation y",
        "arm_T_t rotation z",
    ],
];

fn finish(args: &PlanArgs, prepared: Prepared) -> Result<PlanOutcome, CliError> {
    let Prepared {
        problem,
        rows,
        design: d,
        groups,
        default_target,
        names,
        sigma2,
        sigma_dof,
        sigma_units,
        noise,
        noise_dof,
        fix,
        why_undetermined,
        sampled,
        std_errors: se,
    } = prepared;
    let (criterion, criterion_name) = match (args.criterion, &args.target) {
        (CriterionArg::DOptimal, None) => (Criterion::DOptimal, "D-optimal".to_string()),
        (CriterionArg::DOptimal, Some(_)) => {
            return Err(CliError::BadInput(
                "--target names the unknowns of --criterion relative-a; D-optimal weighs them all"
                    .into(),
            ));
        }
        (CriterionArg::RelativeA, target) => {
            let names: Vec<&str> = match target {
                Some(t) => t.split(',').map(str::trim).collect(),
                None => match &default_target {
                    Some(t) => t.clone(),
                    None => groups.iter().map(|g| g.name.as_str()).collect(),
                },
            };
            let mut coordinates = Vec::new();
            for name in &names {
                coordinates.extend(find_group(&groups, name)?.coordinates.iter());
            }
            // Relative, so that the named unknowns count alike whatever their units and sizes
            // (a translation and a rotation; a camera offset of a metre and a tool offset of
            // centimetres) and each standard error shrinks in proportion.
            (
                Criterion::RelativeAOptimal(coordinates),
                format!("relative A-optimal on {}", names.join(",")),
            )
        }
    };
    let until = args
        .until
        .as_deref()
        .map(|u| parse_until(u, &groups))
        .transpose()?;
    let max_add = match (&until, args.add) {
        (_, Some(k)) => k,
        (Some(_), None) => UNTIL_DEFAULT_MAX.min(d.candidates.len()),
        (None, None) => 5.min(d.candidates.len()),
    };
    if max_add > d.candidates.len() {
        return Err(CliError::BadInput(format!(
            "--add {max_add} asks for more than the {} candidates",
            d.candidates.len()
        )));
    }
    let reached = |inv: &[f64]| match &until {
        Some((name, value, _)) => se(inv).group(name).iter().all(|s| s <= value),
        None => false,
    };
    // A fixed number of additions is improved by exchanges; `--until` keeps the greedy order,
    // whose every prefix is a good plan, and stops at the first that reaches the target.
    let p = match until {
        None => design::plan(&d.information, &d.candidates, &criterion, max_add),
        Some(_) => design::plan_until(&d.information, &d.candidates, &criterion, max_add, reached),
    }
    .map_err(|e| CliError::Failed(e.to_string()))?;
    let undetermined: Vec<String> = p.undetermined.iter().map(|v| describe(v, &names)).collect();
    let until_reached = until.clone().map(|(name, value, unit)| {
        let ok = p
            .after
            .last()
            .and_then(|a| a.as_deref())
            .or(p.current.as_deref())
            .is_some_and(reached);
        (name, value, unit, ok)
    });
    Ok(PlanOutcome {
        problem,
        rows,
        criterion: criterion_name,
        candidates: d.candidates.len(),
        sampled,
        after: p.after.iter().map(|a| a.as_deref().map(&se)).collect(),
        current: p.current.as_deref().map(&se),
        sigma: sigma2.sqrt(),
        sigma_interval: sigma_dof.filter(|&k| k > 0).map(|k| {
            let (lo, hi) = interval_90(sigma2.sqrt(), k);
            (lo, hi, k)
        }),
        sigma_units,
        noise_interval: noise
            .zip(noise_dof)
            .map(|((t, r), (kt, kr))| [(interval_90(t, kt), kt), (interval_90(r, kr), kr)]),
        noise,
        fix: (!undetermined.is_empty() || why_undetermined.is_some()).then_some(fix),
        undetermined,
        why_undetermined,
        until: until_reached,
        plan: p,
    })
}

/// Where the plan linearizes: the fit's estimate, or (data the fit refuses as degenerate) the
/// module's degenerate start.
struct Planning<E> {
    problem: &'static str,
    rows: usize,
    estimate: E,
    /// σ̂² the prediction scales `Λ⁻¹` by (1 with --known-sigma).
    sigma2: f64,
    /// The degrees of freedom σ̂² comes from (`None` with --known-sigma).
    sigma_dof: Option<usize>,
    sigma_units: &'static str,
    /// The data's σ per row when they carry one, for candidates without their own.
    median_sigma: Option<f64>,
    names: &'static [&'static str],
    /// Which measurement fixes an undetermined direction.
    fix: &'static str,
}

fn start<M: Module>(
    data: &M,
    fitted: Option<&(Outcome, M::Estimate)>,
    args: &PlanArgs,
    options: &ModuleOptions,
    why: Option<&str>,
) -> Result<Planning<M::Estimate>, CliError> {
    let weighted = data.row_inverse_sigmas().is_some();
    let median_sigma = data.row_inverse_sigmas().map(|s| {
        let mut v: Vec<f64> = s.iter().map(|w| 1.0 / w).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    let sigma_units = if weighted { "sigma" } else { "m" };
    let (names, fix) = (M::direction_names(options), M::fix_advice(options));
    if let Some((o, estimate)) = fitted {
        let (sigma2, dof) = match &o.solution.covariance {
            Some(c) => (c.sigma2, c.dof),
            None => {
                return Err(CliError::Failed(
                    "the fit has no covariance (as many residuals as unknowns): measure more \
                     before planning"
                        .into(),
                ));
            }
        };
        return Ok(Planning {
            problem: o.problem,
            rows: o.n,
            estimate: *estimate,
            sigma2,
            sigma_dof: (!args.known_sigma).then_some(dof),
            sigma_units,
            median_sigma,
            names,
            fix,
        });
    }
    // The fit refused the data: plan from a start that the damped solve leaves the undetermined
    // directions at, with σ̂ from its residuals.
    let why = why.unwrap_or("the data do not determine the unknowns");
    let problem = M::problem_name(options);
    let start = match data.degenerate_start(options) {
        Some(s) => s.map_err(|e| map(e, why))?,
        None => {
            return Err(CliError::Failed(format!(
                "{why} (planning from data the fit refuses is not built for {problem})"
            )));
        }
    };
    let (sigma2, dof) = if args.known_sigma {
        (1.0, None)
    } else {
        (start.sigma2, Some(start.dof))
    };
    Ok(Planning {
        problem,
        rows: data.rows(),
        estimate: start.estimate,
        sigma2,
        sigma_dof: dof,
        sigma_units,
        median_sigma,
        names,
        fix,
    })
}

fn map(e: FitError, why: &str) -> CliError {
    CliError::Failed(format!("{why}; no estimate to plan from either: {e}"))
}

/// Candidates with their own σ, when the file gives them.
type WithSigmas = (CandidateSet, Option<Vec<f64>>);

/// The candidates (read from `--candidates`, with their σ, or drawn by `--sample`) and, when
/// sampled, what to print them as.
fn candidate_set<M: Module>(
    data: &M,
    args: &PlanArgs,
    estimate: &M::Estimate,
) -> Result<(WithSigmas, Option<Sampled>), CliError> {
    let bad = |e: DataError| CliError::BadInput(e.to_string());
    let point_columns = match M::PLANNING {
        Candidates::Points(columns) => columns,
        Candidates::Poses => &[],
        Candidates::None => {
            return Err(CliError::BadInput(format!("{} is not planned", M::NAME)));
        }
    };
    let poses = M::PLANNING == Candidates::Poses;
    Ok(match (&args.candidates, args.sample) {
        (Some(path), _) if poses => {
            let (p, s) = plan::read_pose_candidates(path).map_err(bad)?;
            ((CandidateSet::Poses(p), s), None)
        }
        (Some(path), _) => {
            let (p, s) = plan::read_point_candidates(path, point_columns).map_err(bad)?;
            ((CandidateSet::Points(p), s), None)
        }
        (None, Some(n)) => {
            if n == 0 {
                return Err(CliError::BadInput("--sample must be at least 1".into()));
            }
            let c = data
                .sample(estimate, n, args.margin, args.seed)
                .map_err(|e| CliError::BadInput(e.to_string()))?;
            let sampled = match &c {
                CandidateSet::Poses(p) => Sampled::Poses(p.clone()),
                CandidateSet::Points(p) => Sampled::Points(p.clone(), point_columns),
            };
            ((c, None), Some(sampled))
        }
        (None, None) => unreachable!("checked in run"),
    })
}

impl<E: Copy> Planning<E> {
    /// The candidates' σ in the units the design weighs rows in: the data's rows carry σ_i
    /// (weighted) and σ̂ multiplies them, or they are in metres and σ̂ is the noise, so a
    /// candidate's own σ_c weighs σ̂/σ_c relative to a data row.
    fn candidate_sigmas(&self, own: Option<Vec<f64>>, count: usize) -> Option<Vec<f64>> {
        match (own, self.median_sigma) {
            (Some(s), Some(_)) => Some(s),
            (Some(s), None) => {
                let sigma = self.sigma2.sqrt();
                Some(s.iter().map(|v| v / sigma).collect())
            }
            (None, Some(m)) => Some(vec![m; count]),
            (None, None) => None,
        }
    }

    fn design<M: Module<Estimate = E>>(
        &self,
        data: &M,
        (set, sigmas): &WithSigmas,
        options: &ModuleOptions,
    ) -> Result<Design, CliError> {
        let count = match set {
            CandidateSet::Poses(p) => p.len(),
            CandidateSet::Points(p) => p.len(),
        };
        data.design(
            &self.estimate,
            set,
            self.candidate_sigmas(sigmas.clone(), count),
            options,
        )
        .map_err(|e| match e {
            FitError::Data(d) => CliError::BadInput(d.to_string()),
            other => CliError::Failed(other.to_string()),
        })
    }
}

fn pose_row(p: &Isometry3<f64>) -> Value {
    let mut q = *p.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    let t = p.translation.vector;
    json!({"tx": t.x, "ty": t.y, "tz": t.z, "qw": q.w, "qx": q.i, "qy": q.j, "qz": q.k})
}

impl PlanOutcome {
    fn chosen_json(&self) -> Value {
        match &self.sampled {
            None => json!(self.plan.chosen),
            Some(Sampled::Poses(p)) => {
                Value::Array(self.plan.chosen.iter().map(|&c| pose_row(&p[c])).collect())
            }
            Some(Sampled::Points(p, cols)) => Value::Array(
                self.plan
                    .chosen
                    .iter()
                    .map(|&c| {
                        let q = p.row(c);
                        Value::Object(
                            cols.iter()
                                .zip(q)
                                .map(|(k, v)| (k.to_string(), json!(v)))
                                .collect(),
                        )
                    })
                    .collect(),
            ),
        }
    }

    /// The `--json` object.
    pub fn json(&self) -> Value {
        super::result::tagged(
            json!({
                "problem": self.problem,
                "rows": self.rows,
                "candidates": self.candidates,
                "criterion": self.criterion,
                "sigma": self.sigma,
                "sigma_units": self.sigma_units,
                "sigma_interval_90": self.sigma_interval.map(|(lo, hi, _)| [lo, hi]),
                "sigma_dof": self.sigma_interval.map(|(_, _, k)| k),
                "noise": self.noise.map(|(t, r)| json!({"t_m": t, "rot_deg": r.to_degrees()})),
                "noise_interval_90": self.noise_interval.map(|[((tl, th), kt), ((rl, rh), kr)]| json!({
                    "t_m": [tl, th],
                    "rot_deg": [rl.to_degrees(), rh.to_degrees()],
                    "dof": [kt, kr],
                })),
                "chosen": self.chosen_json(),
                "current_std_errors": Predicted::json(&self.current),
                "predicted_std_errors": self.after.iter().map(Predicted::json).collect::<Vec<_>>(),
                "undetermined": self.undetermined,
                "undetermined_because": self.why_undetermined,
                "fix": self.fix,
                "determined_after": self.plan.determined_after,
                "until": self.until.as_ref().map(|(name, value, unit, reached)| json!({
                    "target": name,
                    "value": value,
                    "unit": match unit {
                        Unit::Metre => "m",
                        Unit::Degree => "deg",
                        Unit::Pixel => "px",
                        Unit::Unitless => "",
                    },
                    "reached": reached,
                    "additions": self.plan.chosen.len(),
                })),
            }),
            "plan",
        )
    }

    /// The human summary.
    pub fn human(&self) -> String {
        let unit = |v: f64| match self.sigma_units {
            "m" => format!("{:.4} mm", v * 1e3),
            "px" => format!("{v:.4} px"),
            _ => format!("{v:.4} × the rows' sigma"),
        };
        let noise = match self.noise {
            Some((t, r)) => format!(
                "the fit's noise σ_t = {:.4} mm, σ_r = {:.4} deg",
                t * 1e3,
                r.to_degrees()
            ),
            None => format!("noise σ̂ = {}", unit(self.sigma)),
        };
        let mut out = format!(
            "{}: {} rows, {} candidates, {}; {noise}\n",
            self.problem, self.rows, self.candidates, self.criterion,
        );
        if let Some([((tl, th), kt), ((rl, rh), kr)]) = self.noise_interval {
            out.push_str(&format!(
                "  (90 % intervals: σ_t {:.4} to {:.4} mm from {kt} degrees of freedom, σ_r {:.4} \
                 to {:.4} deg from {kr}: the predicted standard errors below scale with them)\n",
                tl * 1e3,
                th * 1e3,
                rl.to_degrees(),
                rh.to_degrees()
            ));
        }
        if let Some((lo, hi, k)) = self.sigma_interval {
            out.push_str(&format!(
                "  (90 % interval {} to {}, from {k} degrees of freedom: every predicted standard \
                 error below scales with σ)\n",
                unit(lo),
                unit(hi)
            ));
        }
        if !self.undetermined.is_empty() {
            out.push_str(&format!(
                "\nthe data so far do not determine: {}\n",
                self.undetermined.join("; ")
            ));
            if let Some(w) = &self.why_undetermined {
                out.push_str(&format!("  ({w})\n"));
            }
            if let Some(f) = self.fix {
                out.push_str(&format!("  measure {f}\n"));
            }
            match self.plan.determined_after {
                Some(k) => out.push_str(&format!("  the first {k} chosen below fix it\n")),
                None => out.push_str(
                    "  none of the chosen candidates fixes it: add candidates of that kind\n",
                ),
            }
        } else if let Some(w) = &self.why_undetermined {
            // The fit refused the data, yet no direction is exactly free at the start: weakly
            // determined, as the standard errors below show.
            out.push_str(&format!(
                "\nthe fit refuses the data so far ({w}); planned from a start where they \
                 determine every unknown only weakly\n"
            ));
            if let Some(f) = self.fix {
                out.push_str(&format!("  measure {f}\n"));
            }
        }
        out.push_str(if self.problem == "camera" {
            "\n            standard errors (fx fy cx cy px; k1 k2 p1 p2 k3)\n"
        } else {
            "\n            standard errors (lengths mm, angles deg)\n"
        });
        out.push_str(&format!("now         {}\n", se_line(&self.current)));
        let label = |k: usize| match &self.sampled {
            None => format!("candidate {}", self.plan.chosen[k]),
            Some(Sampled::Poses(p)) => {
                let t = p[self.plan.chosen[k]].translation.vector * 1e3;
                format!("pose at [{:.0}, {:.0}, {:.0}] mm", t.x, t.y, t.z)
            }
            Some(Sampled::Points(p, _)) => {
                let q = p.row(self.plan.chosen[k]);
                let mm: Vec<String> = q.iter().map(|v| format!("{:.0}", v * 1e3)).collect();
                format!("point [{}] mm", mm.join(", "))
            }
        };
        for (k, a) in self.after.iter().enumerate() {
            out.push_str(&format!(
                "+{:<2} {}\n     {}\n",
                k + 1,
                label(k),
                se_line(a)
            ));
        }
        if let Some((name, value, unit, reached)) = &self.until {
            let v = match unit {
                Unit::Metre => format!("{:.4} mm", value * 1e3),
                Unit::Degree => format!("{value} deg"),
                Unit::Pixel => format!("{value} px"),
                Unit::Unitless => format!("{value}"),
            };
            out.push_str(&format!(
                "\n{name} ≤ {v}: {}\n",
                if *reached {
                    format!("reached after {} additions", self.plan.chosen.len())
                } else {
                    format!(
                        "not reached with {} additions from these candidates (--add raises \
                         the limit)",
                        self.plan.chosen.len()
                    )
                }
            ));
        }
        if let Some(Sampled::Poses(_) | Sampled::Points(..)) = &self.sampled {
            out.push_str("\n(--json prints the chosen candidates in the file's columns)\n");
        }
        out
    }
}

fn se_line(se: &Option<Predicted>) -> String {
    let mm = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{:.4}", x * 1e3))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let deg = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.5}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let se = match se {
        None => return "undetermined".into(),
        Some(Predicted::Camera(k)) => {
            return format!(
                "f {:.3} {:.3} | c {:.3} {:.3} | k {}",
                k[0],
                k[1],
                k[2],
                k[3],
                k[4..]
                    .iter()
                    .map(|x| format!("{x:.2e}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        Some(Predicted::Poses(keys, v)) => {
            return format!(
                "{} t {} r {} | {} t {} r {}",
                keys[0],
                mm(&v[0..3]),
                deg(&v[3..6].iter().map(|r| r.to_degrees()).collect::<Vec<_>>()),
                keys[1],
                mm(&v[6..9]),
                deg(&v[9..12].iter().map(|r| r.to_degrees()).collect::<Vec<_>>()),
            );
        }
        Some(Predicted::Fit(s, units)) => (s, units),
    };
    // Each group's label is the last part of its name (`c_T_arm.t` → `t`): mm or degrees.
    se.0.iter()
        .zip(se.1)
        .map(|(s, unit)| {
            let label = s.group.rsplit('.').next().unwrap_or(&s.group);
            let values = match unit {
                Unit::Metre => mm(&s.values),
                _ => deg(&s.values),
            };
            format!("{label} {values}")
        })
        .collect::<Vec<_>>()
        .join(" | ")
}
