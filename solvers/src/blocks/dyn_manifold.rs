//! Manifolds of different types side by side in one problem: an object-safe view of
//! [`Manifold`].

use crate::Manifold;
use num_dual::Dual64;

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
        // One Dual64 evaluation of the retraction per tangent column: once per parameter block
        // and linearization, not per residual.
        let mut delta = vec![Dual64::from(0.0); t];
        let mut y = vec![Dual64::from(0.0); a];
        let mut identity = a == t;
        for c in 0..t {
            delta[c] = Dual64::new(0.0, 1.0);
            self.0.plus(x, &delta, &mut y);
            delta[c] = Dual64::from(0.0);
            for (r, v) in y.iter().enumerate() {
                out[r * t + c] = v.eps;
                identity &= v.eps == if r == c { 1.0 } else { 0.0 };
            }
        }
        !identity
    }
}
