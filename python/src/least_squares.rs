//! `nlls.least_squares`: SciPy's calling convention over nlls' solvers. The residual function
//! and the Jacobian are Python callables (the wrapper in python/nlls makes them return float64
//! arrays). Each residual is a residual block of its own, so that a robust loss applies to each
//! residual as in SciPy; the blocks read one evaluation of all `m` residuals (and of the
//! Jacobian) at the pass's point, so each evaluation is one Python call.
//!
//! Without `jac`, the Jacobian is by forward differences with SciPy's step (`approx_derivative`
//! "2-point": `h_k = √ε·sign(x_k)·max(1, |x_k|)`, the step actually taken after rounding):
//! `n` calls per Jacobian, as SciPy's `method="lm"` spends. The residual at the current point
//! is reused, never evaluated twice. As in SciPy, `nfev` and the `max_nfev` budget leave out
//! the calls of the differences.

use crate::SolveError;
use crate::arrays::matrix;
use nlls::problems::FitError;
use nlls::problems::observability::check_solution;
use nlls::solvers::IterationRecord;
use nlls::{
    Control, Damping, Euclidean, EvalError, JacobianSource, Method, Options, Problem, Scalar,
    Solution, Solver, Termination, TrustRegion,
};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// What the callbacks have done so far.
struct State {
    /// Calls of `fun`, and those of them that were for forward differences.
    nfev: usize,
    differences: usize,
    /// Calls of `jac`.
    njev: usize,
    /// `nfev` (without the differences) and `njev` when the solver last reported an
    /// iteration: what the solve spent, without the evaluations of the analysis at the
    /// solution (which SciPy does not count either).
    spent: (usize, usize),
    /// The first exception a callback raised (or a wrong shape it returned): the solve stops
    /// and it is raised again.
    error: Option<PyErr>,
    /// The last point the residuals were wanted at, and the residuals there.
    r_x: Vec<f64>,
    r: Vec<f64>,
    /// The last point the Jacobian was wanted at, and the Jacobian there (m × n, row-major).
    j_x: Vec<f64>,
    j: Vec<f64>,
}

/// A problem whose residuals and Jacobian are Python callables.
struct Callbacks {
    fun: Py<PyAny>,
    jac: Option<Py<PyAny>>,
    /// SciPy's `diff_step`: the relative step of the forward differences (`None`: √ε with
    /// SciPy's floor of 1 on `|x_k|`).
    diff_step: Option<f64>,
    m: usize,
    manifold: Euclidean,
    state: Mutex<State>,
}

/// The stand-in error of a block whose callback raised; the exception itself is kept.
fn raised() -> EvalError {
    EvalError::OutOfDomain {
        block: 0,
        reason: "a Python callback raised".into(),
    }
}

impl Callbacks {
    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        // No Python code runs under the lock, so no panic can poison it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Keeps the first exception; every later evaluation fails at once.
    fn fail(&self, e: PyErr) -> EvalError {
        self.state().error.get_or_insert(e);
        raised()
    }

    /// One call of `fun` at `x` into `out`.
    fn call_fun(&self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        if self.state().error.is_some() {
            return Err(raised());
        }
        let m = self.m;
        let result = Python::attach(|py| -> PyResult<()> {
            let r = self.fun.call1(py, (PyArray1::from_slice(py, x),))?;
            let r: PyReadonlyArray1<'_, f64> = r.extract(py)?;
            if r.len() != m {
                return Err(PyValueError::new_err(format!(
                    "fun returned {} residuals at one point and {m} at the start",
                    r.len()
                )));
            }
            out.copy_from_slice(r.as_slice()?);
            Ok(())
        });
        self.state().nfev += 1;
        result.map_err(|e| self.fail(e))
    }

    /// The residuals at `x`, evaluated unless they are the last ones; runs `read` on them.
    fn with_residuals<T>(&self, x: &[f64], read: impl FnOnce(&[f64]) -> T) -> Result<T, EvalError> {
        {
            let s = self.state();
            if s.error.is_some() {
                return Err(raised());
            }
            if s.r_x == x {
                return Ok(read(&s.r));
            }
        }
        // A new point, once per pass: the last point's buffer is reused, and the cache stays
        // empty unless the call succeeds.
        let mut r = {
            let mut s = self.state();
            s.r_x.clear();
            std::mem::take(&mut s.r)
        };
        r.resize(self.m, 0.0);
        self.call_fun(x, &mut r)?;
        let mut s = self.state();
        s.r_x.extend_from_slice(x);
        s.r = r;
        Ok(read(&s.r))
    }

    /// The Jacobian at `x`, evaluated unless it is the last one; runs `read` on it.
    fn with_jacobian<T>(&self, x: &[f64], read: impl FnOnce(&[f64]) -> T) -> Result<T, EvalError> {
        {
            let s = self.state();
            if s.j_x == x {
                return Ok(read(&s.j));
            }
        }
        let mut j = {
            let mut s = self.state();
            s.j_x.clear();
            std::mem::take(&mut s.j)
        };
        j.resize(self.m * x.len(), 0.0);
        match &self.jac {
            Some(jac) => self.analytic(jac, x, &mut j)?,
            None => {
                let r = self.with_residuals(x, <[f64]>::to_vec)?;
                self.forward(x, &r, &mut j)?;
            }
        }
        let mut s = self.state();
        s.j_x.extend_from_slice(x);
        s.j = j;
        Ok(read(&s.j))
    }

    /// `jac(x)` (m × n) into `j`, row-major.
    fn analytic(&self, jac: &Py<PyAny>, x: &[f64], j: &mut [f64]) -> Result<(), EvalError> {
        if self.state().error.is_some() {
            return Err(raised());
        }
        let (m, n) = (self.m, x.len());
        let result = Python::attach(|py| -> PyResult<()> {
            let a = jac.call1(py, (PyArray1::from_slice(py, x),))?;
            let a: PyReadonlyArray2<'_, f64> = a.extract(py)?;
            if a.shape() != [m, n] {
                return Err(PyValueError::new_err(format!(
                    "jac returned shape {:?}, expected ({m}, {n})",
                    a.shape()
                )));
            }
            for (row, v) in j.chunks_mut(n).zip(a.as_array().rows()) {
                for (o, &e) in row.iter_mut().zip(v.iter()) {
                    *o = e;
                }
            }
            Ok(())
        });
        self.state().njev += 1;
        result.map_err(|e| self.fail(e))
    }

    /// Forward differences, column by column, from the residuals `r` at `x`.
    fn forward(&self, x: &[f64], r: &[f64], j: &mut [f64]) -> Result<(), EvalError> {
        let n = x.len();
        let (mut xh, mut rh) = (x.to_vec(), vec![0.0; self.m]);
        for k in 0..n {
            let sign = if x[k] >= 0.0 { 1.0 } else { -1.0 };
            let default = f64::EPSILON.sqrt() * sign * x[k].abs().max(1.0);
            xh[k] = match self.diff_step {
                // A relative step that rounds away (x_k = 0, a tiny step) falls back to the
                // default, as in SciPy.
                Some(rel) if x[k] + rel * sign * x[k].abs() != x[k] => {
                    x[k] + rel * sign * x[k].abs()
                }
                _ => x[k] + default,
            };
            // The step actually taken, after rounding of x + h.
            let h = xh[k] - x[k];
            self.call_fun(&xh, &mut rh)?;
            self.state().differences += 1;
            xh[k] = x[k];
            for i in 0..self.m {
                j[i * n + k] = (rh[i] - r[i]) / h;
            }
        }
        Ok(())
    }
}

impl Problem for Callbacks {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.manifold
    }
    fn num_blocks(&self) -> usize {
        self.m
    }
    fn block_size(&self) -> usize {
        1
    }
    /// Only ever called with `f64` (the solve's Jacobian source is `Analytic`: the callbacks
    /// or forward differences); dual parts would come out zero.
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        {
            // Every block of a pass after the first reads the evaluation at the same point.
            let s = self.state();
            let same = s.r_x.len() == x.len() && s.r_x.iter().zip(x).all(|(a, b)| *a == b.re());
            if same && s.error.is_none() {
                r[0] = D::from(s.r[i]);
                return Ok(());
            }
        }
        let xs: Vec<f64> = x.iter().map(|v| v.re()).collect();
        r[0] = D::from(self.with_residuals(&xs, |all| all[i])?);
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        r[0] = self.with_residuals(x, |all| all[i])?;
        let n = x.len();
        self.with_jacobian(x, |all| j.copy_from_slice(&all[i * n..(i + 1) * n]))
    }
}

/// SciPy's `status` for a termination: 1 gradient, 2 cost change, 3 step size, 0 an
/// evaluation or iteration limit, -2 for the stops SciPy has no code for.
fn status(t: Termination) -> i32 {
    match t {
        Termination::GradientTolerance | Termination::ZeroCost => 1,
        Termination::FunctionTolerance => 2,
        Termination::ParameterTolerance => 3,
        Termination::MaxIterations | Termination::ObserverStopped => 0,
        _ => -2,
    }
}

/// Minimizes `½ Σ ρ(fun(x)_i²)` from `x0`; `f0 = fun(x0)` (already evaluated by the wrapper,
/// counted in `nfev`). Returns the fields of SciPy's `OptimizeResult` and nlls' statistics.
#[pyfunction]
#[pyo3(signature = (fun, x0, f0, jac=None, method="lm", loss="none", ftol=1e-8, xtol=1e-8, gtol=None, max_nfev=None, max_iterations=None, damping="running-max", x_scale=None, diff_step=None))]
#[allow(clippy::too_many_arguments)]
pub fn least_squares<'py>(
    py: Python<'py>,
    fun: Py<PyAny>,
    x0: Vec<f64>,
    f0: PyReadonlyArray1<'py, f64>,
    jac: Option<Py<PyAny>>,
    method: &str,
    loss: &str,
    ftol: f64,
    xtol: f64,
    gtol: Option<f64>,
    max_nfev: Option<usize>,
    max_iterations: Option<usize>,
    damping: &str,
    x_scale: Option<Vec<f64>>,
    diff_step: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (n, m) = (x0.len(), f0.len());
    let method = match method {
        "lm" => Method::TrustRegion,
        "lm-damped" => Method::LevenbergMarquardt,
        "gn" => Method::GaussNewton,
        other => {
            return Err(PyValueError::new_err(format!(
                "method must be \"lm\", \"lm-damped\" or \"gn\", got {other:?}"
            )));
        }
    };
    // "lm" bounds the cosine between f and a column of J, as MINPACK; the others `max |Jᵀf|`.
    let gtol = gtol.unwrap_or(if method == Method::TrustRegion {
        1e-8
    } else {
        1e-12
    });
    if x_scale.is_some() && method != Method::TrustRegion {
        return Err(PyValueError::new_err(
            "x_scale is used by method \"lm\" only (the others scale by the Jacobian)",
        ));
    }
    if let Some(h) = diff_step {
        if !(h.is_finite() && h > 0.0) {
            return Err(PyValueError::new_err(format!(
                "diff_step must be positive, got {h}"
            )));
        }
    }
    let damping = Damping::from_name(damping).ok_or_else(|| {
        PyValueError::new_err(format!(
            "damping must be \"auto\", \"running-max\" (MINPACK's) or \"jacobian\" (Ceres'), got {damping:?}"
        ))
    })?;
    let loss = nlls::cli::fit::parse_loss(loss).map_err(PyValueError::new_err)?;
    // SciPy's default budget for "lm": 100 n evaluations, the differences not counted.
    let max_nfev = max_nfev.unwrap_or(100 * n);
    let options = Options {
        function_tolerance: ftol,
        parameter_tolerance: xtol,
        gradient_tolerance: gtol,
        max_iterations: max_iterations.unwrap_or(max_nfev),
        jacobian: JacobianSource::Analytic,
        loss,
        damping,
        ..Options::default()
    };
    options
        .validate()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let problem = Callbacks {
        fun,
        jac,
        diff_step,
        m,
        manifold: Euclidean::new(n),
        state: Mutex::new(State {
            nfev: 1,
            differences: 0,
            njev: 0,
            spent: (1, 0),
            error: None,
            r_x: x0.clone(),
            r: f0.as_slice()?.to_vec(),
            j_x: Vec::new(),
            j: Vec::new(),
        }),
    };
    let solved = py.detach(|| {
        // Stop at once when a callback raised, and at the evaluation budget.
        let mut observer = |_: &IterationRecord, _: &[f64]| {
            let mut s = problem.state();
            s.spent = (s.nfev - s.differences, s.njev);
            if s.error.is_some() || s.spent.0 >= max_nfev {
                Control::Stop
            } else {
                Control::Continue
            }
        };
        // A scale is only accepted with "lm" (checked above).
        match x_scale {
            Some(scale) => TrustRegion::new(options)
                .with_scale(scale)
                .solve_with_observer(&problem, &x0, &mut observer),
            None => method
                .with_options(options)
                .solve_with_observer(&problem, &x0, &mut observer),
        }
    });
    let mut state = problem.state();
    if let Some(e) = state.error.take() {
        return Err(e);
    }
    let solution = solved.map_err(|e| SolveError::new_err(e.to_string()))?;
    drop(state);
    // The residuals and the Jacobian at the solution (evaluated there by the final analysis).
    let x = &solution.params;
    let at_solution =
        |e: EvalError| SolveError::new_err(format!("cannot evaluate at the solution: {e}"));
    let r = problem
        .with_residuals(x, <[f64]>::to_vec)
        .map_err(at_solution)?;
    let j = problem
        .with_jacobian(x, <[f64]>::to_vec)
        .map_err(at_solution)?;
    let state = problem.state();
    if let Some(e) = &state.error {
        return Err(e.clone_ref(py));
    }
    // A solve that stopped before its first iteration spent what the analysis did.
    let (nfev, njev) = if solution.report.num_iterations() == 0 {
        (state.nfev - state.differences, state.njev)
    } else {
        state.spent
    };
    result(py, &solution, &r, &j, nfev, njev, problem.jac.is_some())
}

/// The result dictionary.
fn result<'py>(
    py: Python<'py>,
    solution: &Solution,
    r: &[f64],
    j: &[f64],
    nfev: usize,
    njev: usize,
    analytic: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, n) = (r.len(), solution.params.len());
    let report = &solution.report;
    let d = PyDict::new(py);
    let grad: Vec<f64> = (0..n)
        .map(|k| (0..m).map(|i| j[i * n + k] * r[i]).sum())
        .collect();
    d.set_item("x", PyArray1::from_slice(py, &solution.params))?;
    d.set_item("cost", report.final_cost)?;
    d.set_item("fun", PyArray1::from_slice(py, r))?;
    d.set_item("jac", matrix(py, j.to_vec(), n)?)?;
    d.set_item(
        "optimality",
        grad.iter().fold(0.0f64, |a, g| a.max(g.abs())),
    )?;
    d.set_item("grad", PyArray1::from_vec(py, grad))?;
    d.set_item("active_mask", PyArray1::from_vec(py, vec![0i64; n]))?;
    d.set_item("nfev", nfev)?;
    // SciPy's "lm" reports no Jacobian evaluations when it differences.
    d.set_item("njev", analytic.then_some(njev))?;
    let status = status(report.termination);
    d.set_item("status", status)?;
    d.set_item("message", termination_message(report.termination))?;
    d.set_item("success", report.is_usable() && status > 0)?;
    d.set_item("termination", report.termination.name())?;
    d.set_item("iterations", report.num_iterations())?;
    d.set_item("report", report.to_string())?;
    let names: Vec<String> = (0..n).map(|k| format!("x[{k}]")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let warnings: Vec<String> = match check_solution(solution, &names) {
        Ok(w) => w,
        Err(FitError::Degenerate(m)) => vec![m],
        Err(FitError::LossZeroedRows { message, .. }) => vec![message],
        Err(e) => vec![e.to_string()],
    };
    d.set_item("warnings", warnings)?;
    match &solution.covariance {
        Some(c) => {
            d.set_item("std_errors", PyArray1::from_vec(py, c.std_errors()))?;
            d.set_item("covariance", matrix(py, c.matrix.clone(), c.size)?)?;
        }
        None => {
            d.set_item("std_errors", py.None())?;
            d.set_item("covariance", py.None())?;
        }
    }
    Ok(d)
}

/// What a termination means, in SciPy's words where SciPy has them.
fn termination_message(t: Termination) -> &'static str {
    match t {
        Termination::GradientTolerance => "`gtol` termination condition is satisfied.",
        Termination::FunctionTolerance => "`ftol` termination condition is satisfied.",
        Termination::ParameterTolerance => "`xtol` termination condition is satisfied.",
        Termination::ZeroCost => "The residuals are zero.",
        Termination::MaxIterations | Termination::ObserverStopped => {
            "The maximum number of function evaluations is exceeded."
        }
        Termination::DampingLimit => {
            "The damping grew without bound: no step reduces the cost (at a minimum to rounding, or the Jacobian is wrong)."
        }
        Termination::LineSearchFailed => "The line search found no decrease.",
        Termination::RankDeficient => "The Jacobian is rank-deficient.",
    }
}
