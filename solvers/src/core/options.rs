//! Options shared by every solver.

use crate::{Error, Loss, Problem};

/// How the Jacobian is computed; chosen per solve at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JacobianSource {
    /// The analytic Jacobian where the problem has one, dual numbers otherwise.
    #[default]
    Auto,
    /// The problem's own [`Problem::jacobian`].
    Analytic,
    /// Forward-mode dual numbers through the generic residual.
    AutoDiff,
    /// Central differences of the residual (step ∛ε · scale per tangent coordinate).
    Numeric,
}

impl JacobianSource {
    /// The concrete source for `problem` (never `Auto`); an error if `Analytic` is requested
    /// from a problem without one.
    pub fn resolve<P: Problem>(self, problem: &P) -> Result<JacobianSource, Error> {
        match self {
            JacobianSource::Auto if problem.has_analytic_jacobian() => Ok(JacobianSource::Analytic),
            JacobianSource::Auto => Ok(JacobianSource::AutoDiff),
            JacobianSource::Analytic if !problem.has_analytic_jacobian() => {
                Err(Error::NoAnalyticJacobian)
            }
            other => Ok(other),
        }
    }

    /// Lower-case name: `analytic`, `autodiff`, `numeric` or `auto`.
    pub fn name(&self) -> &'static str {
        match self {
            JacobianSource::Auto => "auto",
            JacobianSource::Analytic => "analytic",
            JacobianSource::AutoDiff => "autodiff",
            JacobianSource::Numeric => "numeric",
        }
    }
}

/// The fill-reducing ordering of the sparse Cholesky factorizations (Ceres'
/// `linear_solver_ordering_type`): found once per solve, on the pattern of the system it
/// factors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SparseOrdering {
    /// Both analysed, the one whose factorization needs fewer flops kept: the symbolic
    /// analyses cost a fraction of one numeric factorization, which every iteration repeats.
    /// On pose graphs AMD wins up to a few thousand poses and on a garage's dense laps, nested
    /// dissection on large meshes (a sphere of 10 000 poses).
    #[default]
    Auto,
    /// Approximate minimum degree on the scalar pattern (faer's AMD; SuiteSparse's default).
    Amd,
    /// Nested dissection on the block graph, each parameter block's coordinates kept together
    /// (level-set separators; Ceres' `NESDIS` uses METIS).
    NestedDissection,
}

impl SparseOrdering {
    /// `auto`, `amd` or `nesdis`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Amd => "amd",
            Self::NestedDissection => "nesdis",
        }
    }
}

/// How the linearized step is solved (Ceres' `DENSE_QR` / `DENSE_NORMAL_CHOLESKY`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearSolver {
    /// Cholesky when the problem has a fused normal-equation path (and the analytic Jacobian
    /// and trivial loss are in use); otherwise QR for up to
    /// [`LinearSolver::AUTO_QR_MAX_RESIDUALS`] residuals, Cholesky beyond.
    #[default]
    Auto,
    /// Householder QR of the Jacobian with column pivoting (`J P = Q R`, MINPACK's `qrfac`),
    /// then `Qᵀr`: accurate to the conditioning of `J`; stores the `m × (n+1)` matrix `[J | r]`.
    DenseQr,
    /// Cholesky of the normal equations `JᵀJ`, accumulated block by block: fast, memory
    /// independent of the number of rows; squares the condition number.
    DenseNormalCholesky,
    /// [`BlockProblem`](crate::BlockProblem) only: sparse Cholesky of `JᵀJ` on its block
    /// pattern (faer's supernodal or simplicial LLᵀ, AMD ordering, the symbolic factorization
    /// computed once per solve).
    SparseNormalCholesky,
    /// [`BlockProblem`](crate::BlockProblem) only: eliminate an independent set of parameter
    /// blocks (points, view poses) by the Schur complement; the reduced system is dense.
    DenseSchur,
    /// As [`LinearSolver::DenseSchur`] with the reduced system in sparse Cholesky.
    SparseSchur,
    /// [`BlockProblem`](crate::BlockProblem) only: eliminate as the Schur solvers do, then
    /// solve the reduced system by conjugate gradients with the block-diagonal (Schur–Jacobi)
    /// preconditioner, applying it through the Jacobian without forming it (Ceres'
    /// `ITERATIVE_SCHUR`). Memory grows with the residuals only; the step is inexact,
    /// stopped by [`Options::eta`]. For bundle adjustment with dense camera graphs, where the
    /// reduced system's factor would not fit.
    IterativeSchur,
}

impl LinearSolver {
    /// Problems with at most this many residuals use QR under `Auto`. Enough for every NIST
    /// StRD problem (≤ 250 residuals), where QR's accuracy on ill-conditioned Jacobians
    /// matters; beyond it faer's Householder QR of the stacked `[J | r]` dominates the solve
    /// (hand-eye ver.2, 1000 poses with dual numbers: 4.2 ms with QR, 0.84 ms with Cholesky).
    pub const AUTO_QR_MAX_RESIDUALS: usize = 1024;

    /// Whether the solver needs a [`BlockProblem`](crate::BlockProblem).
    pub fn needs_blocks(&self) -> bool {
        matches!(
            self,
            LinearSolver::SparseNormalCholesky
                | LinearSolver::DenseSchur
                | LinearSolver::SparseSchur
                | LinearSolver::IterativeSchur
        )
    }

    /// The concrete solver for `m` residuals (never `Auto`); `fused` says that the problem's
    /// fused normal equations will be used.
    pub fn resolve(self, m: usize, fused: bool) -> LinearSolver {
        match self {
            LinearSolver::Auto => auto(&Shape::Dense { m, fused }),
            other => other,
        }
    }

    /// `auto`, `qr`, `cholesky`, `sparse-cholesky`, `dense-schur`, `sparse-schur` or
    /// `iterative-schur`.
    pub fn name(&self) -> &'static str {
        match self {
            LinearSolver::Auto => "auto",
            LinearSolver::DenseQr => "qr",
            LinearSolver::DenseNormalCholesky => "cholesky",
            LinearSolver::SparseNormalCholesky => "sparse-cholesky",
            LinearSolver::DenseSchur => "dense-schur",
            LinearSolver::SparseSchur => "sparse-schur",
            LinearSolver::IterativeSchur => "iterative-schur",
        }
    }
}

/// What the `Auto` choice of linear solver reads of a problem.
pub(crate) enum Shape<'a> {
    /// A one-block [`Problem`](crate::Problem) of `m` residuals; `fused`: its own normal
    /// equations will be used.
    Dense { m: usize, fused: bool },
    /// A [`BlockProblem`](crate::BlockProblem) of `n` unknowns and `m` residuals: `eliminated`
    /// gives the unknowns its independent set of blocks holds, `density` the share of the
    /// reduced system's blocks that are nonzero (each computed only when asked).
    Blocks {
        n: usize,
        m: usize,
        eliminated: &'a dyn Fn() -> usize,
        density: &'a dyn Fn() -> f64,
    },
}

/// Under `Auto`, block problems up to this many unknowns (and
/// [`LinearSolver::AUTO_QR_MAX_RESIDUALS`] residuals) use dense QR.
const AUTO_QR_MAX_UNKNOWNS: usize = 64;
/// Under `Auto`, a reduced (or whole) block system up to this size is factored densely.
const AUTO_DENSE_MAX: usize = 1000;
/// Under `Auto`, a reduced system beyond [`AUTO_DENSE_MAX`] with at least this share of its
/// blocks nonzero is solved by conjugate gradients: its factor would be dense (1000 cameras
/// round one plaza, 9000 unknowns: 324 MB and 2.4·10¹¹ flops per factorization, where a
/// product with the implicit system costs one pass over the Jacobian); sparser ones (cameras
/// along a street, a ring) are factored, where conjugate gradients need hundreds of steps.
const AUTO_ITERATIVE_DENSITY: f64 = 0.3;

/// The linear solver `Auto` stands for, for both kinds of problem: QR while it is cheap (its
/// accuracy matters on ill-conditioned Jacobians), a Schur complement when an independent set
/// of blocks holds at least half the unknowns (dense by the size of what is left, iterative
/// when that is large and nearly dense, sparse otherwise), else normal Cholesky, dense or
/// sparse by size.
pub(crate) fn auto(shape: &Shape<'_>) -> LinearSolver {
    match *shape {
        Shape::Dense { fused: true, .. } => LinearSolver::DenseNormalCholesky,
        Shape::Dense { m, .. } if m <= LinearSolver::AUTO_QR_MAX_RESIDUALS => LinearSolver::DenseQr,
        Shape::Dense { .. } => LinearSolver::DenseNormalCholesky,
        Shape::Blocks { n, m, .. }
            if n <= AUTO_QR_MAX_UNKNOWNS && m <= LinearSolver::AUTO_QR_MAX_RESIDUALS =>
        {
            LinearSolver::DenseQr
        }
        Shape::Blocks {
            n,
            eliminated,
            density,
            ..
        } if 2 * eliminated() >= n => {
            if n - eliminated() <= AUTO_DENSE_MAX {
                LinearSolver::DenseSchur
            } else if density() >= AUTO_ITERATIVE_DENSITY {
                LinearSolver::IterativeSchur
            } else {
                LinearSolver::SparseSchur
            }
        }
        Shape::Blocks { n, .. } if n <= AUTO_DENSE_MAX => LinearSolver::DenseNormalCholesky,
        Shape::Blocks { .. } => LinearSolver::SparseNormalCholesky,
    }
}

/// How Levenberg-Marquardt scales its damping: the step solves `(JᵀJ + μD) δ = −Jᵀr`.
///
/// Measured on the 70 Moré–Garbow–Hillstrom cases from x0 and 10·x0 (`cargo test --release
/// --test mgh -- --nocapture`) and the 54 NIST StRD cases (`--test nist`): a known minimum on
/// 60 / 65 / 67 MGH cases for `Jacobian` / `RunningMax` / `Auto` (MINPACK's `lmder` 64), and
/// LRE ≥ 6 on 54 / 52 / 54 NIST cases. `Auto` is the default: it is `Jacobian` wherever that
/// converges briskly (every NIST case: the same iterations), and `RunningMax` where
/// `Jacobian` creeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Damping {
    /// `D = diag(JᵀJ)` at the current point, clamped to [1e-6, 1e32] after Jacobi scaling:
    /// Ceres' choice. Adapts to each point, so a column that shrinks near the minimum is
    /// damped less there; but on problems such as Penalty I and II, whose curvature along the
    /// valley changes by orders of magnitude, it creeps (Penalty I n = 4: f = 3.95 after
    /// 10 000 iterations, f* = 2.25e-5), as Ceres does.
    Jacobian,
    /// `D` = the running maximum of `diag(JᵀJ)` over the accepted points: MINPACK's `lmder`
    /// (mode 1). A direction whose column once was large stays damped, which keeps
    /// Penalty I from creeping (30 iterations); but it misses NIST MGH10 and MGH17 from start
    /// 1, which `Jacobian` solves.
    RunningMax,
    /// `Jacobian` until the solve makes slow progress — over 20 iterations the cost falls by
    /// less than half while μ > 1 — then `RunningMax` (with the maximum over the whole solve)
    /// to the end. The switch is a [`SolverEvent::DampingSwitched`](crate::SolverEvent) in
    /// the report.
    #[default]
    Auto,
}

impl Damping {
    /// `jacobian`, `running-max` or `auto`.
    pub fn name(&self) -> &'static str {
        match self {
            Damping::Jacobian => "jacobian",
            Damping::RunningMax => "running-max",
            Damping::Auto => "auto",
        }
    }

    /// The damping named `name` (see [`Damping::name`]).
    ///
    /// ```
    /// use nlls_solvers::Damping;
    /// assert_eq!(Damping::from_name("running-max"), Some(Damping::RunningMax));
    /// assert_eq!(Damping::from_name("minpack"), None);
    /// ```
    pub fn from_name(name: &str) -> Option<Self> {
        [Damping::Jacobian, Damping::RunningMax, Damping::Auto]
            .into_iter()
            .find(|d| d.name() == name)
    }
}

/// Options of a solve; the same for Gauss-Newton and Levenberg-Marquardt.
///
/// Tolerances follow Ceres' definitions:
/// - function: stop when `|Δcost| / cost ≤ function_tolerance` after an accepted step;
/// - gradient: stop when `‖Jᵀr‖∞ ≤ gradient_tolerance`;
/// - parameter: stop when `‖δ‖ ≤ parameter_tolerance · (‖x‖ + parameter_tolerance)`.
///
/// ```
/// use nlls_solvers::Options;
/// let o = Options { max_iterations: 500, ..Options::default() };
/// assert!(o.validate().is_ok());
/// assert!(Options { function_tolerance: -1.0, ..o }.validate().is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Maximum number of iterations (accepted and rejected steps). Default 100.
    pub max_iterations: usize,
    /// Relative cost-change tolerance. Default 1e-10.
    pub function_tolerance: f64,
    /// Gradient max-norm tolerance. Default 1e-12.
    pub gradient_tolerance: f64,
    /// Relative step-size tolerance. Default 1e-10.
    pub parameter_tolerance: f64,
    /// Jacobian source. Default [`JacobianSource::Auto`].
    pub jacobian: JacobianSource,
    /// Linear solver. Default [`LinearSolver::Auto`].
    pub linear_solver: LinearSolver,
    /// Robust loss per residual block. Default [`Loss::Trivial`].
    pub loss: Loss,
    /// Levenberg-Marquardt: initial damping μ relative to the scaled `diag(JᵀJ)` (Ceres: 1 / initial trust-region radius). Default 1e-4.
    pub initial_damping: f64,
    /// Levenberg-Marquardt: how the damping is scaled. Default [`Damping::Auto`].
    pub damping: Damping,
    /// Levenberg-Marquardt: when a run converges where the cost no longer depends on some
    /// parameter (it ran off onto a plateau), retry once from the start with geodesic acceleration and keep the lower
    /// cost. Applies with the QR linear solver and the trivial loss. Default on.
    pub geodesic_acceleration: bool,
    /// Threads for the passes over the blocks (the linearizations, fused or block by block,
    /// and the cost). On the one-block [`Problem`](crate::Problem) trait the blocks are split
    /// into contiguous ranges, one per thread, and the partial sums added in order, so a given
    /// thread count always gives the same bits; ranges are at least 8192 blocks, so small
    /// problems stay on one thread, and the stacked QR path runs on the calling thread. On a
    /// [`BlockProblem`](crate::BlockProblem) each pass (and the Schur complement's) is cut
    /// into up to 8 parts per thread, which the threads take in turn, and every sum runs over
    /// items or fixed chunks in order: the bits are the same whatever the thread count.
    /// Default 1.
    pub threads: usize,
    /// [`LinearSolver::IterativeSchur`]: the forcing tolerance of the inexact step. Conjugate
    /// gradients stop when the quadratic model `Q` falls by less than `eta / i` of itself at
    /// iteration `i` (`i (Q_i − Q_{i−1}) / Q_i < eta`, Nash and Sofer's test; Ceres' `eta`).
    /// Default 0.1, as Ceres.
    pub eta: f64,
    /// [`LinearSolver::IterativeSchur`]: the most conjugate-gradient iterations per step.
    /// Default 500, as Ceres' `max_linear_solver_iterations`.
    pub max_linear_iterations: usize,
    /// The sparse Cholesky's fill-reducing ordering (sparse normal Cholesky, sparse Schur).
    /// Default [`SparseOrdering::Auto`].
    pub sparse_ordering: SparseOrdering,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            function_tolerance: 1e-10,
            gradient_tolerance: 1e-12,
            parameter_tolerance: 1e-10,
            jacobian: JacobianSource::Auto,
            linear_solver: LinearSolver::Auto,
            loss: Loss::Trivial,
            initial_damping: 1e-4,
            damping: Damping::Auto,
            geodesic_acceleration: true,
            threads: 1,
            eta: 0.1,
            max_linear_iterations: 500,
            sparse_ordering: SparseOrdering::Auto,
        }
    }
}

impl Options {
    /// Tight tolerances for reference-quality answers (NIST StRD): 1e-15 and 1000 iterations.
    pub fn tight() -> Self {
        Self {
            max_iterations: 1000,
            function_tolerance: 1e-15,
            gradient_tolerance: 1e-15,
            parameter_tolerance: 1e-15,
            ..Self::default()
        }
    }

    /// Checks every field; the solvers call it before starting.
    pub fn validate(&self) -> Result<(), Error> {
        let non_negative = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::InvalidOptions(format!(
                    "{name} must be finite and ≥ 0, got {v}"
                )))
            }
        };
        non_negative("function_tolerance", self.function_tolerance)?;
        non_negative("gradient_tolerance", self.gradient_tolerance)?;
        non_negative("parameter_tolerance", self.parameter_tolerance)?;
        if !(self.initial_damping.is_finite() && self.initial_damping > 0.0) {
            return Err(Error::InvalidOptions(format!(
                "initial_damping must be finite and > 0, got {}",
                self.initial_damping
            )));
        }
        if !(self.eta.is_finite() && self.eta > 0.0 && self.eta < 1.0) {
            return Err(Error::InvalidOptions(format!(
                "eta must be in (0, 1), got {}",
                self.eta
            )));
        }
        if self.max_linear_iterations == 0 {
            return Err(Error::InvalidOptions(
                "max_linear_iterations must be at least 1".into(),
            ));
        }
        if self.threads == 0 {
            return Err(Error::InvalidOptions("threads must be at least 1".into()));
        }
        self.loss.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Euclidean, EvalError, Scalar};

    /// `r = x − 1` with or without its analytic Jacobian.
    struct Line {
        manifold: Euclidean,
        analytic: bool,
    }

    impl Problem for Line {
        type Manifold = Euclidean;
        fn manifold(&self) -> &Euclidean {
            &self.manifold
        }
        fn num_blocks(&self) -> usize {
            1
        }
        fn block_size(&self) -> usize {
            1
        }
        fn residual<D: Scalar>(&self, x: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
            r[0] = x[0] - 1.0;
            Ok(())
        }
        fn has_analytic_jacobian(&self) -> bool {
            self.analytic
        }
    }

    #[test]
    fn auto_takes_the_analytic_jacobian_where_there_is_one_and_dual_numbers_otherwise() {
        let line = |analytic| Line {
            manifold: Euclidean::new(1),
            analytic,
        };
        let (with, without) = (line(true), line(false));
        let auto = JacobianSource::Auto;
        assert_eq!(auto.resolve(&with).unwrap(), JacobianSource::Analytic);
        assert_eq!(auto.resolve(&without).unwrap(), JacobianSource::AutoDiff);
        // Asked for by name, the analytic one must exist; the others always do.
        assert!(matches!(
            JacobianSource::Analytic.resolve(&without),
            Err(Error::NoAnalyticJacobian)
        ));
        for source in [
            JacobianSource::Analytic,
            JacobianSource::AutoDiff,
            JacobianSource::Numeric,
        ] {
            assert_eq!(source.resolve(&with).unwrap(), source);
        }
        for source in [JacobianSource::AutoDiff, JacobianSource::Numeric] {
            assert_eq!(source.resolve(&without).unwrap(), source);
        }
    }
}
