//! Two block problems of the same structure compared residual block by residual block: a
//! hand-derived Jacobian against dual numbers, as [`check_jacobians`](crate::check_jacobians)
//! does for the one-block [`Problem`](crate::Problem) trait.

use crate::blocks::problem::BlockProblem;
use crate::eval::block_evaluator::BlockEvaluator;
use crate::{Error, JacobianCheck};

/// Evaluates every residual block of `a` and `b` (the same parameter blocks and values, the
/// same residual blocks over them, different costs: analytic in one, [`AutoDiff`](crate::AutoDiff)
/// in the other) at their current values and reports the worst Jacobian entry.
///
/// Errors are relative to the largest magnitude of the same unknown's column over all residual
/// blocks (as [`check_jacobians`](crate::check_jacobians)); `worst` is (residual block, row in
/// the block, column in the block's Jacobian). Columns of blocks held constant are compared
/// too. Weights are applied, losses are not.
///
/// ```
/// use nlls_solvers::{check_block_jacobians, AutoDiff, BlockProblem, Euclidean, EvalError, Numeric, Residual, Scalar};
/// struct Product;
/// impl Residual for Product {
///     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0][0] * b[1][0].sin();
///         Ok(())
///     }
/// }
/// let build = |dual: bool| {
///     let mut p = BlockProblem::new();
///     let x = p.add_parameter_block(&[2.0], Euclidean::new(1)).unwrap();
///     let y = p.add_parameter_block(&[0.3], Euclidean::new(1)).unwrap();
///     if dual {
///         p.add_residual_block(AutoDiff::<_, 1, 2>::new(Product), &[x, y]).unwrap();
///     } else {
///         p.add_residual_block(Numeric::<_, 1>::new(Product), &[x, y]).unwrap();
///     }
///     p
/// };
/// let check = check_block_jacobians(&build(true), &build(false)).unwrap();
/// assert!(check.max_relative_error < 1e-8);
/// ```
pub fn check_block_jacobians(a: &BlockProblem, b: &BlockProblem) -> Result<JacobianCheck, Error> {
    same_structure(a, b)?;
    let (ea, eb) = (BlockEvaluator::new(a), BlockEvaluator::new(b));
    let layout = ea.layout();
    // The first scale slot of every parameter block, constant ones included.
    let (first, total) = layout.tangent_starts();
    let slot = |block: usize, col: usize| {
        let (p, k) = layout.column_owner(block, col);
        first[p] + k
    };
    let (mut ra, mut rb, mut ja, mut jb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut scale = vec![0.0f64; total];
    let mut check = JacobianCheck::new();
    // Two passes, so that the Jacobians are never all held at once: the column scales, then
    // the errors.
    for pass in 0..2 {
        for block in 0..layout.num_residual_blocks() {
            let (rows, cols) = (layout.rows(block).len(), layout.columns(block));
            for v in [&mut ra, &mut rb] {
                v.clear();
                v.resize(rows, 0.0);
            }
            for v in [&mut ja, &mut jb] {
                v.clear();
                v.resize(rows * cols, 0.0);
            }
            ea.linearize(block, &mut ra, &mut ja)
                .map_err(Error::InitialEvaluation)?;
            eb.linearize(block, &mut rb, &mut jb)
                .map_err(Error::InitialEvaluation)?;
            for (k, (&p, &q)) in ja.iter().zip(&jb).enumerate() {
                let s = slot(block, k % cols);
                if pass == 0 {
                    scale[s] = scale[s].max(p.abs()).max(q.abs());
                    continue;
                }
                check.compare((block, k / cols, k % cols), (p, q), scale[s]);
            }
            if pass == 1 {
                for (p, q) in ra.iter().zip(&rb) {
                    check.max_residual_difference =
                        check.max_residual_difference.max((p - q).abs());
                }
            }
        }
    }
    Ok(check)
}

/// The two problems have the same parameter blocks (sizes and values) and the same residual
/// blocks over them.
pub(crate) fn same_structure(a: &BlockProblem, b: &BlockProblem) -> Result<(), Error> {
    let differ = |what: &str| {
        Err(Error::InvalidOptions(format!(
            "check_block_jacobians compares two problems of the same structure: {what} differ"
        )))
    };
    if a.parameters.len() != b.parameters.len() {
        return differ("the numbers of parameter blocks");
    }
    for (p, q) in a.parameters.iter().zip(&b.parameters) {
        if p.manifold.tangent_size() != q.manifold.tangent_size() || p.values != q.values {
            return differ("parameter blocks (tangent sizes or values)");
        }
    }
    if a.residuals.len() != b.residuals.len() {
        return differ("the numbers of residual blocks");
    }
    for (r, s) in a.residuals.iter().zip(&b.residuals) {
        if !a.params_of(r).eq(b.params_of(s)) || r.cost.num_residuals() != s.cost.num_residuals() {
            return differ("residual blocks (parameter lists or sizes)");
        }
    }
    Ok(())
}
