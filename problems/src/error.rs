//! Errors of the problem modules.

use crate::io::DataError;
use nlls_solvers::Solution;
use thiserror::Error;

/// Why a calibration fit could not give an answer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitError {
    /// The measurements are unusable (file, format, values).
    #[error("{0}")]
    Data(#[from] DataError),
    /// The data cannot determine the unknowns.
    #[error("the data cannot determine the unknowns: {0}")]
    Degenerate(String),
    /// The solver failed.
    #[error("solve failed: {0}")]
    Solve(#[from] nlls_solvers::Error),
    /// A robust loss gave zero weight to so many rows that the others cannot determine the
    /// unknowns: its scale is at fault, not the data (the message says which scale to try).
    /// The solver's solution is kept for inspection; its estimate is where the solve
    /// stopped, with every zeroed row unable to move it, not a fit.
    #[error("{message}")]
    LossZeroedRows {
        /// What happened and what to try.
        message: String,
        /// The solve as it ended.
        solution: Box<Solution>,
    },
}
