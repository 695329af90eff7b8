//! The `nlls` command line.

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]

use clap::{Parser, Subcommand};
use nlls::cli;
use nlls::cli::fit::{FitArgs, SolverArg};
use nlls::cli::{CliError, FitOutput};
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
    /// Which measurements to make next: rank candidate poses or points by how much they
    /// shrink the fit's uncertainty and choose the best few.
    Plan(Box<cli::plan::PlanArgs>),
    /// Measure: `nlls bench jacobians KIND FILE` times every Jacobian source of a module on a
    /// file and checks each against dual numbers.
    #[command(subcommand)]
    Bench(BenchCommand),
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

#[derive(Subcommand)]
enum BenchCommand {
    /// Every Jacobian source (analytic, autodiff, numeric) of a module's problem at its start:
    /// time per residual block and the largest difference from autodiff, per unknown.
    Jacobians(cli::bench::JacobianArgs),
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
        Some(Command::Plan(args)) => cli::plan::run(&args).map(|o| {
            if args.json {
                println!("{}", o.json());
            } else {
                print!("{}", o.human());
            }
        }),
        Some(Command::Bench(BenchCommand::Jacobians(args))) => cli::bench::run(&args).map(|o| {
            if args.json {
                println!("{}", o.json());
            } else {
                print!("{}", o.human());
            }
        }),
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
    use cli::fit::Kind;
    if args.known_sigma && !args.kind.is_rows() {
        return Err(CliError::BadInput(format!(
            "--known-sigma applies to the modules of rows ({}: their sigma column)",
            nlls::problems::modules::NAMES.join(", ")
        )));
    }
    if args.kind != Kind::PoseGraph && (args.gauge.is_some() || args.write_g2o.is_some()) {
        return Err(CliError::BadInput(
            "--gauge and --write-g2o apply to pose-graph".into(),
        ));
    }
    match args.kind {
        cli::fit::Kind::Bal => emit(args, &cli::bal::run(args)?, start),
        cli::fit::Kind::Camera => emit(args, &cli::camera::run(args)?, start),
        cli::fit::Kind::Rig => emit(args, &cli::rig::run(args)?, start),
        cli::fit::Kind::PoseGraph => emit(args, &cli::pose_graph::run(args)?, start),
        cli::fit::Kind::HandEyeCorners => emit(args, &cli::hand_eye_corners::run(args)?, start),
        cli::fit::Kind::HandEyePoses => emit(args, &cli::hand_eye_poses::run(args)?, start),
        _ => emit(args, &cli::fit::run(args)?, start),
    }
}

/// Writes the report folder, prints the JSON or the summary, and fails (exit 1) when the
/// estimate is not usable.
fn emit(args: &FitArgs, outcome: &impl FitOutput, start: Instant) -> Result<(), CliError> {
    let total = start.elapsed().as_secs_f64();
    if let Some(dir) = &args.report {
        outcome.write_report(dir, total)?;
    }
    if args.json {
        println!("{}", outcome.json(total));
    } else {
        print!("{}", outcome.human(total));
    }
    if let Some(report) = outcome.report().filter(|r| !r.is_usable()) {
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
