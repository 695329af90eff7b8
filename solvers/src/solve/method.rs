//! The algorithm chosen at run time: [`Method`] names one, [`AnySolver`] runs it. Above the
//! three algorithms, which the rest of the crate does not know about.

use crate::blocks::BlockProblem;
use crate::{
    Error, GaussNewton, LevenbergMarquardt, Observer, Options, Problem, Solution, Solver,
    TrustRegion,
};

/// Which of the three algorithms (Gauss-Newton, Levenberg-Marquardt, trust region), chosen at
/// run time.
///
/// ```
/// use nlls_solvers::{Method, Options, Solver};
/// let solver = Method::LevenbergMarquardt.with_options(Options::default());
/// # let _ = solver;
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// The lecture's Gauss-Newton (with step halving as a safeguard).
    GaussNewton,
    /// Levenberg-Marquardt.
    #[default]
    LevenbergMarquardt,
    /// Levenberg-Marquardt as a trust region (Moré's, MINPACK's `lmder`); dense problems only.
    TrustRegion,
}

impl Method {
    /// A solver of this kind with `options`.
    pub fn with_options(self, options: Options) -> AnySolver {
        AnySolver {
            method: self,
            options,
        }
    }

    /// `gn`, `lm` or `tr`.
    pub fn short_name(&self) -> &'static str {
        match self {
            Method::GaussNewton => "gn",
            Method::LevenbergMarquardt => "lm",
            Method::TrustRegion => "tr",
        }
    }
}

/// A solver whose kind is chosen at run time (see [`Method`]).
#[derive(Debug, Clone, PartialEq)]
pub struct AnySolver {
    /// Which solver.
    pub method: Method,
    /// Its options.
    pub options: Options,
}

impl Solver for AnySolver {
    fn solve_with_observer<P: Problem>(
        &self,
        problem: &P,
        x0: &[f64],
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        match self.method {
            Method::GaussNewton => {
                GaussNewton::new(self.options.clone()).solve_with_observer(problem, x0, observer)
            }
            Method::LevenbergMarquardt => LevenbergMarquardt::new(self.options.clone())
                .solve_with_observer(problem, x0, observer),
            Method::TrustRegion => {
                TrustRegion::new(self.options.clone()).solve_with_observer(problem, x0, observer)
            }
        }
    }

    fn solve_blocks_with_observer(
        &self,
        problem: &mut BlockProblem,
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        match self.method {
            Method::GaussNewton => {
                GaussNewton::new(self.options.clone()).solve_blocks_with_observer(problem, observer)
            }
            Method::LevenbergMarquardt => LevenbergMarquardt::new(self.options.clone())
                .solve_blocks_with_observer(problem, observer),
            Method::TrustRegion => {
                TrustRegion::new(self.options.clone()).solve_blocks_with_observer(problem, observer)
            }
        }
    }
}
