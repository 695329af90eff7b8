//! The problem trait: residual blocks over a manifold.

use crate::{EvalError, Manifold, Scalar};

/// A nonlinear least-squares problem: minimize `½ Σ_i ρ(‖r_i(x)‖²)` over `x` on a manifold.
///
/// A problem is `Sync` (its data is only read during a solve), so that passes over the blocks
/// can run on several threads.
///
/// The residual is split into `num_blocks()` blocks of `block_size()` residuals each (one block
/// per measurement row: 1 for a curve fit, 3 for a point). Solvers visit blocks one at a time and
/// accumulate `JᵀJ` and `Jᵀr`, so a million rows never need a dense Jacobian.
///
/// Write the residual once, generic over [`Scalar`]: evaluated with `f64` it gives the cost, with
/// dual numbers an exact Jacobian ([`JacobianSource::AutoDiff`](crate::JacobianSource)). A problem
/// may also provide its own closed-form Jacobian with [`Problem::jacobian`].
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, Problem, Scalar};
///
/// /// y = b0 · exp(b1 · x)
/// struct ExpFit { x: Vec<f64>, y: Vec<f64>, space: Euclidean }
///
/// impl Problem for ExpFit {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.space }
///     fn num_blocks(&self) -> usize { self.x.len() }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0] * (b[1] * self.x[i]).exp() - self.y[i];
///         Ok(())
///     }
/// }
/// ```
pub trait Problem: Sync {
    /// The parameter space.
    type Manifold: Manifold;

    /// The parameter space of `x`.
    fn manifold(&self) -> &Self::Manifold;

    /// Number of residual blocks (measurement rows).
    fn num_blocks(&self) -> usize;

    /// Residuals per block; the same for every block.
    fn block_size(&self) -> usize;

    /// Residuals of block `block` at the ambient parameters `params`, written to `out`
    /// (`block_size()` values).
    ///
    /// Return [`EvalError::OutOfDomain`] where the model is undefined; non-finite values are
    /// caught by the caller.
    fn residual<D: Scalar>(
        &self,
        params: &[D],
        block: usize,
        out: &mut [D],
    ) -> Result<(), EvalError>;

    /// Whether [`Problem::jacobian`] is implemented.
    fn has_analytic_jacobian(&self) -> bool {
        false
    }

    /// Residuals and their Jacobian with respect to the tangent update at `x`: `jacobian` is
    /// `block_size() × tangent_size()`, row-major.
    fn jacobian(
        &self,
        x: &[f64],
        block: usize,
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError> {
        let _ = (x, block, residual, jacobian);
        Err(EvalError::NotProvided)
    }

    /// Whether [`Problem::normal_equations`] is implemented. Under
    /// [`LinearSolver::Auto`](crate::LinearSolver) such a problem is solved by Cholesky of its
    /// fused normal equations at every size.
    fn has_normal_equations(&self) -> bool {
        false
    }

    /// Optional fused fast path for the analytic Jacobian: accumulate `JᵀJ` (n × n, row-major,
    /// full, into `h`) and `Jᵀr` (into `g`) over the blocks in `blocks` at `x`, write each of
    /// those blocks' squared residual norm `‖r_i‖²` into `squared_norms` (one per block of the
    /// range, in order: the solver reports the row residuals from the last linearization
    /// instead of another pass), and return their cost `½Σ‖r_i‖²`, exploiting the model's
    /// structure (for a pose, `JᵀJ` does not depend on the rotation). `h` and `g` arrive
    /// zeroed. The solver may call it on several ranges at once from different threads
    /// ([`Options::threads`](crate::Options)) and add the results.
    ///
    /// `None` (the default) means: accumulate block by block from [`Problem::jacobian`]. Used
    /// only with [`JacobianSource::Analytic`](crate::JacobianSource) and the trivial loss; must
    /// equal the block-by-block result to rounding.
    fn normal_equations(
        &self,
        x: &[f64],
        blocks: std::ops::Range<usize>,
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Option<Result<f64, EvalError>> {
        let _ = (x, blocks, h, g, squared_norms);
        None
    }

    /// Total number of residuals.
    fn num_residuals(&self) -> usize {
        self.num_blocks() * self.block_size()
    }
}
