//! # nlls-solvers
//!
//! The core of nlls: a [`Problem`] trait of residual blocks over a [`Manifold`], three
//! Jacobian sources behind it ([`JacobianSource`]: the problem's analytic Jacobian, num-dual
//! dual numbers from one generic residual, central differences), and interchangeable solvers
//! on faer, [`GaussNewton`], [`LevenbergMarquardt`] (the damping adapted directly, as Ceres)
//! and [`TrustRegion`] (Moré's trust region, MINPACK's `lmder`), sharing [`Options`] and
//! [`Report`].
//!
//! A solver visits the residual blocks one at a time and either accumulates `JᵀJ`, `Jᵀr`
//! (Cholesky, for millions of rows) or stacks `[J | r]` for a QR factorization (accurate, for
//! small and ill-conditioned problems), as Ceres' `DENSE_NORMAL_CHOLESKY` and `DENSE_QR`.
//!
//! ```
//! use nlls_solvers::{Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
//!
//! /// Misra1a: y = b1 (1 − exp(−b2 x)).
//! struct Misra1a { x: Vec<f64>, y: Vec<f64>, space: Euclidean }
//!
//! impl Problem for Misra1a {
//!     type Manifold = Euclidean;
//!     fn manifold(&self) -> &Euclidean { &self.space }
//!     fn num_blocks(&self) -> usize { self.x.len() }
//!     fn block_size(&self) -> usize { 1 }
//!     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
//!         r[0] = D::from(self.y[i]) - b[0] * (-(-(b[1] * self.x[i])).exp() + 1.0);
//!         Ok(())
//!     }
//! }
//!
//! let x: Vec<f64> = (1..=10).map(|i| 50.0 * i as f64).collect();
//! let y: Vec<f64> = x.iter().map(|x| 240.0 * (1.0 - (-5.5e-4 * x).exp())).collect();
//! let problem = Misra1a { x, y, space: Euclidean::new(2) };
//! let solution = LevenbergMarquardt::default().solve(&problem, &[500.0, 1e-4]).unwrap();
//! assert!((solution.params[0] - 240.0).abs() < 1e-6);
//! println!("{}", solution.report);
//! ```

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]
// `!(a > b)` is written on purpose: it is also true when a or b is NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops mirror the matrix formulas they implement.
#![allow(clippy::needless_range_loop)]

// The layers, bottom to top: each folder uses only those before it in this list
// (`scripts/import_cycles.py --check` enforces it; docs/architecture.md explains each).
mod analysis;
pub mod blocks;
mod check;
mod core;
mod eval;
mod linalg;
mod solve;

pub use self::core::error::{BuildError, Error, EvalError};
pub use self::core::loss::Loss;
pub use self::core::manifold::{Component, Euclidean, Manifold, Repeat};
pub use self::core::observer::{Control, Observer};
pub use self::core::options::{Damping, JacobianSource, LinearSolver, Options, SparseOrdering};
pub use self::core::problem::Problem;
pub use self::core::quaternion::UnitQuaternion;
pub use self::core::report::{
    IterationRecord, MAX_ITERATIONS_GRADIENT_REDUCTION, Report, SolverEvent, Termination, Timings,
};
pub use self::core::rotation;
pub use self::core::scalar::{DualNum, Scalar};
pub use self::core::subset::Subset;
pub use analysis::block_conditioning::{BlockConditioning, NullDirection};
pub use analysis::block_covariance::BlockCovariance;
pub use analysis::chi2::{chi2_quantile, chi2_tail};
pub use analysis::dense::{Conditioning, Covariance, DENSE_ANALYSIS_MAX, RANK_TOLERANCE};
pub use analysis::design;
pub use analysis::outliers::{
    BlockSizes, OUTLIER_FAMILY_RATE, OUTLIER_SIGMAS, OutlierTest, outlier_test, outlier_threshold,
};
pub use blocks::{
    AutoDiff, BlockProblem, Cost, Numeric, ParameterBlockId, PlusJacobians, Residual,
    ResidualBlockId, Weight,
};
pub use check::blocks::check_block_jacobians;
pub use check::compare::{
    DISAGREEMENT_TOLERANCE, JacobianComparison, SourceComparison, Unknown, compare_block_jacobians,
    compare_jacobians,
};
pub use check::problem::{JacobianCheck, check_jacobians};
pub use eval::block_evaluator::ResidualBlockEvaluator;
pub use eval::jacobian::{BlockJacobian, Linearizer};
pub use solve::gauss_newton::GaussNewton;
pub use solve::levenberg_marquardt::LevenbergMarquardt;
pub use solve::method::{AnySolver, Method};
pub use solve::pull::{Pull, WithoutRows, pull};
pub use solve::solver::{Solution, Solver};
pub use solve::trust_region::TrustRegion;

/// The num-dual crate, for writing residuals with its types.
pub use num_dual;
