//! What a solve reports: why it stopped, the cost history, counts and timings.

use std::fmt;
use std::time::Duration;

/// Why a solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// `|Δcost| / cost` fell below the function tolerance.
    FunctionTolerance,
    /// `‖Jᵀr‖∞` fell below the gradient tolerance.
    GradientTolerance,
    /// The step fell below the parameter tolerance.
    ParameterTolerance,
    /// The cost is exactly zero: nothing left to fit.
    ZeroCost,
    /// Levenberg-Marquardt: no step decreased the cost even with maximal damping; the iterate
    /// is a minimum to working precision.
    DampingLimit,
    /// Gauss-Newton: no fraction of the Gauss-Newton step decreased the cost.
    LineSearchFailed,
    /// Gauss-Newton: `JᵀJ` is singular, the step is undetermined.
    RankDeficient,
    /// The iteration limit was reached before convergence.
    MaxIterations,
    /// The observer stopped the solve.
    ObserverStopped,
}

impl Termination {
    /// True for the reasons that mean a converged solution.
    pub fn is_converged(&self) -> bool {
        matches!(
            self,
            Termination::FunctionTolerance
                | Termination::GradientTolerance
                | Termination::ParameterTolerance
                | Termination::ZeroCost
                | Termination::DampingLimit
        )
    }

    /// Snake-case name, as in the JSON output.
    pub fn name(&self) -> &'static str {
        match self {
            Termination::FunctionTolerance => "function_tolerance",
            Termination::GradientTolerance => "gradient_tolerance",
            Termination::ParameterTolerance => "parameter_tolerance",
            Termination::ZeroCost => "zero_cost",
            Termination::DampingLimit => "damping_limit",
            Termination::LineSearchFailed => "line_search_failed",
            Termination::RankDeficient => "rank_deficient",
            Termination::MaxIterations => "max_iterations",
            Termination::ObserverStopped => "observer_stopped",
        }
    }
}

impl fmt::Display for Termination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One iteration: a trial step, accepted or rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRecord {
    /// Iteration number, from 1 (0 is the start).
    pub iteration: usize,
    /// Cost ½Σρ(‖r‖²) after the iteration (at the accepted point).
    pub cost: f64,
    /// Cost decrease of the trial step (negative when it was rejected for increasing the cost).
    pub cost_change: f64,
    /// `‖Jᵀr‖∞` at the point the step started from.
    pub gradient_max_norm: f64,
    /// Euclidean norm of the tangent step.
    pub step_norm: f64,
    /// Damping μ (0 for Gauss-Newton).
    pub damping: f64,
    /// Actual over predicted cost decrease (Gauss-Newton: the line-search step fraction).
    pub gain_ratio: f64,
    /// Whether the step was taken.
    pub accepted: bool,
    /// Inner iterations of the linear solver for this step (conjugate gradients of
    /// [`LinearSolver::IterativeSchur`](crate::LinearSolver::IterativeSchur); 0 for a
    /// factorization).
    pub linear_iterations: usize,
    /// Wall time of this iteration.
    pub iteration_time: Duration,
    /// Wall time since the solve started.
    pub total_time: Duration,
}

/// A change of strategy during a solve, between iterations: recorded in
/// [`Report::events`], passed to [`Observer::event`](crate::Observer::event) and printed in the
/// iteration log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolverEvent {
    /// Levenberg-Marquardt with [`Damping::Auto`](crate::Damping::Auto) stopped scaling the
    /// damping by the current `diag(JᵀJ)` and scales it by the running maximum from here on:
    /// the cost had fallen by less than half over the last iterations with the damping above 1.
    DampingSwitched {
        /// The iteration after which it switched.
        iteration: usize,
        /// The cost there.
        cost: f64,
    },
    /// Levenberg-Marquardt converged where the cost no longer depends on some parameter (it
    /// ran off onto a plateau) and restarts from the start with geodesic acceleration
    /// ([`Options::geodesic_acceleration`](crate::Options::geodesic_acceleration)).
    Restarted {
        /// The iteration after which it restarted.
        iteration: usize,
        /// The cost the first run converged to.
        cost: f64,
    },
    /// The restart ended; the lower of the two costs is returned.
    RestartEnded {
        /// The last iteration of the restart.
        iteration: usize,
        /// The cost the restart reached.
        cost: f64,
        /// Whether the restart's point is returned (its cost is lower than the first run's).
        kept: bool,
    },
}

impl SolverEvent {
    /// The iteration after which it happened.
    pub fn iteration(&self) -> usize {
        match *self {
            SolverEvent::DampingSwitched { iteration, .. }
            | SolverEvent::Restarted { iteration, .. }
            | SolverEvent::RestartEnded { iteration, .. } => iteration,
        }
    }
}

impl fmt::Display for SolverEvent {
    /// One line, as the iteration log prints it.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SolverEvent::DampingSwitched { iteration, cost } => write!(
                f,
                "after iteration {iteration}: slow progress (cost {}), damping now scaled by the running maximum of diag(JᵀJ)",
                sci(cost, 6)
            ),
            SolverEvent::Restarted { iteration, cost } => write!(
                f,
                "after iteration {iteration}: converged (cost {}) where the cost no longer depends on a parameter; restarting from the start with geodesic acceleration",
                sci(cost, 6)
            ),
            SolverEvent::RestartEnded {
                iteration,
                cost,
                kept,
            } => write!(
                f,
                "after iteration {iteration}: the restart reached cost {}; {}",
                sci(cost, 6),
                if kept {
                    "keeping it"
                } else {
                    "returning the first run's point, whose cost is lower"
                }
            ),
        }
    }
}

/// Wall time spent per activity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Residual-only passes (trial costs).
    pub residual: Duration,
    /// Linearization passes (residual, Jacobian and their accumulation).
    pub jacobian: Duration,
    /// Factorizations and step solves.
    pub linear_solve: Duration,
    /// The whole solve, final analysis included.
    pub total: Duration,
}

/// A solve stopped by the iteration limit is usable only if the gradient has fallen by this
/// factor from the start: otherwise it stopped on the way, not at a minimum (SciPy reports the
/// same stop as `success = False`).
pub const MAX_ITERATIONS_GRADIENT_REDUCTION: f64 = 1e-6;

/// The report of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// `gauss-newton` or `levenberg-marquardt`.
    pub solver: &'static str,
    /// The Jacobian source used (resolved).
    pub jacobian: &'static str,
    /// The linear solver used (resolved).
    pub linear_solver: &'static str,
    /// The robust loss ρ of the cost (for a [`BlockProblem`](crate::BlockProblem), the loss all
    /// its residual blocks share; [`Loss::Trivial`](crate::Loss::Trivial) when they differ).
    pub loss: crate::Loss,
    /// Why it stopped.
    pub termination: Termination,
    /// Cost at the start, ½Σρ(‖r‖²).
    pub initial_cost: f64,
    /// Cost at the returned parameters.
    pub final_cost: f64,
    /// `‖Jᵀr‖∞` at the start.
    pub initial_gradient_max_norm: f64,
    /// `‖Jᵀr‖∞` at the returned parameters.
    pub final_gradient_max_norm: f64,
    /// One record per iteration.
    pub iterations: Vec<IterationRecord>,
    /// The changes of strategy, in order (empty for most solves).
    pub events: Vec<SolverEvent>,
    /// Number of residual-only passes over the data.
    pub residual_evaluations: usize,
    /// Number of linearization passes over the data.
    pub jacobian_evaluations: usize,
    /// Number of residuals `m`.
    pub num_residuals: usize,
    /// Number of unknowns `n` (tangent dimension).
    pub num_parameters: usize,
    /// Where the time went.
    pub timings: Timings,
}

impl Report {
    /// Number of iterations (accepted and rejected steps).
    pub fn num_iterations(&self) -> usize {
        self.iterations.len()
    }

    /// Inner iterations of the linear solver over all steps (0 for a factorization).
    pub fn linear_iterations(&self) -> usize {
        self.iterations.iter().map(|r| r.linear_iterations).sum()
    }

    /// Number of accepted steps.
    pub fn num_accepted(&self) -> usize {
        self.iterations.iter().filter(|r| r.accepted).count()
    }

    /// True when the parameters can be used: converged, stopped by the observer, or stopped by
    /// the iteration limit near a minimum (the gradient down by
    /// [`MAX_ITERATIONS_GRADIENT_REDUCTION`]; Ceres' `IsSolutionUsable` accepts any such stop),
    /// with a finite cost.
    pub fn is_usable(&self) -> bool {
        let near_a_minimum = self.final_gradient_max_norm
            <= MAX_ITERATIONS_GRADIENT_REDUCTION * self.initial_gradient_max_norm;
        self.final_cost.is_finite()
            && (self.termination.is_converged()
                || self.termination == Termination::ObserverStopped
                || (self.termination == Termination::MaxIterations && near_a_minimum))
    }

    /// The Ceres-style header line of the iteration log.
    pub fn header() -> &'static str {
        "iter      cost      cost_change  |gradient|   |step|    gain_ratio  damping   accepted  iter_time  total_time"
    }

    /// One Ceres-style line of the iteration log.
    pub fn format_record(r: &IterationRecord) -> String {
        format!(
            "{:4} {:>13} {:>11} {:>11} {:>11} {:>11} {:>10} {:>6} {:>11} {:>11}",
            r.iteration,
            sci(r.cost, 6),
            sci(r.cost_change, 2),
            sci(r.gradient_max_norm, 2),
            sci(r.step_norm, 2),
            sci(r.gain_ratio, 2),
            sci(r.damping, 2),
            if r.accepted { "yes" } else { "no" },
            sci(r.iteration_time.as_secs_f64(), 2),
            sci(r.total_time.as_secs_f64(), 2)
        )
    }
}

/// `1.234560e+01`: C's `%e`, as Ceres prints, with a signed two-digit exponent.
fn sci(v: f64, precision: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let s = format!("{v:.precision$e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let e: i32 = e.parse().unwrap_or(0);
            format!("{m}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
        }
        None => s,
    }
}

impl fmt::Display for Report {
    /// The iteration log followed by a summary, as Ceres' `FullReport`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", Self::header())?;
        let start = IterationRecord {
            iteration: 0,
            cost: self.initial_cost,
            cost_change: 0.0,
            gradient_max_norm: self.initial_gradient_max_norm,
            step_norm: 0.0,
            damping: 0.0,
            gain_ratio: 0.0,
            accepted: true,
            linear_iterations: 0,
            iteration_time: Duration::ZERO,
            total_time: Duration::ZERO,
        };
        writeln!(f, "{}", Self::format_record(&start))?;
        let mut events = self.events.iter().peekable();
        for r in &self.iterations {
            writeln!(f, "{}", Self::format_record(r))?;
            while let Some(e) = events.next_if(|e| e.iteration() <= r.iteration) {
                writeln!(f, "     {e}")?;
            }
        }
        for e in events {
            writeln!(f, "     {e}")?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "Solver summary ({}, {} Jacobian, {} linear solver, loss {})",
            self.solver, self.jacobian, self.linear_solver, self.loss
        )?;
        writeln!(
            f,
            "  residuals / parameters   {} / {}",
            self.num_residuals, self.num_parameters
        )?;
        writeln!(
            f,
            "  initial cost             {}",
            sci(self.initial_cost, 12)
        )?;
        writeln!(f, "  final cost               {}", sci(self.final_cost, 12))?;
        writeln!(
            f,
            "  change                   {}",
            sci(self.initial_cost - self.final_cost, 6)
        )?;
        writeln!(
            f,
            "  iterations               {} ({} accepted)",
            self.num_iterations(),
            self.num_accepted()
        )?;
        writeln!(
            f,
            "  evaluations              {} residual, {} Jacobian",
            self.residual_evaluations, self.jacobian_evaluations
        )?;
        let inner = self.linear_iterations();
        if inner > 0 {
            writeln!(
                f,
                "  linear iterations        {inner} (conjugate gradients, {:.1} per step)",
                inner as f64 / self.num_iterations().max(1) as f64
            )?;
        }
        writeln!(
            f,
            "  time (s)                 residual {:.6}, Jacobian {:.6}, linear {:.6}, total {:.6}",
            self.timings.residual.as_secs_f64(),
            self.timings.jacobian.as_secs_f64(),
            self.timings.linear_solve.as_secs_f64(),
            self.timings.total.as_secs_f64()
        )?;
        write!(
            f,
            "  termination              {}{}",
            self.termination,
            if self.is_usable() {
                ""
            } else {
                " (not usable)"
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::sci;

    #[test]
    fn exponents_are_printed_as_ceres_does() {
        assert_eq!(sci(10.6, 2), "1.06e+01");
        assert_eq!(sci(0.000123, 2), "1.23e-04");
        assert_eq!(sci(0.0, 2), "0.00e+00");
        assert_eq!(sci(-2.5e120, 1), "-2.5e+120");
    }
}
