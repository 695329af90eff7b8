//! A pinhole camera seen through many views of a target: the model of issue-sized multi-view
//! calibrations, with one intrinsics block `(fx, fy, cx, cy)` shared by every residual and
//! one pose block `cTt` (the target in the camera, [`Se3`]) per view.
//!
//! The equation that holds when the unknowns are right, for target point `t_p` seen at pixel
//! `(u, v)` in view `k`: with `c_p = cTt_k · t_p`,
//!
//! `u = fx · c_p.x / c_p.z + cx`, `v = fy · c_p.y / c_p.z + cy`.
//!
//! Each residual block (2 pixels) touches 10 unknowns whatever the number of views: the
//! [`BlockProblem`] form costs the same per block at 10 views and at 1000. [`DenseViews`]
//! is the same model on the one-block [`Problem`] trait, for comparison.

use crate::geometry::{Se3, pose_to_params};
use crate::sampling::Rng;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use nlls_solvers::{
    AutoDiff, BlockProblem, BuildError, Cost, Euclidean, EvalError, ParameterBlockId,
    PlusJacobians, Problem, Repeat, Residual, Scalar,
};

/// One observed target point: `t_p` (metres, target frame) seen at pixel `uv` in `view`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The view (0-based).
    pub view: usize,
    /// The point in the target frame.
    pub t_p: [f64; 3],
    /// The pixel it was seen at.
    pub uv: [f64; 2],
}

/// Intrinsics `(fx, fy, cx, cy)` in pixels.
pub type Intrinsics = [f64; 4];

/// Projects `c_p` with intrinsics `k`; `None` behind the camera.
#[inline(always)]
fn project<D: Scalar>(k: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
    // Written so that NaN is behind the camera too.
    if c_p[2].re().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let iz = c_p[2].recip();
    Some([k[0] * c_p[0] * iz + k[2], k[1] * c_p[1] * iz + k[3]])
}

/// `c_p = cRt · t_p + c_t` for a pose stored as `[t, R row-major]`.
#[inline(always)]
fn transform<D: Scalar>(pose: &[D], p: &[f64; 3]) -> [D; 3] {
    std::array::from_fn(|i| {
        pose[3 + 3 * i] * p[0] + pose[4 + 3 * i] * p[1] + pose[5 + 3 * i] * p[2] + pose[i]
    })
}

fn behind() -> EvalError {
    EvalError::OutOfDomain {
        block: 0,
        reason: "the target point is behind the camera".into(),
    }
}

/// The reprojection residual of one observation over `[intrinsics, cTt]`, generic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reprojection {
    /// The point in the target frame.
    pub t_p: [f64; 3],
    /// The pixel it was seen at.
    pub uv: [f64; 2],
}

impl Residual for Reprojection {
    #[inline(always)]
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let uv = project(b[0], transform(b[1], &self.t_p)).ok_or_else(behind)?;
        r[0] = uv[0] - self.uv[0];
        r[1] = uv[1] - self.uv[1];
        Ok(())
    }
}

/// [`Reprojection`] with the lecture's closed-form columns: `∂uv/∂(fx, fy, cx, cy)` and, for
/// the pose update `cTt · T(q)`, `∂c_p/∂(x, y, z) = cRt`, `∂c_p/∂(α, β, γ) = cRt (e_i × t_p)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticReprojection(pub Reprojection);

impl Cost for AnalyticReprojection {
    fn num_residuals(&self) -> usize {
        2
    }
    fn tangent_size(&self) -> Option<usize> {
        Some(10)
    }
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError> {
        self.0.residual(params, residuals)
    }
    #[inline]
    fn linearize(
        &self,
        b: &[&[f64]],
        _plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let (k, pose, p) = (b[0], b[1], &self.0.t_p);
        let c = transform(pose, p);
        let uv = project(k, c).ok_or_else(behind)?;
        r[0] = uv[0] - self.0.uv[0];
        r[1] = uv[1] - self.0.uv[1];
        let iz = 1.0 / c[2];
        let (x, y) = (c[0] * iz, c[1] * iz);
        // ∂uv/∂c_p.
        let du = [k[0] * iz, 0.0, -k[0] * x * iz];
        let dv = [0.0, k[1] * iz, -k[1] * y * iz];
        j[..4].copy_from_slice(&[x, 0.0, 1.0, 0.0]);
        j[10..14].copy_from_slice(&[0.0, y, 0.0, 1.0]);
        let rot = &pose[3..12];
        // Columns of ∂c_p/∂q: R e_i (translation), R (e_i × p) (rotation).
        let e_cross_p = [[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]];
        for i in 0..3 {
            let col_t = [rot[i], rot[3 + i], rot[6 + i]];
            let ex = e_cross_p[i];
            let col_r: [f64; 3] = std::array::from_fn(|a| {
                rot[3 * a] * ex[0] + rot[3 * a + 1] * ex[1] + rot[3 * a + 2] * ex[2]
            });
            j[4 + i] = du[0] * col_t[0] + du[2] * col_t[2];
            j[14 + i] = dv[1] * col_t[1] + dv[2] * col_t[2];
            j[7 + i] = du[0] * col_r[0] + du[2] * col_r[2];
            j[17 + i] = dv[1] * col_r[1] + dv[2] * col_r[2];
        }
        Ok(())
    }
}

/// Seeded views of a planar target for tests and benches: the truth and the observations.
#[derive(Debug, Clone)]
pub struct Views {
    /// The true intrinsics.
    pub intrinsics: Intrinsics,
    /// The true target poses in the camera, one per view.
    pub poses: Vec<Isometry3<f64>>,
    /// The observations, view by view.
    pub observations: Vec<Observation>,
}

impl Views {
    /// `views` views of a 10 × 10 grid (2 cm pitch, so `points` ≤ 100 per view, the first
    /// `points` of the grid) from 0.4–0.6 m, tilted up to 30°, pixels with Gaussian noise of
    /// `noise` px; intrinsics (800, 780, 320, 240).
    pub fn synthetic(views: usize, points: usize, noise: f64, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let intrinsics = [800.0, 780.0, 320.0, 240.0];
        let grid: Vec<[f64; 3]> = (0..points.min(100))
            .map(|i| {
                [
                    0.02 * (i % 10) as f64 - 0.09,
                    0.02 * (i / 10) as f64 - 0.09,
                    0.0,
                ]
            })
            .collect();
        let mut poses = Vec::with_capacity(views);
        let mut observations = Vec::with_capacity(views * grid.len());
        for view in 0..views {
            let tilt = UnitQuaternion::from_axis_angle(&rng.axis(), rng.uniform(0.0, 0.52));
            let t = Translation3::new(
                rng.uniform(-0.05, 0.05),
                rng.uniform(-0.05, 0.05),
                rng.uniform(0.4, 0.6),
            );
            let pose = Isometry3::from_parts(t, tilt);
            for p in &grid {
                let c = pose * Point3::new(p[0], p[1], p[2]);
                let uv = [
                    intrinsics[0] * c.x / c.z + intrinsics[2] + noise * rng.gauss(),
                    intrinsics[1] * c.y / c.z + intrinsics[3] + noise * rng.gauss(),
                ];
                observations.push(Observation { view, t_p: *p, uv });
            }
            poses.push(pose);
        }
        Self {
            intrinsics,
            poses,
            observations,
        }
    }

    /// A start near the truth: intrinsics off by 2 %, poses by a few mm and degrees.
    pub fn perturbed_start(&self, seed: u64) -> (Intrinsics, Vec<Isometry3<f64>>) {
        let mut rng = Rng::new(seed);
        let k = self
            .intrinsics
            .map(|v| v * (1.0 + 0.02 * rng.uniform(-1.0, 1.0)));
        let poses = self
            .poses
            .iter()
            .map(|p| {
                let d = Isometry3::from_parts(
                    Translation3::from(rng.gauss3(0.003)),
                    UnitQuaternion::from_scaled_axis(rng.gauss3(0.02)),
                );
                p * d
            })
            .collect();
        (k, poses)
    }

    /// The views as a [`BlockProblem`] from `start`, with [`AnalyticReprojection`] costs or
    /// dual numbers ([`Reprojection`] in [`AutoDiff`]); returns the intrinsics and pose blocks.
    pub fn block_problem(
        &self,
        start: &(Intrinsics, Vec<Isometry3<f64>>),
        analytic: bool,
    ) -> Result<(BlockProblem, ParameterBlockId, Vec<ParameterBlockId>), BuildError> {
        let mut problem = BlockProblem::new();
        let k = problem.add_parameter_block(&start.0, Euclidean::new(4))?;
        let poses = start
            .1
            .iter()
            .map(|p| problem.add_parameter_block(&pose_to_params(p), Se3::default()))
            .collect::<Result<Vec<_>, _>>()?;
        for o in &self.observations {
            let r = Reprojection {
                t_p: o.t_p,
                uv: o.uv,
            };
            if analytic {
                problem.add_residual_block(AnalyticReprojection(r), &[k, poses[o.view]])?;
            } else {
                problem.add_residual_block(AutoDiff::<_, 2, 10>::new(r), &[k, poses[o.view]])?;
            }
        }
        Ok((problem, k, poses))
    }

    /// The same model on the one-block [`Problem`] trait ([`DenseViews`]) and its start.
    pub fn dense_problem(
        &self,
        start: &(Intrinsics, Vec<Isometry3<f64>>),
    ) -> (DenseViews, Vec<f64>) {
        let mut x = start.0.to_vec();
        for p in &start.1 {
            x.extend_from_slice(&pose_to_params(p));
        }
        let space = (
            Euclidean::new(4),
            Repeat::new(Se3::default(), self.poses.len()),
        );
        (
            DenseViews {
                observations: self.observations.clone(),
                space,
            },
            x,
        )
    }
}

/// The multi-view model on the one-block [`Problem`] trait: every residual block receives the
/// whole parameter vector (4 + 12 K ambient values, 4 + 6 K unknowns).
#[derive(Debug, Clone)]
pub struct DenseViews {
    observations: Vec<Observation>,
    space: (Euclidean, Repeat<Se3>),
}

impl Problem for DenseViews {
    type Manifold = (Euclidean, Repeat<Se3>);
    fn manifold(&self) -> &Self::Manifold {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.observations.len()
    }
    fn block_size(&self) -> usize {
        2
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let o = &self.observations[i];
        let pose = &x[4 + 12 * o.view..16 + 12 * o.view];
        let c = transform(pose, &o.t_p);
        let uv = project(&x[..4], c).ok_or_else(behind)?;
        r[0] = uv[0] - o.uv[0];
        r[1] = uv[1] - o.uv[1];
        Ok(())
    }
}

/// The rotation error in radians between two poses, and the translation error.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (
        d.rotation.angle(),
        (a.translation.vector - b.translation.vector).norm(),
    )
}
