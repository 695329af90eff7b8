//! `nlls._nlls`, the compiled half of the Python package `nlls` (python/nlls wraps it).
//!
//! - [`fits`]: the problem modules from NumPy arrays, with `nlls fit`'s options, JSON and
//!   summary;
//! - [`least_squares`]: a SciPy-style solver over Python callbacks;
//! - [`plan`]: `nlls plan`, which measurements to make next;
//! - [`lens`]: a calibrated camera's projection, unprojection and undistortion maps.
//! - [`arrays`]: NumPy arrays to the modules' measurements, shapes and values checked.
//!
//! Bad input raises `ValueError`; a solve that cannot give an answer raises
//! `nlls.SolveError`, with the CLI's messages. The solves release the GIL.

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]

pub mod arrays;
pub mod fits;
pub mod least_squares;
pub mod lens;
pub mod plan;

use nlls::cli::CliError;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    _nlls,
    SolveError,
    PyException,
    "The input was fine but the solve could not give an answer (degenerate data, no convergence)."
);

/// The CLI's error as the Python exception of its kind: bad input is a `ValueError`, a failed
/// solve a [`SolveError`].
pub fn to_py_err(e: CliError) -> PyErr {
    match e {
        CliError::BadInput(m) => PyValueError::new_err(m),
        CliError::Failed(m) => SolveError::new_err(m),
    }
}

/// The extension module.
#[pymodule]
fn _nlls(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SolveError", m.py().get_type::<SolveError>())?;
    m.add_function(wrap_pyfunction!(fits::fit_module, m)?)?;
    m.add_function(wrap_pyfunction!(fits::calibrate_camera, m)?)?;
    m.add_function(wrap_pyfunction!(fits::calibrate_rig, m)?)?;
    m.add_function(wrap_pyfunction!(fits::fit_hand_eye_corners, m)?)?;
    m.add_function(wrap_pyfunction!(lens::camera_project, m)?)?;
    m.add_function(wrap_pyfunction!(lens::camera_unproject, m)?)?;
    m.add_function(wrap_pyfunction!(lens::camera_undistort_maps, m)?)?;
    m.add_function(wrap_pyfunction!(fits::fit_hand_eye_poses, m)?)?;
    m.add_function(wrap_pyfunction!(fits::bundle_adjust, m)?)?;
    m.add_function(wrap_pyfunction!(fits::fit_pose_graph, m)?)?;
    m.add_function(wrap_pyfunction!(least_squares::least_squares, m)?)?;
    m.add_function(wrap_pyfunction!(plan::plan, m)?)?;
    m.add_function(wrap_pyfunction!(plan::module_columns, m)?)?;
    Ok(())
}
