//! Problems of many parameter blocks, as in Ceres: residual blocks over subsets of them,
//! costs with analytic, dual-number or numeric Jacobians per block, and sparse and Schur
//! linear algebra on faer.
//!
//! Build a [`BlockProblem`], add parameter blocks on their manifolds and residual blocks over
//! them, and solve it with [`Solver::solve_blocks`](crate::Solver::solve_blocks) — the same
//! Gauss-Newton and Levenberg-Marquardt loops that solve a [`Problem`](crate::Problem). The
//! linear solver is chosen with [`Options::linear_solver`](crate::Options):
//!
//! | [`LinearSolver`](crate::LinearSolver) | for |
//! |---|---|
//! | `DenseQr`, `DenseNormalCholesky` | a few hundred unknowns |
//! | `SparseNormalCholesky` | many blocks, each residual touching few (a pose graph) |
//! | `DenseSchur` | many blocks eliminated, few left (views around shared intrinsics) |
//! | `SparseSchur` | bundle adjustment: points eliminated, many cameras left |
//! | `IterativeSchur` | bundle adjustment with dense camera graphs (community photo sets): conjugate gradients on the reduced system, never formed |
//!
//! `Auto` picks QR for small problems, a Schur complement when an independent set of blocks
//! (found as Ceres does, or given with [`BlockProblem::set_elimination_group`]) holds at least
//! half the unknowns — dense by the size of what is left, iterative when that is large and
//! nearly dense, sparse otherwise — and normal Cholesky otherwise; the
//! [`Report`](crate::Report) names the choice.
//!
//! ```
//! use nlls_solvers::{AutoDiff, BlockProblem, Euclidean, EvalError, LevenbergMarquardt, LinearSolver, Options, Residual, Scalar, Solver};
//!
//! /// Points p_k on a circle of unknown centre c and radius ρ: r = ‖p_k − c‖ − ρ, with each
//! /// point's angle θ_k a parameter block of its own: p_k = c + ρ (cos θ_k, sin θ_k).
//! struct OnCircle { seen: [f64; 2] }
//! impl Residual for OnCircle {
//!     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
//!         let (c, theta) = (b[0], b[1][0]);
//!         r[0] = c[0] + c[2] * theta.cos() - self.seen[0];
//!         r[1] = c[1] + c[2] * theta.sin() - self.seen[1];
//!         Ok(())
//!     }
//! }
//! for solver in [LinearSolver::DenseQr, LinearSolver::SparseNormalCholesky, LinearSolver::DenseSchur, LinearSolver::SparseSchur] {
//!     let mut problem = BlockProblem::new();
//!     let circle = problem.add_parameter_block(&[0.5, -0.5, 1.5], Euclidean::new(3)).unwrap();
//!     for k in 0..12 {
//!         let t = k as f64 * 0.5;
//!         let seen = [1.0 + 2.0 * t.cos(), -1.0 + 2.0 * t.sin()];
//!         let angle = problem.add_parameter_block(&[t + 0.1], Euclidean::new(1)).unwrap();
//!         problem.add_residual_block(AutoDiff::<_, 2, 4>::new(OnCircle { seen }), &[circle, angle]).unwrap();
//!     }
//!     let options = Options { linear_solver: solver, ..Options::default() };
//!     let solution = LevenbergMarquardt::new(options).solve_blocks(&mut problem).unwrap();
//!     assert_eq!(solution.report.linear_solver, solver.name());
//!     let c = problem.values(circle).unwrap();
//!     assert!((c[0] - 1.0).abs() < 1e-8 && (c[1] + 1.0).abs() < 1e-8 && (c[2] - 2.0).abs() < 1e-8);
//! }
//! ```

pub(crate) mod cost;
mod dyn_manifold;
pub(crate) mod layout;
pub(crate) mod problem;
pub(crate) mod reduced_covariance;

pub use cost::{AutoDiff, Cost, Numeric, PlusJacobians, Residual};
pub use problem::{BlockProblem, ParameterBlockId, ResidualBlockId, Weight};

// The parameter-block items of the layers above, at the paths they had before the crate was
// split into layers (the crate root is their canonical path).
pub use crate::analysis::block_conditioning::{BlockConditioning, NullDirection};
pub use crate::analysis::block_covariance::BlockCovariance;
pub use crate::analysis::dense::DENSE_ANALYSIS_MAX;
pub use crate::check::blocks::check_block_jacobians;
pub use crate::eval::block_evaluator::ResidualBlockEvaluator;
