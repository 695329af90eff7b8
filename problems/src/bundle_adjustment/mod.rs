//! Bundle adjustment on BAL files: cameras and points refined together from their
//! reprojections, the problem Ceres is known for (Agarwal et al., "Bundle Adjustment in the
//! Large", 2010).
//!
//! The equation that holds when the unknowns are right, for point `X_j` seen by camera `i` at
//! pixel `x_ij`: `π(camera_i, X_j) = x_ij`, with the Snavely camera `π` of [`snavely`]. Every
//! camera (9 parameters) and every point (3) is a parameter block; each observation is a
//! residual block over one camera and one point, so the normal equations are sparse and the
//! points are eliminated first (a Schur complement onto the cameras).
//!
//! ```
//! use nlls_problems::bundle_adjustment::{BalProblem, BundleSettings};
//! use nlls_solvers::{LevenbergMarquardt, LinearSolver, Options};
//! let (truth, mut bal) = BalProblem::synthetic(8, 200, 4, 0.5, 1);
//! let solver = LevenbergMarquardt::new(Options {
//!     linear_solver: LinearSolver::SparseSchur,
//!     ..Options::default()
//! });
//! let fit = bal.bundle_adjust(&solver, &BundleSettings::default()).unwrap();
//! assert!(fit.solution.report.is_usable());
//! // At the least-squares minimum: below the cost of the truth, at about 0.5 px.
//! assert!(fit.final_cost < truth.cost().unwrap());
//! assert!((fit.rms_px / 0.5 - 1.0).abs() < 0.5);
//! ```

mod bal_file;
pub mod snavely;
mod synthetic;

pub use snavely::{AnalyticSnavely, CAMERA_SIZE, POINT_SIZE, SnavelyReprojection};
pub use synthetic::Quirks;

use crate::FitError;
use crate::io::DataError;
use nlls_solvers::{
    AutoDiff, BlockProblem, BuildError, Euclidean, Loss, Numeric, ParameterBlockId, Residual,
    Solution, Solver,
};

/// One observation: `point` seen by `camera` at pixel `xy` (origin at the image centre, y up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BalObservation {
    /// The camera (0-based).
    pub camera: usize,
    /// The point (0-based).
    pub point: usize,
    /// The observed pixel.
    pub xy: [f64; 2],
}

/// A bundle-adjustment problem in the BAL layout: cameras `[ω, t, f, k1, k2]`, points, and the
/// observations linking them. Read one with [`BalProblem::read`], make one with
/// [`BalProblem::try_new`] or [`BalProblem::synthetic`].
#[derive(Debug, Clone, PartialEq)]
pub struct BalProblem {
    /// Camera parameters: angle-axis rotation (3), translation (3), focal length, k1, k2.
    pub cameras: Vec<[f64; CAMERA_SIZE]>,
    /// Point coordinates.
    pub points: Vec<[f64; POINT_SIZE]>,
    /// The observations.
    pub observations: Vec<BalObservation>,
}

/// Where the Jacobian of each reprojection comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BalJacobian {
    /// The closed form of [`AnalyticSnavely`].
    #[default]
    Analytic,
    /// Dual numbers over [`SnavelyReprojection`] (12 unknowns per block).
    AutoDiff,
    /// Central differences of [`SnavelyReprojection`].
    Numeric,
}

/// How to set up a bundle adjustment.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BundleSettings {
    /// The Jacobian source.
    pub jacobian: BalJacobian,
    /// The robust loss of every observation (scales in pixels).
    pub loss: Loss,
}

/// A BAL problem as a [`BlockProblem`]: the problem and the handles of its blocks.
#[derive(Debug)]
pub struct BalBlocks {
    /// One residual block per observation, the points in the Schur elimination group.
    pub problem: BlockProblem,
    /// One parameter block per camera.
    pub cameras: Vec<ParameterBlockId>,
    /// One parameter block per point.
    pub points: Vec<ParameterBlockId>,
}

/// How many observations have their point behind the camera (`P_z > 0` in camera coordinates:
/// BAL cameras look down −Z), and the worst of them. The Snavely projection is evaluated there
/// as anywhere else (it maps `P` and `−P` to the same pixel); published files have such
/// observations at their start values, and a solution that keeps some usually has points
/// triangulated on the wrong side.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BehindCameras {
    /// Observations with `P_z > 0`.
    pub count: usize,
    /// Up to [`BehindCameras::WORST`] of them, farthest behind first.
    pub worst: Vec<BehindObservation>,
}

/// One observation whose point is behind its camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BehindObservation {
    /// The observation's index in the file.
    pub observation: usize,
    /// Its camera.
    pub camera: usize,
    /// Its point.
    pub point: usize,
    /// `P_z` (> 0) in the camera's coordinates, in the file's units.
    pub depth: f64,
}

impl BehindCameras {
    /// How many of the worst are listed.
    pub const WORST: usize = 10;
}

/// The outcome of [`BalProblem::bundle_adjust`].
#[derive(Debug, Clone, PartialEq)]
pub struct BundleFit {
    /// The solver's solution (report, timings, per-observation residual norms).
    pub solution: Solution,
    /// ½Σ‖residual‖² at the start, in px².
    pub initial_cost: f64,
    /// ½Σ‖residual‖² at the end, in px² (without the loss).
    pub final_cost: f64,
    /// RMS reprojection error at the start, √(Σ‖residual‖²/observations), in px.
    pub initial_rms_px: f64,
    /// RMS reprojection error at the end, in px.
    pub rms_px: f64,
    /// Observations with their point behind the camera at the start values.
    pub behind_at_start: BehindCameras,
    /// Observations with their point behind the camera at the solution.
    pub behind_at_solution: BehindCameras,
    /// What the data leave weak, in the problem's terms.
    pub warnings: Vec<String>,
    /// Seconds spent building the [`BlockProblem`] (the solve itself is in the report's
    /// timings).
    pub build_seconds: f64,
}

impl BalProblem {
    /// A problem from its parts.
    ///
    /// # Errors
    /// No cameras, points or observations, an index out of range, or a non-finite value.
    pub fn try_new(
        cameras: Vec<[f64; CAMERA_SIZE]>,
        points: Vec<[f64; POINT_SIZE]>,
        observations: Vec<BalObservation>,
    ) -> Result<Self, DataError> {
        if cameras.is_empty() || points.is_empty() || observations.is_empty() {
            return Err(DataError::new(
                "a bundle adjustment needs cameras, points and observations",
            ));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if let Some(i) = cameras.iter().position(|c| !finite(c)) {
            return Err(DataError::new(format!(
                "camera {i} has a non-finite parameter"
            )));
        }
        if let Some(i) = points.iter().position(|p| !finite(p)) {
            return Err(DataError::new(format!(
                "point {i} has a non-finite coordinate"
            )));
        }
        for (k, o) in observations.iter().enumerate() {
            if o.camera >= cameras.len() || o.point >= points.len() || !finite(&o.xy) {
                return Err(DataError::new(format!(
                    "observation {k}: camera {} of {}, point {} of {}, pixel {:?}",
                    o.camera,
                    cameras.len(),
                    o.point,
                    points.len(),
                    o.xy
                )));
            }
        }
        Ok(Self {
            cameras,
            points,
            observations,
        })
    }

    /// ½Σ‖residual‖² over the observations, in px² (Ceres' convention). Points behind their
    /// camera are projected as any other (see [`snavely`]).
    ///
    /// # Errors
    /// [`nlls_solvers::EvalError::OutOfDomain`] when a point lies on its camera's plane
    /// (`P_z = 0`), with the observation's index in `block`.
    pub fn cost(&self) -> Result<f64, nlls_solvers::EvalError> {
        let mut total = 0.0;
        for (k, o) in self.observations.iter().enumerate() {
            let r = self.residual(o).map_err(|e| e.with_block(k))?;
            total += 0.5 * (r[0] * r[0] + r[1] * r[1]);
        }
        Ok(total)
    }

    /// An evaluation error at the start values, named by observation, camera and point.
    fn domain_error(&self, e: &nlls_solvers::EvalError) -> DataError {
        let (k, reason) = match e {
            nlls_solvers::EvalError::OutOfDomain { block, reason } => (*block, reason.clone()),
            nlls_solvers::EvalError::NonFinite { block } => (*block, "not finite".into()),
            other => return DataError::new(other.to_string()),
        };
        let o = &self.observations[k];
        DataError::new(format!(
            "at the start values, observation {k} (camera {}, point {}): {reason}",
            o.camera, o.point
        ))
    }

    /// The observations whose point is behind the camera (`P_z > 0`) at the current
    /// parameters, counted, the farthest behind listed first.
    pub fn behind_cameras(&self) -> BehindCameras {
        let mut behind: Vec<BehindObservation> = self
            .observations
            .iter()
            .enumerate()
            .filter_map(|(k, o)| {
                let depth = snavely::depth(&self.cameras[o.camera], &self.points[o.point]);
                (depth > 0.0).then_some(BehindObservation {
                    observation: k,
                    camera: o.camera,
                    point: o.point,
                    depth,
                })
            })
            .collect();
        let count = behind.len();
        behind.sort_by(|a, b| {
            b.depth
                .total_cmp(&a.depth)
                .then(a.observation.cmp(&b.observation))
        });
        behind.truncate(BehindCameras::WORST);
        BehindCameras {
            count,
            worst: behind,
        }
    }

    /// The residual of one observation at the current parameters.
    fn residual(&self, o: &BalObservation) -> Result<[f64; 2], nlls_solvers::EvalError> {
        let mut r = [0.0; 2];
        SnavelyReprojection { observed: o.xy }
            .residual(&[&self.cameras[o.camera], &self.points[o.point]], &mut r)?;
        Ok(r)
    }

    /// Observations per camera and per point.
    fn counts(&self) -> (Vec<usize>, Vec<usize>) {
        let mut cams = vec![0; self.cameras.len()];
        let mut pts = vec![0; self.points.len()];
        for o in &self.observations {
            cams[o.camera] += 1;
            pts[o.point] += 1;
        }
        (cams, pts)
    }

    /// The problem as a [`BlockProblem`] at the current parameters: one parameter block per
    /// camera and per point (cameras and points no observation touches are held constant),
    /// one residual block per observation with `settings`' Jacobian and loss, the points in
    /// the Schur elimination group (as Ceres' BAL example orders them).
    ///
    /// # Errors
    /// A [`BuildError`] for an invalid loss.
    pub fn block_problem(&self, settings: &BundleSettings) -> Result<BalBlocks, BuildError> {
        let mut problem = BlockProblem::new();
        let (cam_counts, point_counts) = self.counts();
        let mut add = |values: &[f64], seen: usize| -> Result<ParameterBlockId, BuildError> {
            let id = problem.add_parameter_block(values, Euclidean::new(values.len()))?;
            if seen == 0 {
                problem.set_constant(id)?;
            }
            Ok(id)
        };
        let cameras = self
            .cameras
            .iter()
            .zip(&cam_counts)
            .map(|(c, &k)| add(c, k))
            .collect::<Result<Vec<_>, _>>()?;
        let points = self
            .points
            .iter()
            .zip(&point_counts)
            .map(|(p, &k)| add(p, k))
            .collect::<Result<Vec<_>, _>>()?;
        for o in &self.observations {
            let residual = SnavelyReprojection { observed: o.xy };
            let blocks = [cameras[o.camera], points[o.point]];
            let id = match settings.jacobian {
                BalJacobian::Analytic => {
                    problem.add_residual_block(AnalyticSnavely(residual), &blocks)?
                }
                BalJacobian::AutoDiff => problem.add_residual_block(
                    AutoDiff::<_, 2, { CAMERA_SIZE + POINT_SIZE }>::new(residual),
                    &blocks,
                )?,
                BalJacobian::Numeric => {
                    problem.add_residual_block(Numeric::<_, 2>::new(residual), &blocks)?
                }
            };
            if settings.loss != Loss::Trivial {
                problem.set_loss(id, settings.loss)?;
            }
        }
        let observed: Vec<ParameterBlockId> = points
            .iter()
            .zip(&point_counts)
            .filter(|&(_, &k)| k > 0)
            .map(|(&p, _)| p)
            .collect();
        problem.set_elimination_group(Some(&observed))?;
        Ok(BalBlocks {
            problem,
            cameras,
            points,
        })
    }

    /// Refines cameras and points with `solver` (its options choose the linear solver and
    /// the threads; `Auto` takes a Schur complement onto the cameras) and writes the solution
    /// back into `self`.
    ///
    /// Observations whose point is behind the camera are solved as any other (Ceres does the
    /// same) and counted at the start and at the solution ([`BundleFit::behind_at_start`]).
    ///
    /// # Errors
    /// [`FitError::Data`] when a point starts on its camera's plane (`P_z = 0`, where the
    /// projection is not defined), [`FitError::Solve`] when the solver fails.
    pub fn bundle_adjust<S: Solver>(
        &mut self,
        solver: &S,
        settings: &BundleSettings,
    ) -> Result<BundleFit, FitError> {
        let initial_cost = self
            .cost()
            .map_err(|e| FitError::Data(self.domain_error(&e)))?;
        let behind_at_start = self.behind_cameras();
        let built = std::time::Instant::now();
        let mut blocks = self
            .block_problem(settings)
            .map_err(nlls_solvers::Error::Build)?;
        let build_seconds = built.elapsed().as_secs_f64();
        let solution = solver.solve_blocks(&mut blocks.problem)?;
        for (c, id) in self.cameras.iter_mut().zip(&blocks.cameras) {
            c.copy_from_slice(
                blocks
                    .problem
                    .values(*id)
                    .map_err(nlls_solvers::Error::Build)?,
            );
        }
        for (p, id) in self.points.iter_mut().zip(&blocks.points) {
            p.copy_from_slice(
                blocks
                    .problem
                    .values(*id)
                    .map_err(nlls_solvers::Error::Build)?,
            );
        }
        let final_cost = self
            .cost()
            .map_err(|e| FitError::Solve(nlls_solvers::Error::InitialEvaluation(e)))?;
        let m = self.observations.len() as f64;
        let behind_at_solution = self.behind_cameras();
        let mut warnings = self.warnings();
        if behind_at_solution.count > 0 {
            warnings.push(format!(
                "{} observation(s) have their point behind the camera at the solution (P_z > 0; \
                 the first: observation {}): the projection −P/P_z maps a point and its mirror \
                 image through the camera to the same pixel, so these points were most likely \
                 triangulated on the wrong side; their positions are not to be trusted",
                behind_at_solution.count, behind_at_solution.worst[0].observation
            ));
        }
        if solution.report.termination == nlls_solvers::Termination::RankDeficient {
            warnings.push(
                "the normal equations are singular: the cost of a bundle adjustment does not \
                 change under a similarity of the world (7 directions: rotation, translation, \
                 scale), which Levenberg-Marquardt's damping handles and Gauss-Newton cannot; \
                 use Levenberg-Marquardt, or hold cameras constant to fix the gauge"
                    .into(),
            );
        }
        Ok(BundleFit {
            solution,
            initial_cost,
            final_cost,
            initial_rms_px: (2.0 * initial_cost / m).sqrt(),
            rms_px: (2.0 * final_cost / m).sqrt(),
            behind_at_start,
            behind_at_solution,
            warnings,
            build_seconds,
        })
    }

    /// What the observations leave weak: points seen by one camera (their depth is free),
    /// cameras and points no observation touches (held fixed).
    pub fn warnings(&self) -> Vec<String> {
        let (cams, pts) = self.counts();
        let mut out = Vec::new();
        let unseen_cams = cams.iter().filter(|&&k| k == 0).count();
        if unseen_cams > 0 {
            out.push(format!(
                "{unseen_cams} camera(s) observe no point: held at their start values"
            ));
        }
        let unseen = pts.iter().filter(|&&k| k == 0).count();
        if unseen > 0 {
            out.push(format!(
                "{unseen} point(s) are observed by no camera: held at their start values"
            ));
        }
        let single = pts.iter().filter(|&&k| k == 1).count();
        if single > 0 {
            out.push(format!(
                "{single} point(s) are observed by one camera only: their depth along the ray \
                 is not determined by the data (it stays near the start)"
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_matches_the_block_problem() {
        let (_, bal) = BalProblem::synthetic(5, 50, 3, 0.5, 7);
        let blocks = bal.block_problem(&BundleSettings::default()).unwrap();
        let mut total = 0.0;
        for k in 0..blocks.problem.num_residual_blocks() {
            let id = blocks.problem.residual_block(k).unwrap();
            let (r, _) = blocks.problem.linearize_residual_block(id).unwrap();
            total += 0.5 * (r[0] * r[0] + r[1] * r[1]);
        }
        assert!((total / bal.cost().unwrap() - 1.0).abs() < 1e-12);
    }
}
