//! Which measurements to make next: greedy optimal design from the information matrix.
//!
//! At a solution `x̂` the data's information about the tangent update is `Λ = Σ_i J_iᵀ J_i`
//! (whitened Jacobians: the residuals already divided by their σ), and the covariance is
//! `σ̂² Λ⁻¹`. A candidate measurement that has not been made yet has a Jacobian `R` at `x̂` that
//! does not need its measured value, so its effect on the covariance is known in advance:
//! `Λ → Λ + RᵀR`. The planner adds candidates one at a time, each time the one that improves the
//! criterion most:
//!
//! - **D-optimal**: the largest `log det(Λ + RᵀR) − log det Λ = log det(I + R Λ⁻¹ Rᵀ)` (the
//!   volume of the confidence ellipsoid shrinks most; invariant to the units of the unknowns);
//! - **A-optimal** on chosen coordinates `T`: the largest decrease of `trace((Λ + RᵀR)⁻¹)_TT`
//!   (the summed variances of, say, the camera translation);
//! - **relative A-optimal** on `T`: the same sum with each variance divided by its value with
//!   the current data, so coordinates of different units or sizes count alike.
//!
//! Until the current data determine every direction, each criterion ranks D-optimally (the
//! candidates that fix a direction first), and the exchanges never undo that.
//!
//! [`plan`] then improves the greedy set by exchanges (a chosen candidate swapped for an
//! unchosen one while that improves the criterion of the whole set: on random small instances
//! the greedy set of 3 is the best one 153 times in 200, the exchanged set 188 times);
//! [`plan_until`] keeps the greedy order, whose every prefix is a good plan of its length.
//!
//! Both need only `m × m` algebra per candidate (`m` its residuals), so thousands of
//! candidates are ranked in milliseconds. Where the current data leave a direction undetermined
//! (`Λ` singular), `Λ` is regularized by `10⁻¹⁰` of each coordinate's scale: a candidate that
//! fixes the direction then gains `≈ log 10¹⁰` and is chosen first.
//!
//! ```
//! use nlls_solvers::design::{Candidates, Criterion, plan};
//!
//! // A line y = a + b t measured at t = 0 and t = 0.1: which t of 0.05, 1, −1 next?
//! let rows = |t: f64| vec![1.0, t];
//! let information = [2.0, 0.1, 0.1, 0.01]; // Σ [1 t]ᵀ[1 t]
//! let mut candidates = Candidates::new(2);
//! for t in [0.05, 1.0, -1.0] {
//!     candidates.push(&rows(t)).unwrap();
//! }
//! let p = plan(&information, &candidates, &Criterion::DOptimal, 2).unwrap();
//! assert_eq!(p.chosen, vec![2, 1]); // the farthest from the data, then the other side
//! ```

use crate::{Error, JacobianSource, Linearizer, Problem};
use nalgebra::{DMatrix, DVector};

/// The candidate measurements: each a whitened Jacobian block `R_c` (`m_c × n`, row-major) at
/// the current estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidates {
    n: usize,
    rows: Vec<f64>,
    starts: Vec<usize>,
}

impl Candidates {
    /// An empty set over `n` tangent coordinates.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            rows: Vec::new(),
            starts: vec![0],
        }
    }

    /// Adds a candidate with Jacobian rows `rows` (`m × n` row-major, `m ≥ 0`: a candidate
    /// that would measure nothing, such as a target out of view, has no rows).
    pub fn push(&mut self, rows: &[f64]) -> Result<(), Error> {
        if !rows.len().is_multiple_of(self.n.max(1)) {
            return Err(Error::DimensionMismatch {
                what: "candidate Jacobian rows (a multiple of the tangent size)",
                expected: rows.len().div_ceil(self.n.max(1)) * self.n,
                found: rows.len(),
            });
        }
        if rows.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidOptions(format!(
                "candidate {} has a non-finite Jacobian",
                self.len()
            )));
        }
        self.rows.extend_from_slice(rows);
        self.starts.push(self.rows.len());
        Ok(())
    }

    /// One candidate per residual block of `problem`, its Jacobian at `x` (the blocks' measured
    /// values do not matter for a model whose Jacobian does not depend on them, as for every
    /// model `measured − predicted`).
    pub fn from_problem<P: Problem>(
        problem: &P,
        x: &[f64],
        source: JacobianSource,
    ) -> Result<Self, Error> {
        let n = crate::Manifold::tangent_size(problem.manifold());
        let mut set = Self::new(n);
        each_block_jacobian(problem, x, source, |_, j| set.push(j))?;
        Ok(set)
    }

    /// Tangent size.
    pub fn tangent_size(&self) -> usize {
        self.n
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.starts.len() - 1
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Candidate `c`'s Jacobian rows.
    pub fn rows(&self, c: usize) -> &[f64] {
        &self.rows[self.starts[c]..self.starts[c + 1]]
    }

    /// The information `RᵀR` of candidate `c`, added to `information` (n × n, row-major).
    pub fn add_information(&self, c: usize, information: &mut [f64]) {
        add_gram(self.rows(c), self.n, information);
    }

    /// The candidates `which`, in that order.
    fn subset(&self, which: &[usize]) -> Candidates {
        let mut s = Candidates::new(self.n);
        for &c in which {
            s.rows.extend_from_slice(self.rows(c));
            s.starts.push(s.rows.len());
        }
        s
    }
}

/// `Σ_i J_iᵀ J_i` over the blocks of `problem` at `x` (n × n, row-major): the information
/// matrix of its data, whose inverse times σ̂² is the covariance.
pub fn information<P: Problem>(
    problem: &P,
    x: &[f64],
    source: JacobianSource,
) -> Result<Vec<f64>, Error> {
    let n = crate::Manifold::tangent_size(problem.manifold());
    let mut h = vec![0.0; n * n];
    each_block_jacobian(problem, x, source, |_, j| {
        add_gram(j, n, &mut h);
        Ok(())
    })?;
    Ok(h)
}

/// Calls `f(block, J_block)` for every block at `x`.
fn each_block_jacobian<P: Problem>(
    problem: &P,
    x: &[f64],
    source: JacobianSource,
    mut f: impl FnMut(usize, &[f64]) -> Result<(), Error>,
) -> Result<(), Error> {
    let n = crate::Manifold::tangent_size(problem.manifold());
    let m = problem.block_size();
    let mut lin = Linearizer::new(problem, source)?;
    lin.prepare(x);
    let (mut r, mut j) = (vec![0.0; m], vec![0.0; m * n]);
    for b in 0..problem.num_blocks() {
        lin.linearize(x, b, &mut r, &mut j)
            .map_err(|e| Error::InitialEvaluation(e.with_block(b)))?;
        if j.iter().any(|v| !v.is_finite()) {
            return Err(Error::InitialEvaluation(crate::EvalError::NonFinite {
                block: b,
            }));
        }
        f(b, &j)?;
    }
    Ok(())
}

/// `h += RᵀR` for `R` with `n` columns.
fn add_gram(rows: &[f64], n: usize, h: &mut [f64]) {
    for row in rows.chunks_exact(n) {
        for (i, &a) in row.iter().enumerate() {
            if a != 0.0 {
                for (hij, &b) in h[i * n..(i + 1) * n].iter_mut().zip(row) {
                    *hij += a * b;
                }
            }
        }
    }
}

/// What the planner maximizes.
#[derive(Debug, Clone, PartialEq)]
pub enum Criterion {
    /// The increase of `log det Λ`: every unknown at once, whatever their units.
    DOptimal,
    /// The decrease of the summed variances of these tangent coordinates (in their units: the
    /// right sum when they share one, as a translation's three coordinates).
    AOptimal(Vec<usize>),
    /// The decrease of the summed variances of these tangent coordinates, each relative to its
    /// variance with the current data (`Σ_jj` after ÷ `Σ_jj` now): unit-free, so a rotation
    /// and a translation, or a translation and a much smaller offset, count alike, and each
    /// coordinate's standard error shrinks in proportion rather than the largest one alone.
    RelativeAOptimal(Vec<usize>),
}

/// A criterion resolved against the current data: the log-determinant, or a weighted trace
/// over `(coordinate, weight)` pairs.
#[derive(Debug, Clone)]
enum Rule {
    LogDet,
    Trace(Vec<(usize, f64)>),
}

impl Rule {
    /// `criterion`'s rule, the relative weights `1 / Σ_jj` from the regularized inverse of the
    /// current `information`.
    fn new(criterion: &Criterion, information: &[f64], scale: &[f64]) -> Result<Self, Error> {
        Ok(match criterion {
            Criterion::DOptimal => Rule::LogDet,
            Criterion::AOptimal(t) => Rule::Trace(t.iter().map(|&j| (j, 1.0)).collect()),
            Criterion::RelativeAOptimal(t) => {
                let n = scale.len();
                let sigma = regularized_inverse(DMatrix::from_row_slice(n, n, information), scale)?;
                Rule::Trace(t.iter().map(|&j| (j, 1.0 / sigma[(j, j)])).collect())
            }
        })
    }
}

/// A greedy plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The chosen candidates, in the order chosen.
    pub chosen: Vec<usize>,
    /// `Λ⁻¹` (n × n, row-major; multiply by σ̂² for the covariance) of the current data, `None`
    /// where they leave a direction undetermined.
    pub current: Option<Vec<f64>>,
    /// `Λ⁻¹` after each addition (`None` while a direction is still undetermined).
    pub after: Vec<Option<Vec<f64>>>,
    /// Unit tangent directions the current data leave undetermined (empty when `Λ` is full
    /// rank).
    pub undetermined: Vec<Vec<f64>>,
    /// After how many of the chosen candidates every direction is determined (`Some(0)` when
    /// the current data already determine all; `None` when the plan does not reach it).
    pub determined_after: Option<usize>,
}

/// Relative eigenvalue (of the unit-diagonal-scaled Λ) below which a direction counts as
/// undetermined: the scaled Jacobian's singular value below
/// [`RANK_TOLERANCE`](crate::RANK_TOLERANCE) of the largest, as the solvers' rank test.
const EIGENVALUE_TOLERANCE: f64 = crate::RANK_TOLERANCE * crate::RANK_TOLERANCE;

/// Regularization of a singular Λ, relative to each coordinate's scale.
const REGULARIZATION: f64 = 1e-10;

/// Unit tangent directions (unscaled coordinates) that `information` (n × n, row-major)
/// leaves undetermined: the unit-diagonal-scaled matrix's eigenvectors of eigenvalue below
/// `10⁻¹⁴` of the largest (a scaled singular value below `10⁻⁷`).
pub fn undetermined(information: &[f64], n: usize) -> Result<Vec<Vec<f64>>, Error> {
    if information.len() != n * n {
        return Err(Error::DimensionMismatch {
            what: "information matrix (n × n)",
            expected: n * n,
            found: information.len(),
        });
    }
    Ok(null_directions(
        &DMatrix::from_row_slice(n, n, information),
        &vec![1.0; n],
    ))
}

/// Chooses `add` candidates by `criterion` (never one twice): greedily, then improved by
/// exchanges (Fedorov's: a chosen candidate swapped for an unchosen one while that improves the
/// criterion of the whole set), listed in the greedy order within the final set. `information`
/// is the current data's `Λ` (n × n, row-major), all zeros when there are none.
pub fn plan(
    information: &[f64],
    candidates: &Candidates,
    criterion: &Criterion,
    add: usize,
) -> Result<Plan, Error> {
    let first = plan_until(information, candidates, criterion, add, |_| false)?;
    let mut set = first.chosen.clone();
    let scale = coordinate_scale(information, candidates);
    let rule = Rule::new(criterion, information, &scale)?;
    if !exchange(information, candidates, &rule, &scale, &mut set)? {
        return Ok(first);
    }
    // The improved set, in the order the greedy rule takes it from the current data.
    let order = candidates.subset(&set);
    let mut p = greedy(information, &order, &rule, set.len(), &scale, |_| false)?;
    p.chosen = p.chosen.iter().map(|&k| set[k]).collect();
    Ok(p)
}

/// At most this many swaps per chosen candidate: each one strictly improves the criterion, so
/// the loop ends anyway; the bound keeps the time predictable.
const MAX_EXCHANGES_PER_CHOICE: usize = 10;

/// Swaps members of `set` for unchosen candidates while the best swap improves the criterion
/// of `Λ + Σ_set RᵀR` by more than rounding; returns whether `set` changed. A set that
/// determines every direction keeps doing so: a member without which a direction would be
/// undetermined is not swapped (and a set that does not is ranked D-optimally, as the greedy
/// rule ranks until it does).
fn exchange(
    information: &[f64],
    candidates: &Candidates,
    rule: &Rule,
    scale: &[f64],
    set: &mut [usize],
) -> Result<bool, Error> {
    let n = candidates.n;
    let mut in_set = vec![false; candidates.len()];
    set.iter().for_each(|&c| in_set[c] = true);
    let mut all = information.to_vec();
    set.iter()
        .for_each(|&c| candidates.add_information(c, &mut all));
    let determined = null_directions(&DMatrix::from_row_slice(n, n, &all), scale).is_empty();
    let rule = if determined { rule } else { &Rule::LogDet };
    let mut changed = false;
    for _ in 0..MAX_EXCHANGES_PER_CHOICE * set.len() {
        // The best swap (slot, candidate, gain over keeping the slot's member).
        let mut best: Option<(usize, usize, f64)> = None;
        for slot in 0..set.len() {
            // Λ without this slot's member, regularized as in the greedy rule.
            let mut h = information.to_vec();
            for (k, &c) in set.iter().enumerate() {
                if k != slot {
                    candidates.add_information(c, &mut h);
                }
            }
            let h = DMatrix::from_row_slice(n, n, &h);
            if determined && !null_directions(&h, scale).is_empty() {
                continue;
            }
            let sigma = regularized_inverse(h, scale)?;
            let keep = gain(candidates.rows(set[slot]), n, &sigma, rule);
            for c in 0..candidates.len() {
                if in_set[c] {
                    continue;
                }
                let better = gain(candidates.rows(c), n, &sigma, rule) - keep;
                // Relative to the criterion's size, so that rounding never swaps back and forth.
                if better > 1e-9 * keep.abs().max(1e-300) && best.is_none_or(|(_, _, b)| better > b)
                {
                    best = Some((slot, c, better));
                }
            }
        }
        let Some((slot, c, _)) = best else { break };
        in_set[set[slot]] = false;
        in_set[c] = true;
        set[slot] = c;
        changed = true;
    }
    Ok(changed)
}

/// The greedy rule alone, stopping early once `done(Λ⁻¹)` holds after an addition (at most
/// `max_add`): each addition the best given the ones before it, so every prefix of the plan is
/// a good plan of its length.
pub fn plan_until(
    information: &[f64],
    candidates: &Candidates,
    criterion: &Criterion,
    max_add: usize,
    done: impl FnMut(&[f64]) -> bool,
) -> Result<Plan, Error> {
    let n = candidates.n;
    if information.len() != n * n {
        return Err(Error::DimensionMismatch {
            what: "information matrix (n × n)",
            expected: n * n,
            found: information.len(),
        });
    }
    if information.iter().any(|v| !v.is_finite()) {
        return Err(Error::InvalidOptions(
            "the information matrix is not finite".into(),
        ));
    }
    if let Criterion::AOptimal(t) | Criterion::RelativeAOptimal(t) = criterion {
        if t.is_empty() || t.iter().any(|&i| i >= n) {
            return Err(Error::InvalidOptions(format!(
                "A-optimal coordinates must be a non-empty subset of 0..{n}, got {t:?}"
            )));
        }
    }
    if max_add > candidates.len() {
        return Err(Error::InvalidOptions(format!(
            "{max_add} additions asked of {} candidates",
            candidates.len()
        )));
    }
    let scale = coordinate_scale(information, candidates);
    let rule = Rule::new(criterion, information, &scale)?;
    greedy(information, candidates, &rule, max_add, &scale, done)
}

/// The greedy rule of [`plan_until`] on checked inputs, with the coordinates' scale given.
fn greedy(
    information: &[f64],
    candidates: &Candidates,
    rule: &Rule,
    max_add: usize,
    scale: &[f64],
    mut done: impl FnMut(&[f64]) -> bool,
) -> Result<Plan, Error> {
    let n = candidates.n;
    let mut lambda = DMatrix::from_row_slice(n, n, information);
    let undetermined = null_directions(&lambda, scale);
    let mut plan = Plan {
        chosen: Vec::with_capacity(max_add),
        current: undetermined.is_empty().then(|| inverse(&lambda)).flatten(),
        after: Vec::with_capacity(max_add),
        determined_after: undetermined.is_empty().then_some(0),
        undetermined,
    };
    let mut used = vec![false; candidates.len()];
    for k in 0..max_add {
        let sigma = regularized_inverse(lambda.clone(), scale)?;
        // Until every direction is determined, the one that fixes a direction first: the
        // log-determinant gains `≈ log 10¹⁰` by it, where a trace, relative or not, may not.
        let rule = if plan.determined_after.is_some() {
            rule
        } else {
            &Rule::LogDet
        };
        let mut best: Option<(usize, f64)> = None;
        for c in 0..candidates.len() {
            if used[c] {
                continue;
            }
            let gain = gain(candidates.rows(c), n, &sigma, rule);
            if best.is_none_or(|(_, g)| gain > g) {
                best = Some((c, gain));
            }
        }
        let Some((c, _)) = best else { break };
        used[c] = true;
        plan.chosen.push(c);
        let mut h: Vec<f64> = lambda.transpose().as_slice().to_vec(); // row-major
        candidates.add_information(c, &mut h);
        lambda = DMatrix::from_row_slice(n, n, &h);
        let determined = null_directions(&lambda, scale).is_empty();
        let inv = determined.then(|| inverse(&lambda)).flatten();
        if determined && plan.determined_after.is_none() {
            plan.determined_after = Some(k + 1);
        }
        let stop = inv.as_deref().is_some_and(&mut done);
        plan.after.push(inv);
        if stop {
            break;
        }
    }
    Ok(plan)
}

/// Each coordinate's scale: its information now, or what the candidates would give it on
/// average (1 where neither gives any).
fn coordinate_scale(information: &[f64], candidates: &Candidates) -> Vec<f64> {
    let n = candidates.n;
    let mut scale = vec![0.0; n];
    for c in 0..candidates.len() {
        for row in candidates.rows(c).chunks_exact(n) {
            for (s, v) in scale.iter_mut().zip(row) {
                *s += v * v;
            }
        }
    }
    for (i, s) in scale.iter_mut().enumerate() {
        *s = (information[i * n + i]).max(*s / candidates.len().max(1) as f64);
        if !(*s > 0.0) {
            *s = 1.0;
        }
    }
    scale
}

/// The criterion's improvement from adding rows `R` to a Λ whose (regularized) inverse is
/// `sigma`: `log det(I + RΣRᵀ)` or `Σ_j w_j (ΣRᵀ (I + RΣRᵀ)⁻¹ RΣ)_jj`.
fn gain(rows: &[f64], n: usize, sigma: &DMatrix<f64>, rule: &Rule) -> f64 {
    let m = rows.len() / n;
    if m == 0 {
        return 0.0;
    }
    let r = DMatrix::from_row_slice(m, n, rows);
    let u = &r * sigma; // m × n
    let mut s = &u * r.transpose();
    for i in 0..m {
        s[(i, i)] += 1.0;
    }
    let Some(chol) = s.cholesky() else {
        return f64::NEG_INFINITY;
    };
    match rule {
        Rule::LogDet => 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>(),
        Rule::Trace(t) => {
            let mut total = 0.0;
            for &(j, w) in t {
                let col = DVector::from_fn(m, |i, _| u[(i, j)]);
                total += w * col.dot(&chol.solve(&col));
            }
            total
        }
    }
}

/// `(Λ + 10⁻¹⁰ diag(scale))⁻¹`, the inverse both the greedy rule and the exchanges rank with.
fn regularized_inverse(mut lambda: DMatrix<f64>, scale: &[f64]) -> Result<DMatrix<f64>, Error> {
    let n = lambda.nrows();
    for i in 0..n {
        lambda[(i, i)] += REGULARIZATION * scale[i];
    }
    inverse(&lambda)
        .map(|v| DMatrix::from_row_slice(n, n, &v))
        .ok_or_else(|| {
            Error::LinearAlgebra(
                "the regularized information matrix is not positive definite".into(),
            )
        })
}

/// `Λ⁻¹` row-major, `None` when Λ is not positive definite.
fn inverse(lambda: &DMatrix<f64>) -> Option<Vec<f64>> {
    let inv = lambda.clone().cholesky()?.inverse();
    let v: Vec<f64> = inv.transpose().as_slice().to_vec();
    v.iter().all(|x| x.is_finite()).then_some(v)
}

/// Unit directions (unscaled coordinates) where the unit-diagonal-scaled Λ has an eigenvalue
/// below [`EIGENVALUE_TOLERANCE`] of its largest.
fn null_directions(lambda: &DMatrix<f64>, scale: &[f64]) -> Vec<Vec<f64>> {
    let n = lambda.nrows();
    let d: Vec<f64> = (0..n)
        .map(|i| {
            let v = lambda[(i, i)];
            if v > 0.0 { v.sqrt() } else { scale[i].sqrt() }
        })
        .collect();
    let scaled = DMatrix::from_fn(n, n, |i, j| lambda[(i, j)] / (d[i] * d[j]));
    let eig = scaled.symmetric_eigen();
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    (0..n)
        .filter(|&k| !(eig.eigenvalues[k] > EIGENVALUE_TOLERANCE * max))
        .map(|k| {
            let v: Vec<f64> = (0..n).map(|i| eig.eigenvectors[(i, k)] / d[i]).collect();
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            v.iter().map(|x| x / norm).collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(ts: &[f64]) -> Candidates {
        let mut c = Candidates::new(2);
        for &t in ts {
            c.push(&[1.0, t]).unwrap();
        }
        c
    }

    #[test]
    fn d_optimal_first_pick_is_the_brute_force_best() {
        // Λ from t = 0, 0.1; log det(Λ + r rᵀ) by direct determinant for each candidate.
        let lambda = [2.0, 0.1, 0.1, 0.01];
        let ts = [0.3, -0.2, 0.05, 0.7, -0.9, 0.0];
        let p = plan(&lambda, &line(&ts), &Criterion::DOptimal, 1).unwrap();
        let det = |t: f64| (2.0 + 1.0) * (0.01 + t * t) - (0.1 + t) * (0.1 + t);
        let best = (0..ts.len())
            .max_by(|&a, &b| det(ts[a]).total_cmp(&det(ts[b])))
            .unwrap();
        assert_eq!(p.chosen, vec![best]);
        // The inverse after the addition is Λ'⁻¹.
        let t = ts[best];
        let h = [3.0, 0.1 + t, 0.1 + t, 0.01 + t * t];
        let inv = p.after[0].as_ref().unwrap();
        let d = det(t);
        let expect = [h[3] / d, -h[1] / d, -h[2] / d, h[0] / d];
        for (a, b) in inv.iter().zip(expect) {
            assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{a} vs {b}");
        }
    }

    #[test]
    fn a_optimal_on_the_intercept_picks_near_zero() {
        // Data at t = 0, 2. The intercept's variance (4 + t²) / (8 + 2t² − 4t) after a point at
        // t: 0.83 at t = 4 and t = 1, 0.34 at t = −1.5; the determinant 8 + 2t² − 4t is largest
        // at t = 4 (24, against 18.5).
        let lambda = [2.0, 2.0, 2.0, 4.0];
        let ts = [4.0, 1.0, -1.5];
        let p = plan(&lambda, &line(&ts), &Criterion::AOptimal(vec![0]), 1).unwrap();
        assert_eq!(p.chosen, vec![2]);
        let var = p.after[0].as_ref().unwrap()[0];
        assert!((var - 6.25 / 18.5).abs() < 1e-12, "{var}");
        let d = plan(&lambda, &line(&ts), &Criterion::DOptimal, 1).unwrap();
        assert_eq!(d.chosen, vec![0]);
    }

    /// `Σ_j (Λ + Σ_set RᵀR)⁻¹_jj / Λ⁻¹_jj` over `t` by explicit inverses.
    fn relative_trace(lambda: &[f64], c: &Candidates, set: &[usize], t: &[usize]) -> f64 {
        let n = c.tangent_size();
        let now = inverse(&DMatrix::from_row_slice(n, n, lambda)).unwrap();
        let mut h = lambda.to_vec();
        set.iter().for_each(|&k| c.add_information(k, &mut h));
        let after = inverse(&DMatrix::from_row_slice(n, n, &h)).unwrap();
        t.iter().map(|&j| after[j * n + j] / now[j * n + j]).sum()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// The relative A-optimal first pick is the brute-force best, and the plan does not
        /// change when a coordinate's unit does (its column scaled by `s`), where the plain
        /// A-optimal sum weighs the coordinates by their units.
        #[test]
        fn relative_a_optimal_is_the_brute_force_best_and_unit_free(
            rows in proptest::collection::vec(-1.0f64..1.0, 10 * 3),
            s in 1e-3f64..1e3,
        ) {
            let lambda = [1.0, 0.2, 0.0, 0.2, 0.5, 0.1, 0.0, 0.1, 0.3];
            let t = vec![0, 2];
            let mut c = Candidates::new(3);
            for r in rows.chunks_exact(3) {
                c.push(r).unwrap();
            }
            let p = plan_until(&lambda, &c, &Criterion::RelativeAOptimal(t.clone()), 1, |_| false)
                .unwrap();
            let value = relative_trace(&lambda, &c, &p.chosen, &t);
            for k in 0..c.len() {
                proptest::prop_assert!(relative_trace(&lambda, &c, &[k], &t) >= value - 1e-9);
            }
            // Coordinate 2 in other units: x₂ → x₂ / s, so its column of J scales by s.
            let mut scaled = Candidates::new(3);
            for r in rows.chunks_exact(3) {
                scaled.push(&[r[0], r[1], s * r[2]]).unwrap();
            }
            let f = [1.0, 1.0, s];
            let lambda_s: Vec<f64> = (0..9).map(|k| lambda[k] * f[k / 3] * f[k % 3]).collect();
            let q = plan(&lambda_s, &scaled, &Criterion::RelativeAOptimal(t.clone()), 3).unwrap();
            let r = plan(&lambda, &c, &Criterion::RelativeAOptimal(t), 3).unwrap();
            let (mut a, mut b) = (q.chosen.clone(), r.chosen.clone());
            a.sort_unstable();
            b.sort_unstable();
            proptest::prop_assert_eq!(a, b);
        }
    }

    #[test]
    fn relative_a_optimal_counts_a_small_coordinate_that_plain_a_optimal_ignores() {
        // Two independent coordinates, variances 1 and 10⁻⁴ now. Candidate 0 halves the first's
        // variance, candidate 1 the second's to a tenth: the plain sum gains 0.5 against
        // 9·10⁻⁵, the relative one 0.5 against 0.9.
        let lambda = [1.0, 0.0, 0.0, 1e4];
        let mut c = Candidates::new(2);
        c.push(&[1.0, 0.0]).unwrap();
        c.push(&[0.0, 300.0]).unwrap();
        let plain = plan(&lambda, &c, &Criterion::AOptimal(vec![0, 1]), 1).unwrap();
        let relative = plan(&lambda, &c, &Criterion::RelativeAOptimal(vec![0, 1]), 1).unwrap();
        assert_eq!(plain.chosen, vec![0]);
        assert_eq!(relative.chosen, vec![1]);
    }

    #[test]
    fn every_criterion_fixes_an_undetermined_direction_first_and_keeps_it_fixed() {
        // Coordinates 0 and 1 measured, 2 free. Candidate 1 alone fixes it; candidates 0 and 2
        // carry much more about 0 and 1, so a trace over them (plain: candidate 1 gains nothing;
        // relative over all three: about 1 against 1.98) would take them first, and an
        // exchange would swap candidate 1 out for the other of them.
        let lambda = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let mut c = Candidates::new(3);
        c.push(&[10.0, 0.0, 0.0, 0.0, 10.0, 0.0]).unwrap();
        c.push(&[0.0, 0.0, 1.0]).unwrap();
        c.push(&[9.0, 0.0, 0.0, 0.0, 9.0, 0.0]).unwrap();
        for criterion in [
            Criterion::DOptimal,
            Criterion::AOptimal(vec![0, 1]),
            Criterion::RelativeAOptimal(vec![0, 1, 2]),
        ] {
            let p = plan(&lambda, &c, &criterion, 2).unwrap();
            assert_eq!(p.chosen[0], 1, "{criterion:?}");
            assert_eq!(p.determined_after, Some(1), "{criterion:?}");
            assert!(p.after.iter().all(Option::is_some), "{criterion:?}");
        }
    }

    #[test]
    fn undetermined_directions_are_named_and_fixed_first() {
        // One point at t = 1: the line is undetermined along (1, −1)/√2.
        let lambda = [1.0, 1.0, 1.0, 1.0];
        let p = plan(
            &lambda,
            &line(&[1.0, 1.0, 3.0, 1.0]),
            &Criterion::DOptimal,
            2,
        )
        .unwrap();
        assert_eq!(p.undetermined.len(), 1);
        let u = &p.undetermined[0];
        assert!((u[0] + u[1]).abs() < 1e-6, "{u:?}");
        assert_eq!(p.chosen[0], 2);
        assert_eq!(p.determined_after, Some(1));
        assert!(p.current.is_none() && p.after[0].is_some());
    }

    #[test]
    fn plan_until_stops_when_done() {
        let lambda = [2.0, 0.1, 0.1, 0.01];
        let c = line(&[1.0, -1.0, 2.0, -2.0, 3.0]);
        let p = plan_until(&lambda, &c, &Criterion::DOptimal, 5, |inv| inv[3] < 0.3).unwrap();
        assert!(p.chosen.len() < 5);
        let slope_var: Vec<f64> = p.after.iter().map(|a| a.as_ref().unwrap()[3]).collect();
        // Stopped at the first addition that reached it.
        assert!(slope_var.last().unwrap() < &0.3);
        assert!(slope_var[..slope_var.len() - 1].iter().all(|v| *v >= 0.3));
        assert!(p.current.unwrap()[3] >= 0.3);
    }

    /// `log det(Λ + Σ_set RᵀR)` by Cholesky.
    fn log_det(lambda: &[f64], c: &Candidates, set: &[usize]) -> f64 {
        let n = c.tangent_size();
        let mut h = lambda.to_vec();
        set.iter().for_each(|&k| c.add_information(k, &mut h));
        let l = DMatrix::from_row_slice(n, n, &h).cholesky().unwrap();
        2.0 * l.l().diagonal().iter().map(|d| d.ln()).sum::<f64>()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// The exchanges never make the greedy choice worse, end where no single swap improves
        /// the set, and on small instances reach the brute-force best set of 3 in most cases.
        #[test]
        fn exchanges_improve_the_greedy_plan_to_a_swap_optimum(
            rows in proptest::collection::vec(-1.0f64..1.0, 12 * 3),
        ) {
            let mut c = Candidates::new(3);
            for r in rows.chunks_exact(3) {
                c.push(r).unwrap();
            }
            let lambda = [0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1];
            let greedy = plan_until(&lambda, &c, &Criterion::DOptimal, 3, |_| false).unwrap();
            let p = plan(&lambda, &c, &Criterion::DOptimal, 3).unwrap();
            let value = log_det(&lambda, &c, &p.chosen);
            proptest::prop_assert!(value >= log_det(&lambda, &c, &greedy.chosen) - 1e-12);
            for slot in 0..3 {
                for other in (0..c.len()).filter(|k| !p.chosen.contains(k)) {
                    let mut swapped = p.chosen.clone();
                    swapped[slot] = other;
                    proptest::prop_assert!(log_det(&lambda, &c, &swapped) <= value + 1e-9);
                }
            }
            // The predictions follow the final set.
            let mut h = lambda.to_vec();
            p.chosen.iter().for_each(|&k| c.add_information(k, &mut h));
            let inv = inverse(&DMatrix::from_row_slice(3, 3, &h)).unwrap();
            for (a, b) in p.after.last().unwrap().as_ref().unwrap().iter().zip(&inv) {
                proptest::prop_assert!((a - b).abs() < 1e-9 * b.abs().max(1.0));
            }
        }
    }

    #[test]
    fn exchanges_find_what_greedy_misses() {
        // Over 200 seeded instances of 3 of 12 random rows, the greedy set is the brute-force
        // best less often than the exchanged one, and the exchanged one never worse.
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let lambda = [0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1];
        let (mut greedy_best, mut exchanged_best) = (0, 0);
        for _ in 0..200 {
            let mut c = Candidates::new(3);
            for _ in 0..12 {
                c.push(&[next(), next(), next()]).unwrap();
            }
            let mut best = f64::NEG_INFINITY;
            for a in 0..12 {
                for b in a + 1..12 {
                    for d in b + 1..12 {
                        best = best.max(log_det(&lambda, &c, &[a, b, d]));
                    }
                }
            }
            let g = plan_until(&lambda, &c, &Criterion::DOptimal, 3, |_| false).unwrap();
            let p = plan(&lambda, &c, &Criterion::DOptimal, 3).unwrap();
            greedy_best += usize::from(log_det(&lambda, &c, &g.chosen) >= best - 1e-9);
            exchanged_best += usize::from(log_det(&lambda, &c, &p.chosen) >= best - 1e-9);
        }
        assert!(
            exchanged_best > greedy_best,
            "{exchanged_best} vs {greedy_best}"
        );
        assert!(exchanged_best >= 180, "{exchanged_best} of 200");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let c = line(&[1.0]);
        assert!(plan(&[1.0; 3], &c, &Criterion::DOptimal, 1).is_err());
        assert!(plan(&[f64::NAN; 4], &c, &Criterion::DOptimal, 1).is_err());
        assert!(plan(&[1.0; 4], &c, &Criterion::DOptimal, 2).is_err());
        assert!(plan(&[1.0; 4], &c, &Criterion::AOptimal(vec![2]), 1).is_err());
        assert!(plan(&[1.0; 4], &c, &Criterion::RelativeAOptimal(vec![]), 1).is_err());
        assert!(Candidates::new(2).push(&[1.0, 2.0, 3.0]).is_err());
        assert!(Candidates::new(2).push(&[1.0, f64::INFINITY]).is_err());
    }
}
