//! The algorithms and what they share: the [`Solver`](crate::Solver) trait and the `Context`
//! of every iteration loop, the set-up of a parameter-block solve, Gauss-Newton,
//! Levenberg-Marquardt and the trust region, the run-time choice among them, and refitting
//! without flagged rows.

pub(crate) mod block_setup;
pub(crate) mod gauss_newton;
pub(crate) mod levenberg_marquardt;
pub(crate) mod method;
pub(crate) mod pull;
pub(crate) mod solver;
pub(crate) mod trust_region;
