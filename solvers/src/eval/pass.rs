//! Passes over the residual blocks: cost, normal equations, stacked Jacobian.
//!
//! The solvers talk to a pass through the object-safe [`Pass`] trait, one virtual call per
//! pass; the pass evaluates the blocks through one virtual call per chunk of blocks, so that
//! only the evaluation of a chunk is compiled per problem and Jacobian source (the loops that
//! accumulate it are compiled once).

use crate::eval::jacobian::{BlockJacobian, WithBlockJacobian, with_block_jacobian};
use crate::eval::kernels::{self, mirror_upper};
use crate::{EvalError, JacobianSource, Loss, Manifold, Problem};

/// One problem with one Jacobian source and loss, as the solvers see it.
pub(crate) trait Pass {
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]);
    /// Shortens `step` so that `x ⊞ step` stays within the problem's bounds (none by default).
    fn project_step(&self, x: &[f64], step: &mut [f64]) {
        let _ = (x, step);
    }
    /// Residuals and block Jacobians of a block problem (weighted, loss-corrected) into `out`,
    /// raw `‖r_i‖²` into `squared_norms`; returns the cost. Only block problems have it.
    fn linearize_blocks(
        &mut self,
        x: &[f64],
        out: &mut Linearization,
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        let _ = (x, out, squared_norms);
        Err(EvalError::NotProvided)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]);
    /// ½Σρ(‖r_i‖²).
    fn cost(&mut self, x: &[f64]) -> Result<f64, EvalError>;
    /// Full symmetric `JᵀJ` (row-major n×n) and `Jᵀr` of the corrected blocks, and the raw
    /// `‖r_i‖²` of every block into `squared_norms`; returns the cost.
    fn normal_equations(
        &mut self,
        x: &[f64],
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError>;
    /// Column-major `m × (n+1)` matrix `[J | r]` of the corrected blocks, and the raw `‖r_i‖²`
    /// of every block into `squared_norms`; returns the cost.
    fn stacked(
        &mut self,
        x: &[f64],
        jr: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError>;
    /// The raw residual vector (no loss), for geodesic acceleration.
    fn residuals(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError>;
    /// The robust loss's sandwich pieces at `x` from the raw blocks (`r_i`, `J_i`,
    /// `s_i = ‖r_i‖²`, `g_i = J_iᵀ r_i`): the Hessian of `½Σρ` without the residuals' second
    /// derivatives, `A = Σ ρ'_i J_iᵀJ_i + 2ρ''_i g_i g_iᵀ` (n × n, row-major, into `a`), and the
    /// scores' outer products `B = Σ ρ'_i² g_i g_iᵀ` (into `b`). Returns the residuals of the
    /// blocks with a nonzero weight `ρ'_i`. Only dense problems have it.
    fn robust_moments(
        &mut self,
        x: &[f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<usize, EvalError> {
        let _ = (x, a, b);
        Err(EvalError::NotProvided)
    }
    /// Each block's studentized norm `√(r_iᵀ(I − H_ii)⁻¹r_i)` at `x` into `out`, with the hat
    /// matrix's diagonal block `H_ii = w_i J_i H⁻¹ J_iᵀ` (`h_inverse` = H⁻¹ of the fit's
    /// normal matrix, n × n row-major; `w_i = ρ'_i` the loss's weight, 1 without a loss): a
    /// fitted row's residual is smaller than its noise by `I − H_ii`, and this undoes it. A
    /// block that the fit reproduces exactly (`H_ii` within rounding of I) keeps its raw norm:
    /// its residual carries no information. Only dense problems have it.
    fn studentized_norms(
        &mut self,
        x: &[f64],
        h_inverse: &[f64],
        out: &mut [f64],
    ) -> Result<(), EvalError> {
        let _ = (x, h_inverse, out);
        Err(EvalError::NotProvided)
    }
}

/// What the passes ask of a problem beyond its Jacobian, one virtual call per range of
/// blocks (every [`Problem`] has it).
trait Blocks: Sync {
    fn num_blocks(&self) -> usize;
    fn block_size(&self) -> usize;
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]);
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]);
    /// The raw residuals of the blocks `range`, `block_size` each and in order, into `out`.
    fn residuals(
        &self,
        x: &[f64],
        range: std::ops::Range<usize>,
        out: &mut [f64],
    ) -> Result<(), EvalError>;
    /// [`Problem::normal_equations`].
    fn fused_normal_equations(
        &self,
        x: &[f64],
        range: std::ops::Range<usize>,
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Option<Result<f64, EvalError>>;
}

impl<P: Problem> Blocks for P {
    fn num_blocks(&self) -> usize {
        Problem::num_blocks(self)
    }
    fn block_size(&self) -> usize {
        Problem::block_size(self)
    }
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.manifold().retract(x, delta, out)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        self.manifold().tangent_scale(x, out)
    }
    fn residuals(
        &self,
        x: &[f64],
        range: std::ops::Range<usize>,
        out: &mut [f64],
    ) -> Result<(), EvalError> {
        let b = Problem::block_size(self);
        for (k, i) in range.enumerate() {
            self.residual(x, i, &mut out[k * b..(k + 1) * b])?;
        }
        Ok(())
    }
    fn fused_normal_equations(
        &self,
        x: &[f64],
        range: std::ops::Range<usize>,
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Option<Result<f64, EvalError>> {
        self.normal_equations(x, range, h, g, squared_norms)
    }
}

/// A [`BlockJacobian`] over a range of blocks, one virtual call per range.
trait RangeJacobian: Send {
    fn prepare(&mut self, x: &[f64]);
    fn is_analytic(&self) -> bool;
    /// Residuals (`b` each) and Jacobians (`b × n` row-major each) of the blocks `range`, in
    /// order, into `r` and `j`.
    fn linearize(
        &mut self,
        x: &[f64],
        range: std::ops::Range<usize>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError>;
}

impl<E: BlockJacobian + Send> RangeJacobian for E {
    fn prepare(&mut self, x: &[f64]) {
        BlockJacobian::prepare(self, x)
    }
    fn is_analytic(&self) -> bool {
        BlockJacobian::is_analytic(self)
    }
    fn linearize(
        &mut self,
        x: &[f64],
        range: std::ops::Range<usize>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let count = range.len().max(1);
        let (b, bn) = (r.len() / count, j.len() / count);
        for (k, i) in range.enumerate() {
            BlockJacobian::linearize(
                self,
                x,
                i,
                &mut r[k * b..(k + 1) * b],
                &mut j[k * bn..(k + 1) * bn],
            )?;
        }
        Ok(())
    }
}

/// The passes over a [`Problem`]'s blocks (a [`BlockProblem`](crate::BlockProblem)'s are
/// `block_evaluator::BlockPass`). Only the evaluation of a range of blocks
/// ([`Blocks`], [`RangeJacobian`]) is compiled per problem and Jacobian source; the loops
/// below are compiled once, so a model costs one residual and its duals to build, not a copy
/// of every pass per source.
pub(crate) struct ProblemPass<'p> {
    problem: &'p dyn Blocks,
    loss: Loss,
    /// One evaluator with its buffers per thread of a pass; the first is the calling thread's.
    workers: Vec<Worker<'p>>,
}

/// Entries of a worker's Jacobian buffer: a range of blocks is evaluated this many Jacobian
/// entries at a time (at most [`MAX_CHUNK`] blocks), so that the buffer stays in L1.
const CHUNK_ENTRIES: usize = 2048;
/// The most blocks evaluated by one virtual call.
const MAX_CHUNK: usize = 64;

/// A thread's evaluator, its buffers for a chunk of blocks and partial sums of `JᵀJ` and
/// `Jᵀr`, allocated once per solve.
struct Worker<'p> {
    eval: Box<dyn RangeJacobian + 'p>,
    /// Blocks per chunk.
    chunk: usize,
    /// Residuals of a chunk, `b` per block.
    r: Vec<f64>,
    /// Jacobians of a chunk, `b × n` per block.
    j: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
}

impl Worker<'_> {
    /// Linearizes `range` chunk by chunk, handing each block (its index, residual, Jacobian)
    /// with the worker's sums `h`, `g` to `f`.
    fn for_blocks(
        &mut self,
        x: &[f64],
        range: std::ops::Range<usize>,
        mut f: impl FnMut(usize, &mut [f64], &mut [f64], &mut [f64], &mut [f64]),
    ) -> Result<(), EvalError> {
        let Worker {
            eval,
            chunk,
            r,
            j,
            h,
            g,
        } = self;
        let (b, bn) = (r.len() / *chunk, j.len() / *chunk);
        for part in chunks(range, *chunk) {
            let (first, count) = (part.start, part.len());
            eval.linearize(x, part, &mut r[..count * b], &mut j[..count * bn])?;
            for k in 0..count {
                f(
                    first + k,
                    &mut r[k * b..(k + 1) * b],
                    &mut j[k * bn..(k + 1) * bn],
                    h,
                    g,
                );
            }
        }
        Ok(())
    }
}

/// `range` cut into consecutive ranges of at most `size` blocks.
fn chunks(
    range: std::ops::Range<usize>,
    size: usize,
) -> impl Iterator<Item = std::ops::Range<usize>> {
    let end = range.end;
    range
        .step_by(size)
        .map(move |first| first..(first + size).min(end))
}

/// Builds the pass for `problem` with a resolved `source`.
pub(crate) fn make_pass<'p, P: Problem>(
    problem: &'p P,
    source: JacobianSource,
    loss: Loss,
    threads: usize,
) -> Box<dyn Pass + 'p> {
    struct Make<'p, P> {
        problem: &'p P,
        threads: usize,
    }
    impl<'p, P: Problem> WithBlockJacobian<'p> for Make<'p, P> {
        type Output = Vec<Box<dyn RangeJacobian + 'p>>;
        fn call<E: BlockJacobian + Clone + Send + 'p>(self, eval: E) -> Self::Output {
            // Ranges of at least this many blocks: below it, spawning costs more than it saves.
            const MIN_BLOCKS_PER_THREAD: usize = 8192;
            let threads = self
                .threads
                .min(Problem::num_blocks(self.problem) / MIN_BLOCKS_PER_THREAD)
                .max(1);
            (0..threads)
                .map(|_| Box::new(eval.clone()) as Box<dyn RangeJacobian + 'p>)
                .collect()
        }
    }
    let evaluators = with_block_jacobian(problem, source, Make { problem, threads });
    let b = Problem::block_size(problem);
    let n = problem.manifold().tangent_size();
    let chunk = (CHUNK_ENTRIES / (b * n).max(1)).clamp(1, MAX_CHUNK);
    Box::new(ProblemPass {
        problem,
        loss,
        workers: evaluators
            .into_iter()
            .map(|eval| Worker {
                eval,
                chunk,
                r: vec![0.0; chunk * b],
                j: vec![0.0; chunk * b * n],
                h: vec![0.0; n * n],
                g: vec![0.0; n],
            })
            .collect(),
    })
}

/// Runs `work` on each worker's contiguous range of the `blocks` blocks, with that range's
/// part of `squared_norms` (empty if `squared_norms` is), one worker per thread
/// ([`on_parts`](crate::eval::parallel::on_parts)); hands the results to `combine` in range
/// order.
fn on_ranges<'p, T: Send>(
    workers: &mut [Worker<'p>],
    blocks: usize,
    squared_norms: &mut [f64],
    work: impl Fn(&mut Worker<'p>, std::ops::Range<usize>, &mut [f64]) -> T + Sync,
    mut combine: impl FnMut(T),
) {
    let count = workers.len();
    if count == 1 {
        // One thread: no parts to build (this runs in every pass of a small problem).
        combine(work(&mut workers[0], 0..blocks, squared_norms));
        return;
    }
    let per = blocks.div_ceil(count);
    let with_norms = !squared_norms.is_empty();
    let mut rest = squared_norms;
    let parts: Vec<_> = workers
        .iter_mut()
        .enumerate()
        .map(|(k, w)| {
            let range = (k * per).min(blocks)..((k + 1) * per).min(blocks);
            let take = if with_norms { range.len() } else { 0 };
            let (norms, tail) = std::mem::take(&mut rest).split_at_mut(take);
            rest = tail;
            (w, range, norms)
        })
        .collect();
    crate::eval::parallel::on_parts(parts, count, |(w, range, norms)| work(w, range, norms))
        .into_iter()
        .for_each(combine);
}

/// Adds a part's cost to the running total; the first error in range order wins.
fn add_cost(total: &mut Result<f64, EvalError>, part: Result<f64, EvalError>) {
    if let Ok(t) = total {
        match part {
            Ok(c) => *t += c,
            Err(e) => *total = Err(e),
        }
    }
}

impl ProblemPass<'_> {
    /// The first block whose residual, or else whose Jacobian, is not finite at `x` (for the
    /// error message).
    fn first_bad_block(&mut self, x: &[f64]) -> EvalError {
        let blocks = self.problem.num_blocks();
        let Worker { eval, r, j, g, .. } = &mut self.workers[0];
        let b = self.problem.block_size();
        let (r, j) = (&mut r[..b], &mut j[..b * g.len()]);
        for i in 0..blocks {
            if let Err(e) = self.problem.residuals(x, i..i + 1, r) {
                return e;
            }
            if r.iter().any(|v| !v.is_finite()) {
                return EvalError::NonFinite { block: i };
            }
        }
        eval.prepare(x);
        for i in 0..blocks {
            if let Err(e) = eval.linearize(x, i..i + 1, r, j) {
                return e;
            }
            if r.iter().chain(j.iter()).any(|v| !v.is_finite()) {
                return EvalError::NonFinite { block: i };
            }
        }
        EvalError::NonFinite { block: 0 }
    }
}

impl Pass for ProblemPass<'_> {
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.problem.retract(x, delta, out)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        self.problem.tangent_scale(x, out)
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EvalError> {
        let (problem, loss, blocks) = (self.problem, self.loss, self.problem.num_blocks());
        let b = problem.block_size();
        let mut cost = Ok(0.0);
        on_ranges(
            &mut self.workers,
            blocks,
            &mut [],
            |w, range, _| {
                let mut c = 0.0;
                for part in chunks(range, w.chunk) {
                    let count = part.len();
                    problem.residuals(x, part, &mut w.r[..count * b])?;
                    for k in 0..count {
                        c += loss.correct(&mut w.r[k * b..(k + 1) * b], None, 0);
                    }
                }
                Ok(c)
            },
            |part| add_cost(&mut cost, part),
        );
        let cost = cost?;
        // NaN and ∞ propagate into the sum: one test per pass, not per block.
        if cost.is_finite() {
            Ok(cost)
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn normal_equations(
        &mut self,
        x: &[f64],
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        let (problem, loss, blocks) = (self.problem, self.loss, self.problem.num_blocks());
        let mut cost = Ok(0.0);
        // The problem's fused path, where it has one (it returns `None` otherwise).
        let mut fused = self.workers[0].eval.is_analytic() && loss == Loss::Trivial;
        if fused {
            on_ranges(
                &mut self.workers,
                blocks,
                squared_norms,
                |w, range, norms| {
                    w.h.fill(0.0);
                    w.g.fill(0.0);
                    problem.fused_normal_equations(x, range, &mut w.h, &mut w.g, norms)
                },
                |part| match part {
                    Some(c) => add_cost(&mut cost, c),
                    None => fused = false,
                },
            );
        }
        if !fused {
            cost = Ok(0.0);
            on_ranges(
                &mut self.workers,
                blocks,
                squared_norms,
                |w, range, norms| {
                    w.h.fill(0.0);
                    w.g.fill(0.0);
                    w.eval.prepare(x);
                    accumulate_blocks(loss, x, w, range, norms)
                },
                |part| add_cost(&mut cost, part),
            );
        }
        let cost = cost?;
        // The parts' sums, in range order.
        h.fill(0.0);
        g.fill(0.0);
        for w in &self.workers {
            h.iter_mut().zip(&w.h).for_each(|(a, b)| *a += b);
            g.iter_mut().zip(&w.g).for_each(|(a, b)| *a += b);
        }
        if !fused {
            // Only the upper triangle was summed: mirror it.
            mirror_upper(h, g.len());
        }
        let finite = cost.is_finite() && g.iter().chain(h.iter()).all(|v| v.is_finite());
        if finite {
            Ok(cost)
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn stacked(
        &mut self,
        x: &[f64],
        jr: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        let (loss, blocks) = (self.loss, self.problem.num_blocks());
        let b = self.problem.block_size();
        let w = &mut self.workers[0];
        let n = w.g.len();
        let m = blocks * b;
        w.eval.prepare(x);
        let mut cost = 0.0;
        w.for_blocks(x, 0..blocks, |i, r, j, _, _| {
            squared_norms[i] = r.iter().map(|v| v * v).sum();
            cost += loss.correct(r, Some(j), n);
            for (q, rq) in r.iter().enumerate() {
                let row = i * b + q;
                for c in 0..n {
                    jr[c * m + row] = j[q * n + c];
                }
                jr[n * m + row] = *rq;
            }
        })?;
        let finite = cost.is_finite() && jr.iter().all(|v| v.is_finite());
        if finite {
            Ok(cost)
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn robust_moments(
        &mut self,
        x: &[f64],
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<usize, EvalError> {
        let (loss, blocks) = (self.loss, self.problem.num_blocks());
        let bs = self.problem.block_size();
        let w = &mut self.workers[0];
        let n = w.g.len();
        let mut g = vec![0.0; n];
        let mut used = 0;
        a.fill(0.0);
        b.fill(0.0);
        w.eval.prepare(x);
        w.for_blocks(x, 0..blocks, |_, r, j, _, _| {
            let s: f64 = r.iter().map(|v| v * v).sum();
            let [_, d1, d2] = loss.evaluate(s);
            if d1 > 0.0 {
                used += bs;
            }
            for (c, gc) in g.iter_mut().enumerate() {
                *gc = (0..bs).map(|k| j[k * n + c] * r[k]).sum();
            }
            for p in 0..n {
                for q in p..n {
                    let jtj: f64 = (0..bs).map(|k| j[k * n + p] * j[k * n + q]).sum();
                    a[p * n + q] += d1 * jtj + 2.0 * d2 * g[p] * g[q];
                    b[p * n + q] += d1 * d1 * g[p] * g[q];
                }
            }
        })?;
        mirror_upper(a, n);
        mirror_upper(b, n);
        if a.iter().chain(b.iter()).all(|v| v.is_finite()) {
            Ok(used)
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn studentized_norms(
        &mut self,
        x: &[f64],
        h_inverse: &[f64],
        out: &mut [f64],
    ) -> Result<(), EvalError> {
        let (loss, blocks) = (self.loss, self.problem.num_blocks());
        let b = self.problem.block_size();
        let mut result = Ok(());
        on_ranges(
            &mut self.workers,
            blocks,
            out,
            |w, range, out| {
                let n = w.g.len();
                let (mut p, mut m) = (vec![0.0; b * n], vec![0.0; b * b]);
                let start = range.start;
                w.eval.prepare(x);
                w.for_blocks(x, range, |i, r, j, _, _| {
                    let s: f64 = r.iter().map(|v| v * v).sum();
                    let weight = loss.evaluate(s)[1];
                    out[i - start] = studentized(r, j, h_inverse, weight, &mut p, &mut m).sqrt();
                })
            },
            |part| {
                if result.is_ok() {
                    result = part;
                }
            },
        );
        result?;
        if out.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn residuals(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        let blocks = self.problem.num_blocks();
        self.problem.residuals(x, 0..blocks, out)?;
        if out.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.first_bad_block(x))
        }
    }
}

/// Adds the upper triangle of `JᵀJ` and `Jᵀr` of the corrected blocks `range` (one per entry
/// of `squared_norms`, which receives their raw `‖r_i‖²`) into the worker's sums; returns their
/// cost.
fn accumulate_blocks(
    loss: Loss,
    x: &[f64],
    w: &mut Worker<'_>,
    range: std::ops::Range<usize>,
    squared_norms: &mut [f64],
) -> Result<f64, EvalError> {
    let n = w.g.len();
    let trivial = loss == Loss::Trivial;
    let start = range.start;
    let mut cost = 0.0;
    w.for_blocks(x, range, |i, r, j, h, g| {
        let norm = r.iter().map(|v| v * v).sum();
        squared_norms[i - start] = norm;
        cost += if trivial {
            0.5 * norm
        } else {
            loss.correct(r, Some(j), n)
        };
        kernels::add_block_normal_equations(j, r, n, h, g);
    })?;
    Ok(cost)
}

/// `r_iᵀ(I − w J_i H⁻¹ J_iᵀ)⁻¹ r_i` for one block (`r` of size b, `j` b × n row-major), with
/// `h_inverse` = H⁻¹ (symmetric, n × n row-major) and scratch `p` (b × n) and `m` (b × b);
/// `rᵀr` where `I − H_ii` is singular to rounding. The products are independent dot products
/// over contiguous rows (no substitution chain), which keeps the pass near the cost of a
/// Jacobian evaluation.
fn studentized(
    r: &[f64],
    j: &[f64],
    h_inverse: &[f64],
    w: f64,
    p: &mut [f64],
    m: &mut [f64],
) -> f64 {
    let b = r.len();
    let n = j.len() / b.max(1);
    let raw: f64 = r.iter().map(|v| v * v).sum();
    if w == 0.0 {
        return raw;
    }
    let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(x, y)| x * y).sum::<f64>();
    // Row k of p = H⁻¹ J_kᵀ (H⁻¹ symmetric: row c of H⁻¹ dotted with J_k).
    for k in 0..b {
        let jk = &j[k * n..(k + 1) * n];
        for (c, pc) in p[k * n..(k + 1) * n].iter_mut().enumerate() {
            *pc = dot(&h_inverse[c * n..(c + 1) * n], jk);
        }
    }
    // I − H_ii has eigenvalues in [0, 1]: a pivot at rounding level means the fit passes
    // through the row, whose residual then carries no information.
    const SINGULAR: f64 = 1e-10;
    if b == 1 {
        let e = 1.0 - w * dot(&p[..n], &j[..n]);
        return if e > SINGULAR { raw / e } else { raw };
    }
    // m = I − w J p (symmetric), then its Cholesky factor in place (lower).
    for k in 0..b {
        for q in 0..=k {
            let v = dot(&p[k * n..(k + 1) * n], &j[q * n..(q + 1) * n]);
            m[k * b + q] = f64::from(u8::from(k == q)) - w * v;
        }
    }
    for k in 0..b {
        for q in 0..=k {
            let mut v = m[k * b + q];
            for c in 0..q {
                v -= m[k * b + c] * m[q * b + c];
            }
            if k == q {
                if !(v > SINGULAR) {
                    return raw;
                }
                m[k * b + k] = v.sqrt();
            } else {
                m[k * b + q] = v / m[q * b + q];
            }
        }
    }
    // ‖L_m⁻¹ r‖² by forward substitution, y kept in p's first entries.
    let mut total = 0.0;
    for k in 0..b {
        let mut v = r[k];
        for c in 0..k {
            v -= m[k * b + c] * p[c];
        }
        let y = v / m[k * b + k];
        p[k] = y;
        total += y * y;
    }
    total
}

/// The residuals and block Jacobians at one point, after weights and losses.
pub(crate) struct Linearization {
    pub(crate) residuals: Vec<f64>,
    pub(crate) jacobian: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Euclidean, Scalar};

    /// Block `i` of `blocks`: `b` residuals `(k + 1)·(x₀ + x₁ tᵢ + x₂ tᵢ²) − yᵢₖ` with
    /// `tᵢ = i / blocks`, or none (`b = 0`); an error at block `bad`.
    struct Rows {
        b: usize,
        blocks: usize,
        bad: Option<usize>,
        space: Euclidean,
    }

    impl Problem for Rows {
        type Manifold = Euclidean;
        fn manifold(&self) -> &Euclidean {
            &self.space
        }
        fn num_blocks(&self) -> usize {
            self.blocks
        }
        fn block_size(&self) -> usize {
            self.b
        }
        fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
            if Some(i) == self.bad {
                return Err(EvalError::OutOfDomain {
                    block: i,
                    reason: "bad".into(),
                });
            }
            let t = i as f64 / self.blocks as f64;
            for (k, rk) in r.iter_mut().enumerate() {
                let y = (i * 7 % 5) as f64 - k as f64;
                *rk = (x[0] + x[1] * t + x[2] * (t * t)) * (k as f64 + 1.0) - y;
            }
            Ok(())
        }
    }

    fn rows(b: usize, blocks: usize) -> Rows {
        Rows {
            b,
            blocks,
            bad: None,
            space: Euclidean::new(3),
        }
    }

    /// `JᵀJ`, `Jᵀr`, the cost and the squared norms block by block, by hand.
    fn by_hand(p: &Rows, x: &[f64]) -> (Vec<f64>, Vec<f64>, f64, Vec<f64>) {
        let (mut h, mut g, mut cost, mut norms) = (vec![0.0; 9], vec![0.0; 3], 0.0, Vec::new());
        let mut r = vec![0.0; p.b];
        for i in 0..p.blocks {
            p.residual(x, i, &mut r).unwrap();
            let t = i as f64 / p.blocks as f64;
            let mut norm = 0.0;
            for (k, rk) in r.iter().enumerate() {
                let row = [1.0, t, t * t].map(|v| v * (k as f64 + 1.0));
                for a in 0..3 {
                    g[a] += row[a] * rk;
                    for c in 0..3 {
                        h[3 * a + c] += row[a] * row[c];
                    }
                }
                norm += rk * rk;
            }
            cost += 0.5 * norm;
            norms.push(norm);
        }
        (h, g, cost, norms)
    }

    #[test]
    fn a_pass_over_chunks_and_threads_equals_the_block_by_block_sums() {
        let x = [0.3, -1.2, 0.7];
        // 150 blocks: two whole chunks of 64 and a part; 20 000: two threads' ranges.
        for (blocks, threads) in [(150, 1), (20_000, 2)] {
            for b in [1, 2, 3, 5] {
                let p = rows(b, blocks);
                let (h0, g0, c0, n0) = by_hand(&p, &x);
                for source in [JacobianSource::AutoDiff, JacobianSource::Numeric] {
                    let mut pass = make_pass(&p, source, Loss::Trivial, threads);
                    let (mut h, mut g) = (vec![0.0; 9], vec![0.0; 3]);
                    let mut norms = vec![f64::NAN; blocks];
                    let cost = pass
                        .normal_equations(&x, &mut h, &mut g, &mut norms)
                        .unwrap();
                    let close = |a: f64, e: f64| (a - e).abs() <= 1e-7 * (1.0 + e.abs());
                    assert!(
                        close(cost, c0),
                        "{blocks} blocks of {b}: cost {cost} vs {c0}"
                    );
                    assert!(
                        h.iter().zip(&h0).all(|(a, e)| close(*a, *e)),
                        "{h:?} vs {h0:?}"
                    );
                    assert!(
                        g.iter().zip(&g0).all(|(a, e)| close(*a, *e)),
                        "{g:?} vs {g0:?}"
                    );
                    assert!(norms.iter().zip(&n0).all(|(a, e)| close(*a, *e)));
                    assert!(close(pass.cost(&x).unwrap(), c0));
                    if blocks <= 150 {
                        let m = blocks * b;
                        let mut jr = vec![f64::NAN; m * 4];
                        let mut norms = vec![f64::NAN; blocks];
                        let c = pass.stacked(&x, &mut jr, &mut norms).unwrap();
                        assert!(close(c, c0) && jr.iter().all(|v| v.is_finite()));
                        // Row k of block i: column 1 is (k + 1) t_i.
                        let (i, k) = (blocks - 1, b - 1);
                        let t = i as f64 / blocks as f64;
                        assert!(close(jr[m + i * b + k], (k as f64 + 1.0) * t));
                    }
                }
            }
        }
    }

    #[test]
    fn blocks_without_residuals_have_zero_norms_and_their_errors_are_not_skipped() {
        let x = [0.3, -1.2, 0.7];
        let p = rows(0, 100);
        let mut pass = make_pass(&p, JacobianSource::AutoDiff, Loss::Trivial, 1);
        let (mut h, mut g, mut norms) = (vec![f64::NAN; 9], vec![f64::NAN; 3], vec![f64::NAN; 100]);
        assert_eq!(
            pass.normal_equations(&x, &mut h, &mut g, &mut norms),
            Ok(0.0)
        );
        assert!(norms.iter().chain(&h).chain(&g).all(|v| *v == 0.0));
        let bad = Rows {
            bad: Some(70),
            ..rows(0, 100)
        };
        let mut pass = make_pass(&bad, JacobianSource::AutoDiff, Loss::Trivial, 1);
        assert!(matches!(
            pass.cost(&x),
            Err(EvalError::OutOfDomain { block: 70, .. })
        ));
        assert!(matches!(
            pass.normal_equations(&x, &mut h, &mut g, &mut norms),
            Err(EvalError::OutOfDomain { block: 70, .. })
        ));
    }
}
