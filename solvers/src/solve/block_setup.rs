//! The set-up of a parameter-block solve: the layout, the linear solver `Auto` picks, the
//! evaluator and the model, then the algorithm's loop through [`drive_keeping_model`]; and
//! what the problem keeps of the final factorization for covariance queries.

use crate::BlockProblem;
use crate::analysis::dense::DENSE_ANALYSIS_MAX;
use crate::blocks::layout::Layout;
use crate::blocks::reduced_covariance::ReducedCovariance;
use crate::core::options::{Shape, auto};
use crate::eval::block_evaluator::BlockPass;
use crate::eval::pass::Linearization;
use crate::linalg::iterative_schur::IterativeSchur;
use crate::linalg::model::Model;
use crate::linalg::ordering;
use crate::linalg::schur::{SchurModel, Storage};
use crate::solve::solver::{
    Context, RunInfo, SPECULATIVE_BLOCK_MAX, Spare, drive_keeping_model, new_context,
};
use crate::{Error, JacobianSource, LinearSolver, Observer, Options, Solution, Termination};
use std::sync::Arc;
use std::time::Instant;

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
    // The independent set is found only if the choice needs it (not where `Auto` picks QR).
    let set = std::cell::OnceCell::new();
    let kind = match requested {
        LinearSolver::Auto => {
            let set = || set.get_or_init(eliminated);
            auto(&Shape::Blocks {
                n: layout.n,
                m: layout.m,
                eliminated: &|| set().iter().map(|&p| layout.tangent_size[p]).sum(),
                density: &|| ordering::reduced_density(layout, set()),
            })
        }
        other => other,
    };
    let schur = matches!(
        kind,
        LinearSolver::DenseSchur | LinearSolver::SparseSchur | LinearSolver::IterativeSchur
    );
    let eliminated = if schur {
        set.into_inner().unwrap_or_else(eliminated)
    } else {
        Vec::new()
    };
    (kind, eliminated)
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
    check_options(options)?;
    let layout = Arc::new(Layout::new(problem));
    let (n, m) = (layout.n, layout.m);
    crate::solve::solver::check_sizes(n, m)?;
    let (kind, eliminated) = choose(problem, &layout, options.linear_solver);
    let mut x0 = Vec::with_capacity(layout.ambient_size());
    for p in &problem.parameters {
        x0.extend_from_slice(&p.values);
    }
    let threads = options.threads;
    let model = new_model(kind, &layout, &eliminated, options)?;
    let blocks = problem.residuals.len();
    let any_robust = problem
        .residuals
        .iter()
        .any(|r| r.loss != crate::Loss::Trivial);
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
            jacobian: jacobian_name(problem),
            linear_solver: kind.name(),
            loss: common_loss(problem),
            any_robust,
            analysis_max: if problem.dense_analysis {
                DENSE_ANALYSIS_MAX
            } else {
                0
            },
            block_sizes: block_sizes(&layout),
        };
        drive_keeping_model(ctx, info, iterate)?
    };
    for (p, range) in problem.parameters.iter_mut().zip(&layout.ambient) {
        p.values.copy_from_slice(&solution.params[range.clone()]);
    }
    problem.reduced = if any_robust {
        None
    } else {
        kept_covariance(final_model, &layout, &solution)
    };
    Ok(solution)
}

/// The options a parameter-block problem refuses: its costs give the Jacobians and its
/// residual blocks the losses.
fn check_options(options: &Options) -> Result<(), Error> {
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
    Ok(())
}

/// The linear model of the chosen solver `kind` (never `Auto`), `eliminated` the blocks a
/// Schur complement eliminates.
fn new_model(
    kind: LinearSolver,
    layout: &Arc<Layout>,
    eliminated: &[usize],
    options: &Options,
) -> Result<Model, Error> {
    let threads = options.threads;
    let schur = |eliminated: &[usize], storage| {
        SchurModel::new(layout.clone(), eliminated, storage, threads).map_err(Error::LinearAlgebra)
    };
    Ok(match kind {
        LinearSolver::DenseQr | LinearSolver::DenseNormalCholesky => {
            Model::Dense(crate::linalg::dense::LinearModel::new(
                kind,
                layout.m,
                layout.n,
                options.geodesic_acceleration && kind == LinearSolver::DenseQr,
            ))
        }
        LinearSolver::SparseNormalCholesky => Model::Blocks(Box::new(schur(
            &[],
            Storage::Sparse(options.sparse_ordering),
        )?)),
        LinearSolver::DenseSchur => Model::Blocks(Box::new(schur(eliminated, Storage::Dense)?)),
        LinearSolver::SparseSchur => Model::Blocks(Box::new(schur(
            eliminated,
            Storage::Sparse(options.sparse_ordering),
        )?)),
        LinearSolver::IterativeSchur => Model::Iterative(Box::new(
            IterativeSchur::new(
                layout.clone(),
                eliminated,
                threads,
                options.eta,
                options.max_linear_iterations,
            )
            .map_err(Error::LinearAlgebra)?,
        )),
        LinearSolver::Auto => unreachable!("resolved by choose"),
    })
}

/// The rows of each residual block, for the outlier test.
fn block_sizes(layout: &Layout) -> crate::BlockSizes {
    let rows: Vec<usize> = (0..layout.num_residual_blocks())
        .map(|b| layout.rows(b).len())
        .collect();
    match rows.first() {
        Some(&b) if rows.iter().all(|&r| r == b) => crate::BlockSizes::Uniform(b),
        _ => crate::BlockSizes::Each(rows),
    }
}

/// Where the solution carries no covariance (and no residual block is robust: the caller
/// asks only then), the inverse kept by its Schur parts: the final linearization has it at
/// the cost of one more elimination, where [`BlockProblem::covariance`] would evaluate the
/// whole problem again for every call.
fn kept_covariance(
    final_model: Option<Model>,
    layout: &Layout,
    solution: &Solution,
) -> Option<ReducedCovariance> {
    match final_model {
        Some(Model::Blocks(mut model)) if solution.covariance.is_none() => {
            ReducedCovariance::from_model(&mut model, layout, solution.report.final_cost)
        }
        _ => None,
    }
}
