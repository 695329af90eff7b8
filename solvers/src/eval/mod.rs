//! Evaluating a problem: where Jacobians come from (analytic, dual numbers, central
//! differences), the [`Pass`](pass::Pass) over residual blocks that accumulates `JᵀJ`, `Jᵀr`
//! or stacks `[J | r]` (one for the one-block [`Problem`](crate::Problem), one for a
//! [`BlockProblem`](crate::BlockProblem)), the threads a pass runs on, and the small dense
//! block products that both passes and the Schur complement accumulate with.

pub(crate) mod block_evaluator;
pub(crate) mod jacobian;
pub(crate) mod kernels;
pub(crate) mod parallel;
pub(crate) mod pass;
