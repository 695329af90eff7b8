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
    /// Full symmetric `JᵀJ` (row-major n×n) and `Jᵀr` of the corrected blocks; returns the cost.
    fn normal_equations(
        &mut self,
        x: &[f64],
        h: &mut [f64],
        g: &mut [f64],
    ) -> Result<f64, EvalError>;
    /// Column-major `m × (n+1)` matrix `[J | r]` of the corrected blocks; returns the cost.
    fn stacked(&mut self, x: &[f64], jr: &mut [f64]) -> Result<f64, EvalError>;
    /// The raw residual vector (no loss), for geodesic acceleration.
    fn residuals(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError>;
    /// The raw residual norm ‖r_i‖ of every block.
    fn block_norms(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError>;
}

pub(crate) struct BlockPass<'p, P, E> {
    problem: &'p P,
    eval: E,
    loss: Loss,
    r: Vec<f64>,
    j: Vec<f64>,
}

/// Builds the pass for `problem` with a resolved `source`.
pub(crate) fn make_pass<'p, P: Problem>(
    problem: &'p P,
    source: JacobianSource,
    loss: Loss,
) -> Box<dyn Pass + 'p> {
    struct Make<'p, P> {
        problem: &'p P,
        loss: Loss,
    }
    impl<'p, P: Problem> WithBlockJacobian<'p> for Make<'p, P> {
        type Output = Box<dyn Pass + 'p>;
        fn call<E: BlockJacobian + 'p>(self, eval: E) -> Self::Output {
            let b = self.problem.block_size();
            let n = self.problem.manifold().tangent_size();
            Box::new(BlockPass {
                problem: self.problem,
                eval,
                loss: self.loss,
                r: vec![0.0; b],
                j: vec![0.0; b * n],
            })
        }
    }
    with_block_jacobian(problem, source, Make { problem, loss })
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

impl<P: Problem, E: BlockJacobian> Pass for BlockPass<'_, P, E> {
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.problem.manifold().retract(x, delta, out)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        self.problem.manifold().tangent_scale(x, out)
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EvalError> {
        let mut cost = 0.0;
        for i in 0..self.problem.num_blocks() {
            self.problem.residual(x, i, &mut self.r)?;
            cost += self.loss.correct(&mut self.r, None, 0);
        }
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
    ) -> Result<f64, EvalError> {
        if self.eval.is_analytic() && self.loss == Loss::Trivial {
            h.fill(0.0);
            g.fill(0.0);
            if let Some(result) = self.problem.normal_equations(x, h, g) {
                let cost = result?;
                let finite = cost.is_finite() && g.iter().chain(h.iter()).all(|v| v.is_finite());
                return if finite {
                    Ok(cost)
                } else {
                    Err(self.first_bad_block(x))
                };
            }
        }
        let b = self.r.len();
        let n = g.len();
        h.fill(0.0);
        g.fill(0.0);
        self.eval.prepare(x);
        let mut cost = 0.0;
        for i in 0..self.problem.num_blocks() {
            self.eval.linearize(x, i, &mut self.r, &mut self.j)?;
            cost += self.loss.correct(&mut self.r, Some(&mut self.j), n);
            for k in 0..b {
                let row = &self.j[k * n..(k + 1) * n];
                let rk = self.r[k];
                for (a, &ja) in row.iter().enumerate() {
                    g[a] += ja * rk;
                    for (hc, &jc) in h[a * n..(a + 1) * n].iter_mut().zip(row) {
                        *hc += ja * jc;
                    }
                }
            }
        }
        let finite = cost.is_finite() && g.iter().chain(h.iter()).all(|v| v.is_finite());
        if finite {
            Ok(cost)
        } else {
            Err(self.first_bad_block(x))
        }
    }

    fn stacked(&mut self, x: &[f64], jr: &mut [f64]) -> Result<f64, EvalError> {
        let b = self.r.len();
        let n = self.j.len() / b.max(1);
        let m = self.problem.num_blocks() * b;
        self.eval.prepare(x);
        let mut cost = 0.0;
        for i in 0..self.problem.num_blocks() {
            self.eval.linearize(x, i, &mut self.r, &mut self.j)?;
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

    fn block_norms(&mut self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        for (i, o) in out.iter_mut().enumerate() {
            self.problem.residual(x, i, &mut self.r)?;
            *o = self.r.iter().map(|v| v * v).sum::<f64>().sqrt();
        }
        if out.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.first_bad_block(x))
        }
    }
}
