//! Evaluation of a block problem: where each block sits in the state and the Jacobian, and the
//! pass that fills residuals and block Jacobians, on several threads with the same bits.

use crate::blocks::cost::PlusJacobians;
use crate::blocks::layout::Layout;
use crate::blocks::problem::BlockProblem;
use crate::eval::pass::{Linearization, Pass};
use crate::{EvalError, Loss};
use std::ops::Range;
use std::sync::Arc;

/// Residual blocks whose costs are summed together before the sums are added in order: the
/// unit of work that makes a total independent of the thread count.
pub(crate) const COST_CHUNK: usize = 64;
/// Below this many residual blocks a part of a pass (one thread's turn) is not worth its
/// hand-over.
const MIN_BLOCKS_PER_PART: usize = 2048;

impl Layout {
    pub(crate) fn new(problem: &BlockProblem) -> Self {
        let mut ambient = Vec::new();
        let mut tangent_size = Vec::new();
        let mut tangent = Vec::new();
        let mut plus = Vec::new();
        let (mut a, mut t, mut pl) = (0, 0, 0);
        for p in &problem.parameters {
            let (na, nt) = (p.manifold.ambient_size(), p.manifold.tangent_size());
            ambient.push(a..a + na);
            tangent_size.push(nt);
            tangent.push((!p.constant).then(|| t..t + nt));
            // A Euclidean block's plus-Jacobian is the identity, never stored or read.
            let stored = if p.euclidean { 0 } else { na * nt };
            plus.push(pl..pl + stored);
            a += na;
            pl += stored;
            if !p.constant {
                t += nt;
            }
        }
        let count = problem.residuals.len();
        let mut columns = Vec::with_capacity(count);
        let mut block_list = Vec::with_capacity(2 * count);
        let mut block_start = Vec::with_capacity(count + 1);
        block_start.push(0);
        let mut jacobian_offsets = Vec::with_capacity(count + 1);
        let mut row_offsets = Vec::with_capacity(count + 1);
        jacobian_offsets.push(0);
        row_offsets.push(0);
        let (mut m, mut j) = (0, 0);
        for r in &problem.residuals {
            let nr = r.cost.num_residuals();
            let mut c = 0;
            for p in problem.params_of(r) {
                block_list.push((
                    u32::try_from(p).expect("fewer than 2³² parameter blocks"),
                    u32::try_from(c).expect("a residual block of fewer than 2³² columns"),
                ));
                c += tangent_size[p];
            }
            block_start.push(block_list.len());
            columns.push(u32::try_from(c).expect("a residual block of fewer than 2³² columns"));
            m += nr;
            j += nr * c;
            jacobian_offsets.push(j);
            row_offsets.push(m);
        }
        let ambient_offsets = std::iter::once(0)
            .chain(ambient.iter().map(|a| a.end))
            .collect();
        Self {
            ambient,
            ambient_offsets,
            tangent_size,
            tangent,
            plus,
            n: t,
            columns,
            block_list,
            block_start,
            m,
            jacobian_offsets,
            row_offsets,
        }
    }
}

impl Linearization {
    /// Zeros of `layout`'s sizes, written on up to `threads` threads.
    pub(crate) fn new(layout: &Layout, threads: usize) -> Self {
        let values = *layout.jacobian_offsets.last().unwrap_or(&0);
        Self {
            residuals: crate::eval::parallel::zeros(layout.m, threads),
            jacobian: crate::eval::parallel::zeros(values, threads),
        }
    }
}

/// A [`BlockProblem`] as the solvers see it: the [`Pass`] over its residual blocks (the
/// one-block [`Problem`](crate::Problem)'s is [`ProblemPass`](crate::eval::pass::ProblemPass)).
pub(crate) struct BlockPass<'p> {
    problem: &'p BlockProblem,
    pub(crate) layout: Arc<Layout>,
    /// Plus-Jacobians of every parameter block at the last linearized point, and whether each
    /// is the identity.
    plus: Vec<f64>,
    identity: Vec<bool>,
    /// The free Euclidean parameter blocks with a finite bound (the only ones a step is
    /// projected for).
    bounded: Vec<usize>,
    threads: usize,
    /// Dense paths only: the linearization the dense sums are made from.
    dense: Option<Linearization>,
    /// Losses corrected so that `J̃ᵀJ̃` is the robust cost's Hessian (for the covariance).
    exact_hessian: bool,
}

impl<'p> BlockPass<'p> {
    pub(crate) fn new(problem: &'p BlockProblem, layout: Arc<Layout>, threads: usize) -> Self {
        let plus = vec![0.0; layout.plus.last().map_or(0, |r| r.end)];
        let identity = problem.parameters.iter().map(|p| p.euclidean).collect();
        let bounded = (problem.parameters.iter().enumerate())
            .filter(|(i, p)| {
                let finite = p.lower.iter().chain(&p.upper).any(|v| v.is_finite());
                p.euclidean && finite && layout.tangent[*i].is_some()
            })
            .map(|(i, _)| i)
            .collect();
        Self {
            problem,
            layout,
            plus,
            identity,
            bounded,
            threads,
            dense: None,
            exact_hessian: false,
        }
    }

    /// The same pass with every loss corrected so that `J̃ᵀJ̃` is the robust cost's Hessian
    /// `Σ J_iᵀ(ρ'I + 2ρ'' r_i r_iᵀ)J_i` ([`Loss::correct_hessian`]) instead of the solver's
    /// reweighted `Σ ρ' J_iᵀJ_i`; its residuals are then not a Gauss-Newton model's.
    pub(crate) fn with_exact_hessian(mut self) -> Self {
        self.exact_hessian = true;
        self
    }

    fn ranges(&self) -> Vec<Range<usize>> {
        // Ranges of whole cost chunks, so that the chunk sums do not depend on the split.
        let chunks = self.problem.residuals.len().div_ceil(COST_CHUNK);
        crate::eval::parallel::split(chunks, self.threads, MIN_BLOCKS_PER_PART / COST_CHUNK)
            .into_iter()
            .map(|r| {
                let total = self.problem.residuals.len();
                (r.start * COST_CHUNK).min(total)..(r.end * COST_CHUNK).min(total)
            })
            .collect()
    }

    /// The dense paths: linearizes into the pass's own store, then lets `fill` make the dense
    /// sums from it when that succeeded.
    fn dense_linearization(
        &mut self,
        x: &[f64],
        squared_norms: &mut [f64],
        fill: impl FnOnce(&Layout, &Linearization),
    ) -> Result<f64, EvalError> {
        let mut lin = self
            .dense
            .take()
            .unwrap_or_else(|| Linearization::new(&self.layout, self.threads));
        let result = self.linearize_into(x, &mut lin, squared_norms);
        if result.is_ok() {
            fill(&self.layout, &lin);
        }
        self.dense = Some(lin);
        result
    }

    fn update_plus_jacobians(&mut self, x: &[f64]) {
        let l = &self.layout;
        for (i, p) in self.problem.parameters.iter().enumerate() {
            if !p.euclidean {
                let out = &mut self.plus[l.plus[i].clone()];
                self.identity[i] = !p.manifold.plus_jacobian(&x[l.ambient[i].clone()], out);
            }
        }
    }

    /// Residuals (weighted, loss-corrected) and Jacobians of every block into `out`, raw
    /// squared norms `‖W r_i‖²` into `squared_norms`; returns the cost.
    pub(crate) fn linearize_into(
        &mut self,
        x: &[f64],
        out: &mut Linearization,
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.update_plus_jacobians(x);
        let ranges = self.ranges();
        let (problem, layout, plus, identity, exact) = (
            self.problem,
            &*self.layout,
            &self.plus[..],
            &self.identity[..],
            self.exact_hessian,
        );
        let work = |range: Range<usize>, r: &mut [f64], j: &mut [f64], norms: &mut [f64]| {
            let (r0, j0) = (
                layout.row_offsets[range.start],
                layout.jacobian_offsets[range.start],
            );
            let mut sums = Vec::with_capacity(range.len().div_ceil(COST_CHUNK));
            let mut chunk = 0.0;
            for (k, b) in range.clone().enumerate() {
                let rows = layout.rows(b).start - r0..layout.rows(b).end - r0;
                let jac = layout.jacobian(b).start - j0..layout.jacobian(b).end - j0;
                let (res, jb) = (&mut r[rows], &mut j[jac]);
                norms[k] = linearize_block(problem, layout, plus, identity, x, b, res, jb)?;
                let loss = &problem.residuals[b].loss;
                chunk += if exact && *loss != Loss::Trivial {
                    loss.correct_hessian(res, jb, layout.columns(b))
                } else {
                    correct(loss, norms[k], res, jb, layout.columns(b))
                };
                if (k + 1) % COST_CHUNK == 0 || b + 1 == range.end {
                    sums.push(chunk);
                    chunk = 0.0;
                }
            }
            Ok::<_, EvalError>(sums)
        };
        let parts = split_run(
            ranges,
            self.threads,
            layout,
            &mut out.residuals,
            &mut out.jacobian,
            squared_norms,
            work,
        );
        let mut cost = 0.0;
        for p in parts {
            for c in p? {
                cost += c;
            }
        }
        if cost.is_finite() {
            Ok(cost)
        } else {
            Err(EvalError::NonFinite { block: 0 })
        }
    }
}

/// Runs `work` on each range with its parts of the residual, Jacobian and norm stores.
fn split_run<T: Send>(
    ranges: Vec<Range<usize>>,
    threads: usize,
    layout: &Layout,
    residuals: &mut [f64],
    jacobian: &mut [f64],
    norms: &mut [f64],
    work: impl Fn(Range<usize>, &mut [f64], &mut [f64], &mut [f64]) -> T + Sync,
) -> Vec<T> {
    let mut parts = Vec::with_capacity(ranges.len());
    let (mut r, mut j, mut n) = (residuals, jacobian, norms);
    let (mut r_at, mut j_at) = (0, 0);
    for range in ranges {
        let (r_end, j_end) = (
            layout.row_offsets[range.end],
            layout.jacobian_offsets[range.end],
        );
        let (rp, rt) = std::mem::take(&mut r).split_at_mut(r_end - r_at);
        let (jp, jt) = std::mem::take(&mut j).split_at_mut(j_end - j_at);
        let (np, nt) = std::mem::take(&mut n).split_at_mut(range.len());
        (r, j, n) = (rt, jt, nt);
        (r_at, j_at) = (r_end, j_end);
        parts.push((range, rp, jp, np));
    }
    crate::eval::parallel::on_parts(parts, threads, |(range, rp, jp, np)| {
        work(range, rp, jp, np)
    })
}

/// The loss's correction of one block (residual and Jacobian in place); returns `½ρ(s)`.
#[inline]
fn correct(loss: &Loss, s: f64, r: &mut [f64], j: &mut [f64], columns: usize) -> f64 {
    if *loss == Loss::Trivial {
        0.5 * s
    } else {
        loss.correct(r, Some(j), columns)
    }
}

/// Calls `f` with the parameter slices of residual block `b` at `x`.
#[inline(always)]
fn with_params<R>(layout: &Layout, x: &[f64], b: usize, f: impl FnOnce(&[&[f64]]) -> R) -> R {
    let list = layout.blocks(b);
    const STACK: usize = 8;
    if list.len() <= STACK {
        let mut slices: [&[f64]; STACK] = [&[]; STACK];
        for (s, (p, _)) in slices.iter_mut().zip(list.clone()) {
            *s = &x[layout.ambient[p].clone()];
        }
        f(&slices[..list.len()])
    } else {
        let slices: Vec<&[f64]> = list.map(|(p, _)| &x[layout.ambient[p].clone()]).collect();
        f(&slices)
    }
}

/// Residuals and Jacobian of block `b`, weighted; returns `‖W r‖²`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn linearize_block(
    problem: &BlockProblem,
    layout: &Layout,
    plus: &[f64],
    identity: &[bool],
    x: &[f64],
    b: usize,
    r: &mut [f64],
    j: &mut [f64],
) -> Result<f64, EvalError> {
    let block = &problem.residuals[b];
    let pj = PlusJacobians {
        list: layout.block_pairs(b),
        layout,
        identity,
        plus,
    };
    let result = with_params(layout, x, b, |params| {
        block.cost.linearize(params, &pj, r, j)
    });
    result.map_err(|e| e.with_block(b))?;
    if let Some(w) = &block.weight {
        apply_weight(w, r, j, layout.columns(b));
    }
    let s: f64 = r.iter().map(|v| v * v).sum();
    if !(s.is_finite() && all_finite(j)) {
        return Err(EvalError::NonFinite { block: b });
    }
    Ok(s)
}

/// Whether every value is finite: `x · 0` is ±0 for a finite `x` and NaN for ±∞ or NaN, and
/// sums of ±0 stay ±0 (nothing can overflow). Summed in four independent lanes, which the
/// compiler keeps in vector registers: one chain of dependent adds would be the longest part
/// of a small block's bookkeeping, and a per-value integer test does not vectorize.
#[inline]
fn all_finite(v: &[f64]) -> bool {
    let mut lanes = [0.0f64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for (l, x) in lanes.iter_mut().zip(c) {
            *l += x * 0.0;
        }
    }
    for (l, x) in lanes.iter_mut().zip(chunks.remainder()) {
        *l += x * 0.0;
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) == 0.0
}

/// `v ← W v` for one column of `rows` values `stride` apart, `W` row-major `rows × rows`;
/// `tmp` holds `rows` values.
#[inline]
fn weigh_column(w: &[f64], v: &mut [f64], stride: usize, tmp: &mut [f64]) {
    let rows = tmp.len();
    for a in 0..rows {
        tmp[a] = (0..rows).map(|b| w[a * rows + b] * v[b * stride]).sum();
    }
    for a in 0..rows {
        v[a * stride] = tmp[a];
    }
}

/// `r ← W r`, `J ← W J` for a row-major `R × R` weight (`j` empty: the residuals only),
/// without allocating for blocks of up to 16 residuals.
fn apply_weight(w: &[f64], r: &mut [f64], j: &mut [f64], columns: usize) {
    let rows = r.len();
    let mut stack = [0.0; 16];
    let mut heap = Vec::new();
    let tmp: &mut [f64] = if rows <= 16 {
        &mut stack[..rows]
    } else {
        heap.resize(rows, 0.0);
        &mut heap
    };
    weigh_column(w, r, 1, tmp);
    if !j.is_empty() {
        for c in 0..columns {
            weigh_column(w, &mut j[c..], columns, tmp);
        }
    }
}

/// Weighted residuals of block `b` at `x` (no Jacobian).
fn evaluate_block(
    problem: &BlockProblem,
    layout: &Layout,
    x: &[f64],
    b: usize,
    r: &mut [f64],
) -> Result<f64, EvalError> {
    let block = &problem.residuals[b];
    with_params(layout, x, b, |params| block.cost.evaluate(params, r))
        .map_err(|e| e.with_block(b))?;
    if let Some(w) = &block.weight {
        apply_weight(w, r, &mut [], 0);
    }
    let s: f64 = r.iter().map(|v| v * v).sum();
    if !s.is_finite() {
        return Err(EvalError::NonFinite { block: b });
    }
    Ok(s)
}

impl Pass for BlockPass<'_> {
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        let l = &*self.layout;
        let params = &self.problem.parameters;
        // Retractions re-orthonormalize poses (an SVD each): worth threads for many blocks.
        let ranges = crate::eval::parallel::split(params.len(), self.threads, 256);
        let offsets = &l.ambient_offsets;
        crate::eval::parallel::on_items(&ranges, offsets, out, self.threads, |range, out| {
            let base = offsets[range.start];
            for i in range {
                let a = l.ambient[i].clone();
                let o = &mut out[a.start - base..a.end - base];
                match &l.tangent[i] {
                    Some(t) => params[i].manifold.retract(&x[a], &delta[t.clone()], o),
                    None => o.copy_from_slice(&x[a]),
                }
            }
        });
    }

    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        let l = &self.layout;
        for (i, p) in self.problem.parameters.iter().enumerate() {
            if let Some(t) = &l.tangent[i] {
                p.manifold
                    .tangent_scale(&x[l.ambient[i].clone()], &mut out[t.clone()]);
            }
        }
    }

    fn project_step(&self, x: &[f64], step: &mut [f64]) {
        let l = &self.layout;
        for &i in &self.bounded {
            let p = &self.problem.parameters[i];
            if let Some(t) = &l.tangent[i] {
                let a = l.ambient[i].start;
                for k in 0..t.len() {
                    let (v, lo, hi) = (x[a + k], p.lower[k], p.upper[k]);
                    let s = &mut step[t.start + k];
                    // Only a step that leaves the bounds changes: recomputing every step as
                    // (v + s) − v would round it, and the step would no longer be the solved
                    // one whose predicted decrease comes free of a pass over the Jacobian.
                    let y = v + *s;
                    if y < lo {
                        *s = lo - v;
                    } else if y > hi {
                        *s = hi - v;
                    }
                }
            }
        }
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EvalError> {
        let ranges = self.ranges();
        let (problem, layout) = (self.problem, &*self.layout);
        let max_rows = problem
            .residuals
            .iter()
            .map(|r| r.cost.num_residuals())
            .max()
            .unwrap_or(0);
        let work = |range: Range<usize>| {
            let mut r = vec![0.0; max_rows];
            let mut sums = Vec::with_capacity(range.len().div_ceil(COST_CHUNK));
            let mut chunk = 0.0;
            for (k, b) in range.clone().enumerate() {
                let res = &mut r[..layout.rows(b).len()];
                let s = evaluate_block(problem, layout, x, b, res)?;
                chunk += problem.residuals[b].loss.evaluate(s)[0] * 0.5;
                if (k + 1) % COST_CHUNK == 0 || b + 1 == range.end {
                    sums.push(chunk);
                    chunk = 0.0;
                }
            }
            Ok::<_, EvalError>(sums)
        };
        let parts = crate::eval::parallel::on_parts(ranges, self.threads, work);
        let mut cost = 0.0;
        for p in parts {
            for c in p? {
                cost += c;
            }
        }
        Ok(cost)
    }

    fn normal_equations(
        &mut self,
        x: &[f64],
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.dense_linearization(x, squared_norms, |l, lin| {
            let n = l.n;
            h.fill(0.0);
            g.fill(0.0);
            for b in 0..l.num_residual_blocks() {
                let (rows, cols) = (l.rows(b).len(), l.columns(b));
                let r = &lin.residuals[l.rows(b)];
                let j = &lin.jacobian[l.jacobian(b)];
                for (p, cp) in l.blocks(b) {
                    let Some(tp) = &l.tangent[p] else { continue };
                    for a in 0..tp.len() {
                        let ga: f64 = (0..rows).map(|k| j[k * cols + cp + a] * r[k]).sum();
                        g[tp.start + a] += ga;
                        for (q, cq) in l.blocks(b) {
                            let Some(tq) = &l.tangent[q] else { continue };
                            for c in 0..tq.len() {
                                let v: f64 = (0..rows)
                                    .map(|k| j[k * cols + cp + a] * j[k * cols + cq + c])
                                    .sum();
                                h[(tp.start + a) * n + tq.start + c] += v;
                            }
                        }
                    }
                }
            }
        })
    }

    fn stacked(
        &mut self,
        x: &[f64],
        jr: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.dense_linearization(x, squared_norms, |l, lin| {
            let (m, n) = (l.m, l.n);
            jr.fill(0.0);
            for b in 0..l.num_residual_blocks() {
                let cols = l.columns(b);
                let j = &lin.jacobian[l.jacobian(b)];
                for (k, row) in l.rows(b).enumerate() {
                    for (p, cp) in l.blocks(b) {
                        let Some(tp) = &l.tangent[p] else { continue };
                        for a in 0..tp.len() {
                            jr[(tp.start + a) * m + row] = j[k * cols + cp + a];
                        }
                    }
                    jr[n * m + row] = lin.residuals[row];
                }
            }
        })
    }

    fn residuals(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        let l = &*self.layout;
        for b in 0..l.num_residual_blocks() {
            evaluate_block(self.problem, l, x, b, &mut out[l.rows(b)])?;
        }
        Ok(())
    }

    fn linearize_blocks(
        &mut self,
        x: &[f64],
        out: &mut Linearization,
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.linearize_into(x, out, squared_norms)
    }
}

/// Residual blocks one at a time at a problem's current values, for checks and tools: one
/// layout and one set of plus-Jacobians for every block asked for.
pub(crate) struct BlockEvaluator<'p> {
    pass: BlockPass<'p>,
    x: Vec<f64>,
}

impl<'p> BlockEvaluator<'p> {
    pub(crate) fn new(problem: &'p BlockProblem) -> Self {
        let layout = Arc::new(Layout::new(problem));
        let mut pass = BlockPass::new(problem, layout.clone(), 1);
        let mut x = Vec::with_capacity(layout.ambient_size());
        for p in &problem.parameters {
            x.extend_from_slice(&p.values);
        }
        pass.update_plus_jacobians(&x);
        Self { pass, x }
    }

    pub(crate) fn layout(&self) -> &Layout {
        &self.pass.layout
    }

    /// Residuals and Jacobian of residual block `b`, weighted, no loss; returns `‖W r‖²`.
    pub(crate) fn linearize(
        &self,
        b: usize,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<f64, EvalError> {
        let p = &self.pass;
        linearize_block(p.problem, &p.layout, &p.plus, &p.identity, &self.x, b, r, j)
    }
}

/// Residual blocks of a [`BlockProblem`] evaluated one at a time at its current values, for
/// tools and custom loops (Jacobian benchmarks): set up once (the layout, the manifolds'
/// plus-Jacobians), then each [`linearize`](Self::linearize) is what a solver's pass pays per
/// block. From [`BlockProblem::evaluator`].
///
/// ```
/// use nlls_solvers::{AutoDiff, BlockProblem, Euclidean, EvalError, Residual, Scalar};
/// struct Offset(f64);
/// impl Residual for Offset {
///     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0][0] * b[0][0] - self.0;
///         Ok(())
///     }
/// }
/// let mut p = BlockProblem::new();
/// let x = p.add_parameter_block(&[3.0], Euclidean::new(1)).unwrap();
/// p.add_residual_block(AutoDiff::<_, 1, 1>::new(Offset(1.0)), &[x]).unwrap();
/// let eval = p.evaluator();
/// let (mut r, mut j) = ([0.0], [0.0]);
/// eval.linearize(0, &mut r, &mut j).unwrap();
/// assert_eq!((r[0], j[0]), (8.0, 6.0));
/// ```
pub struct ResidualBlockEvaluator<'p>(BlockEvaluator<'p>);

impl ResidualBlockEvaluator<'_> {
    /// Number of residual blocks.
    pub fn num_residual_blocks(&self) -> usize {
        self.0.layout().num_residual_blocks()
    }

    /// Residuals of residual block `index` (its position in the order of addition).
    pub fn num_residuals(&self, index: usize) -> usize {
        self.0.layout().rows(index).len()
    }

    /// Jacobian columns of residual block `index`: its parameter blocks' tangent sizes summed.
    pub fn num_columns(&self, index: usize) -> usize {
        self.0.layout().columns(index)
    }

    /// Residuals and Jacobian (row-major, `num_residuals × num_columns`) of residual block
    /// `index`, weighted, no loss; returns the squared norm of the weighted residual.
    ///
    /// # Panics
    /// If `index` is out of range or the buffers are shorter than the block's sizes.
    pub fn linearize(
        &self,
        index: usize,
        residuals: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.0.linearize(index, residuals, jacobian)
    }
}

impl BlockProblem {
    /// An evaluator of the residual blocks at the current values.
    pub fn evaluator(&self) -> ResidualBlockEvaluator<'_> {
        ResidualBlockEvaluator(BlockEvaluator::new(self))
    }

    /// One residual block at the current values, weighted (no loss): its residuals and its
    /// Jacobian with respect to the tangent updates of its parameter blocks (`rows × Σ tangent
    /// sizes`, row-major, constant blocks included), from the block's own cost. For checking a
    /// hand-derived Jacobian against [`AutoDiff`](crate::AutoDiff) on the same residual; to
    /// check every block, [`check_block_jacobians`](crate::check_block_jacobians).
    pub fn linearize_residual_block(
        &self,
        block: crate::ResidualBlockId,
    ) -> Result<(Vec<f64>, Vec<f64>), crate::Error> {
        let b = self.residual_index(block)?;
        let eval = BlockEvaluator::new(self);
        let layout = eval.layout();
        let mut r = vec![0.0; layout.rows(b).len()];
        let mut j = vec![0.0; layout.jacobian(b).len()];
        eval.linearize(b, &mut r, &mut j)
            .map_err(crate::Error::InitialEvaluation)?;
        Ok((r, j))
    }
}

#[cfg(test)]
mod tests {
    use super::all_finite;

    #[test]
    fn all_finite_refuses_infinities_and_nans_anywhere_and_accepts_extreme_finite_values() {
        let finite = [
            0.0,
            -0.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            5e-324,
            1.0,
        ];
        assert!(all_finite(&finite));
        assert!(all_finite(&[]));
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN] {
            for at in 0..finite.len() {
                let mut v = finite;
                v[at] = bad;
                assert!(!all_finite(&v), "{bad} at {at}");
            }
        }
    }
}
