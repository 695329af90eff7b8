//! The pull of flagged rows on an estimate: the refit without them, in standard errors.
//!
//! A loss that does not redescend (Huber, soft L1) bounds each row's influence but does not
//! remove it. Gross errors all on one side then shift the estimate by up to their share times
//! the loss's scale, while the sandwich covariance still reports the spread of the estimate,
//! not its bias. The refit without the rows the outlier test flags measures that shift.

use crate::{Error, EvalError, Manifold, Problem, Scalar, Solution, Solver};

/// `inner` with some residual blocks left out: their residuals (and Jacobian rows) are zero.
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver,
///     WithoutRows};
/// /// The mean of the rows: r_i = x − y_i.
/// struct Mean(Vec<f64>, Euclidean);
/// impl Problem for Mean {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.1 }
///     fn num_blocks(&self) -> usize { self.0.len() }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = x[0] - self.0[i];
///         Ok(())
///     }
/// }
/// let mean = Mean(vec![1.0, 2.0, 3.0, 100.0], Euclidean::new(1));
/// let kept = WithoutRows::new(&mean, &[3]).unwrap();
/// let s = LevenbergMarquardt::default().solve(&kept, &[0.0]).unwrap();
/// assert!((s.params[0] - 2.0).abs() < 1e-6, "{}", s.params[0]);
/// ```
#[derive(Debug, Clone)]
pub struct WithoutRows<'a, P> {
    inner: &'a P,
    left_out: Vec<bool>,
}

impl<'a, P: Problem> WithoutRows<'a, P> {
    /// `inner` without the blocks `rows` (0-based, any order; repeats allowed). A row beyond
    /// the blocks is an [`Error::InvalidOptions`].
    pub fn new(inner: &'a P, rows: &[usize]) -> Result<Self, Error> {
        let m = inner.num_blocks();
        let mut left_out = vec![false; m];
        for &r in rows {
            *left_out.get_mut(r).ok_or_else(|| {
                Error::InvalidOptions(format!("row {r} left out of a problem of {m} rows"))
            })? = true;
        }
        Ok(Self { inner, left_out })
    }
}

impl<P: Problem> Problem for WithoutRows<'_, P> {
    type Manifold = P::Manifold;

    fn manifold(&self) -> &P::Manifold {
        self.inner.manifold()
    }

    fn num_blocks(&self) -> usize {
        self.inner.num_blocks()
    }

    fn block_size(&self) -> usize {
        self.inner.block_size()
    }

    fn residual<D: Scalar>(
        &self,
        params: &[D],
        block: usize,
        out: &mut [D],
    ) -> Result<(), EvalError> {
        if self.left_out[block] {
            out.iter_mut().for_each(|v| *v = D::from(0.0));
            return Ok(());
        }
        self.inner.residual(params, block, out)
    }

    fn has_analytic_jacobian(&self) -> bool {
        self.inner.has_analytic_jacobian()
    }

    fn jacobian(
        &self,
        x: &[f64],
        block: usize,
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError> {
        if self.left_out[block] {
            residual.fill(0.0);
            jacobian.fill(0.0);
            return Ok(());
        }
        self.inner.jacobian(x, block, residual, jacobian)
    }
}

/// How far some rows pull an estimate: the full fit less the refit without them.
#[derive(Debug, Clone, PartialEq)]
pub struct Pull {
    /// The rows left out of the refit.
    pub rows: Vec<usize>,
    /// The refit's estimate (ambient coordinates).
    pub refit: Vec<f64>,
    /// `full ⊟ refit` in the full fit's tangent coordinates: how far the rows moved the
    /// estimate (the refit is `full ⊞ (−shift)`).
    pub shift: Vec<f64>,
    /// `shift` over the full fit's standard error of each coordinate.
    pub shift_sigmas: Vec<f64>,
    /// Whether the refit converged ([`Report::is_usable`](crate::Report::is_usable)).
    pub refit_usable: bool,
}

impl Pull {
    /// The largest `|shift_sigmas|` and the coordinate it is on.
    pub fn max_sigmas(&self) -> (usize, f64) {
        self.shift_sigmas
            .iter()
            .enumerate()
            .map(|(i, s)| (i, s.abs()))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a })
    }
}

/// The pull of `rows` on the `solution` of `problem`: refits without them by `solver` from the
/// solution and compares, in the solution's standard errors.
///
/// Needs the solution's covariance (a [`Error::InvalidOptions`] without it); the refit's
/// failure is its error.
pub fn pull<P: Problem, S: Solver>(
    solver: &S,
    problem: &P,
    solution: &Solution,
    rows: &[usize],
) -> Result<Pull, Error> {
    let covariance = solution.covariance.as_ref().ok_or_else(|| {
        Error::InvalidOptions("the pull of rows needs the fit's covariance".into())
    })?;
    let kept = WithoutRows::new(problem, rows)?;
    let refit = solver.solve(&kept, &solution.params)?;
    let manifold = problem.manifold();
    let mut back = vec![0.0; manifold.tangent_size()];
    manifold.minus(&refit.params, &solution.params, &mut back);
    let shift: Vec<f64> = back.iter().map(|v| -v).collect();
    let shift_sigmas = shift
        .iter()
        .zip(covariance.std_errors())
        .map(|(s, se)| if se > 0.0 { s / se } else { 0.0 })
        .collect();
    Ok(Pull {
        rows: rows.to_vec(),
        refit: refit.params.clone(),
        shift,
        shift_sigmas,
        refit_usable: refit.report.is_usable(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Euclidean, LevenbergMarquardt};

    /// The mean of the rows: r_i = x − y_i.
    struct Mean(Vec<f64>, Euclidean);

    impl Problem for Mean {
        type Manifold = Euclidean;
        fn manifold(&self) -> &Euclidean {
            &self.1
        }
        fn num_blocks(&self) -> usize {
            self.0.len()
        }
        fn block_size(&self) -> usize {
            1
        }
        fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
            r[0] = x[0] - self.0[i];
            Ok(())
        }
    }

    #[test]
    fn the_pull_of_a_row_is_its_share_of_the_mean_in_standard_errors() {
        let y = vec![1.0, 2.0, 3.0, 2.5, 1.5, 100.0];
        let mean = Mean(y.clone(), Euclidean::new(1));
        let lm = LevenbergMarquardt::default();
        let s = lm.solve(&mean, &[0.0]).unwrap();
        let p = pull(&lm, &mean, &s, &[5]).unwrap();
        assert!(p.refit_usable);
        // Without the last row the mean is 2; the full mean is 110/6.
        let full: f64 = y.iter().sum::<f64>() / 6.0;
        assert!((p.refit[0] - 2.0).abs() < 1e-6, "{}", p.refit[0]);
        assert!((p.shift[0] - (full - 2.0)).abs() < 1e-6, "{}", p.shift[0]);
        let se = s.covariance.as_ref().unwrap().std_errors()[0];
        assert!((p.shift_sigmas[0] - p.shift[0] / se).abs() < 1e-12);
        assert_eq!(p.max_sigmas(), (0, p.shift_sigmas[0].abs()));
    }

    #[test]
    fn bad_rows_and_a_missing_covariance_are_typed_errors() {
        let mean = Mean(vec![1.0, 2.0, 3.0], Euclidean::new(1));
        assert!(matches!(
            WithoutRows::new(&mean, &[3]),
            Err(Error::InvalidOptions(_))
        ));
        let lm = LevenbergMarquardt::default();
        let mut s = lm.solve(&mean, &[0.0]).unwrap();
        s.covariance = None;
        assert!(matches!(
            pull(&lm, &mean, &s, &[0]),
            Err(Error::InvalidOptions(_))
        ));
    }
}
