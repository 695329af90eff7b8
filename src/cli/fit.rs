//! `nlls fit MODULE FILE.csv` for the modules of rows (the registry, [`nlls::problems::modules`]):
//! read, start, solve, analyse.

use super::CliError;
use super::init::InitFile;
use clap::{Args, ValueEnum};
use nalgebra::{Isometry3, Vector3};
use nlls::problems::FitError;
use nlls::problems::module::{
    Coordinates, Guess, Module, ModuleOptions, Quantity, StdError, WithProblem,
};
use nlls::problems::modules::Visitor;
use nlls::solvers::{IterationRecord, Pull};
use nlls::{
    Error, JacobianSource, LinearSolver, Loss, Method, Observer, Options, Problem, Report,
    Solution, Solver,
};
use std::path::PathBuf;
use std::time::Instant;

/// Which module: one of the registry's modules of rows ([`nlls::problems::modules`], by
/// name), or one of the block modules with their own command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A module of rows, by its registered name (`plane`, `hand-eye`, …).
    Rows(&'static str),
    /// Camera intrinsics and per-view poses from a planar target (columns view,x,y,z,u,v).
    Camera,
    /// A rig of cameras fixed to each other: every camera's intrinsics and pose in the rig,
    /// the target's pose at each instant (columns instant,camera,x,y,z,u,v).
    Rig,
    /// Hand-eye from the corners themselves (--arm-poses POSES.csv, --setup): the camera's
    /// intrinsics and both hand-eye poses fitted to the pixels (columns view,x,y,z,u,v, the
    /// views being instants).
    HandEyeCorners,
    /// Hand-eye from measured target poses, eye-to-hand or eye-in-hand (--setup; columns
    /// tx,ty,tz,qw,qx,qy,qz for armTh, ttx,tty,ttz,tqw,tqx,tqy,tqz for cTt).
    HandEyePoses,
    /// Bundle adjustment of a BAL file (shared/bench/BAL.md): cameras and points.
    Bal,
    /// A pose graph from a g2o file (VERTEX_SE2/EDGE_SE2 or VERTEX_SE3:QUAT/EDGE_SE3:QUAT),
    /// the first pose held.
    PoseGraph,
}

impl Kind {
    /// The block modules, each with its name and help line.
    const BLOCKS: [(Kind, &'static str, &'static str); 6] = [
        (
            Kind::Camera,
            "camera",
            "Camera intrinsics and per-view poses from a planar target (columns view,x,y,z,u,v).",
        ),
        (
            Kind::Rig,
            "rig",
            "A rig of cameras fixed to each other (columns instant,camera,x,y,z,u,v).",
        ),
        (
            Kind::HandEyeCorners,
            "hand-eye-corners",
            "Hand-eye from the corners themselves (--arm-poses POSES.csv, --setup).",
        ),
        (
            Kind::HandEyePoses,
            "hand-eye-poses",
            "Hand-eye from measured target poses, eye-to-hand or eye-in-hand (--setup).",
        ),
        (
            Kind::Bal,
            "bal",
            "Bundle adjustment of a BAL file (shared/bench/BAL.md): cameras and points.",
        ),
        (
            Kind::PoseGraph,
            "pose-graph",
            "A pose graph from a g2o file (SE2 or SE3:QUAT), the first pose held.",
        ),
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Rows(name) => name,
            other => Self::BLOCKS
                .iter()
                .find(|(k, _, _)| *k == other)
                .map_or("?", |(_, name, _)| name),
        }
    }

    /// Whether it is a module of rows.
    pub fn is_rows(self) -> bool {
        matches!(self, Kind::Rows(_))
    }
}

impl ValueEnum for Kind {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: std::sync::LazyLock<Vec<Kind>> = std::sync::LazyLock::new(|| {
            let rows = nlls::problems::modules::NAMES.iter().map(|n| Kind::Rows(n));
            rows.chain(Kind::BLOCKS.iter().map(|(k, _, _)| *k))
                .collect()
        });
        &ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        let help = match self {
            Kind::Rows(name) => nlls::problems::modules::NAMES
                .iter()
                .position(|n| n == name)
                .map(|i| nlls::problems::modules::ABOUT[i]),
            other => Self::BLOCKS
                .iter()
                .find(|(k, _, _)| k == other)
                .map(|(_, _, help)| *help),
        };
        Some(clap::builder::PossibleValue::new(self.name()).help(help.unwrap_or_default()))
    }
}

/// Levenberg-Marquardt's damping scaling (see [`nlls::Damping`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DampingArg {
    /// Ceres' diag(JᵀJ) until progress is slow, then MINPACK's running maximum.
    Auto,
    /// diag(JᵀJ) at the current point (Ceres).
    Jacobian,
    /// The running maximum of diag(JᵀJ) (MINPACK's lmder).
    RunningMax,
}

impl From<DampingArg> for nlls::Damping {
    fn from(d: DampingArg) -> Self {
        match d {
            DampingArg::Auto => nlls::Damping::Auto,
            DampingArg::Jacobian => nlls::Damping::Jacobian,
            DampingArg::RunningMax => nlls::Damping::RunningMax,
        }
    }
}

/// The sparse Cholesky's fill-reducing ordering (see [`nlls::SparseOrdering`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OrderingArg {
    /// Both analysed, the smaller factor kept.
    Auto,
    /// Approximate minimum degree.
    Amd,
    /// Nested dissection of the block graph.
    Nesdis,
}

impl From<OrderingArg> for nlls::SparseOrdering {
    fn from(o: OrderingArg) -> Self {
        match o {
            OrderingArg::Auto => nlls::SparseOrdering::Auto,
            OrderingArg::Amd => nlls::SparseOrdering::Amd,
            OrderingArg::Nesdis => nlls::SparseOrdering::NestedDissection,
        }
    }
}

/// Solver choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SolverArg {
    /// Levenberg-Marquardt.
    Lm,
    /// Gauss-Newton.
    Gn,
    /// Levenberg-Marquardt as a trust region (Moré's, MINPACK's `lmder`); dense problems only.
    Tr,
}

impl From<SolverArg> for Method {
    fn from(s: SolverArg) -> Self {
        match s {
            SolverArg::Lm => Method::LevenbergMarquardt,
            SolverArg::Gn => Method::GaussNewton,
            SolverArg::Tr => Method::TrustRegion,
        }
    }
}

/// Jacobian choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum JacobianArg {
    /// The module's closed form where it has one, dual numbers otherwise.
    Auto,
    /// The module's closed form.
    Analytic,
    /// Dual numbers.
    Autodiff,
    /// Central differences.
    Numeric,
}

impl From<JacobianArg> for JacobianSource {
    fn from(j: JacobianArg) -> Self {
        match j {
            JacobianArg::Auto => JacobianSource::Auto,
            JacobianArg::Analytic => JacobianSource::Analytic,
            JacobianArg::Autodiff => JacobianSource::AutoDiff,
            JacobianArg::Numeric => JacobianSource::Numeric,
        }
    }
}

/// Linear solver choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LinearArg {
    /// QR for small problems, Cholesky beyond.
    Auto,
    /// QR of the stacked Jacobian.
    Qr,
    /// Cholesky of the normal equations.
    Cholesky,
    /// bal: Schur complement onto the cameras, factored densely.
    DenseSchur,
    /// bal: Schur complement onto the cameras, factored sparse.
    SparseSchur,
    /// bal: sparse Cholesky of the whole normal equations.
    SparseCholesky,
    /// bal: conjugate gradients on the Schur complement, never formed (dense camera graphs).
    IterativeSchur,
}

impl From<LinearArg> for LinearSolver {
    fn from(l: LinearArg) -> Self {
        match l {
            LinearArg::Auto => LinearSolver::Auto,
            LinearArg::Qr => LinearSolver::DenseQr,
            LinearArg::Cholesky => LinearSolver::DenseNormalCholesky,
            LinearArg::DenseSchur => LinearSolver::DenseSchur,
            LinearArg::SparseSchur => LinearSolver::SparseSchur,
            LinearArg::SparseCholesky => LinearSolver::SparseNormalCholesky,
            LinearArg::IterativeSchur => LinearSolver::IterativeSchur,
        }
    }
}

/// The fit's own warnings, then what the termination says about the solve.
pub fn solve_warnings(fit_warnings: &[String], report: &Report) -> Vec<String> {
    let mut w = fit_warnings.to_vec();
    if !report.is_usable() {
        w.push(format!(
            "the solve did not converge ({})",
            report.termination
        ));
    } else if !report.termination.is_converged() {
        w.push(format!(
            "stopped before converging ({})",
            report.termination
        ));
    }
    w
}

/// Runs `solve(quiet)` once, or with `--repeat K` (K > 1) once untimed and K times quiet, and
/// returns the run of median time: `solve` returns its result and its seconds.
pub fn median_run<T>(
    repeat: u32,
    quiet: bool,
    solve: impl Fn(bool) -> Result<(T, f64), CliError>,
) -> Result<(T, f64), CliError> {
    if repeat <= 1 {
        return solve(quiet);
    }
    solve(true)?; // warm-up
    let mut runs = (0..repeat)
        .map(|_| solve(true))
        .collect::<Result<Vec<_>, _>>()?;
    runs.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(runs.swap_remove(runs.len() / 2))
}

/// `none`, `huber:S`, `cauchy:S`, `soft-l1:S` or `tukey:S` (S in metres).
pub fn parse_loss(s: &str) -> Result<Loss, String> {
    if s == "none" {
        return Ok(Loss::Trivial);
    }
    let (name, scale) = s
        .split_once(':')
        .ok_or_else(|| format!("expected none or NAME:SCALE, got {s:?}"))?;
    let a: f64 = scale
        .parse()
        .map_err(|_| format!("the scale {scale:?} is not a number"))?;
    if !(a.is_finite() && a > 0.0) {
        return Err(format!("the scale must be positive, got {a}"));
    }
    Ok(match name {
        "huber" => Loss::Huber(a),
        "cauchy" => Loss::Cauchy(a),
        "soft-l1" => Loss::SoftL1(a),
        "tukey" => Loss::Tukey(a),
        _ => {
            return Err(format!(
                "unknown loss {name:?}: none, huber, cauchy, soft-l1 or tukey"
            ));
        }
    })
}

/// `x,y,z` in metres.
pub fn parse_vector(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected x,y,z, got {s:?}"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("expected three finite numbers x,y,z, got {s:?}")),
    }
}

/// The options of `nlls fit`.
#[derive(Debug, Clone, Args)]
pub struct FitArgs {
    /// The problem module.
    #[arg(value_enum)]
    pub kind: Kind,
    /// The measurement file (shared/bench/FORMAT.md); `-` reads standard input.
    pub file: PathBuf,
    /// hand-eye: the known marker offset h_p in metres (ver.1); without it h_p is estimated (ver.2).
    #[arg(long, value_parser = parse_vector, allow_hyphen_values = true)]
    pub marker: Option<[f64; 3]>,
    /// Starting guess: a JSON file with the format's keys; without it the module's own start.
    /// pose-graph: the start's name instead, `file` (the file's poses, the default),
    /// `odometry` (the edges composed along a spanning tree) or `chordal` (the chordal
    /// relaxation).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Solver.
    #[arg(long, value_enum, default_value = "lm")]
    pub solver: SolverArg,
    /// Jacobian source.
    #[arg(long, value_enum, default_value = "auto")]
    pub jacobian: JacobianArg,
    /// Linear solver.
    #[arg(long = "linear-solver", value_enum, default_value = "auto")]
    pub linear_solver: LinearArg,
    /// Levenberg-Marquardt's damping scaling.
    #[arg(long, value_enum, default_value = "auto")]
    pub damping: DampingArg,
    /// bal, pose-graph: the sparse Cholesky's fill-reducing ordering.
    #[arg(long, value_enum, default_value = "auto")]
    pub ordering: OrderingArg,
    /// Robust loss per row: none, huber:S, cauchy:S, soft-l1:S, tukey:S (S in metres;
    /// hand-eye-poses: in σ of the row's whitened 6-vector, e.g. cauchy:3).
    #[arg(long, value_parser = parse_loss, default_value = "none")]
    pub loss: Loss,
    /// Relative cost-change tolerance [default: 1e-10; bal, camera: 1e-6, as Ceres].
    #[arg(long)]
    pub function_tolerance: Option<f64>,
    /// Gradient max-norm tolerance [default: 1e-12; bal, camera: 1e-10, as Ceres].
    #[arg(long)]
    pub gradient_tolerance: Option<f64>,
    /// Relative step tolerance [default: 1e-10; bal, camera: 1e-8, as Ceres].
    #[arg(long)]
    pub parameter_tolerance: Option<f64>,
    /// Iteration limit [default: 100; bal, camera: 50, as Ceres].
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Threads for the solve's passes over the rows (ranges of at least 8192 rows). Reading
    /// the file always uses every core.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub threads: u64,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write report.json, SVG plots and report.html into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// No iteration log on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Benchmarking: run the fit K times (after one untimed warm-up) and report the median
    /// solve time, as the reference solvers in shared/anchors do.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub repeat: u32,
    /// bal: write the solved cameras and points to this file, in BAL format.
    #[arg(long)]
    pub write_bal: Option<std::path::PathBuf>,
    /// pose-graph: write the solved poses (and the edges as read) to this g2o file.
    #[arg(long)]
    pub write_g2o: Option<std::path::PathBuf>,
    /// pose-graph: what fixes the graph as a whole: `first` (the first pose held, the
    /// default), `prior:SIGMA_T,SIGMA_R` (a prior on the first pose at its start) or `free`
    /// (nothing: the report names the free directions).
    #[arg(long)]
    pub gauge: Option<nlls::problems::pose_graph::GraphGauge>,
    /// camera: the image size WxH in pixels (the start's principal point is its centre).
    #[arg(long, value_parser = super::args::parse_image_size)]
    pub image_size: Option<[u32; 2]>,
    /// camera, rig: the lens model: opencv (fx,fy,cx,cy,k1,k2,p1,p2,k3), rational (…
    /// k4,k5,k6), rational-thin-prism (… s1,s2,s3,s4), fisheye (fx,fy,cx,cy,k1,k2,k3,k4),
    /// double-sphere (fx,fy,cx,cy,xi,alpha) or eucm (fx,fy,cx,cy,alpha,beta); for a rig one
    /// for all, or one per camera: 0=fisheye,1=opencv.
    #[arg(long, value_parser = super::args::parse_model)]
    pub model: Option<super::args::ModelArg>,
    /// camera: the model's parameters held at their start, e.g. k3,p1,p2 (opencv) or k3,k4
    /// (fisheye). rig: the same for every camera whose model has them, CAMERA:NAME for one
    /// camera, intrinsics (all of them, or 1:intrinsics) and rig (every camera's pose in the
    /// rig, or 2:rig). hand-eye-corners: the model's names, or intrinsics (the camera held at
    /// its calibration from the corners alone).
    #[arg(long)]
    pub fix: Option<String>,
    /// camera: hold fx/fy at its start value.
    #[arg(long)]
    pub fix_aspect_ratio: bool,
    /// camera: also write the calibration as FORMAT (opencv: cv::FileStorage YAML; ros:
    /// camera_info YAML; kalibr: camchain.yaml) to FILE; needs --image-size. hand-eye,
    /// hand-eye-poses: the camera's pose in the base (eye-to-hand, hand-eye) or hand
    /// (eye-in-hand) frame as FORMAT (ros: static_transform_publisher arguments; urdf: a fixed
    /// joint).
    #[arg(long, num_args = 2, value_names = ["FORMAT", "FILE"])]
    pub export: Option<Vec<String>>,
    /// hand-eye-poses: which frames the unknowns connect.
    #[arg(long, value_enum)]
    pub setup: Option<super::args::SetupArg>,
    /// hand-eye-poses: the estimator [default: nonlinear].
    #[arg(long, value_enum)]
    pub method: Option<super::args::MethodArg>,
    /// hand-eye-poses: the measurement noise of cTt per component, T,R (metres, degrees),
    /// taken as known; without it the noise is estimated from the data.
    #[arg(long, value_parser = super::args::parse_noise)]
    pub noise: Option<(f64, f64)>,
    /// hand-eye-corners: the arm's measured poses armTh (columns
    /// instant,tx,ty,tz,qw,qx,qy,qz), one per instant of the corners file.
    #[arg(long)]
    pub arm_poses: Option<PathBuf>,
    /// hand-eye-corners: the arm poses' noise per component, T,R (metres, degrees): each arm
    /// pose becomes an unknown with this prior; without it they are taken as exact.
    #[arg(long, value_parser = super::args::parse_noise)]
    pub arm_noise: Option<(f64, f64)>,
    /// The modules of rows: take the file's `sigma` column as the true noise, so
    /// the covariance is (JᵀJ)⁻¹ (SciPy's absolute_sigma=True); without it the σ_i are
    /// relative weights and their common scale is estimated from the residuals.
    #[arg(long)]
    pub known_sigma: bool,
}

/// The estimate of a fit of rows, in the module's terms ([`Module::values`] and the rest),
/// ready to print.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The estimate under the truth file's keys.
    pub values: Vec<(&'static str, Quantity)>,
    /// The tangent coordinates of the covariance (its order).
    pub coordinates: Coordinates,
    /// The standard errors in display units, when the fit has a covariance.
    pub std_errors: Option<Vec<StdError>>,
    /// The human summary of the estimate and its standard errors.
    pub summary: String,
    /// The camera pose `--export` writes, if the module has one.
    pub exported_pose: Option<Isometry3<f64>>,
}

impl Estimate {
    /// The description of `e`, a fit of `M` under `options` with `covariance`.
    pub fn of<M: Module>(
        e: &M::Estimate,
        covariance: Option<&nlls::solvers::Covariance>,
        options: &ModuleOptions,
    ) -> Self {
        let std_errors = covariance.map(|c| M::std_errors(e, c, options));
        Self {
            values: M::values(e, options),
            coordinates: M::coordinates(options),
            summary: M::summary(e, std_errors.as_deref(), options),
            std_errors,
            exported_pose: M::exported_pose(e, options),
        }
    }

    /// The names, units and meaning of the tangent coordinates the solver's covariance of
    /// the estimate is over (the order of `Solution::covariance`).
    pub fn tangent_coordinates(&self) -> (Vec<String>, Vec<&'static str>, &'static str) {
        let c = &self.coordinates;
        (c.names.clone(), c.units.clone(), c.meaning)
    }
}

/// A finished fit, ready to print.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The module's name for the fit ([`Module::problem_name`]: `hand-eye-v2`, `plane`).
    pub problem: &'static str,
    /// Rows.
    pub n: usize,
    /// The estimate.
    pub estimate: Estimate,
    /// The solver's solution.
    pub solution: Solution,
    /// Seconds for the start and the solve (parsing excluded).
    pub solve_seconds: f64,
    /// Seconds for reading, parsing and checking the file.
    pub load_seconds: f64,
    /// Human-readable warnings.
    pub warnings: Vec<String>,
    /// The rows carry their own σ (the `sigma` column): the row residuals are in units of
    /// it, not metres.
    pub weighted: bool,
    /// The pull of the flagged rows under a loss that does not redescend (huber, soft-l1):
    /// `None` under other losses, without flagged rows, or where the refit failed.
    pub pull: Option<Pull>,
}

impl FitArgs {
    /// Whether the measurements come from standard input (`-`).
    fn reads_stdin(&self) -> bool {
        self.file.as_os_str() == "-"
    }
}

/// Prints each iteration and change of strategy to stderr, then asks the inner observer.
struct Log<'a>(&'a mut dyn Observer);

impl Observer for Log<'_> {
    fn observe(&mut self, r: &IterationRecord, x: &[f64]) -> nlls::Control {
        eprintln!("{}", Report::format_record(r));
        self.0.observe(r, x)
    }

    fn event(&mut self, event: &nlls::SolverEvent) {
        eprintln!("     {event}");
        self.0.event(event);
    }
}

/// Prints the Ceres-style iteration log to stderr as the solve runs (unless made quiet).
pub struct LoggingSolver<'a> {
    solver: &'a nlls::AnySolver,
    log: bool,
}

impl<'a> LoggingSolver<'a> {
    /// `solver`, logging each iteration.
    pub fn new(solver: &'a nlls::AnySolver) -> Self {
        Self { solver, log: true }
    }

    /// `solver`, logging only when `log` (one type for both, so that a module's generic fit is
    /// written once).
    pub fn with_log(solver: &'a nlls::AnySolver, log: bool) -> Self {
        Self { solver, log }
    }

    /// Runs `solve` with an observer that prints each iteration, then the summary.
    fn logged(
        observer: &mut dyn Observer,
        solve: impl FnOnce(&mut dyn Observer) -> Result<Solution, Error>,
    ) -> Result<Solution, Error> {
        eprintln!("{}", Report::header());
        let s = solve(&mut Log(observer))?;
        eprintln!(
            "{}",
            s.report
                .to_string()
                .lines()
                .skip_while(|l| !l.starts_with("Solver summary"))
                .collect::<Vec<_>>()
                .join("\n")
        );
        Ok(s)
    }
}

impl Solver for LoggingSolver<'_> {
    fn solve_with_observer<P: Problem>(
        &self,
        problem: &P,
        x0: &[f64],
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        if !self.log {
            return self.solver.solve_with_observer(problem, x0, observer);
        }
        Self::logged(observer, |log| {
            self.solver.solve_with_observer(problem, x0, log)
        })
    }

    fn solve_blocks_with_observer(
        &self,
        problem: &mut nlls::BlockProblem,
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        if !self.log {
            return self.solver.solve_blocks_with_observer(problem, observer);
        }
        Self::logged(observer, |log| {
            self.solver.solve_blocks_with_observer(problem, log)
        })
    }
}

/// Runs `fit` with the solver `args` names on `options`, `--repeat` times (then the median
/// run's result and seconds, after a warm-up), each iteration logged to stderr unless
/// `--quiet` or `--json`; a failed fit mapped by [`map_fit_error`] with `init`.
pub fn timed_fit<T>(
    args: &FitArgs,
    options: Options,
    init: Option<&std::path::Path>,
    fit: impl Fn(&LoggingSolver) -> Result<T, FitError>,
) -> Result<(T, f64), CliError> {
    let method: Method = args.solver.into();
    let solver = method.with_options(options);
    let solve = |quiet: bool| -> Result<(T, f64), CliError> {
        let t = Instant::now();
        let out =
            fit(&LoggingSolver::with_log(&solver, !quiet)).map_err(|e| map_fit_error(e, init))?;
        Ok((out, t.elapsed().as_secs_f64()))
    };
    median_run(args.repeat, args.quiet || args.json, solve)
}

/// The CLI's error for a failed fit; `init` names the guess's file when one was given.
pub fn map_fit_error(e: FitError, init: Option<&std::path::Path>) -> CliError {
    match e {
        FitError::Data(d) => CliError::BadInput(d.to_string()),
        FitError::Degenerate(m) | FitError::LossZeroedRows { message: m, .. } => {
            CliError::Failed(m)
        }
        FitError::Solve(Error::InvalidOptions(m)) => {
            CliError::BadInput(format!("invalid options: {m}"))
        }
        FitError::Solve(Error::NonFiniteStart) => CliError::BadInput(match init {
            Some(path) => format!("{}: the starting guess is not finite", path.display()),
            None => "the module's start from the data is not finite (values too large?)".into(),
        }),
        FitError::Solve(e) => CliError::Failed(e.to_string()),
    }
}

/// Rows up to which the CLI removes each row's leverage before the outlier test
/// ([`Solution::studentize`]). A row's leverage averages n/m, so beyond 10⁵ rows a single row
/// rarely has enough to hide a gross error, and the pass (about two Jacobian evaluations of
/// every row) would cost more than a fused solve; the raw test is conservative there.
pub const STUDENTIZE_MAX_ROWS: usize = 100_000;

/// A pull of the flagged rows beyond this many standard errors of the full fit, on any
/// unknown, is warned about: the estimate is then biased by more than half its spread.
pub const PULL_WARNING_SIGMAS: f64 = 0.5;

/// The outlier test with each row's leverage removed ([`Solution::studentize`]): one more
/// pass, outside the solve's timing, up to [`STUDENTIZE_MAX_ROWS`] rows. Then, under a loss
/// that does not redescend (huber, soft-l1), the pull of the flagged rows: the refit without
/// them ([`nlls::solvers::pull`]), whose shift the sandwich covariance does not show.
fn test_rows<P: Problem, S: Solver>(
    solution: &mut Solution,
    problem: &P,
    options: &Options,
    solver: &S,
) -> Result<Option<Pull>, CliError> {
    if solution.block_norms.len() <= STUDENTIZE_MAX_ROWS {
        solution
            .studentize(problem, options)
            .map_err(|e| CliError::Failed(e.to_string()))?;
    }
    let bounded = matches!(solution.report.loss, Loss::Huber(_) | Loss::SoftL1(_));
    if !bounded || !solution.report.is_usable() || solution.covariance.is_none() {
        return Ok(None);
    }
    let rows = solution.outlier_rows();
    if rows.is_empty() {
        return Ok(None);
    }
    // A refit that fails says nothing about the pull: leave it out rather than fail the fit.
    Ok(nlls::solvers::pull(solver, problem, solution, &rows)
        .ok()
        .filter(|p| p.refit_usable))
}

/// The warning of a pull beyond [`PULL_WARNING_SIGMAS`], in the unknowns' names.
fn pull_warning(pull: &Pull, estimate: &Estimate, loss: Loss) -> Option<String> {
    let (i, max) = pull.max_sigmas();
    if max.is_nan() || max <= PULL_WARNING_SIGMAS {
        return None;
    }
    let (names, _, _) = estimate.tangent_coordinates();
    Some(format!(
        "the {} rows flagged as outliers pull the estimate under --loss {loss}: without them it \
         moves by {:.2} σ on {} (shift per unknown in outliers.pull); a one-sided share of gross \
         errors biases a loss that does not redescend: use --loss cauchy:A or tukey:A, or refit \
         without those rows",
        pull.rows.len(),
        max,
        names.get(i).map_or("an unknown", String::as_str),
    ))
}

/// Runs the fit (`--repeat` times, median solve time).
pub fn run(args: &FitArgs) -> Result<Outcome, CliError> {
    if args.repeat > 1 && args.reads_stdin() {
        return Err(CliError::BadInput(
            "--repeat needs a file: standard input can be read once".into(),
        ));
    }
    if args.repeat <= 1 {
        return run_once(args, args.quiet);
    }
    run_once(args, true)?; // warm-up
    let (mut solves, mut loads) = (Vec::new(), Vec::new());
    let mut last = None;
    for _ in 0..args.repeat {
        let o = run_once(args, true)?;
        solves.push(o.solve_seconds);
        loads.push(o.load_seconds);
        last = Some(o);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut o = last.expect("repeat ≥ 1");
    o.solve_seconds = median(solves);
    o.load_seconds = median(loads);
    Ok(o)
}

/// Runs one fit of the file (the options are checked before the file is read).
fn run_once(args: &FitArgs, quiet: bool) -> Result<Outcome, CliError> {
    struct FitFile<'a>(&'a FitArgs, bool);
    impl Visitor for FitFile<'_> {
        type Output = Result<Outcome, CliError>;
        fn visit<M: Module>(self) -> Self::Output {
            let FitFile(args, quiet) = self;
            options(args, M::NAME, M::OPTIONS)?;
            let init = args.init.as_deref().map(InitFile::from_file).transpose()?;
            let (data, load_seconds) = load::<M>(args)?;
            fit_rows(args, &data, init.as_ref(), load_seconds, quiet)
        }
    }
    visit_rows(args.kind, FitFile(args, quiet))
}

/// Calls `visitor` with the module of rows `kind` names.
pub fn visit_rows<V: Visitor>(kind: Kind, visitor: V) -> V::Output {
    match kind {
        Kind::Rows(name) => nlls::problems::modules::visit(name, visitor)
            .expect("Kind::Rows holds a registered name"),
        other => unreachable!("{} is solved by its own module", other.name()),
    }
}

/// The solver options of `args` for a fit of the module `name`, which reads the options
/// `accepts` ([`Module::OPTIONS`]), checked, with the options that do not apply to it refused.
fn options(args: &FitArgs, name: &str, accepts: &[&str]) -> Result<Options, CliError> {
    let defaults = Options::default();
    let options = Options {
        max_iterations: args.max_iterations.unwrap_or(defaults.max_iterations),
        function_tolerance: args
            .function_tolerance
            .unwrap_or(defaults.function_tolerance),
        gradient_tolerance: args
            .gradient_tolerance
            .unwrap_or(defaults.gradient_tolerance),
        parameter_tolerance: args
            .parameter_tolerance
            .unwrap_or(defaults.parameter_tolerance),
        jacobian: args.jacobian.into(),
        linear_solver: match args.linear_solver {
            LinearArg::DenseSchur
            | LinearArg::SparseSchur
            | LinearArg::SparseCholesky
            | LinearArg::IterativeSchur => {
                return Err(CliError::BadInput(format!(
                    "--linear-solver dense-schur, sparse-schur, sparse-cholesky and \
                     iterative-schur apply to bal, camera, rig and pose-graph only ({name} has \
                     a handful of unknowns: auto, qr or cholesky)"
                )));
            }
            l => l.into(),
        },
        loss: args.loss,
        damping: args.damping.into(),
        threads: args.threads as usize,
        ..Options::default()
    };
    options
        .validate()
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    if args.write_bal.is_some() {
        return Err(CliError::BadInput("--write-bal applies to bal only".into()));
    }
    // "--export applies to camera, hand-eye and hand-eye-poses only": the modules of rows
    // that read the option and the block modules named in `others`, in alphabetical order.
    let refuse = |option: &str, others: &str| {
        let mut by = nlls::problems::modules::accepting(option);
        by.extend(others.split(',').filter(|s| !s.is_empty()));
        by.sort_unstable();
        let list = match by.split_last() {
            Some((last, [])) => last.to_string(),
            Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
            None => "no module".to_string(),
        };
        CliError::BadInput(format!("--{option} applies to {list} only"))
    };
    if args.export.is_some() && !accepts.contains(&"export") {
        return Err(refuse("export", "camera,hand-eye-poses"));
    }
    super::export::parse_pose(args.export.as_deref())?;
    if args.image_size.is_some()
        || args.fix.is_some()
        || args.fix_aspect_ratio
        || args.model.is_some()
    {
        return Err(CliError::BadInput(
            "--image-size, --model, --fix and --fix-aspect-ratio apply to camera and rig only"
                .into(),
        ));
    }
    if args.marker.is_some() && !accepts.contains(&"marker") {
        return Err(refuse("marker", ""));
    }
    Ok(options)
}

/// Reads `args.file` (or standard input) as the module `M`; returns the seconds it took.
pub fn load<M: Module>(args: &FitArgs) -> Result<(M, f64), CliError> {
    let t = Instant::now();
    let data = if args.reads_stdin() {
        M::read(std::io::stdin().lock(), "<stdin>")
    } else {
        nlls::problems::io::open(&args.file).and_then(|(file, name)| M::read(file, &name))
    }
    .map_err(|e| CliError::BadInput(e.to_string()))?;
    Ok((data, t.elapsed().as_secs_f64()))
}

/// The module options of `args` ([`ModuleOptions`]).
pub fn module_options(args: &FitArgs) -> ModuleOptions {
    ModuleOptions {
        marker: args.marker.map(Vector3::from),
    }
}

/// A guess of an `--init` file, read by key for [`Module::guess`].
struct InitGuess<'a>(&'a InitFile);

impl Guess for InitGuess<'_> {
    fn pose(&self, key: &str) -> Result<Option<Isometry3<f64>>, String> {
        self.0.pose(key)
    }
    fn vector(&self, key: &str, len: usize) -> Result<Option<Vec<f64>>, String> {
        self.0.vector(key, len)
    }
    fn scalar(&self, key: &str) -> Result<Option<f64>, String> {
        self.0.scalar(key)
    }
}

/// Fits loaded measurements of the module `M` with the options of `args` (its `kind`, `file`
/// and `init` are not read: `init` is the parsed guess), as `nlls fit` does after reading the
/// file, and writes `--export`.
pub fn fit_rows<M: Module>(
    args: &FitArgs,
    data: &M,
    init: Option<&InitFile>,
    load_seconds: f64,
    quiet: bool,
) -> Result<Outcome, CliError> {
    let (outcome, _) = fit_typed(args, data, init, load_seconds, quiet)?;
    if let Some((format, path)) = super::export::parse_pose(args.export.as_deref())? {
        let Some(pose) = &outcome.estimate.exported_pose else {
            return Err(CliError::BadInput(
                "--export: this fit has no camera pose to export".into(),
            ));
        };
        let text = super::export::pose_text(format, "base_link", "camera_link", pose);
        super::export::write(&path, &text, Some(&outcome.solution.report))?;
    }
    Ok(outcome)
}

/// [`fit_rows`] without the export, with the estimate in the module's own type.
pub fn fit_typed<M: Module>(
    args: &FitArgs,
    data: &M,
    init: Option<&InitFile>,
    load_seconds: f64,
    quiet: bool,
) -> Result<(Outcome, M::Estimate), CliError> {
    let options = options(args, M::NAME, M::OPTIONS)?;
    let module_options = module_options(args);
    if args.known_sigma && data.row_inverse_sigmas().is_none() {
        return Err(CliError::BadInput(format!(
            "--known-sigma needs a sigma column in {}",
            args.file.display()
        )));
    }
    let method: Method = args.solver.into();
    let plain = method.with_options(options.clone());
    let quiet = quiet || args.json;
    let start = match init {
        Some(i) => Some(M::guess(&InitGuess(i), &module_options).map_err(|e| {
            let guess = match &args.init {
                Some(path) => path.display().to_string(),
                None => "the starting guess".into(),
            };
            CliError::BadInput(format!("{guess}: {e}"))
        })?),
        None => None,
    };
    let t = Instant::now();
    let mut fit = data
        .fit_module(
            &LoggingSolver::with_log(&plain, !quiet),
            start,
            &module_options,
        )
        .map_err(|e| map_fit_error(e, args.init.as_deref()))?;
    if args.known_sigma {
        let c = fit.solution.covariance.take();
        fit.solution.covariance = c.map(|c| c.with_known_sigma());
    }
    let solve_seconds = t.elapsed().as_secs_f64();
    struct TestRows<'a> {
        solution: &'a mut Solution,
        options: &'a Options,
        solver: &'a nlls::AnySolver,
    }
    impl WithProblem for TestRows<'_> {
        type Output = Result<Option<Pull>, CliError>;
        fn call<P: Problem>(self, problem: &P, _: &[f64]) -> Self::Output {
            test_rows(self.solution, problem, self.options, self.solver)
        }
    }
    let pull = data
        .with_problem(
            &fit.estimate,
            &module_options,
            TestRows {
                solution: &mut fit.solution,
                options: &options,
                solver: &plain,
            },
        )
        .map_err(|e| CliError::BadInput(e.to_string()))??;
    let estimate = Estimate::of::<M>(
        &fit.estimate,
        fit.solution.covariance.as_ref(),
        &module_options,
    );
    let mut warnings = solve_warnings(&fit.warnings, &fit.solution.report);
    if let Some(w) = pull
        .as_ref()
        .and_then(|p| pull_warning(p, &estimate, fit.solution.report.loss))
    {
        warnings.push(w);
    }
    let outcome = Outcome {
        pull,
        problem: M::problem_name(&module_options),
        weighted: data.row_inverse_sigmas().is_some(),
        n: data.rows(),
        estimate,
        solution: fit.solution,
        solve_seconds,
        load_seconds,
        warnings,
    };
    Ok((outcome, fit.estimate))
}

/// `nlls fit`'s options as a parser of their own.
#[derive(clap::Parser)]
#[command(name = "nlls fit")]
struct FitCommand {
    #[command(flatten)]
    args: FitArgs,
}

/// The options of `nlls fit` from the words that follow it (`["hand-eye", "-", "--loss",
/// "huber:0.003"]`): the Python package passes its keyword arguments this way, so that both
/// accept, refuse and explain the same options.
pub fn parse_fit_args<I, S>(words: I) -> Result<FitArgs, CliError>
where
    I: IntoIterator<Item = S>,
    S: Into<std::ffi::OsString> + Clone,
{
    super::parse_words::<FitCommand, _, _>("nlls fit", words).map(|c| c.args)
}
