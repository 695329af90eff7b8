//! Plane fitting: `n · p = d` with a unit normal `n`.
//!
//! In the lecture's style the plane gets a coordinate frame whose z axis is `n`; a point lies
//! on the plane when its z coordinate in that frame is zero, so the residual is
//! `r = n · p − d` (the signed distance). The in-plane motion of the frame does not change any
//! residual (a gauge), so only `n` on the unit sphere (2) and `d` (1) are unknowns: 3 degrees of
//! freedom. Closed-form start: the centroid and the eigenvector of the smallest eigenvalue of
//! the centred scatter matrix. With a noise σ_i per point ([`Plane::with_sigmas`], the CSV
//! column `sigma`) the residual is `(n · p − d)/σ_i`; the start stays unweighted.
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
use crate::io::{DataError, check_points, open};
use crate::module::{
    CandidateSet, Coordinates, DegenerateStart, Design, Example, Group, Guess, Input, InputData,
    InputKind, Module, ModuleOptions, Planning, PointRows, Quantity, StdError, Unit, WithProblem,
    required, take_inputs, with_sigmas,
};
use crate::observability::{
    centroid_and_line, centroid_scatter, check_solution, fmt_axis, scatter_rank,
};
use crate::row_sigma::read_points;
use crate::row_sigma::{inverse_sigmas, scale, weight};
use crate::sampling::{Rng, Spec, Synthetic};
use crate::{Fit, FitError};
use nalgebra::{Point3, Vector3};
use nlls_solvers::{Covariance, Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
use std::path::Path;

/// Measured points.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    points: Vec<[f64; 3]>,
    /// `1/σ_i` per point, when the points' noise is known per row.
    inverse_sigmas: Option<Vec<f64>>,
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

    /// Points, at least one, all finite and within ±[`MAX_MAGNITUDE`](crate::io::MAX_MAGNITUDE).
    pub fn new(points: Vec<[f64; 3]>) -> Result<Self, DataError> {
        check_points(&points)?;
        Ok(Self {
            points,
            inverse_sigmas: None,
        })
    }

    /// The points with a noise standard deviation σ_i each (the points' units, along the
    /// normal); the residual of point i becomes `(n · p_i − d)/σ_i`. Every σ_i positive and
    /// finite.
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
        let plane = Self::new(points)?;
        if sigmas.is_empty() {
            Ok(plane)
        } else {
            plane.with_sigmas(sigmas)
        }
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
        let s = scale(self.data.inverse_sigmas(), i);
        r[0] = (x[0] * p[0] + x[1] * p[1] + x[2] * p[2] - x[3]) * s;
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let p = &self.data.points[i];
        let s = scale(self.data.inverse_sigmas(), i);
        r[0] = (x[0] * p[0] + x[1] * p[1] + x[2] * p[2] - x[3]) * s;
        // d(n ⊞ u)/du_k at 0 is b_k (n ⊥ b_k), so ∂r/∂u_k = b_k · p.
        let (b1, b2) = tangent_basis(&x[..3]);
        j[0] = (b1[0] * p[0] + b1[1] * p[1] + b1[2] * p[2]) * s;
        j[1] = (b2[0] * p[0] + b2[1] * p[1] + b2[2] * p[2]) * s;
        j[2] = -s;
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
        // Weighted sums of q1², q1q2, q2², q1, q2, r q1, r q2, r (weights 1/σ_i²).
        let (mut cost, mut s, mut n) = (0.0, [0.0; 9], 0.0);
        let first = blocks.start;
        for (k, (p, norm)) in self.data.points[blocks]
            .iter()
            .zip(squared_norms)
            .enumerate()
        {
            let w = weight(self.data.inverse_sigmas(), first + k);
            let r = x[0] * p[0] + x[1] * p[1] + x[2] * p[2] - x[3];
            *norm = w * r * r;
            let q1 = b1[0] * p[0] + b1[1] * p[1] + b1[2] * p[2];
            let q2 = b2[0] * p[0] + b2[1] * p[1] + b2[2] * p[2];
            let (wq1, wq2, wr) = (w * q1, w * q2, w * r);
            cost += *norm;
            n += w;
            s[0] += wq1 * q1;
            s[1] += wq1 * q2;
            s[2] += wq2 * q2;
            s[3] += wq1;
            s[4] += wq2;
            s[5] += wr * q1;
            s[6] += wr * q2;
            s[7] += wr;
        }
        h.copy_from_slice(&[s[0], s[1], -s[3], s[1], s[2], -s[4], -s[3], -s[4], n]);
        g.copy_from_slice(&[s[5], s[6], -s[7]]);
        Some(Ok(0.5 * cost))
    }
}

/// Tangent coordinates of a plane.
pub const PLANE_NAMES: [&str; 3] = ["normal tilt 1", "normal tilt 2", "offset"];

impl Plane {
    /// Points on a disc of radius 0.5 m in a random plane; outliers move 5–30 cm along the normal.
    pub fn synthetic(seed: u64, spec: Spec) -> Synthetic<Self, PlaneEstimate> {
        let mut g = Rng::new(seed);
        let frame = g.pose();
        let normal = frame.rotation * Vector3::z();
        let (mut pts, mut bad) = (Vec::new(), Vec::new());
        for i in 0..spec.n {
            let (r, th) = (
                0.5 * g.next_f64().sqrt(),
                g.uniform(0.0, std::f64::consts::TAU),
            );
            let mut p = frame * Point3::new(r * th.cos(), r * th.sin(), 0.0) + g.gauss3(spec.sigma);
            if g.chance(spec.outliers) {
                p += normal * g.uniform(0.05, 0.3);
                bad.push(i);
            }
            pts.push([p.x, p.y, p.z]);
        }
        let truth = PlaneEstimate {
            normal,
            offset: normal.dot(&frame.translation.vector),
        };
        Synthetic {
            data: Self::new(pts).expect("finite"),
            truth,
            outlier_rows: bad,
        }
    }
}

impl Module for Plane {
    type Estimate = PlaneEstimate;
    const NAME: &'static str = "plane";
    const ABOUT: &'static str = "`n · p = d` (columns x,y,z, optionally sigma).";
    const FILE_COLUMNS: &'static [&'static str] = &Self::COLUMNS;
    const INPUTS: &'static [Input] = &[Input {
        name: "points",
        kind: InputKind::Points,
    }];
    const PLANNING: Planning = Planning::Points(&Self::COLUMNS);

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
        let [points] = take_inputs(inputs)?;
        Self::new(points.into_points()?)
    }
    fn coordinates(_: &ModuleOptions) -> Coordinates {
        Coordinates::from_lists(
            &["normal.tilt_1", "normal.tilt_2", "offset"],
            &["rad", "rad", "m"],
            "the normal tilted about two axes of the plane, the offset along it",
        )
    }
    fn direction_names(_: &ModuleOptions) -> &'static [&'static str] {
        &PLANE_NAMES
    }
    fn groups(_: &ModuleOptions) -> Vec<Group> {
        vec![
            Group::new("normal", 0..2, Unit::Degree),
            Group::new("offset", 2..3, Unit::Metre),
        ]
    }
    fn guess(guess: &dyn Guess, _: &ModuleOptions) -> Result<PlaneEstimate, String> {
        Ok(PlaneEstimate {
            normal: required(guess.vector3("normal")?, "normal")?,
            offset: required(guess.scalar("offset")?, "offset")?,
        })
    }
    fn start(&self, _: &ModuleOptions) -> Result<PlaneEstimate, FitError> {
        self.closed_form()
    }
    fn fit_module<S: Solver>(
        &self,
        solver: &S,
        start: Option<PlaneEstimate>,
        _: &ModuleOptions,
    ) -> Result<Fit<PlaneEstimate>, FitError> {
        self.fit(solver, start)
    }
    fn with_problem<F: WithProblem>(
        &self,
        e: &PlaneEstimate,
        _: &ModuleOptions,
        f: F,
    ) -> Result<F::Output, DataError> {
        let n = e.normal;
        Ok(f.call(&self.problem(), &[n.x, n.y, n.z, e.offset]))
    }
    fn values(e: &PlaneEstimate, _: &ModuleOptions) -> Vec<(&'static str, Quantity)> {
        vec![
            ("normal", Quantity::Vector(e.normal.as_slice().to_vec())),
            ("offset", Quantity::Scalar(e.offset)),
        ]
    }
    fn std_errors(_: &PlaneEstimate, cov: &Covariance, _: &ModuleOptions) -> Vec<StdError> {
        let se = cov.std_errors();
        vec![
            StdError::vector(
                "normal_deg",
                "normal",
                &[se[0].to_degrees(), se[1].to_degrees()],
            ),
            StdError::scalar("offset_m", "offset", se[2]),
        ]
    }
    fn summary(p: &PlaneEstimate, se: Option<&[StdError]>, _: &ModuleOptions) -> String {
        let mut out = format!(
            "plane n · p = d\n  normal             [{:.9}, {:.9}, {:.9}]\n  offset             {:.4} mm\n",
            p.normal.x,
            p.normal.y,
            p.normal.z,
            p.offset * 1e3
        );
        if let Some([normal, offset]) = se {
            out.push_str(&format!(
                "\nstandard errors\n  normal             [{:.6}, {:.6}] deg (tilt about two in-plane axes)\n  offset             {:.4} mm\n",
                normal.values[0],
                normal.values[1],
                offset.values[0] * 1e3
            ));
        }
        out
    }
    fn fix_advice(_: &ModuleOptions) -> &'static str {
        "a point off the line the points lie on"
    }
    fn degenerate_start(
        &self,
        _: &ModuleOptions,
    ) -> Option<Result<DegenerateStart<PlaneEstimate>, FitError>> {
        Some(degenerate_start(self))
    }
    fn candidate_pool(&self) -> CandidateSet {
        CandidateSet::Points(PointRows::from_rows(self.points()))
    }
    fn onto_model(e: &PlaneEstimate, points: PointRows) -> Result<PointRows, FitError> {
        Ok(PointRows::from_rows(&onto_plane(e, &points.to_rows()?)))
    }
    fn sample(
        &self,
        e: &PlaneEstimate,
        n: usize,
        margin: f64,
        seed: u64,
    ) -> Result<CandidateSet, FitError> {
        sample_plane_points(self.points(), e, n, margin, seed)
            .map(|p| CandidateSet::Points(PointRows::from_rows(&p)))
    }
    fn design(
        &self,
        e: &PlaneEstimate,
        candidates: &CandidateSet,
        sigmas: Option<Vec<f64>>,
        _: &ModuleOptions,
    ) -> Result<Design, FitError> {
        design(
            self,
            e,
            &candidates.points("plane candidates are points")?,
            sigmas,
        )
    }

    fn examples() -> Vec<Example> {
        let s = Self::synthetic(1, Spec::new(1000));
        vec![Example::timed("plane, synthetic", || {
            let fit = s.data.fit(&LevenbergMarquardt::default(), None)?;
            let cos = fit.estimate.normal.dot(&s.truth.normal);
            Ok::<_, FitError>(format!(
                "1000 points, 1 mm noise: normal error {:.4} deg, offset error {:.4} mm",
                cos.abs().min(1.0).acos().to_degrees(),
                (fit.estimate.offset * cos.signum() - s.truth.offset).abs() * 1e3
            ))
        })]
    }
}

// Planning: the design of candidate measurements, and a start for data the fit refuses.

/// Plane `n · p = d`: candidate points, each projected onto the estimated plane (where the
/// probe would touch it).
pub fn design(
    data: &Plane,
    estimate: &PlaneEstimate,
    points: &[[f64; 3]],
    sigmas: Option<Vec<f64>>,
) -> Result<Design, FitError> {
    let n = estimate.normal;
    let on_plane = onto_plane(estimate, points);
    let candidates = with_sigmas(Plane::new(on_plane), sigmas, Plane::with_sigmas)?;
    let x = [n.x, n.y, n.z, estimate.offset];
    Design::new(&data.problem(), &candidates.problem(), &x)
}

/// The points moved along the normal onto the plane.
pub fn onto_plane(estimate: &PlaneEstimate, points: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let n = estimate.normal;
    points
        .iter()
        .map(|p| {
            let v = Vector3::from(*p);
            let q = v - n * (n.dot(&v) - estimate.offset);
            [q.x, q.y, q.z]
        })
        .collect()
}

/// A plane through points on one line (or one point), which the fit refuses: through their
/// centroid, its normal perpendicular to the line (any such; the rotation about the line is
/// what the data leave free).
pub fn degenerate_start(data: &Plane) -> Result<DegenerateStart<PlaneEstimate>, FitError> {
    let (c, line) = centroid_and_line(data.points());
    let (u, _) = crate::geometry::tangent_basis(line.as_slice());
    let normal = Vector3::from(u);
    let e = PlaneEstimate {
        normal,
        offset: normal.dot(&c),
    };
    DegenerateStart::at(
        &data.problem(),
        &[normal.x, normal.y, normal.z, e.offset],
        e,
    )
}

/// `n` points on the estimated plane, uniform in the in-plane bounding box of `points` (their
/// coordinates along two in-plane axes) grown by `margin` of its extent on each side.
pub fn sample_plane_points(
    points: &[[f64; 3]],
    estimate: &PlaneEstimate,
    n: usize,
    margin: f64,
    seed: u64,
) -> Result<Vec<[f64; 3]>, FitError> {
    crate::sampling::check_sampling(points.len(), margin)?;
    let normal = estimate.normal;
    let (u, v) = crate::geometry::tangent_basis(normal.as_slice());
    let (u, v) = (Vector3::from(u), Vector3::from(v));
    let origin = normal * estimate.offset;
    let flat: Vec<[f64; 3]> = points
        .iter()
        .map(|p| {
            let d = Vector3::from(*p) - origin;
            [d.dot(&u), d.dot(&v), 0.0]
        })
        .collect();
    let (lo, hi) = crate::sampling::widened_box(flat.iter().map(|p| p.as_slice()), 3, margin);
    let mut g = crate::sampling::Rng::new(seed);
    Ok((0..n)
        .map(|_| {
            let q = origin + u * g.uniform(lo[0], hi[0]) + v * g.uniform(lo[1], hi[1]);
            [q.x, q.y, q.z]
        })
        .collect())
}
