//! The `Solver` trait, the solution it returns, and the machinery the three algorithms share
//! (the `Context` of a running solve: evaluating, accepting steps, stopping).

use crate::analysis::dense::{Conditioning, Covariance, analyze};
use crate::blocks::BlockProblem;
use crate::core::observer::Silent;
use crate::eval::pass::{Pass, make_pass};
use crate::linalg::dense::{LinearModel, Singular};
use crate::linalg::model::Model;
use crate::{
    Control, Error, EvalError, IterationRecord, Manifold, Observer, Options, Problem, Report,
    Termination, Timings,
};
use std::time::Instant;

/// The result of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The estimate (ambient coordinates).
    pub params: Vec<f64>,
    /// How the solve went.
    pub report: Report,
    /// Rank and conditioning of the column-scaled Jacobian at the estimate; `None` for a
    /// [`BlockProblem`] of more than [`DENSE_ANALYSIS_MAX`](crate::analysis::dense::DENSE_ANALYSIS_MAX)
    /// unknowns (ask [`BlockProblem::covariance`] for the blocks of interest).
    pub conditioning: Option<Conditioning>,
    /// `σ̂² (JᵀJ)⁻¹` in the tangent space (under a robust loss the sandwich of the
    /// M-estimate, see [`Covariance`]); `None` when rank-deficient or without redundancy, and
    /// for a [`BlockProblem`] with robust losses (its [`BlockProblem::covariance`] gives the
    /// sandwich).
    pub covariance: Option<Covariance>,
    /// Raw residual norm ‖r_i‖ of every block at the estimate.
    pub block_norms: Vec<f64>,
    /// Every block's norm with the fit's leverage removed, `√(r_iᵀ(I − H_ii)⁻¹r_i)` (`H_ii`
    /// the hat matrix's diagonal block), once [`studentize`](Self::studentize) has run: what
    /// the [`outlier_test`](Self::outlier_test) then tests. `None` before, for a
    /// [`BlockProblem`] and where the fit is rank-deficient; the test takes the raw norms
    /// then, which errs on the side of flagging fewer rows.
    pub studentized_norms: Option<Vec<f64>>,
    /// Residuals per block (the degrees of freedom of the outlier test).
    pub block_sizes: crate::BlockSizes,
}

impl Solution {
    /// The outlier test of the rows (blocks) at the family-wise false-positive rate
    /// [`OUTLIER_FAMILY_RATE`](crate::OUTLIER_FAMILY_RATE): see [`outlier_test`](crate::outlier_test).
    pub fn outlier_test(&self) -> crate::OutlierTest {
        crate::outlier_test(
            self.studentized_norms
                .as_deref()
                .unwrap_or(&self.block_norms),
            &self.block_sizes,
            crate::OUTLIER_FAMILY_RATE,
        )
    }

    /// Removes the leverage from the outlier test of a dense problem's solution: evaluates
    /// `problem` at the estimate once more (the normal matrix `H`, then every block's
    /// Jacobian) and keeps each block's `√(r_iᵀ(I − w_i J_i H⁻¹ J_iᵀ)⁻¹ r_i)` (`w_i` the
    /// loss's weight) in [`studentized_norms`](Self::studentized_norms).
    ///
    /// A fitted row's residual is smaller than its noise by `I − H_ii`, most at a row of
    /// high leverage (a point far from the others), where a gross error then hides. The pass
    /// costs about two evaluations of every row's Jacobian, more than a whole solve of a
    /// problem with fused normal equations, so a solve does not run it; the CLI does, for
    /// every fit. Leaves the norms raw (and returns `Ok`) where `H` is singular.
    ///
    /// ```
    /// use nlls_solvers::{Euclidean, EvalError, LevenbergMarquardt, Options, Problem, Scalar, Solver};
    /// /// y = a + b x at x = 0, 0.1, …, 1.9 and one far point at x = 20.
    /// struct Line(Vec<f64>, Euclidean);
    /// impl Problem for Line {
    ///     type Manifold = Euclidean;
    ///     fn manifold(&self) -> &Euclidean { &self.1 }
    ///     fn num_blocks(&self) -> usize { self.0.len() }
    ///     fn block_size(&self) -> usize { 1 }
    ///     fn residual<D: Scalar>(&self, p: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
    ///         let x = if i == 20 { 20.0 } else { i as f64 * 0.1 };
    ///         r[0] = p[0] + p[1] * x - self.0[i];
    ///         Ok(())
    ///     }
    /// }
    /// let y: Vec<f64> = (0..21).map(|i| if i % 2 == 0 { 0.01 } else { -0.01 }).collect();
    /// let line = Line(y, Euclidean::new(2));
    /// let mut s = LevenbergMarquardt::default().solve(&line, &[0.0, 0.0]).unwrap();
    /// s.studentize(&line, &Options::default()).unwrap();
    /// let z = s.studentized_norms.as_ref().unwrap();
    /// // The far point's residual is scaled up the most.
    /// assert!(z[20] / s.block_norms[20] > z[0] / s.block_norms[0]);
    /// ```
    pub fn studentize<P: Problem>(&mut self, problem: &P, options: &Options) -> Result<(), Error> {
        let n = problem.manifold().tangent_size();
        let blocks = problem.num_blocks();
        if blocks != self.block_norms.len() {
            return Err(Error::DimensionMismatch {
                what: "residual blocks",
                expected: self.block_norms.len(),
                found: blocks,
            });
        }
        let source = options.jacobian.resolve(problem)?;
        let mut pass = make_pass(problem, source, self.report.loss, options.threads);
        let at_solution =
            |e: EvalError| Error::LinearAlgebra(format!("cannot linearize at the solution: {e}"));
        let (mut h, mut g, mut out) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; blocks]);
        pass.normal_equations(&self.params, &mut h, &mut g, &mut out)
            .map_err(at_solution)?;
        let Some(hi) = crate::analysis::dense::positive_inverse(&h, n) else {
            self.studentized_norms = None;
            return Ok(());
        };
        let hi: Vec<f64> = (0..n * n).map(|k| hi[(k / n, k % n)]).collect();
        pass.studentized_norms(&self.params, &hi, &mut out)
            .map_err(at_solution)?;
        self.studentized_norms = Some(out);
        Ok(())
    }

    /// The rows the [`outlier_test`](Self::outlier_test) flags, largest first.
    pub fn outlier_rows(&self) -> Vec<usize> {
        self.outlier_test().rows
    }

    /// The share of `Σ‖r_i‖²` held by the [`outlier_rows`](Self::outlier_rows), in [0, 1]
    /// (0 without outliers or residuals). With plain least squares, a large share means those
    /// rows, not the others, set the estimate; in data with Gaussian noise alone it is a few
    /// percent.
    pub fn outlier_share(&self) -> f64 {
        let total: f64 = self.block_norms.iter().map(|v| v * v).sum();
        let held: f64 = self
            .outlier_rows()
            .iter()
            .map(|&i| self.block_norms[i].powi(2))
            .sum();
        if total > 0.0 { held / total } else { 0.0 }
    }

    /// √(Σ‖r_i‖²/n) over the blocks.
    pub fn rms_block_norm(&self) -> f64 {
        let n = self.block_norms.len().max(1) as f64;
        (self.block_norms.iter().map(|v| v * v).sum::<f64>() / n).sqrt()
    }
}

/// A nonlinear least-squares solver. [`GaussNewton`](crate::GaussNewton),
/// [`LevenbergMarquardt`](crate::LevenbergMarquardt) and [`TrustRegion`](crate::TrustRegion)
/// implement it with the same [`Options`] and [`Report`]; [`Method`](crate::Method) picks one
/// at run time.
pub trait Solver {
    /// Solves `problem` from `x0` (ambient coordinates).
    fn solve<P: Problem>(&self, problem: &P, x0: &[f64]) -> Result<Solution, Error> {
        self.solve_with_observer(problem, x0, &mut Silent)
    }

    /// Solves, calling `observer` after every iteration; it may stop the solve.
    fn solve_with_observer<P: Problem>(
        &self,
        problem: &P,
        x0: &[f64],
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error>;

    /// Solves a [`BlockProblem`] from the values its parameter blocks hold, and writes the
    /// estimate back into them. The solution's `params` are every block's ambient values in
    /// the order of addition, its `block_norms` one per residual block.
    fn solve_blocks(&self, problem: &mut BlockProblem) -> Result<Solution, Error> {
        self.solve_blocks_with_observer(problem, &mut Silent)
    }

    /// [`Solver::solve_blocks`], calling `observer` after every iteration.
    fn solve_blocks_with_observer(
        &self,
        problem: &mut BlockProblem,
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error>;
}

/// State of a running solve, shared by the iteration loops.
pub(crate) struct Context<'a> {
    pub(crate) pass: Box<dyn Pass + 'a>,
    pub(crate) model: Model,
    pub(crate) options: &'a Options,
    observer: &'a mut dyn Observer,
    pub(crate) x: Vec<f64>,
    pub(crate) x_trial: Vec<f64>,
    pub(crate) cost: f64,
    pub(crate) n: usize,
    pub(crate) m: usize,
    records: Vec<IterationRecord>,
    events: Vec<crate::SolverEvent>,
    start: Instant,
    last: Instant,
    timings: Timings,
    residual_evaluations: usize,
    jacobian_evaluations: usize,
    linearized_at_x: bool,
    /// Raw `‖r_i‖²` of every block at the last linearization.
    block_norms: Vec<f64>,
    /// Trial points linearized, not just costed, into spare buffers, so that an accepted step
    /// needs no second pass over the data; a rejected step leaves the model at `x` untouched.
    /// Fused normal equations: the fused pass costs about what a cost pass does (both stream
    /// the data once), so this halves the passes of a large solve. Block problems whose
    /// Jacobian is small ([`SPECULATIVE_BLOCK_MAX`]): the block Jacobians of the trial point,
    /// after a step was accepted that lowered the cost by more than a rounding-level fraction
    /// ([`SPECULATION_MIN_DECREASE`]). A rejected trial then costs a Jacobian instead of
    /// residuals, and the next trials are costed only until one is accepted.
    pub(crate) spare: Option<Spare>,
}

/// Block problems keep a spare linearization (residuals and block Jacobians) for trial points
/// up to this many Jacobian values (32 MB): beyond, its memory would count against the
/// solve's peak (bundle adjustment at scale), and the pass it saves is the cheaper one.
pub(crate) const SPECULATIVE_BLOCK_MAX: usize = 1 << 22;

/// A block problem's next trial is linearized in advance only after an accepted step that
/// lowered the cost by more than this fraction of it (see [`Context::spare`]).
const SPECULATION_MIN_DECREASE: f64 = 1e-8;

/// A linearization at `x_trial` (see [`Context::spare`]).
pub(crate) struct Spare {
    kind: SpareKind,
    block_norms: Vec<f64>,
    /// The buffers hold the linearization at the current `x_trial`.
    ready: bool,
}

/// What a [`Spare`] holds.
pub(crate) enum SpareKind {
    /// The fused normal equations of a dense model.
    Normal { h: Vec<f64>, g: Vec<f64> },
    /// The block Jacobians of a block model (its Schur products are made on acceptance), and
    /// whether the next trial is linearized (no trial was rejected since the last acceptance,
    /// and that one lowered the cost by more than [`SPECULATION_MIN_DECREASE`] of it).
    Blocks {
        lin: crate::eval::pass::Linearization,
        speculate: bool,
    },
}

impl Spare {
    /// Spare block Jacobians `lin` for a problem of `blocks` residual blocks.
    pub(crate) fn for_blocks(lin: crate::eval::pass::Linearization, blocks: usize) -> Self {
        Spare {
            kind: SpareKind::Blocks {
                lin,
                speculate: true,
            },
            block_norms: vec![0.0; blocks],
            ready: false,
        }
    }
}

impl Context<'_> {
    /// Relinearizes at the current `x`; returns the cost there.
    pub(crate) fn linearize(&mut self) -> Result<f64, EvalError> {
        let t = Instant::now();
        let r = self
            .model
            .linearize(self.pass.as_mut(), &self.x, &mut self.block_norms);
        self.timings.jacobian += t.elapsed();
        self.jacobian_evaluations += 1;
        self.linearized_at_x = r.is_ok();
        r
    }

    /// Residual norms and gradient at the current `x`, for the report (no step can be solved
    /// from it); returns the cost there.
    pub(crate) fn linearize_gradient(&mut self) -> Result<f64, EvalError> {
        let t = Instant::now();
        let r = self
            .model
            .linearize_gradient(self.pass.as_mut(), &self.x, &mut self.block_norms);
        self.timings.jacobian += t.elapsed();
        self.jacobian_evaluations += 1;
        self.linearized_at_x = false;
        r
    }

    /// Linearizes at `x` unless that is done already (an accepted speculative trial).
    pub(crate) fn ensure_linearized(&mut self) -> Result<f64, EvalError> {
        if self.linearized_at_x {
            Ok(self.cost)
        } else {
            self.linearize()
        }
    }

    /// Cost at `x ⊞ step` (kept in `x_trial`); `None` if the residual cannot be evaluated there.
    /// With [`Context::spare`] buffers the trial point is linearized as well.
    pub(crate) fn trial_cost(&mut self, step: &[f64]) -> Option<f64> {
        let t = Instant::now();
        self.pass.retract(&self.x, step, &mut self.x_trial);
        let c = match &mut self.spare {
            Some(Spare {
                kind: SpareKind::Normal { h, g },
                block_norms,
                ready,
            }) => {
                let c = self
                    .pass
                    .normal_equations(&self.x_trial, h, g, block_norms)
                    .ok();
                *ready = c.is_some();
                self.timings.jacobian += t.elapsed();
                self.jacobian_evaluations += 1;
                c
            }
            Some(Spare {
                kind: SpareKind::Blocks { lin, speculate },
                block_norms,
                ready,
            }) if *speculate && !*ready => {
                let c = self
                    .pass
                    .linearize_blocks(&self.x_trial, lin, block_norms)
                    .ok();
                *ready = c.is_some();
                // Until an acceptance, further trials are costed only.
                *speculate = false;
                self.timings.jacobian += t.elapsed();
                self.jacobian_evaluations += 1;
                c
            }
            _ => {
                self.drop_spare();
                let c = self.pass.cost(&self.x_trial).ok();
                self.timings.residual += t.elapsed();
                self.residual_evaluations += 1;
                c
            }
        };
        c.filter(|c| c.is_finite())
    }

    /// Forgets a speculative linearization (`x_trial` is about to change).
    fn drop_spare(&mut self) {
        if let Some(s) = &mut self.spare {
            s.ready = false;
        }
    }

    /// Raw residual vector at `x ⊞ step` into `out`.
    pub(crate) fn trial_residuals(&mut self, step: &[f64], out: &mut [f64]) -> bool {
        self.drop_spare();
        let t = Instant::now();
        self.pass.retract(&self.x, step, &mut self.x_trial);
        let ok = self.pass.residuals(&self.x_trial, out).is_ok();
        self.timings.residual += t.elapsed();
        self.residual_evaluations += 1;
        ok
    }

    /// Raw residual vector at `x` into `out`.
    pub(crate) fn residuals(&mut self, out: &mut [f64]) -> bool {
        let t = Instant::now();
        let ok = self.pass.residuals(&self.x, out).is_ok();
        self.timings.residual += t.elapsed();
        self.residual_evaluations += 1;
        ok
    }

    /// Makes `x_trial` (with its `cost`) the current point.
    pub(crate) fn accept(&mut self, cost: f64) {
        std::mem::swap(&mut self.x, &mut self.x_trial);
        let decrease = self.cost - cost;
        // A decrease this small means the cost is near its rounding floor, where trials are
        // rejected as often as not: the next is costed only.
        let speculate_next = decrease > SPECULATION_MIN_DECREASE * self.cost.abs();
        self.cost = cost;
        self.linearized_at_x = false;
        let Some(s) = self.spare.as_mut() else {
            return;
        };
        match (&mut s.kind, &mut self.model) {
            (SpareKind::Normal { h, g }, Model::Dense(model)) if s.ready => {
                std::mem::swap(&mut model.h, h);
                std::mem::swap(&mut model.g, g);
                std::mem::swap(&mut self.block_norms, &mut s.block_norms);
                self.linearized_at_x = true;
            }
            (SpareKind::Blocks { lin, .. }, Model::Blocks(model)) if s.ready => {
                let t = Instant::now();
                std::mem::swap(&mut model.lin, lin);
                std::mem::swap(&mut self.block_norms, &mut s.block_norms);
                model.accumulate();
                self.timings.jacobian += t.elapsed();
                self.linearized_at_x = true;
            }
            _ => {}
        }
        s.ready = false;
        if let SpareKind::Blocks { speculate, .. } = &mut s.kind {
            *speculate = speculate_next;
        }
    }

    /// Undoes the last [`Context::accept`].
    pub(crate) fn revert(&mut self, cost: f64) {
        std::mem::swap(&mut self.x, &mut self.x_trial);
        self.cost = cost;
        self.linearized_at_x = false;
        self.drop_spare();
    }

    /// Solves the damped step.
    pub(crate) fn solve_step(
        &mut self,
        mu: f64,
        d: &[f64],
        step: &mut [f64],
    ) -> Result<(), Singular> {
        let t = Instant::now();
        let r = self.model.solve(mu, d, step);
        if r.is_ok() {
            self.pass.project_step(&self.x, step);
        }
        self.timings.linear_solve += t.elapsed();
        r
    }

    /// Returns to `x` with cost `cost` and relinearizes there (for a restart).
    pub(crate) fn reset(&mut self, x: &[f64], cost: f64) {
        self.drop_spare();
        self.x.copy_from_slice(x);
        self.cost = cost;
        if self.linearize().is_err() {
            self.linearized_at_x = false;
        }
    }

    /// The unknowns that do not matter at the current point: the cost's sensitivity to a
    /// relative change of one, `‖J_k‖ · scale_k`, is below 1e-10 of the largest (`None` when
    /// the point cannot be linearized).
    pub(crate) fn negligible_parameters(&mut self) -> Option<Vec<bool>> {
        if !self.linearized_at_x && self.linearize().is_err() {
            return None;
        }
        let mut scale = vec![0.0; self.n];
        self.pass.tangent_scale(&self.x, &mut scale);
        let mut diag = vec![0.0; self.n];
        self.model.diagonal(&mut diag);
        let sens: Vec<f64> = (0..self.n)
            .map(|k| diag[k].max(0.0).sqrt() * scale[k])
            .collect();
        let max = sens.iter().copied().fold(0.0, f64::max);
        Some(sens.iter().map(|&s| s <= 1e-10 * max).collect())
    }

    pub(crate) fn gradient_max_norm(&self) -> f64 {
        self.model
            .gradient()
            .iter()
            .fold(0.0, |a, g| a.max(g.abs()))
    }

    pub(crate) fn x_norm(&self) -> f64 {
        self.x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    pub(crate) fn iterations(&self) -> usize {
        self.records.len()
    }

    /// Records a change of strategy and tells the observer.
    pub(crate) fn event(&mut self, event: crate::SolverEvent) {
        self.observer.event(&event);
        self.events.push(event);
    }

    /// Records one iteration and asks the observer.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn record(
        &mut self,
        cost_change: f64,
        gradient_max_norm: f64,
        step_norm: f64,
        damping: f64,
        gain_ratio: f64,
        accepted: bool,
    ) -> Control {
        let now = Instant::now();
        let rec = IterationRecord {
            iteration: self.records.len() + 1,
            cost: self.cost,
            cost_change,
            gradient_max_norm,
            step_norm,
            damping,
            gain_ratio,
            accepted,
            linear_iterations: self.model.linear_iterations(),
            iteration_time: now - self.last,
            total_time: now - self.start,
        };
        self.last = now;
        let control = self.observer.observe(&rec, &self.x);
        self.records.push(rec);
        control
    }
}

/// Validates, builds the pass, runs `iterate`, then analyses the solution.
pub(crate) fn run<P: Problem>(
    problem: &P,
    x0: &[f64],
    options: &Options,
    observer: &mut dyn Observer,
    solver: &'static str,
    iterate: impl FnOnce(&mut Context<'_>) -> Termination,
) -> Result<Solution, Error> {
    let start = Instant::now();
    options.validate()?;
    if options.linear_solver.needs_blocks() {
        return Err(Error::NeedsBlockProblem(options.linear_solver.name()));
    }
    let manifold = problem.manifold();
    let (a, n) = (manifold.ambient_size(), manifold.tangent_size());
    if x0.len() != a {
        return Err(Error::DimensionMismatch {
            what: "starting point",
            expected: a,
            found: x0.len(),
        });
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFiniteStart);
    }
    let m = problem.num_residuals();
    check_sizes(n, m)?;
    let source = options.jacobian.resolve(problem)?;
    let fused = source == crate::JacobianSource::Analytic
        && options.loss == crate::Loss::Trivial
        && problem.has_normal_equations();
    let kind = options.linear_solver.resolve(m, fused);
    let geodesic = options.geodesic_acceleration && options.loss == crate::Loss::Trivial;
    let mut ctx = new_context(
        make_pass(problem, source, options.loss, options.threads),
        Model::Dense(LinearModel::new(kind, m, n, geodesic)),
        options,
        observer,
        x0.to_vec(),
        n,
        m,
        problem.num_blocks(),
        start,
    );
    ctx.spare = (fused && kind != crate::LinearSolver::DenseQr).then(|| Spare {
        kind: SpareKind::Normal {
            h: vec![0.0; n * n],
            g: vec![0.0; n],
        },
        block_norms: vec![0.0; problem.num_blocks()],
        ready: false,
    });
    let info = RunInfo {
        solver,
        jacobian: source.name(),
        linear_solver: kind.name(),
        loss: options.loss,
        any_robust: options.loss != crate::Loss::Trivial,
        analysis_max: usize::MAX,
        block_sizes: crate::BlockSizes::Uniform(problem.block_size()),
    };
    drive(ctx, info, iterate)
}

/// Something to solve for, and at least as many residuals as unknowns.
pub(crate) fn check_sizes(n: usize, m: usize) -> Result<(), Error> {
    if n == 0 {
        return Err(Error::NoUnknowns);
    }
    if m < n {
        return Err(Error::NotEnoughData {
            residuals: m,
            unknowns: n,
        });
    }
    Ok(())
}

/// A solve's context at its start, without spare buffers.
#[allow(clippy::too_many_arguments)]
pub(crate) fn new_context<'a>(
    pass: Box<dyn Pass + 'a>,
    model: Model,
    options: &'a Options,
    observer: &'a mut dyn Observer,
    x0: Vec<f64>,
    n: usize,
    m: usize,
    blocks: usize,
    start: Instant,
) -> Context<'a> {
    Context {
        pass,
        model,
        options,
        observer,
        x_trial: x0.clone(),
        x: x0,
        cost: 0.0,
        n,
        m,
        records: Vec::new(),
        events: Vec::new(),
        start,
        last: start,
        timings: Timings::default(),
        residual_evaluations: 0,
        jacobian_evaluations: 0,
        linearized_at_x: false,
        block_norms: vec![0.0; blocks],
        spare: None,
    }
}

/// What a solve reports about itself, and how far its analysis goes.
pub(crate) struct RunInfo {
    pub(crate) solver: &'static str,
    pub(crate) jacobian: &'static str,
    pub(crate) linear_solver: &'static str,
    pub(crate) loss: crate::Loss,
    /// Whether any residual block has a robust loss (block problems can mix them).
    pub(crate) any_robust: bool,
    /// Beyond this many unknowns no dense analysis is made.
    pub(crate) analysis_max: usize,
    pub(crate) block_sizes: crate::BlockSizes,
}

/// Runs `iterate` from the context's start and analyses the solution.
pub(crate) fn drive(
    ctx: Context<'_>,
    info: RunInfo,
    iterate: impl FnOnce(&mut Context<'_>) -> Termination,
) -> Result<Solution, Error> {
    drive_keeping_model(ctx, info, iterate).map(|(solution, _)| solution)
}

/// As [`drive`], and the linear model when it holds the (undamped) linearization at the
/// solution, for analyses the solution does not carry.
pub(crate) fn drive_keeping_model(
    mut ctx: Context<'_>,
    info: RunInfo,
    iterate: impl FnOnce(&mut Context<'_>) -> Termination,
) -> Result<(Solution, Option<Model>), Error> {
    let RunInfo {
        solver,
        jacobian,
        linear_solver,
        loss,
        any_robust,
        analysis_max,
        block_sizes,
    } = info;
    let (n, m, start) = (ctx.n, ctx.m, ctx.start);
    ctx.cost = ctx.linearize().map_err(Error::InitialEvaluation)?;
    let initial_cost = ctx.cost;
    let initial_gradient_max_norm = ctx.gradient_max_norm();
    let termination = iterate(&mut ctx);
    // Analyse at the returned point: relinearize if the last accepted step moved it (beyond
    // the dense analysis, only the residual norms and the gradient are needed there).
    if !ctx.linearized_at_x {
        let at_solution =
            |e: EvalError| Error::LinearAlgebra(format!("cannot linearize at the solution: {e}"));
        if n > analysis_max {
            ctx.linearize_gradient().map_err(at_solution)?;
        } else {
            ctx.linearize().map_err(at_solution)?;
        }
    }
    let (conditioning, covariance) = match &ctx.model {
        _ if n > analysis_max => (None, None),
        Model::Dense(model) => {
            let (c, mut v) = analyze(model, n, m, ctx.cost);
            if loss != crate::Loss::Trivial && v.is_some() {
                // σ̂²(J̃ᵀJ̃)⁻¹ of the reweighted Jacobian is not the robust estimate's
                // covariance (too small for clean data, too large with outliers): the
                // sandwich is, from the raw blocks at the solution.
                let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * n]);
                v = match ctx.pass.robust_moments(&ctx.x, &mut a, &mut b) {
                    Ok(used) => crate::analysis::dense::sandwich(&a, &b, &model.h, n, used),
                    Err(_) => None,
                };
            }
            (Some(c), v)
        }
        Model::Blocks(model) if n <= crate::analysis::dense::DENSE_ANALYSIS_MAX => {
            let (c, v) = crate::analysis::dense::analyze_normal(
                &model.dense_normal_matrix(),
                n,
                m,
                ctx.cost,
            );
            // Under a robust loss σ̂²(J̃ᵀJ̃)⁻¹ is not the estimate's covariance: the
            // sandwich is BlockProblem::covariance's, which evaluates the raw blocks.
            let robust = loss != crate::Loss::Trivial || any_robust;
            (Some(c), if robust { None } else { v })
        }
        Model::Blocks(_) | Model::Iterative(_) => (None, None),
    };
    // The last linearization was at x: its squared block norms are the row residuals.
    let mut block_norms = std::mem::take(&mut ctx.block_norms);
    for v in &mut block_norms {
        *v = v.sqrt();
    }
    ctx.timings.total = start.elapsed();
    let report = Report {
        solver,
        jacobian,
        linear_solver,
        loss,
        termination,
        initial_cost,
        final_cost: ctx.cost,
        initial_gradient_max_norm,
        final_gradient_max_norm: ctx.gradient_max_norm(),
        iterations: ctx.records,
        events: ctx.events,
        residual_evaluations: ctx.residual_evaluations,
        jacobian_evaluations: ctx.jacobian_evaluations,
        num_residuals: m,
        num_parameters: n,
        timings: ctx.timings,
    };
    let model = ctx.linearized_at_x.then_some(ctx.model);
    let solution = Solution {
        params: ctx.x,
        report,
        conditioning,
        covariance,
        block_norms,
        studentized_norms: None,
        block_sizes,
    };
    Ok((solution, model))
}
