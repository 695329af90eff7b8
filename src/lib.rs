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
//! The `nlls` binary, its fits and output ([`cli`], which the Python package shares) and their
//! dependencies (clap, serde, plotters) sit behind the default feature `cli`; a library user
//! builds none of them with
//! `nlls = { version = "0.1", default-features = false }`.

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]

pub use nalgebra;
pub use nlls_problems as problems;
pub use nlls_solvers as solvers;
pub use nlls_solvers::{
    AnySolver, AutoDiff, BlockConditioning, BlockCovariance, BlockProblem, BuildError, Component,
    Control, Cost, Damping, Error, Euclidean, EvalError, GaussNewton, IterationRecord,
    JacobianSource, LevenbergMarquardt, LinearSolver, Loss, Manifold, Method, Numeric, Observer,
    Options, ParameterBlockId, PlusJacobians, Problem, Repeat, Report, Residual,
    ResidualBlockEvaluator, ResidualBlockId, Scalar, Solution, Solver, SolverEvent, SparseOrdering,
    Subset, Termination, TrustRegion, Weight, check_block_jacobians, check_jacobians,
};
pub use nlls_solvers::{
    DISAGREEMENT_TOLERANCE, JacobianComparison, SourceComparison, Unknown, compare_block_jacobians,
    compare_jacobians,
};

pub mod nist;

// The command line's fits and their output, for the `nlls` binary and the Python package
// (which print the same JSON and summaries); `cli` is the only feature that builds it.
#[cfg(feature = "cli")]
pub mod cli;

// The `cli` module names the facade `nlls::…`, as a client would.
extern crate self as nlls;

/// One import for a custom model: `use nlls::prelude::*;` brings the problem traits, the
/// manifolds (the lecture's `Se3`, `UnitSphere`, `UnitQuaternion`, tuples, `Subset`), both
/// solvers and their options, the Jacobian checks and comparison, the statistics
/// (`Covariance`, `Conditioning`, the outlier test) and the observability helpers that name
/// weak directions in a model's own terms.
///
/// ```
/// use nlls::prelude::*;
/// struct Line(Euclidean);
/// impl Problem for Line {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.0 }
///     fn num_blocks(&self) -> usize { 10 }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0] * i as f64 + b[1] - (2.0 * i as f64 + 1.0);
///         Ok(())
///     }
/// }
/// let problem = Line(Euclidean::new(2));
/// let s = LevenbergMarquardt::default().solve(&problem, &[0.0, 0.0]).unwrap();
/// assert!((s.params[0] - 2.0).abs() < 1e-9);
/// let c = compare_jacobians(&problem, &s.params).unwrap();
/// assert!(c.all_agree());
/// let names = describe(&[0.0, 1.0], &["slope", "intercept"]);
/// assert_eq!(names, "intercept (1.00)");
/// ```
pub mod prelude {
    pub use crate::nalgebra::{Isometry3, Matrix3, Point3, Vector3};
    pub use crate::problems::geometry::{Se3, Se3Update, UnitSphere};
    pub use crate::problems::observability::{WEAK_CONDITION, check_solution, describe};
    pub use crate::problems::{Fit, FitError};
    pub use crate::solvers::{
        AutoDiff, BlockConditioning, BlockProblem, BuildError, Component, Conditioning, Control,
        Cost, Covariance, Damping, Error, Euclidean, EvalError, GaussNewton, JacobianComparison,
        JacobianSource, LevenbergMarquardt, LinearSolver, Loss, Manifold, Method, Numeric,
        Observer, Options, ParameterBlockId, Problem, Repeat, Residual, ResidualBlockId, Scalar,
        Solution, Solver, SolverEvent, Subset, UnitQuaternion, Weight, check_block_jacobians,
        check_jacobians, compare_block_jacobians, compare_jacobians,
    };
}

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
