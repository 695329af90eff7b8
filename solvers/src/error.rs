//! Typed errors of evaluation and of a solve.

use thiserror::Error;

/// Why a residual (or its Jacobian) could not be evaluated at a point.
///
/// A solver that meets one at a trial point rejects the step, as Ceres does; at the starting
/// point it is an [`Error::InitialEvaluation`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EvalError {
    /// The residual or Jacobian of a block came out NaN or infinite.
    #[error("residual block {block} is not finite")]
    NonFinite {
        /// The residual block.
        block: usize,
    },
    /// The point is outside the model's domain (for example a negative base of a real power).
    #[error("residual block {block} is out of the model's domain: {reason}")]
    OutOfDomain {
        /// The residual block.
        block: usize,
        /// What is wrong, in the model's terms.
        reason: String,
    },
    /// The problem has no analytic Jacobian.
    #[error("the problem provides no analytic Jacobian")]
    NotProvided,
}

/// Why a solve could not run or could not give an answer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// The solver options are invalid.
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    /// A vector has the wrong length.
    #[error("{what}: expected length {expected}, found {found}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        found: usize,
    },
    /// Fewer residuals than unknowns: the data cannot determine them.
    #[error("not enough data: {residuals} residuals for {unknowns} unknowns")]
    NotEnoughData {
        /// Number of residuals.
        residuals: usize,
        /// Number of unknowns (tangent dimension).
        unknowns: usize,
    },
    /// The parameter space has no free coordinates (a [`Subset`](crate::Subset) that holds
    /// them all): there is nothing to solve for.
    #[error("nothing to solve for: the parameter space has no free coordinates")]
    NoUnknowns,
    /// The starting point contains NaN or infinite values.
    #[error("the starting point is not finite")]
    NonFiniteStart,
    /// The residual cannot be evaluated at the starting point.
    #[error("cannot evaluate at the starting point: {0}")]
    InitialEvaluation(EvalError),
    /// An analytic Jacobian was requested but the problem provides none.
    #[error("an analytic Jacobian was requested but the problem provides none")]
    NoAnalyticJacobian,
    /// A linear-algebra routine failed.
    #[error("linear algebra failed: {0}")]
    LinearAlgebra(String),
}
