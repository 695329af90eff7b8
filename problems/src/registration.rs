//! Point registration: the pose `aTb` from points measured in two frames, `a_p = aTb · b_p`.
//!
//! - Closed form (Kabsch/Umeyama without scale): centre both sets, SVD of the cross-covariance
//!   `Σ (b_p − b̄)(a_p − ā)ᵀ = U S Vᵀ`, `aRb = V diag(1, 1, det(V Uᵀ)) Uᵀ` (the last sign fixes a
//!   reflection), `a_t_b = ā − aRb b̄`: the exact least-squares minimum.
//! - The lecture's linear solution: with `a_p = aRb b_p + d` the 12 unknowns (rows `e_x, e_y,
//!   e_z` of aRb and `d`) enter linearly; solve by least squares, then project aRb onto the
//!   nearest rotation.
//! - NLLS refinement with the lecture's update `aTb ← aTb · T(q)`: residual
//!   `r = aTb · b_p − a_p`, Jacobian columns `aRb e_x, aRb e_y, aRb e_z, aRb (e_i × b_p)`. Needed
//!   with weights (a σ per pair, [`Registration::with_sigmas`] or the CSV column `sigma`: the
//!   residual becomes `r/σ_i`) or robust losses.
//!
//! ```
//! use nalgebra::{Isometry3, Point3, Vector3};
//! use nlls_problems::registration::Registration;
//! use nlls_solvers::LevenbergMarquardt;
//! let truth = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.2, 0.4, -0.1));
//! let b: Vec<[f64; 3]> = (0..20).map(|i| { let t = i as f64; [t.sin(), (2.0 * t).cos(), 0.1 * t] }).collect();
//! let a: Vec<[f64; 3]> = b.iter().map(|p| { let q = truth * Point3::from(*p); [q.x, q.y, q.z] }).collect();
//! let reg = Registration::new(a, b).unwrap();
//! let fit = reg.fit(&LevenbergMarquardt::default(), None).unwrap();
//! assert!((fit.estimate.translation.vector - truth.translation.vector).norm() < 1e-9);
//! ```

use crate::geometry::{Se3, Se3Update, nearest_rotation, params_to_pose, pose_to_params, rotate};
use crate::io::{DataError, MAX_MAGNITUDE, for_each_part_with_optional, is_usable, open};
use crate::module::{
    CandidateSet, Coordinates, DegenerateStart, Design, Example, Group, Guess, Input, InputData,
    InputKind, Module, ModuleOptions, Planning, PointRows, Quantity, StdError, Unit, WithProblem,
    required, take_inputs,
    text::{pose_lines, pose_std_error_lines},
    with_sigmas,
};
use crate::observability::{POSE_NAMES, centroid_and_line, check_solution, fmt_axis, scatter_rank};
use crate::row_sigma::{SIGMA_COLUMN, inverse_sigmas, read_sigma, scale, weight};
use crate::sampling::{Rng, Spec, Synthetic};
use crate::sums::{add_row, upper_outer};
use crate::{Fit, FitError};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3, Vector4,
};
use nlls_solvers::{Covariance, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
use std::path::Path;

/// Point pairs `(a_p, b_p)` of one physical point measured in frames a and b.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    a: Vec<[f64; 3]>,
    b: Vec<[f64; 3]>,
    /// `1/σ_i` per pair, when the pairs' noise is known per row.
    inverse_sigmas: Option<Vec<f64>>,
}

impl Registration {
    /// The CSV columns: `ax,ay,az,bx,by,bz`.
    pub const COLUMNS: [&'static str; 6] = ["ax", "ay", "az", "bx", "by", "bz"];

    /// Point pairs; both lists the same length, every value finite and within ±[`MAX_MAGNITUDE`].
    pub fn new(a: Vec<[f64; 3]>, b: Vec<[f64; 3]>) -> Result<Self, DataError> {
        if a.len() != b.len() {
            return Err(DataError::new(format!(
                "{} points in a but {} in b",
                a.len(),
                b.len()
            )));
        }
        if a.is_empty() {
            return Err(DataError::new("no points"));
        }
        if let Some(i) = a
            .iter()
            .chain(&b)
            .position(|p| p.iter().any(|&v| !is_usable(v)))
        {
            return Err(DataError::new(format!(
                "point {} is not finite or beyond ±{MAX_MAGNITUDE:e}",
                i % a.len()
            )));
        }
        Ok(Self {
            a,
            b,
            inverse_sigmas: None,
        })
    }

    /// The pairs with a noise standard deviation σ_i each (the units of the points; the
    /// residual of pair i becomes `r_i/σ_i`); every σ_i positive and finite.
    ///
    /// ```
    /// # use nlls_problems::registration::Registration;
    /// let b = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    /// let reg = Registration::new(b.clone(), b).unwrap();
    /// assert!(reg.clone().with_sigmas(vec![0.001, 0.001, 0.002, 0.004]).is_ok());
    /// assert!(reg.with_sigmas(vec![0.001, 0.0, 0.002, 0.004]).is_err());
    /// ```
    pub fn with_sigmas(mut self, sigmas: Vec<f64>) -> Result<Self, DataError> {
        self.inverse_sigmas = Some(inverse_sigmas(&sigmas, self.len())?);
        Ok(self)
    }

    /// `1/σ_i` per pair, if the pairs carry their own noise.
    pub fn inverse_sigmas(&self) -> Option<&[f64]> {
        self.inverse_sigmas.as_deref()
    }

    /// Reads `ax,ay,az,bx,by,bz` rows (and `sigma`, optional: see [`Self::with_sigmas`]).
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads `ax,ay,az,bx,by,bz[,sigma]` rows from any reader; `name` names it in errors.
    /// Streams: the rows go straight into the two point lists.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let (mut a, mut b, mut sigmas) = (Vec::new(), Vec::new(), Vec::new());
        let [ax, ay, az, bx, by, bz] = Self::COLUMNS;
        for_each_part_with_optional(
            reader,
            name,
            [ax, ay, az, bx, by, bz, SIGMA_COLUMN],
            6,
            |r, _| Ok((r, read_sigma(r[6])?)),
            |part: Vec<([f64; 7], Option<f64>)>| {
                a.reserve(part.len());
                b.reserve(part.len());
                for (r, sigma) in part {
                    a.push([r[0], r[1], r[2]]);
                    b.push([r[3], r[4], r[5]]);
                    sigmas.extend(sigma);
                }
            },
        )?;
        let reg = Self::new(a, b)?;
        if sigmas.is_empty() {
            Ok(reg)
        } else {
            reg.with_sigmas(sigmas)
        }
    }

    /// Number of point pairs.
    pub fn len(&self) -> usize {
        self.a.len()
    }

    /// Always false: a registration has at least one point.
    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }

    /// Points in frame a.
    pub fn a(&self) -> &[[f64; 3]] {
        &self.a
    }

    /// Points in frame b.
    pub fn b(&self) -> &[[f64; 3]] {
        &self.b
    }

    /// The closed-form least-squares `aTb` (Kabsch/Umeyama, reflection handled).
    pub fn kabsch(&self) -> Result<Isometry3<f64>, FitError> {
        let m = self.moments();
        m.check()?;
        Ok(m.kabsch())
    }

    /// One pass over the pairs: centroids, the scatter of b and the cross-covariance.
    fn moments(&self) -> Moments {
        Moments::of(&self.a, &self.b)
    }

    /// The NLLS problem with the given pose update.
    pub fn problem(&self, update: Se3Update) -> RegistrationProblem<'_> {
        RegistrationProblem::of(&self.a, &self.b, self.inverse_sigmas(), update)
    }

    /// Fits `aTb`: from `init`, or the closed form without one, refined by `solver`. The
    /// closed form (unweighted) is the minimum itself without per-row σ and a start with it.
    pub fn fit<S: Solver>(
        &self,
        solver: &S,
        init: Option<Isometry3<f64>>,
    ) -> Result<Fit<Isometry3<f64>>, FitError> {
        let pairs = Pairs {
            a: &self.a,
            b: &self.b,
            inverse_sigmas: self.inverse_sigmas(),
        };
        fit_pairs(pairs, self.moments(), solver, init)
    }

    /// The lecture's linear solution (12 unknowns by least squares), rotation projected to SO(3).
    pub fn linear(&self) -> Result<Isometry3<f64>, FitError> {
        self.check_geometry()?;
        // Each row i of aRb with d_i: a_i = [b_pᵀ 1] (e_i, d_i): one 4×4 normal matrix, 3 rhs.
        let mut m = Matrix4::zeros();
        let mut rhs = [Vector4::zeros(); 3];
        for (a, b) in self.a.iter().zip(&self.b) {
            let v = Vector4::new(b[0], b[1], b[2], 1.0);
            m += v * v.transpose();
            for i in 0..3 {
                rhs[i] += v * a[i];
            }
        }
        let chol = m.cholesky().ok_or_else(|| {
            FitError::Degenerate(
                "the points in b are coplanar: the linear solution needs 4 points not in one plane"
                    .into(),
            )
        })?;
        let sol: Vec<Vector4<f64>> = rhs.iter().map(|r| chol.solve(r)).collect();
        let r = Matrix3::from_fn(|i, j| sol[i][j]);
        let rot = nearest_rotation(&r);
        // The linear d belongs to the unprojected aRb: re-fit the translation for the rotation.
        let n = self.len() as f64;
        let mut t = Vector3::zeros();
        for (a, b) in self.a.iter().zip(&self.b) {
            t += Vector3::from(*a) - rot * Vector3::from(*b);
        }
        Ok(Isometry3::from_parts(Translation3::from(t / n), rot))
    }

    /// Rejects data that cannot determine a rigid transform: fewer than 3 points, coincident
    /// points, points on one line (the rotation about the line is free).
    fn check_geometry(&self) -> Result<(), FitError> {
        self.moments().check()
    }
}

/// Centroids, the scatter of b and the cross-covariance `Σ (b − b̄)(a − ā)ᵀ`.
pub(crate) struct Moments {
    n: usize,
    ca: Vector3<f64>,
    cb: Vector3<f64>,
    sbb: Matrix3<f64>,
    sba: Matrix3<f64>,
    size: f64,
}

impl Moments {
    /// One pass over the pairs `(a_i, b_i)`.
    fn of(a: &[[f64; 3]], b: &[[f64; 3]]) -> Self {
        Self::of_pairs(a.iter().copied().zip(b.iter().copied()))
    }

    /// One pass over pairs made on the fly (ver.1 makes `arm_p` in the same pass).
    pub(crate) fn of_pairs(mut pairs: impl Iterator<Item = ([f64; 3], [f64; 3])>) -> Self {
        let Some((a0, b0)) = pairs.next() else {
            return Moments {
                n: 0,
                ca: Vector3::zeros(),
                cb: Vector3::zeros(),
                sbb: Matrix3::zeros(),
                sba: Matrix3::zeros(),
                size: 0.0,
            };
        };
        // Plain arrays: the 3×3 outer products as 6 + 9 scalar sums per pair. The first pair
        // adds zeros.
        let (mut sa, mut sb) = ([0.0; 3], [0.0; 3]);
        let (mut sbb, mut sba) = ([0.0; 6], [0.0; 9]);
        let mut count = 1usize;
        for (a, b) in pairs {
            count += 1;
            // Relative to the first pair, so that far-away sets keep their digits.
            let da = [a[0] - a0[0], a[1] - a0[1], a[2] - a0[2]];
            let db = [b[0] - b0[0], b[1] - b0[1], b[2] - b0[2]];
            for k in 0..3 {
                sa[k] += da[k];
                sb[k] += db[k];
                for l in 0..3 {
                    sba[3 * k + l] += db[k] * da[l];
                }
            }
            sbb[0] += db[0] * db[0];
            sbb[1] += db[0] * db[1];
            sbb[2] += db[0] * db[2];
            sbb[3] += db[1] * db[1];
            sbb[4] += db[1] * db[2];
            sbb[5] += db[2] * db[2];
        }
        let n = count as f64;
        // The scale of b for the rank tolerance: |b₀| plus the RMS distance from b₀ (no
        // per-row maximum in the loop, which costs as much as the sums).
        let size = Vector3::from(b0).amax() + ((sbb[0] + sbb[3] + sbb[5]) / n).sqrt();
        let (ma, mb) = (Vector3::from(sa) / n, Vector3::from(sb) / n);
        let sbb = Matrix3::new(
            sbb[0], sbb[1], sbb[2], sbb[1], sbb[3], sbb[4], sbb[2], sbb[4], sbb[5],
        );
        let sba = Matrix3::from_row_slice(&sba);
        Moments {
            n: count,
            ca: Vector3::from(a0) + ma,
            cb: Vector3::from(b0) + mb,
            sbb: sbb - mb * mb.transpose() * n,
            sba: sba - mb * ma.transpose() * n,
            size,
        }
    }

    fn check(&self) -> Result<(), FitError> {
        if self.n < 3 {
            return Err(FitError::Degenerate(format!(
                "{} point pairs for 6 unknowns: a rigid transform needs at least 3 points not on one line",
                self.n
            )));
        }
        match scatter_rank(&self.sbb, self.size, self.n) {
            (0, _, _) => Err(FitError::Degenerate(
                "all points coincide (identical rows): the rotation cannot be determined".into(),
            )),
            (1, _, v) => Err(FitError::Degenerate(format!(
                "the points lie on one line (direction {} in frame b): the rotation about that line cannot be determined",
                fmt_axis(&v[2])
            ))),
            _ => Ok(()),
        }
    }

    /// aRb = the rotation nearest to the transposed cross-covariance; a_t_b = ā − aRb b̄.
    fn kabsch(&self) -> Isometry3<f64> {
        let r = nearest_rotation(&self.sba.transpose());
        Isometry3::from_parts(Translation3::from(self.ca - r * self.cb), r)
    }
}

/// [`Registration`] as an nlls problem: one 3-residual block per point pair.
#[derive(Debug, Clone)]
pub struct RegistrationProblem<'a> {
    a: &'a [[f64; 3]],
    b: &'a [[f64; 3]],
    inverse_sigmas: Option<&'a [f64]>,
    manifold: Se3,
}

impl<'a> RegistrationProblem<'a> {
    /// The problem over point pairs `(a_i, b_i)` (equal lengths), weighted by `1/σ_i`.
    pub(crate) fn of(
        a: &'a [[f64; 3]],
        b: &'a [[f64; 3]],
        inverse_sigmas: Option<&'a [f64]>,
        update: Se3Update,
    ) -> Self {
        debug_assert_eq!(a.len(), b.len());
        Self {
            a,
            b,
            inverse_sigmas,
            manifold: Se3::new(update),
        }
    }
}

/// Point pairs `(a_i, b_i)` as stored or made on the fly, with their `1/σ_i`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pairs<'a> {
    pub(crate) a: &'a [[f64; 3]],
    pub(crate) b: &'a [[f64; 3]],
    pub(crate) inverse_sigmas: Option<&'a [f64]>,
}

/// The registration fit on point pairs: data checks and the closed-form start from the pairs'
/// moments `m`, then the solver. Shared by [`Registration::fit`] and hand-eye ver.1.
pub(crate) fn fit_pairs<S: Solver>(
    pairs: Pairs<'_>,
    m: Moments,
    solver: &S,
    init: Option<Isometry3<f64>>,
) -> Result<Fit<Isometry3<f64>>, FitError> {
    m.check()?;
    let start = init.unwrap_or_else(|| m.kabsch());
    let problem =
        RegistrationProblem::of(pairs.a, pairs.b, pairs.inverse_sigmas, Se3Update::Lecture);
    let solution = solver.solve(&problem, &pose_to_params(&start))?;
    let warnings = check_solution(&solution, &POSE_NAMES)?;
    Ok(Fit {
        estimate: params_to_pose(&solution.params),
        start,
        solution,
        warnings,
    })
}

impl Problem for RegistrationProblem<'_> {
    type Manifold = Se3;
    fn manifold(&self) -> &Se3 {
        &self.manifold
    }
    fn num_blocks(&self) -> usize {
        self.a.len()
    }
    fn block_size(&self) -> usize {
        3
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let (a, b) = (&self.a[i], &self.b[i]);
        let rb = rotate(&x[3..12], b);
        let s = scale(self.inverse_sigmas, i);
        for k in 0..3 {
            r[k] = (rb[k] + x[k] - a[k]) * s;
        }
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    #[inline]
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let (a, b) = (&self.a[i], &self.b[i]);
        let rm = &x[3..12];
        let rb = rotate(rm, b);
        let s = scale(self.inverse_sigmas, i);
        for k in 0..3 {
            r[k] = (rb[k] + x[k] - a[k]) * s;
        }
        write_pose_columns(rm, b, j, 6);
        if s != 1.0 {
            j.iter_mut().for_each(|v| *v *= s);
        }
        Ok(())
    }
    /// With `J_i = R [I, −[b_i]×]` and `RᵀR = I`, `JᵀJ = Σ [[I, −[b]×], [[b]×, |b|²I − bbᵀ]]`
    /// needs only `Σb` and `Σbbᵀ`, and `Jᵀr = Σ [u; b × u]` with `u = Rᵀr` (each sum weighted
    /// by `1/σ_i²` with per-row σ).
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
        let rm = &x[3..12];
        // The pose moments (0..15) and Σw (15); the cost on its own.
        let (mut cost, mut s) = (0.0, [0.0; 16]);
        let first = blocks.start;
        let (a, b) = (&self.a[blocks.clone()], &self.b[blocks]);
        for (k, ((a, b), norm)) in a.iter().zip(b).zip(squared_norms).enumerate() {
            let w = weight(self.inverse_sigmas, first + k);
            let rb = rotate(rm, b);
            let r = [
                rb[0] + x[0] - a[0],
                rb[1] + x[1] - a[1],
                rb[2] + x[2] - a[2],
            ];
            *norm = w * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            cost += *norm;
            let u = rotate_transposed(rm, &r);
            add_row(&mut s[..15], pose_moments_row(b, &u, w));
            s[15] += w;
        }
        let m = PoseMoments(&s);
        write_pose_normal_equations(s[15], &m.sb(), &m.sbb(), h, 6);
        g[..3].copy_from_slice(m.su());
        g[3..6].copy_from_slice(m.sbu());
        Some(Ok(0.5 * cost))
    }
}

/// `Rᵀ v` for a row-major rotation.
#[inline]
pub(crate) fn rotate_transposed(r: &[f64], v: &[f64; 3]) -> [f64; 3] {
    [
        r[0] * v[0] + r[3] * v[1] + r[6] * v[2],
        r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
        r[2] * v[0] + r[5] * v[1] + r[8] * v[2],
    ]
}

/// One row's `b` (0..3), `bbᵀ` (3..9, upper: xx xy xz yy yz zz), `u` (9..12) and `b × u`
/// (12..15), each times the row's weight `w`: the terms of [`PoseMoments`].
#[inline]
pub(crate) fn pose_moments_row(b: &[f64; 3], u: &[f64; 3], w: f64) -> [f64; 15] {
    let wb = [w * b[0], w * b[1], w * b[2]];
    let bb = upper_outer(wb, *b);
    [
        wb[0],
        wb[1],
        wb[2],
        bb[0],
        bb[1],
        bb[2],
        bb[3],
        bb[4],
        bb[5],
        w * u[0],
        w * u[1],
        w * u[2],
        wb[1] * u[2] - wb[2] * u[1],
        wb[2] * u[0] - wb[0] * u[2],
        wb[0] * u[1] - wb[1] * u[0],
    ]
}

/// The sums of [`pose_moments_row`] over the rows: `Σb`, `Σbbᵀ`, `Σu`, `Σ b × u`.
pub(crate) struct PoseMoments<'a>(pub(crate) &'a [f64]);

impl PoseMoments<'_> {
    pub(crate) fn sb(&self) -> [f64; 3] {
        [self.0[0], self.0[1], self.0[2]]
    }
    pub(crate) fn sbb(&self) -> [f64; 6] {
        std::array::from_fn(|k| self.0[3 + k])
    }
    pub(crate) fn su(&self) -> &[f64] {
        &self.0[9..12]
    }
    pub(crate) fn sbu(&self) -> &[f64] {
        &self.0[12..15]
    }
}

/// The 6×6 pose block of `JᵀJ` from `n`, `Σb` and `Σbbᵀ` into a row-major matrix of width `w`.
pub(crate) fn write_pose_normal_equations(
    n: f64,
    sb: &[f64; 3],
    sbb: &[f64; 6],
    h: &mut [f64],
    w: usize,
) {
    let mut set = |i: usize, j: usize, v: f64| {
        h[i * w + j] = v;
        h[j * w + i] = v;
    };
    for k in 0..3 {
        set(k, k, n);
    }
    // −[Σb]× (rows: translation, columns: rotation).
    let c = skew(sb);
    for i in 0..3 {
        for j in 0..3 {
            set(i, 3 + j, -c[i][j]);
        }
    }
    // Σ(|b|²I − bbᵀ).
    let full = [
        [sbb[0], sbb[1], sbb[2]],
        [sbb[1], sbb[3], sbb[4]],
        [sbb[2], sbb[4], sbb[5]],
    ];
    let trace = sbb[0] + sbb[3] + sbb[5];
    for i in 0..3 {
        for j in 0..3 {
            set(3 + i, 3 + j, if i == j { trace } else { 0.0 } - full[i][j]);
        }
    }
}

/// `[v]×`.
pub(crate) fn skew(v: &[f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

/// The lecture's columns for `f = T · T(q) · p`: `R e_x, R e_y, R e_z, R (e_i × p)`, written
/// into the first six columns of a row-major 3 × `width` block.
#[inline]
pub(crate) fn write_pose_columns(rm: &[f64], p: &[f64; 3], j: &mut [f64], width: usize) {
    for k in 0..3 {
        let row = &rm[3 * k..3 * k + 3];
        let o = k * width;
        j[o] = row[0];
        j[o + 1] = row[1];
        j[o + 2] = row[2];
        // R (e_x × p) = R (0, −p_z, p_y), R (e_y × p) = R (p_z, 0, −p_x), R (e_z × p) = R (−p_y, p_x, 0).
        j[o + 3] = -row[1] * p[2] + row[2] * p[1];
        j[o + 4] = row[0] * p[2] - row[2] * p[0];
        j[o + 5] = -row[0] * p[1] + row[1] * p[0];
    }
}

impl Registration {
    /// Point pairs `a_p = aTb · b_p + noise`; outliers get a random `a_p` in a 4 m cube.
    pub fn synthetic(seed: u64, spec: Spec) -> Synthetic<Self, Isometry3<f64>> {
        let mut g = Rng::new(seed);
        let truth = g.pose();
        let (mut a, mut b, mut bad) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..spec.n {
            let bp = Point3::new(
                g.uniform(-0.5, 0.5),
                g.uniform(-0.5, 0.5),
                g.uniform(-0.5, 0.5),
            );
            let mut ap = truth * bp + g.gauss3(spec.sigma);
            if g.chance(spec.outliers) {
                ap = Point3::new(
                    g.uniform(-2.0, 2.0),
                    g.uniform(-2.0, 2.0),
                    g.uniform(-2.0, 2.0),
                );
                bad.push(i);
            }
            a.push([ap.x, ap.y, ap.z]);
            b.push([bp.x, bp.y, bp.z]);
        }
        Synthetic {
            data: Self::new(a, b).expect("finite"),
            truth,
            outlier_rows: bad,
        }
    }
}

impl Module for Registration {
    type Estimate = Isometry3<f64>;
    const NAME: &'static str = "registration";
    const ABOUT: &'static str = "`a_p = aTb · b_p` (columns ax,ay,az,bx,by,bz, optionally sigma).";
    const FILE_COLUMNS: &'static [&'static str] = &Self::COLUMNS;
    const INPUTS: &'static [Input] = &[
        Input {
            name: "a",
            kind: InputKind::Points,
        },
        Input {
            name: "b",
            kind: InputKind::Points,
        },
    ];
    const PLANNING: Planning = Planning::Points(&["bx", "by", "bz"]);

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
        let [a, b] = take_inputs(inputs)?;
        Self::new(a.into_points()?, b.into_points()?)
    }
    fn coordinates(_: &ModuleOptions) -> Coordinates {
        Coordinates::pose("a_T_b")
    }
    fn direction_names(_: &ModuleOptions) -> &'static [&'static str] {
        &POSE_NAMES
    }
    fn groups(_: &ModuleOptions) -> Vec<Group> {
        vec![
            Group::new("a_T_b.t", 0..3, Unit::Metre),
            Group::new("a_T_b.r", 3..6, Unit::Degree),
        ]
    }
    fn guess(guess: &dyn Guess, _: &ModuleOptions) -> Result<Isometry3<f64>, String> {
        required(guess.pose("a_T_b")?, "a_T_b")
    }
    fn start(&self, _: &ModuleOptions) -> Result<Isometry3<f64>, FitError> {
        self.kabsch()
    }
    fn fit_module<S: Solver>(
        &self,
        solver: &S,
        start: Option<Isometry3<f64>>,
        _: &ModuleOptions,
    ) -> Result<Fit<Isometry3<f64>>, FitError> {
        self.fit(solver, start)
    }
    fn with_problem<F: WithProblem>(
        &self,
        e: &Isometry3<f64>,
        _: &ModuleOptions,
        f: F,
    ) -> Result<F::Output, DataError> {
        Ok(f.call(&self.problem(Se3Update::Lecture), &pose_to_params(e)))
    }
    fn values(e: &Isometry3<f64>, _: &ModuleOptions) -> Vec<(&'static str, Quantity)> {
        vec![("a_T_b", Quantity::Pose(*e))]
    }
    fn std_errors(e: &Isometry3<f64>, cov: &Covariance, _: &ModuleOptions) -> Vec<StdError> {
        StdError::pose("a_T_b", e, cov).to_vec()
    }
    fn summary(e: &Isometry3<f64>, se: Option<&[StdError]>, _: &ModuleOptions) -> String {
        let mut out = String::new();
        pose_lines("a_T_b", e, &mut out);
        if let Some(se) = se {
            pose_std_error_lines(se, &mut out);
        }
        out
    }
    fn fix_advice(_: &ModuleOptions) -> &'static str {
        "a point off the line (or plane) the points so far lie on"
    }
    fn degenerate_start(
        &self,
        _: &ModuleOptions,
    ) -> Option<Result<DegenerateStart<Isometry3<f64>>, FitError>> {
        Some(degenerate_start(self))
    }
    fn candidate_pool(&self) -> CandidateSet {
        CandidateSet::Points(PointRows::from_rows(self.b()))
    }
    fn design(
        &self,
        e: &Isometry3<f64>,
        candidates: &CandidateSet,
        sigmas: Option<Vec<f64>>,
        _: &ModuleOptions,
    ) -> Result<Design, FitError> {
        design(
            self,
            e,
            &candidates.points("registration candidates are points b_p")?,
            sigmas,
        )
    }

    fn examples() -> Vec<Example> {
        let s = Self::synthetic(1, Spec::new(1000));
        vec![Example::timed("registration, synthetic", || {
            let fit = s.data.fit(&LevenbergMarquardt::default(), None)?;
            Ok::<_, FitError>(format!(
                "1000 points, 1 mm noise: rotation error {:.4} deg, translation error {:.4} mm",
                fit.estimate
                    .rotation
                    .angle_to(&s.truth.rotation)
                    .to_degrees(),
                (fit.estimate.translation.vector - s.truth.translation.vector).norm() * 1e3
            ))
        })]
    }
}

// Planning: the design of candidate measurements, and a start for data the fit refuses.

/// Registration `a_p = aTb · b_p`: candidate points `b_p` (where the next pair would be taken
/// in frame b).
pub fn design(
    data: &Registration,
    a_t_b: &Isometry3<f64>,
    b: &[[f64; 3]],
    sigmas: Option<Vec<f64>>,
) -> Result<Design, FitError> {
    let candidates = candidates(a_t_b, b.to_vec(), sigmas)?;
    let x = pose_to_params(a_t_b);
    Design::new(
        &data.problem(Se3Update::Lecture),
        &candidates.problem(Se3Update::Lecture),
        &x,
    )
}

pub(crate) fn candidates(
    a_t_b: &Isometry3<f64>,
    b: Vec<[f64; 3]>,
    sigmas: Option<Vec<f64>>,
) -> Result<Registration, FitError> {
    let a = b
        .iter()
        .map(|p| {
            let q = a_t_b * Point3::from(*p);
            [q.x, q.y, q.z]
        })
        .collect();
    with_sigmas(Registration::new(a, b), sigmas, Registration::with_sigmas)
}

/// A registration of points on one line, which the fit refuses: the centroids matched and the
/// lines' directions aligned by the smallest rotation (the rotation about the line is what the
/// data leave free).
pub fn degenerate_start(data: &Registration) -> Result<DegenerateStart<Isometry3<f64>>, FitError> {
    let (ca, mut da) = centroid_and_line(data.a());
    let (cb, db) = centroid_and_line(data.b());
    // Orient a's direction as b's maps: the first and last points' order along the line.
    let (a0, a1) = (
        Vector3::from(data.a()[0]),
        Vector3::from(data.a()[data.len() - 1]),
    );
    let (b0, b1) = (
        Vector3::from(data.b()[0]),
        Vector3::from(data.b()[data.len() - 1]),
    );
    if (a1 - a0).dot(&da) * (b1 - b0).dot(&db) < 0.0 {
        da = -da;
    }
    let r = UnitQuaternion::rotation_between(&db, &da).unwrap_or_else(|| {
        // Opposite directions: a half turn about any perpendicular axis.
        let (u, _) = crate::geometry::tangent_basis(db.as_slice());
        UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::from(u)),
            std::f64::consts::PI,
        )
    });
    let pose = Isometry3::from_parts(Translation3::from(ca - r * cb), r);
    DegenerateStart::at(
        &data.problem(Se3Update::Lecture),
        &pose_to_params(&pose),
        pose,
    )
}
