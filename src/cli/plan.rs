//! `nlls plan KIND FILE`: which measurements to make next, from the fit of the data so far.
//!
//! The file is fitted as `nlls fit` fits it; the candidates (`--candidates FILE` in the file's
//! format without the measured columns, or `--sample N` drawn around the data) are ranked at the
//! estimate by [`nlls::solvers::design`], and the chosen ones are printed with the standard
//! errors predicted after each addition, in the units of the fit's `std_errors`.

use super::CliError;
use super::fit::{self, Estimate, Kind, Outcome, parse_fit_args};
use super::output::{StdErrors, std_errors_json, std_errors_of};
use clap::Args;
use nalgebra::Isometry3;
use nlls::problems::hand_eye::HandEyeEstimate;
use nlls::problems::observability::{
    HAND_EYE_V2_NAMES, PIVOT_NAMES, PLANE_NAMES, POSE_NAMES, SPHERE_NAMES, describe,
};
use nlls::problems::plan::{self, Design};
use nlls::problems::{FitError, io::DataError};
use nlls::solvers::Covariance;
use nlls::solvers::design::{self, Criterion, Plan};
use serde_json::{Value, json};
use std::path::PathBuf;

/// The options of `nlls plan`.
#[derive(Debug, Clone, Args)]
pub struct PlanArgs {
    /// The problem module: registration, hand-eye, plane, sphere or pivot.
    #[arg(value_enum)]
    pub kind: Kind,
    /// The measurements so far (the format of `nlls fit`).
    pub file: PathBuf,
    /// Candidate measurements: the file's format without the measured columns (hand-eye,
    /// pivot: tx,ty,tz,qw,qx,qy,qz; registration: bx,by,bz; plane, sphere: x,y,z), optionally
    /// with a sigma column.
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
    /// How many to choose [default: 5; with --until: the most to choose, default all].
    #[arg(long)]
    pub add: Option<usize>,
    /// A-optimal on these unknowns (comma-separated: c_T_arm.t, c_T_arm.r, h_p, a_T_b.t,
    /// a_T_b.r, normal, offset, center, radius, arm_p) instead of D-optimal on all.
    #[arg(long)]
    pub target: Option<String>,
    /// Add until the largest standard error of an unknown is at most a value, e.g.
    /// c_T_arm.t=0.5mm or c_T_arm.r=0.05deg (lengths in m or mm, angles in deg).
    #[arg(long)]
    pub until: Option<String>,
    /// hand-eye: the known marker offset h_p (ver.1), as for `nlls fit`.
    #[arg(long, allow_hyphen_values = true)]
    pub marker: Option<String>,
    /// The file's sigma column is the true noise (as for `nlls fit`).
    #[arg(long)]
    pub known_sigma: bool,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// A named group of the fit's unknowns: its tangent coordinates and its unit.
struct Group {
    name: String,
    coordinates: Vec<usize>,
    unit: Unit,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Unit {
    Metre,
    Degree,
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
    current: Option<StdErrors>,
    after: Vec<Option<StdErrors>>,
    sigma: f64,
    sigma_units: &'static str,
    undetermined: Vec<String>,
    fix: Option<&'static str>,
    why_undetermined: Option<String>,
    until: Option<(String, f64, Unit, bool)>,
}

enum Sampled {
    Poses(Vec<Isometry3<f64>>),
    Points(Vec<[f64; 3]>, [&'static str; 3]),
}

/// The fit's named groups.
fn groups(e: &Estimate) -> Vec<Group> {
    let g = |name: &str, coordinates: std::ops::Range<usize>, unit| Group {
        name: name.to_string(),
        coordinates: coordinates.collect(),
        unit,
    };
    match e {
        Estimate::Pose {
            key, h_p_estimated, ..
        } => {
            let mut v = vec![
                g(&format!("{key}.t"), 0..3, Unit::Metre),
                g(&format!("{key}.r"), 3..6, Unit::Degree),
            ];
            if *h_p_estimated {
                v.push(g("h_p", 6..9, Unit::Metre));
            }
            v
        }
        Estimate::Plane(_) => vec![
            g("normal", 0..2, Unit::Degree),
            g("offset", 2..3, Unit::Metre),
        ],
        Estimate::Sphere(_) => vec![
            g("center", 0..3, Unit::Metre),
            g("radius", 3..4, Unit::Metre),
        ],
        Estimate::Pivot(_) => vec![g("h_p", 0..3, Unit::Metre), g("arm_p", 3..6, Unit::Metre)],
    }
}

/// The standard errors of group `name`, in its unit.
fn group_std_errors(se: &StdErrors, name: &str) -> Vec<f64> {
    let suffix = name.rsplit('.').next().unwrap_or(name);
    match se {
        StdErrors::Pose {
            translation_m,
            rotation_deg,
            h_p_m,
        } => match suffix {
            "t" => translation_m.to_vec(),
            "r" => rotation_deg.to_vec(),
            _ => h_p_m.map(|h| h.to_vec()).unwrap_or_default(),
        },
        StdErrors::Plane {
            normal_deg,
            offset_m,
        } => match name {
            "normal" => normal_deg.to_vec(),
            _ => vec![*offset_m],
        },
        StdErrors::Sphere { center, radius } => match name {
            "center" => center.to_vec(),
            _ => vec![*radius],
        },
        StdErrors::Pivot { h_p, arm_p } => match name {
            "h_p" => h_p.to_vec(),
            _ => arm_p.to_vec(),
        },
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
    } else if let Some(v) = value.strip_suffix('m') {
        (v, Unit::Metre, 1.0)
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
    }
}

/// The fit's words for `nlls fit`, from the plan's options.
fn fit_args(args: &PlanArgs) -> Result<fit::FitArgs, CliError> {
    if !matches!(
        args.kind,
        Kind::Registration | Kind::HandEye | Kind::Plane | Kind::Sphere | Kind::Pivot
    ) {
        return Err(CliError::BadInput(
            "nlls plan covers registration, hand-eye, plane, sphere and pivot; camera, \
             hand-eye-poses and bal are not planned yet"
                .into(),
        ));
    }
    let kind = clap::ValueEnum::to_possible_value(&args.kind)
        .expect("every kind has a name")
        .get_name()
        .to_string();
    let mut words = vec![kind, args.file.display().to_string(), "--quiet".into()];
    if let Some(m) = &args.marker {
        words.extend(["--marker".into(), m.clone()]);
    }
    if args.known_sigma {
        words.push("--known-sigma".into());
    }
    parse_fit_args(words)
}

/// Runs `nlls plan`.
pub fn run(args: &PlanArgs) -> Result<PlanOutcome, CliError> {
    let fit_args = fit_args(args)?;
    if args.candidates.is_none() && args.sample.is_none() {
        return Err(CliError::BadInput(
            "nlls plan needs --candidates FILE or --sample N".into(),
        ));
    }
    if args.add == Some(0) {
        return Err(CliError::BadInput("--add must be at least 1".into()));
    }
    let (data, _) = fit::Measurements::load(&fit_args)?;
    let fitted = fit::fit_measurements(&fit_args, &data, None, 0.0, true);
    let (outcome, why_undetermined) = match fitted {
        Ok(o) => (Some(o), None),
        Err(CliError::Failed(m)) => (None, Some(m)),
        Err(e) => return Err(e),
    };
    let planning = start(&data, outcome.as_ref(), args, why_undetermined.as_deref())?;
    let groups = groups(&planning.estimate);
    let criterion = match &args.target {
        None => Criterion::DOptimal,
        Some(t) => {
            let mut coordinates = Vec::new();
            for name in t.split(',') {
                coordinates.extend(find_group(&groups, name.trim())?.coordinates.iter());
            }
            Criterion::AOptimal(coordinates)
        }
    };
    let until = args
        .until
        .as_deref()
        .map(|u| parse_until(u, &groups))
        .transpose()?;
    let (candidates, sampled) = candidate_set(&data, args, &planning.estimate)?;
    let d = planning.design(&data, &candidates)?;
    let n = d.candidates.tangent_size();
    let max_add = match (&until, args.add) {
        (_, Some(k)) => k,
        (Some(_), None) => d.candidates.len(),
        (None, None) => 5.min(d.candidates.len()),
    };
    if max_add > d.candidates.len() {
        return Err(CliError::BadInput(format!(
            "--add {max_add} asks for more than the {} candidates",
            d.candidates.len()
        )));
    }
    let covariance = |inv: &[f64]| Covariance {
        matrix: inv.iter().map(|v| v * planning.sigma2).collect(),
        size: n,
        sigma2: planning.sigma2,
        dof: 0,
    };
    let se = |inv: &[f64]| std_errors_of(&planning.estimate, &covariance(inv));
    let reached = |inv: &[f64]| match &until {
        Some((name, value, _)) => group_std_errors(&se(inv), name).iter().all(|s| s <= value),
        None => false,
    };
    let p = design::plan_until(&d.information, &d.candidates, &criterion, max_add, reached)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let names = planning.names;
    let undetermined: Vec<String> = p.undetermined.iter().map(|v| describe(v, names)).collect();
    let current = p.current.as_deref().map(se);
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
        problem: planning.problem,
        rows: planning.rows,
        criterion: match &args.target {
            None => "D-optimal".into(),
            Some(t) => format!("A-optimal on {t}"),
        },
        candidates: d.candidates.len(),
        sampled,
        after: p.after.iter().map(|a| a.as_deref().map(se)).collect(),
        current,
        sigma: planning.sigma2.sqrt(),
        sigma_units: planning.sigma_units,
        fix: (!undetermined.is_empty()).then_some(planning.fix),
        undetermined,
        why_undetermined,
        until: until_reached,
        plan: p,
    })
}

/// Where the plan linearizes: the fit's estimate, or (data the fit refuses as degenerate) the
/// module's degenerate start.
struct Planning {
    problem: &'static str,
    rows: usize,
    estimate: Estimate,
    /// σ̂² the prediction scales `Λ⁻¹` by (1 with --known-sigma).
    sigma2: f64,
    sigma_units: &'static str,
    /// The data's σ per row when they carry one, for candidates without their own.
    median_sigma: Option<f64>,
    names: &'static [&'static str],
    /// Which measurement fixes an undetermined direction.
    fix: &'static str,
}

fn start(
    data: &fit::Measurements,
    outcome: Option<&Outcome>,
    args: &PlanArgs,
    why: Option<&str>,
) -> Result<Planning, CliError> {
    let weighted = data.inverse_sigmas().is_some();
    let median_sigma = data.inverse_sigmas().map(|s| {
        let mut v: Vec<f64> = s.iter().map(|w| 1.0 / w).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    let sigma_units = if weighted { "sigma" } else { "m" };
    let (names, fix): (&'static [&'static str], &'static str) = match data {
        fit::Measurements::Registration(_) => (
            &POSE_NAMES,
            "a point off the line (or plane) the points so far lie on",
        ),
        fit::Measurements::HandEye(_) if args.marker.is_some() => (
            &POSE_NAMES,
            "a marker position off the line the positions so far lie on",
        ),
        fit::Measurements::HandEye(_) => (
            &HAND_EYE_V2_NAMES,
            "a pose with the hand rotated about an axis it has not yet rotated about",
        ),
        fit::Measurements::Plane(_) => (&PLANE_NAMES, "a point off the line the points lie on"),
        fit::Measurements::Sphere(_) => (
            &SPHERE_NAMES,
            "points spread further over the sphere (a wider cap)",
        ),
        fit::Measurements::Pivot(_) => (
            &PIVOT_NAMES,
            "a pose with the tool rotated about another axis through the pivot",
        ),
    };
    if let Some(o) = outcome {
        let sigma2 = match &o.solution.covariance {
            Some(c) => c.sigma2,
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
            estimate: o.estimate,
            sigma2,
            sigma_units,
            median_sigma,
            names,
            fix,
        });
    }
    // The fit refused the data: plan from a start that the damped solve leaves the undetermined
    // directions at, with σ̂ from its residuals.
    let why = why.unwrap_or("the data do not determine the unknowns");
    match data {
        fit::Measurements::HandEye(d) if args.marker.is_none() => {
            let e = plan::hand_eye_v2_degenerate_start(d).map_err(|e| map(e, why))?;
            let norms = d.residual_norms(&e);
            let dof = (3 * d.len()).saturating_sub(6).max(1);
            let sigma2 = if args.known_sigma {
                1.0
            } else {
                norms.iter().map(|r| r * r).sum::<f64>() / dof as f64
            };
            if sigma2.is_nan() || sigma2 <= 0.0 {
                return Err(CliError::Failed(format!(
                    "{why}; and the residuals are zero, so the noise level is unknown: give the \
                     sigma column with --known-sigma"
                )));
            }
            Ok(Planning {
                problem: "hand-eye-v2",
                rows: d.len(),
                estimate: pose_estimate(&e),
                sigma2,
                sigma_units,
                median_sigma,
                names,
                fix,
            })
        }
        _ => Err(CliError::Failed(format!(
            "{why} (planning from data the fit refuses is built for hand-eye ver.2)"
        ))),
    }
}

fn map(e: FitError, why: &str) -> CliError {
    CliError::Failed(format!("{why}; no estimate to plan from either: {e}"))
}

fn pose_estimate(e: &HandEyeEstimate) -> Estimate {
    Estimate::Pose {
        key: "c_T_arm",
        pose: e.c_t_arm,
        h_p: Some(e.h_p),
        h_p_estimated: true,
    }
}

/// The candidates' inputs: poses or points, and their σ.
enum CandidateInputs {
    Poses(Vec<Isometry3<f64>>, Option<Vec<f64>>),
    Points(Vec<[f64; 3]>, Option<Vec<f64>>),
}

fn candidate_set(
    data: &fit::Measurements,
    args: &PlanArgs,
    estimate: &Estimate,
) -> Result<(CandidateInputs, Option<Sampled>), CliError> {
    let bad = |e: DataError| CliError::BadInput(e.to_string());
    let point_columns: [&'static str; 3] = match data {
        fit::Measurements::Registration(_) => ["bx", "by", "bz"],
        _ => ["x", "y", "z"],
    };
    let poses_of = |d: &fit::Measurements| match d {
        fit::Measurements::HandEye(h) => Some(h.arm_poses()),
        fit::Measurements::Pivot(p) => Some(p.arm_poses()),
        _ => None,
    };
    let points_of = |d: &fit::Measurements| -> Vec<[f64; 3]> {
        match d {
            fit::Measurements::Registration(r) => r.b().to_vec(),
            fit::Measurements::Plane(p) => p.points().to_vec(),
            fit::Measurements::Sphere(s) => s.points().to_vec(),
            _ => Vec::new(),
        }
    };
    let inputs = match (&args.candidates, args.sample) {
        (Some(path), _) => match poses_of(data) {
            Some(_) => {
                let (p, s) = plan::read_pose_candidates(path).map_err(bad)?;
                (CandidateInputs::Poses(p, s), None)
            }
            None => {
                let (p, s) = plan::read_point_candidates(path, point_columns).map_err(bad)?;
                (CandidateInputs::Points(p, s), None)
            }
        },
        (None, Some(n)) => {
            if n == 0 {
                return Err(CliError::BadInput("--sample must be at least 1".into()));
            }
            let fit_err = |e: FitError| CliError::BadInput(e.to_string());
            match poses_of(data) {
                Some(poses) => {
                    let p =
                        plan::sample_poses(&poses, n, args.margin, args.seed).map_err(fit_err)?;
                    (
                        CandidateInputs::Poses(p.clone(), None),
                        Some(Sampled::Poses(p)),
                    )
                }
                None => {
                    let points = points_of(data);
                    let p = match estimate {
                        Estimate::Plane(e) => {
                            plan::sample_plane_points(&points, e, n, args.margin, args.seed)
                        }
                        Estimate::Sphere(e) => {
                            plan::sample_points(&points, n, args.margin, args.seed)
                                .map(|p| plan::onto_sphere(e, &p))
                        }
                        _ => plan::sample_points(&points, n, args.margin, args.seed),
                    }
                    .map_err(fit_err)?;
                    (
                        CandidateInputs::Points(p.clone(), None),
                        Some(Sampled::Points(p, point_columns)),
                    )
                }
            }
        }
        (None, None) => unreachable!("checked in run"),
    };
    Ok(inputs)
}

impl Planning {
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

    fn design(
        &self,
        data: &fit::Measurements,
        inputs: &CandidateInputs,
    ) -> Result<Design, CliError> {
        let err = |e: FitError| match e {
            FitError::Data(d) => CliError::BadInput(d.to_string()),
            other => CliError::Failed(other.to_string()),
        };
        match (data, inputs, &self.estimate) {
            (
                fit::Measurements::HandEye(d),
                CandidateInputs::Poses(p, s),
                Estimate::Pose {
                    pose,
                    h_p: Some(h),
                    h_p_estimated,
                    ..
                },
            ) => {
                let sig = self.candidate_sigmas(s.clone(), p.len());
                if *h_p_estimated {
                    let e = HandEyeEstimate {
                        c_t_arm: *pose,
                        h_p: *h,
                    };
                    plan::hand_eye_v2(d, &e, p, sig).map_err(err)
                } else {
                    plan::hand_eye_v1(d, pose, h, p, sig).map_err(err)
                }
            }
            (
                fit::Measurements::Registration(d),
                CandidateInputs::Points(p, s),
                Estimate::Pose { pose, .. },
            ) => plan::registration(d, pose, p, self.candidate_sigmas(s.clone(), p.len()))
                .map_err(err),
            (fit::Measurements::Plane(d), CandidateInputs::Points(p, s), Estimate::Plane(e)) => {
                plan::plane(d, e, p, self.candidate_sigmas(s.clone(), p.len())).map_err(err)
            }
            (fit::Measurements::Sphere(d), CandidateInputs::Points(p, s), Estimate::Sphere(e)) => {
                plan::sphere(d, e, p, self.candidate_sigmas(s.clone(), p.len())).map_err(err)
            }
            (fit::Measurements::Pivot(d), CandidateInputs::Poses(p, s), Estimate::Pivot(e)) => {
                plan::pivot(d, e, p, self.candidate_sigmas(s.clone(), p.len())).map_err(err)
            }
            _ => Err(CliError::Failed(
                "internal: the candidates do not match the fit".into(),
            )),
        }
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
                        let mut v = json!({});
                        for k in 0..3 {
                            v[cols[k]] = json!(p[c][k]);
                        }
                        v
                    })
                    .collect(),
            ),
        }
    }

    /// The `--json` object.
    pub fn json(&self) -> Value {
        json!({
            "problem": self.problem,
            "rows": self.rows,
            "candidates": self.candidates,
            "criterion": self.criterion,
            "sigma": self.sigma,
            "sigma_units": self.sigma_units,
            "chosen": self.chosen_json(),
            "current_std_errors": std_errors_json(&self.current),
            "predicted_std_errors": self.after.iter().map(std_errors_json).collect::<Vec<_>>(),
            "undetermined": self.undetermined,
            "undetermined_because": self.why_undetermined,
            "fix": self.fix,
            "determined_after": self.plan.determined_after,
            "until": self.until.as_ref().map(|(name, value, unit, reached)| json!({
                "target": name,
                "value": value,
                "unit": if *unit == Unit::Metre { "m" } else { "deg" },
                "reached": reached,
                "additions": self.plan.chosen.len(),
            })),
        })
    }

    /// The human summary.
    pub fn human(&self) -> String {
        let mut out = format!(
            "{}: {} rows, {} candidates, {}; noise σ̂ = {}\n",
            self.problem,
            self.rows,
            self.candidates,
            self.criterion,
            if self.sigma_units == "m" {
                format!("{:.4} mm", self.sigma * 1e3)
            } else {
                format!("{:.4} × the rows' sigma", self.sigma)
            }
        );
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
        }
        out.push_str("\n            standard errors (lengths mm, angles deg)\n");
        out.push_str(&format!("now         {}\n", se_line(&self.current)));
        let label = |k: usize| match &self.sampled {
            None => format!("candidate {}", self.plan.chosen[k]),
            Some(Sampled::Poses(p)) => {
                let t = p[self.plan.chosen[k]].translation.vector * 1e3;
                format!("pose at [{:.0}, {:.0}, {:.0}] mm", t.x, t.y, t.z)
            }
            Some(Sampled::Points(p, _)) => {
                let q = p[self.plan.chosen[k]];
                format!(
                    "point [{:.0}, {:.0}, {:.0}] mm",
                    q[0] * 1e3,
                    q[1] * 1e3,
                    q[2] * 1e3
                )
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
            };
            out.push_str(&format!(
                "\n{name} ≤ {v}: {}\n",
                if *reached {
                    format!("reached after {} additions", self.plan.chosen.len())
                } else {
                    format!(
                        "not reached with {} additions from these candidates",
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

fn se_line(se: &Option<StdErrors>) -> String {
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
    match se {
        None => "undetermined".into(),
        Some(StdErrors::Pose {
            translation_m,
            rotation_deg,
            h_p_m,
        }) => {
            let mut s = format!("t {} | r {}", mm(translation_m), deg(rotation_deg));
            if let Some(h) = h_p_m {
                s.push_str(&format!(" | h_p {}", mm(h)));
            }
            s
        }
        Some(StdErrors::Plane {
            normal_deg,
            offset_m,
        }) => format!("normal {} | offset {}", deg(normal_deg), mm(&[*offset_m])),
        Some(StdErrors::Sphere { center, radius }) => {
            format!("center {} | radius {}", mm(center), mm(&[*radius]))
        }
        Some(StdErrors::Pivot { h_p, arm_p }) => {
            format!("h_p {} | arm_p {}", mm(h_p), mm(arm_p))
        }
    }
}
