//! Hand-eye calibration, camera fixed, marker on the hand: `c_p = cTarm · armTh · h_p`.
//!
//! Per arm pose the arm's kinematics give `armTh` and the camera measures the marker `c_p`.
//!
//! - **ver.1** (`h_p` known): `arm_p = armTh · h_p` is known, so it is a registration
//!   `c_p = cTarm · arm_p`: the closed-form start (or the lecture's linear one, 12 unknowns,
//!   rotation projected, via [`HandEye::registration_v1`]), then Newton with `f(q) = cTarm · T(q) · armTh · h_p − c_p`, columns `cRarm e_x, cRarm e_y,
//!   cRarm e_z, cRarm (e_i × arm_p)`.
//! - **ver.2** (`h_p` unknown, 9 unknowns): the same iteration with 3 more columns
//!   `∂f/∂h_p = cRarm · armRh`. The start needs no guess: `cRarm · armRh · h_p =
//!   (h_pᵀ ⊗ cRarm) vec(armRh)`, so with `M = h_pᵀ ⊗ cRarm` (27 unknowns), `cRarm` (9) and `d`
//!   (3) the model `c_p = M vec(armRh) + cRarm · arm_t_h + d` is linear in 39 unknowns; solve
//!   by least squares, project cRarm to a rotation, recover `h_p` from M, then refine.
//! - Per-pose noise σ_i ([`HandEye::with_sigmas`], the CSV column `sigma`) weights both
//!   versions' residuals by `1/σ_i`; the starts are unweighted.
//!
//! ```
//! use nalgebra::{Isometry3, Point3, Vector3};
//! use nlls_problems::hand_eye::HandEye;
//! use nlls_solvers::LevenbergMarquardt;
//! let c_t_arm = Isometry3::new(Vector3::new(0.5, -0.1, 1.2), Vector3::new(2.0, 0.3, -0.4));
//! let h_p = Vector3::new(0.02, -0.03, 0.12);
//! let arm_t_h: Vec<Isometry3<f64>> = (0..30)
//!     .map(|i| { let t = i as f64; Isometry3::new(Vector3::new(0.4 + 0.01 * t, 0.1 * t.sin(), 0.3 + 0.05 * t.cos()), Vector3::new(3.0 + 0.3 * t.sin(), 0.4 * t.cos(), 0.2 * t)) })
//!     .collect();
//! let c_p: Vec<[f64; 3]> = arm_t_h.iter().map(|a| { let p = c_t_arm * a * Point3::from(h_p); [p.x, p.y, p.z] }).collect();
//! let data = HandEye::new(arm_t_h, c_p).unwrap();
//! let fit = data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
//! assert!((fit.estimate.h_p - h_p).norm() < 1e-9);
//! ```

use crate::geometry::{
    Se3, Se3Update, nearest_rotation, params_to_pose, pose_to_params, read_arm_pose, rotate,
    stored, stored_to_pose,
};
use crate::io::{DataError, MAX_MAGNITUDE, for_each_part_with_optional, is_usable, open};
use crate::module::{
    CandidateSet, Coordinates, DegenerateStart, Design, Example, Group, Guess, Input, InputData,
    InputKind, Module, ModuleOptions, Planning, Quantity, StdError, Unit, WithProblem, required,
    take_inputs,
    text::{mm, pose_lines, pose_std_error_lines},
    with_sigmas,
};
use crate::observability::{POSE_NAMES, check_solution, common_axes, fmt_axis};
use crate::registration::{
    Moments, Pairs, PoseMoments, Registration, fit_pairs, pose_moments_row, rotate_transposed,
    write_pose_columns, write_pose_normal_equations,
};
use crate::row_sigma::{SIGMA_COLUMN, inverse_sigmas, read_sigma, scale, weight};
use crate::sampling::{Rng, Spec, Synthetic};
use crate::sums::add_row;
use crate::{Fit, FitError};
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3,
};
use nlls_solvers::{Covariance, Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
use std::path::Path;

/// MoveIt Calibration's eye-to-hand test samples (BSD-3-Clause, data/real/LICENSE.moveit_calibration).
const MOVEIT_CSV: &str = include_str!("../../data/real/moveit_eye_to_hand.csv");
/// The camera position in the arm base frame that MoveIt's test expects (metres).
const MOVEIT_CAMERA: [f64; 3] = [0.659, -0.249, 0.830];

/// Arm poses `armTh` with the marker measured by the camera `c_p`.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEye {
    /// Per pose: `armRh` row-major (9) and `arm_t_h` (3).
    arm: Vec<([f64; 9], [f64; 3])>,
    c_p: Vec<[f64; 3]>,
    /// `1/σ_i` per pose, when the measurements' noise is known per row.
    inverse_sigmas: Option<Vec<f64>>,
}

/// The ver.2 unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEyeEstimate {
    /// The camera pose of the arm base frame.
    pub c_t_arm: Isometry3<f64>,
    /// The marker in the hand frame.
    pub h_p: Vector3<f64>,
}

impl HandEye {
    /// The CSV columns: `tx,ty,tz,qw,qx,qy,qz,cx,cy,cz` (armTh as translation and quaternion,
    /// scalar first; then c_p).
    pub const COLUMNS: [&'static str; 10] =
        ["tx", "ty", "tz", "qw", "qx", "qy", "qz", "cx", "cy", "cz"];

    /// Poses and measurements; the same number of each, at least one, all finite and within
    /// ±[`MAX_MAGNITUDE`]. Any iterator of poses will do: they are converted as they come, so
    /// a caller with its own copy (a NumPy array) need not make another.
    pub fn new(
        arm_t_h: impl IntoIterator<Item = Isometry3<f64>>,
        c_p: Vec<[f64; 3]>,
    ) -> Result<Self, DataError> {
        let arm: Vec<([f64; 9], [f64; 3])> = arm_t_h.into_iter().map(|p| stored(&p)).collect();
        if arm.len() != c_p.len() {
            return Err(DataError::new(format!(
                "{} arm poses but {} camera points",
                arm.len(),
                c_p.len()
            )));
        }
        if c_p.is_empty() {
            return Err(DataError::new("no arm poses"));
        }
        if let Some(i) = (0..c_p.len()).find(|&i| {
            c_p[i]
                .iter()
                .chain(&arm[i].0)
                .chain(&arm[i].1)
                .any(|&v| !is_usable(v))
        }) {
            return Err(DataError::new(format!(
                "pose {i} is not finite or beyond ±{MAX_MAGNITUDE:e}"
            )));
        }
        Ok(Self {
            arm,
            c_p,
            inverse_sigmas: None,
        })
    }

    /// The poses with a noise standard deviation σ_i of each measured `c_p` (metres); the
    /// residual of pose i becomes `r_i/σ_i`. Every σ_i positive and finite.
    pub fn with_sigmas(mut self, sigmas: Vec<f64>) -> Result<Self, DataError> {
        self.inverse_sigmas = Some(inverse_sigmas(&sigmas, self.len())?);
        Ok(self)
    }

    /// `1/σ_i` per pose, if the poses carry their own noise.
    pub fn inverse_sigmas(&self) -> Option<&[f64]> {
        self.inverse_sigmas.as_deref()
    }

    /// Reads the CSV format (`sigma` optional: see [`Self::with_sigmas`]); quaternions are normalized, a zero or far-from-unit one is an error.
    /// Streams: the rows go straight into the stored form.
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads the CSV format from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let (mut arm, mut c_p, mut sigmas) = (Vec::new(), Vec::new(), Vec::new());
        let convert = |r: [f64; 11], _line: usize| {
            let arm = read_arm_pose(&r[..7])?;
            Ok((arm, [r[7], r[8], r[9]], read_sigma(r[10])?))
        };
        let mut columns = [SIGMA_COLUMN; 11];
        columns[..10].copy_from_slice(&Self::COLUMNS);
        for_each_part_with_optional(reader, name, columns, 10, convert, |part| {
            arm.reserve(part.len());
            c_p.reserve(part.len());
            for (a, c, sigma) in part {
                arm.push(a);
                c_p.push(c);
                sigmas.extend(sigma);
            }
        })?;
        let data = Self {
            arm,
            c_p,
            inverse_sigmas: None,
        };
        if sigmas.is_empty() {
            Ok(data)
        } else {
            data.with_sigmas(sigmas)
        }
    }

    /// Number of arm poses.
    pub fn len(&self) -> usize {
        self.c_p.len()
    }

    /// Always false: there is at least one pose.
    pub fn is_empty(&self) -> bool {
        self.c_p.is_empty()
    }

    /// The arm poses `armTh`.
    pub fn arm_poses(&self) -> Vec<Isometry3<f64>> {
        self.arm.iter().map(|(r, t)| stored_to_pose(r, t)).collect()
    }

    /// The measured marker positions `c_p`.
    pub fn camera_points(&self) -> &[[f64; 3]] {
        &self.c_p
    }

    /// `arm_p = armTh · h_p` for every pose.
    pub fn arm_points(&self, h_p: &Vector3<f64>) -> Vec<[f64; 3]> {
        self.arm
            .iter()
            .map(|(r, t)| {
                let p = rotate(r, &[h_p.x, h_p.y, h_p.z]);
                [p[0] + t[0], p[1] + t[1], p[2] + t[2]]
            })
            .collect()
    }

    /// ver.1 as the registration it is: `c_p = cTarm · arm_p` with `arm_p = armTh · h_p` known.
    pub fn registration_v1(&self, h_p: Vector3<f64>) -> Result<Registration, DataError> {
        let reg = Registration::new(self.c_p.clone(), self.arm_points(&h_p))?;
        match &self.inverse_sigmas {
            Some(s) => reg.with_sigmas(s.iter().map(|v| 1.0 / v).collect()),
            None => Ok(reg),
        }
    }

    /// ver.1: `cTarm` with the marker offset `h_p` known; from `init` or the closed-form
    /// registration start, refined by Newton on `c_p = cTarm · arm_p`.
    pub fn fit_v1<S: Solver>(
        &self,
        h_p: Vector3<f64>,
        solver: &S,
        init: Option<Isometry3<f64>>,
    ) -> Result<Fit<Isometry3<f64>>, FitError> {
        // Without a guess the registration's closed form (Kabsch) starts at the minimum; the
        // lecture's linear solution is `self.registration_v1(h_p)?.linear()`. The measured
        // points are used in place, not copied.
        if !(h_p.iter().all(|v| v.is_finite())) {
            return Err(FitError::Data(DataError::new(
                "the marker offset h_p is not finite",
            )));
        }
        // arm_p = armTh · h_p is made in the moments pass, not in a pass of its own.
        let mut arm_p = Vec::with_capacity(self.len());
        let hp = [h_p.x, h_p.y, h_p.z];
        let pairs = self.c_p.iter().zip(&self.arm).map(|(c, (r, t))| {
            let q = rotate(r, &hp);
            let p = [q[0] + t[0], q[1] + t[1], q[2] + t[2]];
            arm_p.push(p);
            (*c, p)
        });
        let moments = Moments::of_pairs(pairs);
        let pairs = Pairs {
            a: &self.c_p,
            b: &arm_p,
            inverse_sigmas: self.inverse_sigmas(),
        };
        fit_pairs(pairs, moments, solver, init)
    }

    /// ver.2 problem (for benches and custom solves).
    pub fn problem_v2(&self, update: Se3Update) -> HandEyeV2Problem<'_> {
        HandEyeV2Problem {
            data: self,
            manifold: (Se3::new(update), Euclidean::new(3)),
        }
    }

    /// ver.2: `cTarm` and `h_p`, from `init` or the 39-unknown linear start.
    pub fn fit_v2<S: Solver>(
        &self,
        solver: &S,
        init: Option<HandEyeEstimate>,
    ) -> Result<Fit<HandEyeEstimate>, FitError> {
        self.check_orientations()?;
        let start = match init {
            Some(e) => e,
            None => self.linear_v2()?,
        };
        let problem = self.problem_v2(Se3Update::Lecture);
        let solution = solver.solve(&problem, &estimate_to_params(&start))?;
        let warnings = check_solution(&solution, &HAND_EYE_V2_NAMES)?;
        Ok(Fit {
            estimate: params_to_estimate(&solution.params),
            start,
            solution,
            warnings,
        })
    }

    /// ver.2 needs the hand to rotate about at least two axes: `c_p` depends on h_p through
    /// `armRh · h_p`, so a direction `a` with `armRh_i a` the same for every pose (all
    /// rotations about `a`) moves the marker exactly as the camera translation does.
    fn check_orientations(&self) -> Result<(), FitError> {
        if self.len() < 3 {
            return Err(FitError::Degenerate(format!(
                "{} arm poses for 9 unknowns: ver.2 needs at least 3 poses with the hand rotated about two axes",
                self.len()
            )));
        }
        let mut sum = [0.0; 9];
        for (r, _) in &self.arm {
            for (s, v) in sum.iter_mut().zip(r) {
                *s += v;
            }
        }
        let free = common_axes(&Matrix3::from_row_slice(&sum), self.len());
        match free.len() {
            0 => Ok(()),
            3 => Err(FitError::Degenerate(
                "every pose has the same hand orientation: h_p and the camera translation cannot be separated".into(),
            )),
            _ => Err(FitError::Degenerate(format!(
                "the hand rotates only about one axis ({} in the hand frame): h_p along that axis cannot be determined",
                fmt_axis(&free[0])
            ))),
        }
    }

    /// The ver.2 linear start: 39 unknowns `(vec M, cRarm, d)` by least squares.
    pub fn linear_v2(&self) -> Result<HandEyeEstimate, FitError> {
        const U: usize = 39;
        if self.len() < 3 {
            return Err(FitError::Degenerate(format!(
                "{} arm poses; ver.2 has 9 unknowns and needs at least 3 poses",
                self.len()
            )));
        }
        // Unknown layout: M (3×9, row-major: M[k][3j + l] multiplies armRh[l][j]), cRarm
        // (3×3 row-major), d (3). Row k of c_p: Σ_{j,l} M[k][3j+l] armR[l][j] + Σ_l cR[k][l] t_l + d_k.
        // Every row k has the same 13 coefficients a = (armRhᵀ, arm_t_h, 1) on its own 13
        // unknowns z_k = (M[k], cRarm[k], d_k), so the 39×39 normal matrix is I₃ ⊗ G with
        // G = Σ a aᵀ: one 13×13 Gram matrix and three right-hand sides, 12× fewer products per
        // pose than the stacked system, and the same solution.
        const A: usize = 13;
        let mut g = [[0.0; A]; A];
        let mut rhs = [[0.0; 3]; A];
        for ((r, t), c) in self.arm.iter().zip(&self.c_p) {
            let a = [
                r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8], t[0], t[1], t[2], 1.0,
            ];
            for i in 0..A {
                for j in i..A {
                    g[i][j] += a[i] * a[j];
                }
                for k in 0..3 {
                    rhs[i][k] += a[i] * c[k];
                }
            }
        }
        let g = DMatrix::<f64>::from_fn(A, A, |i, j| g[i.min(j)][i.max(j)]);
        let rhs = DMatrix::<f64>::from_fn(A, 3, |i, k| rhs[i][k]);
        // Truncated pseudo-inverse: directions the data leave free (e.g. arm translations in
        // one plane confound cRarm·arm_t with d) get no component instead of an error.
        let svd = g.svd(true, true);
        let smax = svd.singular_values.max();
        if !(smax > 0.0 && smax.is_finite()) {
            return Err(FitError::Degenerate(
                "the arm poses and measurements carry no information".into(),
            ));
        }
        let zk = svd
            .solve(&rhs, 1e-12 * smax)
            .map_err(|e| FitError::Degenerate(e.to_string()))?;
        let mut z = DVector::<f64>::zeros(U);
        for k in 0..3 {
            for i in 0..9 {
                z[9 * k + i] = zk[(i, k)];
            }
            for l in 0..3 {
                z[27 + 3 * k + l] = zk[(9 + l, k)];
            }
            z[36 + k] = zk[(12, k)];
        }
        // Candidate 1: cRarm from its own 9 unknowns, h_p,j = tr(cRarmᵀ M_j) / 3.
        let c_r1 = nearest_rotation(&Matrix3::from_fn(|k, l| z[27 + 3 * k + l]));
        let r1 = c_r1.to_rotation_matrix();
        let h1 = Vector3::from_fn(|j, _| (r1.matrix().transpose() * m_block(&z, j)).trace() / 3.0);
        let mut best = self.with_translation(c_r1, h1);
        // Candidate 2: [vec M_0, vec M_1, vec M_2] = vec(cRarm) h_pᵀ is rank one; its leading
        // singular pair gives both, whatever the translations do.
        let big = nalgebra::SMatrix::<f64, 9, 3>::from_fn(|r, j| z[(r / 3) * 9 + 3 * j + r % 3]);
        let f = big.svd(true, true);
        if let (Some(u), Some(vt)) = (f.u, f.v_t) {
            let i = f.singular_values.imax();
            let mut c = Matrix3::from_fn(|k, l| u[(3 * k + l, i)]);
            let mut v = Vector3::new(vt[(i, 0)], vt[(i, 1)], vt[(i, 2)]);
            if c.determinant() < 0.0 {
                c = -c;
                v = -v;
            }
            // ‖vec(cRarm)‖ = √3, so σ u vᵀ = (√3 u) h_pᵀ.
            let h2 = v * f.singular_values[i] / 3f64.sqrt();
            let cand = self.with_translation(nearest_rotation(&c), h2);
            if cand.1 < best.1 {
                best = cand;
            }
        }
        if !best.1.is_finite() {
            return Err(FitError::Degenerate(
                "the ver.2 linear start is not finite".into(),
            ));
        }
        Ok(best.0)
    }

    /// The estimate with rotation `c_r` and marker `h_p` and the best translation for them,
    /// with its sum of squared residuals.
    fn with_translation(
        &self,
        c_r: UnitQuaternion<f64>,
        h_p: Vector3<f64>,
    ) -> (HandEyeEstimate, f64) {
        // One pass for the mean of c_p − cRarm·arm_p and one for the cost, without buffers.
        let arm_p = |(r, t): &([f64; 9], [f64; 3])| {
            let p = rotate(r, &[h_p.x, h_p.y, h_p.z]);
            Vector3::new(p[0] + t[0], p[1] + t[1], p[2] + t[2])
        };
        let mut t = Vector3::zeros();
        for (a, c) in self.arm.iter().zip(&self.c_p) {
            t += Vector3::from(*c) - c_r * arm_p(a);
        }
        t /= self.len() as f64;
        let cost = self
            .arm
            .iter()
            .zip(&self.c_p)
            .map(|(a, c)| (c_r * arm_p(a) + t - Vector3::from(*c)).norm_squared())
            .sum();
        let e = HandEyeEstimate {
            c_t_arm: Isometry3::from_parts(Translation3::from(t), c_r),
            h_p,
        };
        (e, cost)
    }

    /// Residual norms ‖cTarm · armTh · h_p − c_p‖ of every pose for an estimate.
    pub fn residual_norms(&self, e: &HandEyeEstimate) -> Vec<f64> {
        self.arm_points(&e.h_p)
            .iter()
            .zip(&self.c_p)
            .map(|(a, c)| (e.c_t_arm * Point3::from(*a) - Point3::from(*c)).norm())
            .collect()
    }
}

/// Block `M_j` (3×3) of the linear start's unknowns.
fn m_block(z: &DVector<f64>, j: usize) -> Matrix3<f64> {
    Matrix3::from_fn(|k, l| z[k * 9 + 3 * j + l])
}

/// The 15 stored numbers of a ver.2 estimate: the pose's 12, then `h_p`.
pub fn estimate_to_params(e: &HandEyeEstimate) -> Vec<f64> {
    let mut x = pose_to_params(&e.c_t_arm).to_vec();
    x.extend_from_slice(e.h_p.as_slice());
    x
}

/// The ver.2 estimate of 15 stored numbers.
pub fn params_to_estimate(x: &[f64]) -> HandEyeEstimate {
    HandEyeEstimate {
        c_t_arm: params_to_pose(&x[..12]),
        h_p: Vector3::new(x[12], x[13], x[14]),
    }
}

/// ver.2 as an nlls problem: `r = cTarm · (armRh h_p + arm_t_h) − c_p`; unknowns cTarm (6) and
/// h_p (3).
#[derive(Debug, Clone)]
pub struct HandEyeV2Problem<'a> {
    data: &'a HandEye,
    manifold: (Se3, Euclidean),
}

impl Problem for HandEyeV2Problem<'_> {
    type Manifold = (Se3, Euclidean);
    fn manifold(&self) -> &(Se3, Euclidean) {
        &self.manifold
    }
    fn num_blocks(&self) -> usize {
        self.data.len()
    }
    fn block_size(&self) -> usize {
        3
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let (ar, at) = &self.data.arm[i];
        let h = [x[12], x[13], x[14]];
        let arm_p: [D; 3] = std::array::from_fn(|k| {
            h[0] * ar[3 * k] + h[1] * ar[3 * k + 1] + h[2] * ar[3 * k + 2] + at[k]
        });
        let rm = &x[3..12];
        let s = scale(self.data.inverse_sigmas(), i);
        for k in 0..3 {
            r[k] =
                (rm[3 * k] * arm_p[0] + rm[3 * k + 1] * arm_p[1] + rm[3 * k + 2] * arm_p[2] + x[k]
                    - self.data.c_p[i][k])
                    * s;
        }
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    #[inline]
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let (ar, at) = &self.data.arm[i];
        let rm = &x[3..12];
        let h = [x[12], x[13], x[14]];
        let hp = rotate(ar, &h);
        let arm_p = [hp[0] + at[0], hp[1] + at[1], hp[2] + at[2]];
        let p = rotate(rm, &arm_p);
        let s = scale(self.data.inverse_sigmas(), i);
        for k in 0..3 {
            r[k] = (p[k] + x[k] - self.data.c_p[i][k]) * s;
        }
        write_pose_columns(rm, &arm_p, j, 9);
        // ∂r/∂h_p = cRarm · armRh.
        for k in 0..3 {
            for c in 0..3 {
                j[k * 9 + 6 + c] =
                    rm[3 * k] * ar[c] + rm[3 * k + 1] * ar[3 + c] + rm[3 * k + 2] * ar[6 + c];
            }
        }
        if s != 1.0 {
            j.iter_mut().for_each(|v| *v *= s);
        }
        Ok(())
    }
    /// With `J_i = cRarm [I, −[p]×, A]` (`A = armRh`, `p = arm_p`) and `cRarmᵀcRarm = I = AᵀA`,
    /// `JᵀJ = Σ [[I, −[p]×, A], [[p]×, |p|²I − ppᵀ, [p]×A], [Aᵀ, −Aᵀ[p]×, I]]` and
    /// `Jᵀr = Σ [u; p × u; Aᵀu]` with `u = cRarmᵀ r`: about 90 flops a row instead of 330
    /// (each sum weighted by `1/σ_i²` with per-row σ).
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
        let rm = &x[3..12];
        let hp = [x[12], x[13], x[14]];
        // One array of sums, added to row by row: the pose moments of p (0..15), Σw Aᵀu
        // (15..18), Σw A (18..27), Σw [p]×A (27..36) and Σw (36); the cost on its own.
        let (mut cost, mut s) = (0.0, [0.0; 37]);
        let first = blocks.start;
        let (arm, c_p) = (&self.data.arm[blocks.clone()], &self.data.c_p[blocks]);
        let rows = arm.iter().zip(c_p).zip(squared_norms);
        for (row, (((ar, at), c), norm)) in rows.enumerate() {
            let w = weight(self.data.inverse_sigmas(), first + row);
            let q = rotate(ar, &hp);
            let p = [q[0] + at[0], q[1] + at[1], q[2] + at[2]];
            let cp = rotate(rm, &p);
            let r = [
                cp[0] + x[0] - c[0],
                cp[1] + x[1] - c[1],
                cp[2] + x[2] - c[2],
            ];
            *norm = w * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            cost += *norm;
            let u = rotate_transposed(rm, &r);
            add_row(&mut s[..15], pose_moments_row(&p, &u, w));
            let au = rotate_transposed(ar, &u);
            add_row(&mut s[15..18], au.map(|v| w * v));
            add_row(&mut s[18..27], ar.map(|v| w * v));
            // [p]× A, row-major: column j is p × (column j of A).
            let wp = [w * p[0], w * p[1], w * p[2]];
            let mut pa = [0.0; 9];
            for j in 0..3 {
                let (a0, a1, a2) = (ar[j], ar[3 + j], ar[6 + j]); // column j of A
                pa[j] = wp[1] * a2 - wp[2] * a1;
                pa[3 + j] = wp[2] * a0 - wp[0] * a2;
                pa[6 + j] = wp[0] * a1 - wp[1] * a0;
            }
            add_row(&mut s[27..36], pa);
            s[36] += w;
        }
        let (m, sau, sa, spa, n) = (
            PoseMoments(&s[..15]),
            &s[15..18],
            &s[18..27],
            &s[27..36],
            s[36],
        );
        write_pose_normal_equations(n, &m.sb(), &m.sbb(), h, 9);
        for i in 0..3 {
            for j in 0..3 {
                // (t, h) = ΣA, (r, h) = Σ[p]×A, (h, h) = nI.
                h[i * 9 + 6 + j] = sa[3 * i + j];
                h[(6 + j) * 9 + i] = sa[3 * i + j];
                h[(3 + i) * 9 + 6 + j] = spa[3 * i + j];
                h[(6 + j) * 9 + 3 + i] = spa[3 * i + j];
                h[(6 + i) * 9 + 6 + j] = if i == j { n } else { 0.0 };
            }
        }
        g[..3].copy_from_slice(m.su());
        g[3..6].copy_from_slice(m.sbu());
        g[6..9].copy_from_slice(sau);
        Some(Ok(0.5 * cost))
    }
}

/// Tangent coordinates of a hand-eye ver.2 problem.
pub const HAND_EYE_V2_NAMES: [&str; 9] = [
    "camera translation x",
    "camera translation y",
    "camera translation z",
    "camera rotation about x",
    "camera rotation about y",
    "camera rotation about z",
    "h_p x",
    "h_p y",
    "h_p z",
];

impl HandEye {
    /// Arm poses in a 0.4 × 0.6 × 0.4 m box, hand down, tilted up to `max_tilt_deg`; a random
    /// camera pose and marker offset; outliers move `c_p` by ~10 cm.
    pub fn synthetic(seed: u64, spec: Spec) -> Synthetic<Self, HandEyeEstimate> {
        let mut g = Rng::new(seed);
        let c_t_arm = g.pose();
        let m = spec.max_marker_offset;
        let h_p = Vector3::new(g.uniform(-m, m), g.uniform(-m, m), g.uniform(-m, m));
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let (mut poses, mut c_p, mut bad) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..spec.n {
            let axis = g.axis();
            let tilt = UnitQuaternion::from_axis_angle(
                &axis,
                g.uniform(0.0, spec.max_tilt_deg).to_radians(),
            );
            let t = Translation3::new(
                g.uniform(0.3, 0.7),
                g.uniform(-0.3, 0.3),
                g.uniform(0.2, 0.6),
            );
            let arm_t_h = Isometry3::from_parts(t, down * tilt);
            let mut p = c_t_arm * arm_t_h * Point3::from(h_p) + g.gauss3(spec.sigma);
            if g.chance(spec.outliers) {
                p += g.gauss3(0.1);
                bad.push(i);
            }
            poses.push(arm_t_h);
            c_p.push([p.x, p.y, p.z]);
        }
        Synthetic {
            data: Self::new(poses, c_p).expect("finite"),
            truth: HandEyeEstimate { c_t_arm, h_p },
            outlier_rows: bad,
        }
    }
}

impl Module for HandEye {
    type Estimate = HandEyeEstimate;
    const NAME: &'static str = "hand-eye";
    const ABOUT: &'static str = "`c_p = cTarm · armTh · h_p` (columns tx,ty,tz,qw,qx,qy,qz,cx,cy,cz, optionally sigma); ver.1 with --marker.";
    const FILE_COLUMNS: &'static [&'static str] = &Self::COLUMNS;
    const INPUTS: &'static [Input] = &[
        Input {
            name: "arm_T_h",
            kind: InputKind::Poses,
        },
        Input {
            name: "c_p",
            kind: InputKind::Points,
        },
    ];
    const OPTIONS: &'static [&'static str] = &["marker", "export"];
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
        let [poses, c_p] = take_inputs(inputs)?;
        Self::new(poses.into_poses()?, c_p.into_points()?)
    }
    fn problem_name(o: &ModuleOptions) -> &'static str {
        if o.marker.is_some() {
            "hand-eye-v1"
        } else {
            "hand-eye-v2"
        }
    }
    fn coordinates(o: &ModuleOptions) -> Coordinates {
        let mut c = Coordinates::pose("c_T_arm");
        if o.marker.is_none() {
            c.names
                .extend(["h_p.x", "h_p.y", "h_p.z"].map(String::from));
            c.units.extend(["m"; 3]);
        }
        c
    }
    fn direction_names(o: &ModuleOptions) -> &'static [&'static str] {
        match o.marker {
            Some(_) => &POSE_NAMES,
            None => &HAND_EYE_V2_NAMES,
        }
    }
    fn groups(o: &ModuleOptions) -> Vec<Group> {
        let mut g = vec![
            Group::new("c_T_arm.t", 0..3, Unit::Metre),
            Group::new("c_T_arm.r", 3..6, Unit::Degree),
        ];
        if o.marker.is_none() {
            g.push(Group::new("h_p", 6..9, Unit::Metre));
        }
        g
    }
    fn guess(guess: &dyn Guess, o: &ModuleOptions) -> Result<HandEyeEstimate, String> {
        let c_t_arm = required(guess.pose("c_T_arm")?, "c_T_arm")?;
        let h_p = match o.marker {
            Some(h_p) => h_p,
            // ver.2 without a guessed h_p starts it at the hand's origin.
            None => guess.vector3("h_p")?.unwrap_or_else(Vector3::zeros),
        };
        Ok(HandEyeEstimate { c_t_arm, h_p })
    }
    fn start(&self, o: &ModuleOptions) -> Result<HandEyeEstimate, FitError> {
        match o.marker {
            Some(h_p) => Ok(HandEyeEstimate {
                c_t_arm: self.registration_v1(h_p)?.kabsch()?,
                h_p,
            }),
            None => self.linear_v2(),
        }
    }
    fn fit_module<S: Solver>(
        &self,
        solver: &S,
        start: Option<HandEyeEstimate>,
        o: &ModuleOptions,
    ) -> Result<Fit<HandEyeEstimate>, FitError> {
        let Some(h_p) = o.marker else {
            return self.fit_v2(solver, start);
        };
        let f = self.fit_v1(h_p, solver, start.map(|s| s.c_t_arm))?;
        let with_h_p = |c_t_arm| HandEyeEstimate { c_t_arm, h_p };
        Ok(Fit {
            estimate: with_h_p(f.estimate),
            start: with_h_p(f.start),
            solution: f.solution,
            warnings: f.warnings,
        })
    }
    fn with_problem<F: WithProblem>(
        &self,
        e: &HandEyeEstimate,
        o: &ModuleOptions,
        f: F,
    ) -> Result<F::Output, DataError> {
        Ok(match o.marker {
            Some(h_p) => {
                let v1 = self.registration_v1(h_p)?;
                f.call(&v1.problem(Se3Update::Lecture), &pose_to_params(&e.c_t_arm))
            }
            None => f.call(&self.problem_v2(Se3Update::Lecture), &estimate_to_params(e)),
        })
    }
    fn values(e: &HandEyeEstimate, _: &ModuleOptions) -> Vec<(&'static str, Quantity)> {
        vec![
            ("c_T_arm", Quantity::Pose(e.c_t_arm)),
            ("h_p", Quantity::Vector(e.h_p.as_slice().to_vec())),
        ]
    }
    fn std_errors(e: &HandEyeEstimate, cov: &Covariance, o: &ModuleOptions) -> Vec<StdError> {
        let mut v = StdError::pose("c_T_arm", &e.c_t_arm, cov).to_vec();
        if o.marker.is_none() {
            let se = cov.std_errors();
            v.push(StdError::vector("h_p_m", "h_p", &se[6..9]));
        }
        v
    }
    fn summary(e: &HandEyeEstimate, se: Option<&[StdError]>, o: &ModuleOptions) -> String {
        let mut out = String::new();
        pose_lines("c_T_arm", &e.c_t_arm, &mut out);
        out.push_str(&format!(
            "h_p{}  {}\n",
            if o.marker.is_none() { "" } else { " (given)" },
            mm(&e.h_p)
        ));
        if let Some(se) = se {
            pose_std_error_lines(se, &mut out);
        }
        out
    }
    fn exported_pose(e: &HandEyeEstimate, _: &ModuleOptions) -> Option<Isometry3<f64>> {
        // c_T_arm: the camera's pose in the robot base is its inverse.
        Some(e.c_t_arm.inverse())
    }
    fn fix_advice(o: &ModuleOptions) -> &'static str {
        match o.marker {
            Some(_) => "a marker position off the line the positions so far lie on",
            None => "a pose with the hand rotated about an axis it has not yet rotated about",
        }
    }
    fn degenerate_start(
        &self,
        o: &ModuleOptions,
    ) -> Option<Result<DegenerateStart<HandEyeEstimate>, FitError>> {
        o.marker.is_none().then(|| degenerate_start_v2(self))
    }
    fn candidate_pool(&self) -> CandidateSet {
        CandidateSet::Poses(self.arm_poses())
    }
    fn design(
        &self,
        e: &HandEyeEstimate,
        candidates: &CandidateSet,
        sigmas: Option<Vec<f64>>,
        o: &ModuleOptions,
    ) -> Result<Design, FitError> {
        let p = candidates.poses("hand-eye candidates are arm poses")?;
        match o.marker {
            Some(_) => design_v1(self, &e.c_t_arm, &e.h_p, p, sigmas),
            None => design_v2(self, e, p, sigmas),
        }
    }

    fn examples() -> Vec<Example> {
        let lm = LevenbergMarquardt::default();
        let moveit = Example::timed("hand-eye ver.2, MoveIt real", || {
            let data =
                Self::from_reader(MOVEIT_CSV.as_bytes(), "data/real/moveit_eye_to_hand.csv")?;
            let fit = data.fit_v2(&lm, None)?;
            let cam = fit.estimate.c_t_arm.inverse().translation.vector;
            let reference = Vector3::from(MOVEIT_CAMERA);
            Ok::<_, FitError>(format!(
                "{} poses, no guess: camera in base [{:.4}, {:.4}, {:.4}] m vs MoveIt [{:.3}, {:.3}, {:.3}]: {:.2} mm apart; RMS {:.3} mm",
                data.len(),
                cam.x,
                cam.y,
                cam.z,
                reference.x,
                reference.y,
                reference.z,
                (cam - reference).norm() * 1e3,
                fit.rms_residual() * 1e3
            ))
        });
        let s = Self::synthetic(1, Spec::new(1000));
        let v1 = Example::timed("hand-eye ver.1, synthetic", || {
            let fit = s.data.fit_v1(s.truth.h_p, &lm, None)?;
            Ok::<_, FitError>(format!(
                "1000 poses, h_p known: rotation error {:.4} deg, translation error {:.4} mm",
                fit.estimate
                    .rotation
                    .angle_to(&s.truth.c_t_arm.rotation)
                    .to_degrees(),
                (fit.estimate.translation.vector - s.truth.c_t_arm.translation.vector).norm() * 1e3
            ))
        });
        let v2 = Example::timed("hand-eye ver.2, synthetic", || {
            let fit = s.data.fit_v2(&lm, None)?;
            Ok::<_, FitError>(format!(
                "1000 poses, no guess: rotation error {:.4} deg, h_p error {:.4} mm",
                fit.estimate
                    .c_t_arm
                    .rotation
                    .angle_to(&s.truth.c_t_arm.rotation)
                    .to_degrees(),
                (fit.estimate.h_p - s.truth.h_p).norm() * 1e3
            ))
        });
        vec![moveit, v1, v2]
    }
}

// Planning: the design of candidate measurements, and a start for data the fit refuses.

/// Hand-eye ver.2: candidate arm poses `armTh`. `sigmas`: each candidate's σ of `c_p` when the
/// data carry their own (the `sigma` column); without, the candidates weigh as the data's rows.
///
/// ```
/// use nlls_problems::hand_eye::{self, HandEye};
/// use nlls_problems::synth::Spec;
/// use nlls_solvers::LevenbergMarquardt;
/// use nlls_solvers::design::{self, Criterion};
///
/// let s = HandEye::synthetic(1, Spec::new(8).with_sigma(1e-3));
/// let fit = s.data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
/// let more = HandEye::synthetic(2, Spec::new(50)); // arm poses the robot could go to
/// let d = hand_eye::design_v2(&s.data, &fit.estimate, &more.data.arm_poses(), None).unwrap();
/// let p = design::plan(&d.information, &d.candidates, &Criterion::DOptimal, 3).unwrap();
/// assert_eq!(p.chosen.len(), 3);
/// // σ(h_p x) predicted after the three, in the fit's units: σ̂² (Λ + ΣRᵀR)⁻¹.
/// let sigma2 = fit.solution.covariance.unwrap().sigma2;
/// let after = p.after[2].as_ref().unwrap();
/// assert!((sigma2 * after[6 * 9 + 6]).sqrt() < 1e-2);
/// ```
pub fn design_v2(
    data: &HandEye,
    estimate: &HandEyeEstimate,
    arm_t_h: &[Isometry3<f64>],
    sigmas: Option<Vec<f64>>,
) -> Result<Design, FitError> {
    let predicted = arm_t_h
        .iter()
        .map(|a| {
            let p = estimate.c_t_arm * a * Point3::from(estimate.h_p);
            [p.x, p.y, p.z]
        })
        .collect();
    let candidates = with_sigmas(
        HandEye::new(arm_t_h.iter().copied(), predicted),
        sigmas,
        HandEye::with_sigmas,
    )?;
    let x = estimate_to_params(estimate);
    Design::new(
        &data.problem_v2(Se3Update::Lecture),
        &candidates.problem_v2(Se3Update::Lecture),
        &x,
    )
}

/// Hand-eye ver.1 (`h_p` known): candidate arm poses; the unknowns are `cTarm`'s six.
pub fn design_v1(
    data: &HandEye,
    c_t_arm: &Isometry3<f64>,
    h_p: &Vector3<f64>,
    arm_t_h: &[Isometry3<f64>],
    sigmas: Option<Vec<f64>>,
) -> Result<Design, FitError> {
    let v1 = data.registration_v1(*h_p)?;
    let arm_p: Vec<[f64; 3]> = arm_t_h
        .iter()
        .map(|a| {
            let p = a * Point3::from(*h_p);
            [p.x, p.y, p.z]
        })
        .collect();
    let candidates = crate::registration::candidates(c_t_arm, arm_p, sigmas)?;
    let x = pose_to_params(c_t_arm);
    Design::new(
        &v1.problem(Se3Update::Lecture),
        &candidates.problem(Se3Update::Lecture),
        &x,
    )
}

/// Hand-eye ver.2 where the fit refuses the data (every pose with the same hand orientation,
/// or rotations about one axis): the registration of `c_p` to the hand positions (`h_p = 0`),
/// refined by Levenberg-Marquardt, whose damping leaves the undetermined directions where they
/// started. The information there is singular along those directions, which the plan names.
pub fn degenerate_start_v2(data: &HandEye) -> Result<DegenerateStart<HandEyeEstimate>, FitError> {
    let t: Vec<[f64; 3]> = data
        .arm_poses()
        .iter()
        .map(|p| p.translation.vector.into())
        .collect();
    let start = HandEyeEstimate {
        c_t_arm: Registration::new(data.camera_points().to_vec(), t)?.kabsch()?,
        h_p: Vector3::zeros(),
    };
    let solver = nlls_solvers::LevenbergMarquardt::default();
    let problem = data.problem_v2(Se3Update::Lecture);
    let x0 = estimate_to_params(&start);
    let e = match nlls_solvers::Solver::solve(&solver, &problem, &x0) {
        Ok(s) if s.report.is_usable() => crate::hand_eye::params_to_estimate(&s.params),
        _ => start,
    };
    DegenerateStart::at(&problem, &estimate_to_params(&e), e)
}
