//! The `nlls` command line: argument types, fits of measurement files, output, reports, demo.

pub mod args;
pub mod bal;
pub mod bench;
pub mod camera;
pub mod demo;
pub mod export;
pub mod fit;
pub mod hand_eye_corners;
pub mod hand_eye_poses;
pub mod init;
pub mod output;
pub mod plan;
pub mod plots;
pub mod pose_graph;
pub mod result;
pub mod rig;

use std::fmt;
use std::path::Path;
use std::process::ExitCode;

/// Parses the words that follow `program` (e.g. `"nlls fit"`) as the command line would, for
/// callers that are not the binary (the Python package), so that both accept, refuse and
/// explain the same options; a refusal is [`CliError::BadInput`] with clap's message.
pub(crate) fn parse_words<C, I, S>(program: &str, words: I) -> Result<C, CliError>
where
    C: clap::Parser,
    I: IntoIterator<Item = S>,
    S: Into<std::ffi::OsString> + Clone,
{
    let argv =
        std::iter::once(std::ffi::OsString::from(program)).chain(words.into_iter().map(Into::into));
    C::try_parse_from(argv)
        .map_err(|e| CliError::BadInput(e.render().to_string().trim_end().to_string()))
}

/// A finished `nlls fit` of any kind, as the command prints it.
pub trait FitOutput {
    /// The solve's report (`None` for a closed form alone).
    fn report(&self) -> Option<&nlls::Report>;
    /// The `--json` object.
    fn json(&self, total_seconds: f64) -> serde_json::Value;
    /// The human summary.
    fn human(&self, total_seconds: f64) -> String;
    /// Writes the `--report DIR` folder.
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError>;
}

impl FitOutput for fit::Outcome {
    fn report(&self) -> Option<&nlls::Report> {
        Some(&self.solution.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        output::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        output::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        plots::write(dir, self, total_seconds)
    }
}

impl FitOutput for bal::BalOutcome {
    fn report(&self) -> Option<&nlls::Report> {
        Some(&self.fit.solution.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        bal::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        bal::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        bal::write_report(dir, self, total_seconds)
    }
}

impl FitOutput for camera::CameraOutcome {
    fn report(&self) -> Option<&nlls::Report> {
        Some(&self.fit.solution.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        camera::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        camera::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        camera::write_report(dir, self, total_seconds)
    }
}

impl FitOutput for rig::RigOutcome {
    fn report(&self) -> Option<&nlls::Report> {
        Some(&self.fit.solution.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        rig::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        rig::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        rig::write_report(dir, self, total_seconds)
    }
}

impl FitOutput for hand_eye_corners::CornersOutcome {
    fn report(&self) -> Option<&nlls::Report> {
        Some(&self.fit.solution.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        hand_eye_corners::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        hand_eye_corners::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        hand_eye_corners::write_report(dir, self, total_seconds)
    }
}

impl FitOutput for pose_graph::GraphOutcome {
    fn report(&self) -> Option<&nlls::Report> {
        Some(&self.fit.solution.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        pose_graph::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        pose_graph::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        pose_graph::write_report(dir, self, total_seconds)
    }
}

impl FitOutput for hand_eye_poses::PosesOutcome {
    fn report(&self) -> Option<&nlls::Report> {
        self.fit.solution.as_ref().map(|s| &s.report)
    }
    fn json(&self, total_seconds: f64) -> serde_json::Value {
        hand_eye_poses::json(self, total_seconds)
    }
    fn human(&self, total_seconds: f64) -> String {
        hand_eye_poses::human(self, total_seconds)
    }
    fn write_report(&self, dir: &Path, total_seconds: f64) -> Result<(), CliError> {
        hand_eye_poses::write_report(dir, self, total_seconds)
    }
}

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
