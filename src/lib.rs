//! # nlls
//!
//! Nonlinear least squares for calibration, in Rust. This facade re-exports the two crates of
//! the workspace:
//!
//! - [`solvers`] (`nlls-solvers`): the [`Problem`] trait, manifolds, Jacobians (analytic,
//!   dual-number, numeric), [`GaussNewton`] and [`LevenbergMarquardt`] on faer;
//! - [`problems`] (`nlls-problems`): calibration problem modules.
//!
//! and holds the NIST StRD suite ([`nist`]) behind the `nlls nist` command.

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]

pub use nlls_problems as problems;
pub use nlls_solvers as solvers;
pub use nlls_solvers::{
    AnySolver, AutoDiff, BlockCovariance, BlockProblem, BuildError, Control, Cost, Error,
    Euclidean, EvalError, GaussNewton, JacobianSource, LevenbergMarquardt, LinearSolver, Loss,
    Manifold, Method, Numeric, Observer, Options, ParameterBlockId, PlusJacobians, Problem, Repeat,
    Report, Residual, ResidualBlockId, Scalar, Solution, Solver, Subset, Termination, Weight,
};

pub mod nist;

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
