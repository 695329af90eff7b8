//! Plane fitting: `n · p = d` with a unit normal `n`.
//!
//! In the lecture's style the plane gets a coordinate frame whose z axis is `n`; a point lies
//! on the plane when its z coordinate in that frame is zero, so the residual is
//! `r = n · p − d` (the signed distance). The in-plane motion of the frame does not change any
//! residual (a gauge), so only `n` on the unit sphere (2) and `d` (1) are unknowns: 3 degrees of
//! freedom. Closed-form start: the centroid and the eigenvector of the smallest eigenvalue of
//! the centred scatter matrix.
//!
//! ```
//! use nlls_problems::plane::Plane;
//! use nlls_solvers::LevenbergMarquardt;
//! let pts: Vec<[f64; 3]> = (0..50).map(|i| { let (u, v) = ((i % 7) as f64, (i / 7) as f64); [u, v, 0.5 * u - 0.25 * v + 2.0] }).collect();
//! let fit = Plane::new(pts).unwrap().fit(&LevenbergMarquardt::default(), None).unwrap();
//! let n = fit.estimate.normal;
//! assert!((n.x / n.z + 0.5).abs() < 1e-9 && (n.y / n.z - 0.25).abs() < 1e-9);
//! ```

use crate::geometry::{UnitSphere, tangent_basis};
use crate::io::{DataError, MAX_MAGNITUDE, is_usable, read_rows, read_rows_from};
use crate::observability::{PLANE_NAMES, centroid_scatter, check_solution, fmt_axis, scatter_rank};
use crate::{Fit, FitError};
use nalgebra::Vector3;
use nlls_solvers::{Euclidean, EvalError, Problem, Scalar, Solver};
use std::path::Path;

/// Measured points.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    points: Vec<[f64; 3]>,
}

/// A plane `n · p = d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneEstimate {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset d (the signed distance of the origin's projection).
    pub offset: f64,
}

impl Plane {
    /// The CSV columns: `x,y,z`.
    pub const COLUMNS: [&'static str; 3] = ["x", "y", "z"];

    /// Points, at least one, all finite and within ±[`MAX_MAGNITUDE`].
    pub fn new(points: Vec<[f64; 3]>) -> Result<Self, DataError> {
        if points.is_empty() {
            return Err(DataError::new("no points"));
        }
        if let Some(i) = points.iter().position(|p| p.iter().any(|&v| !is_usable(v))) {
            return Err(DataError::new(format!(
                "point {i} is not finite or beyond ±{MAX_MAGNITUDE:e}"
            )));
        }
        Ok(Self { points })
    }

    /// Reads `x,y,z` rows.
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        Self::new(read_rows(path, Self::COLUMNS)?)
    }

    /// Reads `x,y,z` rows from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        Self::new(read_rows_from(reader, name, Self::COLUMNS)?)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// The points.
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// Always false: there is at least one point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The closed form: centroid and smallest-eigenvalue eigenvector of the scatter.
    pub fn closed_form(&self) -> Result<PlaneEstimate, FitError> {
        if self.len() < 3 {
            return Err(FitError::Degenerate(format!(
                "{} points: a plane needs at least 3 points not on one line",
                self.len()
            )));
        }
        // One pass: centroid and scatter; the normal is the scatter's weakest direction.
        let (c, scatter, size) = centroid_scatter(&self.points);
        let (rank, _, v) = scatter_rank(&scatter, size, self.len());
        match rank {
            0 => Err(FitError::Degenerate(
                "all points coincide (identical rows): a plane needs at least 3 points not on one line".into(),
            )),
            1 => Err(FitError::Degenerate(format!(
                "the points lie on one line (direction {}): the plane's rotation about that line cannot be determined",
                fmt_axis(&v[2])
            ))),
            _ => {
                let normal = v[0].normalize();
                Ok(PlaneEstimate { normal, offset: normal.dot(&c) })
            }
        }
    }

    /// The NLLS problem.
    pub fn problem(&self) -> PlaneProblem<'_> {
        PlaneProblem {
            data: self,
            manifold: (UnitSphere, Euclidean::new(1)),
        }
    }

    /// Fits the plane: from `init` or the closed form, refined by `solver`.
    pub fn fit<S: Solver>(
        &self,
        solver: &S,
        init: Option<PlaneEstimate>,
    ) -> Result<Fit<PlaneEstimate>, FitError> {
        let start = match init {
            Some(mut e) => {
                let norm = e.normal.norm();
                if !(norm > 0.0 && norm.is_finite()) {
                    return Err(FitError::Data(DataError::new(
                        "the initial normal is zero or not finite",
                    )));
                }
                e.normal /= norm;
                e
            }
            None => self.closed_form()?,
        };
        if init.is_some() {
            self.closed_form()?; // the same data checks
        }
        let x0 = [start.normal.x, start.normal.y, start.normal.z, start.offset];
        let solution = solver.solve(&self.problem(), &x0)?;
        let warnings = check_solution(&solution, &PLANE_NAMES)?;
        let p = &solution.params;
        let estimate = PlaneEstimate {
            normal: Vector3::new(p[0], p[1], p[2]),
            offset: p[3],
        };
        Ok(Fit {
            estimate,
            start,
            solution,
            warnings,
        })
    }
}

/// [`Plane`] as an nlls problem: one residual `n · p − d` per point.
#[derive(Debug, Clone)]
pub struct PlaneProblem<'a> {
    data: &'a Plane,
    manifold: (UnitSphere, Euclidean),
}

impl Problem for PlaneProblem<'_> {
    type Manifold = (UnitSphere, Euclidean);
    fn manifold(&self) -> &(UnitSphere, Euclidean) {
        &self.manifold
    }
    fn num_blocks(&self) -> usize {
        self.data.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let p = &self.data.points[i];
        r[0] = x[0] * p[0] + x[1] * p[1] + x[2] * p[2] - x[3];
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let p = &self.data.points[i];
        r[0] = x[0] * p[0] + x[1] * p[1] + x[2] * p[2] - x[3];
        // d(n ⊞ u)/du_k at 0 is b_k (n ⊥ b_k), so ∂r/∂u_k = b_k · p.
        let (b1, b2) = tangent_basis(&x[..3]);
        j[0] = b1[0] * p[0] + b1[1] * p[1] + b1[2] * p[2];
        j[1] = b2[0] * p[0] + b2[1] * p[1] + b2[2] * p[2];
        j[2] = -1.0;
        Ok(())
    }
    /// The tangent basis is computed once per pass instead of once per point.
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
        let (b1, b2) = tangent_basis(&x[..3]);
        let (mut cost, mut s) = (0.0, [0.0; 9]); // q1², q1q2, q2², q1, q2, r q1, r q2, r
        let n = blocks.len() as f64;
        for (p, norm) in self.data.points[blocks].iter().zip(squared_norms) {
            let r = x[0] * p[0] + x[1] * p[1] + x[2] * p[2] - x[3];
            *norm = r * r;
            let q1 = b1[0] * p[0] + b1[1] * p[1] + b1[2] * p[2];
            let q2 = b2[0] * p[0] + b2[1] * p[1] + b2[2] * p[2];
            cost += r * r;
            s[0] += q1 * q1;
            s[1] += q1 * q2;
            s[2] += q2 * q2;
            s[3] += q1;
            s[4] += q2;
            s[5] += r * q1;
            s[6] += r * q2;
            s[7] += r;
        }
        h.copy_from_slice(&[s[0], s[1], -s[3], s[1], s[2], -s[4], -s[3], -s[4], n]);
        g.copy_from_slice(&[s[5], s[6], -s[7]]);
        Some(Ok(0.5 * cost))
    }
}
