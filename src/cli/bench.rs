//! `nlls bench jacobians KIND FILE`: every Jacobian source of a module's problem on a file,
//! timed per residual block and checked against dual numbers ([`nlls::compare_jacobians`]).

use super::CliError;
use super::fit::{Kind, parse_vector};
use clap::Args;
use nalgebra::Vector3;
use nlls::problems::bundle_adjustment::{BalJacobian, BalProblem, BundleSettings};
use nlls::problems::camera::{CalibrationSettings, CameraData};
use nlls::problems::hand_eye_poses::{HandEyePoses, Method as PosesMethod, PosesSettings, Setup};
use nlls::problems::module::{Module, ModuleOptions, WithProblem};
use nlls::problems::modules::Visitor;
use nlls::problems::{FitError, io::DataError};
use nlls::{
    JacobianComparison, JacobianSource, LevenbergMarquardt, Problem, compare_block_jacobians,
    compare_jacobians,
};
use serde_json::{Value, json};
use std::path::PathBuf;

/// The options of `nlls bench jacobians`.
#[derive(Debug, Clone, Args)]
pub struct JacobianArgs {
    /// The problem module (a module of rows, camera, rig, hand-eye-poses, bal).
    #[arg(value_enum)]
    pub kind: Kind,
    /// The measurement file.
    pub file: PathBuf,
    /// hand-eye: the known marker offset h_p (ver.1); without it ver.2.
    #[arg(long, value_parser = parse_vector, allow_hyphen_values = true)]
    pub marker: Option<[f64; 3]>,
    /// hand-eye-poses: which frames the unknowns connect.
    #[arg(long, value_enum)]
    pub setup: Option<super::args::SetupArg>,
    /// camera: the image size WxH in pixels (the start's principal point is its centre).
    #[arg(long, value_parser = super::args::parse_image_size)]
    pub image_size: Option<[u32; 2]>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The tangent coordinates of hand-eye-poses: the first pose of `Setup::keys` (X), then the
/// second (Z), each as the lecture's `q = (x, y, z, α, β, γ)`.
const POSES_NAMES: [&str; 12] = [
    "X translation x",
    "X translation y",
    "X translation z",
    "X rotation about x",
    "X rotation about y",
    "X rotation about z",
    "Z translation x",
    "Z translation y",
    "Z translation z",
    "Z rotation about x",
    "Z rotation about y",
    "Z rotation about z",
];

/// A comparison with the names of the unknowns (for the one-block problems).
pub struct JacobianOutcome {
    /// `registration`, `hand-eye-v1`, …
    pub problem: &'static str,
    /// The comparison.
    pub comparison: JacobianComparison,
    /// Tangent coordinate names, when the problem has one parameter block (block problems
    /// name an unknown by its parameter block and coordinate: for camera block 0 is the
    /// intrinsics, then one pose per view; for bal the cameras, then the points).
    pub names: Option<&'static [&'static str]>,
    /// Where the Jacobians were taken.
    pub point: &'static str,
}

fn data_err(e: DataError) -> CliError {
    CliError::BadInput(e.to_string())
}

fn fit_err(e: FitError) -> CliError {
    super::fit::map_fit_error(e, None)
}

fn solve_err(e: nlls::Error) -> CliError {
    CliError::Failed(e.to_string())
}

/// A module of rows: its Jacobians compared at its own start.
struct RowsBench<'a>(&'a JacobianArgs);

impl Visitor for RowsBench<'_> {
    type Output = Result<(&'static str, JacobianComparison, &'static [&'static str]), CliError>;

    fn visit<M: Module>(self) -> Self::Output {
        struct Compare;
        impl WithProblem for Compare {
            type Output = Result<JacobianComparison, nlls::Error>;
            fn call<P: Problem>(self, problem: &P, x: &[f64]) -> Self::Output {
                compare_jacobians(problem, x)
            }
        }
        let options = ModuleOptions {
            marker: self.0.marker.map(Vector3::from),
        };
        let data = nlls::problems::io::open(&self.0.file)
            .and_then(|(file, name)| M::read(file, &name))
            .map_err(data_err)?;
        let start = data.start(&options).map_err(fit_err)?;
        let comparison = data
            .with_problem(&start, &options, Compare)
            .map_err(data_err)?
            .map_err(solve_err)?;
        Ok((
            M::problem_name(&options),
            comparison,
            M::direction_names(&options),
        ))
    }
}

/// Reads the file, builds the module's start and compares the Jacobian sources there.
pub fn run(args: &JacobianArgs) -> Result<JacobianOutcome, CliError> {
    let takes_marker = nlls::problems::modules::accepting("marker");
    if args.marker.is_some() && !takes_marker.contains(&args.kind.name()) {
        return Err(CliError::BadInput(format!(
            "--marker applies to {} only",
            takes_marker.join(", ")
        )));
    }
    if args.setup.is_some() && args.kind != Kind::HandEyePoses {
        return Err(CliError::BadInput(
            "--setup applies to hand-eye-poses only".into(),
        ));
    }
    if args.image_size.is_some() && args.kind != Kind::Camera {
        return Err(CliError::BadInput(
            "--image-size applies to camera only".into(),
        ));
    }
    let start = "the module's closed-form start";
    let (problem, comparison, names): (_, _, &'static [&'static str]) = match args.kind {
        Kind::Rows(_) => super::fit::visit_rows(args.kind, RowsBench(args))?,
        Kind::Bal => {
            let data = BalProblem::read(&args.file).map_err(data_err)?;
            let build = |jacobian| {
                data.block_problem(&BundleSettings {
                    jacobian,
                    ..BundleSettings::default()
                })
                .map_err(|e| CliError::BadInput(e.to_string()))
            };
            let (ad, an, nu) = (
                build(BalJacobian::AutoDiff)?,
                build(BalJacobian::Analytic)?,
                build(BalJacobian::Numeric)?,
            );
            let c = compare_block_jacobians(&[
                ("autodiff", &ad.problem),
                ("analytic", &an.problem),
                ("numeric", &nu.problem),
            ])
            .map_err(solve_err)?;
            return Ok(JacobianOutcome {
                problem: "bal",
                comparison: c,
                names: None,
                point: "the file's cameras and points",
            });
        }
        Kind::Camera => {
            let data = CameraData::from_csv(&args.file).map_err(data_err)?;
            let build = |jacobian| {
                data.block_problem(&CalibrationSettings {
                    image_size: args.image_size,
                    jacobian,
                    ..CalibrationSettings::default()
                })
                .map_err(fit_err)
            };
            let (ad, an, nu) = (
                build(JacobianSource::AutoDiff)?,
                build(JacobianSource::Analytic)?,
                build(JacobianSource::Numeric)?,
            );
            let c = compare_block_jacobians(&[
                ("autodiff", &ad.problem),
                ("analytic", &an.problem),
                ("numeric", &nu.problem),
            ])
            .map_err(solve_err)?;
            return Ok(JacobianOutcome {
                problem: "camera",
                comparison: c,
                names: None,
                point: "Zhang's closed-form start",
            });
        }
        Kind::Rig => {
            let data = nlls::problems::rig::RigData::from_csv(&args.file).map_err(data_err)?;
            let build = |jacobian| {
                let settings = nlls::problems::rig::RigSettings {
                    image_size: args.image_size,
                    jacobian,
                    ..nlls::problems::rig::RigSettings::default()
                };
                data.block_problem(&LevenbergMarquardt::default(), &settings)
                    .map(|b| b.problem)
                    .map_err(fit_err)
            };
            let an = build(JacobianSource::Analytic)?;
            // At the analytic problem's values: each camera's own start differs in its last
            // digits from one Jacobian to the next.
            let at_same_values = |jacobian| -> Result<nlls::BlockProblem, CliError> {
                let mut p = build(jacobian)?;
                for i in 0..p.num_parameter_blocks() {
                    let (b, a) = (p.parameter_block(i), an.parameter_block(i));
                    if let (Some(b), Some(a)) = (b, a) {
                        let v = an.values(a).map_err(|e| CliError::Failed(e.to_string()))?;
                        p.set_values(b, v)
                            .map_err(|e| CliError::Failed(e.to_string()))?;
                    }
                }
                Ok(p)
            };
            let (ad, nu) = (
                at_same_values(JacobianSource::AutoDiff)?,
                at_same_values(JacobianSource::Numeric)?,
            );
            let c =
                compare_block_jacobians(&[("autodiff", &ad), ("analytic", &an), ("numeric", &nu)])
                    .map_err(solve_err)?;
            return Ok(JacobianOutcome {
                problem: "rig",
                comparison: c,
                names: None,
                point: "the start: each camera calibrated alone, the rig from the shared instants",
            });
        }
        Kind::PoseGraph => {
            return Err(CliError::BadInput(
                "bench jacobians pose-graph: its residuals are differentiated by dual numbers \
                 alone (checked against differences in tests/pose_graph.rs)"
                    .into(),
            ));
        }
        Kind::HandEyeCorners => {
            return Err(CliError::BadInput(
                "bench jacobians hand-eye-corners: its pose-chain Jacobian is checked against \
                 dual numbers and differences in tests/hand_eye_corners.rs; bench the rig's \
                 (the same chain) with `nlls bench jacobians rig`"
                    .into(),
            ));
        }
        Kind::HandEyePoses => {
            let setup: Setup = args
                .setup
                .ok_or_else(|| {
                    CliError::BadInput(
                        "hand-eye-poses needs --setup eye-to-hand or eye-in-hand".into(),
                    )
                })?
                .into();
            let data = HandEyePoses::from_csv(&args.file, setup).map_err(data_err)?;
            let settings = PosesSettings {
                method: PosesMethod::Park,
                ..PosesSettings::default()
            };
            let fit = data
                .fit(&LevenbergMarquardt::default(), &settings)
                .map_err(fit_err)?;
            // The whitening noise only scales the rows; noise-free data estimate none.
            let positive =
                |v: f64, default: f64| if v > 0.0 && v.is_finite() { v } else { default };
            let (t, r) = (positive(fit.noise.0, 1e-3), positive(fit.noise.1, 1e-3));
            let x = data.to_params(&fit.estimate);
            let c = compare_jacobians(&data.problem(t, r), &x).map_err(solve_err)?;
            ("hand-eye-poses", c, &POSES_NAMES)
        }
    };
    Ok(JacobianOutcome {
        problem,
        comparison,
        names: Some(names),
        point: start,
    })
}

impl JacobianOutcome {
    /// The unknown's name: the module's coordinate name, or `block.coordinate`.
    fn name(&self, u: &nlls::Unknown) -> String {
        match self.names {
            Some(n) if u.block == 0 && u.coordinate < n.len() => n[u.coordinate].to_string(),
            _ => format!("block {} coordinate {}", u.block, u.coordinate),
        }
    }

    /// The `--json` object.
    pub fn json(&self) -> Value {
        let c = &self.comparison;
        let sources: Vec<Value> = c
            .sources
            .iter()
            .map(|s| {
                json!({
                    "source": s.name,
                    "ns_per_block": s.ns_per_block,
                    "ratio_to_reference": s.ns_per_block / c.sources[0].ns_per_block,
                    "timing_spread": s.timing_spread,
                    "max_absolute_error": s.max_absolute_error,
                    "max_relative_error": s.max_relative_error,
                    "worst": s.worst.map(|(b, r, u)| json!({
                        "residual_block": b, "row": r, "unknown": self.name(&u)
                    })),
                    "disagreeing": s.disagreeing.iter().map(|(u, e)| json!({
                        "unknown": self.name(u), "parameter_block": u.block,
                        "coordinate": u.coordinate, "relative_error": e
                    })).collect::<Vec<_>>(),
                    "compared_blocks": s.compared_blocks,
                })
            })
            .collect();
        let object = json!({
            "problem": self.problem,
            "residual_blocks": c.blocks,
            "reference": c.reference,
            "point": self.point,
            "disagreement_tolerance": nlls::DISAGREEMENT_TOLERANCE,
            "all_agree": c.all_agree(),
            "sources": sources,
        });
        super::result::tagged(object, "bench")
    }

    /// The human table.
    pub fn human(&self) -> String {
        let c = &self.comparison;
        let mut out = format!(
            "{}: {} residual blocks, Jacobians at {}; reference {}\n\n{:<10} {:>11} {:>8} {:>12} {:>12}\n",
            self.problem,
            c.blocks,
            self.point,
            c.reference,
            "source",
            "ns/block",
            "vs ref",
            "max abs err",
            "max rel err"
        );
        for s in &c.sources {
            out += &format!(
                "{:<10} {:>11.1} {:>7.2}x {:>12.2e} {:>12.2e}\n",
                s.name,
                s.ns_per_block,
                s.ns_per_block / c.sources[0].ns_per_block,
                s.max_absolute_error,
                s.max_relative_error
            );
        }
        out += "\n";
        for s in &c.sources[1..] {
            if s.disagreeing.is_empty() {
                out += &format!(
                    "{}: agrees with {} (every column within {:e})\n",
                    s.name,
                    c.reference,
                    nlls::DISAGREEMENT_TOLERANCE
                );
            } else {
                let list: Vec<String> = s
                    .disagreeing
                    .iter()
                    .map(|(u, e)| format!("{} ({e:.1e})", self.name(u)))
                    .collect();
                out += &format!(
                    "{}: DISAGREES with {} on {}\n",
                    s.name,
                    c.reference,
                    list.join(", ")
                );
                if let Some((b, r, u)) = s.worst {
                    out += &format!(
                        "  worst at residual block {b}, row {r}, {}\n",
                        self.name(&u)
                    );
                }
            }
        }
        out
    }
}
