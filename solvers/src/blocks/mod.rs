//! Problems of many parameter blocks, as in Ceres: residual blocks over subsets of them,
//! costs with analytic, dual-number or numeric Jacobians per block, and sparse and Schur
//! linear algebra on faer.
//!
//! Build a [`BlockProblem`], add parameter blocks on their manifolds and residual blocks over
//! them, and solve it with [`Solver::solve_blocks`](crate::Solver::solve_blocks) — the same
//! Gauss-Newton and Levenberg-Marquardt loops that solve a [`Problem`](crate::Problem). The
//! linear solver is chosen with [`Options::linear_solver`](crate::Options):
//!
//! | [`LinearSolver`] | for |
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

pub(crate) mod check;
mod conditioning;
mod cost;
mod covariance;
mod dissection;
mod dyn_manifold;
pub(crate) mod evaluate;
mod iterative_schur;
mod kernels;
mod layout;
mod ordering;
mod parallel;
mod problem;
mod reduced_covariance;
mod schur;
mod sparse_llt;

pub use check::check_block_jacobians;
pub use conditioning::{BlockConditioning, NullDirection};
pub use cost::{AutoDiff, Cost, Numeric, PlusJacobians, Residual};
pub use covariance::BlockCovariance;
pub use evaluate::ResidualBlockEvaluator;
pub(crate) use iterative_schur::IterativeSchur;
pub use problem::{BlockProblem, ParameterBlockId, ResidualBlockId, Weight};
pub(crate) use schur::SchurModel;
use schur::Storage;

use crate::model::Model;
use crate::pass::Linearization;
use crate::solver::{
    Context, RunInfo, SPECULATIVE_BLOCK_MAX, Spare, drive_keeping_model, new_context,
};
use crate::{Error, JacobianSource, LinearSolver, Observer, Options, Solution, Termination};
use evaluate::BlockPass;
use layout::Layout;
use reduced_covariance::ReducedCovariance;
use std::sync::Arc;
use std::time::Instant;

pub use crate::analysis::DENSE_ANALYSIS_MAX;

/// Under `Auto`, problems up to this many unknowns and 1024 residuals use dense QR.
const AUTO_QR_MAX_UNKNOWNS: usize = 64;
/// Under `Auto`, a reduced (or whole) system up to this size is factored densely.
const AUTO_DENSE_MAX: usize = 1000;
/// Under `Auto`, a reduced system beyond [`AUTO_DENSE_MAX`] with at least this share of its
/// blocks nonzero is solved by conjugate gradients: its factor would be dense (1000 cameras
/// round one plaza, 9000 unknowns: 324 MB and 2.4·10¹¹ flops per factorization, where a
/// product with the implicit system costs one pass over the Jacobian); sparser ones (cameras
/// along a street, a ring) are factored, where conjugate gradients need hundreds of steps.
const AUTO_ITERATIVE_DENSITY: f64 = 0.3;

/// The Jacobian source of a problem's costs: one name, or `mixed`.
fn jacobian_name(problem: &BlockProblem) -> &'static str {
    let mut sources = problem.residuals.iter().map(|r| r.cost.jacobian_source());
    let first = sources.next().unwrap_or(JacobianSource::Analytic);
    if sources.all(|s| s == first) {
        first.name()
    } else {
        "mixed"
    }
}

/// The loss every residual block has, or the trivial loss when they differ.
fn common_loss(problem: &BlockProblem) -> crate::Loss {
    let mut losses = problem.residuals.iter().map(|r| r.loss);
    let first = losses.next().unwrap_or(crate::Loss::Trivial);
    if losses.all(|l| l == first) {
        first
    } else {
        crate::Loss::Trivial
    }
}

/// The concrete linear solver and the eliminated blocks for `problem`.
fn choose(
    problem: &BlockProblem,
    layout: &Layout,
    requested: LinearSolver,
) -> (LinearSolver, Vec<usize>) {
    let eliminated = || match &problem.elimination {
        Some(group) => group
            .iter()
            .copied()
            .filter(|&p| layout.tangent[p].is_some())
            .collect(),
        None => ordering::independent_set(layout),
    };
    match requested {
        LinearSolver::DenseSchur | LinearSolver::SparseSchur | LinearSolver::IterativeSchur => {
            (requested, eliminated())
        }
        LinearSolver::Auto => {
            let (n, m) = (layout.n, layout.m);
            if n <= AUTO_QR_MAX_UNKNOWNS && m <= LinearSolver::AUTO_QR_MAX_RESIDUALS {
                return (LinearSolver::DenseQr, Vec::new());
            }
            let e = eliminated();
            let ne: usize = e.iter().map(|&p| layout.tangent_size[p]).sum();
            if 2 * ne >= n {
                let kind = if n - ne <= AUTO_DENSE_MAX {
                    LinearSolver::DenseSchur
                } else if ordering::reduced_density(layout, &e) >= AUTO_ITERATIVE_DENSITY {
                    LinearSolver::IterativeSchur
                } else {
                    LinearSolver::SparseSchur
                };
                (kind, e)
            } else if n <= AUTO_DENSE_MAX {
                (LinearSolver::DenseNormalCholesky, Vec::new())
            } else {
                (LinearSolver::SparseNormalCholesky, Vec::new())
            }
        }
        other => (other, Vec::new()),
    }
}

/// Validates `problem`, runs `iterate` on it and writes the estimate back.
pub(crate) fn solve(
    problem: &mut BlockProblem,
    options: &Options,
    observer: &mut dyn Observer,
    solver: &'static str,
    iterate: impl FnOnce(&mut Context<'_>) -> Termination,
) -> Result<Solution, Error> {
    let start = Instant::now();
    options.validate()?;
    if options.jacobian != JacobianSource::Auto {
        return Err(Error::InvalidOptions(format!(
            "a BlockProblem takes its Jacobians from its costs (AutoDiff, Numeric or analytic); \
             Options::jacobian must be Auto, got {}",
            options.jacobian.name()
        )));
    }
    if options.loss != crate::Loss::Trivial {
        return Err(Error::InvalidOptions(
            "a BlockProblem sets a loss per residual block (BlockProblem::set_loss); \
             Options::loss must be Trivial"
                .into(),
        ));
    }
    let layout = Arc::new(Layout::new(problem));
    let (n, m) = (layout.n, layout.m);
    crate::solver::check_sizes(n, m)?;
    let (kind, eliminated) = choose(problem, &layout, options.linear_solver);
    let mut x0 = Vec::with_capacity(layout.ambient_size());
    for p in &problem.parameters {
        x0.extend_from_slice(&p.values);
    }
    let threads = options.threads;
    let geodesic = options.geodesic_acceleration;
    let model = match kind {
        LinearSolver::DenseQr | LinearSolver::DenseNormalCholesky => Model::Dense(
            crate::linear::LinearModel::new(kind, m, n, geodesic && kind == LinearSolver::DenseQr),
        ),
        LinearSolver::SparseNormalCholesky => Model::Blocks(Box::new(
            SchurModel::new(
                layout.clone(),
                &[],
                Storage::Sparse(options.sparse_ordering),
                threads,
            )
            .map_err(Error::LinearAlgebra)?,
        )),
        LinearSolver::DenseSchur | LinearSolver::SparseSchur => Model::Blocks(Box::new(
            SchurModel::new(
                layout.clone(),
                &eliminated,
                if kind == LinearSolver::SparseSchur {
                    Storage::Sparse(options.sparse_ordering)
                } else {
                    Storage::Dense
                },
                threads,
            )
            .map_err(Error::LinearAlgebra)?,
        )),
        LinearSolver::IterativeSchur => Model::Iterative(Box::new(
            IterativeSchur::new(
                layout.clone(),
                &eliminated,
                threads,
                options.eta,
                options.max_linear_iterations,
            )
            .map_err(Error::LinearAlgebra)?,
        )),
        LinearSolver::Auto => unreachable!("resolved above"),
    };
    let jacobian = jacobian_name(problem);
    let rows: Vec<usize> = (0..layout.num_residual_blocks())
        .map(|b| layout.rows(b).len())
        .collect();
    let sizes = match rows.first() {
        Some(&b) if rows.iter().all(|&r| r == b) => crate::BlockSizes::Uniform(b),
        _ => crate::BlockSizes::Each(rows),
    };
    let blocks = problem.residuals.len();
    let (solution, final_model) = {
        let pass = Box::new(BlockPass::new(problem, layout.clone(), threads));
        let mut ctx = new_context(pass, model, options, observer, x0, n, m, blocks, start);
        if let Model::Blocks(model) = &ctx.model {
            if model.lin.jacobian.len() <= SPECULATIVE_BLOCK_MAX {
                ctx.spare = Some(Spare::for_blocks(
                    Linearization::new(&layout, threads),
                    blocks,
                ));
            }
        }
        let info = RunInfo {
            solver,
            jacobian,
            linear_solver: kind.name(),
            loss: common_loss(problem),
            any_robust: problem
                .residuals
                .iter()
                .any(|r| r.loss != crate::Loss::Trivial),
            analysis_max: if problem.dense_analysis {
                DENSE_ANALYSIS_MAX
            } else {
                0
            },
            block_sizes: sizes,
        };
        drive_keeping_model(ctx, info, iterate)?
    };
    for (p, range) in problem.parameters.iter_mut().zip(&layout.ambient) {
        p.values.copy_from_slice(&solution.params[range.clone()]);
    }
    // Where the solution carries no covariance, keep the inverse by its Schur parts: the
    // final linearization has it at the cost of one more elimination, where
    // BlockProblem::covariance would evaluate the whole problem again for every call.
    problem.reduced = match final_model {
        Some(Model::Blocks(mut model))
            if solution.covariance.is_none()
                && problem
                    .residuals
                    .iter()
                    .all(|r| r.loss == crate::Loss::Trivial) =>
        {
            ReducedCovariance::from_model(&mut model, &layout, solution.report.final_cost)
        }
        _ => None,
    };
    Ok(solution)
}
