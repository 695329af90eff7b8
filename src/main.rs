//! The `nlls` command line.

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]

mod cli;

use clap::{Parser, Subcommand};
use cli::CliError;
use cli::fit::{FitArgs, SolverArg};
use nlls::nist;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "nlls",
    version,
    about = "Nonlinear least squares for calibration"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run every module on bundled data and compare with the references (the default).
    Demo,
    /// Fit a measurement file: the transform, how sure it is, which rows are bad.
    Fit(Box<FitArgs>),
    /// Solve every NIST StRD problem in DIR from both starts and score the answers (LRE).
    Nist {
        /// Folder with the NIST `.dat` files.
        dir: PathBuf,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Solver.
        #[arg(long, value_enum, default_value = "lm")]
        solver: SolverArg,
    },
}

fn main() -> ExitCode {
    let start = Instant::now();
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Demo) | None => {
            print!("{}", cli::demo::run());
            Ok(())
        }
        Some(Command::Fit(args)) => fit(&args, start),
        Some(Command::Nist { dir, json, solver }) => run_nist(&dir, json, solver),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("nlls: {e}");
            e.exit_code()
        }
    }
}

fn fit(args: &FitArgs, start: Instant) -> Result<(), CliError> {
    if args.kind == cli::fit::Kind::Bal {
        return fit_bal(args, start);
    }
    if args.kind == cli::fit::Kind::Camera {
        return fit_camera(args, start);
    }
    let outcome = cli::fit::run(args)?;
    let total = start.elapsed().as_secs_f64();
    if let Some(dir) = &args.report {
        cli::plots::write(dir, &outcome, total)?;
    }
    if args.json {
        println!("{}", cli::output::json(&outcome, total));
    } else {
        print!("{}", cli::output::human(&outcome, total));
    }
    if !outcome.solution.report.is_usable() {
        return Err(CliError::Failed(format!(
            "{} (the estimate above is not usable)",
            outcome.solution.report.termination
        )));
    }
    Ok(())
}

fn fit_bal(args: &FitArgs, start: Instant) -> Result<(), CliError> {
    let outcome = cli::bal::run(args)?;
    let total = start.elapsed().as_secs_f64();
    if let Some(dir) = &args.report {
        cli::bal::write_report(dir, &outcome, total)?;
    }
    if args.json {
        println!("{}", cli::bal::json(&outcome, total));
    } else {
        print!("{}", cli::bal::human(&outcome, total));
    }
    let report = &outcome.fit.solution.report;
    if !report.is_usable() {
        return Err(CliError::Failed(format!(
            "{} (the estimate above is not usable)",
            report.termination
        )));
    }
    Ok(())
}

fn fit_camera(args: &FitArgs, start: Instant) -> Result<(), CliError> {
    let outcome = cli::camera::run(args)?;
    let total = start.elapsed().as_secs_f64();
    if let Some(dir) = &args.report {
        cli::camera::write_report(dir, &outcome, total)?;
    }
    if args.json {
        println!("{}", cli::camera::json(&outcome, total));
    } else {
        print!("{}", cli::camera::human(&outcome, total));
    }
    let report = &outcome.fit.solution.report;
    if !report.is_usable() {
        return Err(CliError::Failed(format!(
            "{} (the estimate above is not usable)",
            report.termination
        )));
    }
    Ok(())
}

fn run_nist(dir: &std::path::Path, json: bool, solver: SolverArg) -> Result<(), CliError> {
    let sets = nist::load_dir(dir).map_err(|e| CliError::BadInput(e.to_string()))?;
    if sets.is_empty() {
        return Err(CliError::BadInput(format!(
            "{}: no NIST StRD .dat files",
            dir.display()
        )));
    }
    let cases = nist::solve_all(&sets, solver.into(), &nist::suite_options());
    if json {
        let summary = nist::Summary::of(&cases);
        let v = serde_json::json!({
            "cases": cases,
            "summary": {"lre4": summary.lre4, "lre6": summary.lre6, "mean_lre": summary.mean_lre},
        });
        println!("{v}");
    } else {
        print!("{}", nist::table(&cases));
    }
    Ok(())
}
