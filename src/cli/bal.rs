//! `nlls fit bal FILE.txt`: bundle adjustment of a BAL file, with the conventions of the other
//! kinds (JSON on stdout with `--json`, the iteration log on stderr, `--report DIR`), and
//! `--write-bal OUT.txt` for the solved parameters.

use super::CliError;
use super::fit::{FitArgs, JacobianArg, LinearArg, LoggingSolver, map_fit_error, solve_warnings};
use super::result::{self, FitKeys, Outliers};
use nlls::problems::bundle_adjustment::{
    BalJacobian, BalProblem, BehindCameras, BundleFit, BundleSettings,
};
use nlls::{Method, Options};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// Ceres' defaults, which `nlls fit bal` takes where the command line is silent: a BAL cost
/// is a sum over 10⁴–10⁶ observations whose own statistical spread is √(2/dof), 10⁻³–10⁻²
/// of it, so a relative decrease below 10⁻⁶ changes nothing a user can see.
pub const BAL_FUNCTION_TOLERANCE: f64 = 1e-6;
/// Ceres' default gradient tolerance.
pub const BAL_GRADIENT_TOLERANCE: f64 = 1e-10;
/// Ceres' default parameter tolerance.
pub const BAL_PARAMETER_TOLERANCE: f64 = 1e-8;
/// Ceres' default iteration limit.
pub const BAL_MAX_ITERATIONS: usize = 50;

/// `options` with the tolerances, iteration limit and damping of `args`, Ceres' tolerances
/// where the command line is silent (`nlls fit bal` and `nlls fit camera`).
pub fn with_ceres_tolerances(args: &FitArgs, options: Options) -> Options {
    Options {
        max_iterations: args.max_iterations.unwrap_or(BAL_MAX_ITERATIONS),
        function_tolerance: args.function_tolerance.unwrap_or(BAL_FUNCTION_TOLERANCE),
        gradient_tolerance: args.gradient_tolerance.unwrap_or(BAL_GRADIENT_TOLERANCE),
        parameter_tolerance: args.parameter_tolerance.unwrap_or(BAL_PARAMETER_TOLERANCE),
        damping: args.damping.into(),
        sparse_ordering: args.ordering.into(),
        ..options
    }
}

/// A finished bundle adjustment.
#[derive(Debug, Clone)]
pub struct BalOutcome {
    /// The file read.
    pub file: String,
    /// The problem at the solution.
    pub bal: BalProblem,
    /// The fit.
    pub fit: BundleFit,
    /// Seconds for reading the file.
    pub load_seconds: f64,
    /// Seconds for building the block problem and solving it (median with `--repeat`).
    pub solve_seconds: f64,
    /// Seconds of the solver call alone, in the same run.
    pub solver_seconds: f64,
    /// Threads used.
    pub threads: usize,
}

/// Solves the BAL file of `args` (`--repeat` times after a warm-up, median solve time).
pub fn run(args: &FitArgs) -> Result<BalOutcome, CliError> {
    if args.file.as_os_str() == "-" {
        return Err(CliError::BadInput(
            "bal reads a file, not standard input".into(),
        ));
    }
    // The options are checked before the file is read.
    prepare(args)?;
    let t = Instant::now();
    let start = BalProblem::read(&args.file).map_err(|e| CliError::BadInput(e.to_string()))?;
    adjust(args, start, t.elapsed().as_secs_f64())
}

/// Bundle-adjusts a loaded problem with the options of `args` (its `file` is not read), as
/// `nlls fit bal` does after reading the file; `--write-bal` writes the solution.
pub fn adjust(
    args: &FitArgs,
    start: BalProblem,
    load_seconds: f64,
) -> Result<BalOutcome, CliError> {
    let (options, settings) = prepare(args)?;
    let method: Method = args.solver.into();
    let plain = method.with_options(options);
    let logging = LoggingSolver::new(&plain);
    let solve =
        |mut bal: BalProblem, quiet: bool| -> Result<(BalProblem, BundleFit, f64), CliError> {
            let t = Instant::now();
            let fit = if quiet {
                bal.bundle_adjust(&plain, &settings)
            } else {
                bal.bundle_adjust(&logging, &settings)
            }
            .map_err(|e| map_fit_error(e, None))?;
            Ok((bal, fit, t.elapsed().as_secs_f64()))
        };
    let quiet = args.quiet || args.json;
    // One run solves the file's problem in place: a copy would double its memory.
    let (bal, fit, solve_seconds) = if args.repeat <= 1 {
        solve(start, quiet)?
    } else {
        solve(start.clone(), true)?; // warm-up
        let mut runs = Vec::new();
        for _ in 0..args.repeat {
            runs.push(solve(start.clone(), true)?);
        }
        runs.sort_by(|a, b| a.2.total_cmp(&b.2));
        runs.swap_remove(runs.len() / 2)
    };
    if let Some(out) = &args.write_bal {
        bal.write(out)
            .map_err(|e| CliError::Failed(format!("{}: cannot write: {e}", out.display())))?;
    }
    let solver_seconds = fit.solution.report.timings.total.as_secs_f64();
    Ok(BalOutcome {
        solver_seconds,
        file: args.file.display().to_string(),
        bal,
        fit,
        load_seconds,
        solve_seconds,
        threads: args.threads as usize,
    })
}

/// The solver options and bundle settings of `args`, checked.
fn prepare(args: &FitArgs) -> Result<(Options, BundleSettings), CliError> {
    if args.export.is_some() {
        return Err(CliError::BadInput(
            "--export applies to camera, hand-eye and hand-eye-poses only".into(),
        ));
    }
    if args.marker.is_some() || args.init.is_some() {
        return Err(CliError::BadInput(
            "--marker and --init do not apply to bal: the file holds the start".into(),
        ));
    }
    if matches!(args.linear_solver, LinearArg::Qr | LinearArg::Cholesky) {
        return Err(CliError::BadInput(
            "bal: --linear-solver must be auto, dense-schur, sparse-schur or sparse-cholesky (a \
             dense factorization of every camera and point would not fit in memory)"
                .into(),
        ));
    }
    let options = with_ceres_tolerances(
        args,
        Options {
            linear_solver: args.linear_solver.into(),
            threads: args.threads as usize,
            ..Options::default()
        },
    );
    options
        .validate()
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let settings = BundleSettings {
        jacobian: match args.jacobian {
            JacobianArg::Auto | JacobianArg::Analytic => BalJacobian::Analytic,
            JacobianArg::Autodiff => BalJacobian::AutoDiff,
            JacobianArg::Numeric => BalJacobian::Numeric,
        },
        loss: args.loss,
    };
    Ok((options, settings))
}

/// The JSON object of `--json`.
pub fn json(o: &BalOutcome, total_seconds: f64) -> Value {
    let r = &o.fit.solution.report;
    let t = &r.timings;
    let (jacobian, linear, residual) = (
        t.jacobian.as_secs_f64(),
        t.linear_solve.as_secs_f64(),
        t.residual.as_secs_f64(),
    );
    // Residuals of a solve that did not converge say nothing about the observations.
    let tested = r.is_usable().then(|| o.fit.solution.outlier_test());
    let other = (o.solver_seconds - jacobian - linear - residual).max(0.0);
    let keys = FitKeys {
        covariance: Value::Null,
        outliers: tested.clone().map(|t| {
            Outliers::from_test(
                "observation",
                t,
                (2, o.fit.solution.block_norms.len()),
                "px",
                o.fit.solution.studentized_norms.is_some(),
            )
        }),
        rms: result::rms(o.fit.rms_px, "px", &[]),
        timings: result::timings(
            o.load_seconds,
            o.solve_seconds,
            total_seconds,
            &[
                ("solver_seconds", o.solver_seconds),
                ("jacobian_seconds", jacobian),
                ("linear_solver_seconds", linear),
                ("residual_seconds", residual),
                ("other_seconds", other),
                ("build_seconds", o.fit.build_seconds),
                // Deprecated names of the same.
                ("jacobian_s", jacobian),
                ("linear_solver_s", linear),
                ("residual_s", residual),
                ("other_s", other),
                ("build_s", o.fit.build_seconds),
            ],
        ),
        extras: &[
            "cameras",
            "points",
            "observations",
            "threads",
            "accepted_iterations",
            "linear_solver_iterations",
            "initial_rms_px",
            "behind_camera",
        ],
    };
    let object = json!({
        "problem": "bal",
        "file": o.file,
        "cameras": o.bal.cameras.len(),
        "points": o.bal.points.len(),
        "observations": o.bal.observations.len(),
        "n": o.bal.observations.len(),
        "solver": r.solver,
        "jacobian": r.jacobian,
        "linear_solver": r.linear_solver,
        "loss": r.loss.to_string(),
        "threads": o.threads,
        "termination": r.termination.name(),
        "usable": r.is_usable(),
        "iterations": r.num_iterations(),
        "solver_events": r.events.iter().map(|e| e.to_string()).collect::<Vec<_>>(),
        "accepted_iterations": r.num_accepted(),
        "linear_solver_iterations": r.linear_iterations(),
        "initial_cost": o.fit.initial_cost,
        "final_cost": o.fit.final_cost,
        "initial_rms_px": o.fit.initial_rms_px,
        "rms_px": o.fit.rms_px,
        "solver_seconds": o.solver_seconds,
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
        // The cameras and points are written by --write-bal, not printed.
        "estimate": Value::Null,
        "std_errors": Value::Null,
        "behind_camera": {
            "at_start": behind_json(&o.fit.behind_at_start),
            "at_solution": behind_json(&o.fit.behind_at_solution),
        },
        "outlier_observations": tested.as_ref().map(|t| t.rows.clone()),
        "outlier_test": tested.as_ref().map(|t| json!({
            "family_rate": nlls::solvers::OUTLIER_FAMILY_RATE,
            "sigma_px": t.sigma,
        })),
        "warnings": warnings(o),
    });
    result::fit(object, keys)
}

/// The count of observations behind their camera and the worst of them.
fn behind_json(b: &BehindCameras) -> Value {
    json!({
        "count": b.count,
        "worst": b.worst.iter().map(|w| json!({
            "observation": w.observation,
            "camera": w.camera,
            "point": w.point,
            "depth": w.depth,
        })).collect::<Vec<_>>(),
    })
}

fn warnings(o: &BalOutcome) -> Vec<String> {
    solve_warnings(&o.fit.warnings, &o.fit.solution.report)
}

/// The human summary.
pub fn human(o: &BalOutcome, total_seconds: f64) -> String {
    let r = &o.fit.solution.report;
    let t = &r.timings;
    let mut s = format!(
        "bundle adjustment of {}: {} cameras, {} points, {} observations\n\
         solver {} / {} Jacobian / {} / loss {} / {} thread(s)\n\
         {} ({} iterations, {} accepted)\n\
         cost ½Σ‖r‖²: {:.6e} → {:.6e} px²\n\
         RMS reprojection error: {:.4} px → {:.4} px\n\
         time: solve {:.3} s (Jacobian {:.3} s, linear solver {:.3} s, cost {:.3} s; \
         building the problem {:.3} s), reading {:.3} s, total {:.3} s\n",
        o.file,
        o.bal.cameras.len(),
        o.bal.points.len(),
        o.bal.observations.len(),
        r.solver,
        r.jacobian,
        r.linear_solver,
        r.loss,
        o.threads,
        r.termination,
        r.num_iterations(),
        r.num_accepted(),
        o.fit.initial_cost,
        o.fit.final_cost,
        o.fit.initial_rms_px,
        o.fit.rms_px,
        o.solver_seconds,
        t.jacobian.as_secs_f64(),
        t.linear_solve.as_secs_f64(),
        t.residual.as_secs_f64(),
        o.fit.build_seconds,
        o.load_seconds,
        total_seconds,
    );
    let (start, end) = (&o.fit.behind_at_start, &o.fit.behind_at_solution);
    if start.count + end.count > 0 {
        let worst: Vec<String> = (end.worst.iter().take(3))
            .map(|w| {
                format!(
                    "{} (camera {}, point {}, P_z {:.3e})",
                    w.observation, w.camera, w.point, w.depth
                )
            })
            .collect();
        s += &format!(
            "observations with the point behind the camera (P_z > 0): {} at the start, {} at \
             the solution{}{}\n",
            start.count,
            end.count,
            if worst.is_empty() {
                ""
            } else {
                "; farthest behind: "
            },
            worst.join(", ")
        );
    }
    if r.is_usable() {
        let outliers = o.fit.solution.outlier_test();
        let worst: Vec<String> = outliers
            .rows
            .iter()
            .take(5)
            .map(|&k| {
                let ob = &o.bal.observations[k];
                format!(
                    "{k} (camera {}, point {}: {:.2} px)",
                    ob.camera, ob.point, o.fit.solution.block_norms[k]
                )
            })
            .collect();
        s += &format!(
            "outlier observations: {} (χ² test, 1 % false alarms per file; pixel noise σ̂ {:.3} \
             px){}{}\n",
            outliers.rows.len(),
            outliers.sigma,
            if worst.is_empty() { "" } else { ": " },
            worst.join(", ")
        );
    } else {
        s += "outlier observations: not tested (the solve did not converge)\n";
    }
    for w in warnings(o) {
        s += &format!("warning: {w}\n");
    }
    s
}

/// `--report DIR`: report.json (the JSON plus per-observation residuals and the iterations),
/// cost.svg and residual_histogram.svg.
pub fn write_report(dir: &Path, o: &BalOutcome, total_seconds: f64) -> Result<(), CliError> {
    let mut doc = json(o, total_seconds);
    doc["observation_residuals_px"] = json!(o.fit.solution.block_norms);
    let write_file = super::plots::start_report(dir, doc, Some(&o.fit.solution.report))?;
    write_file(
        "cost.svg",
        &super::plots::cost_plot(&o.fit.solution.report)?,
    )?;
    write_file(
        "residual_histogram.svg",
        &super::plots::histogram(&o.fit.solution.block_norms, super::plots::Unit::Pixel)?,
    )?;
    Ok(())
}
