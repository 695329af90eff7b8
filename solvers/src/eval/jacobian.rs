//! Where Jacobians come from: the problem's closed form, dual numbers, or central differences.
//!
//! All three give the Jacobian of a residual block with respect to the tangent update `δ` at
//! `δ = 0`, row-major `block_size × tangent_size`. The dual-number path evaluates `x ⊞ δ` once
//! per pass with `δ` seeded, then every block's residual with those dual parameters: static-size
//! duals (`DualSVec64<N>`) for up to 12 unknowns (the sizes `with_block_jacobian` lists), one
//! `Dual64` pass per column beyond.

use crate::core::scalar::central_step;
use crate::{Error, EvalError, JacobianSource, Manifold, Problem};
use nalgebra::{Const, U1};
use num_dual::{Dual64, DualSVec64};

/// Evaluates residual blocks with their Jacobian: one implementation per source.
pub trait BlockJacobian {
    /// Called once per pass at `x`, before any [`BlockJacobian::linearize`] at `x`.
    fn prepare(&mut self, x: &[f64]);
    /// Whether this is the problem's own analytic Jacobian (which may have a fused pass).
    fn is_analytic(&self) -> bool {
        false
    }
    /// Residual and Jacobian of one block at the `x` given to `prepare`.
    fn linearize(
        &mut self,
        x: &[f64],
        block: usize,
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError>;
}

/// The problem's own closed-form Jacobian.
pub(crate) struct AnalyticJacobian<'p, P>(pub(crate) &'p P);

// By hand: `derive(Clone)` would ask `P: Clone`, but only `&P` is held.
impl<P> Clone for AnalyticJacobian<'_, P> {
    fn clone(&self) -> Self {
        Self(self.0)
    }
}

impl<P, const N: usize> Clone for AutoDiffFixed<'_, P, N> {
    fn clone(&self) -> Self {
        Self {
            problem: self.problem,
            seeds: self.seeds.clone(),
            params: self.params.clone(),
            res: self.res.clone(),
        }
    }
}

impl<P> Clone for AutoDiffColumns<'_, P> {
    fn clone(&self) -> Self {
        Self {
            problem: self.problem,
            delta: self.delta.clone(),
            params: self.params.clone(),
            res: self.res.clone(),
        }
    }
}

impl<P> Clone for NumericJacobian<'_, P> {
    fn clone(&self) -> Self {
        Self {
            problem: self.problem,
            plus: self.plus.clone(),
            minus: self.minus.clone(),
            step: self.step.clone(),
            delta: self.delta.clone(),
            rp: self.rp.clone(),
            rm: self.rm.clone(),
        }
    }
}

impl<P: Problem> BlockJacobian for AnalyticJacobian<'_, P> {
    fn prepare(&mut self, _x: &[f64]) {}
    fn is_analytic(&self) -> bool {
        true
    }
    #[inline]
    fn linearize(
        &mut self,
        x: &[f64],
        i: usize,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        self.0.jacobian(x, i, r, j)
    }
}

/// Static-size dual vectors: one residual evaluation gives the whole Jacobian row block.
pub(crate) struct AutoDiffFixed<'p, P, const N: usize> {
    problem: &'p P,
    seeds: Vec<DualSVec64<N>>,
    params: Vec<DualSVec64<N>>,
    res: Vec<DualSVec64<N>>,
}

impl<'p, P: Problem, const N: usize> AutoDiffFixed<'p, P, N> {
    pub(crate) fn new(problem: &'p P) -> Self {
        let zero = DualSVec64::<N>::from_re(0.0);
        Self {
            problem,
            seeds: (0..N)
                .map(|k| DualSVec64::<N>::from_re(0.0).derivative(k))
                .collect(),
            params: vec![zero; problem.manifold().ambient_size()],
            res: vec![zero; problem.block_size()],
        }
    }
}

impl<P: Problem, const N: usize> BlockJacobian for AutoDiffFixed<'_, P, N> {
    fn prepare(&mut self, x: &[f64]) {
        self.problem
            .manifold()
            .plus(x, &self.seeds, &mut self.params);
    }
    #[inline]
    fn linearize(
        &mut self,
        _x: &[f64],
        i: usize,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        self.problem.residual(&self.params, i, &mut self.res)?;
        for (k, d) in self.res.iter().enumerate() {
            r[k] = d.re;
            let row = d.eps.unwrap_generic(Const::<N>, U1);
            j[k * N..(k + 1) * N].copy_from_slice(row.as_slice());
        }
        Ok(())
    }
}

/// One `Dual64` pass per tangent column, for any number of unknowns.
pub(crate) struct AutoDiffColumns<'p, P> {
    problem: &'p P,
    delta: Vec<Dual64>,
    params: Vec<Vec<Dual64>>,
    res: Vec<Dual64>,
}

impl<'p, P: Problem> AutoDiffColumns<'p, P> {
    pub(crate) fn new(problem: &'p P) -> Self {
        let n = problem.manifold().tangent_size();
        let a = problem.manifold().ambient_size();
        Self {
            problem,
            delta: vec![Dual64::from(0.0); n],
            params: vec![vec![Dual64::from(0.0); a]; n],
            res: vec![Dual64::from(0.0); problem.block_size()],
        }
    }
}

impl<P: Problem> BlockJacobian for AutoDiffColumns<'_, P> {
    fn prepare(&mut self, x: &[f64]) {
        for c in 0..self.params.len() {
            self.delta[c] = Dual64::new(0.0, 1.0);
            self.problem
                .manifold()
                .plus(x, &self.delta, &mut self.params[c]);
            self.delta[c] = Dual64::from(0.0);
        }
    }
    fn linearize(
        &mut self,
        _x: &[f64],
        i: usize,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let n = self.params.len();
        for c in 0..n {
            self.problem.residual(&self.params[c], i, &mut self.res)?;
            for (k, d) in self.res.iter().enumerate() {
                r[k] = d.re;
                j[k * n + c] = d.eps;
            }
        }
        Ok(())
    }
}

/// Central differences in the tangent space: `(r(x ⊞ h e_k) − r(x ⊞ −h e_k)) / 2h`.
pub(crate) struct NumericJacobian<'p, P> {
    problem: &'p P,
    plus: Vec<Vec<f64>>,
    minus: Vec<Vec<f64>>,
    step: Vec<f64>,
    delta: Vec<f64>,
    rp: Vec<f64>,
    rm: Vec<f64>,
}

impl<'p, P: Problem> NumericJacobian<'p, P> {
    pub(crate) fn new(problem: &'p P) -> Self {
        let n = problem.manifold().tangent_size();
        let a = problem.manifold().ambient_size();
        let b = problem.block_size();
        Self {
            problem,
            plus: vec![vec![0.0; a]; n],
            minus: vec![vec![0.0; a]; n],
            step: vec![0.0; n],
            delta: vec![0.0; n],
            rp: vec![0.0; b],
            rm: vec![0.0; b],
        }
    }
}

impl<P: Problem> BlockJacobian for NumericJacobian<'_, P> {
    fn prepare(&mut self, x: &[f64]) {
        let m = self.problem.manifold();
        let n = self.step.len();
        m.tangent_scale(x, &mut self.step);
        for c in 0..n {
            let h = central_step(self.step[c]);
            self.step[c] = h;
            self.delta[c] = h;
            m.plus(x, &self.delta, &mut self.plus[c]);
            self.delta[c] = -h;
            m.plus(x, &self.delta, &mut self.minus[c]);
            self.delta[c] = 0.0;
        }
    }
    fn linearize(
        &mut self,
        x: &[f64],
        i: usize,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let n = self.step.len();
        self.problem.residual(x, i, r)?;
        for c in 0..n {
            self.problem.residual(&self.plus[c], i, &mut self.rp)?;
            self.problem.residual(&self.minus[c], i, &mut self.rm)?;
            let inv = 0.5 / self.step[c];
            for k in 0..r.len() {
                j[k * n + c] = (self.rp[k] - self.rm[k]) * inv;
            }
        }
        Ok(())
    }
}

/// Receives the block evaluator chosen for a source; lets callers stay generic over it.
pub(crate) trait WithBlockJacobian<'p> {
    type Output;
    /// `evaluator` can be cloned, one per thread of a pass.
    fn call<E: BlockJacobian + Clone + Send + 'p>(self, evaluator: E) -> Self::Output;
}

/// Builds the evaluator for a resolved `source` and hands it to `f`.
pub(crate) fn with_block_jacobian<'p, P: Problem, F: WithBlockJacobian<'p>>(
    problem: &'p P,
    source: JacobianSource,
    f: F,
) -> F::Output {
    macro_rules! fixed {
        ($($n:literal)+) => {
            match problem.manifold().tangent_size() {
                $($n => f.call(AutoDiffFixed::<P, $n>::new(problem)),)+
                _ => f.call(AutoDiffColumns::new(problem)),
            }
        };
    }
    match source {
        JacobianSource::Analytic => f.call(AnalyticJacobian(problem)),
        JacobianSource::Numeric => f.call(NumericJacobian::new(problem)),
        JacobianSource::AutoDiff | JacobianSource::Auto => fixed!(1 2 3 4 5 6 7 8 9 10 11 12),
    }
}

/// A block Jacobian evaluator for one problem and source, for use outside the solvers
/// (Jacobian benchmarks, custom loops).
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, JacobianSource, Linearizer, Problem, Scalar};
/// struct Line { space: Euclidean }
/// impl Problem for Line {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.space }
///     fn num_blocks(&self) -> usize { 1 }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0] * b[1] * 3.0;
///         Ok(())
///     }
/// }
/// let problem = Line { space: Euclidean::new(2) };
/// let mut lin = Linearizer::new(&problem, JacobianSource::AutoDiff).unwrap();
/// let x = [2.0, 5.0];
/// let (mut r, mut j) = ([0.0], [0.0; 2]);
/// lin.prepare(&x);
/// lin.linearize(&x, 0, &mut r, &mut j).unwrap();
/// assert_eq!(j, [15.0, 6.0]);
/// ```
pub struct Linearizer<'p> {
    inner: Box<dyn BlockJacobian + 'p>,
    source: JacobianSource,
}

impl<'p> Linearizer<'p> {
    /// The evaluator for `problem` with `source` (resolved: `Auto` picks analytic if available).
    pub fn new<P: Problem>(problem: &'p P, source: JacobianSource) -> Result<Self, Error> {
        struct Boxed;
        impl<'p> WithBlockJacobian<'p> for Boxed {
            type Output = Box<dyn BlockJacobian + 'p>;
            fn call<E: BlockJacobian + Clone + Send + 'p>(self, e: E) -> Self::Output {
                Box::new(e)
            }
        }
        let source = source.resolve(problem)?;
        Ok(Self {
            inner: with_block_jacobian(problem, source, Boxed),
            source,
        })
    }

    /// The resolved source.
    pub fn source(&self) -> JacobianSource {
        self.source
    }

    /// Prepares evaluation at `x` (seeds the dual numbers, places difference points).
    pub fn prepare(&mut self, x: &[f64]) {
        self.inner.prepare(x)
    }

    /// Residual and Jacobian of `block` at the `x` given to [`Linearizer::prepare`].
    pub fn linearize(
        &mut self,
        x: &[f64],
        block: usize,
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError> {
        self.inner.linearize(x, block, residual, jacobian)
    }
}
