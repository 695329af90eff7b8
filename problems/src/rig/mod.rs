//! Camera rigs: N cameras fixed to each other, each with its own lens model and intrinsics,
//! seeing one target at several instants — one fit of everything to the pixels (Kalibr's
//! camera chain, OpenCV's `stereoCalibrate` for N = 2).
//!
//! The equation that holds when the unknowns are right, for target point `t_p` detected by
//! camera `k` at pixel `(u, v)` at instant `j`:
//! `(u, v) = project(camera_k, rig_T_cam_k⁻¹ · rig_T_t_j · t_p)` ([`RIG_CHAIN`]).
//! Camera 0 is the rig's frame (`rig_T_cam_0 = I`).
//!
//! - [`RigData`]: the corners (`instant,camera,x,y,z,u,v` files), each camera's views checked
//!   as a camera calibration's; a camera may miss the target at an instant.
//! - Start ([`RigData::calibrate`]): each camera calibrated alone
//!   ([`CameraData::calibrate`]), each camera's pose in the rig from the instants it shares
//!   with a camera already placed (averaged on SE(3), along the pairs that share the most
//!   instants), each target pose from the camera that saw most of it.
//! - The joint fit: Levenberg-Marquardt (or any solver) over every camera's intrinsics, the
//!   rig poses and the target poses, the target poses eliminated by the Schur complement.
//! - [`RigFit`]: intrinsics and rig poses with standard errors, RMS per camera, flagged
//!   corners and instants, warnings in the rig's terms.
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion};
//! use nlls_problems::camera::{Camera, CameraModel};
//! use nlls_problems::rig::{RigData, RigSettings};
//! use nlls_solvers::{LevenbergMarquardt, Options};
//! let cam = |fx: f64| Camera::pinhole(CameraModel::OpenCv, fx, fx, 640.0, 512.0);
//! let cameras = [cam(1000.0), cam(1100.0)];
//! let rig = [
//!     Isometry3::identity(),
//!     Isometry3::from_parts(
//!         Translation3::new(0.12, 0.0, 0.0),
//!         UnitQuaternion::from_euler_angles(0.0, 0.05, 0.0),
//!     ),
//! ];
//! let (data, _) = RigData::synthetic(&cameras, &rig, 15, 0.2, 3);
//! let fit = data.calibrate(&LevenbergMarquardt::new(Options::default()), &RigSettings::default())
//!     .unwrap();
//! assert!((fit.rig[1].translation.x - 0.12).abs() < 1e-3);
//! assert!(fit.rms_px < 0.3);
//! ```

mod read;
mod start;
mod synthetic;

pub use read::MAX_CAMERAS;

use crate::FitError;
use crate::camera::chain::{Chain, ChainReprojection, add_chain_residual};
use crate::camera::{
    CalibrationSettings, Camera, CameraData, CameraFit, CameraModel, PoseStdErrors,
    add_camera_block, add_pose_block, build_error,
};
use crate::geometry::params_to_pose;
use crate::io::DataError;
use nalgebra::{Isometry3, Point3};
use nlls_solvers::{
    BlockProblem, JacobianSource, Loss, ParameterBlockId, Solution, Solver, chi2_tail,
};

/// The rig's pose chain for [`ChainReprojection`]: the blocks `[camera, rig_T_cam, rig_T_t]`,
/// `c_p = rig_T_cam⁻¹ · rig_T_t · t_p`.
pub const RIG_CHAIN: Chain = Chain::new(&[true, false]);

/// One detected target point: `t_p` (metres, target frame) seen by `camera` at pixel `uv` at
/// `instant`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigCorner {
    /// The instant's index among the data's instants (0-based, in the order of their ids).
    pub instant: usize,
    /// The camera's index (camera 0 is the rig's frame).
    pub camera: usize,
    /// The point in the target frame.
    pub t_p: [f64; 3],
    /// The pixel it was detected at.
    pub uv: [f64; 2],
}

/// One camera's share of a rig's corners.
#[derive(Debug, Clone, PartialEq)]
struct CameraRows {
    /// Its corners as a calibration of its own (the views are the instants it saw).
    data: CameraData,
    /// Each of those corners' row in [`RigData::corners`].
    rows: Vec<usize>,
    /// Each of its views' instant index.
    instants: Vec<usize>,
}

/// The observations of a rig calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct RigData {
    corners: Vec<RigCorner>,
    /// The instant ids of the file, ascending.
    instant_ids: Vec<u64>,
    cameras: Vec<CameraRows>,
    /// Each camera's first line in the file, for errors found after reading.
    first_lines: Vec<Option<usize>>,
    file: Option<String>,
}

/// What to hold at its start value in a rig calibration ([`RigSettings::try_with_fixed`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hold {
    /// One of a camera's parameters by its model's name (`camera` `None`: every camera whose
    /// model has it).
    Parameter {
        /// The camera, or all.
        camera: Option<usize>,
        /// The parameter's name ([`CameraModel::param_names`]).
        name: String,
    },
    /// All of a camera's parameters (intrinsics known), or every camera's.
    Intrinsics(Option<usize>),
    /// A camera's pose in the rig (the rig known), or every camera's.
    Rig(Option<usize>),
}

impl std::fmt::Display for Hold {
    /// As [`RigSettings::try_with_fixed`] reads it: `k3`, `1:k3`, `intrinsics`, `2:rig`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (camera, name) = match self {
            Hold::Parameter { camera, name } => (camera, name.as_str()),
            Hold::Intrinsics(c) => (c, "intrinsics"),
            Hold::Rig(c) => (c, "rig"),
        };
        match camera {
            Some(c) => write!(f, "{c}:{name}"),
            None => write!(f, "{name}"),
        }
    }
}

/// How to calibrate a rig: each camera's model, what to hold, the loss, the Jacobian, starts.
#[derive(Debug, Clone, PartialEq)]
pub struct RigSettings {
    /// The lens model of every camera, unless [`models`](Self::models) names one per camera
    /// ([`CameraModel::OpenCv`] by default).
    pub model: CameraModel,
    /// One lens model per camera, in camera order (empty: [`model`](Self::model) for all).
    pub models: Vec<CameraModel>,
    /// What is held ([`Hold`]).
    pub held: Vec<Hold>,
    /// The image size `[width, height]` of every camera, if known (the start's principal
    /// point, the coverage warnings).
    pub image_size: Option<[u32; 2]>,
    /// Robust loss on each corner's residual (pixels).
    pub loss: Loss,
    /// Where the corners' Jacobians come from: the closed form ([`AnalyticChainReprojection`](crate::camera::chain::AnalyticChainReprojection);
    /// also for `Auto`), dual numbers or central differences of [`ChainReprojection`].
    pub jacobian: JacobianSource,
    /// Per camera, a start instead of its own calibration's closed form (empty: none).
    pub starts: Vec<Option<Camera>>,
    /// Each camera's pose in the rig to start from (camera 0's is the identity), instead of
    /// the shared instants'.
    pub start_rig: Option<Vec<Isometry3<f64>>>,
}

impl Default for RigSettings {
    fn default() -> Self {
        Self {
            model: CameraModel::OpenCv,
            models: Vec::new(),
            held: Vec::new(),
            image_size: None,
            loss: Loss::Trivial,
            jacobian: JacobianSource::Analytic,
            starts: Vec::new(),
            start_rig: None,
        }
    }
}

impl RigSettings {
    /// With one lens model for every camera.
    pub fn with_model(mut self, model: CameraModel) -> Self {
        self.model = model;
        self.models.clear();
        self
    }

    /// With one lens model per camera, in camera order.
    pub fn with_models(mut self, models: &[CameraModel]) -> Self {
        self.models = models.to_vec();
        self
    }

    /// With more held: a comma-separated list of a model's parameter names (`k3` for every
    /// camera whose model has it, `1:k3` for camera 1 only), `intrinsics` (`1:intrinsics`)
    /// and `rig` (`2:rig`: camera 2's pose in the rig). The names are checked against the
    /// models when the rig is calibrated.
    ///
    /// ```
    /// use nlls_problems::rig::{Hold, RigSettings};
    /// let s = RigSettings::default().try_with_fixed("k3, 1:intrinsics,rig").unwrap();
    /// assert_eq!(s.held[0], Hold::Parameter { camera: None, name: "k3".into() });
    /// assert_eq!(s.held[1], Hold::Intrinsics(Some(1)));
    /// assert_eq!(s.held[2], Hold::Rig(None));
    /// assert!(RigSettings::default().try_with_fixed("x:k3").is_err());
    /// ```
    pub fn try_with_fixed(mut self, names: &str) -> Result<Self, String> {
        for item in names.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (camera, name) = match item.split_once(':') {
                Some((c, n)) => {
                    let c: usize = c.trim().parse().map_err(|_| {
                        format!(
                            "{item:?}: a held name is NAME or CAMERA:NAME, the camera an index \
                             (0, 1, …)"
                        )
                    })?;
                    (Some(c), n.trim())
                }
                None => (None, item),
            };
            self.held.push(match name {
                "intrinsics" => Hold::Intrinsics(camera),
                "rig" => Hold::Rig(camera),
                _ => Hold::Parameter {
                    camera,
                    name: name.to_string(),
                },
            });
        }
        Ok(self)
    }
}

/// The settings resolved against a rig's cameras.
pub(crate) struct Resolved {
    /// Per camera: its own calibration's settings (model, held parameters, start).
    pub cameras: Vec<CalibrationSettings>,
    /// Per camera: whether its pose in the rig is held (camera 0's always is).
    pub rig_held: Vec<bool>,
}

/// The result of a rig calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct RigFit {
    /// Each camera's estimate, in camera order.
    pub cameras: Vec<Camera>,
    /// Standard errors of each camera's parameters (model order, 0 for held ones); `None`
    /// where the data do not determine every unknown.
    pub camera_std_errors: Option<Vec<Vec<f64>>>,
    /// Each camera's pose in the rig, `rig_T_cam` (`x_rig = rig_T_cam · x_cam`; camera 0's is
    /// the identity).
    pub rig: Vec<Isometry3<f64>>,
    /// Standard errors of each rig pose (translation in the rig's axes, rotation about the
    /// camera's; zero for camera 0 and held ones), with `camera_std_errors`.
    pub rig_std_errors: Option<Vec<PoseStdErrors>>,
    /// The covariance of every free camera parameter and rig pose coordinate, row-major over
    /// [`covariance_order`](Self::covariance_order), with the standard errors.
    pub covariance: Option<Vec<f64>>,
    /// The coordinates of `covariance`: `camera1.fx` for a camera's free parameters, then
    /// `rig1.t.x … rig1.rot.z` for each free rig pose, perturbed as `rig_T_cam · T(q)` (the
    /// translation along the camera's axes, metres; the rotation about them, radians).
    pub covariance_order: Vec<String>,
    /// The target's pose in the rig at each instant, `rig_T_t`, in instant order.
    pub targets: Vec<Isometry3<f64>>,
    /// The instant ids, ascending.
    pub instant_ids: Vec<u64>,
    /// Each camera's start (its own calibration).
    pub starts: Vec<Camera>,
    /// The rig poses the fit started from.
    pub start_rig: Vec<Isometry3<f64>>,
    /// √(Σ‖e_i‖²/N) over all N corners, px.
    pub rms_px: f64,
    /// The same per camera.
    pub camera_rms_px: Vec<f64>,
    /// The same per instant.
    pub instant_rms_px: Vec<f64>,
    /// Corners the outlier test flags (data-row indices, worst first) with their error in px.
    pub flagged_corners: Vec<(usize, f64)>,
    /// Instants whose corners' errors are too large for the noise of the others (indices into
    /// [`instant_ids`](Self::instant_ids), worst first).
    pub flagged_instants: Vec<usize>,
    /// What the data leave weak, in the rig's terms.
    pub warnings: Vec<String>,
    /// The joint solve's solution.
    pub solution: Solution,
    /// Seconds spent on the start (each camera alone, the rig and target poses), before the
    /// joint solve.
    pub start_seconds: f64,
}

/// A rig calibration as a block problem at its start ([`RigData::block_problem`]).
pub struct RigBlocks {
    /// The problem at its start.
    pub problem: BlockProblem,
    /// Each camera's parameter block (its model's parameters).
    pub intrinsics: Vec<ParameterBlockId>,
    /// Each camera's `rig_T_cam` block (camera 0's constant).
    pub rig: Vec<ParameterBlockId>,
    /// Each instant's `rig_T_t` block, the elimination group.
    pub targets: Vec<ParameterBlockId>,
    /// Per camera, the parameters estimated (model order).
    pub free: Vec<Vec<usize>>,
    /// Each camera's model.
    pub models: Vec<CameraModel>,
    /// Whether each camera's rig pose is held.
    pub rig_held: Vec<bool>,
    /// Each camera's start (its own calibration).
    pub starts: Vec<Camera>,
    /// The rig poses at the start.
    pub start_rig: Vec<Isometry3<f64>>,
    /// What the start found weak (each camera's own warnings, prefixed with the camera).
    pub warnings: Vec<String>,
}

impl RigData {
    /// Checks the corners (`(instant id, camera, t_p, uv)`) as [`RigData::from_reader`] does.
    pub fn try_new(corners: &[(u64, usize, [f64; 3], [f64; 2])]) -> Result<Self, DataError> {
        read::group(
            corners
                .iter()
                .map(|&(i, c, p, uv)| (i, c, p, uv, None))
                .collect(),
            None,
        )
    }

    /// Number of corners.
    pub fn len(&self) -> usize {
        self.corners.len()
    }

    /// Whether there are no corners (never, for checked data).
    pub fn is_empty(&self) -> bool {
        self.corners.is_empty()
    }

    /// Number of cameras.
    pub fn num_cameras(&self) -> usize {
        self.cameras.len()
    }

    /// Number of instants.
    pub fn num_instants(&self) -> usize {
        self.instant_ids.len()
    }

    /// The corners, in data order.
    pub fn corners(&self) -> &[RigCorner] {
        &self.corners
    }

    /// The instant ids, ascending.
    pub fn instant_ids(&self) -> &[u64] {
        &self.instant_ids
    }

    /// Camera `k`'s corners as a calibration of its own (its views are the instants it saw,
    /// by id).
    pub fn camera_data(&self, k: usize) -> Option<&CameraData> {
        self.cameras.get(k).map(|c| &c.data)
    }

    /// The number of instants at which each pair of cameras both saw the target, row-major
    /// `N × N` (the diagonal: each camera's own instants).
    pub fn shared_instants(&self) -> Vec<usize> {
        let n = self.cameras.len();
        let mut seen = vec![vec![false; self.instant_ids.len()]; n];
        for (k, c) in self.cameras.iter().enumerate() {
            for &j in &c.instants {
                seen[k][j] = true;
            }
        }
        let mut out = vec![0; n * n];
        for a in 0..n {
            for b in 0..n {
                out[a * n + b] = (0..self.instant_ids.len())
                    .filter(|&j| seen[a][j] && seen[b][j])
                    .count();
            }
        }
        out
    }

    /// An error about camera `k`, at its first line of the file.
    fn camera_error(&self, k: usize, message: String) -> FitError {
        let mut e = DataError::new(message);
        e.file = self.file.clone();
        e.line = self.first_lines.get(k).copied().flatten();
        FitError::Data(e)
    }

    /// The settings resolved for these cameras: each camera's model and held parameters.
    pub(crate) fn resolve(&self, settings: &RigSettings) -> Result<Resolved, FitError> {
        let n = self.cameras.len();
        let models = &settings.models;
        if !models.is_empty() && models.len() < n {
            return Err(self.camera_error(
                models.len(),
                format!(
                    "camera {} has no model: {} model(s) named for {n} cameras (name one for \
                     each camera, or one for all)",
                    models.len(),
                    models.len()
                ),
            ));
        }
        if models.len() > n {
            return Err(FitError::Data(DataError::new(format!(
                "{} models given for {n} camera(s)",
                models.len()
            ))));
        }
        if !settings.starts.is_empty() && settings.starts.len() != n {
            return Err(FitError::Data(DataError::new(format!(
                "{} camera starts given for {n} cameras",
                settings.starts.len()
            ))));
        }
        let model_of = |k: usize| models.get(k).copied().unwrap_or(settings.model);
        let mut fixed: Vec<Vec<bool>> = (0..n)
            .map(|k| vec![false; model_of(k).num_params()])
            .collect();
        let mut rig_held = vec![false; n];
        rig_held[0] = true;
        let check = |c: usize| {
            (c < n).then_some(c).ok_or_else(|| {
                FitError::Data(DataError::new(format!(
                    "held: camera {c} is not in the rig (cameras 0 to {})",
                    n - 1
                )))
            })
        };
        for h in &settings.held {
            match h {
                Hold::Intrinsics(c) => match c {
                    Some(c) => fixed[check(*c)?].fill(true),
                    None => fixed.iter_mut().for_each(|f| f.fill(true)),
                },
                Hold::Rig(c) => match c {
                    Some(c) => rig_held[check(*c)?] = true,
                    None => rig_held.fill(true),
                },
                Hold::Parameter { camera, name } => {
                    let cams: Vec<usize> = match camera {
                        Some(c) => vec![check(*c)?],
                        None => (0..n).collect(),
                    };
                    let mut found = false;
                    for &k in &cams {
                        if let Some(i) = model_of(k).param_index(name) {
                            fixed[k][i] = true;
                            found = true;
                        }
                    }
                    if !found {
                        let models: Vec<String> = cams
                            .iter()
                            .map(|&k| {
                                let m = model_of(k);
                                format!("camera {k} ({m}: {})", m.param_names().join(", "))
                            })
                            .collect();
                        return Err(FitError::Data(DataError::new(format!(
                            "held: no parameter {name:?} in {} (or intrinsics, rig)",
                            models.join("; ")
                        ))));
                    }
                }
            }
        }
        let cameras = fixed
            .into_iter()
            .enumerate()
            .map(|(k, fixed)| CalibrationSettings {
                image_size: settings.image_size,
                model: model_of(k),
                fixed,
                loss: settings.loss,
                jacobian: settings.jacobian,
                start: settings.starts.get(k).cloned().flatten(),
                ..CalibrationSettings::default()
            })
            .collect();
        Ok(Resolved { cameras, rig_held })
    }

    /// The joint problem at its start, as [`RigData::calibrate`] solves it: each camera
    /// calibrated alone by `solver`, the rig and target poses from the shared instants.
    ///
    /// # Errors
    /// As [`RigData::calibrate`], before the joint solve.
    pub fn block_problem(
        &self,
        solver: &impl Solver,
        settings: &RigSettings,
    ) -> Result<RigBlocks, FitError> {
        let resolved = self.resolve(settings)?;
        let alone = self
            .cameras
            .iter()
            .zip(&resolved.cameras)
            .enumerate()
            .map(|(k, (c, s))| {
                c.data
                    .calibrate(solver, s)
                    .map_err(|e| start::in_camera(k, e))
            })
            .collect::<Result<Vec<CameraFit>, FitError>>()?;
        let (start_rig, mut warnings) = match &settings.start_rig {
            Some(r) if r.len() == self.cameras.len() => (r.clone(), Vec::new()),
            Some(r) => {
                return Err(FitError::Data(DataError::new(format!(
                    "{} rig poses given for {} cameras",
                    r.len(),
                    self.cameras.len()
                ))));
            }
            None => start::rig_poses(self, &alone)?,
        };
        if settings.start_rig.is_some() && !resolved.rig_held.iter().all(|&h| h) {
            // A given rig still needs the shared instants to be estimated.
            start::rig_poses(self, &alone)?;
        }
        for (k, a) in alone.iter().enumerate() {
            warnings.extend(a.warnings.iter().map(|w| format!("camera {k}: {w}")));
        }
        let targets = start::target_poses(self, &alone, &start_rig);
        self.build(&resolved, &alone, &start_rig, &targets, settings, warnings)
    }

    /// Calibrates the rig: each camera alone, the rig and target poses from the shared
    /// instants, then `solver` over everything.
    ///
    /// # Errors
    /// A camera without a model or a held name no model has ([`FitError::Data`]); a camera
    /// that cannot be calibrated alone (the error names it); cameras that never see the
    /// target at the same instant as the others, whose relative pose is then undetermined
    /// ([`FitError::Degenerate`]); a failed solve.
    pub fn calibrate(
        &self,
        solver: &impl Solver,
        settings: &RigSettings,
    ) -> Result<RigFit, FitError> {
        let clock = std::time::Instant::now();
        let mut blocks = self.block_problem(solver, settings)?;
        let start_seconds = clock.elapsed().as_secs_f64();
        let mut problem = std::mem::take(&mut blocks.problem);
        problem.set_dense_analysis(false);
        let solution = solver.solve_blocks(&mut problem)?;
        let mut warnings = std::mem::take(&mut blocks.warnings);
        let value = |b: ParameterBlockId| problem.values(b).map_err(build_error);
        let cameras = blocks
            .intrinsics
            .iter()
            .zip(&blocks.models)
            .map(|(&b, &model)| {
                Ok(Camera {
                    model,
                    params: value(b)?.to_vec(),
                })
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        let rig = blocks
            .rig
            .iter()
            .map(|&b| value(b).map(params_to_pose))
            .collect::<Result<Vec<_>, _>>()?;
        let targets = blocks
            .targets
            .iter()
            .map(|&b| value(b).map(params_to_pose))
            .collect::<Result<Vec<_>, _>>()?;
        let uncertainty = covariance(&problem, &blocks, &rig)
            .map_err(|e| {
                warnings.push(format!(
                    "no standard errors: the data do not determine every unknown ({e})"
                ))
            })
            .ok();
        let free_count = blocks.free.iter().map(Vec::len).sum::<usize>()
            + 6 * blocks.rig_held.iter().filter(|&&h| !h).count();
        let (camera_std_errors, rig_std_errors, covariance, covariance_order) = match uncertainty {
            Some(u) => (Some(u.cameras), Some(u.rig), Some(u.matrix), u.order),
            None => (None, None, None, Vec::new()),
        };
        let fit = RigFit {
            cameras,
            camera_std_errors,
            rig,
            rig_std_errors,
            covariance,
            covariance_order,
            targets,
            instant_ids: self.instant_ids.clone(),
            starts: blocks.starts,
            start_rig: blocks.start_rig,
            rms_px: f64::NAN,
            camera_rms_px: Vec::new(),
            instant_rms_px: Vec::new(),
            flagged_corners: Vec::new(),
            flagged_instants: Vec::new(),
            warnings,
            solution,
            start_seconds,
        };
        Ok(fit.with_statistics(self, free_count))
    }

    /// The joint problem at the start: per camera an intrinsics block (a [`Subset`] where
    /// some are held, constant where all are) and a rig pose (constant for camera 0 and held
    /// ones), per instant a target pose, eliminated first.
    fn build(
        &self,
        resolved: &Resolved,
        alone: &[CameraFit],
        start_rig: &[Isometry3<f64>],
        targets: &[Isometry3<f64>],
        settings: &RigSettings,
        warnings: Vec<String>,
    ) -> Result<RigBlocks, FitError> {
        let mut problem = BlockProblem::new();
        let mut intrinsics = Vec::new();
        let mut free: Vec<Vec<usize>> = Vec::new();
        for (k, (a, s)) in alone.iter().zip(&resolved.cameras).enumerate() {
            let n = s.model.num_params();
            let fixed: Vec<bool> = (0..n).map(|i| s.is_fixed(i)).collect();
            let block = add_camera_block(&mut problem, &format!("camera {k}"), &a.camera, &fixed)?;
            free.push((0..n).filter(|&i| !fixed[i]).collect());
            intrinsics.push(block);
        }
        let mut rig = Vec::new();
        for (k, (pose, &held)) in start_rig.iter().zip(&resolved.rig_held).enumerate() {
            let b = add_pose_block(&mut problem, &format!("camera {k} rig_T_cam"), pose)?;
            if held {
                problem.set_constant(b).map_err(build_error)?;
            }
            rig.push(b);
        }
        let target_blocks = targets
            .iter()
            .zip(&self.instant_ids)
            .map(|(p, id)| add_pose_block(&mut problem, &format!("instant {id} rig_T_t"), p))
            .collect::<Result<Vec<_>, _>>()?;
        for c in &self.corners {
            let k = c.camera;
            let model = resolved.cameras[k].model;
            let r = ChainReprojection {
                t_p: c.t_p,
                uv: c.uv,
                model,
                chain: RIG_CHAIN,
            };
            let blocks = [intrinsics[k], rig[k], target_blocks[c.instant]];
            add_chain_residual(
                &mut problem,
                r,
                &blocks,
                settings.jacobian,
                free[k].len(),
                settings.loss,
            )
            .map_err(build_error)?;
        }
        problem
            .set_elimination_group(Some(&target_blocks))
            .map_err(build_error)?;
        Ok(RigBlocks {
            problem,
            intrinsics,
            rig,
            targets: target_blocks,
            free,
            models: resolved.cameras.iter().map(|s| s.model).collect(),
            rig_held: resolved.rig_held.clone(),
            starts: alone.iter().map(|a| a.camera.clone()).collect(),
            start_rig: start_rig.to_vec(),
            warnings,
        })
    }
}

/// What the covariance of the free blocks gives: each camera's standard errors (spread over
/// its model's parameters, 0 for held ones), each rig pose's (zero where held), and the joint
/// matrix with its coordinates' names.
struct Uncertainty {
    cameras: Vec<Vec<f64>>,
    rig: Vec<PoseStdErrors>,
    matrix: Vec<f64>,
    order: Vec<String>,
}

/// [`Uncertainty`] from one covariance of every free camera and rig block.
fn covariance(
    problem: &BlockProblem,
    blocks: &RigBlocks,
    rig: &[Isometry3<f64>],
) -> Result<Uncertainty, String> {
    let constant = |b: ParameterBlockId| problem.is_constant(b).unwrap_or(true);
    let mut chosen = Vec::new();
    let mut order = Vec::new();
    for (k, (&b, free)) in blocks.intrinsics.iter().zip(&blocks.free).enumerate() {
        if !constant(b) {
            chosen.push(b);
            let names = blocks.models[k].param_names();
            order.extend(free.iter().map(|&i| format!("camera{k}.{}", names[i])));
        }
    }
    for (k, &b) in blocks.rig.iter().enumerate() {
        if !constant(b) {
            chosen.push(b);
            order.extend(
                ["t.x", "t.y", "t.z", "rot.x", "rot.y", "rot.z"]
                    .iter()
                    .map(|c| format!("rig{k}.{c}")),
            );
        }
    }
    let cov = if chosen.is_empty() {
        None
    } else {
        Some(problem.covariance(&chosen).map_err(|e| e.to_string())?)
    };
    let range = |b: ParameterBlockId| {
        let cov = cov.as_ref()?;
        let i = cov.blocks.iter().position(|&c| c == b)?;
        Some(cov.ranges[i].clone())
    };
    let cameras = blocks
        .intrinsics
        .iter()
        .zip(&blocks.free)
        .map(|(&b, f)| {
            let n = problem.values(b).map_or(0, <[f64]>::len);
            let mut se = vec![0.0; n];
            if let (Some(r), Some(c)) = (range(b), &cov) {
                for (a, &i) in f.iter().enumerate() {
                    se[i] = c.get(r.start + a, r.start + a).max(0.0).sqrt();
                }
            }
            se
        })
        .collect();
    let poses = blocks
        .rig
        .iter()
        .zip(rig)
        .map(|(&b, pose)| match (range(b), &cov) {
            (Some(r), Some(c)) => {
                let m: Vec<f64> = (0..36)
                    .map(|k| c.get(r.start + k / 6, r.start + k % 6))
                    .collect();
                PoseStdErrors::from_tangent(pose, &m)
            }
            _ => PoseStdErrors {
                translation: [0.0; 3],
                rotation: [0.0; 3],
            },
        })
        .collect();
    Ok(Uncertainty {
        cameras,
        rig: poses,
        matrix: cov.map_or_else(Vec::new, |c| c.covariance.matrix),
        order,
    })
}

/// The family-wise false-positive rate of the per-instant test (as the corners' test).
const INSTANT_FAMILY_RATE: f64 = nlls_solvers::OUTLIER_FAMILY_RATE;

impl RigFit {
    /// The RMS errors overall, per camera and per instant, the flagged corners and instants.
    fn with_statistics(mut self, data: &RigData, free_count: usize) -> Self {
        let norms = &self.solution.block_norms;
        let total: f64 = norms.iter().map(|v| v * v).sum();
        self.rms_px = (total / norms.len().max(1) as f64).sqrt();
        let mut cam = vec![(0.0, 0usize); data.num_cameras()];
        let mut inst = vec![(0.0, 0usize); data.num_instants()];
        for (c, e) in data.corners.iter().zip(norms) {
            cam[c.camera].0 += e * e;
            cam[c.camera].1 += 1;
            inst[c.instant].0 += e * e;
            inst[c.instant].1 += 1;
        }
        let rms = |&(ss, n): &(f64, usize)| (ss / n.max(1) as f64).sqrt();
        self.camera_rms_px = cam.iter().map(rms).collect();
        self.instant_rms_px = inst.iter().map(rms).collect();
        let test = self.solution.outlier_test();
        self.flagged_corners = test.rows.iter().map(|&i| (i, norms[i])).collect();
        // An instant is flagged when the sum of squares of its unflagged corners is too large
        // for σ̂² of all unflagged corners: χ²(2 n − 6) (its target pose takes 6), Bonferroni
        // over the instants, as a camera calibration's views.
        let mut bad = vec![false; norms.len()];
        for &(i, _) in &self.flagged_corners {
            bad[i] = true;
        }
        let mut clean = vec![(0.0, 0usize); data.num_instants()];
        for (i, (c, e)) in data.corners.iter().zip(norms).enumerate() {
            if !bad[i] {
                clean[c.instant].0 += e * e;
                clean[c.instant].1 += 1;
            }
        }
        let (ss_all, kept) = clean
            .iter()
            .fold((0.0, 0), |(s, c), &(ss, n)| (s + ss, c + n));
        let unknowns = 6 * data.num_instants() + free_count;
        let dof = (2 * kept).saturating_sub(unknowns);
        let sigma2 = if dof > 0 { ss_all / dof as f64 } else { 0.0 };
        let m = data.num_instants() as f64;
        let mut flagged: Vec<(usize, f64)> = clean
            .iter()
            .enumerate()
            .filter_map(|(j, &(ss, n))| {
                let df = (2 * n).checked_sub(6).filter(|&d| d > 0)?;
                let p = m * chi2_tail(df, ss / sigma2);
                (sigma2 > 0.0 && p < INSTANT_FAMILY_RATE).then_some((j, p))
            })
            .collect();
        flagged.sort_by(|a, b| a.1.total_cmp(&b.1));
        self.flagged_instants = flagged.into_iter().map(|(j, _)| j).collect();
        if !self.flagged_instants.is_empty() {
            let ids: Vec<String> = self
                .flagged_instants
                .iter()
                .map(|&j| format!("{} ({:.2} px)", self.instant_ids[j], self.instant_rms_px[j]))
                .collect();
            self.warnings.push(format!(
                "instant(s) with errors too large for the noise of the others: {}",
                ids.join(", ")
            ));
        }
        self
    }

    /// Each corner's reprojection error `uv(estimate) − uv_measured` in px, in data order
    /// (NaN for a corner behind its camera, which a converged fit does not have).
    pub fn residuals(&self, data: &RigData) -> Vec<[f64; 2]> {
        data.corners
            .iter()
            .map(|c| {
                let p =
                    self.rig[c.camera].inverse() * self.targets[c.instant] * Point3::from(c.t_p);
                match self.cameras[c.camera].project([p.x, p.y, p.z]) {
                    Some(uv) => [uv[0] - c.uv[0], uv[1] - c.uv[1]],
                    None => [f64::NAN; 2],
                }
            })
            .collect()
    }
}
