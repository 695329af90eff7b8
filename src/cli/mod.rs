//! The `nlls` command line: argument types, fits of measurement files, output, reports, demo.

pub mod bal;
pub mod camera;
pub mod demo;
pub mod fit;
pub mod init;
pub mod output;
pub mod plots;

use std::fmt;
use std::process::ExitCode;

/// Why a command failed; decides the exit status.
#[derive(Debug, Clone, PartialEq)]
pub enum CliError {
    /// Unusable input (file, options): exit status 2.
    BadInput(String),
    /// The input was fine but no answer could be had: exit status 1.
    Failed(String),
}

impl CliError {
    /// The process exit status.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            CliError::BadInput(_) => ExitCode::from(2),
            CliError::Failed(_) => ExitCode::from(1),
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::BadInput(m) => write!(f, "{m}"),
            CliError::Failed(m) => write!(f, "solve failed: {m}"),
        }
    }
}
