//! Pivot (tool-centre-point) calibration: `armTh_i · h_p = arm_p`.
//!
//! The arm turns a tool about a fixed point, its tip resting in a divot. In every pose the
//! tip `h_p` (in the hand frame) lands on the same point `arm_p` (in the arm base frame), so
//! the equation that holds when the unknowns are right is
//! `armRh_i · h_p + arm_t_h_i − arm_p = 0`: the lecture's hand-eye ver.2 with the camera
//! replaced by the arm base (cTarm = I) and the measured point replaced by the unknown pivot.
//!
//! - It is **linear** in the 6 unknowns `(h_p, arm_p)`, so the closed form is the least-squares
//!   solution itself: eliminating `arm_p = M h_p + t̄` (M the mean rotation, t̄ the mean
//!   translation) leaves `(I − MᵀM) h_p = Mᵀ t̄ − (1/n) Σ R_iᵀ t_i`, a 3 × 3 system, in one pass.
//! - The refinement (the same residual, Jacobian `[armRh_i, −I]`) then only confirms the
//!   solution and gives its statistics, or reweights the rows under a robust loss.
//! - **Degenerate data, named**: fewer than 2 poses; every pose with the same orientation (the
//!   tip and the pivot cannot be separated); rotations about one axis only (a component of
//!   h_p along that axis moves the tip as `arm_p` does).
//! - The residual is the tip's position error in metres (arm kinematics and divot play);
//!   per-pose σ_i ([`Pivot::with_sigmas`], the CSV column `sigma`) weights it by `1/σ_i`.
//!
//! ```
//! use nalgebra::{Isometry3, Point3, Vector3};
//! use nlls_problems::pivot::Pivot;
//! use nlls_solvers::LevenbergMarquardt;
//! let (h_p, arm_p) = (Vector3::new(0.01, -0.02, 0.15), Vector3::new(0.5, 0.1, 0.05));
//! let poses: Vec<Isometry3<f64>> = (0..12)
//!     .map(|i| {
//!         let t = i as f64;
//!         let rot = Isometry3::rotation(Vector3::new(3.0 + 0.3 * t.sin(), 0.4 * t.cos(), 0.5 * t));
//!         // Place the hand so that its tip lands on arm_p.
//!         let tip = rot * Point3::from(h_p);
//!         Isometry3::from_parts((arm_p - tip.coords).into(), rot.rotation)
//!     })
//!     .collect();
//! let fit = Pivot::new(poses).unwrap().fit(&LevenbergMarquardt::default(), None).unwrap();
//! assert!((fit.estimate.h_p - h_p).norm() < 1e-9);
//! assert!((fit.estimate.arm_p - arm_p).norm() < 1e-9);
//! ```

use crate::geometry::{read_arm_pose, stored, stored_to_pose};
use crate::io::{DataError, MAX_MAGNITUDE, for_each_part_with_optional, is_usable, open};
use crate::module::{
    CandidateSet, Coordinates, DegenerateStart, Design, Example, Group, Guess, Input, InputData,
    InputKind, Module, ModuleOptions, Planning, Quantity, StdError, Unit, WithProblem, required,
    take_inputs,
    text::{mm, mm3},
    with_sigmas,
};
use crate::observability::{check_solution, common_axes, fmt_axis};
use crate::row_sigma::{SIGMA_COLUMN, inverse_sigmas, read_sigma, scale};
use crate::sampling::{Rng, Spec, Synthetic};
use crate::sums::add_row;
use crate::{Fit, FitError};
use nalgebra::{DMatrix, Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use nlls_solvers::{Covariance, Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
use std::path::Path;

/// A pose as `(armRh row-major, arm_t_h)`.
type StoredPose = ([f64; 9], [f64; 3]);

/// Arm poses `armTh` of a tool pivoting about a fixed point.
#[derive(Debug, Clone, PartialEq)]
pub struct Pivot {
    /// Per pose: `armRh` row-major (9) and `arm_t_h` (3).
    arm: Vec<StoredPose>,
    /// `1/σ_i` per pose, when the tip's noise is known per row.
    inverse_sigmas: Option<Vec<f64>>,
}

/// The tip offset and the pivot point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PivotEstimate {
    /// The tool tip in the hand frame, metres.
    pub h_p: Vector3<f64>,
    /// The pivot point in the arm base frame, metres.
    pub arm_p: Vector3<f64>,
}

impl Pivot {
    /// The CSV columns: `tx,ty,tz,qw,qx,qy,qz` (armTh as translation and quaternion, scalar
    /// first).
    pub const COLUMNS: [&'static str; 7] = ["tx", "ty", "tz", "qw", "qx", "qy", "qz"];

    /// Arm poses, at least one, all finite and within ±[`MAX_MAGNITUDE`]. Any iterator will
    /// do: the poses are converted as they come, so a caller with its own copy (a NumPy array)
    /// need not make another.
    pub fn new(arm_t_h: impl IntoIterator<Item = Isometry3<f64>>) -> Result<Self, DataError> {
        Self::from_stored(arm_t_h.into_iter().map(|p| stored(&p)).collect())
    }

    fn from_stored(arm: Vec<StoredPose>) -> Result<Self, DataError> {
        if arm.is_empty() {
            return Err(DataError::new("no arm poses"));
        }
        if let Some(i) = arm
            .iter()
            .position(|(r, t)| r.iter().chain(t).any(|&v| !is_usable(v)))
        {
            return Err(DataError::new(format!(
                "pose {i} is not finite or beyond ±{MAX_MAGNITUDE:e}"
            )));
        }
        Ok(Self {
            arm,
            inverse_sigmas: None,
        })
    }

    /// The poses with a noise standard deviation σ_i of each tip position (metres); the
    /// residual of pose i becomes `r_i/σ_i`. Every σ_i positive and finite.
    pub fn with_sigmas(mut self, sigmas: Vec<f64>) -> Result<Self, DataError> {
        self.inverse_sigmas = Some(inverse_sigmas(&sigmas, self.len())?);
        Ok(self)
    }

    /// `1/σ_i` per pose, if the poses carry their own noise.
    pub fn inverse_sigmas(&self) -> Option<&[f64]> {
        self.inverse_sigmas.as_deref()
    }

    /// Reads `tx,ty,tz,qw,qx,qy,qz[,sigma]` rows; quaternions are normalized, a zero or
    /// far-from-unit one is refused with its line.
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads the CSV format from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let (mut arm, mut sigmas) = (Vec::new(), Vec::new());
        let mut columns = [SIGMA_COLUMN; 8];
        columns[..7].copy_from_slice(&Self::COLUMNS);
        for_each_part_with_optional(
            reader,
            name,
            columns,
            7,
            |r, _| Ok((read_arm_pose(&r[..7])?, read_sigma(r[7])?)),
            |part: Vec<(StoredPose, Option<f64>)>| {
                arm.reserve(part.len());
                for (a, sigma) in part {
                    arm.push(a);
                    sigmas.extend(sigma);
                }
            },
        )?;
        let data = Self::from_stored(arm)?;
        if sigmas.is_empty() {
            Ok(data)
        } else {
            data.with_sigmas(sigmas)
        }
    }

    /// Number of arm poses.
    pub fn len(&self) -> usize {
        self.arm.len()
    }

    /// Always false: there is at least one pose.
    pub fn is_empty(&self) -> bool {
        self.arm.is_empty()
    }

    /// The arm poses `armTh`.
    pub fn arm_poses(&self) -> Vec<Isometry3<f64>> {
        self.arm.iter().map(|(r, t)| stored_to_pose(r, t)).collect()
    }

    /// Refuses poses that cannot separate the tip from the pivot, naming why.
    fn check_orientations(&self) -> Result<(), FitError> {
        self.moments().check()
    }

    /// One pass: Σ armRh, Σ (arm_t_h − t0) and Σ armRhᵀ (arm_t_h − t0), with the translations
    /// taken relative to the first pose's so that far-off poses keep their digits.
    fn moments(&self) -> Moments {
        let t0 = Vector3::from(self.arm[0].1);
        let (mut sum_r, mut sum_t, mut sum_rt) = ([0.0; 9], [0.0; 3], [0.0; 3]);
        for (r, t) in &self.arm {
            let t = [t[0] - t0.x, t[1] - t0.y, t[2] - t0.z];
            for (s, v) in sum_r.iter_mut().zip(r) {
                *s += v;
            }
            for l in 0..3 {
                sum_t[l] += t[l];
                sum_rt[l] += r[l] * t[0] + r[3 + l] * t[1] + r[6 + l] * t[2];
            }
        }
        Moments {
            n: self.len(),
            t0,
            sum_r: Matrix3::from_row_slice(&sum_r),
            sum_t: Vector3::from(sum_t),
            sum_rt: Vector3::from(sum_rt),
        }
    }

    /// The least-squares solution in closed form (the problem is linear; see the module docs).
    pub fn closed_form(&self) -> Result<PivotEstimate, FitError> {
        let m = self.moments();
        m.check()?;
        let n = m.n as f64;
        let (mean, t_mean) = (m.sum_r / n, m.sum_t / n);
        let s = Matrix3::identity() - mean.tr_mul(&mean);
        let h_p = s
            .cholesky()
            .ok_or_else(|| {
                FitError::Degenerate(
                    "the orientations do not separate the tip from the pivot".into(),
                )
            })?
            .solve(&(mean.tr_mul(&t_mean) - m.sum_rt / n));
        Ok(PivotEstimate {
            h_p,
            arm_p: m.t0 + mean * h_p + t_mean,
        })
    }

    /// The NLLS problem over `[h_p, arm_p]`.
    pub fn problem(&self) -> PivotProblem<'_> {
        PivotProblem {
            data: self,
            manifold: Euclidean::new(6),
        }
    }

    /// Fits the tip and the pivot: from `init` or the closed form, refined by `solver`.
    pub fn fit<S: Solver>(
        &self,
        solver: &S,
        init: Option<PivotEstimate>,
    ) -> Result<Fit<PivotEstimate>, FitError> {
        let start = match init {
            Some(e) => {
                self.check_orientations()?;
                e
            }
            None => self.closed_form()?,
        };
        let x0 = [
            start.h_p.x,
            start.h_p.y,
            start.h_p.z,
            start.arm_p.x,
            start.arm_p.y,
            start.arm_p.z,
        ];
        let solution = solver.solve(&self.problem(), &x0)?;
        let warnings = check_solution(&solution, &PIVOT_NAMES)?;
        let p = &solution.params;
        Ok(Fit {
            estimate: PivotEstimate {
                h_p: Vector3::new(p[0], p[1], p[2]),
                arm_p: Vector3::new(p[3], p[4], p[5]),
            },
            start,
            solution,
            warnings,
        })
    }
}

/// The sums of one pass over the poses.
struct Moments {
    n: usize,
    t0: Vector3<f64>,
    sum_r: Matrix3<f64>,
    sum_t: Vector3<f64>,
    sum_rt: Vector3<f64>,
}

impl Moments {
    /// Fewer than 2 poses, one orientation, or rotations about one axis are refused by name.
    fn check(&self) -> Result<(), FitError> {
        if self.n < 2 {
            return Err(FitError::Degenerate(format!(
                "{} arm pose: a pivot calibration needs poses rotated about at least two axes",
                self.n
            )));
        }
        let free = common_axes(&self.sum_r, self.n);
        match free.len() {
            0 => Ok(()),
            3 => Err(FitError::Degenerate(
                "every pose has the same orientation: the tip offset h_p and the pivot arm_p cannot be separated; tilt the tool about two axes".into(),
            )),
            _ => Err(FitError::Degenerate(format!(
                "the tool rotates only about one axis ({} in the hand frame): h_p along that axis cannot be told from arm_p; tilt it about a second axis",
                fmt_axis(&free[0])
            ))),
        }
    }
}

/// [`Pivot`] as an nlls problem: per pose the 3-vector `armRh · h_p + arm_t_h − arm_p`,
/// parameters `[h_p, arm_p]`.
#[derive(Debug, Clone)]
pub struct PivotProblem<'a> {
    data: &'a Pivot,
    manifold: Euclidean,
}

impl Problem for PivotProblem<'_> {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.manifold
    }
    fn num_blocks(&self) -> usize {
        self.data.len()
    }
    fn block_size(&self) -> usize {
        3
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let (rot, t) = &self.data.arm[i];
        let s = scale(self.data.inverse_sigmas(), i);
        for k in 0..3 {
            r[k] = (x[0] * rot[3 * k] + x[1] * rot[3 * k + 1] + x[2] * rot[3 * k + 2] + t[k]
                - x[3 + k])
                * s;
        }
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let (rot, t) = &self.data.arm[i];
        let s = scale(self.data.inverse_sigmas(), i);
        for k in 0..3 {
            let row = &rot[3 * k..3 * k + 3];
            r[k] = (row[0] * x[0] + row[1] * x[1] + row[2] * x[2] + t[k] - x[3 + k]) * s;
            // ∂r_k/∂h_p = row k of armRh, ∂r_k/∂arm_p = −e_k.
            let jk = &mut j[6 * k..6 * k + 6];
            jk.fill(0.0);
            jk[..3].copy_from_slice(&[row[0] * s, row[1] * s, row[2] * s]);
            jk[3 + k] = -s;
        }
        Ok(())
    }
    /// `JᵀJ` is `[Σw I, −Σw Rᵀ; −Σw R, Σw I]`: one pass summing the rotations.
    fn has_normal_equations(&self) -> bool {
        true
    }
    fn normal_equations(
        &self,
        x: &[f64],
        blocks: std::ops::Range<usize>,
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Option<Result<f64, EvalError>> {
        let (first, arm) = (blocks.start, &self.data.arm[blocks]);
        let (s, cost) = match self.data.inverse_sigmas() {
            None => row_sums(arm, x, squared_norms, |_| 1.0),
            Some(s) => row_sums(arm, x, squared_norms, |k| s[first + k] * s[first + k]),
        };
        let (sum_r, wsum) = (&s[..9], s[15]);
        h.fill(0.0);
        for a in 0..3 {
            h[6 * a + a] = wsum;
            h[6 * (3 + a) + 3 + a] = wsum;
            for l in 0..3 {
                // H[h_l][arm_a] = −Σ w R[a][l], and its transpose.
                h[6 * l + 3 + a] = -sum_r[3 * a + l];
                h[6 * (3 + a) + l] = -sum_r[3 * a + l];
            }
        }
        g.copy_from_slice(&s[9..15]);
        Some(Ok(0.5 * cost))
    }
}

/// The sums of the pivot's normal equations over `arm` (see
/// [`PivotProblem::normal_equations`]): `Σ w armRh` (9, row-major), `Jᵀr` (6) and `Σ w`, and
/// the cost `Σ w ‖r‖²`, each row's `w ‖r‖²` written to `squared_norms`. The sums are one array
/// ([`add_row`]); `weight` is a closure, so that the unweighted case compiles without its
/// multiplications.
#[inline(always)]
fn row_sums(
    arm: &[StoredPose],
    x: &[f64],
    squared_norms: &mut [f64],
    weight: impl Fn(usize) -> f64,
) -> ([f64; 16], f64) {
    let (h_p, arm_p) = ([x[0], x[1], x[2]], [x[3], x[4], x[5]]);
    let (mut s, mut cost) = ([0.0; 16], 0.0);
    for (k, ((rot, t), norm)) in arm.iter().zip(squared_norms).enumerate() {
        let w = weight(k);
        let mut r = [0.0; 3];
        for a in 0..3 {
            r[a] = rot[3 * a] * h_p[0] + rot[3 * a + 1] * h_p[1] + rot[3 * a + 2] * h_p[2] + t[a]
                - arm_p[a];
        }
        *norm = w * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
        cost += *norm;
        let mut row = [0.0; 16];
        for (v, e) in row.iter_mut().zip(rot) {
            *v = w * e;
        }
        for l in 0..3 {
            // Jᵀr: armRhᵀ r for h_p, −r for arm_p.
            row[9 + l] = w * (rot[l] * r[0] + rot[3 + l] * r[1] + rot[6 + l] * r[2]);
            row[12 + l] = -(w * r[l]);
        }
        row[15] = w;
        add_row(&mut s, row);
    }
    (s, cost)
}

/// Coordinates of a pivot calibration.
pub const PIVOT_NAMES: [&str; 6] = ["h_p x", "h_p y", "h_p z", "arm_p x", "arm_p y", "arm_p z"];

impl Pivot {
    /// Arm poses of a tool pivoting about a fixed point: the tool pointing down, tilted by up to
    /// `spec.max_tilt_deg` about a random horizontal axis and turned by up to ±90° about its own
    /// axis; a tip offset of 10–25 cm along the tool and up to 2 cm across, a pivot point in
    /// front of the arm. The tip position gets noise `spec.sigma` per axis; outliers are off by
    /// 5–30 mm (the tip slipped in the divot).
    pub fn synthetic(seed: u64, spec: Spec) -> Synthetic<Self, PivotEstimate> {
        let mut g = Rng::new(seed);
        let h_p = Vector3::new(
            g.uniform(-0.02, 0.02),
            g.uniform(-0.02, 0.02),
            g.uniform(0.1, 0.25),
        );
        let arm_p = Vector3::new(
            g.uniform(0.3, 0.7),
            g.uniform(-0.3, 0.3),
            g.uniform(0.0, 0.2),
        );
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let (mut poses, mut bad) = (Vec::new(), Vec::new());
        for i in 0..spec.n {
            let phi = g.uniform(0.0, std::f64::consts::TAU);
            let axis = nalgebra::Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0));
            let tilt = UnitQuaternion::from_axis_angle(
                &axis,
                g.uniform(0.0, spec.max_tilt_deg.to_radians()),
            );
            let spin = UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                g.uniform(-1.0, 1.0) * std::f64::consts::FRAC_PI_2,
            );
            let rotation = tilt * down * spin;
            let mut tip = arm_p + g.gauss3(spec.sigma);
            if g.chance(spec.outliers) {
                tip += g.axis().into_inner() * g.uniform(0.005, 0.03);
                bad.push(i);
            }
            // armTh · h_p = tip: the hand's origin sits at tip − armRh · h_p.
            let t = tip - rotation * h_p;
            poses.push(Isometry3::from_parts(Translation3::from(t), rotation));
        }
        Synthetic {
            data: Self::new(poses).expect("finite"),
            truth: PivotEstimate { h_p, arm_p },
            outlier_rows: bad,
        }
    }
}

impl Module for Pivot {
    type Estimate = PivotEstimate;
    const NAME: &'static str = "pivot";
    const ABOUT: &'static str = "`armTh · h_p = arm_p`, a tool's tip and its pivot point (columns tx,ty,tz,qw,qx,qy,qz, optionally sigma).";
    const FILE_COLUMNS: &'static [&'static str] = &Self::COLUMNS;
    const INPUTS: &'static [Input] = &[Input {
        name: "arm_T_h",
        kind: InputKind::Poses,
    }];
    const PLANNING: Planning = Planning::Poses;

    fn with_row_sigmas(self, sigmas: Vec<f64>) -> Result<Self, DataError> {
        self.with_sigmas(sigmas)
    }
    fn rows(&self) -> usize {
        self.len()
    }
    fn row_inverse_sigmas(&self) -> Option<&[f64]> {
        self.inverse_sigmas()
    }
    fn read<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        Self::from_reader(reader, name)
    }
    fn from_inputs(inputs: Vec<InputData>) -> Result<Self, DataError> {
        let [poses] = take_inputs(inputs)?;
        Self::new(poses.into_poses()?)
    }
    fn coordinates(_: &ModuleOptions) -> Coordinates {
        Coordinates::from_lists(
            &["h_p.x", "h_p.y", "h_p.z", "arm_p.x", "arm_p.y", "arm_p.z"],
            &["m"; 6],
            "the coordinates themselves",
        )
    }
    fn direction_names(_: &ModuleOptions) -> &'static [&'static str] {
        &PIVOT_NAMES
    }
    fn groups(_: &ModuleOptions) -> Vec<Group> {
        vec![
            Group::new("h_p", 0..3, Unit::Metre),
            Group::new("arm_p", 3..6, Unit::Metre),
        ]
    }
    fn guess(guess: &dyn Guess, _: &ModuleOptions) -> Result<PivotEstimate, String> {
        Ok(PivotEstimate {
            h_p: required(guess.vector3("h_p")?, "h_p")?,
            arm_p: required(guess.vector3("arm_p")?, "arm_p")?,
        })
    }
    fn start(&self, _: &ModuleOptions) -> Result<PivotEstimate, FitError> {
        self.closed_form()
    }
    fn fit_module<S: Solver>(
        &self,
        solver: &S,
        start: Option<PivotEstimate>,
        _: &ModuleOptions,
    ) -> Result<Fit<PivotEstimate>, FitError> {
        self.fit(solver, start)
    }
    fn with_problem<F: WithProblem>(
        &self,
        e: &PivotEstimate,
        _: &ModuleOptions,
        f: F,
    ) -> Result<F::Output, DataError> {
        let (h, a) = (e.h_p, e.arm_p);
        Ok(f.call(&self.problem(), &[h.x, h.y, h.z, a.x, a.y, a.z]))
    }
    fn values(e: &PivotEstimate, _: &ModuleOptions) -> Vec<(&'static str, Quantity)> {
        vec![
            ("h_p", Quantity::Vector(e.h_p.as_slice().to_vec())),
            ("arm_p", Quantity::Vector(e.arm_p.as_slice().to_vec())),
        ]
    }
    fn std_errors(_: &PivotEstimate, cov: &Covariance, _: &ModuleOptions) -> Vec<StdError> {
        let se = cov.std_errors();
        vec![
            StdError::vector("h_p", "h_p", &se[..3]),
            StdError::vector("arm_p", "arm_p", &se[3..6]),
        ]
    }
    fn summary(e: &PivotEstimate, se: Option<&[StdError]>, _: &ModuleOptions) -> String {
        let mut out = format!(
            "pivot armTh · h_p = arm_p\n  h_p (tip, hand)    {}\n  arm_p (pivot)      {}\n",
            mm(&e.h_p),
            mm(&e.arm_p)
        );
        if let Some([h_p, arm_p]) = se {
            out.push_str(&format!(
                "\nstandard errors\n  h_p                {}\n  arm_p              {}\n",
                mm3(&h_p.values),
                mm3(&arm_p.values)
            ));
        }
        out
    }
    fn fix_advice(_: &ModuleOptions) -> &'static str {
        "a pose with the tool rotated about another axis through the pivot"
    }
    fn degenerate_start(
        &self,
        _: &ModuleOptions,
    ) -> Option<Result<DegenerateStart<PivotEstimate>, FitError>> {
        Some(degenerate_start(self))
    }
    fn candidate_pool(&self) -> CandidateSet {
        CandidateSet::Poses(self.arm_poses())
    }
    fn design(
        &self,
        e: &PivotEstimate,
        candidates: &CandidateSet,
        sigmas: Option<Vec<f64>>,
        _: &ModuleOptions,
    ) -> Result<Design, FitError> {
        design(
            self,
            e,
            candidates.poses("pivot candidates are arm poses")?,
            sigmas,
        )
    }

    fn examples() -> Vec<Example> {
        let s = Self::synthetic(1, Spec::new(30).with_max_tilt_deg(30.0));
        vec![Example::timed("pivot, synthetic", || {
            let fit = s.data.fit(&LevenbergMarquardt::default(), None)?;
            let se = fit
                .solution
                .covariance
                .map(|c| c.std_errors())
                .unwrap_or(vec![f64::NAN; 6]);
            Ok::<_, FitError>(format!(
                "30 poses tilted up to 30°, 1 mm noise: tip h_p error {:.3} mm (σ up to {:.3} mm), pivot arm_p error {:.3} mm",
                (fit.estimate.h_p - s.truth.h_p).norm() * 1e3,
                se[..3].iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
                (fit.estimate.arm_p - s.truth.arm_p).norm() * 1e3
            ))
        })]
    }
}

// Planning: the design of candidate measurements, and a start for data the fit refuses.

/// Pivot `armTh · h_p = arm_p`: candidate arm poses (the residual has no measured value).
pub fn design(
    data: &Pivot,
    estimate: &PivotEstimate,
    arm_t_h: &[Isometry3<f64>],
    sigmas: Option<Vec<f64>>,
) -> Result<Design, FitError> {
    let candidates = with_sigmas(
        Pivot::new(arm_t_h.iter().copied()),
        sigmas,
        Pivot::with_sigmas,
    )?;
    let (h, a) = (estimate.h_p, estimate.arm_p);
    let x = [h.x, h.y, h.z, a.x, a.y, a.z];
    Design::new(&data.problem(), &candidates.problem(), &x)
}

/// A pivot calibration from poses that all share one orientation or rotate about one axis,
/// which the fit refuses: the minimum-norm least-squares solution of the linear equations
/// `armRh_i · h_p − arm_p = −arm_t_h_i` (SVD), which moves nothing along what the data leave
/// free (the tip along the rotation axis, with the pivot following).
pub fn degenerate_start(data: &Pivot) -> Result<DegenerateStart<PivotEstimate>, FitError> {
    let poses = data.arm_poses();
    let Some(first) = poses.first() else {
        return Err(FitError::Degenerate("no poses to plan from".into()));
    };
    // Translations relative to the first pose's, so that far-off poses keep their digits.
    let t0 = first.translation.vector;
    let mut a = DMatrix::<f64>::zeros(3 * poses.len(), 6);
    let mut b = nalgebra::DVector::<f64>::zeros(3 * poses.len());
    for (i, pose) in poses.iter().enumerate() {
        let r = pose.rotation.to_rotation_matrix();
        let t = pose.translation.vector - t0;
        for row in 0..3 {
            for col in 0..3 {
                a[(3 * i + row, col)] = r[(row, col)];
            }
            a[(3 * i + row, 3 + row)] = -1.0;
            b[3 * i + row] = -t[row];
        }
    }
    let svd = a.svd(true, true);
    let tol = 1e-10 * svd.singular_values.max();
    let x = svd
        .solve(&b, tol)
        .map_err(|e| FitError::Degenerate(format!("the pivot equations cannot be solved: {e}")))?;
    let e = PivotEstimate {
        h_p: Vector3::new(x[0], x[1], x[2]),
        arm_p: Vector3::new(x[3], x[4], x[5]) + t0,
    };
    let params = [e.h_p.x, e.h_p.y, e.h_p.z, e.arm_p.x, e.arm_p.y, e.arm_p.z];
    DegenerateStart::at(&data.problem(), &params, e)
}
