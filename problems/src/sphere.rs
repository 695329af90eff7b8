//! Sphere fitting: `‖p − c‖ = r`, the centre `c` and radius `r` of a calibration sphere
//! measured by a scanner or a probe.
//!
//! The equation that holds when the unknowns are right is `‖p_i − c‖ − r = 0` for every
//! measured point: the residual is that signed distance from the surface, in metres.
//!
//! - **Linear start** (the algebraic fit): squaring gives `‖p‖² = 2 c · p + k` with
//!   `k = r² − ‖c‖²`, linear in `(c, k)`; least squares over the rows (one pass, the points
//!   taken relative to the first so that a sphere far from the origin keeps its digits), then
//!   `r = √(k + ‖c‖²)`. It weights the points unevenly (by about `2r`) and is biased on a small
//!   cap, far beyond its standard errors on many rows, so the closed form corrects it from the
//!   same sums plus `Σ‖q‖⁴`: the hyper-accurate algebraic fit
//!   (Al-Sharadqah and Chernov), a 5 × 5 generalized eigenproblem without that bias, which
//!   starts the refinement within a standard error of the geometric minimum.
//! - **Refinement**: Newton on the geometric residual over `(c, r)`, Euclidean, with the
//!   analytic Jacobian `[−uᵀ, −1]`, `u = (p − c)/‖p − c‖` the outward unit normal.
//! - **Degenerate data, named**: fewer than 4 points, points on one line, and points in one
//!   plane (a circle or a flat patch: every sphere through the circle fits, the centre can slide
//!   along the plane's normal).
//! - Per-point noise σ_i ([`Sphere::with_sigmas`], the CSV column `sigma`) weights the residuals
//!   by `1/σ_i`; the start stays unweighted.
//!
//! ```
//! use nlls_problems::sphere::Sphere;
//! use nlls_solvers::LevenbergMarquardt;
//! // 40 points on a cap of a sphere of radius 50 mm centred at (0.1, 0.2, 0.3) m.
//! let points: Vec<[f64; 3]> = (0..40)
//!     .map(|i| {
//!         let (polar, azimuth) = (0.5 * (i % 5 + 1) as f64 / 5.0, 0.7 * i as f64);
//!         let u = [polar.sin() * azimuth.cos(), polar.sin() * azimuth.sin(), polar.cos()];
//!         [0.1 + 0.05 * u[0], 0.2 + 0.05 * u[1], 0.3 + 0.05 * u[2]]
//!     })
//!     .collect();
//! let fit = Sphere::new(points).unwrap().fit(&LevenbergMarquardt::default(), None).unwrap();
//! assert!((fit.estimate.radius - 0.05).abs() < 1e-9);
//! assert!((fit.estimate.center.z - 0.3).abs() < 1e-9);
//! ```
//!
//! The same fit through [`Module`], as the CLI and the Python package
//! call it:
//!
//! ```
//! use nlls_problems::module::{Module, ModuleOptions, Quantity};
//! use nlls_problems::sphere::Sphere;
//! use nlls_solvers::LevenbergMarquardt;
//! let points: Vec<[f64; 3]> = (0..30)
//!     .map(|i| {
//!         let (polar, azimuth) = (0.2 + 0.05 * (i % 6) as f64, 0.9 * i as f64);
//!         [polar.sin() * azimuth.cos(), polar.sin() * azimuth.sin(), polar.cos()]
//!     })
//!     .collect();
//! let data = Sphere::new(points).unwrap();
//! let options = ModuleOptions::default();
//! let fit = data.fit_module(&LevenbergMarquardt::default(), None, &options).unwrap();
//! let values = Sphere::values(&fit.estimate, &options);
//! assert_eq!(values[1].0, "radius");
//! assert!(matches!(values[1].1, Quantity::Scalar(r) if (r - 1.0).abs() < 1e-9));
//! ```

use crate::io::{DataError, check_points, open};
use crate::module::{
    CandidateSet, Coordinates, DegenerateStart, Design, Example, Group, Guess, Input, InputData,
    InputKind, Module, ModuleOptions, Planning, PointRows, Quantity, StdError, Unit, WithProblem,
    required, take_inputs,
    text::{mm, mm3},
    with_sigmas,
};
use crate::observability::{centroid_scatter, check_solution, fmt_axis, scatter_rank};
use crate::row_sigma::read_points;
use crate::row_sigma::{inverse_sigmas, scale};
use crate::sampling::{Rng, Spec, Synthetic};
use crate::sums::{add_row, upper_outer};
use crate::{Fit, FitError};
use nalgebra::{Matrix3, Matrix4, Matrix5, Vector3, Vector4};
use nlls_solvers::{Covariance, Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
use std::path::Path;

/// Points measured on a sphere's surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Sphere {
    points: Vec<[f64; 3]>,
    /// `1/σ_i` per point, when the points' noise is known per row.
    inverse_sigmas: Option<Vec<f64>>,
}

/// A sphere `‖p − c‖ = r`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereEstimate {
    /// The centre `c`, metres.
    pub center: Vector3<f64>,
    /// The radius `r`, metres (positive).
    pub radius: f64,
}

impl Sphere {
    /// The CSV columns: `x,y,z`.
    pub const COLUMNS: [&'static str; 3] = ["x", "y", "z"];

    /// Points, at least one, all finite and within ±[`MAX_MAGNITUDE`](crate::io::MAX_MAGNITUDE).
    pub fn new(points: Vec<[f64; 3]>) -> Result<Self, DataError> {
        check_points(&points)?;
        Ok(Self {
            points,
            inverse_sigmas: None,
        })
    }

    /// The points with a noise standard deviation σ_i each (metres, along the surface normal);
    /// the residual of point i becomes `(‖p_i − c‖ − r)/σ_i`. Every σ_i positive and finite.
    pub fn with_sigmas(mut self, sigmas: Vec<f64>) -> Result<Self, DataError> {
        self.inverse_sigmas = Some(inverse_sigmas(&sigmas, self.len())?);
        Ok(self)
    }

    /// `1/σ_i` per point, if the points carry their own noise.
    pub fn inverse_sigmas(&self) -> Option<&[f64]> {
        self.inverse_sigmas.as_deref()
    }

    /// Reads `x,y,z[,sigma]` rows (see [`Self::with_sigmas`]).
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads `x,y,z[,sigma]` rows from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let (points, sigmas) = read_points(reader, name)?;
        let sphere = Self::new(points)?;
        if sigmas.is_empty() {
            Ok(sphere)
        } else {
            sphere.with_sigmas(sigmas)
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: there is at least one point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points.
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// Refuses data that cannot determine a sphere, naming why: fewer than 4 points, points
    /// that coincide, lie on one line or in one plane.
    fn check_spread(&self) -> Result<(), FitError> {
        self.moments().check()
    }

    /// One pass over the points for the algebraic fit and the spread check.
    fn moments(&self) -> Moments {
        // Relative to the first point, q = p − p0, so that a sphere far from the origin keeps
        // its digits: Σq, Σqqᵀ (upper triangle), Σ‖q‖²q and Σ‖q‖².
        let p0 = self.points[0];
        let (mut s1, mut s2, mut s3, mut s4, mut s5) = ([0.0; 3], [0.0; 6], [0.0; 3], 0.0, 0.0);
        for p in &self.points {
            let q = [p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]];
            let qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
            for k in 0..3 {
                s1[k] += q[k];
                s3[k] += qq * q[k];
            }
            s2[0] += q[0] * q[0];
            s2[1] += q[0] * q[1];
            s2[2] += q[0] * q[2];
            s2[3] += q[1] * q[1];
            s2[4] += q[1] * q[2];
            s2[5] += q[2] * q[2];
            s4 += qq;
            s5 += qq * qq;
        }
        // The scale for "zero spread": the points' distance from the origin plus their RMS
        // spread (Σ‖q‖² bounds the spread about the centroid).
        let n = self.len() as f64;
        let far = p0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let size = far + (s4 / n).sqrt();
        Moments {
            n: self.len(),
            p0: Vector3::from(p0),
            s1: Vector3::from(s1),
            s2: Matrix3::new(
                s2[0], s2[1], s2[2], s2[1], s2[3], s2[4], s2[2], s2[4], s2[5],
            ),
            s3: Vector3::from(s3),
            s4,
            s5,
            size,
        }
    }

    /// The algebraic fit: `‖p‖² = 2 c · p + k` by least squares (the linear start), then
    /// corrected for the bias it has on a cap by the hyper-accurate fit of the same sums
    /// (see [`Sphere`]'s module docs); the linear start where that correction is undefined.
    pub fn closed_form(&self) -> Result<SphereEstimate, FitError> {
        let m = self.moments();
        m.check()?;
        // The linear fit's factorization is also the refusal of a near-plane set.
        let linear = m.linear_fit()?;
        Ok(m.hyper_fit().unwrap_or(linear))
    }

    /// The NLLS problem over `(c, r)`.
    pub fn problem(&self) -> SphereProblem<'_> {
        SphereProblem {
            data: self,
            manifold: Euclidean::new(4),
        }
    }

    /// Fits the sphere: from `init` or the algebraic fit, refined by `solver`.
    pub fn fit<S: Solver>(
        &self,
        solver: &S,
        init: Option<SphereEstimate>,
    ) -> Result<Fit<SphereEstimate>, FitError> {
        let start = match init {
            Some(e) => {
                self.check_spread()?;
                if !(e.radius > 0.0 && e.radius.is_finite()) {
                    return Err(FitError::Data(DataError::new(format!(
                        "the initial radius must be positive and finite, got {}",
                        e.radius
                    ))));
                }
                e
            }
            None => self.closed_form()?,
        };
        let c = start.center;
        let solution = solver.solve(&self.problem(), &[c.x, c.y, c.z, start.radius])?;
        let warnings = check_solution(&solution, &SPHERE_NAMES)?;
        let p = &solution.params;
        if !(p[3] > 0.0) {
            return Err(FitError::Degenerate(format!(
                "the fit ends at a radius of {} m: the points do not lie on a sphere",
                p[3]
            )));
        }
        Ok(Fit {
            estimate: SphereEstimate {
                center: Vector3::new(p[0], p[1], p[2]),
                radius: p[3],
            },
            start,
            solution,
            warnings,
        })
    }
}

/// The sums of one pass over the points, relative to the first point `p0`.
struct Moments {
    n: usize,
    p0: Vector3<f64>,
    s1: Vector3<f64>,
    s2: Matrix3<f64>,
    s3: Vector3<f64>,
    s4: f64,
    /// Σ‖q‖⁴, for the hyper-accurate fit's moment matrix.
    s5: f64,
    size: f64,
}

impl Moments {
    /// The linear start: rows a = [2q, 1], right-hand side ‖q‖², `N z = b` with
    /// `N = Σ aaᵀ`, `b = Σ a‖q‖²`, `z = (c − p0, k)`, then `r = √(k + ‖c − p0‖²)`.
    fn linear_fit(&self) -> Result<SphereEstimate, FitError> {
        let mut n = Matrix4::<f64>::zeros();
        n.fixed_view_mut::<3, 3>(0, 0).copy_from(&(self.s2 * 4.0));
        n.fixed_view_mut::<3, 1>(0, 3).copy_from(&(self.s1 * 2.0));
        n.fixed_view_mut::<1, 3>(3, 0)
            .copy_from(&(self.s1 * 2.0).transpose());
        n[(3, 3)] = self.n as f64;
        let b = Vector4::new(2.0 * self.s3.x, 2.0 * self.s3.y, 2.0 * self.s3.z, self.s4);
        // Jacobi scaling, so that the tolerance of the factorization is relative.
        let d = Vector4::from_fn(|i, _| 1.0 / n[(i, i)].sqrt().max(f64::MIN_POSITIVE));
        let scaled = Matrix4::from_fn(|i, j| n[(i, j)] * d[i] * d[j]);
        let degenerate = || {
            FitError::Degenerate(
                "the points do not determine a sphere (nearly in one plane or on one line)".into(),
            )
        };
        let z = scaled
            .cholesky()
            .ok_or_else(degenerate)?
            .solve(&b.component_mul(&d))
            .component_mul(&d);
        let c = Vector3::new(z[0], z[1], z[2]);
        let r2 = z[3] + c.norm_squared();
        if !(r2 > 0.0 && r2.is_finite()) {
            return Err(degenerate());
        }
        Ok(SphereEstimate {
            center: self.p0 + c,
            radius: r2.sqrt(),
        })
    }

    /// The hyper-accurate algebraic fit (Al-Sharadqah and Chernov, "Error analysis for circle
    /// fitting algorithms", 2009, in three dimensions): the sphere `A‖q‖² + b·q + d = 0`
    /// minimizing `AᵀMA` (`M` the mean of `zzᵀ`, `z = [‖q‖², q, 1]`) subject to `AᵀHA = 1`,
    /// `H = 2T − P` (Taubin's and Pratt's constraints), which cancels the linear fit's
    /// second-order bias, so that the geometric refinement starts next to its minimum.
    /// `None` when the generalized eigenproblem has no usable solution.
    fn hyper_fit(&self) -> Option<SphereEstimate> {
        let n = self.n as f64;
        // Coordinates scaled by their RMS distance from p0, so that M's entries are O(1).
        let s = (self.s4 / n).sqrt();
        if !(s > 0.0 && s.is_finite()) {
            return None;
        }
        let (z, q) = (self.s4 / (n * s * s), self.s1 / (n * s));
        let (zq, qq, zz) = (
            self.s3 / (n * s * s * s),
            self.s2 / (n * s * s),
            self.s5 / (n * s * s * s * s),
        );
        let mut mm = Matrix5::<f64>::zeros();
        let mut hh = Matrix5::<f64>::zeros();
        (mm[(0, 0)], mm[(4, 4)]) = (zz, 1.0);
        (mm[(0, 4)], mm[(4, 0)]) = (z, z);
        hh[(0, 0)] = 8.0 * z;
        (hh[(0, 4)], hh[(4, 0)]) = (2.0, 2.0);
        for k in 0..3 {
            (mm[(0, 1 + k)], mm[(1 + k, 0)]) = (zq[k], zq[k]);
            (mm[(1 + k, 4)], mm[(4, 1 + k)]) = (q[k], q[k]);
            for l in 0..3 {
                mm[(1 + k, 1 + l)] = qq[(k, l)];
            }
            (hh[(0, 1 + k)], hh[(1 + k, 0)]) = (4.0 * q[k], 4.0 * q[k]);
            hh[(1 + k, 1 + k)] = 1.0;
        }
        // M A = η H A for the smallest positive η: with M = Y², w = Y A, the largest
        // eigenvalue 1/η of Y⁻¹ H Y⁻¹. Points exactly on a sphere make M singular, its null
        // vector the answer.
        let eigen = mm.symmetric_eigen();
        let (lo, hi) = (eigen.eigenvalues.min(), eigen.eigenvalues.max());
        let a = if lo <= 1e-13 * hi {
            eigen
                .eigenvectors
                .column(eigen.eigenvalues.imin())
                .into_owned()
        } else if lo > 0.0 {
            let v = &eigen.eigenvectors;
            let y_inv = v
                * Matrix5::from_diagonal(&eigen.eigenvalues.map(|l| 1.0 / l.sqrt()))
                * v.transpose();
            let c = y_inv * hh * y_inv;
            let c = (c + c.transpose()) * 0.5;
            let ce = c.symmetric_eigen();
            let k = ce.eigenvalues.imax();
            if !(ce.eigenvalues[k] > 0.0) {
                return None;
            }
            y_inv * ce.eigenvectors.column(k)
        } else {
            return None;
        };
        // A‖q̃‖² + b·q̃ + d = 0: centre −b/(2A), radius² ‖b‖²/(4A²) − d/A (scaled units).
        let (big_a, b, d) = (a[0], Vector3::new(a[1], a[2], a[3]), a[4]);
        let c = -b / (2.0 * big_a);
        let r2 = c.norm_squared() - d / big_a;
        let estimate = SphereEstimate {
            center: self.p0 + c * s,
            radius: r2.sqrt() * s,
        };
        let finite = estimate.center.iter().all(|v| v.is_finite()) && estimate.radius.is_finite();
        (r2 > 0.0 && finite).then_some(estimate)
    }

    /// Fewer than 4 points, or points that coincide, lie on one line or in one plane, are
    /// refused by name.
    fn check(&self) -> Result<(), FitError> {
        if self.n < 4 {
            return Err(FitError::Degenerate(format!(
                "{} points: a sphere needs at least 4 points not in one plane",
                self.n
            )));
        }
        let scatter = self.s2 - self.s1 * self.s1.transpose() / self.n as f64;
        let (rank, _, v) = scatter_rank(&scatter, self.size, self.n);
        match rank {
            0 => Err(FitError::Degenerate(
                "all points coincide: a sphere needs at least 4 points not in one plane".into(),
            )),
            1 => Err(FitError::Degenerate(format!(
                "the points lie on one line (direction {}): a sphere needs at least 4 points not in one plane",
                fmt_axis(&v[2])
            ))),
            2 => Err(FitError::Degenerate(format!(
                "the points lie in one plane (normal {}), on a circle or a flat patch: every sphere through that circle fits, so the centre along the normal and the radius cannot be determined; measure points off the plane",
                fmt_axis(&v[0])
            ))),
            _ => Ok(()),
        }
    }
}

/// [`Sphere`] as an nlls problem: one residual `‖p − c‖ − r` per point, parameters
/// `[cx, cy, cz, r]`.
#[derive(Debug, Clone)]
pub struct SphereProblem<'a> {
    data: &'a Sphere,
    manifold: Euclidean,
}

/// The model is undefined at the centre (no surface normal there).
fn at_center(block: usize) -> EvalError {
    EvalError::OutOfDomain {
        block,
        reason: "the point is at the sphere's centre".into(),
    }
}

impl Problem for SphereProblem<'_> {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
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
        let d = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
        let squared = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if squared.re() == 0.0 {
            return Err(at_center(i));
        }
        r[0] = (squared.sqrt() - x[3]) * scale(self.data.inverse_sigmas(), i);
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let p = &self.data.points[i];
        let d = Vector3::new(p[0] - x[0], p[1] - x[1], p[2] - x[2]);
        let rho = d.norm();
        if rho == 0.0 {
            return Err(at_center(i));
        }
        let s = scale(self.data.inverse_sigmas(), i);
        r[0] = (rho - x[3]) * s;
        // ∂‖p − c‖/∂c = −u, ∂/∂r = −1.
        let u = d * (s / rho);
        j.copy_from_slice(&[-u.x, -u.y, -u.z, -s]);
        Ok(())
    }
    /// One pass of the rows without a Jacobian buffer per row.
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
        // Sums over the rows (weights w = 1/σ²) of uuᵀ (6), u (3), e·u (3), e, w and w·e², with
        // the Jacobian row −[u, 1]: H = Σ w [uuᵀ, u; uᵀ, 1], g = −Σ w e [u; 1].
        let first = blocks.start;
        let points = &self.data.points[blocks];
        let sums = match self.data.inverse_sigmas() {
            None => row_sums(points, x, squared_norms, |_| 1.0),
            Some(s) => row_sums(points, x, squared_norms, |k| s[first + k] * s[first + k]),
        };
        let s = match sums {
            Ok(s) => s,
            Err(k) => return Some(Err(at_center(first + k))),
        };
        let (wsum, cost) = (s[13], s[14]);
        h.copy_from_slice(&[
            s[0], s[1], s[2], s[6], //
            s[1], s[3], s[4], s[7], //
            s[2], s[4], s[5], s[8], //
            s[6], s[7], s[8], wsum,
        ]);
        g.copy_from_slice(&[-s[9], -s[10], -s[11], -s[12]]);
        Some(Ok(0.5 * cost))
    }
}

/// The sums of the sphere's normal equations over `points` (see
/// [`SphereProblem::normal_equations`]), each row's `w e²` written to `squared_norms`; the
/// index of a point at the centre as the error. Each sum is added to row by row, in row order.
/// For speed:
/// - the sums are one array ([`add_row`]);
/// - rows go in pairs, so that their square roots and divisions are one vector instruction each
///   (they are what a row waits on);
/// - `weight` is a closure, so that the unweighted case compiles without its multiplications.
#[inline(always)]
fn row_sums(
    points: &[[f64; 3]],
    x: &[f64],
    squared_norms: &mut [f64],
    weight: impl Fn(usize) -> f64,
) -> Result<[f64; 16], usize> {
    let (c, radius) = ([x[0], x[1], x[2]], x[3]);
    let mut s = [0.0; 16];
    let mut add = |d: [f64; 3], rho: f64, inv: f64, w: f64, norm: &mut f64| {
        let u = [d[0] * inv, d[1] * inv, d[2] * inv];
        let e = rho - radius;
        let (wu, we) = ([w * u[0], w * u[1], w * u[2]], w * e);
        *norm = we * e;
        let uu = upper_outer(wu, u);
        let row = [
            uu[0],
            uu[1],
            uu[2],
            uu[3],
            uu[4],
            uu[5],
            wu[0],
            wu[1],
            wu[2],
            we * u[0],
            we * u[1],
            we * u[2],
            we,
            w,
            *norm,
            0.0,
        ];
        add_row(&mut s, row);
    };
    let offset = |p: &[f64; 3]| [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
    let squared = |d: &[f64; 3]| d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let pairs = points
        .chunks_exact(2)
        .zip(squared_norms.chunks_exact_mut(2));
    let mut k = 0;
    for (p, norm) in pairs {
        let d = [offset(&p[0]), offset(&p[1])];
        let rho = [squared(&d[0]).sqrt(), squared(&d[1]).sqrt()];
        if rho[0] == 0.0 || rho[1] == 0.0 {
            return Err(k + usize::from(rho[0] != 0.0));
        }
        let inv = [1.0 / rho[0], 1.0 / rho[1]];
        let (first, second) = norm.split_at_mut(1);
        add(d[0], rho[0], inv[0], weight(k), &mut first[0]);
        add(d[1], rho[1], inv[1], weight(k + 1), &mut second[0]);
        k += 2;
    }
    if let (Some(p), Some(norm)) = (points.get(k), squared_norms.get_mut(k)) {
        let d = offset(p);
        let rho = squared(&d).sqrt();
        if rho == 0.0 {
            return Err(k);
        }
        add(d, rho, 1.0 / rho, weight(k), norm);
    }
    Ok(s)
}

/// Coordinates of a sphere.
pub const SPHERE_NAMES: [&str; 4] = ["centre x", "centre y", "centre z", "radius"];

/// The radius of the generated sphere: 50 mm, a common calibration sphere.
pub const SPHERE_RADIUS: f64 = 0.05;

impl Sphere {
    /// Points on a cap of aperture `spec.cap_deg` about a random axis of a sphere of radius
    /// [`SPHERE_RADIUS`] centred in the 1 m cube, uniform over the cap's area, with noise
    /// `spec.sigma` per axis; outliers move 5–20 mm out along the normal (dust, a reflection).
    pub fn synthetic(seed: u64, spec: Spec) -> Synthetic<Self, SphereEstimate> {
        let mut g = Rng::new(seed);
        let center = Vector3::new(
            g.uniform(-0.5, 0.5),
            g.uniform(-0.5, 0.5),
            g.uniform(-0.5, 0.5),
        );
        let frame = g.rotation();
        let min_cos = (0.5 * spec.cap_deg.clamp(0.0, 360.0)).to_radians().cos();
        let (mut pts, mut bad) = (Vec::new(), Vec::new());
        for i in 0..spec.n {
            let cos = g.uniform(min_cos, 1.0);
            let sin = (1.0 - cos * cos).max(0.0).sqrt();
            let phi = g.uniform(0.0, std::f64::consts::TAU);
            let u = frame * Vector3::new(sin * phi.cos(), sin * phi.sin(), cos);
            let mut p = center + u * SPHERE_RADIUS + g.gauss3(spec.sigma);
            if g.chance(spec.outliers) {
                p += u * g.uniform(0.005, 0.02);
                bad.push(i);
            }
            pts.push([p.x, p.y, p.z]);
        }
        Synthetic {
            data: Self::new(pts).expect("finite"),
            truth: SphereEstimate {
                center,
                radius: SPHERE_RADIUS,
            },
            outlier_rows: bad,
        }
    }
}

impl Module for Sphere {
    type Estimate = SphereEstimate;
    const NAME: &'static str = "sphere";
    const ABOUT: &'static str =
        "`‖p − c‖ = r`, a sphere's centre and radius (columns x,y,z, optionally sigma).";
    const FILE_COLUMNS: &'static [&'static str] = &Self::COLUMNS;
    const INPUTS: &'static [Input] = &[Input {
        name: "points",
        kind: InputKind::Points,
    }];
    const PLANNING: Planning = Planning::Points(&Self::COLUMNS);

    fn read<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        Self::from_reader(reader, name)
    }
    fn from_inputs(inputs: Vec<InputData>) -> Result<Self, DataError> {
        let [points] = take_inputs(inputs)?;
        Self::new(points.into_points()?)
    }
    fn with_row_sigmas(self, sigmas: Vec<f64>) -> Result<Self, DataError> {
        self.with_sigmas(sigmas)
    }
    fn rows(&self) -> usize {
        self.len()
    }
    fn row_inverse_sigmas(&self) -> Option<&[f64]> {
        self.inverse_sigmas()
    }
    fn coordinates(_: &ModuleOptions) -> Coordinates {
        Coordinates::from_lists(
            &["center.x", "center.y", "center.z", "radius"],
            &["m"; 4],
            "the coordinates themselves",
        )
    }
    fn direction_names(_: &ModuleOptions) -> &'static [&'static str] {
        &SPHERE_NAMES
    }
    fn groups(_: &ModuleOptions) -> Vec<Group> {
        vec![
            Group::new("center", 0..3, Unit::Metre),
            Group::new("radius", 3..4, Unit::Metre),
        ]
    }
    fn guess(guess: &dyn Guess, _: &ModuleOptions) -> Result<SphereEstimate, String> {
        Ok(SphereEstimate {
            center: required(guess.vector3("center")?, "center")?,
            radius: required(guess.scalar("radius")?, "radius")?,
        })
    }
    fn start(&self, _: &ModuleOptions) -> Result<SphereEstimate, FitError> {
        self.closed_form()
    }
    fn fit_module<S: Solver>(
        &self,
        solver: &S,
        start: Option<SphereEstimate>,
        _: &ModuleOptions,
    ) -> Result<Fit<SphereEstimate>, FitError> {
        self.fit(solver, start)
    }
    fn with_problem<F: WithProblem>(
        &self,
        e: &SphereEstimate,
        _: &ModuleOptions,
        f: F,
    ) -> Result<F::Output, DataError> {
        let c = e.center;
        Ok(f.call(&self.problem(), &[c.x, c.y, c.z, e.radius]))
    }
    fn values(e: &SphereEstimate, _: &ModuleOptions) -> Vec<(&'static str, Quantity)> {
        vec![
            ("center", Quantity::Vector(e.center.as_slice().to_vec())),
            ("radius", Quantity::Scalar(e.radius)),
        ]
    }
    fn std_errors(_: &SphereEstimate, cov: &Covariance, _: &ModuleOptions) -> Vec<StdError> {
        let se = cov.std_errors();
        vec![
            StdError::vector("center", "center", &se[..3]),
            StdError::scalar("radius", "radius", se[3]),
        ]
    }
    fn summary(e: &SphereEstimate, se: Option<&[StdError]>, _: &ModuleOptions) -> String {
        let mut out = format!(
            "sphere ‖p − c‖ = r\n  centre             {}\n  radius             {:.4} mm\n",
            mm(&e.center),
            e.radius * 1e3
        );
        if let Some([center, radius]) = se {
            out.push_str(&format!(
                "\nstandard errors\n  centre             {}\n  radius             {:.4} mm\n",
                mm3(&center.values),
                radius.values[0] * 1e3
            ));
        }
        out
    }
    fn fix_advice(_: &ModuleOptions) -> &'static str {
        "points spread further over the sphere (a wider cap)"
    }
    fn degenerate_start(
        &self,
        _: &ModuleOptions,
    ) -> Option<Result<DegenerateStart<SphereEstimate>, FitError>> {
        Some(degenerate_start(self))
    }
    fn candidate_pool(&self) -> CandidateSet {
        CandidateSet::Points(PointRows::from_rows(self.points()))
    }
    fn onto_model(e: &SphereEstimate, points: PointRows) -> Result<PointRows, FitError> {
        Ok(PointRows::from_rows(&onto_sphere(e, &points.to_rows()?)))
    }
    fn design(
        &self,
        e: &SphereEstimate,
        candidates: &CandidateSet,
        sigmas: Option<Vec<f64>>,
        _: &ModuleOptions,
    ) -> Result<Design, FitError> {
        design(
            self,
            e,
            &candidates.points("sphere candidates are points")?,
            sigmas,
        )
    }

    fn examples() -> Vec<Example> {
        let s = Self::synthetic(1, Spec::new(1000));
        vec![Example::timed("sphere, synthetic", || {
            let fit = s.data.fit(&LevenbergMarquardt::default(), None)?;
            let se = fit
                .solution
                .covariance
                .map(|c| c.std_errors())
                .unwrap_or(vec![f64::NAN; 4]);
            Ok::<_, FitError>(format!(
                "1000 points on a 60° cap of a 50 mm sphere, 1 mm noise: centre error {:.3} mm (σ {:.3}, {:.3}, {:.3} mm), radius {:.3} ± {:.3} mm",
                (fit.estimate.center - s.truth.center).norm() * 1e3,
                se[0] * 1e3,
                se[1] * 1e3,
                se[2] * 1e3,
                fit.estimate.radius * 1e3,
                se[3] * 1e3
            ))
        })]
    }
}

// Planning: the design of candidate measurements, and a start for data the fit refuses.

/// Sphere `‖p − c‖ = r`: candidate points, each moved radially onto the estimated sphere.
pub fn design(
    data: &Sphere,
    estimate: &SphereEstimate,
    points: &[[f64; 3]],
    sigmas: Option<Vec<f64>>,
) -> Result<Design, FitError> {
    let c = estimate.center;
    let on_sphere = onto_sphere(estimate, points);
    let candidates = with_sigmas(Sphere::new(on_sphere), sigmas, Sphere::with_sigmas)?;
    let x = [c.x, c.y, c.z, estimate.radius];
    Design::new(&data.problem(), &candidates.problem(), &x)
}

/// The points moved radially onto the sphere (one at the centre goes to its top).
pub fn onto_sphere(estimate: &SphereEstimate, points: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let c = estimate.center;
    points
        .iter()
        .map(|p| {
            let v = Vector3::from(*p) - c;
            let norm = v.norm();
            let u = if norm > 0.0 { v / norm } else { Vector3::z() };
            let q = c + u * estimate.radius;
            [q.x, q.y, q.z]
        })
        .collect()
}

/// A sphere through points in one plane (on a circle or a flat patch), which the fit refuses:
/// the circle fitted to them in their plane (the algebraic fit in two dimensions), as the sphere
/// centred on it. Every sphere through that circle fits as well: the centre along the plane's
/// normal, with the radius following, is what the data leave free. Points on a line or in one
/// spot are refused (they do not even fix a circle).
pub fn degenerate_start(data: &Sphere) -> Result<DegenerateStart<SphereEstimate>, FitError> {
    let points = data.points();
    let (c, scatter, size) = centroid_scatter(points);
    let (rank, _, v) = scatter_rank(&scatter, size, points.len());
    if rank < 2 {
        return Err(FitError::Degenerate(
            "the points lie on one line or in one spot: not even a circle to plan from".into(),
        ));
    }
    // In-plane coordinates q = (u·(p − c), w·(p − c)); ‖q‖² = 2 a·q + k by least squares.
    let (u, w) = (v[2], v[1]);
    let mut n = nalgebra::Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    for p in points {
        let d = Vector3::from(*p) - c;
        let q = [d.dot(&u), d.dot(&w)];
        let row = Vector3::new(2.0 * q[0], 2.0 * q[1], 1.0);
        n += row * row.transpose();
        b += row * (q[0] * q[0] + q[1] * q[1]);
    }
    let z = n.cholesky().map(|l| l.solve(&b)).ok_or_else(|| {
        FitError::Degenerate("the points do not determine a circle in their plane".into())
    })?;
    let r2 = z[2] + z[0] * z[0] + z[1] * z[1];
    if !(r2 > 0.0 && r2.is_finite()) {
        return Err(FitError::Degenerate(
            "the points do not determine a circle in their plane".into(),
        ));
    }
    let center = c + u * z[0] + w * z[1];
    let e = SphereEstimate {
        center,
        radius: r2.sqrt(),
    };
    DegenerateStart::at(
        &data.problem(),
        &[center.x, center.y, center.z, e.radius],
        e,
    )
}
