//! The `nlls` command line.

use clap::{Parser, Subcommand, ValueEnum};
use nlls::Method;
use nlls::nist;
use std::path::PathBuf;
use std::process::ExitCode;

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

#[derive(Clone, Copy, ValueEnum)]
enum SolverArg {
    Lm,
    Gn,
}

impl From<SolverArg> for Method {
    fn from(s: SolverArg) -> Self {
        match s {
            SolverArg::Lm => Method::LevenbergMarquardt,
            SolverArg::Gn => Method::GaussNewton,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run every module on bundled data and compare with the references (the default).
    Demo,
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
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Nist { dir, json, solver }) => run_nist(&dir, json, solver.into()),
        Some(Command::Demo) | None => demo(),
    }
}

fn run_nist(dir: &std::path::Path, json: bool, method: Method) -> ExitCode {
    let sets = match nist::load_dir(dir) {
        Ok(s) if !s.is_empty() => s,
        Ok(_) => {
            eprintln!("nlls: {}: no NIST StRD .dat files", dir.display());
            return ExitCode::from(2);
        }
        Err(e) => {
            eprintln!("nlls: {e}");
            return ExitCode::from(2);
        }
    };
    let cases = nist::solve_all(&sets, method, &nist::suite_options());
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
    ExitCode::SUCCESS
}

/// The bundled data, relative to the crate (the repository root).
fn bundled(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn demo() -> ExitCode {
    println!(
        "nlls demo: the NIST StRD nonlinear regression suite (bundled in data/nist), Levenberg-Marquardt\n"
    );
    run_nist(&bundled("data/nist"), false, Method::LevenbergMarquardt)
}
