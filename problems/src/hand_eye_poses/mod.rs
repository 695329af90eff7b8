//! Hand-eye calibration from target poses: a camera measures the pose `cTt_i` of a target
//! (a board by PnP, a tag) at each arm pose `armTh_i` — the input of OpenCV's
//! `calibrateHandEye` and `calibrateRobotWorldHandEye` and of the ROS tools.
//!
//! Two setups ([`Setup`]), one equation that holds when the unknowns are right:
//! - **eye-to-hand** (camera fixed, target on the hand): `cTt_i = cTarm · armTh_i · hTt`,
//!   unknowns `cTarm` (the camera pose of the arm base; the camera in the base is its
//!   inverse) and `hTt`;
//! - **eye-in-hand** (camera on the hand, target fixed): `armTh_i · hTc · cTt_i = armTt`,
//!   unknowns `hTc` (the camera pose in the hand frame) and `armTt`.
//!
//! Both are `C_i = X · B_i · Z` ([`model`]). Methods ([`Method`]): two closed forms
//! ([`closed_form`]: the Kronecker AX = ZB solution and Park–Martin's AX = XB), the
//! marker-point model of `hand_eye` ver.2 on the target origin, and the default: a
//! nonlinear fit of both poses by the lecture's update, each row's 6 residuals weighted by the
//! rotation and translation noise (given, or estimated from the data by iterating the
//! weights), with the standard errors of both poses and the outlier poses flagged.
//!
//! ```
//! use nlls_problems::hand_eye_poses::{HandEyePoses, PosesSettings, Setup};
//! use nlls_solvers::LevenbergMarquardt;
//! let (data, truth) = HandEyePoses::synthetic(Setup::EyeToHand, 30, 0.0, 3);
//! let fit = data.fit(&LevenbergMarquardt::default(), &PosesSettings::default()).unwrap();
//! let camera = fit.estimate[0];
//! assert!((camera.translation.vector - truth[0].translation.vector).norm() < 0.003);
//! assert!(fit.std_errors.is_some());
//! ```

pub mod closed_form;
pub mod model;
mod synthetic;

pub use synthetic::PoseNoise;

use crate::FitError;
use crate::hand_eye::HandEye;
use crate::io::{DataError, MAX_MAGNITUDE, for_each_part, is_usable, open};
use crate::observability::fmt_axis;
use model::{PosesProblem, Row, log_matrix, skew, unpack};
use nalgebra::{Isometry3, Matrix3, Quaternion, SMatrix, Translation3, UnitQuaternion, Vector3};
use nlls_solvers::{
    BlockSizes, Loss, OUTLIER_FAMILY_RATE, OutlierTest, Solution, Solver, outlier_test,
};
use std::path::Path;

/// Which frames the unknowns connect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Setup {
    /// Camera fixed, target on the hand: `cTt_i = cTarm · armTh_i · hTt`.
    EyeToHand,
    /// Camera on the hand, target fixed: `armTh_i · hTc · cTt_i = armTt`.
    EyeInHand,
}

impl Setup {
    /// The truth file's keys of the two unknown poses.
    pub fn keys(&self) -> [&'static str; 2] {
        match self {
            Setup::EyeToHand => ["c_T_arm", "h_T_t"],
            Setup::EyeInHand => ["h_T_c", "arm_T_t"],
        }
    }

    /// What each unknown pose is, in words (so that nobody inverts it).
    pub fn meanings(&self) -> [&'static str; 2] {
        match self {
            Setup::EyeToHand => [
                "c_T_arm: the arm base frame in the camera frame (its inverse is the camera pose in the robot base frame)",
                "h_T_t: the target pose in the hand (flange) frame",
            ],
            Setup::EyeInHand => [
                "h_T_c: the camera pose in the hand (flange) frame",
                "arm_T_t: the target pose in the robot base frame",
            ],
        }
    }

    /// `eye-to-hand` or `eye-in-hand`.
    pub fn name(&self) -> &'static str {
        match self {
            Setup::EyeToHand => "eye-to-hand",
            Setup::EyeInHand => "eye-in-hand",
        }
    }

    /// From `eye-to-hand` or `eye-in-hand`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "eye-to-hand" => Some(Setup::EyeToHand),
            "eye-in-hand" => Some(Setup::EyeInHand),
            _ => None,
        }
    }
}

/// How to estimate the two poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// The Kronecker start, then the weighted nonlinear fit of both poses.
    #[default]
    Nonlinear,
    /// The AX = ZB closed form on the absolute poses (the Kronecker form, as Shah's method).
    Shah,
    /// Park and Martin's AX = XB closed form on motion pairs, the second pose averaged.
    Park,
    /// `hand_eye` ver.2 on the target origin alone (the translation of each `cTt`), the
    /// target's rotation averaged: what a marker-point calibration would give.
    Point,
}

impl Method {
    /// The command-line name.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Nonlinear => "nonlinear",
            Method::Shah => "shah",
            Method::Park => "park",
            Method::Point => "point",
        }
    }

    /// From the command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        [Method::Nonlinear, Method::Shah, Method::Park, Method::Point]
            .into_iter()
            .find(|m| m.name() == s)
    }
}

/// The measurements: per arm pose, `armTh_i` and the measured `cTt_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyePoses {
    setup: Setup,
    /// The rows as `C_i = X B_i Z` sees them.
    rows: Vec<Row>,
}

/// How to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct PosesSettings {
    /// The method.
    pub method: Method,
    /// Robust loss on each row's whitened residual block (6 values, each in units of its σ:
    /// a clean row has `‖r‖² ≈ 6`, so `cauchy:3` leaves clean rows nearly unweighted). With a
    /// loss, the loss finds the outliers, the test flags them, and the estimate and its
    /// standard errors are the least-squares fit of the rows not flagged.
    pub loss: Loss,
    /// The measurement noise `(σ_t in m, σ_r in rad)` per component of `cTt`, taken as true;
    /// `None`: estimated from the residuals, iterating the weights.
    pub noise: Option<(f64, f64)>,
    /// A start for the two poses in [`Setup::keys`] order instead of the closed form.
    pub start: Option<[Isometry3<f64>; 2]>,
}

impl Default for PosesSettings {
    fn default() -> Self {
        Self {
            method: Method::Nonlinear,
            loss: Loss::Trivial,
            noise: None,
            start: None,
        }
    }
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct PosesFit {
    /// The setup.
    pub setup: Setup,
    /// The method used.
    pub method: Method,
    /// The two poses in [`Setup::keys`] order.
    pub estimate: [Isometry3<f64>; 2],
    /// The start of the nonlinear fit (the closed form, or the given start).
    pub start: [Isometry3<f64>; 2],
    /// Covariance of both poses (12 × 12, row-major) in the coordinates of
    /// [`std_errors`](Self::std_errors); `None` for the closed forms and the point model.
    pub covariance: Option<Vec<f64>>,
    /// Standard errors per pose: translation `t` (m, in the pose's output frame, as the file's
    /// `t`) then rotation (rad, a small rotation `exp(ω)` applied on the left, ω in the same
    /// frame), `[t_x, t_y, t_z, ω_x, ω_y, ω_z]` for the first key, then for the second.
    pub std_errors: Option<[f64; 12]>,
    /// The noise used for the weights `(σ_t m, σ_r rad)`: given, or estimated.
    pub noise: (f64, f64),
    /// Whether [`noise`](Self::noise) was estimated from the data.
    pub noise_estimated: bool,
    /// The degrees of freedom of the estimated `σ_t` and `σ_r`: each kind's weighted residual
    /// count less the unknowns it fits (its leverage); `None` where the noise was given or a
    /// closed form estimated it. With them, `σ̂²·k/σ² ~ χ²(k)` gives each σ an interval.
    pub noise_dof: Option<(f64, f64)>,
    /// Each row's translation error `|t_pred − t_meas|` (m) and rotation error (rad).
    pub row_errors: Vec<(f64, f64)>,
    /// RMS of the translation errors (m).
    pub rms_translation: f64,
    /// RMS of the rotation errors (rad).
    pub rms_rotation: f64,
    /// Rows flagged as outliers (worst first), with their size in σ (`‖r‖` whitened by the
    /// test's robust noise estimate).
    pub flagged: Vec<(usize, f64)>,
    /// Rows left out of the final fit (those flagged under a robust loss).
    pub excluded: Vec<usize>,
    /// Weakly determined quantities and other advice, in the problem's terms.
    pub warnings: Vec<String>,
    /// The last solve's solution (`None` for the closed forms).
    pub solution: Option<Solution>,
    /// Solves run (one per reweighting).
    pub solves: usize,
    /// Iterations over all the solves.
    pub iterations: usize,
}

impl PosesFit {
    /// Each row's error whitened by the noise the weights used,
    /// `√((e_t/σ_t)² + (e_r/σ_r)²)` with `(e_t, e_r)` from [`row_errors`](Self::row_errors).
    pub fn whitened_row_norms(&self) -> Vec<f64> {
        let (st, sr) = self.noise;
        self.row_errors
            .iter()
            .map(|(t, r)| ((t / st).powi(2) + (r / sr).powi(2)).sqrt())
            .collect()
    }

    /// The outlier test of the rows on their [whitened norms](Self::whitened_row_norms), six
    /// residuals a row: the test behind [`flagged`](Self::flagged).
    pub fn outlier_test(&self) -> OutlierTest {
        row_test(&self.whitened_row_norms())
    }

    /// The camera position: in the robot base frame (eye-to-hand, `inverse(c_T_arm).t`) or
    /// in the hand frame (eye-in-hand, `h_T_c.t`).
    pub fn camera_position(&self) -> Vector3<f64> {
        match self.setup {
            Setup::EyeToHand => self.estimate[0].inverse().translation.vector,
            Setup::EyeInHand => self.estimate[0].translation.vector,
        }
    }
}

/// Where to plan from when the poses leave a direction undetermined (one hand orientation, or
/// rotations about one axis), which [`HandEyePoses::fit`] refuses: see
/// [`HandEyePoses::degenerate_start`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosesDegenerateStart {
    /// The two poses, keyed as [`PosesFit::estimate`]: the directions the data determine
    /// fitted, the undetermined ones where the start left them.
    pub estimate: [Isometry3<f64>; 2],
    /// `(σ_t, σ_r)` (m, rad) from the residuals there, each over its kind's degrees of freedom.
    pub noise: (f64, f64),
    /// Those degrees of freedom: each kind's residual count less its leverage, the rank being
    /// what the data determine.
    pub noise_dof: (f64, f64),
}

/// Above this RMS rotation error (rad) of the predicted `cTt`, other frame conventions are
/// tried for a hint: 2°, ten times a poor PnP's error.
const CONVENTION_CHECK_RAD: f64 = 0.035;
/// At most this many reweighting solves.
const MAX_REWEIGHTS: usize = 20;
/// Noise estimates that change by less than this (relative) have converged.
const NOISE_TOLERANCE: f64 = 1e-3;
/// Below this RMS spread (rad) of the hand's orientations about some axis, the separation of
/// the two translations along it is weak (a warning).
const WEAK_ROTATION_SPREAD: f64 = 0.035;

impl HandEyePoses {
    /// The CSV columns: `armTh` (translation, quaternion scalar first), then `cTt`.
    pub const COLUMNS: [&'static str; 14] = [
        "tx", "ty", "tz", "qw", "qx", "qy", "qz", "ttx", "tty", "ttz", "tqw", "tqx", "tqy", "tqz",
    ];

    /// The measurements: arm poses `armTh_i` and measured target poses `cTt_i`, the same
    /// number of each, every value finite and within ±[`MAX_MAGNITUDE`].
    pub fn new(
        setup: Setup,
        arm_t_h: &[Isometry3<f64>],
        c_t_t: &[Isometry3<f64>],
    ) -> Result<Self, DataError> {
        if arm_t_h.len() != c_t_t.len() {
            return Err(DataError::new(format!(
                "{} arm poses but {} target poses",
                arm_t_h.len(),
                c_t_t.len()
            )));
        }
        let rows: Vec<Row> = arm_t_h
            .iter()
            .zip(c_t_t)
            .map(|(a, c)| row(setup, a, c))
            .collect();
        Self::from_rows(setup, rows)
    }

    fn from_rows(setup: Setup, rows: Vec<Row>) -> Result<Self, DataError> {
        if rows.is_empty() {
            return Err(DataError::new("no poses"));
        }
        if let Some(i) = rows.iter().position(|r| {
            r.rb.iter()
                .chain(r.tb.iter())
                .chain(r.rc.iter())
                .chain(r.tc.iter())
                .any(|&v| !is_usable(v))
        }) {
            return Err(DataError::new(format!(
                "pose {i} is not finite or beyond ±{MAX_MAGNITUDE:e}"
            )));
        }
        Ok(Self { setup, rows })
    }

    /// Reads the `hand-eye-poses` CSV format; quaternions are normalized, a zero or
    /// far-from-unit one is an error naming its line.
    pub fn from_csv(path: &Path, setup: Setup) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name, setup)
    }

    /// Reads the CSV format from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(
        reader: R,
        name: &str,
        setup: Setup,
    ) -> Result<Self, DataError> {
        let mut rows = Vec::new();
        let convert = |r: [f64; 14], _line: usize| {
            let pose = |o: usize, what: &str| -> Result<Isometry3<f64>, String> {
                let q = Quaternion::new(r[o + 3], r[o + 4], r[o + 5], r[o + 6]);
                let norm = q.norm();
                if !((norm - 1.0).abs() <= 1e-3) {
                    return Err(format!("{what} quaternion norm {norm} is not 1"));
                }
                Ok(Isometry3::from_parts(
                    Translation3::new(r[o], r[o + 1], r[o + 2]),
                    UnitQuaternion::from_quaternion(q),
                ))
            };
            Ok(row(setup, &pose(0, "armTh")?, &pose(7, "cTt")?))
        };
        for_each_part(reader, name, Self::COLUMNS, convert, |part| {
            rows.extend(part);
        })?;
        Self::from_rows(setup, rows).map_err(|mut e| {
            e.file = Some(name.to_string());
            e
        })
    }

    /// The setup.
    pub fn setup(&self) -> Setup {
        self.setup
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there are no poses (never, for checked data).
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The measurements back: the arm poses `armTh_i` and the target poses `cTt_i`.
    pub fn poses(&self) -> (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>) {
        self.rows
            .iter()
            .map(|r| {
                let b = iso(&r.rb, r.tb);
                let arm = match self.setup {
                    Setup::EyeToHand => b,
                    Setup::EyeInHand => b.inverse(),
                };
                (arm, iso(&r.rc, r.tc))
            })
            .unzip()
    }

    /// The model as an nlls problem with noise `σ_t` (m) and `σ_r` (rad), for Jacobian
    /// checks, benches and custom solves; its parameters are [`HandEyePoses::to_params`].
    pub fn problem(&self, sigma_t: f64, sigma_r: f64) -> PosesProblem<'_> {
        PosesProblem::new(&self.rows, sigma_t, sigma_r)
    }

    /// The problem's 24 stored parameters (`X`, then `Z`, [`Se3`](crate::geometry::Se3)
    /// form) of two poses in [`Setup::keys`] order.
    pub fn to_params(&self, estimate: &[Isometry3<f64>; 2]) -> [f64; 24] {
        let (x, z) = self.to_model(estimate);
        params(&x, &z)
    }

    /// The target poses `cTt` that `estimate` (two poses in [`Setup::keys`] order) predicts
    /// at the arm poses `arm_t_h`: what the camera would measure there without noise.
    pub fn predicted(
        &self,
        estimate: &[Isometry3<f64>; 2],
        arm_t_h: &[Isometry3<f64>],
    ) -> Vec<Isometry3<f64>> {
        let (x, z) = self.to_model(estimate);
        arm_t_h
            .iter()
            .map(|a| {
                let b = match self.setup {
                    Setup::EyeToHand => *a,
                    Setup::EyeInHand => a.inverse(),
                };
                x * b * z
            })
            .collect()
    }

    /// `∂(outputs)/∂(tangent)` at `estimate` (12 × 12): maps a covariance of the problem's
    /// tangent update (as [`HandEyePoses::problem`] defines it) to the coordinates of
    /// [`PosesFit::std_errors`].
    pub fn output_jacobian_at(&self, estimate: &[Isometry3<f64>; 2]) -> SMatrix<f64, 12, 12> {
        let (x, z) = self.to_model(estimate);
        self.output_jacobian(&x, &z)
    }

    /// The unknowns `(X, Z)` of the model from the two poses in [`Setup::keys`] order.
    fn to_model(&self, e: &[Isometry3<f64>; 2]) -> (Isometry3<f64>, Isometry3<f64>) {
        match self.setup {
            Setup::EyeToHand => (e[0], e[1]),
            Setup::EyeInHand => (e[0].inverse(), e[1]),
        }
    }

    /// The two poses in [`Setup::keys`] order from the model's `(X, Z)`.
    fn keyed(&self, x: &Isometry3<f64>, z: &Isometry3<f64>) -> [Isometry3<f64>; 2] {
        match self.setup {
            Setup::EyeToHand => [*x, *z],
            Setup::EyeInHand => [x.inverse(), *z],
        }
    }

    /// Each row's prediction error at `[first, second]`: translation (m) and rotation vector
    /// (rad), both in the camera frame.
    pub fn errors(&self, estimate: &[Isometry3<f64>; 2]) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let (x, z) = self.to_model(estimate);
        self.model_errors(&params(&x, &z))
    }

    /// Each row's prediction error at the model's stored parameters `x` (`X`, then `Z`).
    fn model_errors(&self, x: &[f64]) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let (rx, tx, rz, tz) = unpack(x);
        self.rows
            .iter()
            .map(|row| {
                let rp = rx * row.rb * rz;
                let tp = rx * (row.rb * tz + row.tb) + tx;
                (tp - row.tc, log_matrix(&(rp * row.rc.transpose())))
            })
            .collect()
    }

    /// Refuses motion that cannot separate the two unknowns, naming the direction: fewer than
    /// 3 poses, one hand orientation throughout, or rotations about one axis only (the two
    /// translations trade off along it). Returns a warning where the spread is weak.
    pub fn check_motion(&self) -> Result<Option<String>, FitError> {
        let n = self.rows.len();
        if n < 3 {
            return Err(FitError::Degenerate(format!(
                "{n} poses for 12 unknowns: hand-eye from target poses needs at least 3 poses, \
                 with the hand rotated about two different axes"
            )));
        }
        // b with R_B_i b the same for every i is a free direction: Σ(R_i − M)ᵀ(R_i − M)
        // = n (I − MᵀM) for rotations has b in its null space.
        let mean = self.rows.iter().map(|r| r.rb).sum::<Matrix3<f64>>() / n as f64;
        let spread = Matrix3::identity() - mean.transpose() * mean;
        let e = spread.symmetric_eigen();
        let mut order = [0, 1, 2];
        order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
        let free: Vec<Vector3<f64>> = order
            .iter()
            .filter(|&&i| e.eigenvalues[i] <= 1e-12)
            .map(|&i| e.eigenvectors.column(i).into_owned())
            .collect();
        let (frame, other) = match self.setup {
            Setup::EyeToHand => (
                "hand",
                "the target's offset on the hand (h_T_t) and the camera's position (c_T_arm)",
            ),
            Setup::EyeInHand => (
                "arm base",
                "the target's position in the base (arm_T_t) and the camera's offset on the hand (h_T_c)",
            ),
        };
        match free.len() {
            0 => {}
            3 => {
                return Err(FitError::Degenerate(format!(
                    "every pose has the same hand orientation (pure translations): {other} \
                     cannot be separated; rotate the hand about two different axes"
                )));
            }
            _ => {
                return Err(FitError::Degenerate(format!(
                    "the hand rotates only about one axis ({} in the {frame} frame): {other} \
                     cannot be separated along it; rotate the hand about a second axis",
                    fmt_axis(&free[0])
                )));
            }
        }
        // The smallest eigenvalue of I − MᵀM is about the mean squared rotation about the
        // weakest axis (for small spreads: 1 − cos θ ≈ θ²/2 per pose, two terms).
        let weakest = order[0];
        let rms = e.eigenvalues[weakest].max(0.0).sqrt();
        Ok((rms < WEAK_ROTATION_SPREAD).then(|| {
            let axis: Vector3<f64> = e.eigenvectors.column(weakest).into_owned();
            format!(
                "the hand's orientations spread only about {:.1}° about {} (in the {frame} \
                 frame): {other} are weakly separated along it; rotate about it more",
                rms.to_degrees(),
                fmt_axis(&axis)
            )
        }))
    }

    /// Fits the two poses by `settings.method` (the nonlinear fit uses `solver`).
    ///
    /// # Errors
    /// Degenerate motion ([`HandEyePoses::check_motion`]), a closed form that fails, or a
    /// failed solve.
    pub fn fit(
        &self,
        solver: &impl Solver,
        settings: &PosesSettings,
    ) -> Result<PosesFit, FitError> {
        let motion_warning = self.check_motion()?;
        if let Some((t, r)) = settings.noise {
            if !(t > 0.0 && r > 0.0 && t.is_finite() && r.is_finite()) {
                return Err(FitError::Data(DataError::new(format!(
                    "the noise must be positive and finite, got σ_t = {t}, σ_r = {r}"
                ))));
            }
        }
        let degenerate = |m: String| FitError::Degenerate(format!("closed form: {m}"));
        let mut fit = match settings.method {
            Method::Shah | Method::Park => {
                let (x, z) = if settings.method == Method::Shah {
                    closed_form::kronecker(&self.rows)
                } else {
                    closed_form::park_martin(&self.rows)
                }
                .map_err(degenerate)?;
                let e = self.keyed(&x, &z);
                self.finish(settings, e, e, None, None, Vec::new(), 0, None, None)
            }
            Method::Point => self.point(solver, settings)?,
            Method::Nonlinear => self.nonlinear(solver, settings)?,
        };
        if let Some(w) = motion_warning {
            fit.warnings.insert(0, w);
        }
        if fit.rms_rotation > CONVENTION_CHECK_RAD {
            fit.warnings.extend(self.convention_hint(&fit));
        }
        Ok(fit)
    }

    /// Where the errors are far beyond any PnP's (degrees), the usual cause is a pose given in
    /// the other direction: the closed form on the data with `cTt` inverted, `armTh` inverted,
    /// both, or the other setup, and a hint naming the variant whose errors are ten times
    /// smaller in rotation and in translation (a consistent data set fits one of them).
    fn convention_hint(&self, fit: &PosesFit) -> Option<String> {
        let (arm, cam) = self.poses();
        let inv = |v: &[Isometry3<f64>]| -> Vec<Isometry3<f64>> {
            v.iter().map(|p| p.inverse()).collect()
        };
        let other = match self.setup {
            Setup::EyeToHand => Setup::EyeInHand,
            Setup::EyeInHand => Setup::EyeToHand,
        };
        // The other setup is the same equation as this one with armTh inverted: named first,
        // it wins the tie.
        let variants = [
            (
                other,
                arm.clone(),
                cam.clone(),
                format!(
                    "as {} (--setup {}; the same equation as armTh inverted)",
                    other.name(),
                    other.name()
                ),
            ),
            (
                self.setup,
                arm.clone(),
                inv(&cam),
                "with cTt inverted (is the file's pose tTc, the camera in the target frame?)"
                    .to_string(),
            ),
            (
                self.setup,
                inv(&arm),
                inv(&cam),
                "with both poses inverted".to_string(),
            ),
        ];
        let mut best: Option<(f64, f64, String)> = None;
        for (setup, a, c, what) in variants {
            let Ok(data) = HandEyePoses::new(setup, &a, &c) else {
                continue;
            };
            let Ok((x, z)) = data.closed_form_start() else {
                continue;
            };
            let (t, r) = data.initial_noise(&params(&x, &z));
            if best.as_ref().is_none_or(|b| t * r < b.0 * b.1) {
                best = Some((t, r, what));
            }
        }
        let (t, r, what) = best?;
        let (t0, r0) = (
            fit.rms_translation / 3f64.sqrt(),
            fit.rms_rotation / 3f64.sqrt(),
        );
        (t < 0.1 * t0 && r < 0.1 * r0).then(|| {
            format!(
                "the poses do not fit the {} model (RMS {:.1}°, {:.1} mm); they fit {what} with errors {:.0}× and {:.0}× smaller: check the frame conventions",
                self.setup.name(),
                fit.rms_rotation.to_degrees(),
                fit.rms_translation * 1e3,
                r0 / r,
                t0 / t
            )
        })
    }

    /// The target origins as the marker points of `hand_eye` ver.2: the arm poses with the
    /// origins `cTt.t` seen by the camera.
    fn origins_as_points(&self) -> Result<HandEye, FitError> {
        let b: Vec<Isometry3<f64>> = self.rows.iter().map(|r| iso(&r.rb, r.tb)).collect();
        let c_p: Vec<[f64; 3]> = self.rows.iter().map(|r| [r.tc.x, r.tc.y, r.tc.z]).collect();
        HandEye::new(b, c_p).map_err(FitError::Data)
    }

    /// The target pose of a marker-point estimate: its origin `h_p`, its rotation from the
    /// rotations alone (the chordal mean of `(R_X R_B)ᵀ R_C`).
    fn target_of(&self, point: &crate::hand_eye::HandEyeEstimate) -> Isometry3<f64> {
        let rx = *point.c_t_arm.rotation.to_rotation_matrix().matrix();
        let sum: Matrix3<f64> = self
            .rows
            .iter()
            .map(|r| (rx * r.rb).transpose() * r.rc)
            .sum();
        Isometry3::from_parts(
            Translation3::from(point.h_p),
            crate::geometry::nearest_rotation(&sum),
        )
    }

    /// The marker-point model (`hand_eye` ver.2) on the target origins.
    fn point(&self, solver: &impl Solver, settings: &PosesSettings) -> Result<PosesFit, FitError> {
        let fit = self.origins_as_points()?.fit_v2(solver, None)?;
        let (x, z) = (fit.estimate.c_t_arm, self.target_of(&fit.estimate));
        let start_x = fit.start.c_t_arm;
        let start = self.keyed(&start_x, &z);
        let mut out = self.finish(
            settings,
            self.keyed(&x, &z),
            start,
            None,
            Some(fit.solution),
            Vec::new(),
            1,
            None,
            None,
        );
        out.iterations = out
            .solution
            .as_ref()
            .map_or(0, |s| s.report.num_iterations());
        out.warnings.extend(fit.warnings);
        Ok(out)
    }

    /// The weighted nonlinear fit, the noise and (for a robust loss) the weights iterated.
    fn nonlinear(
        &self,
        solver: &impl Solver,
        settings: &PosesSettings,
    ) -> Result<PosesFit, FitError> {
        let start = match settings.start {
            Some(s) => self.to_model(&s),
            None => self.closed_form_start()?,
        };
        let mut x = params(&start.0, &start.1).to_vec();
        let n = self.rows.len();
        let (mut sigma_t, mut sigma_r) = match settings.noise {
            Some(s) => s,
            None => self.initial_noise(&x),
        };
        let mut noise_dof = None;
        let mut weights = vec![1.0; n];
        let (mut solves, mut iterations) = (0, 0);
        let mut excluded = Vec::new();
        let robust = settings.loss != Loss::Trivial;
        // Phase 1 (robust loss only): IRLS with the loss; phase 2: least squares on the rows
        // the test keeps.
        let mut phase_robust = robust;
        let mut solution;
        let last;
        loop {
            let problem = PosesProblem::new(&self.rows, sigma_t, sigma_r).with_weights(&weights);
            solution = solver.solve(&problem, &x)?;
            solves += 1;
            iterations += solution.report.num_iterations();
            x = solution.params.clone();
            // One pass: each row's whitened squared norms and the weighted normal equations.
            let mut norms = vec![(0.0, 0.0); n];
            let parts = problem.normal_parts(&x, 0..n, |i, nt, nr| norms[i] = (nt, nr));
            let mut converged = true;
            // JᵀJ of each kind scales as 1/σ² of that kind: these rescale it to the new noise.
            let (mut ft, mut fr) = (1.0, 1.0);
            if settings.noise.is_none() {
                // σ² = Σ w‖e‖² / (Σ w · 3 − p) per kind, p = tr(H⁻¹ H_kind): the unknowns each
                // kind of residual fits (the leverage), so that σ̂ is unbiased.
                let h = parts.translation + parts.rotation;
                let p_t = match h.try_inverse() {
                    Some(hi) => (hi * parts.translation).trace(),
                    None => 6.0,
                };
                let p_r = 12.0 - p_t;
                let sw: f64 = weights.iter().sum::<f64>() * 3.0;
                let dof = ((sw - p_t).max(1.0), (sw - p_r).max(1.0));
                noise_dof = Some(dof);
                let ((new_t, new_r), done) = reestimated_noise((sigma_t, sigma_r), &parts, dof);
                converged = done;
                // The whitened norms at the new noise.
                (ft, fr) = ((sigma_t / new_t).powi(2), (sigma_r / new_r).powi(2));
                for v in &mut norms {
                    *v = (v.0 * ft, v.1 * fr);
                }
                (sigma_t, sigma_r) = (new_t, new_r);
            }
            if phase_robust {
                let mut change: f64 = 0.0;
                for (w, (nt, nr)) in weights.iter_mut().zip(&norms) {
                    let new = settings.loss.evaluate(nt + nr)[1];
                    change = change.max((new - *w).abs());
                    *w = new;
                }
                converged &= change < 1e-3;
            }
            if converged || solves >= MAX_REWEIGHTS {
                if phase_robust {
                    // Leave out what the test flags; refit the rest by least squares.
                    phase_robust = false;
                    let flagged = flag_outliers(&norms);
                    excluded = flagged.iter().map(|&(i, _)| i).collect();
                    weights.iter_mut().for_each(|w| *w = 1.0);
                    for &i in &excluded {
                        weights[i] = 0.0;
                    }
                    continue;
                }
                // This pass was at the final estimate: its normal matrix at the final noise is
                // the covariance's, its norms the rows' errors.
                last = (parts.translation * ft + parts.rotation * fr, norms);
                break;
            }
        }
        let (h, norms): (SMatrix<f64, 12, 12>, Vec<(f64, f64)>) = last;
        let row_errors: Vec<(f64, f64)> = norms
            .iter()
            .map(|&(nt, nr)| (nt.sqrt() * sigma_t, nr.sqrt() * sigma_r))
            .collect();
        let (xm, zm) = (pose_of(&x[..12]), pose_of(&x[12..]));
        let covariance = h.cholesky().map(|c| {
            let g = self.output_jacobian(&xm, &zm);
            g * c.inverse() * g.transpose()
        });
        let mut fit = self.finish(
            settings,
            self.keyed(&xm, &zm),
            self.keyed(&start.0, &start.1),
            covariance,
            Some(solution),
            excluded,
            solves,
            Some((sigma_t, sigma_r)),
            Some(row_errors),
        );
        fit.iterations = iterations;
        fit.noise_dof = noise_dof;
        if fit.covariance.is_none() {
            fit.warnings.push(
                "no standard errors: the normal matrix is singular (the poses do not determine \
                 both unknowns)"
                    .into(),
            );
        }
        Ok(fit)
    }

    /// The start of the nonlinear fit: the Kronecker (AX = ZB) closed form, one pass over the
    /// rows; Park–Martin's where it fails.
    fn closed_form_start(&self) -> Result<(Isometry3<f64>, Isometry3<f64>), FitError> {
        let finite =
            |s: &(Isometry3<f64>, Isometry3<f64>)| params(&s.0, &s.1).iter().all(|v| v.is_finite());
        match closed_form::kronecker(&self.rows) {
            Ok(s) if finite(&s) => Ok(s),
            first => match closed_form::park_martin(&self.rows) {
                Ok(s) if finite(&s) => Ok(s),
                second => {
                    let why = |r: Result<_, String>| r.err().unwrap_or_else(|| "not finite".into());
                    Err(FitError::Degenerate(format!(
                        "no closed-form start: {}; {}",
                        why(first),
                        why(second)
                    )))
                }
            },
        }
    }

    /// A start for planning from poses that [`HandEyePoses::check_motion`] refuses (one hand
    /// orientation, rotations about one axis): the marker-point model's degenerate start on
    /// the target origins ([`crate::hand_eye::degenerate_start_v2`]: the camera pose,
    /// the target origin on the hand), the target's rotation the chordal mean, then the
    /// weighted fit by Levenberg-Marquardt with the noise re-estimated as [`HandEyePoses::fit`]
    /// does; the damping leaves the undetermined directions where the start put them. The
    /// information there is singular along them, which the planner names.
    ///
    /// # Errors
    /// [`FitError::Degenerate`] when the poses leave no redundancy to estimate the noise from
    /// (each kind's residuals no more than the unknowns they fit).
    pub fn degenerate_start(&self) -> Result<PosesDegenerateStart, FitError> {
        let point = crate::hand_eye::degenerate_start_v2(&self.origins_as_points()?)?;
        let (x, z) = (point.estimate.c_t_arm, self.target_of(&point.estimate));
        let mut x = params(&x, &z).to_vec();
        let (mut sigma_t, mut sigma_r) = self.initial_noise(&x);
        let m = 3.0 * self.rows.len() as f64;
        let solver = nlls_solvers::LevenbergMarquardt::default();
        let mut dof = (0.0, 0.0);
        for _ in 0..MAX_REWEIGHTS {
            let problem = PosesProblem::new(&self.rows, sigma_t, sigma_r);
            if let Ok(s) = solver.solve(&problem, &x) {
                if s.report.is_usable() {
                    x = s.params;
                }
            }
            let parts = problem.normal_parts(&x, 0..self.rows.len(), |_, _, _| {});
            // The leverage of each kind, tr(H⁺ H_kind), by a regularized inverse: H and both
            // parts share the undetermined directions, which then count for neither.
            let mut h = parts.translation + parts.rotation;
            let top = (0..12).map(|i| h[(i, i)]).fold(0.0, f64::max);
            for i in 0..12 {
                h[(i, i)] += 1e-10 * h[(i, i)].max(1e-12 * top);
            }
            let Some(hi) = h.try_inverse() else { break };
            let (p_t, p_r) = (
                (hi * parts.translation).trace(),
                (hi * parts.rotation).trace(),
            );
            dof = (m - p_t, m - p_r);
            if !(dof.0 >= 0.5 && dof.1 >= 0.5) {
                break;
            }
            let (noise, converged) = reestimated_noise((sigma_t, sigma_r), &parts, dof);
            (sigma_t, sigma_r) = noise;
            if converged {
                break;
            }
        }
        if !(dof.0 >= 0.5 && dof.1 >= 0.5) {
            return Err(FitError::Degenerate(format!(
                "{} poses leave no redundancy to estimate the noise from: measure more poses",
                self.rows.len()
            )));
        }
        Ok(PosesDegenerateStart {
            estimate: self.keyed(&pose_of(&x[..12]), &pose_of(&x[12..])),
            noise: (sigma_t, sigma_r),
            noise_dof: dof,
        })
    }

    /// RMS translation (m) and rotation (rad) error per component at `x`, floored so that
    /// noise-free data still give finite weights.
    fn initial_noise(&self, x: &[f64]) -> (f64, f64) {
        let (st, sr) = self
            .model_errors(x)
            .iter()
            .fold((0.0, 0.0), |(a, b), (t, r)| {
                (a + t.norm_squared(), b + r.norm_squared())
            });
        let m = 3.0 * self.rows.len() as f64;
        ((st / m).sqrt().max(1e-12), (sr / m).sqrt().max(1e-12))
    }

    /// `∂(outputs)/∂(tangent of X, Z)`: the outputs are each key pose's translation and a
    /// left rotation `exp(ω)`; `X · T(q)` moves `t` by `R_X δt` and gives `ω = R_X δθ`, and
    /// for the inverse (eye-in-hand's `h_T_c = X⁻¹`), `t` moves by `[t]× δθ − δt`, `ω = −δθ`.
    fn output_jacobian(&self, x: &Isometry3<f64>, z: &Isometry3<f64>) -> SMatrix<f64, 12, 12> {
        let mut g = SMatrix::<f64, 12, 12>::zeros();
        let rot = |p: &Isometry3<f64>| *p.rotation.to_rotation_matrix().matrix();
        match self.setup {
            Setup::EyeToHand => {
                g.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot(x));
                g.fixed_view_mut::<3, 3>(3, 3).copy_from(&rot(x));
            }
            Setup::EyeInHand => {
                let t = x.inverse().translation.vector;
                g.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(-Matrix3::identity()));
                g.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&t));
                g.fixed_view_mut::<3, 3>(3, 3)
                    .copy_from(&(-Matrix3::identity()));
            }
        }
        g.fixed_view_mut::<3, 3>(6, 6).copy_from(&rot(z));
        g.fixed_view_mut::<3, 3>(9, 9).copy_from(&rot(z));
        g
    }

    /// The fit's statistics at `estimate`.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        settings: &PosesSettings,
        estimate: [Isometry3<f64>; 2],
        start: [Isometry3<f64>; 2],
        covariance: Option<SMatrix<f64, 12, 12>>,
        solution: Option<Solution>,
        excluded: Vec<usize>,
        solves: usize,
        noise: Option<(f64, f64)>,
        row_errors: Option<Vec<(f64, f64)>>,
    ) -> PosesFit {
        let row_errors = row_errors.unwrap_or_else(|| {
            let errors = self.errors(&estimate);
            errors.iter().map(|(t, r)| (t.norm(), r.norm())).collect()
        });
        let n = row_errors.len() as f64;
        let rms_translation = (row_errors.iter().map(|e| e.0 * e.0).sum::<f64>() / n).sqrt();
        let rms_rotation = (row_errors.iter().map(|e| e.1 * e.1).sum::<f64>() / n).sqrt();
        // The closed forms have no noise estimate of their own: the RMS per component.
        let noise = noise.or(settings.noise).unwrap_or((
            (rms_translation / 3f64.sqrt()).max(1e-12),
            (rms_rotation / 3f64.sqrt()).max(1e-12),
        ));
        let std_errors = covariance.map(|c| std::array::from_fn(|i| c[(i, i)].max(0.0).sqrt()));
        let mut fit = PosesFit {
            setup: self.setup,
            method: settings.method,
            estimate,
            start,
            covariance: covariance.map(|c| c.transpose().as_slice().to_vec()),
            std_errors,
            noise,
            noise_estimated: settings.noise.is_none(),
            noise_dof: None,
            row_errors,
            rms_translation,
            rms_rotation,
            flagged: Vec::new(),
            excluded,
            warnings: Vec::new(),
            iterations: 0,
            solution,
            solves,
        };
        let n = fit.whitened_row_norms();
        fit.flagged = flagged_of(&n, &row_test(&n));
        if !fit.flagged.is_empty() {
            let list: Vec<String> = fit
                .flagged
                .iter()
                .take(10)
                .map(|&(i, s)| format!("{i} ({s:.0} σ)"))
                .collect();
            let what = if fit.excluded.is_empty() {
                "refit with a robust loss (--loss cauchy:3) or remove them"
            } else {
                "left out of the final least-squares fit"
            };
            fit.warnings.push(format!(
                "{} pose(s) too far from the others for the noise (rows, 0-based): {}{}; {what}",
                fit.flagged.len(),
                list.join(", "),
                if fit.flagged.len() > 10 { ", …" } else { "" },
            ));
        }
        fit
    }
}

/// The outlier test on rows' whitened squared norms `(‖r_t‖², ‖r_r‖²)`: rows flagged, worst
/// first, with their size in σ.
fn flag_outliers(norms: &[(f64, f64)]) -> Vec<(usize, f64)> {
    let n: Vec<f64> = norms.iter().map(|(t, r)| (t + r).sqrt()).collect();
    flagged_of(&n, &row_test(&n))
}

/// The outlier test on rows' whitened norms `n` (six residuals a row).
fn row_test(n: &[f64]) -> OutlierTest {
    outlier_test(n, &BlockSizes::Uniform(6), OUTLIER_FAMILY_RATE)
}

/// The rows `test` flags, worst first, with their size in σ.
fn flagged_of(n: &[f64], test: &OutlierTest) -> Vec<(usize, f64)> {
    test.rows.iter().map(|&i| (i, n[i] / test.sigma)).collect()
}

/// The model's row of an arm pose and a measured target pose.
fn row(setup: Setup, arm_t_h: &Isometry3<f64>, c_t_t: &Isometry3<f64>) -> Row {
    let b = match setup {
        Setup::EyeToHand => *arm_t_h,
        Setup::EyeInHand => arm_t_h.inverse(),
    };
    let m = |p: &Isometry3<f64>| *p.rotation.to_rotation_matrix().matrix();
    Row {
        rb: m(&b),
        tb: b.translation.vector,
        rc: m(c_t_t),
        tc: c_t_t.translation.vector,
    }
}

/// Each kind's noise re-estimated at `parts` (whitened by `sigma`) over its `dof` residuals:
/// `σ √(Σ‖e‖²_whitened / dof)`, floored at 10⁻¹² so that noise-free data keep finite weights;
/// and whether both moved by less than [`NOISE_TOLERANCE`].
fn reestimated_noise(
    (sigma_t, sigma_r): (f64, f64),
    parts: &model::NormalParts,
    dof: (f64, f64),
) -> ((f64, f64), bool) {
    let new_t = (sigma_t * (parts.cost_t / dof.0).sqrt()).max(1e-12);
    let new_r = (sigma_r * (parts.cost_r / dof.1).sqrt()).max(1e-12);
    let converged = ((new_t - sigma_t) / sigma_t).abs() < NOISE_TOLERANCE
        && ((new_r - sigma_r) / sigma_r).abs() < NOISE_TOLERANCE;
    ((new_t, new_r), converged)
}

fn iso(r: &Matrix3<f64>, t: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(t), crate::geometry::nearest_rotation(r))
}

/// The 24 stored numbers of `(X, Z)`.
fn params(x: &Isometry3<f64>, z: &Isometry3<f64>) -> [f64; 24] {
    let mut p = [0.0; 24];
    p[..12].copy_from_slice(&crate::geometry::pose_to_params(x));
    p[12..].copy_from_slice(&crate::geometry::pose_to_params(z));
    p
}

fn pose_of(p: &[f64]) -> Isometry3<f64> {
    crate::geometry::params_to_pose(p)
}
