//! Gauss-Newton, the lecture's method: solve `(∂f/∂q) q = −f(0)` in the least-squares sense,
//! update `x ← x ⊞ q`, repeat.
//!
//! As a safeguard the step is halved (up to 30 times) until the cost decreases; a singular
//! `JᵀJ` ends the solve with [`Termination::RankDeficient`] instead of a NaN step.

use crate::solve::solver::{Context, run};
use crate::{
    BlockProblem, Control, Error, Observer, Options, Problem, Solution, Solver, Termination,
};

const MAX_HALVINGS: usize = 30;

/// The Gauss-Newton solver.
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, GaussNewton, Problem, Scalar, Solver};
/// // Fit y = b0 + b1 x: linear, so one Gauss-Newton step solves it.
/// struct Line { x: [f64; 3], y: [f64; 3], space: Euclidean }
/// impl Problem for Line {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.space }
///     fn num_blocks(&self) -> usize { 3 }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0] + b[1] * self.x[i] - self.y[i];
///         Ok(())
///     }
/// }
/// let p = Line { x: [0.0, 1.0, 2.0], y: [1.0, 3.0, 5.0], space: Euclidean::new(2) };
/// let sol = GaussNewton::default().solve(&p, &[0.0, 0.0]).unwrap();
/// assert!((sol.params[0] - 1.0).abs() < 1e-12 && (sol.params[1] - 2.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GaussNewton {
    /// Options of every solve.
    pub options: Options,
}

impl GaussNewton {
    /// A solver with `options`.
    pub fn new(options: Options) -> Self {
        Self { options }
    }
}

impl Solver for GaussNewton {
    fn solve_with_observer<P: Problem>(
        &self,
        problem: &P,
        x0: &[f64],
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        run(
            problem,
            x0,
            &self.options,
            observer,
            "gauss-newton",
            iterate,
        )
    }

    fn solve_blocks_with_observer(
        &self,
        problem: &mut BlockProblem,
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        crate::solve::block_setup::solve(problem, &self.options, observer, "gauss-newton", iterate)
    }
}

fn iterate(ctx: &mut Context<'_>) -> Termination {
    let n = ctx.n;
    let o = ctx.options;
    let mut step = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let unit = vec![1.0; n];
    loop {
        if ctx.cost == 0.0 {
            return Termination::ZeroCost;
        }
        let gnorm = ctx.gradient_max_norm();
        if gnorm <= o.gradient_tolerance {
            return Termination::GradientTolerance;
        }
        if ctx.iterations() >= o.max_iterations {
            return Termination::MaxIterations;
        }
        if ctx.solve_step(0.0, &unit, &mut step).is_err() {
            return Termination::RankDeficient;
        }
        let step_norm = step.iter().map(|v| v * v).sum::<f64>().sqrt();
        let small_step =
            step_norm <= o.parameter_tolerance * (ctx.x_norm() + o.parameter_tolerance);
        let old_cost = ctx.cost;
        let predicted = ctx.model.predicted_reduction(&step);
        let mut t = 1.0;
        let mut accepted = None;
        let mut first_change = f64::NEG_INFINITY;
        for k in 0..=MAX_HALVINGS {
            trial.iter_mut().zip(&step).for_each(|(a, s)| *a = t * s);
            if let Some(c) = ctx.trial_cost(&trial) {
                if k == 0 {
                    first_change = old_cost - c;
                }
                if c < old_cost {
                    accepted = Some(c);
                    break;
                }
            }
            t *= 0.5;
        }
        let Some(new_cost) = accepted else {
            ctx.record(first_change, gnorm, step_norm, 0.0, 0.0, false);
            if first_change.is_finite() && first_change.abs() <= o.function_tolerance * old_cost {
                return Termination::FunctionTolerance;
            }
            if small_step {
                return Termination::ParameterTolerance;
            }
            return Termination::LineSearchFailed;
        };
        let change = old_cost - new_cost;
        ctx.accept(new_cost);
        if ctx.ensure_linearized().is_err() {
            ctx.revert(old_cost);
            let _ = ctx.linearize();
            ctx.record(change, gnorm, step_norm, 0.0, t, false);
            return Termination::LineSearchFailed;
        }
        let ratio = if predicted > 0.0 {
            change / (t * predicted)
        } else {
            t
        };
        let control = ctx.record(change, gnorm, t * step_norm, 0.0, ratio, true);
        if change <= o.function_tolerance * old_cost {
            return Termination::FunctionTolerance;
        }
        if small_step {
            return Termination::ParameterTolerance;
        }
        if control == Control::Stop {
            return Termination::ObserverStopped;
        }
    }
}
