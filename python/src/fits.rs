//! The problem modules from NumPy arrays: each function builds the module's measurements from
//! the arrays (their only copy), parses `nlls fit`'s options from `words`, fits with the GIL
//! released, and returns the CLI's JSON, its summary and the covariance.

use crate::arrays::{points, poses, sigmas};
use crate::to_py_err;
use nlls::cli::CliError;
use nlls::cli::fit::{Measurements, fit_measurements, parse_fit_args};
use nlls::cli::init::InitFile;
use nlls::cli::output;
use nlls::problems::hand_eye::HandEye;
use nlls::problems::io::DataError;
use nlls::problems::pivot::Pivot;
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::problems::sphere::Sphere;
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::time::Instant;

/// What a fit returns to the Python wrapper: the `--json` object as text, the human summary,
/// and the covariance of the tangent coordinates (n × n) when the data determine it.
pub type FitReturn<'py> = (String, String, Option<Bound<'py, PyArray2<f64>>>);

/// Applies the optional per-row σ (`with_sigmas`) to freshly built measurements.
macro_rules! with_sigmas {
    ($data:expr, $sigma:expr) => {
        match sigmas($sigma.as_ref()) {
            Some(s) => $data.and_then(|d| d.with_sigmas(s)),
            None => $data,
        }
    };
}

/// Point pairs `a_i ≈ aTb · b_i`: `a`, `b` of shape `(n, 3)`.
#[pyfunction]
#[pyo3(signature = (a, b, sigma=None, words=Vec::new(), init=None))]
pub fn fit_registration<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn<'py>> {
    let t = Instant::now();
    let data = with_sigmas!(Registration::new(points("a", &a)?, points("b", &b)?), sigma);
    run(
        py,
        "registration",
        data.map(Measurements::Registration),
        t,
        words,
        init,
    )
}

/// Arm poses `armTh` (`(n, 4, 4)` or `(n, 7)`) and the marker seen by the camera `c_p`
/// (`(n, 3)`); `--marker` in `words` makes it ver.1.
#[pyfunction]
#[pyo3(signature = (arm_t_h, c_p, sigma=None, words=Vec::new(), init=None))]
pub fn fit_hand_eye<'py>(
    py: Python<'py>,
    arm_t_h: PyReadonlyArrayDyn<'py, f64>,
    c_p: PyReadonlyArray2<'py, f64>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn<'py>> {
    let t = Instant::now();
    let data = with_sigmas!(
        HandEye::new(poses("arm_T_h", &arm_t_h)?, points("c_p", &c_p)?),
        sigma
    );
    run(
        py,
        "hand-eye",
        data.map(Measurements::HandEye),
        t,
        words,
        init,
    )
}

/// Points on a plane, `(n, 3)`.
#[pyfunction]
#[pyo3(signature = (points_, sigma=None, words=Vec::new(), init=None))]
pub fn fit_plane<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn<'py>> {
    let t = Instant::now();
    let data = with_sigmas!(Plane::new(points("points", &points_)?), sigma);
    run(py, "plane", data.map(Measurements::Plane), t, words, init)
}

/// Points on a sphere, `(n, 3)`.
#[pyfunction]
#[pyo3(signature = (points_, sigma=None, words=Vec::new(), init=None))]
pub fn fit_sphere<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn<'py>> {
    let t = Instant::now();
    let data = with_sigmas!(Sphere::new(points("points", &points_)?), sigma);
    run(py, "sphere", data.map(Measurements::Sphere), t, words, init)
}

/// Arm poses rotating a tool about a fixed point (`(n, 4, 4)` or `(n, 7)`).
#[pyfunction]
#[pyo3(signature = (arm_t_h, sigma=None, words=Vec::new(), init=None))]
pub fn fit_pivot<'py>(
    py: Python<'py>,
    arm_t_h: PyReadonlyArrayDyn<'py, f64>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn<'py>> {
    let t = Instant::now();
    let data = with_sigmas!(Pivot::new(poses("arm_T_h", &arm_t_h)?), sigma);
    run(py, "pivot", data.map(Measurements::Pivot), t, words, init)
}

/// Parses the options, fits without the GIL, and renders the outcome as the CLI does.
fn run<'py>(
    py: Python<'py>,
    kind: &str,
    data: Result<Measurements, DataError>,
    start: Instant,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn<'py>> {
    let data = data.map_err(|e| PyValueError::new_err(e.to_string()))?;
    let load_seconds = start.elapsed().as_secs_f64();
    let mut argv = vec![kind.to_string(), "<arrays>".to_string()];
    argv.extend(words);
    let args = parse_fit_args(argv).map_err(to_py_err)?;
    let init = init
        .map(|text| InitFile::from_json(&text, "init"))
        .transpose()
        .map_err(to_py_err)?;
    let quiet = args.quiet;
    let outcome = py
        .detach(|| fit_measurements(&args, &data, init.as_ref(), load_seconds, quiet))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    let json = output::json(&outcome, total).to_string();
    let summary = output::human(&outcome, total);
    let covariance = match &outcome.solution.covariance {
        Some(c) => {
            let rows: Vec<Vec<f64>> = c.matrix.chunks(c.size).map(<[f64]>::to_vec).collect();
            Some(
                PyArray2::from_vec2(py, &rows)
                    .map_err(|e| to_py_err(CliError::Failed(e.to_string())))?,
            )
        }
        None => None,
    };
    Ok((json, summary, covariance))
}
