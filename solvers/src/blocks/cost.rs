//! Costs of residual blocks: a residual over an ordered list of parameter blocks, with its
//! Jacobian from a closed form ([`Cost`] implemented by hand), dual numbers ([`AutoDiff`]) or
//! central differences ([`Numeric`]).

use crate::{EvalError, JacobianSource, Scalar};
use nalgebra::{Const, SVector, U1};
use num_dual::{Derivative, DualSVec64};
use std::mem::MaybeUninit;

/// A residual written once, generic over [`Scalar`]: `params` holds one slice of ambient values
/// per parameter block of the residual block, in the order the block was added with.
///
/// Wrap it in [`AutoDiff`] (dual numbers) or [`Numeric`] (central differences) to add it to a
/// [`BlockProblem`](crate::BlockProblem).
///
/// ```
/// use nlls_solvers::{EvalError, Residual, Scalar};
/// /// A 2-D point `p` seen at `uv` through a focal length `f`: r = f · p.xy / p.z − uv.
/// struct Pinhole { uv: [f64; 2] }
/// impl Residual for Pinhole {
///     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
///         let (f, p) = (b[0][0], b[1]);
///         r[0] = f * p[0] / p[2] - self.uv[0];
///         r[1] = f * p[1] / p[2] - self.uv[1];
///         Ok(())
///     }
/// }
/// ```
pub trait Residual: Send + Sync {
    /// Writes the block's residuals into `out`.
    ///
    /// Return [`EvalError::OutOfDomain`] where the model is undefined (a point behind a
    /// camera); the `block` field of the error is filled in by the caller.
    fn residual<D: Scalar>(&self, params: &[&[D]], out: &mut [D]) -> Result<(), EvalError>;
}

/// How each parameter block of a residual block moves with its tangent update: the Jacobian
/// `P_k = ∂(x_k ⊞ δ_k)/∂δ_k` at `δ_k = 0` (ambient × tangent, row-major), or none where the
/// update is `x + δ` (a plain vector).
///
/// A cost that differentiates with respect to the ambient values (`∂r/∂x_k`) turns that into
/// the tangent Jacobian the solver needs with [`PlusJacobians::chain`].
#[derive(Clone, Copy)]
pub struct PlusJacobians<'a> {
    /// The residual block's parameter blocks (index in the problem, first column).
    pub(crate) list: &'a [(u32, u32)],
    /// The problem's layout and plus-Jacobians, read on demand: a cost asks for what it uses,
    /// and nothing is gathered per residual block.
    pub(crate) layout: &'a super::layout::Layout,
    pub(crate) identity: &'a [bool],
    pub(crate) plus: &'a [f64],
}

impl std::fmt::Debug for PlusJacobians<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let blocks: Vec<_> = (0..self.len())
            .map(|k| (self.ambient_size(k), self.tangent_size(k), self.matrix(k)))
            .collect();
        f.debug_struct("PlusJacobians")
            .field("blocks (ambient, tangent, matrix)", &blocks)
            .finish()
    }
}

impl<'a> PlusJacobians<'a> {
    /// Number of parameter blocks.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Whether the residual block has no parameter blocks (never, in a problem).
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Tangent size of block `k`.
    #[inline]
    pub fn tangent_size(&self, k: usize) -> usize {
        self.layout.tangent_size[self.list[k].0 as usize]
    }

    /// Ambient size of block `k`.
    #[inline]
    pub fn ambient_size(&self, k: usize) -> usize {
        self.layout.ambient[self.list[k].0 as usize].len()
    }

    /// `P_k`, or `None` for a plain vector (identity).
    #[inline]
    pub fn matrix(&self, k: usize) -> Option<&'a [f64]> {
        let p = self.list[k].0 as usize;
        (!self.identity[p]).then(|| &self.plus[self.layout.plus[p].clone()])
    }

    /// Tangent columns of block `k` from its ambient columns: `out = ambient · P_k`, with
    /// `ambient` rows × `ambient_size(k)` and `out` rows × `tangent_size(k)` (both row-major,
    /// each row `stride` apart in `out`, starting at `out[0]`).
    pub fn chain(&self, k: usize, ambient: &[f64], rows: usize, out: &mut [f64], stride: usize) {
        let (a, t, matrix) = (self.ambient_size(k), self.tangent_size(k), self.matrix(k));
        for row in 0..rows {
            let src = &ambient[row * a..(row + 1) * a];
            let dst = &mut out[row * stride..row * stride + t];
            match matrix {
                None => dst.copy_from_slice(&src[..t]),
                Some(p) => {
                    for (c, d) in dst.iter_mut().enumerate() {
                        *d = (0..a).map(|i| src[i] * p[i * t + c]).sum();
                    }
                }
            }
        }
    }
}

/// A residual block's cost as a [`BlockProblem`](crate::BlockProblem) stores it.
///
/// Implement it by hand for a closed-form Jacobian (the lecture's columns); wrap a
/// [`Residual`] in [`AutoDiff`] or [`Numeric`] otherwise.
///
/// ```
/// use nlls_solvers::{Cost, EvalError, PlusJacobians};
/// /// r = x0 · x1 − 6 over two one-coordinate blocks, with its Jacobian by hand.
/// struct Product;
/// impl Cost for Product {
///     fn num_residuals(&self) -> usize { 1 }
///     fn evaluate(&self, b: &[&[f64]], r: &mut [f64]) -> Result<(), EvalError> {
///         r[0] = b[0][0] * b[1][0] - 6.0;
///         Ok(())
///     }
///     fn linearize(&self, b: &[&[f64]], _: &PlusJacobians<'_>, r: &mut [f64], j: &mut [f64])
///         -> Result<(), EvalError> {
///         self.evaluate(b, r)?;
///         j[0] = b[1][0]; // ∂r/∂x0
///         j[1] = b[0][0]; // ∂r/∂x1
///         Ok(())
///     }
/// }
/// ```
pub trait Cost: Send + Sync {
    /// Residuals of the block.
    fn num_residuals(&self) -> usize;

    /// The total tangent size of the parameter blocks this cost is built for, when it is fixed
    /// (an [`AutoDiff`] cost's `N`); checked when the residual block is added.
    fn tangent_size(&self) -> Option<usize> {
        None
    }

    /// Residuals at the parameter blocks' ambient values.
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError>;

    /// Residuals and their Jacobian with respect to the tangent updates of the parameter
    /// blocks: `num_residuals × Σ tangent sizes`, row-major, the columns of block `k` after
    /// those of blocks `0..k`. Columns of blocks held constant are ignored.
    fn linearize(
        &self,
        params: &[&[f64]],
        plus: &PlusJacobians<'_>,
        residuals: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError>;

    /// Where the Jacobian comes from, for the report.
    fn jacobian_source(&self) -> JacobianSource {
        JacobianSource::Analytic
    }
}

/// Stack room for the parameter slices of a residual block; beyond it, a heap vector.
const STACK_BLOCKS: usize = 8;
/// Stack room for the ambient values of a residual block under [`AutoDiff`].
const STACK_AMBIENT: usize = 48;

/// Calls `f` with `values` cut into consecutive slices of the given lengths.
#[inline(always)]
pub(crate) fn with_slices<T, R>(
    values: &[T],
    lengths: impl Iterator<Item = usize> + Clone,
    f: impl FnOnce(&[&[T]]) -> R,
) -> R {
    let count = lengths.clone().count();
    if count <= STACK_BLOCKS {
        let mut slices: [&[T]; STACK_BLOCKS] = [&[]; STACK_BLOCKS];
        let mut start = 0;
        for (s, len) in slices.iter_mut().zip(lengths) {
            *s = &values[start..start + len];
            start += len;
        }
        f(&slices[..count])
    } else {
        let mut start = 0;
        let slices: Vec<&[T]> = lengths
            .map(|len| {
                let s = &values[start..start + len];
                start += len;
                s
            })
            .collect();
        f(&slices)
    }
}

/// A [`Residual`] differentiated with dual numbers of a static size: `R` residuals over
/// parameter blocks whose tangent sizes add up to `N` (Ceres'
/// `AutoDiffCostFunction<F, kNumResiduals, N0, N1, …>`, with the block sizes summed). One
/// evaluation with `DualSVec64<N>` gives the whole Jacobian, so a block costs the same whatever
/// the size of the problem.
///
/// ```
/// use nlls_solvers::{AutoDiff, Cost, EvalError, Residual, Scalar};
/// struct Diff;
/// impl Residual for Diff {
///     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0][0] * b[0][1] - b[1][0];
///         Ok(())
///     }
/// }
/// // 1 residual over a 2-vector and a 1-vector: N = 3.
/// let cost = AutoDiff::<_, 1, 3>::new(Diff);
/// assert_eq!((cost.num_residuals(), cost.tangent_size()), (1, Some(3)));
/// ```
#[derive(Debug, Clone)]
pub struct AutoDiff<F, const R: usize, const N: usize> {
    residual: F,
}

impl<F, const R: usize, const N: usize> AutoDiff<F, R, N> {
    /// The cost of `residual`, with `R` residuals and `N` tangent coordinates in all.
    pub fn new(residual: F) -> Self {
        Self { residual }
    }

    /// The wrapped residual.
    pub fn residual(&self) -> &F {
        &self.residual
    }
}

impl<F: Residual, const R: usize, const N: usize> Cost for AutoDiff<F, R, N> {
    fn num_residuals(&self) -> usize {
        R
    }
    fn tangent_size(&self) -> Option<usize> {
        Some(N)
    }
    #[inline]
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError> {
        self.residual.residual(params, residuals)
    }
    #[inline]
    fn linearize(
        &self,
        params: &[&[f64]],
        plus: &PlusJacobians<'_>,
        residuals: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError> {
        let total: usize = params.iter().map(|p| p.len()).sum();
        let zero = DualSVec64::<N>::from_re(0.0);
        // Uninitialized stack room: zeroing all of it would cost more than the residual.
        let mut stack = [const { MaybeUninit::<DualSVec64<N>>::uninit() }; STACK_AMBIENT];
        let mut heap = Vec::new();
        let room: &mut [MaybeUninit<DualSVec64<N>>] = if total <= STACK_AMBIENT {
            &mut stack[..total]
        } else {
            heap.resize(total, MaybeUninit::new(zero));
            &mut heap
        };
        // x ⊞ δ to first order, x + P δ: all a Jacobian at δ = 0 needs, and no trigonometry
        // of the manifold per residual.
        let (mut at, mut column) = (0, 0);
        for (k, p) in params.iter().enumerate() {
            let t = plus.tangent_size(k);
            let matrix = plus.matrix(k);
            for (i, &v) in p.iter().enumerate() {
                let row = matrix.map(|m| &m[i * t..(i + 1) * t]);
                // Built in registers: a vector written entry by entry and read back whole
                // stalls on every seed (the loads cannot be forwarded from the stores).
                let eps = SVector::<f64, N>::from_fn(|j, _| match row {
                    None => f64::from(u8::from(j == column + i)),
                    Some(row) => j
                        .checked_sub(column)
                        .and_then(|c| row.get(c))
                        .copied()
                        .unwrap_or(0.0),
                });
                room[at + i] = MaybeUninit::new(DualSVec64::new(v, Derivative::some(eps)));
            }
            at += p.len();
            column += t;
        }
        // SAFETY: the loop above wrote every one of the `total` entries of `room`, and
        // `MaybeUninit<T>` has the layout of `T`.
        let duals: &[DualSVec64<N>] =
            unsafe { std::slice::from_raw_parts(room.as_ptr().cast(), total) };
        let mut out = [zero; R];
        with_slices(duals, params.iter().map(|p| p.len()), |slices| {
            self.residual.residual(slices, &mut out)
        })?;
        for (k, d) in out.iter().enumerate() {
            residuals[k] = d.re;
            let row = d.eps.unwrap_generic(Const::<N>, U1);
            jacobian[k * N..(k + 1) * N].copy_from_slice(row.as_slice());
        }
        Ok(())
    }
    fn jacobian_source(&self) -> JacobianSource {
        JacobianSource::AutoDiff
    }
}

/// A [`Residual`] differentiated by central differences in the ambient coordinates (step
/// `∛ε · max(|x|, 1)`), chained with each block's [`PlusJacobians`]: `R` residuals.
#[derive(Debug, Clone)]
pub struct Numeric<F, const R: usize> {
    residual: F,
}

impl<F, const R: usize> Numeric<F, R> {
    /// The cost of `residual` with `R` residuals.
    pub fn new(residual: F) -> Self {
        Self { residual }
    }
}

impl<F: Residual, const R: usize> Cost for Numeric<F, R> {
    fn num_residuals(&self) -> usize {
        R
    }
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError> {
        self.residual.residual(params, residuals)
    }
    fn linearize(
        &self,
        params: &[&[f64]],
        plus: &PlusJacobians<'_>,
        residuals: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError> {
        self.residual.residual(params, residuals)?;
        let mut x: Vec<f64> = params.iter().flat_map(|p| p.iter().copied()).collect();
        let lengths = params.iter().map(|p| p.len());
        let n: usize = (0..plus.len()).map(|k| plus.tangent_size(k)).sum();
        let (mut rp, mut rm) = ([0.0; R], [0.0; R]);
        let (mut at, mut column) = (0, 0);
        for (k, p) in params.iter().enumerate() {
            let a = p.len();
            // ∂r/∂x_k, R × a row-major.
            let mut ambient = vec![0.0; R * a];
            for i in 0..a {
                let v = x[at + i];
                let h = crate::core::scalar::central_step(v.abs().max(1.0));
                x[at + i] = v + h;
                with_slices(&x, lengths.clone(), |s| self.residual.residual(s, &mut rp))?;
                x[at + i] = v - h;
                with_slices(&x, lengths.clone(), |s| self.residual.residual(s, &mut rm))?;
                x[at + i] = v;
                for r in 0..R {
                    ambient[r * a + i] = (rp[r] - rm[r]) / (2.0 * h);
                }
            }
            plus.chain(k, &ambient, R, &mut jacobian[column..], n);
            at += a;
            column += plus.tangent_size(k);
        }
        Ok(())
    }
    fn jacobian_source(&self) -> JacobianSource {
        JacobianSource::Numeric
    }
}
