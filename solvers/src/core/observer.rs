//! Per-iteration callbacks.

use crate::{IterationRecord, SolverEvent};

/// What an observer asks of the solver after an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// Stop now; the report says [`Termination::ObserverStopped`](crate::Termination).
    Stop,
}

/// Called after every iteration with its record and the current (accepted) parameters.
///
/// Any `FnMut(&IterationRecord, &[f64]) -> Control` is an observer:
///
/// ```
/// use nlls_solvers::{Control, IterationRecord, Observer};
/// let mut costs = Vec::new();
/// let mut log = |rec: &IterationRecord, _x: &[f64]| {
///     costs.push(rec.cost);
///     if rec.iteration >= 10 { Control::Stop } else { Control::Continue }
/// };
/// let _: &mut dyn Observer = &mut log;
/// ```
pub trait Observer {
    /// Sees one iteration.
    fn observe(&mut self, record: &IterationRecord, x: &[f64]) -> Control;

    /// Sees a change of strategy (after the iteration it names). Ignored by default.
    fn event(&mut self, event: &SolverEvent) {
        let _ = event;
    }
}

impl<F: FnMut(&IterationRecord, &[f64]) -> Control> Observer for F {
    fn observe(&mut self, record: &IterationRecord, x: &[f64]) -> Control {
        self(record, x)
    }
}

/// The observer that never stops a solve.
pub(crate) struct Silent;

impl Observer for Silent {
    fn observe(&mut self, _: &IterationRecord, _: &[f64]) -> Control {
        Control::Continue
    }
}
