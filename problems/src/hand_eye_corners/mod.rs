//! Hand-eye calibration from the corners themselves: one fit of the camera's intrinsics (or a
//! rig's: every camera's and its pose in the rig), the hand-eye pose and the target's pose to
//! the pixels, instead of the pipeline `calibrateCamera` → `solvePnP` → `calibrateHandEye`,
//! each step of which throws away how uncertain its output is.
//!
//! The equations that hold when the unknowns are right, for target point `t_p` seen at pixel
//! `(u, v)` at instant `i` with the arm at `armTh_i` ([`Setup`], the keys of
//! `hand-eye-poses`):
//! - eye-in-hand (camera on the hand, target fixed): `c_p = h_T_c⁻¹ · armTh_i⁻¹ · arm_T_t · t_p`;
//! - eye-to-hand (camera fixed, target on the hand): `c_p = c_T_arm · armTh_i · h_T_t · t_p`;
//!
//! then `(u, v) = project(camera, c_p)` ([`ChainReprojection`]). For a rig, `c` is the rig's
//! frame (camera 0's) and camera `k` sees `rig_T_cam_k⁻¹ · c_p`.
//!
//! The robot's measured poses are data with their own noise. With
//! [`CornersSettings::arm_noise`] each `armTh_i` is an unknown too, with a prior residual
//! `[R_mᵀ(t − t_m)/σ_t, vee(R_mᵀR)/σ_r]` against the measured pose (eliminated by the Schur
//! complement); without it they are taken as exact.
//!
//! Start: the camera (or rig) calibrated from the corners alone (its views are the instants),
//! each instant's target pose from it, then the pose-based hand-eye fit of [`HandEyePoses`].

mod read;
mod synthetic;

pub use synthetic::CornersTruth;

use crate::FitError;
use crate::camera::chain::{Chain, ChainReprojection, add_chain_residual};
use crate::camera::{
    Camera, CameraData, PoseStdErrors, add_camera_block, add_pose_block, build_error,
};
use crate::geometry::{params_to_pose, pose_to_params};
use crate::hand_eye_poses::{HandEyePoses, PosesSettings, Setup};
use crate::io::DataError;
use crate::rig::{RigData, RigFit, RigSettings};
use nalgebra::Isometry3;
use nlls_solvers::{
    AutoDiff, BlockProblem, EvalError, Loss, ParameterBlockId, Residual, Scalar, Solution, Solver,
};

/// The observations: the corners of one camera or of a rig (its views are the instants) and
/// the arm's measured pose `armTh` at each instant.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeCorners {
    setup: Setup,
    /// The corners; one camera is a rig of one.
    rig: RigData,
    /// `armTh` per instant of `rig`, in instant (id) order.
    arm: Vec<Isometry3<f64>>,
}

/// How to fit (by default: OpenCV's camera model, nothing held, the arm poses exact).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CornersSettings {
    /// The cameras: their models, what is held (parameters, `intrinsics`, `rig`), the loss on
    /// the corners, the Jacobian, the image size ([`RigSettings`]; one camera is a rig of one).
    pub cameras: RigSettings,
    /// The arm poses' noise `(σ_t m, σ_r rad)` per component: each arm pose becomes an
    /// unknown with this prior; `None`: the arm poses are exact.
    pub arm_noise: Option<(f64, f64)>,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct CornersFit {
    /// The setup.
    pub setup: Setup,
    /// Each camera's estimate (one, for a camera).
    pub cameras: Vec<Camera>,
    /// Their parameters' standard errors (model order, 0 for held ones), or `None`.
    pub camera_std_errors: Option<Vec<Vec<f64>>>,
    /// Each camera's pose in the rig, `rig_T_cam` (camera 0's the identity; the rig's frame is
    /// camera 0's, so the hand-eye poses name it `c`).
    pub rig: Vec<Isometry3<f64>>,
    /// Their standard errors (zero for camera 0 and held ones), with `camera_std_errors`.
    pub rig_std_errors: Option<Vec<PoseStdErrors>>,
    /// The two poses in [`Setup::keys`] order (`h_T_c`, `arm_T_t` eye-in-hand; `c_T_arm`,
    /// `h_T_t` eye-to-hand).
    pub estimate: [Isometry3<f64>; 2],
    /// Their standard errors, as `hand-eye-poses` reports them: per pose the translation
    /// (m, along the pose's output frame) then a small rotation applied on the left (rad,
    /// about the same axes); `None` where the data do not determine every unknown.
    pub std_errors: Option<[f64; 12]>,
    /// The joint covariance of the cameras' free parameters, the free rig poses (perturbed
    /// on the right) and both poses (each pose's translation along its output frame and a
    /// small rotation applied on the left, as `hand-eye-poses`), row-major over
    /// [`covariance_order`](Self::covariance_order).
    pub covariance: Option<Vec<f64>>,
    /// The coordinates of `covariance`: `camera.fx` … (`camera1.fx`, `rig1.t.x` … for a rig),
    /// then `KEY.t.x` … `KEY.rot.z` per pose.
    pub covariance_order: Vec<String>,
    /// The arm poses as fitted (the measured ones without [`CornersSettings::arm_noise`]).
    pub arm_poses: Vec<Isometry3<f64>>,
    /// The start: the cameras alone (or the rig) and the pose-based hand-eye fit.
    pub start: (Vec<Camera>, [Isometry3<f64>; 2]),
    /// √(Σ‖e_i‖²/N) over the corners, px.
    pub rms_px: f64,
    /// The same per camera.
    pub camera_rms_px: Vec<f64>,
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

impl CornersFit {
    /// The camera's estimate (camera 0's, for a rig).
    pub fn camera(&self) -> &Camera {
        &self.cameras[0]
    }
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

/// The pose chains of each setup over the blocks `[camera, rig_T_cam, first key, armTh,
/// second key]`.
fn chain(setup: Setup) -> Chain {
    match setup {
        // rig_T_cam⁻¹ · h_T_c⁻¹ · armTh⁻¹ · arm_T_t.
        Setup::EyeInHand => Chain::new(&[true, true, true, false]),
        // rig_T_cam⁻¹ · c_T_arm · armTh · h_T_t.
        Setup::EyeToHand => Chain::new(&[true, false, false, false]),
    }
}

/// The blocks of the joint problem.
struct Blocks {
    /// The unknowns of the calibration alone: the free camera parameters, the free rig poses'
    /// 6 each and each instant's target pose.
    alone_unknowns: usize,
    intrinsics: Vec<ParameterBlockId>,
    free: Vec<Vec<usize>>,
    rig: Vec<ParameterBlockId>,
    poses: [ParameterBlockId; 2],
    arm: Vec<ParameterBlockId>,
}

impl HandEyeCorners {
    /// The corners of one camera (a camera calibration's; its views are instants) and the
    /// arm's pose at each instant, `(instant id, armTh)`; every instant of one must be in the
    /// other.
    ///
    /// # Errors
    /// An instant with corners and no arm pose, or an arm pose with no corners, or an
    /// instant given two arm poses.
    pub fn new(
        setup: Setup,
        corners: CameraData,
        arm: &[(u64, Isometry3<f64>)],
    ) -> Result<Self, DataError> {
        Self::from_rig(setup, read::one_camera(&corners)?, arm)
    }

    /// [`HandEyeCorners::new`] for a rig's corners.
    ///
    /// # Errors
    /// As [`HandEyeCorners::new`].
    pub fn from_rig(
        setup: Setup,
        rig: RigData,
        arm: &[(u64, Isometry3<f64>)],
    ) -> Result<Self, DataError> {
        read::matched(setup, rig, arm.iter().map(|&(i, p)| (i, p, None)), None)
    }

    /// The setup.
    pub fn setup(&self) -> Setup {
        self.setup
    }

    /// The corners (one camera is a rig of one).
    pub fn rig(&self) -> &RigData {
        &self.rig
    }

    /// The number of corners.
    pub fn len(&self) -> usize {
        self.rig.len()
    }

    /// Whether there are no corners (never, for checked data).
    pub fn is_empty(&self) -> bool {
        self.rig.is_empty()
    }

    /// The measured arm poses, in instant order.
    pub fn arm_poses(&self) -> &[Isometry3<f64>] {
        &self.arm
    }

    /// Fits: the cameras alone (the rig calibration), the pose-based hand-eye start, then
    /// `solver` over everything.
    ///
    /// # Errors
    /// A camera or rig calibration that fails, motion that does not determine the hand-eye
    /// pose, a non-positive arm noise, or a failed solve.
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
        let alone: RigFit = self.rig.calibrate(solver, &settings.cameras)?;
        let poses = HandEyePoses::new(self.setup, &self.arm, &alone.targets)?;
        let start = poses.fit(solver, &PosesSettings::default())?;
        // The cameras' own warnings (coverage, tilt, the rig's) hold for the joint fit; the
        // pose-based start's (its PnP poses' noise, its flagged rows) do not: the joint fit
        // replaces it.
        let mut warnings = alone.warnings.clone();
        let (mut problem, blocks) = self.build(&alone, &start.estimate, settings)?;
        problem.set_dense_analysis(false);
        let solution = solver.solve_blocks(&mut problem)?;
        if settings.arm_noise.is_none() && settings.cameras.loss == Loss::Trivial {
            warnings.extend(exact_arm_check(&alone, &solution, blocks.alone_unknowns));
        }
        let value = |b: ParameterBlockId| problem.values(b).map_err(build_error);
        let cameras = blocks
            .intrinsics
            .iter()
            .zip(&alone.cameras)
            .map(|(&b, c)| {
                Ok(Camera {
                    model: c.model,
                    params: value(b)?.to_vec(),
                })
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        let rig = blocks
            .rig
            .iter()
            .map(|&b| value(b).map(params_to_pose))
            .collect::<Result<Vec<_>, _>>()?;
        let estimate = [
            params_to_pose(value(blocks.poses[0])?),
            params_to_pose(value(blocks.poses[1])?),
        ];
        let arm_poses = blocks
            .arm
            .iter()
            .map(|&b| value(b).map(params_to_pose))
            .collect::<Result<Vec<_>, _>>()?;
        let uncertainty = self.uncertainty(&problem, &blocks, &cameras, &rig, &estimate);
        let (camera_std_errors, rig_std_errors, std_errors, covariance, covariance_order) =
            match uncertainty {
                Ok(u) => (Some(u.0), Some(u.1), Some(u.2), Some(u.3), u.4),
                Err(e) => {
                    warnings.push(format!(
                        "no standard errors: the data do not determine every unknown ({e})"
                    ));
                    (None, None, None, None, Vec::new())
                }
            };
        let fit = CornersFit {
            setup: self.setup,
            cameras,
            camera_std_errors,
            rig,
            rig_std_errors,
            estimate,
            std_errors,
            covariance,
            covariance_order,
            arm_poses,
            start: (alone.cameras.clone(), start.estimate),
            rms_px: f64::NAN,
            camera_rms_px: Vec::new(),
            instant_rms_px: Vec::new(),
            instant_ids: self.rig.instant_ids().to_vec(),
            flagged_corners: Vec::new(),
            warnings,
            solution,
        };
        Ok(fit.with_statistics(self))
    }

    /// The joint problem at the start `alone` (the cameras, the rig) and `poses` (the
    /// pose-based hand-eye fit).
    fn build(
        &self,
        alone: &RigFit,
        poses: &[Isometry3<f64>; 2],
        settings: &CornersSettings,
    ) -> Result<(BlockProblem, Blocks), FitError> {
        let resolved = self.rig.resolve(&settings.cameras)?;
        let mut problem = BlockProblem::new();
        let mut intrinsics = Vec::new();
        let mut free = Vec::new();
        for (k, (c, s)) in alone.cameras.iter().zip(&resolved.cameras).enumerate() {
            let n = c.model.num_params();
            let fixed: Vec<bool> = (0..n).map(|i| s.is_fixed(i)).collect();
            let b = add_camera_block(&mut problem, &format!("camera {k}"), c, &fixed)?;
            free.push((0..n).filter(|&i| !fixed[i]).collect());
            intrinsics.push(b);
        }
        let mut rig = Vec::new();
        for (k, (pose, &held)) in alone.rig.iter().zip(&resolved.rig_held).enumerate() {
            let b = add_pose_block(&mut problem, &format!("camera {k} rig_T_cam"), pose)?;
            if held {
                problem.set_constant(b).map_err(build_error)?;
            }
            rig.push(b);
        }
        let mut pose_blocks = [None; 2];
        for ((slot, p), key) in pose_blocks.iter_mut().zip(poses).zip(self.setup.keys()) {
            *slot = Some(add_pose_block(&mut problem, key, p)?);
        }
        let [Some(x), Some(y)] = pose_blocks else {
            unreachable!("both poses added")
        };
        let mut arm = Vec::with_capacity(self.arm.len());
        for (a, id) in self.arm.iter().zip(self.rig.instant_ids()) {
            let b = add_pose_block(&mut problem, &format!("instant {id} armTh"), a)?;
            if settings.arm_noise.is_none() {
                problem.set_constant(b).map_err(build_error)?;
            }
            arm.push(b);
        }
        let alone_unknowns = free.iter().map(Vec::len).sum::<usize>()
            + 6 * resolved.rig_held.iter().filter(|&&h| !h).count()
            + 6 * self.rig.num_instants();
        let chain = chain(self.setup);
        for c in self.rig.corners() {
            let k = c.camera;
            let model = alone.cameras[k].model;
            let r = ChainReprojection {
                t_p: c.t_p,
                uv: c.uv,
                model,
                chain,
            };
            let blocks = [intrinsics[k], rig[k], x, arm[c.instant], y];
            add_chain_residual(
                &mut problem,
                r,
                &blocks,
                settings.cameras.jacobian,
                free[k].len(),
                settings.cameras.loss,
            )
            .map_err(build_error)?;
        }
        // The priors after the corners, so that the corners' residual blocks keep the data's
        // row indices.
        if let Some((t, r)) = settings.arm_noise {
            // The corners' residuals are pixels: the priors are scaled to pixels too, by the
            // pixel noise the cameras alone estimate (thousands of degrees of freedom), so
            // that the cost is σ_px² times the likelihood's and σ̂² of the covariance is σ_px².
            let px = pixel_sigma(alone, alone_unknowns).ok_or_else(|| {
                FitError::Degenerate(
                    "the cameras alone leave no degrees of freedom to estimate the pixel noise"
                        .into(),
                )
            })?;
            for (a, &b) in self.arm.iter().zip(&arm) {
                let prior = ArmPrior {
                    measured: pose_to_params(a),
                    inverse_sigma: (px / t, px / r),
                };
                problem
                    .add_residual_block(AutoDiff::<_, 6, 6>::new(prior), &[b])
                    .map_err(build_error)?;
            }
            problem
                .set_elimination_group(Some(&arm))
                .map_err(build_error)?;
        }
        Ok((
            problem,
            Blocks {
                alone_unknowns,
                intrinsics,
                free,
                rig,
                poses: [x, y],
                arm,
            },
        ))
    }

    /// The standard errors of the cameras, the rig poses and both poses (the latter in their
    /// output frames, as hand-eye-poses), the joint covariance and its order.
    #[allow(clippy::type_complexity)]
    fn uncertainty(
        &self,
        problem: &BlockProblem,
        blocks: &Blocks,
        cameras: &[Camera],
        rig: &[Isometry3<f64>],
        estimate: &[Isometry3<f64>; 2],
    ) -> Result<
        (
            Vec<Vec<f64>>,
            Vec<PoseStdErrors>,
            [f64; 12],
            Vec<f64>,
            Vec<String>,
        ),
        String,
    > {
        let one = cameras.len() == 1;
        let constant = |b: ParameterBlockId| problem.is_constant(b).unwrap_or(true);
        let mut chosen = Vec::new();
        let mut order = Vec::new();
        for (k, (&b, f)) in blocks.intrinsics.iter().zip(&blocks.free).enumerate() {
            if !constant(b) {
                chosen.push(b);
                let names = cameras[k].model.param_names();
                let who = if one {
                    "camera".to_string()
                } else {
                    format!("camera{k}")
                };
                order.extend(f.iter().map(|&i| format!("{who}.{}", names[i])));
            }
        }
        for (k, &b) in blocks.rig.iter().enumerate() {
            if !constant(b) {
                chosen.push(b);
                order.extend(COORDINATES.iter().map(|c| format!("rig{k}.{c}")));
            }
        }
        let keys = self.setup.keys();
        for (key, &b) in keys.iter().zip(&blocks.poses) {
            chosen.push(b);
            order.extend(COORDINATES.iter().map(|c| format!("{key}.{c}")));
        }
        let c = problem.covariance(&chosen).map_err(|e| e.to_string())?;
        let m = c.size;
        let range = |b: ParameterBlockId| {
            let i = c.blocks.iter().position(|&x| x == b)?;
            Some(c.ranges[i].clone())
        };
        // Right perturbations of the two poses in their own axes, turned into their output
        // frames as hand-eye-poses reports them: t' = t + R δt, R' = R exp(δθ) = exp(R δθ) R,
        // so C' = T C Tᵀ with T the identity but for blockdiag(R, R) on each pose.
        let mut t = vec![0.0; m * m];
        for i in 0..m {
            t[i * m + i] = 1.0;
        }
        for (p, pose) in estimate.iter().enumerate() {
            let o = range(blocks.poses[p]).expect("chosen").start;
            let r = pose.rotation.to_rotation_matrix();
            for half in 0..2 {
                let at = o + 3 * half;
                for i in 0..3 {
                    for j in 0..3 {
                        t[(at + i) * m + at + j] = r[(i, j)];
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
        let diag = |i: usize| out[i * m + i].max(0.0).sqrt();
        let camera_se = blocks
            .intrinsics
            .iter()
            .zip(&blocks.free)
            .zip(cameras)
            .map(|((&b, f), cam)| {
                let mut se = vec![0.0; cam.params.len()];
                if let Some(r) = range(b) {
                    for (a, &i) in f.iter().enumerate() {
                        se[i] = diag(r.start + a);
                    }
                }
                se
            })
            .collect();
        let rig_se = blocks
            .rig
            .iter()
            .zip(rig)
            .map(|(&b, pose)| match range(b) {
                Some(r) => {
                    let tangent: Vec<f64> = (0..36)
                        .map(|k| out[(r.start + k / 6) * m + r.start + k % 6])
                        .collect();
                    PoseStdErrors::from_tangent(pose, &tangent)
                }
                None => PoseStdErrors {
                    translation: [0.0; 3],
                    rotation: [0.0; 3],
                },
            })
            .collect();
        let mut se = [0.0; 12];
        for p in 0..2 {
            let o = range(blocks.poses[p]).expect("chosen").start;
            for i in 0..6 {
                se[6 * p + i] = diag(o + i);
            }
        }
        Ok((camera_se, rig_se, se, out, order))
    }
}

/// The names of a pose's six tangent coordinates.
const COORDINATES: [&str; 6] = ["t.x", "t.y", "t.z", "rot.x", "rot.y", "rot.z"];

/// The pixel noise per coordinate the calibration alone estimates (with `unknowns`),
/// `√(Σ‖e‖² / (2N − unknowns))`.
fn pixel_sigma(alone: &RigFit, unknowns: usize) -> Option<f64> {
    let m = alone.solution.block_norms.len() * 2;
    let dof = m.checked_sub(unknowns).filter(|&d| d > 0)?;
    let s = (2.0 * alone.solution.report.final_cost / dof as f64).sqrt();
    (s > 0.0 && s.is_finite()).then_some(s)
}

/// Below this p-value the corners reject arm poses taken as exact.
pub const EXACT_ARM_P: f64 = 1e-3;

/// Whether the arm poses, taken as exact, explain the views within the pixel noise: the
/// calibration alone (a free target pose per instant) is the larger model, the hand-eye chain
/// the nested one, so `(SS_joint − SS_alone)/σ̂²_alone ~ χ²(6 V − 12)` when the arm poses are
/// exact (σ̂² from the calibration alone, whose degrees of freedom are thousands). A warning
/// when the test rejects them: the standard errors then assume an exactness the data deny.
fn exact_arm_check(alone: &RigFit, joint: &Solution, alone_unknowns: usize) -> Option<String> {
    let dof = (6 * alone.targets.len())
        .checked_sub(12)
        .filter(|&d| d > 0)?;
    let ss_alone = 2.0 * alone.solution.report.final_cost;
    let sigma2 = pixel_sigma(alone, alone_unknowns)?.powi(2);
    let ss_joint = 2.0 * joint.report.final_cost;
    let excess = (ss_joint - ss_alone).max(0.0) / sigma2;
    let p = nlls_solvers::chi2_tail(dof, excess);
    (p < EXACT_ARM_P).then(|| {
        format!(
            "the arm poses, taken as exact, disagree with the corners beyond the pixel noise \
             (χ² = {excess:.0} on {dof} degrees of freedom against the cameras calibrated \
             alone, p = {p:.1e}): the robot's own pose noise is not negligible, and the \
             standard errors here, which assume it is, are too small; give the arm's noise \
             (--arm-noise T,R)"
        )
    })
}

impl CornersFit {
    /// The RMS errors overall, per camera and per instant, the flagged corners (the outlier
    /// test over the corners' residual blocks; the arm priors, after them, are not tested).
    fn with_statistics(mut self, data: &HandEyeCorners) -> Self {
        let corners = data.rig.corners();
        let norms = &self.solution.block_norms[..corners.len()];
        let total: f64 = norms.iter().map(|v| v * v).sum();
        self.rms_px = (total / norms.len().max(1) as f64).sqrt();
        let mut cam = vec![(0.0, 0usize); data.rig.num_cameras()];
        let mut inst = vec![(0.0, 0usize); data.rig.num_instants()];
        for (c, e) in corners.iter().zip(norms) {
            cam[c.camera].0 += e * e;
            cam[c.camera].1 += 1;
            inst[c.instant].0 += e * e;
            inst[c.instant].1 += 1;
        }
        let rms = |&(ss, n): &(f64, usize)| (ss / n.max(1) as f64).sqrt();
        self.camera_rms_px = cam.iter().map(rms).collect();
        self.instant_rms_px = inst.iter().map(rms).collect();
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
