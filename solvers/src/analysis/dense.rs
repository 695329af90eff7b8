//! What the data determine at the solution: scaled singular values, rank, null directions and
//! the covariance `σ̂² (JᵀJ)⁻¹` in the tangent space.

use crate::linalg::dense::LinearModel;
use crate::{Error, LinearSolver, Manifold, Subset};
use faer::{Mat, Side};

/// The numerical rank counts the scaled singular values above this fraction of the largest,
/// whichever linear solver ran (Ceres' covariance default, `√1e-14`). The normal equations
/// resolve singular values down to about `√ε ≈ 1e-8` of the largest (forming `JᵀJ` squares
/// the condition number), so a finer tolerance on the QR path alone would let the same data be
/// full rank with QR and degenerate with Cholesky, and `LinearSolver::Auto` switch between
/// them at 1024 residuals.
pub const RANK_TOLERANCE: f64 = 1e-7;

/// Up to this many unknowns a solution's conditioning and covariance are computed densely
/// (an eigendecomposition of `JᵀJ`, cubic in the unknowns: beyond this size it would cost
/// more than the solve); beyond, [`BlockProblem::covariance`](crate::BlockProblem::covariance)
/// gives the blocks asked for from a sparse factorization.
pub const DENSE_ANALYSIS_MAX: usize = 200;

/// Singular values of the column-scaled Jacobian at the solution and what follows from them.
///
/// Columns are scaled to unit norm first, so units do not matter: a small singular value means
/// a combination of unknowns the data hardly constrain, whatever their units.
#[derive(Debug, Clone, PartialEq)]
pub struct Conditioning {
    /// Singular values of `J S⁻¹` (S = column norms), largest first.
    pub singular_values: Vec<f64>,
    /// Numerical rank: singular values above `rank_tolerance · σ_max`.
    pub rank: usize,
    /// The relative tolerance used for the rank.
    pub rank_tolerance: f64,
    /// `σ_max / σ_min` of the scaled Jacobian (∞ when rank-deficient).
    pub condition_number: f64,
    /// Unit tangent directions (unscaled coordinates) the data do not determine, one per missing
    /// rank, as a reduced basis: each led by one coordinate that the others do not contain,
    /// ordered by it.
    pub null_directions: Vec<Vec<f64>>,
    /// Right singular vectors in unscaled tangent coordinates (unit length), weakest first.
    pub weakest_directions: Vec<Vec<f64>>,
}

impl Conditioning {
    /// True when every unknown is determined by the data.
    pub fn is_full_rank(&self) -> bool {
        self.rank == self.singular_values.len()
    }
}

/// The covariance of the estimate in the tangent space, `σ̂² (JᵀJ)⁻¹` with
/// `σ̂² = 2·cost / (m − n)`; under a robust loss the sandwich `A⁻¹BA⁻¹ · m/(m − n)` of an
/// M-estimate (`A` the robust cost's Hessian, `B` the scores' outer products, `m` the
/// residuals of the blocks the loss does not zero; `sigma2` is then 1: the sandwich takes its
/// scale from the residuals, and [`Covariance::with_known_sigma`] leaves it).
#[derive(Debug, Clone, PartialEq)]
pub struct Covariance {
    /// n × n, row-major.
    pub matrix: Vec<f64>,
    /// Size n.
    pub size: usize,
    /// The residual variance estimate σ̂².
    pub sigma2: f64,
    /// Degrees of freedom m − n.
    pub dof: usize,
}

impl Covariance {
    /// Entry (i, j).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.matrix[i * self.size + j]
    }

    /// The covariance with the residuals' weights taken as their true `1/σ` (SciPy's
    /// `curve_fit(absolute_sigma=True)`): `(JᵀJ)⁻¹` itself, not scaled by the σ̂² the fit
    /// estimated. Right when the measurement noise is known; the default is right when it is
    /// known only up to a common factor.
    pub fn with_known_sigma(mut self) -> Self {
        to_known_sigma(&mut self.matrix, &mut self.sigma2);
        self
    }

    /// Standard errors: square roots of the diagonal.
    pub fn std_errors(&self) -> Vec<f64> {
        (0..self.size)
            .map(|i| self.get(i, i).max(0.0).sqrt())
            .collect()
    }

    /// The marginal covariance of the tangent coordinates `range` (a
    /// [`Component`](crate::Component)'s `tangent`), with the same σ̂² and degrees of freedom;
    /// `None` when the range reaches beyond the matrix.
    ///
    /// ```
    /// use nlls_solvers::{Covariance, Euclidean, Manifold};
    /// let space = (Euclidean::new(1), Euclidean::new(2));
    /// let c = Covariance {
    ///     matrix: vec![1.0, 0.0, 0.0, 0.0, 4.0, 2.0, 0.0, 2.0, 9.0],
    ///     size: 3, sigma2: 1.0, dof: 10,
    /// };
    /// let second = c.block(space.components()[1].tangent.clone()).unwrap();
    /// assert_eq!(second.std_errors(), [2.0, 3.0]);
    /// assert_eq!(second.get(0, 1), 2.0);
    /// ```
    pub fn block(&self, range: std::ops::Range<usize>) -> Option<Covariance> {
        if range.start > range.end || range.end > self.size {
            return None;
        }
        let k = range.len();
        let matrix = (0..k * k)
            .map(|e| self.get(range.start + e / k, range.start + e % k))
            .collect();
        Some(Covariance {
            matrix,
            size: k,
            sigma2: self.sigma2,
            dof: self.dof,
        })
    }

    /// The standard errors paired with the names of the tangent coordinates, in order: the
    /// way to report them for a custom model. A list of another length than the covariance is
    /// an [`Error::DimensionMismatch`](crate::Error::DimensionMismatch).
    ///
    /// ```
    /// use nlls_solvers::Covariance;
    /// let c = Covariance { matrix: vec![4.0, 0.0, 0.0, 0.25], size: 2, sigma2: 1.0, dof: 8 };
    /// let named = c.std_errors_named(&["fx", "fy"]).unwrap();
    /// assert_eq!(named, [("fx", 2.0), ("fy", 0.5)]);
    /// assert!(c.std_errors_named(&["fx"]).is_err());
    /// ```
    pub fn std_errors_named<'a>(
        &self,
        names: &[&'a str],
    ) -> Result<Vec<(&'a str, f64)>, crate::Error> {
        if names.len() != self.size {
            return Err(crate::Error::DimensionMismatch {
                what: "names of the covariance's coordinates",
                expected: self.size,
                found: names.len(),
            });
        }
        Ok(names.iter().copied().zip(self.std_errors()).collect())
    }
}

/// `σ̂² (JᵀJ)⁻¹ → (JᵀJ)⁻¹`, σ̂² → 1: the weights taken as the true `1/σ`.
pub(crate) fn to_known_sigma(matrix: &mut [f64], sigma2: &mut f64) {
    if *sigma2 > 0.0 {
        let k = 1.0 / *sigma2;
        matrix.iter_mut().for_each(|v| *v *= k);
        *sigma2 = 1.0;
    }
}

/// Conditioning and (when full rank and m > n) covariance from the linear model at the solution.
pub(crate) fn analyze(
    model: &LinearModel,
    n: usize,
    m: usize,
    cost: f64,
) -> (Conditioning, Option<Covariance>) {
    if model.kind != LinearSolver::DenseQr {
        return analyze_normal(&model.h, n, m, cost);
    }
    let s = column_scale(&model.h, n);
    // R Pᵀ (J = Q R Pᵀ) scaled by column: column `perm[c]` of the unknowns is column c of R.
    let mut a = Mat::<f64>::zeros(n, n);
    for (c, &col) in model.perm.iter().enumerate() {
        for i in 0..=c {
            a[(i, col)] = model.r[c * n + i] / s[col];
        }
    }
    match a.svd() {
        Ok(svd) => {
            let sv: Vec<f64> = (0..n).map(|i| svd.S()[i]).collect();
            finish(sv, svd.V().to_owned(), &s, n, m, cost)
        }
        Err(_) => (failed(n), None),
    }
}

/// S = column norms of J; zero columns keep scale 1 (they show up as zero singular values).
fn column_scale(h: &[f64], n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let v = h[i * n + i].max(0.0).sqrt();
            if v > 0.0 && v.is_finite() { v } else { 1.0 }
        })
        .collect()
}

/// [`analyze`] from `JᵀJ` (n × n, row-major) alone.
pub(crate) fn analyze_normal(
    h: &[f64],
    n: usize,
    m: usize,
    cost: f64,
) -> (Conditioning, Option<Covariance>) {
    let s = column_scale(h, n);
    let hs = Mat::from_fn(n, n, |i, j| h[i * n + j] / (s[i] * s[j]));
    match hs.self_adjoint_eigen(Side::Lower) {
        Ok(evd) => {
            // Ascending eigenvalues → descending singular values.
            let sv: Vec<f64> = (0..n).rev().map(|i| evd.S()[i].max(0.0).sqrt()).collect();
            let u = evd.U();
            let v = Mat::from_fn(n, n, |i, j| u[(i, n - 1 - j)]);
            finish(sv, v, &s, n, m, cost)
        }
        Err(_) => (failed(n), None),
    }
}

/// Rank, directions and covariance from the scaled singular values and vectors.
fn finish(
    sigma: Vec<f64>,
    v: Mat<f64>,
    s: &[f64],
    n: usize,
    m: usize,
    cost: f64,
) -> (Conditioning, Option<Covariance>) {
    let smax = sigma.first().copied().unwrap_or(0.0);
    let tol = RANK_TOLERANCE;
    let rank = sigma.iter().filter(|&&x| x > tol * smax).count();
    let direction = |j: usize| {
        let mut d: Vec<f64> = (0..n).map(|i| v[(i, j)] / s[i]).collect();
        let norm = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        d.iter_mut().for_each(|x| *x /= norm);
        d
    };
    let null_directions = reduced_null_basis(&v, rank, n, s);
    let weakest_directions: Vec<Vec<f64>> = (0..n).rev().map(direction).collect();
    let condition_number = if rank < n {
        f64::INFINITY
    } else {
        smax / sigma[n - 1]
    };
    let cond = Conditioning {
        singular_values: sigma.clone(),
        rank,
        rank_tolerance: tol,
        condition_number,
        null_directions,
        weakest_directions,
    };
    if rank < n || m <= n || !cost.is_finite() {
        return (cond, None);
    }
    let sigma2 = 2.0 * cost / (m - n) as f64;
    // (JᵀJ)⁻¹ = S⁻¹ V Σ⁻² Vᵀ S⁻¹ = W Wᵀ with W = S⁻¹ V Σ⁻¹ (one matrix product).
    let w = Mat::from_fn(n, n, |i, k| v[(i, k)] / (sigma[k] * s[i]));
    let product = &w * w.transpose();
    let mut matrix = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            matrix[i * n + j] = sigma2 * product[(i, j)];
        }
    }
    (
        cond,
        Some(Covariance {
            matrix,
            size: n,
            sigma2,
            dof: m - n,
        }),
    )
}

/// The covariance of a robust (M-) estimate: the sandwich `A⁻¹ B A⁻¹ · m/(m − n)` (Huber and
/// White's; `m` the residuals of the blocks with a nonzero weight, the factor the small-sample
/// correction of least squares' `m − n`) from [`Pass::robust_moments`](crate::eval::pass::Pass)'s
/// `A` (the robust cost's Hessian) and `B` (the scores' outer products). Where `A` is not
/// positive definite (outliers beyond a redescending loss's inflection outweigh the rest), the
/// reweighted normal matrix `irls` stands in for it. `None` when `m ≤ n` or neither inverts.
pub(crate) fn sandwich(
    a: &[f64],
    b: &[f64],
    irls: &[f64],
    n: usize,
    used: usize,
) -> Option<Covariance> {
    if used <= n {
        return None;
    }
    let ai = positive_inverse(a, n).or_else(|| positive_inverse(irls, n))?;
    let bm = Mat::from_fn(n, n, |i, j| b[i * n + j]);
    let c = &ai * &bm * &ai;
    let f = used as f64 / (used - n) as f64;
    let matrix: Vec<f64> = (0..n * n).map(|k| f * c[(k / n, k % n)]).collect();
    Some(Covariance {
        matrix,
        size: n,
        // The sandwich takes its scale from the residuals: nothing to rescale.
        sigma2: 1.0,
        dof: used - n,
    })
}

/// The null space spanned by the columns `rank..n` of `V` (scaled coordinates) as a reduced
/// basis: Gauss-Jordan elimination with full pivoting, so that each direction is led by one
/// coordinate that no other direction contains, and trades only with the coordinates it
/// really trades with (an arbitrary orthonormal basis mixes independent redundancies). Then
/// unscaled (`S⁻¹`), normalized, ordered by leading coordinate.
fn reduced_null_basis(v: &Mat<f64>, rank: usize, n: usize, s: &[f64]) -> Vec<Vec<f64>> {
    let k = n - rank;
    let mut rows: Vec<Vec<f64>> = (rank..n)
        .map(|j| (0..n).map(|i| v[(i, j)]).collect())
        .collect();
    let mut used = vec![false; n];
    let mut lead = vec![0; k];
    for r in 0..k {
        let (mut br, mut bc, mut best) = (r, 0, -1.0);
        for (rr, row) in rows.iter().enumerate().skip(r) {
            for c in (0..n).filter(|&c| !used[c]) {
                if row[c].abs() > best {
                    (br, bc, best) = (rr, c, row[c].abs());
                }
            }
        }
        rows.swap(r, br);
        used[bc] = true;
        lead[r] = bc;
        let p = rows[r][bc];
        rows[r].iter_mut().for_each(|x| *x /= p);
        let pivot_row = rows[r].clone();
        for (rr, row) in rows.iter_mut().enumerate() {
            let f = row[bc];
            if rr != r && f != 0.0 {
                for (x, p) in row.iter_mut().zip(&pivot_row) {
                    *x -= f * p;
                }
            }
        }
    }
    let mut out: Vec<(usize, Vec<f64>)> = rows
        .into_iter()
        .zip(lead)
        .map(|(row, l)| {
            let mut d: Vec<f64> = row.iter().zip(s).map(|(x, si)| x / si).collect();
            let norm = d.iter().map(|x| x * x).sum::<f64>().sqrt();
            d.iter_mut().for_each(|x| {
                *x /= norm;
                // Elimination leaves rounding where a coordinate does not take part.
                if x.abs() < 1e-12 {
                    *x = 0.0;
                }
            });
            (l, d)
        })
        .collect();
    out.sort_by_key(|(l, _)| *l);
    out.into_iter().map(|(_, d)| d).collect()
}

fn failed(n: usize) -> Conditioning {
    Conditioning {
        singular_values: vec![f64::NAN; n],
        rank: 0,
        rank_tolerance: 0.0,
        condition_number: f64::NAN,
        null_directions: Vec::new(),
        weakest_directions: Vec::new(),
    }
}

/// The inverse of a symmetric positive definite `h` (n × n, row-major), or `None` where it is
/// not positive definite to rounding. Scaled to a unit diagonal first, so that the test does
/// not depend on units.
pub(crate) fn positive_inverse(h: &[f64], n: usize) -> Option<Mat<f64>> {
    let d: Vec<f64> = (0..n).map(|i| h[i * n + i]).collect();
    if d.iter().any(|v| !(*v > 0.0 && v.is_finite())) {
        return None;
    }
    let s: Vec<f64> = d.iter().map(|v| 1.0 / v.sqrt()).collect();
    let hs = Mat::from_fn(n, n, |i, j| h[i * n + j] * s[i] * s[j]);
    let evd = hs.self_adjoint_eigen(Side::Lower).ok()?;
    let (e, u) = (evd.S(), evd.U());
    let top = (0..n).map(|i| e[i]).fold(0.0, f64::max);
    if (0..n).any(|i| !(e[i] > 1e-12 * top)) {
        return None;
    }
    Some(Mat::from_fn(n, n, |i, j| {
        s[i] * s[j] * (0..n).map(|k| u[(i, k)] * u[(j, k)] / e[k]).sum::<f64>()
    }))
}

/// Covariances of a [`Subset`]'s estimate: here, beside [`Covariance`], because a manifold
/// does not depend on the analysis.
impl<M: Manifold> Subset<M> {
    /// `covariance` of the free coordinates (a solve's) in the inner manifold's tangent
    /// coordinates: the held ones get zero variance (they are not estimated), so standard
    /// errors are read by the inner coordinate, as if nothing were held.
    ///
    /// ```
    /// use nlls_solvers::{Covariance, Euclidean, Subset};
    /// let s = Subset::new(Euclidean::new(3), &[1]).unwrap();
    /// let free = Covariance { matrix: vec![4.0, 1.0, 1.0, 9.0], size: 2, sigma2: 1.0, dof: 5 };
    /// let full = s.expand_covariance(&free).unwrap();
    /// assert_eq!(full.std_errors(), [2.0, 0.0, 3.0]);
    /// assert_eq!(full.get(0, 2), 1.0);
    /// ```
    ///
    /// A covariance of another size than the free coordinates is an
    /// [`Error::DimensionMismatch`].
    pub fn expand_covariance(&self, covariance: &Covariance) -> Result<Covariance, Error> {
        if covariance.size != self.free.len() {
            return Err(Error::DimensionMismatch {
                what: "covariance of a Subset's free coordinates",
                expected: self.free.len(),
                found: covariance.size,
            });
        }
        let n = self.inner.tangent_size();
        let mut matrix = vec![0.0; n * n];
        for (a, &i) in self.free.iter().enumerate() {
            for (b, &j) in self.free.iter().enumerate() {
                matrix[i * n + j] = covariance.get(a, b);
            }
        }
        Ok(Covariance {
            matrix,
            size: n,
            ..*covariance
        })
    }
}
