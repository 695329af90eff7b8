//! Holding some parameters constant: a manifold with part of its tangent space frozen.

use crate::{Component, Error, Manifold, Scalar};

/// `inner` with the tangent coordinates `fixed` held at zero, so the parameters they move stay
/// where they start (Ceres' `SubsetManifold`, `SetParameterBlockConstant` for a whole block).
///
/// The solver sees only the free coordinates: fewer unknowns, and the covariance and
/// conditioning are those of the free ones. Use it with [`JacobianSource::AutoDiff`] or
/// [`JacobianSource::Numeric`](crate::JacobianSource), which differentiate through
/// [`Manifold::plus`]; an analytic [`Problem::jacobian`](crate::Problem::jacobian) must give
/// the columns of the free coordinates only.
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, JacobianSource, LevenbergMarquardt, Options,
///     Problem, Scalar, Solver, Subset};
///
/// /// y = b0 · exp(b1 · x), with b0 known.
/// struct ExpFit { x: Vec<f64>, y: Vec<f64>, space: Subset<Euclidean> }
///
/// impl Problem for ExpFit {
///     type Manifold = Subset<Euclidean>;
///     fn manifold(&self) -> &Subset<Euclidean> { &self.space }
///     fn num_blocks(&self) -> usize { self.x.len() }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0] * (b[1] * self.x[i]).exp() - self.y[i];
///         Ok(())
///     }
/// }
///
/// let x: Vec<f64> = (0..20).map(|i| 0.1 * i as f64).collect();
/// let y = x.iter().map(|x| 2.0 * (0.7 * x).exp()).collect();
/// let space = Subset::new(Euclidean::new(2), &[0]).unwrap(); // b0 held
/// let problem = ExpFit { x, y, space };
/// let solver = LevenbergMarquardt::new(Options {
///     jacobian: JacobianSource::AutoDiff,
///     ..Options::default()
/// });
/// let s = solver.solve(&problem, &[2.0, 0.1]).unwrap();
/// assert_eq!(s.params[0], 2.0);
/// assert!((s.params[1] - 0.7).abs() < 1e-9);
/// ```
///
/// [`JacobianSource::AutoDiff`]: crate::JacobianSource::AutoDiff
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subset<M> {
    pub(crate) inner: M,
    /// The inner tangent coordinates left free, ascending.
    pub(crate) free: Vec<usize>,
}

impl<M: Manifold> Subset<M> {
    /// `inner` with the tangent coordinates `fixed` (0-based, in any order) held.
    ///
    /// An index beyond the inner tangent size, or one given twice, is an
    /// [`Error::InvalidOptions`]. Holding every coordinate is allowed; a solve then returns
    /// [`Error::NoUnknowns`].
    pub fn new(inner: M, fixed: &[usize]) -> Result<Self, Error> {
        let n = inner.tangent_size();
        let mut held = vec![false; n];
        for &i in fixed {
            match held.get_mut(i) {
                None => {
                    return Err(Error::InvalidOptions(format!(
                        "Subset: tangent coordinate {i} is out of range (the manifold has {n})"
                    )));
                }
                Some(true) => {
                    return Err(Error::InvalidOptions(format!(
                        "Subset: tangent coordinate {i} is held twice"
                    )));
                }
                Some(h) => *h = true,
            }
        }
        let free = (0..n).filter(|&i| !held[i]).collect();
        Ok(Self { inner, free })
    }

    /// The manifold whose coordinates are held.
    pub fn inner(&self) -> &M {
        &self.inner
    }

    /// The free tangent coordinates of the inner manifold, ascending: tangent coordinate `k`
    /// of the subset is `free()[k]` of the inner one.
    pub fn free(&self) -> &[usize] {
        &self.free
    }

    /// The inner tangent vector with `delta` at the free coordinates and zeros elsewhere.
    fn expand<D: Scalar>(&self, delta: &[D]) -> Vec<D> {
        let mut full = vec![D::from(0.0); self.inner.tangent_size()];
        for (&i, &d) in self.free.iter().zip(delta) {
            full[i] = d;
        }
        full
    }
}

impl<M: Manifold> Manifold for Subset<M> {
    fn ambient_size(&self) -> usize {
        self.inner.ambient_size()
    }
    fn tangent_size(&self) -> usize {
        self.free.len()
    }
    fn plus<D: Scalar>(&self, x: &[f64], delta: &[D], out: &mut [D]) {
        self.inner.plus(x, &self.expand(delta), out)
    }
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]) {
        let mut full = vec![D::from(0.0); self.inner.tangent_size()];
        self.inner.minus(y, x, &mut full);
        for (o, &i) in out.iter_mut().zip(&self.free) {
            *o = full[i];
        }
    }
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.inner.retract(x, &self.expand(delta), out)
    }
    fn tangent_scale(&self, x: &[f64], out: &mut [f64]) {
        let mut full = vec![1.0; self.inner.tangent_size()];
        self.inner.tangent_scale(x, &mut full);
        for (o, &i) in out.iter_mut().zip(&self.free) {
            *o = full[i];
        }
    }
    /// The inner manifold's components, each with the free coordinates it keeps (a component
    /// held whole has an empty tangent range).
    fn components(&self) -> Vec<Component> {
        let free_before = |k: usize| self.free.partition_point(|&i| i < k);
        self.inner
            .components()
            .into_iter()
            .map(|c| Component {
                tangent: free_before(c.tangent.start)..free_before(c.tangent.end),
                ambient: c.ambient,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Euclidean;

    #[test]
    fn holds_the_fixed_coordinates() {
        let m = Subset::new(Euclidean::new(4), &[2, 0]).unwrap();
        assert_eq!((m.ambient_size(), m.tangent_size()), (4, 2));
        assert_eq!(m.free(), &[1, 3]);
        let mut out = [0.0; 4];
        m.plus(&[1.0, 2.0, 3.0, 4.0], &[0.5, -1.0], &mut out);
        assert_eq!(out, [1.0, 2.5, 3.0, 3.0]);
        m.retract(&[1.0, 2.0, 3.0, 4.0], &[0.5, -1.0], &mut out);
        assert_eq!(out, [1.0, 2.5, 3.0, 3.0]);
        let mut scale = [0.0; 2];
        m.tangent_scale(&[1.0, -20.0, 3.0, 0.0], &mut scale);
        assert_eq!(scale, [20.0, 1.0]);
    }

    #[test]
    fn bad_indices_are_typed_errors() {
        assert!(matches!(
            Subset::new(Euclidean::new(2), &[2]),
            Err(Error::InvalidOptions(m)) if m.contains("out of range")
        ));
        assert!(matches!(
            Subset::new(Euclidean::new(2), &[1, 1]),
            Err(Error::InvalidOptions(m)) if m.contains("twice")
        ));
        assert_eq!(
            Subset::new(Euclidean::new(2), &[0, 1])
                .unwrap()
                .tangent_size(),
            0
        );
    }
}
