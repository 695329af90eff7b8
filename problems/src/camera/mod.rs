//! Camera calibration from a known target seen in several views: a lens model ([`lens`]:
//! OpenCV's `fx, fy, cx, cy, k1, k2, p1, p2, k3` by default, its rational and thin-prism
//! terms, its fisheye model, the double-sphere and extended unified models) and one target pose
//! `cTt` per view — the lecture's "world = chessboard" object pose measurement, with the
//! camera's own parameters unknown too.
//!
//! The equation that holds when the unknowns are right, for target point `t_p` detected at
//! pixel `(u, v)` in view `k`: `(u, v) = project(camera, cTt_k · t_p)` ([`model`]).
//!
//! - [`CameraData`]: the observations (`view,x,y,z,u,v` files of `shared/bench/FORMAT.md`),
//!   checked: every view has at least 4 points, not collinear (6 where they are not on a
//!   plane).
//! - Start: Zhang's closed form for the pinhole models ([`CameraData::closed_form`]:
//!   homographies, a division model for the distortion; for a target that is not planar, the
//!   views' 3 × 4 projections), Scaramuzza's for the wide-angle ones ([`wide`]); no guess
//!   needed.
//! - [`CameraData::calibrate`]: Levenberg-Marquardt (or any solver) over one intrinsics block
//!   and one [`Se3`] pose block per view, the poses eliminated by the Schur complement; any
//!   intrinsic can be held ([`CalibrationSettings::fixed`]), as OpenCV's `CALIB_FIX_*` flags.
//! - [`CameraFit`]: intrinsics with standard errors, per-view poses and RMS, the flagged
//!   corners and views, and warnings where the data leave something weak.
//!
//! ```
//! use nlls_problems::camera::{CalibrationSettings, CameraData};
//! use nlls_solvers::{LevenbergMarquardt, Options};
//! let (data, truth) = CameraData::synthetic(12, 0.2, 7);
//! let settings = CalibrationSettings::default().with_image_size([1280, 1024]);
//! let fit = data.calibrate(&LevenbergMarquardt::new(Options::default()), &settings).unwrap();
//! let se = fit.std_errors.unwrap();
//! assert!((fit.camera.params[0] - truth.fx).abs() < 5.0 * se[0]);
//! assert!(fit.rms_px < 0.3);
//! ```

pub mod chain;
pub mod dependence;
mod division;
mod dlt;
mod homography;
pub mod lens;
pub mod model;
pub(crate) mod read;
pub(crate) mod synthetic;
pub mod wide;
pub(crate) mod zhang;

pub use lens::{Camera, CameraModel, Lens, max_angle};
pub use model::{AnalyticReprojection, INTRINSIC_NAMES, Intrinsics, Reprojection};
pub use synthetic::CameraTruth;

use crate::FitError;
use crate::geometry::{POSE_TANGENT_NAMES, Se3, params_to_pose, pose_to_params};
use crate::io::DataError;
use homography::{PlanarView, StartError};
use nalgebra::{Isometry3, Point3, Vector3};
use nlls_solvers::{
    AutoDiff, BlockProblem, Cost, Euclidean, JacobianSource, Loss, Numeric, ParameterBlockId,
    Solution, Solver, Subset, chi2_tail,
};

/// One detected target point: `t_p` (metres, target frame) seen at pixel `uv` in `view`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// The view's index among the data's views (0-based, in the order of their ids).
    pub view: usize,
    /// The point in the target frame.
    pub t_p: [f64; 3],
    /// The pixel it was detected at (OpenCV's convention: the centre of the top-left pixel
    /// is (0, 0)).
    pub uv: [f64; 2],
}

/// The observations of a calibration: corners of a known target in several views.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraData {
    corners: Vec<Corner>,
    /// The view ids of the file (the `view` column), one per view, ascending.
    view_ids: Vec<u64>,
    /// For each view, the corners' indices in `corners`.
    view_corners: Vec<Vec<usize>>,
}

/// How to calibrate: which intrinsics to hold, the loss, the Jacobian and an optional start.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSettings {
    /// The image size `[width, height]` in pixels, if known: the start's principal point is
    /// its centre, and the warnings about coverage use it.
    pub image_size: Option<[u32; 2]>,
    /// The lens model ([`CameraModel::OpenCv`] by default).
    pub model: CameraModel,
    /// Parameters held at their start value, in the model's [`CameraModel::param_names`]
    /// order; empty or shorter means the rest are free (distortion starts at zero: holding
    /// `k3` means `k3 = 0`, as OpenCV's `CALIB_FIX_K3`).
    pub fixed: Vec<bool>,
    /// Hold `fx / fy` at its start value (OpenCV's `CALIB_FIX_ASPECT_RATIO`).
    pub fix_aspect_ratio: bool,
    /// Robust loss on each corner's residual (pixels).
    pub loss: Loss,
    /// Where the corners' Jacobians come from: the closed form ([`AnalyticReprojection`];
    /// also for `Auto`), dual numbers or central differences of [`Reprojection`].
    pub jacobian: JacobianSource,
    /// A start for the camera instead of the closed form's (its distortion too, of the
    /// settings' model); the poses then come from the homographies (the rays, for a
    /// wide-angle model) with this camera, unless given too.
    pub start: Option<Camera>,
    /// With [`start`](Self::start): each view's `cTt` (in view order), e.g. a previous
    /// result's.
    pub start_poses: Option<Vec<Isometry3<f64>>>,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            image_size: None,
            model: CameraModel::OpenCv,
            fixed: Vec::new(),
            fix_aspect_ratio: false,
            loss: Loss::Trivial,
            jacobian: JacobianSource::Analytic,
            start: None,
            start_poses: None,
        }
    }
}

impl CalibrationSettings {
    /// With the image size.
    pub fn with_image_size(mut self, size: [u32; 2]) -> Self {
        self.image_size = Some(size);
        self
    }

    /// With the lens model; the held parameters are cleared (they are named in the model's
    /// terms: set the model first).
    pub fn with_model(mut self, model: CameraModel) -> Self {
        if model != self.model {
            self.fixed.clear();
        }
        self.model = model;
        self
    }

    /// With the named parameters of the settings' model held (`"k3,p1,p2"`; see
    /// [`CameraModel::param_names`]).
    ///
    /// ```
    /// use nlls_problems::camera::{CalibrationSettings, CameraModel};
    /// let s = CalibrationSettings::default().try_with_fixed("k3, p1,p2").unwrap();
    /// assert_eq!(s.fixed, [false, false, false, false, false, false, true, true, true]);
    /// assert!(CalibrationSettings::default().try_with_fixed("k4").is_err());
    /// let fisheye = CalibrationSettings::default().with_model(CameraModel::Fisheye);
    /// assert!(fisheye.clone().try_with_fixed("k3,k4").is_ok());
    /// assert!(fisheye.try_with_fixed("p1").unwrap_err().contains("fisheye"));
    /// ```
    pub fn try_with_fixed(mut self, names: &str) -> Result<Self, String> {
        let model = self.model;
        self.fixed.resize(model.num_params(), false);
        for name in names.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let i = model.param_index(name).ok_or_else(|| {
                format!(
                    "the {model} model has no parameter {name:?}: its parameters are {}",
                    model.param_names().join(", ")
                )
            })?;
            self.fixed[i] = true;
        }
        Ok(self)
    }

    /// Whether parameter `i` (of the model's) is held.
    pub fn is_fixed(&self, i: usize) -> bool {
        self.fixed.get(i).copied().unwrap_or(false)
    }

    /// What a fit from `camera` holds: `fx / fy` at its value there when the aspect ratio is
    /// fixed (`fx` then follows `fy`), and each of the model's parameters, `fx` included then.
    pub fn held(&self, camera: &Camera) -> (Option<f64>, Vec<bool>) {
        let aspect = self
            .fix_aspect_ratio
            .then(|| camera.params[0] / camera.params[1]);
        let fixed = (0..camera.model.num_params())
            .map(|i| self.is_fixed(i) || (i == 0 && aspect.is_some()))
            .collect();
        (aspect, fixed)
    }
}

/// A calibration as a block problem ([`CameraData::block_problem`]).
pub struct CameraBlocks {
    /// The problem at its start.
    pub problem: BlockProblem,
    /// The camera block (the model's parameters, [`CameraModel::param_names`]).
    pub intrinsics: ParameterBlockId,
    /// One `cTt` block per view, in view order.
    pub poses: Vec<ParameterBlockId>,
    /// The start's camera.
    pub start: Camera,
    /// `fx / fy` held at this value (`fx` then follows `fy`), when the aspect ratio is fixed.
    pub aspect: Option<f64>,
    /// The parameters estimated, by index in the model's order.
    pub free: Vec<usize>,
}

/// The result of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFit {
    /// The estimate: the model and its parameters.
    pub camera: Camera,
    /// Standard errors of the parameters (`σ̂ √diag (JᵀJ)⁻¹`, 0 for held ones), in the model's
    /// [`CameraModel::param_names`] order; `None` if the data do not determine them all.
    pub std_errors: Option<Vec<f64>>,
    /// The parameters' covariance, n × n row-major in the same order (zero rows and columns
    /// for held ones), present when `std_errors` is and something is estimated.
    pub covariance: Option<Vec<f64>>,
    /// The closed-form (or given) start.
    pub start: Camera,
    /// Each view's target pose in the camera, `cTt`, in view order.
    pub poses: Vec<Isometry3<f64>>,
    /// Standard errors of each view's pose, in view order; `None` under a robust loss (the
    /// sandwich covariance is computed for the intrinsics only) or where the data do not
    /// determine every unknown.
    pub pose_std_errors: Option<Vec<PoseStdErrors>>,
    /// The view ids of the data, in the same order.
    pub view_ids: Vec<u64>,
    /// √(Σ‖e_i‖²/N) over the N corners, px (OpenCV's `calibrateCamera` return value).
    pub rms_px: f64,
    /// The same per view.
    pub view_rms_px: Vec<f64>,
    /// Corners the outlier test flags (data-row indices, worst first) with their error in px.
    pub flagged_corners: Vec<(usize, f64)>,
    /// Views whose residuals are too large for the noise of the others (indices into
    /// [`view_ids`](Self::view_ids), worst first).
    pub flagged_views: Vec<usize>,
    /// What the data leave weak, in the problem's terms.
    pub warnings: Vec<String>,
    /// The solver's solution.
    pub solution: Solution,
}

/// Standard errors of one view's pose `cTt`, from its marginal covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseStdErrors {
    /// Of the translation, metres, along the camera's axes.
    pub translation: [f64; 3],
    /// Of the rotation, radians: the small rotations about the target's axes of the update
    /// `cTt · T(q)` (the lecture's α, β, γ).
    pub rotation: [f64; 3],
}

impl PoseStdErrors {
    /// From the 6 × 6 tangent covariance of `pose` (row-major, `[δt, δθ]` in the target
    /// frame): the translation's rotated into the camera frame, `R C Rᵀ`.
    pub(crate) fn from_tangent(pose: &Isometry3<f64>, c: &[f64]) -> Self {
        let r = pose.rotation.to_rotation_matrix();
        let ctt = nalgebra::Matrix3::from_fn(|i, j| c[i * 6 + j]);
        let camera = r.matrix() * ctt * r.matrix().transpose();
        Self {
            translation: [0, 1, 2].map(|i| camera[(i, i)].max(0.0).sqrt()),
            rotation: [3, 4, 5].map(|i| c[i * 6 + i].max(0.0).sqrt()),
        }
    }
}

/// The family-wise false-positive rate of the per-view test (as the corners' test).
const VIEW_FAMILY_RATE: f64 = nlls_solvers::OUTLIER_FAMILY_RATE;

impl CameraData {
    /// Checks the corners (every value finite, each view with ≥ 4 points spanning a plane) and
    /// groups them by view; `view` is an id, views are ordered by it.
    pub fn try_new(corners: &[(u64, [f64; 3], [f64; 2])]) -> Result<Self, DataError> {
        read::group(corners.iter().map(|&(v, p, uv)| (v, p, uv, None)), None)
    }

    /// Number of corners.
    pub fn len(&self) -> usize {
        self.corners.len()
    }

    /// Whether there are no corners (never, for checked data).
    pub fn is_empty(&self) -> bool {
        self.corners.is_empty()
    }

    /// Number of views.
    pub fn num_views(&self) -> usize {
        self.view_ids.len()
    }

    /// The corners, in data order.
    pub fn corners(&self) -> &[Corner] {
        &self.corners
    }

    /// The view ids, ascending.
    pub fn view_ids(&self) -> &[u64] {
        &self.view_ids
    }

    /// Each view as the closed form needs it: the points in their plane's frame, or `None`
    /// for a view whose points are not on a plane.
    pub(crate) fn planar_views(&self) -> Vec<Option<PlanarView>> {
        self.view_corners
            .iter()
            .map(|idx| {
                let pts: Vec<[f64; 3]> = idx.iter().map(|&i| self.corners[i].t_p).collect();
                let t_t_p = read::plane_frame(&pts).ok()?.0;
                let inv = t_t_p.inverse();
                Some(PlanarView {
                    plane: pts
                        .iter()
                        .map(|p| {
                            let q = inv * Point3::from(*p);
                            [q.x, q.y]
                        })
                        .collect(),
                    uv: idx.iter().map(|&i| self.corners[i].uv).collect(),
                    t_t_p,
                })
            })
            .collect()
    }

    /// The views for the general (non-planar) start.
    fn general_views<'a>(&self, planar: &'a [Option<PlanarView>]) -> Vec<dlt::View<'a>> {
        self.view_corners
            .iter()
            .zip(planar)
            .map(|(idx, p)| dlt::View {
                t_p: idx.iter().map(|&i| self.corners[i].t_p).collect(),
                uv: idx.iter().map(|&i| self.corners[i].uv).collect(),
                planar: p.as_ref(),
            })
            .collect()
    }

    /// The start: for the pinhole models, Zhang's closed form for a planar target (the
    /// distortion by a division model common to all views; the principal point from the
    /// views where four or more determine it, else at the image centre when the size is
    /// known) or the projections' DLT where views are not planar; for the wide-angle models,
    /// the closed form of [`wide`] (Scaramuzza's, about the image centre, or the corners'
    /// bounding box's when the size is unknown; planar targets only); or `settings.start`
    /// with the poses from the homographies (rays). Then every corner must be in the start's
    /// field of view.
    pub fn closed_form(
        &self,
        settings: &CalibrationSettings,
    ) -> Result<(Camera, Vec<Isometry3<f64>>), FitError> {
        let model = settings.model;
        let planar = self.planar_views();
        let all_planar: Option<Vec<PlanarView>> = planar.iter().cloned().collect();
        let general = || self.general_views(&planar);
        let views = planar.len();
        let centre = settings
            .image_size
            .map(|[w, h]| [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0]);
        let named = |e: StartError| match e {
            StartError::Homography(i) => FitError::Degenerate(format!(
                "view {}: the homography (or projection) from the target to the image is \
                 degenerate (the corners do not span the image of the target)",
                self.view_ids[i]
            )),
            StartError::Intrinsics(m) => FitError::Degenerate(m),
        };
        let wide_planar = || {
            all_planar.as_ref().ok_or_else(|| {
                FitError::Degenerate(format!(
                    "the {model} model's start needs a planar target in every view"
                ))
            })
        };
        let (camera, poses) = match (&settings.start, &settings.start_poses) {
            (Some(k), _) if k.model != model => {
                return Err(FitError::Data(DataError::new(format!(
                    "the start is a {} camera and the fit's model is {model}",
                    k.model
                ))));
            }
            (Some(k), Some(poses)) if poses.len() == views => (k.clone(), poses.clone()),
            (Some(_), Some(poses)) => {
                return Err(FitError::Data(DataError::new(format!(
                    "the start has {} view poses for {views} views",
                    poses.len(),
                ))));
            }
            (Some(k), None) if model.is_wide_angle() => {
                let poses = wide::poses_for(k, wide_planar()?).map_err(named)?;
                (k.clone(), poses)
            }
            (Some(k), None) => {
                let pinhole = k.to_intrinsics().unwrap_or_else(|| {
                    // The rational terms past the first five only bend the edges: the poses
                    // of the homographies need the pinhole and the first terms.
                    Intrinsics::from_array(std::array::from_fn(|i| k.params[i]))
                });
                let poses = dlt::poses_for(&pinhole, &general()).map_err(named)?;
                (k.clone(), poses)
            }
            (None, _) if model.is_wide_angle() => {
                wide::closed_form(wide_planar()?, self.wide_centre(settings), model)
                    .map_err(named)?
            }
            (None, _) => {
                let (k, poses) = match &all_planar {
                    Some(p) => zhang::closed_form(p, centre).map_err(named)?,
                    None => dlt::closed_form(&general()).map_err(named)?,
                };
                let mut params = k.to_array().to_vec();
                params.resize(model.num_params(), 0.0);
                (Camera { model, params }, poses)
            }
        };
        self.check_field_of_view(&camera, &poses)?;
        Ok((camera, poses))
    }

    /// One fit from each of the double sphere's starts, the lowest cost kept (its `start` says
    /// which); where another minimum is distinct, the covariance mixes both
    /// ([`CameraFit::mix_in`]), and where it is not worse by a likelihood-ratio test (Δχ² =
    /// 2 Δcost / σ̂² below the 95 % point of χ²(1)) the fit says the data do not decide.
    fn calibrate_branches(
        &self,
        solver: &impl Solver,
        settings: &CalibrationSettings,
        starts: Vec<wide::Start>,
    ) -> Result<CameraFit, FitError> {
        let mut fits = Vec::new();
        let mut failure = None;
        for (camera, poses) in starts {
            let one = CalibrationSettings {
                start: Some(camera),
                start_poses: Some(poses),
                ..settings.clone()
            };
            match self.calibrate(solver, &one) {
                Ok(fit) => fits.push(fit),
                Err(e) => failure = Some(e),
            }
        }
        fits.sort_by(|a, b| {
            a.solution
                .report
                .final_cost
                .total_cmp(&b.solution.report.final_cost)
        });
        let mut fits = fits.into_iter();
        let Some(mut best) = fits.next() else {
            return Err(failure.expect("a start was tried"));
        };
        if let Some(other) = fits.next() {
            let dof = (2 * self.len())
                .saturating_sub(6 * self.num_views() + settings.model.num_params())
                .max(1);
            let cost = best.solution.report.final_cost;
            let sigma2 = 2.0 * cost / dof as f64;
            let delta = 2.0 * (other.solution.report.final_cost - cost) / sigma2;
            // The same point reached from both starts is one minimum, not two.
            let apart = |a: &CameraFit, b: &CameraFit| {
                let se = a.std_errors.as_ref().map_or(f64::INFINITY, |s| s[4]);
                (a.camera.params[4] - b.camera.params[4]).abs() > 3.0 * se.min(1.0)
            };
            let distinct = apart(&best, &other);
            if distinct {
                best.mix_in(&other, delta);
            }
            if delta < CHI2_1_95 && distinct {
                let k = |f: &CameraFit| (f.camera.params[4], f.camera.params[0]);
                let ((xi, f), (xi2, f2)) = (k(&best), k(&other));
                best.warnings.push(format!(
                    "the double sphere has two minima the data do not decide between \
                     (Δχ² = {delta:.2}): xi = {xi:.3}, fx = {f:.1} (reported) and xi = \
                     {xi2:.3}, fx = {f2:.1}; the standard errors cover both; xi and the \
                     focal length trade off over these angles (corners nearer the rim, or \
                     --model eucm or fisheye, separate them)"
                ));
            }
        }
        Ok(best)
    }

    /// The double sphere's starts on both branches of ξ, when the closed form is asked for and
    /// gives more than one ([`wide::candidates`]); `None` otherwise.
    fn branch_starts(&self, settings: &CalibrationSettings) -> Option<Vec<wide::Start>> {
        if settings.start.is_some() || settings.model != CameraModel::DoubleSphere {
            return None;
        }
        let views: Option<Vec<PlanarView>> = self.planar_views().into_iter().collect();
        let found = wide::candidates(&views?, self.wide_centre(settings), settings.model).ok()?;
        (found.len() > 1).then_some(found)
    }

    /// The centre the wide-angle start works about (pixels): the image's when its size is
    /// known, else the corners' bounding box's.
    fn wide_centre(&self, settings: &CalibrationSettings) -> [f64; 2] {
        if let Some([w, h]) = settings.image_size {
            return [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
        }
        let (lo, hi) = self.corners.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), c| {
                (
                    [lo[0].min(c.uv[0]), lo[1].min(c.uv[1])],
                    [hi[0].max(c.uv[0]), hi[1].max(c.uv[1])],
                )
            },
        );
        [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0]
    }

    /// Refuses a start under which a corner is outside the model's field of view, naming the
    /// corner, its angle from the axis and the model's limit there.
    fn check_field_of_view(
        &self,
        camera: &Camera,
        poses: &[Isometry3<f64>],
    ) -> Result<(), FitError> {
        for (row, c) in self.corners.iter().enumerate() {
            let p = poses[c.view] * Point3::from(c.t_p);
            if camera.project([p.x, p.y, p.z]).is_none() {
                let theta = (p.x.hypot(p.y)).atan2(p.z).to_degrees();
                return Err(FitError::Data(DataError::new(format!(
                    "corner {row} (view {}) is {theta:.1}° from the optical axis at the start, \
                     outside the {} model's field of view ({:.1}° there){}",
                    self.view_ids[c.view],
                    camera.model,
                    max_angle(camera.model, &camera.params[4..]).to_degrees(),
                    if camera.model.is_wide_angle() {
                        ""
                    } else {
                        ": a lens that sees that far needs --model fisheye, double-sphere or eucm"
                    }
                ))));
            }
        }
        Ok(())
    }

    /// The calibration as a [`BlockProblem`] at the closed-form start (or the settings'
    /// start): the intrinsics block (a [`Subset`] when some are held) and one SE(3) pose block
    /// per view, one residual block per corner with the settings' Jacobian and loss, the poses
    /// in the Schur elimination group. [`CameraData::calibrate`] solves it; a tool can also
    /// evaluate it, e.g. `compare_block_jacobians` of the analytic and the dual-number costs.
    ///
    /// # Errors
    /// As [`CameraData::calibrate`], before the solve.
    pub fn block_problem(&self, settings: &CalibrationSettings) -> Result<CameraBlocks, FitError> {
        let model = settings.model;
        let n = model.num_params();
        // Held parameters named for another model (the model changed after `try_with_fixed`)
        // would hold the wrong ones.
        if !settings.fixed.is_empty() && settings.fixed.len() != n {
            return Err(FitError::Data(DataError::new(format!(
                "the held parameters list {} entries and the {model} model has {n} ({}): set \
                 the model before naming what to hold",
                settings.fixed.len(),
                model.param_names().join(", ")
            ))));
        }
        let (start, poses) = self.closed_form(settings)?;
        let (aspect, fixed) = settings.held(&start);
        let mut problem = BlockProblem::new();
        let free: Vec<usize> = (0..n).filter(|&i| !fixed[i]).collect();
        let k_block = add_camera_block(&mut problem, "camera", &start, &fixed)?;
        let pose_blocks = poses
            .iter()
            .zip(&self.view_ids)
            .map(|(p, id)| add_pose_block(&mut problem, &format!("view {id} c_T_t"), p))
            .collect::<Result<Vec<_>, _>>()?;
        let n_free = free.len();
        for c in &self.corners {
            let r = Reprojection {
                t_p: c.t_p,
                uv: c.uv,
                aspect,
                model,
            };
            let blocks = [k_block, pose_blocks[c.view]];
            let id = match settings.jacobian {
                JacobianSource::Auto | JacobianSource::Analytic => {
                    problem.add_residual_block(AnalyticReprojection(r), &blocks)
                }
                JacobianSource::AutoDiff => add_autodiff(&mut problem, r, n_free, n, &blocks),
                JacobianSource::Numeric => {
                    problem.add_residual_block(Numeric::<_, 2>::new(r), &blocks)
                }
            }
            .map_err(build_error)?;
            if settings.loss != Loss::Trivial {
                problem.set_loss(id, settings.loss).map_err(build_error)?;
            }
        }
        problem
            .set_elimination_group(Some(&pose_blocks))
            .map_err(build_error)?;
        Ok(CameraBlocks {
            problem,
            intrinsics: k_block,
            poses: pose_blocks,
            start,
            aspect,
            free,
        })
    }

    /// A calibration to plan from where the views do not determine the intrinsics (one
    /// view, views parallel to each other or fronto-parallel), which [`CameraData::calibrate`]
    /// refuses or cannot converge on: square pixels and the principal point at the image
    /// centre, the focal length from the views where they give one (Zhang's two constraints
    /// per homography, linear in `1/f²` once the principal point is known, where some view
    /// tilts by 5° or more) and the image's larger side where they do not (a 53° field of
    /// view: only where the plan linearizes, never reported as an estimate), no distortion;
    /// every intrinsic held there and the views' poses fitted by Levenberg-Marquardt. (Left
    /// free, the intrinsics drift to wherever the noise puts the minimum of a nearly flat
    /// valley — a fronto-parallel set's focal length many times the truth, its views metres
    /// away — and the candidates would be planned there.) The planner's
    /// information at this start is singular, or nearly, along what the views leave free.
    /// Its `std_errors` are zero (everything held): read the plan's, not these.
    ///
    /// # Errors
    /// No image size in `settings`, a view that is not planar, or a failed solve.
    pub fn degenerate_start(&self, settings: &CalibrationSettings) -> Result<CameraFit, FitError> {
        if settings.model != CameraModel::OpenCv {
            return Err(FitError::Data(DataError::new(format!(
                "planning from views that do not determine the camera is for the opencv model, \
                 not {}",
                settings.model
            ))));
        }
        let [w, h] = settings.image_size.ok_or_else(|| {
            FitError::Data(DataError::new(
                "the image size is needed to start from views that do not determine the \
                 intrinsics"
                    .to_string(),
            ))
        })?;
        let planar: Option<Vec<PlanarView>> = self.planar_views().into_iter().collect();
        let planar = planar.ok_or_else(|| {
            FitError::Degenerate(
                "the views do not determine the intrinsics, and a start for planning needs a \
                 planar target"
                    .into(),
            )
        })?;
        let centre = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
        let f = zhang::square_pixel_focal(&planar, centre).unwrap_or(w.max(h) as f64);
        let settings = CalibrationSettings {
            start: Some(Camera::pinhole(
                CameraModel::OpenCv,
                f,
                f,
                centre[0],
                centre[1],
            )),
            start_poses: None,
            fixed: vec![true; 9],
            fix_aspect_ratio: false,
            ..settings.clone()
        };
        self.calibrate(&nlls_solvers::LevenbergMarquardt::default(), &settings)
    }

    /// Calibrates: the closed-form start, then `solver` over the intrinsics and the poses.
    ///
    /// From the closed-form start the Gauss-Newton model holds at once: a Levenberg-Marquardt
    /// solver with `initial_damping: 1e-8` (as `nlls fit camera`) takes 4 iterations where the
    /// default 1e-4 takes 7, to the same minimum (`cargo bench --bench camera` prints both).
    ///
    /// # Errors
    /// A degenerate view or set of views ([`FitError::Degenerate`], naming them), a held
    /// intrinsic list that leaves nothing to estimate with no redundancy, or a failed solve.
    pub fn calibrate(
        &self,
        solver: &impl Solver,
        settings: &CalibrationSettings,
    ) -> Result<CameraFit, FitError> {
        if let Some(starts) = self.branch_starts(settings) {
            return self.calibrate_branches(solver, settings, starts);
        }
        let CameraBlocks {
            mut problem,
            intrinsics: k_block,
            poses: pose_blocks,
            start,
            aspect,
            free,
        } = self.block_problem(settings)?;
        let n_free = free.len();
        let n = settings.model.num_params();
        // Only the intrinsics' covariance is reported: from the Schur complement below.
        problem.set_dense_analysis(false);
        let solution = solver.solve_blocks(&mut problem)?;

        let mut k = problem.values(k_block).map_err(build_error)?.to_vec();
        if let Some(a) = aspect {
            k[0] = a * k[1];
        }
        let camera = Camera {
            model: settings.model,
            params: k,
        };
        let poses: Vec<Isometry3<f64>> = pose_blocks
            .iter()
            .map(|&b| params_to_pose(problem.values(b).expect("a block of this problem")))
            .collect();
        let mut warnings = Vec::new();
        let mut covariance = None;
        let std_errors = if free.is_empty() {
            Some(vec![0.0; n])
        } else {
            // The solution's dense covariance when it has one (the intrinsics' free
            // coordinates come first in the tangent order), else the block's own.
            let cov: Result<Vec<f64>, String> = match &solution.covariance {
                Some(c) => Ok((0..n_free * n_free)
                    .map(|k| c.get(k / n_free, k % n_free))
                    .collect()),
                None => problem
                    .covariance(&[k_block])
                    .map(|c| c.covariance.matrix)
                    .map_err(|e| e.to_string()),
            };
            match cov {
                Ok(cov) => {
                    // Spread over all n parameters: held ones have zero rows; with the
                    // aspect fixed, fx = a·fy moves as fy does.
                    let mut full = vec![0.0; n * n];
                    for (a, &i) in free.iter().enumerate() {
                        for (b, &j) in free.iter().enumerate() {
                            full[i * n + j] = cov[a * n_free + b];
                        }
                    }
                    if let Some(a) = aspect {
                        for j in 0..n {
                            full[j] = a * full[n + j];
                        }
                        for i in 0..n {
                            full[i * n] = a * full[i * n + 1];
                        }
                    }
                    let mut out = vec![0.0; n];
                    for (a, &i) in free.iter().enumerate() {
                        out[i] = cov[a * n_free + a].max(0.0).sqrt();
                    }
                    if let Some(a) = aspect {
                        out[0] = a * out[1];
                    }
                    // With the aspect held, fx is fy scaled: their correlation of 1 is the
                    // setting's, not the data's.
                    let mut own = full.clone();
                    if aspect.is_some() {
                        (0..n).for_each(|j| (own[j], own[j * n]) = (0.0, 0.0));
                    }
                    if let Some(d) = dependence::Dependence::from_covariance(&own, n) {
                        warnings.push(d.warning(settings.model));
                    }
                    covariance = Some(full);
                    Some(out)
                }
                Err(e) => {
                    // In the model's terms where the solver finds the free direction, else its words.
                    let named = Self::free_direction(&problem, n, &free);
                    warnings.push(match named {
                        Some(d) => d.warning(settings.model),
                        None => format!(
                            "no standard errors: the data do not determine every intrinsic ({e})"
                        ),
                    });
                    None
                }
            }
        };
        // Each view's pose from the covariance the solve kept (no evaluation per view); the
        // sandwich of a robust loss would cost a full evaluation per view.
        let pose_std_errors = (std_errors.is_some() && settings.loss == Loss::Trivial)
            .then(|| {
                pose_blocks
                    .iter()
                    .zip(&poses)
                    .map(|(&b, pose)| {
                        let c = problem.covariance(&[b]).ok()?;
                        Some(PoseStdErrors::from_tangent(pose, &c.matrix))
                    })
                    .collect::<Option<Vec<_>>>()
            })
            .flatten();
        let fit = CameraFit {
            camera,
            std_errors,
            covariance,
            start,
            poses,
            pose_std_errors,
            view_ids: self.view_ids.clone(),
            rms_px: f64::NAN,
            view_rms_px: Vec::new(),
            flagged_corners: Vec::new(),
            flagged_views: Vec::new(),
            warnings,
            solution,
        };
        Ok(fit
            .with_statistics(self, n_free)
            .with_data_warnings(self, settings))
    }
}

impl CameraData {
    /// Where `JᵀJ` is singular at the fit: the first free direction that moves the camera's
    /// parameters (their free coordinates `free` lead the tangent order), in the model's
    /// parameters, each weighted by its column norm (how much it moves the image); `None` if
    /// the solver finds none.
    fn free_direction(
        problem: &BlockProblem,
        n: usize,
        free: &[usize],
    ) -> Option<dependence::Dependence> {
        let conditioning = problem.conditioning().ok()?;
        let scales = &conditioning.column_norms;
        conditioning.null_directions.iter().find_map(|d| {
            let mut dir = vec![0.0; n];
            for (a, &i) in free.iter().enumerate() {
                dir[i] = d.vector[a] * scales[a];
            }
            dependence::Dependence::exact(dir)
        })
    }
}

impl CameraFit {
    /// The covariance of the camera's parameters as the mixture of this minimum and `other`
    /// (a second minimum `delta` = Δχ² = 2 Δcost / σ̂² above it), each weighted by its
    /// likelihood `exp(−χ²/2)`: `Σ = w₁Σ₁ + w₂Σ₂ + w₁w₂ ΔθΔθᵀ`, so the standard errors cover
    /// both where the data cannot choose (equal weights at Δχ² = 0) and stay this minimum's
    /// where the other is far less likely. The estimate stays this minimum.
    fn mix_in(&mut self, other: &CameraFit, delta: f64) {
        let (Some(a), Some(b)) = (&self.covariance, &other.covariance) else {
            return;
        };
        let n = self.camera.params.len();
        let w2 = 1.0 / (1.0 + (0.5 * delta).exp());
        let w1 = 1.0 - w2;
        let d: Vec<f64> = (0..n)
            .map(|i| self.camera.params[i] - other.camera.params[i])
            .collect();
        let mixed: Vec<f64> = (0..n * n)
            .map(|k| w1 * a[k] + w2 * b[k] + w1 * w2 * d[k / n] * d[k % n])
            .collect();
        self.std_errors = Some((0..n).map(|i| mixed[i * n + i].max(0.0).sqrt()).collect());
        self.covariance = Some(mixed);
    }

    /// The estimate as OpenCV-model intrinsics; `None` for the other models (their
    /// parameters are in [`camera`](Self::camera)).
    pub fn intrinsics(&self) -> Option<Intrinsics> {
        self.camera.to_intrinsics()
    }

    /// The RMS errors overall and per view, the flagged corners and views.
    fn with_statistics(mut self, data: &CameraData, free_intrinsics: usize) -> Self {
        let norms = &self.solution.block_norms;
        let total: f64 = norms.iter().map(|v| v * v).sum();
        let rms_px = (total / norms.len().max(1) as f64).sqrt();
        let view_ss: Vec<f64> = data
            .view_corners
            .iter()
            .map(|idx| idx.iter().map(|&i| norms[i] * norms[i]).sum())
            .collect();
        let view_rms_px = view_ss
            .iter()
            .zip(&data.view_corners)
            .map(|(ss, idx)| (ss / idx.len() as f64).sqrt())
            .collect();
        let test = self.solution.outlier_test();
        let flagged_corners: Vec<(usize, f64)> = test.rows.iter().map(|&i| (i, norms[i])).collect();
        // A view is flagged when the sum of squares of its unflagged corners is too large for
        // σ̂² of all unflagged corners: Σ‖e‖²/σ̂² ~ χ²(2 n_view − 6) (its pose takes 6),
        // Bonferroni over the views. One bad corner is the corner's flag, not its view's.
        let mut bad = vec![false; norms.len()];
        for &(i, _) in &flagged_corners {
            bad[i] = true;
        }
        // Per view: the sum of squares and the count of its unflagged corners.
        let clean: Vec<(f64, usize)> = data
            .view_corners
            .iter()
            .map(|idx| {
                idx.iter()
                    .filter(|&&i| !bad[i])
                    .fold((0.0, 0), |(s, c), &i| (s + norms[i] * norms[i], c + 1))
            })
            .collect();
        let (ss_all, kept) = clean
            .iter()
            .fold((0.0, 0), |(s, c), &(ss, n)| (s + ss, c + n));
        let unknowns = data.view_ids.len() * 6 + free_intrinsics;
        let dof = (2 * kept).saturating_sub(unknowns);
        let sigma2 = if dof > 0 { ss_all / dof as f64 } else { 0.0 };
        let views = data.view_ids.len() as f64;
        let mut flagged_views: Vec<(usize, f64)> = clean
            .iter()
            .enumerate()
            .filter_map(|(v, &(ss, n))| {
                let df = (2 * n).checked_sub(6).filter(|&d| d > 0)?;
                let p = views * chi2_tail(df, ss / sigma2);
                (sigma2 > 0.0 && p < VIEW_FAMILY_RATE).then_some((v, p))
            })
            .collect();
        flagged_views.sort_by(|a, b| a.1.total_cmp(&b.1));
        self.rms_px = rms_px;
        self.view_rms_px = view_rms_px;
        self.flagged_corners = flagged_corners;
        self.flagged_views = flagged_views.into_iter().map(|(v, _)| v).collect();
        self
    }

    /// Each corner's reprojection error `uv(estimate) − uv_measured` in px, in data order
    /// (NaN for a corner behind the camera, which a converged fit does not have).
    pub fn residuals(&self, data: &CameraData) -> Vec<[f64; 2]> {
        data.corners
            .iter()
            .map(|c| {
                let p = self.poses[c.view] * Point3::from(c.t_p);
                match self.camera.project([p.x, p.y, p.z]) {
                    Some(uv) => [uv[0] - c.uv[0], uv[1] - c.uv[1]],
                    None => [f64::NAN; 2],
                }
            })
            .collect()
    }

    /// Warnings from the geometry of the views: too few, all nearly fronto-parallel, corners
    /// only near the image centre.
    fn with_data_warnings(mut self, data: &CameraData, settings: &CalibrationSettings) -> Self {
        let views = data.num_views();
        if views < 3 {
            self.warnings.push(format!(
                "only {views} view(s): the focal lengths and the principal point rest on too \
                 few homographies (OpenCV's guidance: 10–20 views)"
            ));
        }
        // The tilt of each view: the angle between the target's normal and the optical axis.
        let tilts: Vec<f64> = self
            .poses
            .iter()
            .zip(&data.view_corners)
            .map(|(pose, idx)| {
                let pts: Vec<[f64; 3]> = idx.iter().map(|&i| data.corners[i].t_p).collect();
                let normal = read::plane_frame(&pts)
                    .map_or(Vector3::z(), |(f, _)| f.rotation * Vector3::z());
                let n_c = pose.rotation * normal;
                n_c.z.abs().min(1.0).acos().to_degrees()
            })
            .collect();
        let max_tilt = tilts.iter().cloned().fold(0.0, f64::max);
        if max_tilt < FRONTO_PARALLEL_DEG {
            self.warnings.push(format!(
                "every view is within {max_tilt:.0}° of fronto-parallel: the focal lengths are \
                 weakly determined (they trade off against the distance); tilt the target by \
                 20–45° about different axes"
            ));
        }
        if let Some([w, h]) = settings.image_size {
            let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
            let corner_r = cx.hypot(cy);
            let reach = data
                .corners
                .iter()
                .map(|c| ((c.uv[0] - cx).powi(2) + (c.uv[1] - cy).powi(2)).sqrt())
                .fold(0.0, f64::max);
            if reach < COVERAGE * corner_r {
                self.warnings.push(format!(
                    "the corners reach only {:.0} % of the way from the image centre to its \
                     corners: the {} model's outer distortion ({}) is weakly determined \
                     toward the edges; place the target near the image borders too",
                    100.0 * reach / corner_r,
                    self.camera.model,
                    self.camera.model.distortion_names().join(", ")
                ));
            }
            let outside = data
                .corners
                .iter()
                .filter(|c| {
                    !(c.uv[0] >= -0.5
                        && c.uv[1] >= -0.5
                        && c.uv[0] <= w as f64 - 0.5
                        && c.uv[1] <= h as f64 - 0.5)
                })
                .count();
            if outside > 0 {
                self.warnings.push(format!(
                    "{outside} corner(s) lie outside the {w}×{h} image: is the image size right?"
                ));
            }
        }
        if !self.flagged_views.is_empty() {
            let ids: Vec<String> = self
                .flagged_views
                .iter()
                .map(|&v| format!("{} ({:.2} px)", self.view_ids[v], self.view_rms_px[v]))
                .collect();
            self.warnings.push(format!(
                "view(s) with errors too large for the noise of the others: {}",
                ids.join(", ")
            ));
            // One bad view is a bad view; a quarter of them is the model failing everywhere.
            if 4 * self.flagged_views.len() >= views {
                let wider = match self.camera.model {
                    CameraModel::OpenCv => "--model rational, or fisheye for a lens past 120°",
                    CameraModel::Rational | CameraModel::RationalThinPrism => "--model fisheye",
                    _ => "another --model",
                };
                self.warnings.push(format!(
                    "{} of {views} views disagree with the {} model beyond their noise: the \
                     lens is likely not of this model (a systematic misfit); try {wider}",
                    self.flagged_views.len(),
                    self.camera.model
                ));
            }
        }
        self
    }
}

/// The 95 % point of χ²(1).
const CHI2_1_95: f64 = 3.841_458_820_694_124;

/// Below this largest tilt of the target (degrees) the focal length is weakly determined.
pub const FRONTO_PARALLEL_DEG: f64 = 10.0;
/// Corners should reach at least this share of the centre-to-corner distance of the image.
pub const COVERAGE: f64 = 0.5;

/// A camera's parameter block: all free (Euclidean), some held (a [`Subset`]) or all held
/// (constant), `fixed` per parameter; named `name` with its free parameters' names for the
/// solver's messages.
pub(crate) fn add_camera_block(
    problem: &mut BlockProblem,
    name: &str,
    camera: &Camera,
    fixed: &[bool],
) -> Result<ParameterBlockId, FitError> {
    let params = &camera.params[..];
    let n = params.len();
    let held: Vec<usize> = (0..n).filter(|&i| fixed[i]).collect();
    let block = if held.is_empty() || held.len() == n {
        problem.add_parameter_block(params, Euclidean::new(n))
    } else {
        let subset = Subset::new(Euclidean::new(n), &held).map_err(FitError::Solve)?;
        problem.add_parameter_block(params, subset)
    }
    .map_err(build_error)?;
    if held.len() == n {
        problem.set_constant(block).map_err(build_error)?;
    } else {
        let names = camera.model.param_names();
        let free: Vec<&str> = (0..n).filter(|&i| !fixed[i]).map(|i| names[i]).collect();
        problem.set_names(block, name, &free).map_err(build_error)?;
    }
    Ok(block)
}

/// A pose's parameter block (the lecture's update), named `name` for the solver's messages.
pub(crate) fn add_pose_block(
    problem: &mut BlockProblem,
    name: &str,
    pose: &Isometry3<f64>,
) -> Result<ParameterBlockId, FitError> {
    let block = problem
        .add_parameter_block(&pose_to_params(pose), Se3::default())
        .map_err(build_error)?;
    problem
        .set_names(block, name, &POSE_TANGENT_NAMES)
        .map_err(build_error)?;
    Ok(block)
}

pub(crate) fn build_error(e: nlls_solvers::BuildError) -> FitError {
    FitError::Solve(nlls_solvers::Error::InvalidOptions(e.to_string()))
}

/// [`Reprojection`] under dual numbers sized for the free parameters plus the pose.
fn add_autodiff(
    problem: &mut BlockProblem,
    r: Reprojection,
    free: usize,
    params: usize,
    blocks: &[nlls_solvers::ParameterBlockId],
) -> Result<nlls_solvers::ResidualBlockId, nlls_solvers::BuildError> {
    // The pose contributes 6; a constant camera block still counts its columns.
    let n = if free == 0 { params } else { free } + 6;
    fn boxed<const N: usize>(r: Reprojection) -> Box<dyn Cost> {
        Box::new(AutoDiff::<_, 2, N>::new(r))
    }
    let cost: Box<dyn Cost> = match n {
        7 => boxed::<7>(r),
        8 => boxed::<8>(r),
        9 => boxed::<9>(r),
        10 => boxed::<10>(r),
        11 => boxed::<11>(r),
        12 => boxed::<12>(r),
        13 => boxed::<13>(r),
        14 => boxed::<14>(r),
        15 => boxed::<15>(r),
        16 => boxed::<16>(r),
        17 => boxed::<17>(r),
        18 => boxed::<18>(r),
        19 => boxed::<19>(r),
        20 => boxed::<20>(r),
        21 => boxed::<21>(r),
        _ => boxed::<22>(r),
    };
    problem.add_residual_block(BoxedCost(cost), blocks)
}

/// A cost behind a box, so the dual-number size can be picked at run time.
pub(crate) struct BoxedCost(pub(crate) Box<dyn Cost>);

impl Cost for BoxedCost {
    fn num_residuals(&self) -> usize {
        self.0.num_residuals()
    }
    fn tangent_size(&self) -> Option<usize> {
        self.0.tangent_size()
    }
    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
    ) -> Result<(), nlls_solvers::EvalError> {
        self.0.evaluate(params, residuals)
    }
    fn linearize(
        &self,
        params: &[&[f64]],
        plus: &nlls_solvers::PlusJacobians<'_>,
        residuals: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), nlls_solvers::EvalError> {
        self.0.linearize(params, plus, residuals, jacobian)
    }
    fn jacobian_source(&self) -> nlls_solvers::JacobianSource {
        self.0.jacobian_source()
    }
}
