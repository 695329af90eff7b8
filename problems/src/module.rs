//! What a problem module is to the tools around it: one trait, [`Module`], that the CLI, its
//! JSON writer and init reader, `nlls plan`, `nlls bench jacobians` and the Python package
//! call instead of matching on kinds, and the registry ([`crate::modules`]) that lists them.
//!
//! A module of rows (registration, hand-eye, plane, sphere, pivot: one residual block per CSV
//! row) is one file: its data type reads the rows, fits them, and implements [`Module`] to say
//! what it is called, what its unknowns are called and in which units, how a guess is read,
//! how the estimate and its standard errors are written, and, optionally, how to plan its next
//! measurements. The values it hands out ([`Quantity`], [`StdError`], [`Group`]) carry no
//! format: the CLI writes them as JSON and text, the Python package as arrays.
//! [`Sphere`](crate::sphere::Sphere)'s docs show a fit through the trait.

use crate::FitError;
use crate::io::DataError;
pub use crate::sampling::PointRows;
use crate::sampling::{sample_point_rows, sample_poses};
use nalgebra::{Isometry3, Matrix3, Vector3};
use nlls_solvers::design::{Candidates, information};
use nlls_solvers::{Covariance, JacobianSource, Problem, Solver};
use std::ops::Range;

/// A value of an estimate under its key: what the JSON writes and `--init` reads back.
#[derive(Debug, Clone, PartialEq)]
pub enum Quantity {
    /// A rigid transform (`{"t": [..], "q_wxyz": [..]}` in JSON).
    Pose(Isometry3<f64>),
    /// A vector (a point, a normal, an offset).
    Vector(Vec<f64>),
    /// A number.
    Scalar(f64),
}

/// The unit of a group of tangent coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// Metres (shown as m or mm).
    Metre,
    /// An angle; the standard errors are given in degrees.
    Degree,
    /// A pixel.
    Pixel,
    /// A pure number.
    Unitless,
}

/// A named group of an estimate's tangent coordinates (`c_T_arm.t`, `h_p`, `radius`): what
/// `nlls plan --target` and `--until` name.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Its name.
    pub name: String,
    /// Its tangent coordinates (indices into the covariance's order).
    pub coordinates: Range<usize>,
    /// Their unit.
    pub unit: Unit,
}

impl Group {
    /// `name` over `coordinates` in `unit`.
    pub fn new(name: impl Into<String>, coordinates: Range<usize>, unit: Unit) -> Self {
        Self {
            name: name.into(),
            coordinates,
            unit,
        }
    }
}

/// The tangent coordinates a fit's covariance is over: their names, units and meaning.
#[derive(Debug, Clone, PartialEq)]
pub struct Coordinates {
    /// One name per coordinate (`a_T_b.t.x`, `radius`).
    pub names: Vec<String>,
    /// One unit per coordinate (`m`, `rad`).
    pub units: Vec<&'static str>,
    /// What the coordinates are, in words.
    pub meaning: &'static str,
}

impl Coordinates {
    /// Coordinates from names and units given as lists.
    pub fn from_lists(names: &[&str], units: &[&'static str], meaning: &'static str) -> Self {
        Self {
            names: names.iter().map(|n| n.to_string()).collect(),
            units: units.to_vec(),
            meaning,
        }
    }

    /// The six coordinates of the pose `key`'s update `T·T(q)`: `key.t.x` … then `key.rot.x` …
    pub fn pose(key: &str) -> Self {
        let mut names: Vec<String> = ["t.x", "t.y", "t.z"]
            .iter()
            .map(|s| format!("{key}.{s}"))
            .collect();
        names.extend(
            ["rot.x", "rot.y", "rot.z"]
                .iter()
                .map(|s| format!("{key}.{s}")),
        );
        Self {
            names,
            units: vec!["m", "m", "m", "rad", "rad", "rad"],
            meaning: "the update T·T(q): t along the pose's own axes, rot about them (the lecture's α, β, γ)",
        }
    }
}

/// Standard errors of part of an estimate, in display units (m, degrees): the JSON's
/// `std_errors.KEY` and the values `nlls plan` compares with `--until`.
#[derive(Debug, Clone, PartialEq)]
pub struct StdError {
    /// The key in `std_errors` (`translation_m`, `radius`).
    pub key: &'static str,
    /// The [`Group`] these are the errors of.
    pub group: String,
    /// The values.
    pub values: Vec<f64>,
    /// Written as a number rather than a list.
    pub scalar: bool,
}

impl StdError {
    /// A list of standard errors.
    pub fn vector(key: &'static str, group: impl Into<String>, values: &[f64]) -> Self {
        Self {
            key,
            group: group.into(),
            values: values.to_vec(),
            scalar: false,
        }
    }

    /// One standard error.
    pub fn scalar(key: &'static str, group: impl Into<String>, value: f64) -> Self {
        Self {
            key,
            group: group.into(),
            values: vec![value],
            scalar: true,
        }
    }

    /// The standard errors of a pose's update coordinates 0..6: translation in the target
    /// frame (m; the tangent translation is along the pose's own axes, `t' = t + R δt`, so its
    /// covariance is rotated), rotation about the pose's own axes (degrees).
    pub fn pose(key: &str, pose: &Isometry3<f64>, cov: &Covariance) -> [Self; 2] {
        let se = cov.std_errors();
        let r = pose.rotation.to_rotation_matrix();
        let c = Matrix3::from_fn(|i, j| cov.get(i, j));
        let world = r.matrix() * c * r.matrix().transpose();
        [
            Self::vector(
                "translation_m",
                format!("{key}.t"),
                &[0, 1, 2].map(|i| world[(i, i)].max(0.0).sqrt()),
            ),
            Self::vector(
                "rotation_deg",
                format!("{key}.r"),
                &[3, 4, 5].map(|i| se[i].to_degrees()),
            ),
        ]
    }
}

/// The options of `nlls fit` that some modules read (each module lists those it accepts in
/// [`Module::OPTIONS`]; the others refuse them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModuleOptions {
    /// `--marker X,Y,Z`: a known offset (hand-eye ver.1).
    pub marker: Option<Vector3<f64>>,
}

/// A guess read from an `--init` file, by key; each accessor returns `Ok(None)` for a key the
/// file lacks and an error for a value of the wrong shape or beyond the data's range.
pub trait Guess {
    /// A pose `{"t": [..], "q_wxyz": [..]}`.
    fn pose(&self, key: &str) -> Result<Option<Isometry3<f64>>, String>;
    /// A vector of `len` numbers.
    fn vector(&self, key: &str, len: usize) -> Result<Option<Vec<f64>>, String>;
    /// A number.
    fn scalar(&self, key: &str) -> Result<Option<f64>, String>;

    /// A 3-vector.
    fn vector3(&self, key: &str) -> Result<Option<Vector3<f64>>, String> {
        Ok(self.vector(key, 3)?.map(|v| Vector3::new(v[0], v[1], v[2])))
    }
}

/// The value of a key a guess must have.
pub fn required<T>(value: Option<T>, key: &str) -> Result<T, String> {
    value.ok_or_else(|| format!("no {key:?} key"))
}

/// Called with a module's problem at an estimate (its ambient parameters): the outlier test
/// with leverage removed and the refit without flagged rows run on it, `nlls bench jacobians`
/// times its Jacobians.
pub trait WithProblem {
    /// What the call returns.
    type Output;
    /// The call.
    fn call<P: Problem>(self, problem: &P, x: &[f64]) -> Self::Output;
}

/// The candidates of a plan: what the user can choose before measuring.
#[derive(Debug, Clone, PartialEq)]
pub enum CandidateSet {
    /// Arm poses `armTh`.
    Poses(Vec<Isometry3<f64>>),
    /// Points, in the columns [`Planning::Points`] names.
    Points(PointRows),
}

impl CandidateSet {
    /// The candidate points of `N` coordinates, or an error `"{what}, not poses"` for poses
    /// (`what`: "sphere candidates are points").
    pub fn points<const N: usize>(&self, what: &str) -> Result<Vec<[f64; N]>, FitError> {
        match self {
            Self::Points(p) => Ok(p.to_rows()?),
            Self::Poses(_) => Err(FitError::Degenerate(format!("{what}, not poses"))),
        }
    }
    /// The candidate poses, or an error `"{what}, not points"` for points.
    pub fn poses(&self, what: &str) -> Result<&[Isometry3<f64>], FitError> {
        match self {
            Self::Poses(p) => Ok(p),
            Self::Points(_) => Err(FitError::Degenerate(format!("{what}, not points"))),
        }
    }
}

/// What a module plans over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planning {
    /// Arm poses (`tx,ty,tz,qw,qx,qy,qz` in a candidates file).
    Poses,
    /// Points, in these columns of a candidates file (one per coordinate).
    Points(&'static [&'static str]),
    /// The module is not planned.
    None,
}

impl Planning {
    /// The columns of a candidates file, `None` when the module is not planned.
    pub fn columns(self) -> Option<Vec<&'static str>> {
        match self {
            Self::Poses => Some(crate::geometry::POSE_COLUMNS.to_vec()),
            Self::Points(c) => Some(c.to_vec()),
            Self::None => None,
        }
    }
}

/// The data's information and the candidates' Jacobians at one estimate, in the tangent
/// coordinates of the module's fit (the order of its `std_errors`).
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// `Σ JᵀJ` of the data so far (n × n, row-major, whitened by the rows' σ).
    pub information: Vec<f64>,
    /// One candidate per proposed measurement, in the order given.
    pub candidates: Candidates,
}

impl Design {
    /// The design of `candidates` (a problem of the same module, built at the values the
    /// estimate predicts) against `data`, at the parameters `x`.
    pub fn new<P: Problem>(data: &P, candidates: &P, x: &[f64]) -> Result<Self, FitError> {
        Ok(Self {
            information: information(data, x, JacobianSource::Analytic)?,
            candidates: Candidates::from_problem(candidates, x, JacobianSource::Analytic)?,
        })
    }
}

/// An estimate to plan from where the fit refuses the data as degenerate, with the noise
/// estimated from the residuals there: `σ̂² = Σ‖r‖² / (m − rank)`, the rank being what the data
/// do determine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DegenerateStart<E> {
    /// Where to linearize: a point of the set of equally good fits.
    pub estimate: E,
    /// `σ̂²` (the data's units, squared).
    pub sigma2: f64,
    /// Its degrees of freedom `m − rank`.
    pub dof: usize,
}

impl<E> DegenerateStart<E> {
    /// The start at `estimate` (ambient parameters `x` of `problem`), σ̂² from its residuals.
    pub fn at<P: Problem>(problem: &P, x: &[f64], estimate: E) -> Result<Self, FitError> {
        let n = nlls_solvers::Manifold::tangent_size(problem.manifold());
        let info = information(problem, x, JacobianSource::Analytic)?;
        let rank = n - nlls_solvers::design::undetermined(&info, n)?.len();
        let mut r = vec![0.0; problem.block_size()];
        let mut ss = 0.0;
        for b in 0..problem.num_blocks() {
            problem
                .residual(x, b, &mut r)
                .map_err(|e| FitError::Solve(nlls_solvers::Error::InitialEvaluation(e)))?;
            ss += r.iter().map(|v| v * v).sum::<f64>();
        }
        let dof = problem.num_residuals().saturating_sub(rank);
        if dof == 0 || !(ss > 0.0) {
            return Err(FitError::Degenerate(
                "and no redundancy to estimate the noise from: give the sigma column with \
                 --known-sigma"
                    .into(),
            ));
        }
        Ok(Self {
            estimate,
            sigma2: ss / dof as f64,
            dof,
        })
    }
}

/// Candidate measurements with their σ, when given, as freshly built data of a module; errors
/// say they are the candidates'.
pub fn with_sigmas<T>(
    data: Result<T, DataError>,
    sigmas: Option<Vec<f64>>,
    apply: impl FnOnce(T, Vec<f64>) -> Result<T, DataError>,
) -> Result<T, FitError> {
    let named = |e: DataError| {
        FitError::Data(DataError {
            message: format!("candidates: {}", e.message),
            ..e
        })
    };
    let data = data.map_err(named)?;
    match sigmas {
        Some(s) => apply(data, s).map_err(named),
        None => Ok(data),
    }
}

/// A problem module of rows: one residual block per CSV row (see the [module docs](self)).
///
/// The data type implements it; [`crate::modules`] lists the implementations. Everything a
/// tool needs is here, so that adding a module touches its own file and that list.
pub trait Module: Sized + Clone + std::fmt::Debug + Send + Sync {
    /// The estimate in the module's types.
    type Estimate: Clone + Copy + std::fmt::Debug + Send + Sync + 'static;

    /// `nlls fit NAME`.
    const NAME: &'static str;
    /// One line for `--help`: the equation and the file's columns.
    const ABOUT: &'static str;
    /// The CSV columns (an optional `sigma` may follow).
    const FILE_COLUMNS: &'static [&'static str];
    /// The arrays the Python function takes, one per group of columns (`points`, `arm_T_h`).
    const INPUTS: &'static [Input];
    /// The `nlls fit` options it reads beyond the solver's (`marker`).
    const OPTIONS: &'static [&'static str] = &[];
    /// What a plan chooses among.
    const PLANNING: Planning = Planning::None;

    /// Reads the rows from any reader; `name` names it in errors.
    fn read<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError>;
    /// The data from the Python package's arrays, in the order of [`Self::INPUTS`].
    fn from_inputs(inputs: Vec<InputData>) -> Result<Self, DataError>;
    /// Gives the rows their own σ.
    fn with_row_sigmas(self, sigmas: Vec<f64>) -> Result<Self, DataError>;
    /// Rows.
    fn rows(&self) -> usize;
    /// `1/σ_i` per row, if the rows carry their own noise.
    fn row_inverse_sigmas(&self) -> Option<&[f64]>;

    /// The name of the fit in the output (`hand-eye-v2`).
    fn problem_name(_options: &ModuleOptions) -> &'static str {
        Self::NAME
    }
    /// The tangent coordinates of the covariance.
    fn coordinates(options: &ModuleOptions) -> Coordinates;
    /// Names of the tangent coordinates for the rank check and undetermined directions.
    fn direction_names(options: &ModuleOptions) -> &'static [&'static str];
    /// The named groups of the tangent coordinates.
    fn groups(options: &ModuleOptions) -> Vec<Group>;

    /// The start from an `--init` guess (the keys of [`Self::values`]); an error names a key
    /// the guess lacks ([`required`]).
    fn guess(guess: &dyn Guess, options: &ModuleOptions) -> Result<Self::Estimate, String>;
    /// The module's own start (closed form or linear): where `nlls bench jacobians` compares.
    fn start(&self, options: &ModuleOptions) -> Result<Self::Estimate, FitError>;
    /// The fit, from `start` or the module's own.
    fn fit_module<S: Solver>(
        &self,
        solver: &S,
        start: Option<Self::Estimate>,
        options: &ModuleOptions,
    ) -> Result<crate::Fit<Self::Estimate>, FitError>;
    /// Calls `f` with the fit's problem at `estimate`.
    fn with_problem<F: WithProblem>(
        &self,
        estimate: &Self::Estimate,
        options: &ModuleOptions,
        f: F,
    ) -> Result<F::Output, DataError>;

    /// The estimate under the keys of a truth file (so that it can be given back as `--init`).
    fn values(estimate: &Self::Estimate, options: &ModuleOptions) -> Vec<(&'static str, Quantity)>;
    /// The standard errors of a tangent covariance at `estimate`, in display units.
    fn std_errors(
        estimate: &Self::Estimate,
        covariance: &Covariance,
        options: &ModuleOptions,
    ) -> Vec<StdError>;
    /// The human summary of the estimate and, when given, its standard errors.
    fn summary(
        estimate: &Self::Estimate,
        std_errors: Option<&[StdError]>,
        options: &ModuleOptions,
    ) -> String;
    /// The camera pose in the robot's base frame, for `--export ros|urdf`, if there is one.
    fn exported_pose(
        _estimate: &Self::Estimate,
        _options: &ModuleOptions,
    ) -> Option<Isometry3<f64>> {
        None
    }

    /// `nlls demo`: the module fitted on its bundled or generated data, each fit against its
    /// reference (none by default).
    fn examples() -> Vec<Example> {
        Vec::new()
    }

    /// Planning: which measurement fixes an undetermined direction.
    fn fix_advice(_options: &ModuleOptions) -> &'static str {
        "more measurements of another kind"
    }
    /// Planning: where to linearize when the fit refuses the data (`None`: not built).
    fn degenerate_start(
        &self,
        _options: &ModuleOptions,
    ) -> Option<Result<DegenerateStart<Self::Estimate>, FitError>> {
        None
    }
    /// Planning: what to sample candidates around (the data's poses or points).
    fn candidate_pool(&self) -> CandidateSet {
        CandidateSet::Points(PointRows::from_rows::<3>(&[]))
    }
    /// Planning: sampled points moved where a measurement of them would be (onto the surface).
    fn onto_model(_estimate: &Self::Estimate, points: PointRows) -> Result<PointRows, FitError> {
        Ok(points)
    }
    /// Planning: `n` candidates drawn around [`Self::candidate_pool`] (`nlls plan --sample`,
    /// seeded): poses in their widened box and between their rotations, points in their
    /// widened box moved [`Self::onto_model`].
    fn sample(
        &self,
        estimate: &Self::Estimate,
        n: usize,
        margin: f64,
        seed: u64,
    ) -> Result<CandidateSet, FitError> {
        Ok(match self.candidate_pool() {
            CandidateSet::Poses(p) => CandidateSet::Poses(sample_poses(&p, n, margin, seed)?),
            CandidateSet::Points(p) => CandidateSet::Points(Self::onto_model(
                estimate,
                sample_point_rows(&p, n, margin, seed)?,
            )?),
        })
    }
    /// Planning: the design of `candidates` (σ each, when given) at `estimate`.
    fn design(
        &self,
        _estimate: &Self::Estimate,
        _candidates: &CandidateSet,
        _sigmas: Option<Vec<f64>>,
        _options: &ModuleOptions,
    ) -> Result<Design, FitError> {
        Err(FitError::Degenerate(format!(
            "{} is not planned",
            Self::NAME
        )))
    }
}

/// One line of `nlls demo`: a fit and how close it came to its reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Example {
    /// What was fitted (`"sphere, synthetic"`).
    pub label: String,
    /// The estimate against the reference, or why the fit failed.
    pub outcome: Result<String, String>,
    /// The fit's wall time (seconds).
    pub seconds: f64,
}

impl Example {
    /// Times `fit`, which returns the comparison with the reference or the fit's error.
    pub fn timed<E: std::fmt::Display>(
        label: impl Into<String>,
        fit: impl FnOnce() -> Result<String, E>,
    ) -> Self {
        let t = std::time::Instant::now();
        let outcome = fit().map_err(|e| e.to_string());
        Self {
            label: label.into(),
            outcome,
            seconds: t.elapsed().as_secs_f64(),
        }
    }
}

/// One array the Python function of a module takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Input {
    /// Its keyword (`points`, `arm_T_h`).
    pub name: &'static str,
    /// What it holds.
    pub kind: InputKind,
}

/// What an input array holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// Points, `(n, d)`: as many coordinates as the module's points have.
    Points,
    /// Poses, `(n, 4, 4)` or `(n, 7)` as `tx,ty,tz,qw,qx,qy,qz`.
    Poses,
}

/// An input array, converted.
#[derive(Debug, Clone, PartialEq)]
pub enum InputData {
    /// Points of any dimension.
    Points(PointRows),
    /// Poses.
    Poses(Vec<Isometry3<f64>>),
}

impl InputData {
    /// The points of an input [`InputKind::Points`], `N` coordinates each.
    pub fn into_points<const N: usize>(self) -> Result<Vec<[f64; N]>, DataError> {
        match self {
            Self::Points(p) => p.to_rows(),
            Self::Poses(_) => Err(DataError::new("expected points, got poses")),
        }
    }

    /// The poses of an input [`InputKind::Poses`].
    pub fn into_poses(self) -> Result<Vec<Isometry3<f64>>, DataError> {
        match self {
            Self::Poses(p) => Ok(p),
            Self::Points(_) => Err(DataError::new("expected poses, got points")),
        }
    }
}

/// The `n` inputs of [`Module::from_inputs`], checked for their number.
pub fn take_inputs<const N: usize>(inputs: Vec<InputData>) -> Result<[InputData; N], DataError> {
    let got = inputs.len();
    inputs
        .try_into()
        .map_err(|_| DataError::new(format!("expected {N} input arrays, got {got}")))
}

/// Text helpers for [`Module::summary`]: the CLI's layout of poses and lengths.
pub mod text {
    use nalgebra::{Isometry3, Vector3};

    /// `[x, y, z] mm` of a vector in metres.
    pub fn mm(v: &Vector3<f64>) -> String {
        format!("[{:.4}, {:.4}, {:.4}] mm", v.x * 1e3, v.y * 1e3, v.z * 1e3)
    }

    /// `[x, y, z] mm` of three numbers in metres.
    pub fn mm3(v: &[f64]) -> String {
        mm(&Vector3::new(v[0], v[1], v[2]))
    }

    /// The lines of a pose: translation, quaternion, roll-pitch-yaw, axis-angle.
    pub fn pose_lines(key: &str, p: &Isometry3<f64>, out: &mut String) {
        let mut q = *p.rotation.quaternion();
        if q.w < 0.0 {
            q = -q;
        }
        let (roll, pitch, yaw) = p.rotation.euler_angles();
        out.push_str(&format!("{key}\n"));
        out.push_str(&format!(
            "  translation        {}\n",
            mm(&p.translation.vector)
        ));
        out.push_str(&format!(
            "  quaternion (wxyz)  [{:.9}, {:.9}, {:.9}, {:.9}]\n",
            q.w, q.i, q.j, q.k
        ));
        out.push_str(&format!(
            "  roll, pitch, yaw   [{:.6}, {:.6}, {:.6}] deg\n",
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees()
        ));
        match p.rotation.axis_angle() {
            Some((axis, angle)) => out.push_str(&format!(
                "  axis, angle        [{:.6}, {:.6}, {:.6}], {:.6} deg\n",
                axis.x,
                axis.y,
                axis.z,
                angle.to_degrees()
            )),
            None => out.push_str("  axis, angle        (identity)\n"),
        }
    }

    /// The standard-error lines of a pose ([`super::StdError::pose`]) and, when present, of
    /// an `h_p`.
    pub fn pose_std_error_lines(se: &[super::StdError], out: &mut String) {
        let get = |key: &str| se.iter().find(|s| s.key == key).map(|s| &s.values);
        if let (Some(t), Some(r)) = (get("translation_m"), get("rotation_deg")) {
            out.push_str(&format!(
                "\nstandard errors\n  translation        {}\n",
                mm3(t)
            ));
            out.push_str(&format!(
                "  rotation           [{:.6}, {:.6}, {:.6}] deg about the frame's x, y, z\n",
                r[0], r[1], r[2]
            ));
        }
        if let Some(h) = get("h_p_m") {
            out.push_str(&format!("  h_p                {}\n", mm3(h)));
        }
    }
}
