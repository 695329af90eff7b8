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

impl EvalError {
    /// The error with the residual block's index set to `block` (a cost reports 0; the caller
    /// knows which block it evaluated).
    pub fn with_block(self, block: usize) -> Self {
        match self {
            EvalError::OutOfDomain { reason, .. } => EvalError::OutOfDomain { block, reason },
            EvalError::NonFinite { .. } => EvalError::NonFinite { block },
            other => other,
        }
    }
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
    /// A linear solver that needs a [`BlockProblem`](crate::BlockProblem) (sparse, Schur) was
    /// asked of a one-block [`Problem`](crate::Problem).
    #[error("the {0} linear solver needs a BlockProblem; a Problem has one dense parameter block")]
    NeedsBlockProblem(&'static str),
    /// The problem was refused as built.
    #[error("invalid problem: {0}")]
    Build(#[from] BuildError),
}

/// Why a [`BlockProblem`](crate::BlockProblem) refused a parameter block, a residual block or a
/// setting. Returned where the mistake is made, never at solve time.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BuildError {
    /// A handle that is not a block of this problem (it belongs to another one).
    #[error("parameter block {0} is not a block of this problem")]
    UnknownParameterBlock(usize),
    /// A residual-block handle that is not of this problem.
    #[error("residual block {0} is not a block of this problem")]
    UnknownResidualBlock(usize),
    /// Values of the wrong length for the block's manifold, or a weight of the wrong size.
    #[error("{what}: expected {expected} values, found {found}")]
    WrongSize {
        /// What was given.
        what: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        found: usize,
    },
    /// A cost built for another total tangent size than its parameter blocks have.
    #[error(
        "the cost is built for {expected} tangent coordinates, its parameter blocks have {found}"
    )]
    CostSize {
        /// The cost's `N`.
        expected: usize,
        /// The parameter blocks' tangent sizes added up.
        found: usize,
    },
    /// A residual block without parameter blocks, or with one block twice.
    #[error("a residual block needs distinct parameter blocks: {0}")]
    ParameterList(&'static str),
    /// NaN or infinite values, bounds or weights.
    #[error("{0} is not finite")]
    NonFinite(&'static str),
    /// A bound on a block whose update is not `x + δ` (a pose, a unit vector).
    #[error("bounds apply to plain vector coordinates; parameter block {0} lives on a manifold")]
    BoundOnManifold(usize),
    /// A bound that the current value violates, or a lower bound above the upper one.
    #[error("parameter block {block}, coordinate {coordinate}: {reason}")]
    Bound {
        /// The parameter block.
        block: usize,
        /// The coordinate.
        coordinate: usize,
        /// What is wrong.
        reason: String,
    },
    /// A weight that is not positive (σ ≤ 0) or a singular square-root information matrix.
    #[error("invalid weight: {0}")]
    Weight(String),
    /// A Schur elimination group whose blocks share a residual block (they must be an
    /// independent set).
    #[error(
        "parameter blocks {0} and {1} share a residual block: the elimination group must be an independent set"
    )]
    NotIndependent(usize, usize),
}
