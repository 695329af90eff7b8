//! `nlls plan` from Python: the command's arguments as words, run with the GIL released.

use crate::to_py_err;
use nlls::cli::plan::{parse_plan_args, run};
use pyo3::prelude::*;

/// Runs `nlls plan` on `words` (its arguments after `nlls plan`); returns the `--json` object
/// as text and the human summary.
#[pyfunction]
pub fn plan(py: Python<'_>, words: Vec<String>) -> PyResult<(String, String)> {
    let args = parse_plan_args(words).map_err(to_py_err)?;
    let outcome = py.detach(|| run(&args)).map_err(to_py_err)?;
    Ok((outcome.json().to_string(), outcome.human()))
}
