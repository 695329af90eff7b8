//! Parameter spaces: where the unknowns live and how a small update moves them.
//!
//! A [`Manifold`] stores a point as an *ambient* vector (for a pose: translation and rotation
//! matrix) and moves it by a *tangent* update `x ⊞ δ` (for a pose: the lecture's
//! `T(k+1) = T(k) · T(q)`). Jacobians are taken with respect to `δ` at `δ = 0`, so the solver
//! works with as many unknowns as the space has degrees of freedom.

use crate::Scalar;

/// A parameter space with a retraction `x ⊞ δ`.
pub trait Manifold {
    /// Length of the stored (ambient) vector.
    fn ambient_size(&self) -> usize;
    /// Degrees of freedom: length of the tangent update `δ`.
    fn tangent_size(&self) -> usize;
    /// `out = x ⊞ δ`, generic so that dual numbers seeded in `δ` give exact derivatives at `δ = 0`.
    ///
    /// Must be exact to first order at `δ = 0` for every scalar type: avoid formulas whose
    /// derivative is undefined there (such as `sqrt(δ·δ)`).
    fn plus<D: Scalar>(&self, x: &[f64], delta: &[D], out: &mut [D]);
    /// `y ⊟ x`: the tangent update `δ` with `x ⊞ δ = y`, for `y` near `x` (the inverse of
    /// [`Manifold::plus`]). Generic in `y`, so that a residual differentiates through it: a
    /// prior `r = W (y ⊟ y₀)` on a block is written once for every manifold. Must be exact to
    /// first order at `y = x` for dual numbers, like `plus`.
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]);
    /// `out = x ⊞ δ` for an accepted step; may also re-normalize (re-orthogonalize a rotation).
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.plus(x, delta, out)
    }
    /// Typical size of each tangent coordinate at `x`, used to choose finite-difference steps.
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        let _ = x;
        out.fill(1.0);
    }
    /// `∂(x ⊞ δ)/∂δ` at `δ = 0` into `out` (ambient × tangent, row-major): what chains a
    /// cost's ambient Jacobian to the tangent, once per parameter block and linearization.
    /// Provided: [`Manifold::plus`] at dual numbers, one tangent column at a time. A manifold
    /// may give it in closed form; it must then equal these derivatives.
    ///
    /// ```
    /// use nlls_solvers::{Euclidean, Manifold};
    /// let mut j = [0.0; 4];
    /// Euclidean::new(2).plus_jacobian(&[3.0, 4.0], &mut j);
    /// assert_eq!(j, [1.0, 0.0, 0.0, 1.0]);
    /// ```
    fn plus_jacobian(&self, x: &[f64], out: &mut [f64]) {
        let (a, t) = (self.ambient_size(), self.tangent_size());
        let mut delta = vec![num_dual::Dual64::from(0.0); t];
        let mut y = vec![num_dual::Dual64::from(0.0); a];
        for c in 0..t {
            delta[c] = num_dual::Dual64::new(0.0, 1.0);
            self.plus(x, &delta, &mut y);
            delta[c] = num_dual::Dual64::from(0.0);
            for (r, v) in y.iter().enumerate() {
                out[r * t + c] = v.eps;
            }
        }
    }
    /// Where each component of a compound space lives: one per element of a tuple, one per
    /// copy of a [`Repeat`], the whole space otherwise. With it a solution's parameters and
    /// covariance are read by component (`Covariance::block(c.tangent)`), not by offsets
    /// counted by hand.
    ///
    /// ```
    /// use nlls_solvers::{Euclidean, Manifold};
    /// let space = (Euclidean::new(3), Euclidean::new(1));
    /// let c = space.components();
    /// assert_eq!((c[1].ambient.clone(), c[1].tangent.clone()), (3..4, 3..4));
    /// ```
    fn components(&self) -> Vec<Component> {
        vec![Component {
            ambient: 0..self.ambient_size(),
            tangent: 0..self.tangent_size(),
        }]
    }
}

/// The coordinates of one component of a compound manifold (see [`Manifold::components`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Component {
    /// Its stored values within a point (`Solution::params`).
    pub ambient: std::ops::Range<usize>,
    /// Its update coordinates within a tangent vector (the covariance's rows and columns).
    pub tangent: std::ops::Range<usize>,
}

/// The plain vector space `R^n`: `x ⊞ δ = x + δ`.
///
/// ```
/// use nlls_solvers::{Euclidean, Manifold};
/// let m = Euclidean::new(2);
/// let mut out = [0.0; 2];
/// m.plus(&[1.0, 2.0], &[0.5, -1.0], &mut out);
/// assert_eq!(out, [1.5, 1.0]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Euclidean {
    n: usize,
}

impl Euclidean {
    /// `R^n`.
    pub fn new(n: usize) -> Self {
        Self { n }
    }
}

impl Manifold for Euclidean {
    fn ambient_size(&self) -> usize {
        self.n
    }
    fn tangent_size(&self) -> usize {
        self.n
    }
    fn plus<D: Scalar>(&self, x: &[f64], delta: &[D], out: &mut [D]) {
        for ((o, &xi), &di) in out.iter_mut().zip(x).zip(delta) {
            *o = di + xi;
        }
    }
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]) {
        for ((o, &xi), &yi) in out.iter_mut().zip(x).zip(y) {
            *o = yi - xi;
        }
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        for (o, &xi) in out.iter_mut().zip(x) {
            // Relative steps for parameters of any magnitude; unit steps at zero.
            *o = if xi.abs() > 1e-8 { xi.abs() } else { 1.0 };
        }
    }
}

macro_rules! product_manifold {
    ($($name:ident $idx:tt),+) => {
        /// The product of manifolds: blocks stored one after another, updated independently.
        impl<$($name: Manifold),+> Manifold for ($($name,)+) {
            fn ambient_size(&self) -> usize {
                0 $(+ self.$idx.ambient_size())+
            }
            fn tangent_size(&self) -> usize {
                0 $(+ self.$idx.tangent_size())+
            }
            fn plus<D: Scalar>(&self, x: &[f64], delta: &[D], out: &mut [D]) {
                let (mut a, mut t) = (0, 0);
                $(
                    let (na, nt) = (self.$idx.ambient_size(), self.$idx.tangent_size());
                    self.$idx.plus(&x[a..a + na], &delta[t..t + nt], &mut out[a..a + na]);
                    a += na;
                    t += nt;
                )+
                let _ = (a, t);
            }
            fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]) {
                let (mut a, mut t) = (0, 0);
                $(
                    let (na, nt) = (self.$idx.ambient_size(), self.$idx.tangent_size());
                    self.$idx.minus(&y[a..a + na], &x[a..a + na], &mut out[t..t + nt]);
                    a += na;
                    t += nt;
                )+
                let _ = (a, t);
            }
            fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
                let (mut a, mut t) = (0, 0);
                $(
                    let (na, nt) = (self.$idx.ambient_size(), self.$idx.tangent_size());
                    self.$idx.retract(&x[a..a + na], &delta[t..t + nt], &mut out[a..a + na]);
                    a += na;
                    t += nt;
                )+
                let _ = (a, t);
            }
            fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
                let (mut a, mut t) = (0, 0);
                $(
                    let (na, nt) = (self.$idx.ambient_size(), self.$idx.tangent_size());
                    self.$idx.tangent_scale(&x[a..a + na], &mut out[t..t + nt]);
                    a += na;
                    t += nt;
                )+
                let _ = (a, t);
            }
            fn components(&self) -> Vec<Component> {
                let (mut a, mut t, mut out) = (0, 0, Vec::new());
                $(
                    let (na, nt) = (self.$idx.ambient_size(), self.$idx.tangent_size());
                    out.push(Component { ambient: a..a + na, tangent: t..t + nt });
                    a += na;
                    t += nt;
                )+
                let _ = (a, t);
                out
            }
        }
    };
}

product_manifold!(A 0, B 1);
product_manifold!(A 0, B 1, C 2);

/// `count` copies of one manifold stored one after another, updated independently: the
/// parameter blocks of many views, poses or sensors (Ceres' many parameter blocks of one
/// kind). Combine with a tuple for the shared unknowns, as `(Euclidean, Repeat<Se3>)`.
///
/// ```
/// use nlls_solvers::{Euclidean, Manifold, Repeat};
/// let m = Repeat::new(Euclidean::new(2), 3);
/// assert_eq!((m.ambient_size(), m.tangent_size()), (6, 6));
/// let mut out = [0.0; 6];
/// m.plus(&[0.0; 6], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &mut out);
/// assert_eq!(out, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Repeat<M> {
    one: M,
    count: usize,
}

impl<M: Manifold> Repeat<M> {
    /// `count` copies of `one`.
    pub fn new(one: M, count: usize) -> Self {
        Self { one, count }
    }

    /// The repeated manifold.
    pub fn one(&self) -> &M {
        &self.one
    }

    /// How many copies.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Ambient coordinates of copy `k` within a point of the repetition.
    pub fn ambient_range(&self, k: usize) -> std::ops::Range<usize> {
        let a = self.one.ambient_size();
        k * a..(k + 1) * a
    }

    /// Tangent coordinates of copy `k` within an update of the repetition.
    pub fn tangent_range(&self, k: usize) -> std::ops::Range<usize> {
        let t = self.one.tangent_size();
        k * t..(k + 1) * t
    }
}

impl<M: Manifold> Manifold for Repeat<M> {
    fn ambient_size(&self) -> usize {
        self.count * self.one.ambient_size()
    }
    fn tangent_size(&self) -> usize {
        self.count * self.one.tangent_size()
    }
    fn plus<D: Scalar>(&self, x: &[f64], delta: &[D], out: &mut [D]) {
        for k in 0..self.count {
            let (a, t) = (self.ambient_range(k), self.tangent_range(k));
            self.one.plus(&x[a.clone()], &delta[t], &mut out[a]);
        }
    }
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]) {
        for k in 0..self.count {
            let (a, t) = (self.ambient_range(k), self.tangent_range(k));
            self.one.minus(&y[a.clone()], &x[a], &mut out[t]);
        }
    }
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        for k in 0..self.count {
            let (a, t) = (self.ambient_range(k), self.tangent_range(k));
            self.one.retract(&x[a.clone()], &delta[t], &mut out[a]);
        }
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        for k in 0..self.count {
            let (a, t) = (self.ambient_range(k), self.tangent_range(k));
            self.one.tangent_scale(&x[a], &mut out[t]);
        }
    }
    fn components(&self) -> Vec<Component> {
        (0..self.count)
            .map(|k| Component {
                ambient: self.ambient_range(k),
                tangent: self.tangent_range(k),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_splits_blocks() {
        let m = (Euclidean::new(1), Euclidean::new(2));
        assert_eq!((m.ambient_size(), m.tangent_size()), (3, 3));
        let mut out = [0.0; 3];
        m.plus(&[1.0, 2.0, 3.0], &[0.1, 0.2, 0.3], &mut out);
        assert_eq!(out, [1.1, 2.2, 3.3]);
        let mut s = [0.0; 3];
        m.tangent_scale(&[0.0, -4.0, 2.0], &mut s);
        assert_eq!(s, [1.0, 4.0, 2.0]);
    }

    #[test]
    fn repeat_updates_each_copy_in_its_own_range() {
        let m = Repeat::new((Euclidean::new(1), Euclidean::new(2)), 2);
        assert_eq!((m.ambient_size(), m.tangent_size(), m.count()), (6, 6, 2));
        assert_eq!((m.ambient_range(1), m.tangent_range(1)), (3..6, 3..6));
        let mut out = [0.0; 6];
        m.retract(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[0.5; 6], &mut out);
        assert_eq!(out, [1.5, 2.5, 3.5, 4.5, 5.5, 6.5]);
        let mut s = [0.0; 6];
        m.tangent_scale(&[0.0, -4.0, 2.0, 3.0, 0.0, -1.0], &mut s);
        assert_eq!(s, [1.0, 4.0, 2.0, 3.0, 1.0, 1.0]);
        assert_eq!(Repeat::new(Euclidean::new(3), 0).tangent_size(), 0);
        let c = m.components();
        assert_eq!(c.len(), 2);
        assert_eq!((c[1].ambient.clone(), c[1].tangent.clone()), (3..6, 3..6));
    }

    #[test]
    fn components_of_a_product_follow_each_other() {
        let m = (
            Euclidean::new(2),
            Repeat::new(Euclidean::new(1), 3),
            Euclidean::new(4),
        );
        let c = m.components();
        let ranges: Vec<_> = c
            .iter()
            .map(|c| (c.ambient.clone(), c.tangent.clone()))
            .collect();
        assert_eq!(ranges, [(0..2, 0..2), (2..5, 2..5), (5..9, 5..9)]);
        assert_eq!(Euclidean::new(3).components()[0].tangent, 0..3);
    }
}
