//! Levenberg-Marquardt, MINPACK/Ceres grade.
//!
//! - Damping `μ D`, `D = diag(JᵀJ)` clamped to [1e-6, 1e32] after Jacobi scaling of the columns
//!   by `1/(1 + ‖J_k‖)` at the start, exactly as Ceres (so a vanishing column is not damped into
//!   immobility), or its running maximum as MINPACK, or (the default, [`Damping::Auto`]) the
//!   first until progress is slow and the second from there on ([`Options::damping`]); initial
//!   μ = [`Options::initial_damping`].
//! - Gain ratio ρ = actual / predicted decrease; a step is taken when ρ > 1e-3; μ is updated by
//!   Nielsen's rule (`μ·max(1/3, 1 − (2ρ − 1)³)` on success, `μ·ν, ν ← 2ν` on failure).
//! - A step whose trial point cannot be evaluated (NaN, out of domain) is rejected like a bad one.
//! - Parameter evaporation: when a run converges to a point where the cost no longer depends on
//!   some parameter that mattered at the start (`‖J_k‖·|x_k|` negligible now, not then) — the
//!   signature of a parameter that ran off to a plateau, as NIST BoxBOD from start 1, where
//!   Ceres, MINPACK and GSL stall — it is retried once from the
//!   start with geodesic acceleration (Transtrum & Sethna 2012): the second-order correction
//!   `a = −(JᵀJ + μD)⁻¹ Jᵀ r_vv`, with `r_vv` the second directional derivative of the residual
//!   along the step `v` by finite differences, is added as `v + a/2` when `2‖a‖/‖v‖ ≤ 0.75`, and
//!   a step with a larger ratio is rejected, which keeps the iterate on the curved valley floor.
//!   The lower of the two costs is returned. (QR path with the trivial loss; the retry is not
//!   used by default for large problems, where plateaus come from degenerate data and are
//!   reported as such.) Without the retry NIST BoxBOD from start 1 fails (LRE ≥ 6 on 53 of 54
//!   cases, 54 with it); it runs on no other NIST case.
//! - The damping switch and the retry are [`SolverEvent`]s of the report and the iteration log;
//!   one iteration budget covers the whole solve.
//! - The last accepted step is kept (Ceres returns the iterate before it).

use crate::solve::solver::{Context, run};
use crate::{
    BlockProblem, Control, Damping, Error, Observer, Options, Problem, Solution, Solver,
    SolverEvent, Termination,
};

/// Damping beyond which no step can make progress: the iterate is a minimum to working precision.
const MAX_DAMPING: f64 = 1e32;
/// Smallest gain ratio of an accepted step.
const MIN_GAIN_RATIO: f64 = 1e-3;
/// [`Damping::Auto`]: the progress is checked every this many iterations…
const STALL_WINDOW: usize = 20;
/// …and called slow when the cost has not fallen below this fraction of its value at the
/// previous check…
const STALL_REDUCTION: f64 = 0.5;
/// …while the damping is above this (steps much shorter than Gauss-Newton's).
const STALL_DAMPING: f64 = 1.0;
/// Finite-difference step (relative to the step `v`) for the second directional derivative.
const GEODESIC_H: f64 = 0.1;
/// Largest accepted ratio `2‖a‖/‖v‖` of acceleration to velocity.
const GEODESIC_ALPHA: f64 = 0.75;

/// The Levenberg-Marquardt solver.
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
/// // Rosenbrock as least squares: r = (10 (x1 − x0²), 1 − x0).
/// struct Rosenbrock(Euclidean);
/// impl Problem for Rosenbrock {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.0 }
///     fn num_blocks(&self) -> usize { 1 }
///     fn block_size(&self) -> usize { 2 }
///     fn residual<D: Scalar>(&self, x: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = (x[1] - x[0] * x[0]) * 10.0;
///         r[1] = -x[0] + 1.0;
///         Ok(())
///     }
/// }
/// let sol = LevenbergMarquardt::default().solve(&Rosenbrock(Euclidean::new(2)), &[-1.2, 1.0]).unwrap();
/// assert!(sol.report.is_usable());
/// assert!((sol.params[0] - 1.0).abs() < 1e-8 && (sol.params[1] - 1.0).abs() < 1e-8);
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LevenbergMarquardt {
    /// Options of every solve.
    pub options: Options,
}

impl LevenbergMarquardt {
    /// The smallest damping μ a successful step leaves (μ is relative to `D`). Without a floor
    /// μ shrinks by up to 3× per good step, to 1e-237 seen on Powell's singular function, and
    /// a later bad step then spends about 40 rejections (ν doubling) getting back to a useful
    /// value; from 1e-30, 14. Below `ε² ≈ 1e-32` of a column's diagonal, `μD` does not change
    /// `JᵀJ + μD` at all. Measured: no Moré–Garbow–Hillstrom or NIST StRD result changes at
    /// this floor; at 1e-20 Jennrich–Sampson and Bard from 10·x0 lose their minima (they
    /// converge through the plateau restart, which needs the undamped steps).
    pub const MIN_DAMPING: f64 = 1e-30;

    /// A solver with `options`.
    pub fn new(options: Options) -> Self {
        Self { options }
    }
}

impl Solver for LevenbergMarquardt {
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
            "levenberg-marquardt",
            iterate,
        )
    }

    fn solve_blocks_with_observer(
        &self,
        problem: &mut BlockProblem,
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        crate::solve::block_setup::solve(
            problem,
            &self.options,
            observer,
            "levenberg-marquardt",
            iterate,
        )
    }
}

/// `D = clamp(diag(JᵀJ) c², 1e-6, 1e32) / c²`, with the Jacobi scaling `c` fixed at the start,
/// or with `running` its maximum over the points so far (`d_max`, kept either way; `first`:
/// there is none yet).
fn update_scaling(
    ctx: &Context<'_>,
    diag: &mut [f64],
    d: &mut [f64],
    d_max: &mut [f64],
    c: &[f64],
    first: bool,
    running: bool,
) {
    ctx.model.diagonal(diag);
    for (((di, dm), &hi), ci) in d.iter_mut().zip(d_max.iter_mut()).zip(diag.iter()).zip(c) {
        let v = (hi * ci * ci).clamp(1e-6, 1e32) / (ci * ci);
        *dm = if first { v } else { dm.max(v) };
        *di = if running { *dm } else { v };
    }
}

/// Progress over windows of [`STALL_WINDOW`] iterations, for [`Damping::Auto`].
struct StallWatch {
    cost: f64,
    iteration: usize,
}

impl StallWatch {
    fn new(ctx: &Context<'_>) -> Self {
        Self {
            cost: ctx.cost,
            iteration: ctx.iterations(),
        }
    }

    /// Called after an accepted step: whether the window that just closed made slow progress
    /// under heavy damping, the signature of a valley whose curvature changes by orders of
    /// magnitude (Penalty I), where `diag(JᵀJ)` at the current point shapes the step badly.
    fn is_slow(&mut self, ctx: &Context<'_>, mu: f64) -> bool {
        let it = ctx.iterations();
        if it < self.iteration + STALL_WINDOW {
            return false;
        }
        let slow = ctx.cost > STALL_REDUCTION * self.cost && mu > STALL_DAMPING;
        self.cost = ctx.cost;
        self.iteration = it;
        slow
    }
}

fn iterate(ctx: &mut Context<'_>) -> Termination {
    let start = ctx.x.clone();
    let start_cost = ctx.cost;
    // An unknown that never mattered (an identically zero column) has not evaporated.
    let negligible_at_start = ctx
        .model
        .has_jacobian()
        .then(|| ctx.negligible_parameters())
        .flatten();
    let plain = lm_loop(ctx, false);
    let retry = plain.is_converged()
        && negligible_at_start.is_some_and(|before| {
            ctx.negligible_parameters().is_some_and(|now| {
                now.iter()
                    .zip(&before)
                    .any(|(&now, &before)| now && !before)
            })
        });
    if !retry {
        return plain;
    }
    let (x_plain, cost_plain) = (ctx.x.clone(), ctx.cost);
    ctx.event(SolverEvent::Restarted {
        iteration: ctx.iterations(),
        cost: cost_plain,
    });
    ctx.reset(&start, start_cost);
    let geodesic = lm_loop(ctx, true);
    let kept = ctx.cost < cost_plain;
    ctx.event(SolverEvent::RestartEnded {
        iteration: ctx.iterations(),
        cost: ctx.cost,
        kept,
    });
    if kept {
        geodesic
    } else {
        ctx.reset(&x_plain, cost_plain);
        plain
    }
}

// Over 100 lines, kept whole: one loop of step, trial, accept or reject, whose state (μ, ν,
// the scaling and its running maximum, the geodesic buffers) every branch updates; the
// branches' shared pieces are `damp_more`, `gain` and `update_scaling`.
fn lm_loop(ctx: &mut Context<'_>, geodesic: bool) -> Termination {
    let (n, m) = (ctx.n, ctx.m);
    let o = ctx.options;
    let mut d = vec![0.0; n];
    // The running maximum of the scaled diagonal is kept whatever the damping, so that
    // `Damping::Auto` switches to what `RunningMax` would have had by then.
    let mut d_max = vec![0.0; n];
    let mut running = o.damping == Damping::RunningMax;
    let mut stall = StallWatch::new(ctx);
    let mut diag = vec![0.0; n];
    let mut step = vec![0.0; n];
    let (mut r0, mut rh, mut jv, mut accel, mut rhs) = if geodesic {
        (
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; n],
            vec![0.0; n],
        )
    } else {
        Default::default()
    };
    let mut have_r0 = false;
    ctx.model.diagonal(&mut diag);
    let jacobi: Vec<f64> = diag.iter().map(|h| 1.0 / (1.0 + h.sqrt())).collect();
    update_scaling(ctx, &mut diag, &mut d, &mut d_max, &jacobi, true, running);
    let mut mu = o.initial_damping;
    let mut nu = 2.0;
    loop {
        if ctx.cost == 0.0 {
            return Termination::ZeroCost;
        }
        let gnorm = ctx.gradient_max_norm();
        if gnorm <= o.gradient_tolerance {
            return Termination::GradientTolerance;
        }
        // One budget for the whole solve: a retry spends what the first run left.
        if ctx.iterations() >= o.max_iterations {
            return Termination::MaxIterations;
        }
        if ctx.solve_step(mu, &d, &mut step).is_err() {
            match damp_more(ctx, (&mut mu, &mut nu), (0.0, gnorm, 0.0, 0.0), false) {
                Some(end) => return end,
                None => continue,
            }
        }
        if geodesic {
            if !have_r0 {
                have_r0 = ctx.residuals(&mut r0);
            }
            if have_r0
                && add_geodesic_acceleration(
                    ctx, mu, &d, &mut step, &r0, &mut rh, &mut jv, &mut rhs, &mut accel,
                ) == Acceleration::TooLarge
            {
                // The step leaves the region where the quadratic model holds: damp more.
                let step_norm = step.iter().map(|v| v * v).sum::<f64>().sqrt();
                match damp_more(ctx, (&mut mu, &mut nu), (0.0, gnorm, step_norm, 0.0), false) {
                    Some(end) => return end,
                    None => continue,
                }
            }
        }
        let step_norm = step.iter().map(|v| v * v).sum::<f64>().sqrt();
        let small_step =
            step_norm <= o.parameter_tolerance * (ctx.x_norm() + o.parameter_tolerance);
        if small_step {
            // As Ceres: a step this small changes nothing; do not spend a pass on it.
            ctx.record(0.0, gnorm, step_norm, mu, 0.0, false);
            return Termination::ParameterTolerance;
        }
        let old_cost = ctx.cost;
        let trial = ctx.trial_cost(&step);
        let predicted = ctx.model.predicted_reduction(&step);
        let (change, ratio) = gain(old_cost, trial, predicted);
        if change > 0.0 && ratio > MIN_GAIN_RATIO {
            ctx.accept(old_cost - change);
            if ctx.ensure_linearized().is_err() {
                // The Jacobian cannot be evaluated at the new point: treat the step as bad.
                ctx.revert(old_cost);
                let _ = ctx.linearize();
                let record = (change, gnorm, step_norm, ratio);
                match damp_more(ctx, (&mut mu, &mut nu), record, false) {
                    Some(end) => return end,
                    None => continue,
                }
            }
            have_r0 = false;
            update_scaling(ctx, &mut diag, &mut d, &mut d_max, &jacobi, false, running);
            mu = (mu * (1.0 - (2.0 * ratio - 1.0).powi(3)).max(1.0 / 3.0))
                .max(LevenbergMarquardt::MIN_DAMPING);
            nu = 2.0;
            let control = ctx.record(change, gnorm, step_norm, mu, ratio, true);
            if change <= o.function_tolerance * old_cost {
                return Termination::FunctionTolerance;
            }
            if control == Control::Stop {
                return Termination::ObserverStopped;
            }
            if o.damping == Damping::Auto && !running && stall.is_slow(ctx, mu) {
                running = true;
                d.copy_from_slice(&d_max);
                let (iteration, cost) = (ctx.iterations(), ctx.cost);
                ctx.event(SolverEvent::DampingSwitched { iteration, cost });
            }
        } else {
            // A rejected step that changes the cost by rounding only: we are at the minimum.
            let at_minimum = change.is_finite() && change.abs() <= o.function_tolerance * old_cost;
            let record = (change, gnorm, step_norm, ratio);
            if let Some(end) = damp_more(ctx, (&mut mu, &mut nu), record, at_minimum) {
                return end;
            }
        }
    }
}

/// A rejected step: the damping raised (`μ ← μν`, `ν ← 2ν`), the iteration recorded
/// (`record`: the cost change, the gradient's max norm, the step's norm and the gain ratio),
/// and the end of the solve if this is one: at the minimum (`at_minimum`, checked first), the
/// damping past its limit, or the observer's stop.
fn damp_more(
    ctx: &mut Context<'_>,
    (mu, nu): (&mut f64, &mut f64),
    (change, gnorm, step_norm, ratio): (f64, f64, f64, f64),
    at_minimum: bool,
) -> Option<Termination> {
    *mu *= *nu;
    *nu *= 2.0;
    let control = ctx.record(change, gnorm, step_norm, *mu, ratio, false);
    if at_minimum {
        Some(Termination::FunctionTolerance)
    } else if *mu > MAX_DAMPING {
        Some(Termination::DampingLimit)
    } else if control == Control::Stop {
        Some(Termination::ObserverStopped)
    } else {
        None
    }
}

/// The cost's change and the gain ratio (actual over predicted reduction) of a trial step;
/// a trial that cannot be evaluated (`None`) is infinitely bad.
fn gain(old_cost: f64, trial: Option<f64>, predicted: f64) -> (f64, f64) {
    match trial {
        Some(c) => {
            let change = old_cost - c;
            let ratio = if predicted > 0.0 {
                change / predicted
            } else {
                -1.0
            };
            (change, ratio)
        }
        None => (f64::NEG_INFINITY, -1.0),
    }
}

/// Outcome of the geodesic correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Acceleration {
    /// The step is now `v + a/2`.
    Applied,
    /// `2‖a‖/‖v‖ > α`: the step is too long for the model; reject it.
    TooLarge,
    /// Could not be computed (residual not finite along the step): plain step.
    Unavailable,
}

/// Replaces the step `v` by `v + a/2` when the geodesic acceleration `a` is small enough.
#[allow(clippy::too_many_arguments)]
fn add_geodesic_acceleration(
    ctx: &mut Context<'_>,
    mu: f64,
    d: &[f64],
    v: &mut [f64],
    r0: &[f64],
    rh: &mut [f64],
    jv: &mut [f64],
    rhs: &mut [f64],
    accel: &mut [f64],
) -> Acceleration {
    let h = GEODESIC_H;
    // h·v goes through `accel` (overwritten below) to avoid an allocation.
    accel.iter_mut().zip(v.iter()).for_each(|(a, x)| *a = x * h);
    if !ctx.trial_residuals(accel, rh) || !ctx.model.jacobian_times(v, jv) {
        return Acceleration::Unavailable;
    }
    // r_vv ≈ (2/h) ((r(x + h v) − r(x)) / h − J v), written into rh.
    for ((a, &b), &c) in rh.iter_mut().zip(r0).zip(jv.iter()) {
        *a = 2.0 / h * ((*a - b) / h - c);
    }
    if !ctx.model.jacobian_transpose_times(rh, rhs)
        || ctx.model.solve_normal(mu, d, rhs, accel).is_err()
    {
        return Acceleration::Unavailable;
    }
    let vn = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let an = accel.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(2.0 * an <= GEODESIC_ALPHA * vn) {
        return Acceleration::TooLarge;
    }
    for (vi, ai) in v.iter_mut().zip(accel.iter()) {
        *vi += 0.5 * ai;
    }
    Acceleration::Applied
}
