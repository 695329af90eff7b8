//! `nlls fit pose-graph FILE.g2o [--init file|odometry|chordal] [--gauge first|free|prior:T,R]
//! [--write-g2o OUT]`: a pose graph from a g2o file, with the
//! conventions of the other kinds (JSON with `--json`, the iteration log on stderr, `--report
//! DIR`).

use super::CliError;
use super::bal::with_ceres_tolerances;
use super::fit::{FitArgs, solve_warnings, timed_fit};
use super::result::{self, FitKeys, Outliers};
use nlls::Options;
use nlls::problems::pose_graph::{GraphFit, GraphGauge, GraphInit, GraphSettings, PoseGraph};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// A finished fit.
#[derive(Debug, Clone)]
pub struct GraphOutcome {
    /// The file read.
    pub file: String,
    /// The graph.
    pub graph: PoseGraph,
    /// The fit.
    pub fit: GraphFit,
    /// Seconds for reading the file.
    pub load_seconds: f64,
    /// Seconds for the solve (median with `--repeat`).
    pub solve_seconds: f64,
}

/// Fits the file of `args`.
pub fn run(args: &FitArgs) -> Result<GraphOutcome, CliError> {
    if args.marker.is_some()
        || args.export.is_some()
        || args.image_size.is_some()
        || args.model.is_some()
        || args.fix.is_some()
        || args.write_bal.is_some()
    {
        return Err(CliError::BadInput(
            "--marker, --export, --image-size, --model, --fix and --write-bal do not apply to \
             pose-graph"
                .into(),
        ));
    }
    // Ceres' tolerances, as its pose_graph examples and bal use them.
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
    let t = Instant::now();
    let graph = PoseGraph::from_g2o(&args.file).map_err(|e| CliError::BadInput(e.to_string()))?;
    let load_seconds = t.elapsed().as_secs_f64();
    // `--init` names a start here (file, odometry or chordal), not a file of guesses.
    let init: GraphInit = match &args.init {
        None => GraphInit::File,
        Some(name) => name
            .to_str()
            .unwrap_or_default()
            .parse()
            .map_err(|e: String| CliError::BadInput(format!("--init: {e}")))?,
    };
    let settings = GraphSettings {
        loss: args.loss,
        init,
        gauge: args.gauge.unwrap_or_default(),
    };
    let (fit, solve_seconds) =
        timed_fit(args, options, None, |solver| graph.fit(solver, &settings))?;
    if let Some(out) = &args.write_g2o {
        if !fit.solution.report.is_usable() {
            return Err(CliError::Failed(format!(
                "--write-g2o: not written, the solve did not converge ({})",
                fit.solution.report.termination
            )));
        }
        graph
            .write_g2o(out, &fit.vertices)
            .map_err(|e| CliError::BadInput(format!("{}: cannot write: {e}", out.display())))?;
    }
    Ok(GraphOutcome {
        file: args.file.display().to_string(),
        graph,
        fit,
        load_seconds,
        solve_seconds,
    })
}

/// The degrees of freedom of χ²: residuals less free coordinates.
fn dof(o: &GraphOutcome) -> usize {
    let dim = if o.graph.is_3d() { 6 } else { 3 };
    (dim * o.graph.edges().len()).saturating_sub(dim * (o.graph.vertices().len() - 1))
}

/// The JSON object of `--json`.
pub fn json(o: &GraphOutcome, total_seconds: f64) -> Value {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let dim = if o.graph.is_3d() { 6 } else { 3 };
    let n = f.edge_sigmas.len().max(1) as f64;
    let rms = (f.edge_sigmas.iter().map(|s| s * s).sum::<f64>() / n).sqrt();
    let extras: &'static [&'static str] = &[
        "vertices",
        "edges",
        "dimension",
        "chi2",
        "dof",
        "edge_sigmas",
        "init",
        "gauge",
        "free_directions",
    ];
    let keys = FitKeys {
        covariance: Value::Null,
        outliers: Some(Outliers::from_test(
            "edge",
            nlls::solvers::outlier_test(
                &f.edge_sigmas,
                &nlls::solvers::BlockSizes::Uniform(dim),
                nlls::solvers::OUTLIER_FAMILY_RATE,
            ),
            (dim, f.edge_sigmas.len()),
            "sigma",
            false,
        )),
        rms: result::rms(rms, "sigma", &[]),
        timings: result::timings(
            o.load_seconds,
            o.solve_seconds,
            total_seconds,
            &[
                ("start_seconds", f.start_seconds),
                // The split of the solve, as bal gives it: linearizations (with JᵀJ formed),
                // factorizations with their solves, trial costs.
                ("jacobian_seconds", r.timings.jacobian.as_secs_f64()),
                (
                    "linear_solver_seconds",
                    r.timings.linear_solve.as_secs_f64(),
                ),
                ("residual_seconds", r.timings.residual.as_secs_f64()),
            ],
        ),
        extras,
    };
    let mut object = json!({
        "problem": "pose-graph",
        "file": o.file,
        "n": o.graph.edges().len(),
        "vertices": o.graph.vertices().len(),
        "edges": o.graph.edges().len(),
        "dimension": if o.graph.is_3d() { 3 } else { 2 },
        "chi2": f.chi2,
        "dof": dof(o),
        "edge_sigmas": f.edge_sigmas,
        "init": f.init.name(),
        "gauge": f.gauge.to_string(),
        "free_directions": f.free_directions,
        // The poses go to --write-g2o, as bal's to --write-bal.
        "estimate": Value::Null,
        "std_errors": Value::Null,
        "warnings": solve_warnings(&f.warnings, r),
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
    });
    result::add_report(&mut object, r);
    result::fit_extras_only(object, keys)
}

/// The human summary.
pub fn human(o: &GraphOutcome, total_seconds: f64) -> String {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let dof = dof(o);
    let mut s = format!(
        "pose graph {} ({}-D): {} poses, {} edges, {}, start {}\n\
         solver {} / {} Jacobian / {} / loss {}: {} ({} iterations)\n\
         χ² {:.4} on {dof} degrees of freedom ({:.3} per degree); cost {:.6e} → {:.6e}\n",
        o.file,
        if o.graph.is_3d() { 3 } else { 2 },
        o.graph.vertices().len(),
        o.graph.edges().len(),
        match f.gauge {
            GraphGauge::HoldFirst if o.graph.fixed().is_empty() => "the first held".to_string(),
            GraphGauge::HoldFirst => format!("{} held by FIX", o.graph.fixed().len()),
            GraphGauge::Free => "no pose held".to_string(),
            GraphGauge::Prior { sigma_t, sigma_r } =>
                format!("a prior on the first (σ {sigma_t}, {sigma_r} rad)"),
        },
        f.init.name(),
        r.solver,
        r.jacobian,
        r.linear_solver,
        r.loss,
        r.termination,
        r.num_iterations(),
        f.chi2,
        f.chi2 / dof.max(1) as f64,
        r.initial_cost,
        r.final_cost,
    );
    s += &format!("flagged edges: {}\n", f.flagged_edges.len());
    s += &result::summary_end(
        &solve_warnings(&f.warnings, r),
        o.solve_seconds,
        o.load_seconds,
        total_seconds,
    );
    s
}

/// `--report DIR`: report.json, cost.svg and report.html.
pub fn write_report(dir: &Path, o: &GraphOutcome, total_seconds: f64) -> Result<(), CliError> {
    super::plots::write_basic(
        dir,
        "pose-graph",
        json(o, total_seconds),
        &human(o, total_seconds),
        &o.fit.solution.report,
    )
}
