//! Passes over the residual blocks: cost, normal equations, stacked Jacobian.
//!
//! The loop over blocks is monomorphized per problem and Jacobian source (the hot path); the
//! solvers talk to it through the object-safe [`Pass`] trait, one virtual call per pass.

use crate::jacobian::{BlockJacobian, WithBlockJacobian, with_block_jacobian};
use crate::{EvalError, JacobianSource, Loss, Manifold, Problem};

/// One problem with one Jacobian source and loss, as the solvers see it.
pub(crate) trait Pass {
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]);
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
}

pub(crate) struct BlockPass<'p, P, E> {
    problem: &'p P,
    eval: E,
    loss: Loss,
    threads: usize,
    r: Vec<f64>,
    j: Vec<f64>,
    /// Evaluators with their buffers for the other threads of a pass (`threads − 1`).
    helpers: Vec<Helper<E>>,
}

/// One more thread's evaluator and buffers.
struct Helper<E> {
    eval: E,
    r: Vec<f64>,
    j: Vec<f64>,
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
        loss: Loss,
        threads: usize,
    }
    impl<'p, P: Problem> WithBlockJacobian<'p> for Make<'p, P> {
        type Output = Box<dyn Pass + 'p>;
        fn call<E: BlockJacobian + Clone + Send + 'p>(self, eval: E) -> Self::Output {
            let b = self.problem.block_size();
            let n = self.problem.manifold().tangent_size();
            let threads = split_threads(self.threads, self.problem.num_blocks());
            let helpers = (1..threads)
                .map(|_| Helper {
                    eval: eval.clone(),
                    r: vec![0.0; b],
                    j: vec![0.0; b * n],
                })
                .collect();
            Box::new(BlockPass {
                problem: self.problem,
                eval,
                loss: self.loss,
                threads,
                r: vec![0.0; b],
                j: vec![0.0; b * n],
                helpers,
            })
        }
    }
    with_block_jacobian(
        problem,
        source,
        Make {
            problem,
            loss,
            threads,
        },
    )
}

/// Fewest blocks a thread of a pass takes: below this, spawning costs more than it saves.
const MIN_BLOCKS_PER_THREAD: usize = 8192;

/// How many threads a pass over `blocks` blocks uses when `threads` are allowed.
fn split_threads(threads: usize, blocks: usize) -> usize {
    threads.min(blocks / MIN_BLOCKS_PER_THREAD).max(1)
}

impl<P: Problem, E: BlockJacobian> BlockPass<'_, P, E> {
    /// The first block whose residual is not finite at `x` (for the error message).
    fn first_bad_block(&mut self, x: &[f64]) -> EvalError {
        for i in 0..self.problem.num_blocks() {
            if let Err(e) = self.problem.residual(x, i, &mut self.r) {
                return e;
            }
            if self.r.iter().any(|v| !v.is_finite()) {
                return EvalError::NonFinite { block: i };
            }
        }
        EvalError::NonFinite { block: 0 }
    }
}

impl<P: Problem, E: BlockJacobian + Send> Pass for BlockPass<'_, P, E> {
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.problem.manifold().retract(x, delta, out)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        self.problem.manifold().tangent_scale(x, out)
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EvalError> {
        let (problem, loss, blocks) = (self.problem, self.loss, self.problem.num_blocks());
        let cost = if self.helpers.is_empty() {
            cost_of_blocks(problem, loss, x, 0..blocks, &mut self.r)?
        } else {
            let per = blocks.div_ceil(self.threads);
            let r = &mut self.r;
            std::thread::scope(|s| {
                let others: Vec<_> = self
                    .helpers
                    .iter_mut()
                    .enumerate()
                    .map(|(k, w)| {
                        let range = ((k + 1) * per).min(blocks)..((k + 2) * per).min(blocks);
                        s.spawn(move || cost_of_blocks(problem, loss, x, range, &mut w.r))
                    })
                    .collect();
                let mut result = cost_of_blocks(problem, loss, x, 0..per, r);
                for other in others {
                    let part = other
                        .join()
                        .unwrap_or_else(|p| std::panic::resume_unwind(p));
                    result = result.and_then(|c| Ok(c + part?));
                }
                result
            })?
        };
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
        if self.eval.is_analytic() && self.loss == Loss::Trivial {
            h.fill(0.0);
            g.fill(0.0);
            if let Some(result) =
                fused_normal_equations(self.problem, x, self.threads, h, g, squared_norms)
            {
                let cost = result?;
                let finite = cost.is_finite() && g.iter().chain(h.iter()).all(|v| v.is_finite());
                return if finite {
                    Ok(cost)
                } else {
                    Err(self.first_bad_block(x))
                };
            }
        }
        let n = g.len();
        h.fill(0.0);
        g.fill(0.0);
        let (problem, loss, blocks) = (self.problem, self.loss, self.problem.num_blocks());
        let cost = if self.helpers.is_empty() {
            self.eval.prepare(x);
            let (r, j) = (&mut self.r, &mut self.j);
            accumulate_blocks(
                problem,
                &mut self.eval,
                loss,
                x,
                0,
                r,
                j,
                h,
                g,
                squared_norms,
            )?
        } else {
            // Contiguous ranges, one per thread, each into its own sums; added in range order.
            let per = blocks.div_ceil(self.threads);
            let (first, rest) = squared_norms.split_at_mut(per);
            let (hn, gn) = (h.len(), g.len());
            let (eval, r, j) = (&mut self.eval, &mut self.r, &mut self.j);
            std::thread::scope(|s| {
                let others: Vec<_> = self
                    .helpers
                    .iter_mut()
                    .zip(rest.chunks_mut(per))
                    .enumerate()
                    .map(|(k, (w, norms))| {
                        s.spawn(move || {
                            let (mut hk, mut gk) = (vec![0.0; hn], vec![0.0; gn]);
                            w.eval.prepare(x);
                            let (e, r, j) = (&mut w.eval, &mut w.r, &mut w.j);
                            let start = (k + 1) * per;
                            accumulate_blocks(
                                problem, e, loss, x, start, r, j, &mut hk, &mut gk, norms,
                            )
                            .map(|c| (c, hk, gk))
                        })
                    })
                    .collect();
                eval.prepare(x);
                let mut result = accumulate_blocks(problem, eval, loss, x, 0, r, j, h, g, first);
                for other in others {
                    let part = other
                        .join()
                        .unwrap_or_else(|p| std::panic::resume_unwind(p));
                    result = match (result, part) {
                        (Ok(cost), Ok((c, hk, gk))) => {
                            h.iter_mut().zip(&hk).for_each(|(a, b)| *a += b);
                            g.iter_mut().zip(&gk).for_each(|(a, b)| *a += b);
                            Ok(cost + c)
                        }
                        (Err(e), _) | (_, Err(e)) => Err(e),
                    };
                }
                result
            })?
        };
        // Only the upper triangle was summed: mirror it.
        for a in 0..n {
            for c in 0..a {
                h[a * n + c] = h[c * n + a];
            }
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
        let b = self.r.len();
        let n = self.j.len() / b.max(1);
        let m = self.problem.num_blocks() * b;
        self.eval.prepare(x);
        let mut cost = 0.0;
        for (i, norm) in squared_norms.iter_mut().enumerate() {
            self.eval.linearize(x, i, &mut self.r, &mut self.j)?;
            *norm = self.r.iter().map(|v| v * v).sum();
            cost += self.loss.correct(&mut self.r, Some(&mut self.j), n);
            for k in 0..b {
                let row = i * b + k;
                for c in 0..n {
                    jr[c * m + row] = self.j[k * n + c];
                }
                jr[n * m + row] = self.r[k];
            }
        }
        let finite = cost.is_finite() && jr.iter().all(|v| v.is_finite());
        if finite {
            Ok(cost)
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn residuals(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        let b = self.r.len();
        for i in 0..self.problem.num_blocks() {
            self.problem.residual(x, i, &mut out[i * b..(i + 1) * b])?;
        }
        if out.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.first_bad_block(x))
        }
    }
}

/// ½Σρ(‖r_i‖²) over the blocks in `range`.
fn cost_of_blocks<P: Problem>(
    problem: &P,
    loss: Loss,
    x: &[f64],
    range: std::ops::Range<usize>,
    r: &mut [f64],
) -> Result<f64, EvalError> {
    let mut cost = 0.0;
    for i in range {
        problem.residual(x, i, r)?;
        cost += loss.correct(r, None, 0);
    }
    Ok(cost)
}

/// Adds the upper triangle of `JᵀJ` and `Jᵀr` of the corrected blocks `first ..` (one per entry
/// of `squared_norms`, which receives their raw `‖r_i‖²`) into `h` and `g`; returns their cost.
#[allow(clippy::too_many_arguments)]
fn accumulate_blocks<P: Problem, E: BlockJacobian>(
    problem: &P,
    eval: &mut E,
    loss: Loss,
    x: &[f64],
    first: usize,
    r: &mut [f64],
    j: &mut [f64],
    h: &mut [f64],
    g: &mut [f64],
    squared_norms: &mut [f64],
) -> Result<f64, EvalError> {
    let (b, n) = (problem.block_size(), g.len());
    let trivial = loss == Loss::Trivial;
    let mut cost = 0.0;
    // One loop per (block size, tangent size) pair up to 3 × 12, so that the accumulation's
    // loops have constant bounds and unroll: it is a third of an autodiff pass otherwise.
    macro_rules! blocks {
        ($accumulate:expr) => {
            for (k, norm) in squared_norms.iter_mut().enumerate() {
                eval.linearize(x, first + k, r, j)?;
                *norm = r.iter().map(|v| v * v).sum();
                cost += if trivial {
                    0.5 * *norm
                } else {
                    loss.correct(r, Some(&mut *j), n)
                };
                $accumulate(&*r, &*j, &mut *h, &mut *g);
            }
        };
    }
    macro_rules! sizes {
        ($($nn:literal)+) => {
            match (b, n) {
                $(
                    (1, $nn) => blocks!(accumulate_fixed::<1, $nn>),
                    (2, $nn) => blocks!(accumulate_fixed::<2, $nn>),
                    (3, $nn) => blocks!(accumulate_fixed::<3, $nn>),
                )+
                (1, _) => blocks!(|r, j, h, g| accumulate::<1>(r, j, n, h, g)),
                (2, _) => blocks!(|r, j, h, g| accumulate::<2>(r, j, n, h, g)),
                (3, _) => blocks!(|r, j, h, g| accumulate::<3>(r, j, n, h, g)),
                _ => blocks!(|r, j, h, g| accumulate_any(r, j, b, n, h, g)),
            }
        };
    }
    sizes!(1 2 3 4 5 6 7 8 9 10 11 12);
    Ok(cost)
}

/// The problem's fused normal equations over all blocks on up to `threads` threads: each takes
/// a contiguous range of blocks into its own `h` and `g` (the calling thread the first), and
/// the partial sums are added in range order.
fn fused_normal_equations<P: Problem>(
    problem: &P,
    x: &[f64],
    threads: usize,
    h: &mut [f64],
    g: &mut [f64],
    squared_norms: &mut [f64],
) -> Option<Result<f64, EvalError>> {
    let blocks = problem.num_blocks();
    let threads = split_threads(threads, blocks);
    if threads == 1 {
        return problem.normal_equations(x, 0..blocks, h, g, squared_norms);
    }
    let per = blocks.div_ceil(threads);
    let (first, rest) = squared_norms.split_at_mut(per);
    let (hn, gn) = (h.len(), g.len());
    std::thread::scope(|s| {
        let others: Vec<_> = rest
            .chunks_mut(per)
            .enumerate()
            .map(|(k, norms)| {
                let start = (k + 1) * per;
                s.spawn(move || {
                    let (mut hk, mut gk) = (vec![0.0; hn], vec![0.0; gn]);
                    let range = start..start + norms.len();
                    problem
                        .normal_equations(x, range, &mut hk, &mut gk, norms)
                        .map(|r| r.map(|c| (c, hk, gk)))
                })
            })
            .collect();
        let mut result = problem.normal_equations(x, 0..per, h, g, first);
        for other in others {
            let part = other
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            result = match (result, part) {
                (Some(Ok(cost)), Some(Ok((c, hk, gk)))) => {
                    h.iter_mut().zip(&hk).for_each(|(a, b)| *a += b);
                    g.iter_mut().zip(&gk).for_each(|(a, b)| *a += b);
                    Some(Ok(cost + c))
                }
                (Some(Err(e)), _) | (_, Some(Err(e))) => Some(Err(e)),
                _ => None,
            };
        }
        result
    })
}

/// Adds one block's `JᵀJ` (upper triangle) and `Jᵀr`, the block's `B` rows fused so that each
/// entry of `JᵀJ` is loaded and stored once per block.
#[inline(always)]
fn accumulate<const B: usize>(r: &[f64], j: &[f64], n: usize, h: &mut [f64], g: &mut [f64]) {
    for a in 0..n {
        let ja: [f64; B] = std::array::from_fn(|k| j[k * n + a]);
        g[a] += (0..B).map(|k| ja[k] * r[k]).sum::<f64>();
        let row = &mut h[a * n..(a + 1) * n];
        for c in a..n {
            let mut s = 0.0;
            for k in 0..B {
                s += ja[k] * j[k * n + c];
            }
            row[c] += s;
        }
    }
}

/// [`accumulate`] with the tangent size `N` known at compile time.
#[inline(always)]
fn accumulate_fixed<const B: usize, const N: usize>(
    r: &[f64],
    j: &[f64],
    h: &mut [f64],
    g: &mut [f64],
) {
    let (r, j, h, g) = (&r[..B], &j[..B * N], &mut h[..N * N], &mut g[..N]);
    for a in 0..N {
        let ja: [f64; B] = std::array::from_fn(|k| j[k * N + a]);
        g[a] += (0..B).map(|k| ja[k] * r[k]).sum::<f64>();
        for c in a..N {
            let mut s = 0.0;
            for k in 0..B {
                s += ja[k] * j[k * N + c];
            }
            h[a * N + c] += s;
        }
    }
}

/// [`accumulate`] for any block size.
fn accumulate_any(r: &[f64], j: &[f64], b: usize, n: usize, h: &mut [f64], g: &mut [f64]) {
    for a in 0..n {
        for k in 0..b {
            g[a] += j[k * n + a] * r[k];
        }
        for c in a..n {
            let s: f64 = (0..b).map(|k| j[k * n + a] * j[k * n + c]).sum();
            h[a * n + c] += s;
        }
    }
}
