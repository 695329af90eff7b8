//! # nlls
//!
//! Nonlinear least squares for calibration, in Rust. This facade re-exports the two crates of
//! the workspace:
//!
//! - [`solvers`] (`nlls-solvers`): the [`Problem`] trait, manifolds, Jacobians (analytic,
//!   dual-number, numeric), [`GaussNewton`] and [`LevenbergMarquardt`] on faer;
//! - [`problems`] (`nlls-problems`): calibration problem modules.
//!
//! and holds the NIST StRD suite ([`nist`]) behind the `nlls nist` command. nalgebra, whose
//! types the API takes (`Isometry3`), is re-exported as [`nalgebra`], so a client need not
//! pin its version.
//!
//! The `nlls` binary and its dependencies (clap, serde, plotters) sit behind the default
//! feature `cli`; a library user builds none of them with
//! `nlls = { version = "0.1", default-features = false }`.

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]

pub use nalgebra;
pub use nlls_problems as problems;
pub use nlls_solvers as solvers;
pub use nlls_solvers::{
    AnySolver, AutoDiff, BlockCovariance, BlockProblem, BuildError, Control, Cost, Damping, Error,
    Euclidean, EvalError, GaussNewton, JacobianSource, LevenbergMarquardt, LinearSolver, Loss,
    Manifold, Method, Numeric, Observer, Options, ParameterBlockId, PlusJacobians, Problem, Repeat,
    Report, Residual, ResidualBlockEvaluator, ResidualBlockId, Scalar, Solution, Solver, Subset,
    Termination, Weight, check_block_jacobians, check_jacobians,
};
pub use nlls_solvers::{
    DISAGREEMENT_TOLERANCE, JacobianComparison, SourceComparison, Unknown, compare_block_jacobians,
    compare_jacobians,
};

pub mod nist;

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
