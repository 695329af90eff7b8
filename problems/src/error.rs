//! Errors of the problem modules.

use crate::io::DataError;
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
}
