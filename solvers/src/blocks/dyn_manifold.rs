//! Manifolds of different types side by side in one problem: an object-safe view of
//! [`Manifold`].

use crate::Manifold;

/// A parameter block's manifold behind a pointer: what the block problem needs of it at `f64`.
pub(crate) trait DynManifold: Send + Sync {
    fn ambient_size(&self) -> usize;
    fn tangent_size(&self) -> usize;
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]);
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]);
    /// `∂(x ⊞ δ)/∂δ` at `δ = 0`, ambient × tangent, row-major; `false` when it is the
    /// identity (a plain vector space), so that callers can skip the product.
    fn plus_jacobian(&self, x: &[f64], out: &mut [f64]) -> bool;
}

/// Any [`Manifold`] as a [`DynManifold`].
pub(crate) struct Boxed<M>(pub(crate) M);

impl<M: Manifold + Send + Sync> DynManifold for Boxed<M> {
    fn ambient_size(&self) -> usize {
        self.0.ambient_size()
    }
    fn tangent_size(&self) -> usize {
        self.0.tangent_size()
    }
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.0.retract(x, delta, out)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        self.0.tangent_scale(x, out)
    }
    fn plus_jacobian(&self, x: &[f64], out: &mut [f64]) -> bool {
        let (a, t) = (self.0.ambient_size(), self.0.tangent_size());
        let out = &mut out[..a * t];
        self.0.plus_jacobian(x, out);
        let identity = a == t
            && out
                .iter()
                .enumerate()
                .all(|(k, &v)| v == if k / t == k % t { 1.0 } else { 0.0 });
        !identity
    }
}
