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

/// The columns of a registered module's data file and of its candidates file (comma-joined;
/// `None` for candidates when it is not planned), or `None` when no module has that name.
#[pyfunction]
pub fn module_columns(kind: &str) -> Option<(String, Option<String>)> {
    use nlls::problems::module::Module;
    use nlls::problems::modules::{self, Visitor};
    struct Columns;
    impl Visitor for Columns {
        type Output = (String, Option<String>);
        fn visit<M: Module>(self) -> Self::Output {
            (
                M::FILE_COLUMNS.join(","),
                M::PLANNING.columns().map(|c| c.join(",")),
            )
        }
    }
    modules::visit(kind, Columns)
}
