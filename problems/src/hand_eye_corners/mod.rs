//! Hand-eye calibration from the corners themselves: one fit of the camera's intrinsics, the
//! hand-eye pose and the target's pose to the pixels, instead of the pipeline
//! `calibrateCamera` → `solvePnP` → `calibrateHandEye`, each step of which throws away how
//! uncertain its output is.
//!
//! The equations that hold when the unknowns are right, for target point `t_p` seen at pixel
//! `(u, v)` at instant `i` with the arm at `armTh_i` ([`Setup`], the keys of
//! `hand-eye-poses`):
//! - eye-in-hand (camera on the hand, target fixed): `c_p = h_T_c⁻¹ · armTh_i⁻¹ · arm_T_t · t_p`;
//! - eye-to-hand (camera fixed, target on the hand): `c_p = c_T_arm · armTh_i · h_T_t · t_p`;
//!
//! then `(u, v) = project(camera, c_p)` ([`ChainReprojection`]).
//!
//! The robot's measured poses are data with their own noise. With
//! [`CornersSettings::arm_noise`] each `armTh_i` is an unknown too, with a prior residual
//! `[R_mᵀ(t − t_m)/σ_t, vee(R_mᵀR)/σ_r]` against the measured pose (eliminated by the Schur
//! complement); without it they are taken as exact.
//!
//! Start: the camera calibrated from the corners alone (its views are the instants), each
//! instant's `cTt` from it, then the pose-based hand-eye fit of
//! [`HandEyePoses`].

mod read;
mod synthetic;

pub use synthetic::CornersTruth;

use crate::FitError;
use crate::camera::chain::{AnalyticChainReprojection, Chain, ChainReprojection, chain_autodiff};
use crate::camera::{
    BoxedCost, CalibrationSettings, Camera, CameraData, CameraFit, PoseStdErrors, build_error,
};
use crate::geometry::{Se3, params_to_pose, pose_to_params};
use crate::hand_eye_poses::{HandEyePoses, PosesSettings, Setup};
use crate::io::DataError;
use nalgebra::Isometry3;
use nlls_solvers::{
    AutoDiff, BlockProblem, Euclidean, EvalError, JacobianSource, Loss, Numeric, ParameterBlockId,
    Residual, Scalar, Solution, Solver, Subset,
};

/// The observations: a camera calibration's corners (its views are the instants) and the
/// arm's measured pose `armTh` at each instant.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeCorners {
    setup: Setup,
    corners: CameraData,
    /// `armTh` per view of `corners`, in view (instant id) order.
    arm: Vec<Isometry3<f64>>,
}

/// How to fit (by default: OpenCV's camera model, nothing held, the arm poses exact).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CornersSettings {
    /// The camera: its model, held parameters, loss on the corners, Jacobian, image size.
    pub camera: CalibrationSettings,
    /// The arm poses' noise `(σ_t m, σ_r rad)` per component: each arm pose becomes an
    /// unknown with this prior; `None`: the arm poses are exact.
    pub arm_noise: Option<(f64, f64)>,
    /// Hold the camera's parameters at their start (the camera known: give it in
    /// `camera.start`).
    pub fix_camera: bool,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct CornersFit {
    /// The setup.
    pub setup: Setup,
    /// The camera's estimate.
    pub camera: Camera,
    /// Its parameters' standard errors (model order, 0 for held ones), or `None`.
    pub camera_std_errors: Option<Vec<f64>>,
    /// The two poses in [`Setup::keys`] order (`h_T_c`, `arm_T_t` eye-in-hand; `c_T_arm`,
    /// `h_T_t` eye-to-hand).
    pub estimate: [Isometry3<f64>; 2],
    /// Their standard errors, as `hand-eye-poses` reports them: per pose the translation
    /// (m, along the pose's output frame) then a small rotation applied on the left (rad,
    /// about the same axes); `None` where the data do not determine every unknown.
    pub std_errors: Option<[f64; 12]>,
    /// The joint covariance of the camera's free parameters and both poses (each pose's
    /// translation along its output frame and a small rotation applied on the left, as
    /// `hand-eye-poses`), row-major over [`covariance_order`](Self::covariance_order).
    pub covariance: Option<Vec<f64>>,
    /// The coordinates of `covariance`: `camera.fx` …, then `KEY.t.x` … `KEY.rot.z` per pose.
    pub covariance_order: Vec<String>,
    /// The arm poses as fitted (the measured ones without [`CornersSettings::arm_noise`]).
    pub arm_poses: Vec<Isometry3<f64>>,
    /// The start: the camera alone and the pose-based hand-eye fit.
    pub start: (Camera, [Isometry3<f64>; 2]),
    /// √(Σ‖e_i‖²/N) over the corners, px.
    pub rms_px: f64,
    /// The same per instant.
    pub instant_rms_px: Vec<f64>,
    /// The instant ids, ascending.
    pub instant_ids: Vec<u64>,
    /// Corners the outlier test flags (data-row indices, worst first), px.
    pub flagged_corners: Vec<(usize, f64)>,
    /// What the data leave weak.
    pub warnings: Vec<String>,
    /// The joint solve's solution.
    pub solution: Solution,
}

/// The prior of a measured arm pose `M` on the arm block `X`:
/// `[R_Mᵀ(t_X − t_M) w_t, vee(R_Mᵀ R_X) w_r]`, with `vee(A) = (A₃₂ − A₂₃, A₁₃ − A₃₁, A₂₁ − A₁₂)/2`
/// (the rotation vector to first order: the arm's noise is a few hundredths of a degree) and
/// the weights `w = σ_px/σ` (the fit's corners are in pixels, unwhitened).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPrior {
    /// The measured pose, stored as `[t, R row-major]`.
    pub measured: [f64; 12],
    /// The weights `w_t` (px/m) and `w_r` (px/rad): the pixel noise over the arm's.
    pub inverse_sigma: (f64, f64),
}

impl Residual for ArmPrior {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (x, m) = (b[0], &self.measured);
        let (wt, wr) = self.inverse_sigma;
        let d = [x[0] - m[0], x[1] - m[1], x[2] - m[2]];
        let rm = &m[3..12];
        for i in 0..3 {
            // (R_Mᵀ d)_i = Σ_k R_M[k][i] d_k.
            r[i] = (d[0] * rm[i] + d[1] * rm[3 + i] + d[2] * rm[6 + i]) * wt;
        }
        // A = R_Mᵀ R_X: A[i][j] = Σ_k R_M[k][i] R_X[k][j].
        let a = |i: usize, j: usize| x[3 + j] * rm[i] + x[6 + j] * rm[3 + i] + x[9 + j] * rm[6 + i];
        r[3] = (a(2, 1) - a(1, 2)) * (0.5 * wr);
        r[4] = (a(0, 2) - a(2, 0)) * (0.5 * wr);
        r[5] = (a(1, 0) - a(0, 1)) * (0.5 * wr);
        Ok(())
    }
}

/// The pose chains of each setup over the blocks `[camera, first key, armTh, second key]`.
fn chain(setup: Setup) -> Chain {
    match setup {
        // h_T_c⁻¹ · armTh⁻¹ · arm_T_t.
        Setup::EyeInHand => Chain::new(&[true, true, false]),
        // c_T_arm · armTh · h_T_t.
        Setup::EyeToHand => Chain::new(&[false, false, false]),
    }
}

impl HandEyeCorners {
    /// The corners (a camera calibration's; its views are instants) and the arm's pose at
    /// each instant, `(instant id, armTh)`; every instant of one must be in the other.
    ///
    /// # Errors
    /// An instant with corners and no arm pose, or an arm pose with no corners, or an
    /// instant given two arm poses.
    pub fn new(
        setup: Setup,
        corners: CameraData,
        arm: &[(u64, Isometry3<f64>)],
    ) -> Result<Self, DataError> {
        read::matched(setup, corners, arm.iter().map(|&(i, p)| (i, p, None)), None)
    }

    /// The setup.
    pub fn setup(&self) -> Setup {
        self.setup
    }

    /// The corners.
    pub fn corners(&self) -> &CameraData {
        &self.corners
    }

    /// The measured arm poses, in instant order.
    pub fn arm_poses(&self) -> &[Isometry3<f64>] {
        &self.arm
    }

    /// Fits: the camera alone, the pose-based hand-eye start, then `solver` over everything.
    ///
    /// # Errors
    /// A camera calibration that fails, motion that does not determine the hand-eye pose, a
    /// non-positive arm noise, or a failed solve.
    pub fn fit(
        &self,
        solver: &impl Solver,
        settings: &CornersSettings,
    ) -> Result<CornersFit, FitError> {
        if let Some((t, r)) = settings.arm_noise {
            if !(t > 0.0 && r > 0.0 && t.is_finite() && r.is_finite()) {
                return Err(FitError::Data(DataError::new(format!(
                    "the arm noise must be positive and finite, got σ_t = {t}, σ_r = {r}"
                ))));
            }
        }
        let alone: CameraFit = self.corners.calibrate(solver, &settings.camera)?;
        let poses = HandEyePoses::new(self.setup, &self.arm, &alone.poses)?;
        let start = poses.fit(solver, &PosesSettings::default())?;
        // The camera's own warnings (coverage, tilt) hold for the joint fit; the pose-based
        // start's (its PnP poses' noise, its flagged rows) do not: the joint fit replaces it.
        let mut warnings: Vec<String> = alone
            .warnings
            .iter()
            .map(|w| format!("camera: {w}"))
            .collect();

        let model = settings.camera.model;
        let n = model.num_params();
        let mut problem = BlockProblem::new();
        let held: Vec<usize> = (0..n)
            .filter(|&i| settings.fix_camera || settings.camera.is_fixed(i))
            .collect();
        let k_block = if held.is_empty() || held.len() == n {
            problem.add_parameter_block(&alone.camera.params, Euclidean::new(n))
        } else {
            let subset = Subset::new(Euclidean::new(n), &held).map_err(FitError::Solve)?;
            problem.add_parameter_block(&alone.camera.params, subset)
        }
        .map_err(build_error)?;
        if held.len() == n {
            problem.set_constant(k_block).map_err(build_error)?;
        }
        let free: Vec<usize> = (0..n).filter(|i| !held.contains(i)).collect();
        let [x0, y0] = start.estimate;
        let x = problem
            .add_parameter_block(&pose_to_params(&x0), Se3::default())
            .map_err(build_error)?;
        let y = problem
            .add_parameter_block(&pose_to_params(&y0), Se3::default())
            .map_err(build_error)?;
        let mut arm_blocks = Vec::with_capacity(self.arm.len());
        for a in &self.arm {
            let b = problem
                .add_parameter_block(&pose_to_params(a), Se3::default())
                .map_err(build_error)?;
            if settings.arm_noise.is_none() {
                problem.set_constant(b).map_err(build_error)?;
            }
            arm_blocks.push(b);
        }
        let chain = chain(self.setup);
        let t0 = if free.is_empty() { n } else { free.len() };
        for c in self.corners.corners() {
            let r = ChainReprojection {
                t_p: c.t_p,
                uv: c.uv,
                model,
                chain,
            };
            let blocks = [k_block, x, arm_blocks[c.view], y];
            let id = match settings.camera.jacobian {
                JacobianSource::Auto | JacobianSource::Analytic => {
                    problem.add_residual_block(AnalyticChainReprojection(r), &blocks)
                }
                JacobianSource::AutoDiff => {
                    problem.add_residual_block(BoxedCost(chain_autodiff(r, t0 + 18)), &blocks)
                }
                JacobianSource::Numeric => {
                    problem.add_residual_block(Numeric::<_, 2>::new(r), &blocks)
                }
            }
            .map_err(build_error)?;
            if settings.camera.loss != Loss::Trivial {
                problem
                    .set_loss(id, settings.camera.loss)
                    .map_err(build_error)?;
            }
        }
        // The priors after the corners, so that the corners' residual blocks keep the data's
        // row indices.
        if let Some((t, r)) = settings.arm_noise {
            // The corners' residuals are pixels: the priors are scaled to pixels too, by the
            // pixel noise the camera alone estimates (thousands of degrees of freedom), so that
            // the cost is σ_px² times the likelihood's and σ̂² of the covariance is σ_px².
            let px = pixel_sigma(&alone, free.len()).ok_or_else(|| {
                FitError::Degenerate(
                    "the camera alone leaves no degrees of freedom to estimate the pixel noise"
                        .into(),
                )
            })?;
            for (a, &b) in self.arm.iter().zip(&arm_blocks) {
                let prior = ArmPrior {
                    measured: pose_to_params(a),
                    inverse_sigma: (px / t, px / r),
                };
                problem
                    .add_residual_block(AutoDiff::<_, 6, 6>::new(prior), &[b])
                    .map_err(build_error)?;
            }
            problem
                .set_elimination_group(Some(&arm_blocks))
                .map_err(build_error)?;
        }
        problem.set_dense_analysis(false);
        let solution = solver.solve_blocks(&mut problem)?;
        if settings.arm_noise.is_none() && settings.camera.loss == Loss::Trivial {
            warnings.extend(exact_arm_check(&alone, &solution, free.len()));
        }

        let value = |b: ParameterBlockId| problem.values(b).map_err(build_error);
        let camera = Camera {
            model,
            params: value(k_block)?.to_vec(),
        };
        let estimate = [params_to_pose(value(x)?), params_to_pose(value(y)?)];
        let arm_poses = arm_blocks
            .iter()
            .map(|&b| value(b).map(params_to_pose))
            .collect::<Result<Vec<_>, _>>()?;
        let keys = self.setup.keys();
        let mut order: Vec<String> = free
            .iter()
            .map(|&i| format!("camera.{}", model.param_names()[i]))
            .collect();
        for key in keys {
            order.extend(
                ["t.x", "t.y", "t.z", "rot.x", "rot.y", "rot.z"]
                    .iter()
                    .map(|c| format!("{key}.{c}")),
            );
        }
        let mut chosen = vec![x, y];
        if !free.is_empty() {
            chosen.insert(0, k_block);
        }
        let (camera_std_errors, std_errors, covariance) = match problem.covariance(&chosen) {
            Ok(c) => {
                let m = c.size;
                let nf = free.len();
                // Right perturbations in each pose's own axes, turned into its output frame
                // as hand-eye-poses reports them: t' = t + R δt, R' = R exp(δθ) = exp(R δθ) R,
                // so C' = T C Tᵀ with T = diag(I, R_x, R_x, R_y, R_y).
                let mut t = vec![0.0; m * m];
                for i in 0..nf {
                    t[i * m + i] = 1.0;
                }
                for (p, pose) in estimate.iter().enumerate() {
                    let r = pose.rotation.to_rotation_matrix();
                    for half in 0..2 {
                        let o = nf + 6 * p + 3 * half;
                        for i in 0..3 {
                            for j in 0..3 {
                                t[(o + i) * m + o + j] = r[(i, j)];
                            }
                        }
                    }
                }
                let tc: Vec<f64> = (0..m * m)
                    .map(|k| (0..m).map(|l| t[(k / m) * m + l] * c.get(l, k % m)).sum())
                    .collect();
                let out: Vec<f64> = (0..m * m)
                    .map(|k| {
                        (0..m)
                            .map(|l| tc[(k / m) * m + l] * t[(k % m) * m + l])
                            .sum()
                    })
                    .collect();
                let mut se = vec![0.0; n];
                for (a, &i) in free.iter().enumerate() {
                    se[i] = out[a * m + a].max(0.0).sqrt();
                }
                let mut poses = [0.0; 12];
                for (i, v) in poses.iter_mut().enumerate() {
                    *v = out[(nf + i) * m + nf + i].max(0.0).sqrt();
                }
                (Some(se), Some(poses), Some(out))
            }
            Err(e) => {
                warnings.push(format!(
                    "no standard errors: the data do not determine every unknown ({e})"
                ));
                (None, None, None)
            }
        };
        if covariance.is_none() {
            order.clear();
        }
        let fit = CornersFit {
            setup: self.setup,
            camera,
            camera_std_errors,
            estimate,
            std_errors,
            covariance,
            covariance_order: order,
            arm_poses,
            start: (alone.camera.clone(), start.estimate),
            rms_px: f64::NAN,
            instant_rms_px: Vec::new(),
            instant_ids: self.corners.view_ids().to_vec(),
            flagged_corners: Vec::new(),
            warnings,
            solution,
        };
        Ok(fit.with_statistics(self))
    }
}

/// The pixel noise per coordinate the camera calibrated alone estimates,
/// `√(Σ‖e‖² / (2N − free − 6V))`.
fn pixel_sigma(alone: &CameraFit, free: usize) -> Option<f64> {
    let m = alone.solution.block_norms.len() * 2;
    let dof = m
        .checked_sub(free + 6 * alone.poses.len())
        .filter(|&d| d > 0)?;
    let s = (2.0 * alone.solution.report.final_cost / dof as f64).sqrt();
    (s > 0.0 && s.is_finite()).then_some(s)
}

/// Below this p-value the corners reject arm poses taken as exact.
pub const EXACT_ARM_P: f64 = 1e-3;

/// Whether the arm poses, taken as exact, explain the views within the pixel noise: the
/// camera alone (a free pose per instant) is the larger model, the hand-eye chain the nested
/// one, so `(SS_joint − SS_alone)/σ̂²_alone ~ χ²(6 V − 12)` when the arm poses are exact
/// (σ̂² from the camera alone, whose degrees of freedom are thousands). A warning when the
/// test rejects them: the standard errors then assume an exactness the data deny.
fn exact_arm_check(alone: &CameraFit, joint: &Solution, free: usize) -> Option<String> {
    let dof = (6 * alone.poses.len()).checked_sub(12).filter(|&d| d > 0)?;
    let ss_alone = 2.0 * alone.solution.report.final_cost;
    let ss_joint = 2.0 * joint.report.final_cost;
    let sigma2 = pixel_sigma(alone, free)?.powi(2);
    let excess = (ss_joint - ss_alone).max(0.0) / sigma2;
    let p = nlls_solvers::chi2_tail(dof, excess);
    (p < EXACT_ARM_P).then(|| {
        format!(
            "the arm poses, taken as exact, disagree with the corners beyond the pixel noise \
             (χ² = {excess:.0} on {dof} degrees of freedom against the camera calibrated alone, \
             p = {p:.1e}): the robot's own pose noise is not negligible, and the standard errors \
             here, which assume it is, are too small; give the arm's noise (--arm-noise T,R)"
        )
    })
}

impl CornersFit {
    /// The RMS errors overall and per instant, the flagged corners (the outlier test over
    /// the corners' residual blocks; the arm priors, after them, are not tested).
    fn with_statistics(mut self, data: &HandEyeCorners) -> Self {
        let corners = data.corners.corners();
        let norms = &self.solution.block_norms[..corners.len()];
        let total: f64 = norms.iter().map(|v| v * v).sum();
        self.rms_px = (total / norms.len().max(1) as f64).sqrt();
        let mut per = vec![(0.0, 0usize); data.corners.num_views()];
        for (c, e) in corners.iter().zip(norms) {
            per[c.view].0 += e * e;
            per[c.view].1 += 1;
        }
        self.instant_rms_px = per
            .iter()
            .map(|&(ss, n)| (ss / n.max(1) as f64).sqrt())
            .collect();
        // The corners' test alone: the priors' whitened residuals are not pixels.
        let test = nlls_solvers::outlier_test(
            norms,
            &nlls_solvers::BlockSizes::Uniform(2),
            nlls_solvers::OUTLIER_FAMILY_RATE,
        );
        self.flagged_corners = test.rows.iter().map(|&i| (i, norms[i])).collect();
        self
    }

    /// `PoseStdErrors` of each estimated pose, in its output frame (for printing).
    pub fn pose_std_errors(&self) -> Option<[PoseStdErrors; 2]> {
        let s = self.std_errors?;
        let one = |o: usize| PoseStdErrors {
            translation: [s[o], s[o + 1], s[o + 2]],
            rotation: [s[o + 3], s[o + 4], s[o + 5]],
        };
        Some([one(0), one(6)])
    }
}
