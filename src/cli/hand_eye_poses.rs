//! `nlls fit hand-eye-poses FILE.csv --setup eye-to-hand|eye-in-hand`: hand-eye calibration
//! from measured target poses, with the conventions of the other kinds (JSON with `--json`,
//! the iteration log on stderr, `--report DIR`); the JSON `estimate` has the truth file's
//! keys, so it can be fed back with `--init`.

use super::CliError;
use super::fit::{FitArgs, JacobianArg, solve_warnings, timed_fit};
use super::init::{InitFile, pose_json, vec_json};
use super::result::{self, FitKeys, Outliers};
use nlls::Options;
use nlls::problems::hand_eye_poses::{HandEyePoses, Method, PosesFit, PosesSettings, Setup};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

pub use super::args::{MethodArg, SetupArg, parse_noise};

/// A finished fit.
#[derive(Debug, Clone)]
pub struct PosesOutcome {
    /// The file read.
    pub file: String,
    /// Number of poses.
    pub n: usize,
    /// The fit.
    pub fit: PosesFit,
    /// The loss used.
    pub loss: nlls::Loss,
    /// Seconds for reading the file.
    pub load_seconds: f64,
    /// Seconds for the fit (median with `--repeat`).
    pub solve_seconds: f64,
}

/// Fits the file of `args`.
pub fn run(args: &FitArgs) -> Result<PosesOutcome, CliError> {
    let init = args.init.as_deref().map(InitFile::from_file).transpose()?;
    // The options are checked before the file is read.
    let (setup, _, _) = prepare(args, init.as_ref())?;
    let t = Instant::now();
    let data = if args.file.as_os_str() == "-" {
        HandEyePoses::from_reader(std::io::stdin().lock(), "<stdin>", setup)
    } else {
        HandEyePoses::from_csv(&args.file, setup)
    }
    .map_err(|e| CliError::BadInput(e.to_string()))?;
    fit(args, &data, init.as_ref(), t.elapsed().as_secs_f64())
}

/// Fits loaded pose pairs with the options of `args` (its `file` and `init` are not read:
/// `init` is the parsed guess), as `nlls fit hand-eye-poses` does after reading the file.
/// `data` must have been built for `args`' setup ([`setup`]).
pub fn fit(
    args: &FitArgs,
    data: &HandEyePoses,
    init: Option<&InitFile>,
    load_seconds: f64,
) -> Result<PosesOutcome, CliError> {
    let (_, options, settings) = prepare(args, init)?;
    let (fit, solve_seconds) = timed_fit(args, options, args.init.as_deref(), |solver| {
        data.fit(solver, &settings)
    })?;
    if let Some((format, path)) = super::export::parse_pose(args.export.as_deref())? {
        // The camera in the frame it is fixed to: the base (eye-to-hand), the hand.
        let (parent, pose) = match fit.setup {
            Setup::EyeToHand => ("base_link", fit.estimate[0].inverse()),
            Setup::EyeInHand => ("tool0", fit.estimate[0]),
        };
        let text = super::export::pose_text(format, parent, "camera_link", &pose);
        // The closed forms have no solve to fail.
        let report = fit.solution.as_ref().map(|s| &s.report);
        super::export::write(&path, &text, report)?;
    }
    Ok(PosesOutcome {
        file: args.file.display().to_string(),
        n: data.len(),
        fit,
        loss: args.loss,
        load_seconds,
        solve_seconds,
    })
}

/// Which frames the unknowns connect, from `--setup` or the guess's `setup` key.
pub fn setup(args: &FitArgs, init: Option<&InitFile>) -> Result<Setup, CliError> {
    prepare(args, init).map(|(setup, _, _)| setup)
}

/// The setup, solver options and fit settings of `args` and the guess, checked.
fn prepare(
    args: &FitArgs,
    init: Option<&InitFile>,
) -> Result<(Setup, Options, PosesSettings), CliError> {
    if args.marker.is_some() || args.write_bal.is_some() || args.image_size.is_some() {
        return Err(CliError::BadInput(
            "--marker, --write-bal and --image-size do not apply to hand-eye-poses".into(),
        ));
    }
    super::export::parse_pose(args.export.as_deref())?;
    if !matches!(args.jacobian, JacobianArg::Auto | JacobianArg::Analytic) {
        return Err(CliError::BadInput(
            "hand-eye-poses: the fit uses its analytic Jacobian (checked against dual numbers \
             in the tests); --jacobian must be analytic"
                .into(),
        ));
    }
    let setup: Setup = match (args.setup, init.and_then(|i| i.setup.as_deref())) {
        (Some(s), _) => s.into(),
        (None, Some(name)) => Setup::from_name(name)
            .ok_or_else(|| CliError::BadInput(format!("--init: unknown setup {name:?}")))?,
        (None, None) => {
            return Err(CliError::BadInput(
                "hand-eye-poses needs --setup eye-to-hand (camera fixed, target on the hand) \
                 or --setup eye-in-hand (camera on the hand, target fixed)"
                    .into(),
            ));
        }
    };
    let start = match init {
        None => None,
        Some(i) => Some(i.poses_start(setup)?),
    };
    let options = Options {
        linear_solver: args.linear_solver.into(),
        threads: args.threads as usize,
        max_iterations: args.max_iterations.unwrap_or(100),
        function_tolerance: args.function_tolerance.unwrap_or(1e-10),
        gradient_tolerance: args.gradient_tolerance.unwrap_or(1e-12),
        parameter_tolerance: args.parameter_tolerance.unwrap_or(1e-10),
        damping: args.damping.into(),
        ..Options::default()
    };
    options
        .validate()
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let settings = PosesSettings {
        method: args.method.map_or(Method::Nonlinear, Method::from),
        loss: args.loss,
        noise: args.noise,
        start,
    };
    Ok((setup, options, settings))
}

fn warnings(o: &PosesOutcome) -> Vec<String> {
    match &o.fit.solution {
        Some(s) => solve_warnings(&o.fit.warnings, &s.report),
        None => o.fit.warnings.clone(),
    }
}

/// Standard errors of one pose: `t` in metres, rotation in degrees.
fn se_json(se: &[f64]) -> Value {
    json!({
        "t": [se[0], se[1], se[2]],
        "rot_deg": [se[3].to_degrees(), se[4].to_degrees(), se[5].to_degrees()],
    })
}

/// The JSON object of `--json`.
pub fn json(o: &PosesOutcome, total_seconds: f64) -> Value {
    let f = &o.fit;
    let keys = f.setup.keys();
    let report = f.solution.as_ref().map(|s| &s.report);
    let mut estimate = serde_json::Map::new();
    let mut start = serde_json::Map::new();
    for ((key, e), s) in keys.iter().zip(&f.estimate).zip(&f.start) {
        estimate.insert(key.to_string(), pose_json(e));
        start.insert(key.to_string(), pose_json(s));
    }
    estimate.insert("setup".into(), json!(f.setup.name()));
    let std_errors = f
        .std_errors
        .map(|se| json!({keys[0]: se_json(&se[..6]), keys[1]: se_json(&se[6..])}));
    let (mut order, mut units) = result::pose_coordinates(keys[0]);
    let (second, more) = result::pose_coordinates(keys[1]);
    order.extend(second);
    units.extend(more);
    let covariance = f.covariance.as_ref().map_or(Value::Null, |c| {
        result::covariance(
            &order,
            &units,
            "t along the pose's output frame, rot a small rotation exp(ω) applied on the left, ω in the same frame",
            c,
        )
    });
    // The rows whitened by the noise the weights used, tested as the fit tests them.
    let whitened = f.whitened_row_norms();
    let rms_sigma =
        (whitened.iter().map(|v| v * v).sum::<f64>() / whitened.len().max(1) as f64).sqrt();
    let keys = FitKeys {
        covariance,
        outliers: Some(Outliers::from_test(
            "row",
            f.outlier_test(),
            (6, whitened.len()),
            "sigma",
            false,
        )),
        rms: result::rms(
            rms_sigma,
            "sigma",
            &[
                ("translation", f.rms_translation, "m"),
                ("rotation", f.rms_rotation.to_degrees(), "deg"),
            ],
        ),
        timings: result::timings(o.load_seconds, o.solve_seconds, total_seconds, &[]),
        extras: &[
            "setup",
            "method",
            "convention",
            "solves",
            "noise",
            "camera_position_m",
            "start",
            "excluded_rows",
        ],
    };
    let object = json!({
        "problem": "hand-eye-poses",
        "file": o.file,
        "n": o.n,
        "setup": f.setup.name(),
        "method": f.method.name(),
        "convention": f.setup.meanings(),
        "solver": report.map(|r| r.solver),
        "jacobian": report.map(|r| r.jacobian.to_string()),
        "loss": o.loss.to_string(),
        "termination": report.map_or("closed_form", |r| r.termination.name()),
        "usable": report.is_none_or(|r| r.is_usable()),
        "iterations": f.iterations,
        "solver_events": report.map_or(Vec::new(), |r| r.events.iter().map(|e| e.to_string()).collect()),
        "solves": f.solves,
        "initial_cost": report.map(|r| r.initial_cost),
        "final_cost": report.map(|r| r.final_cost),
        "noise": {
            "t": f.noise.0,
            "rot_deg": f.noise.1.to_degrees(),
            "estimated": f.noise_estimated,
        },
        "rms_translation_mm": f.rms_translation * 1e3,
        "rms_rotation_deg": f.rms_rotation.to_degrees(),
        "estimate": Value::Object(estimate),
        "camera_position_m": vec_json(&f.camera_position()),
        "std_errors": std_errors,
        "covariance_order": "first key t (m), rotation (rad, left), then the second key's",
        "start": Value::Object(start),
        "flagged_rows": f.flagged.iter().map(|r| r.0).collect::<Vec<_>>(),
        "flagged_sigmas": f.flagged.iter().map(|r| r.1).collect::<Vec<_>>(),
        "excluded_rows": f.excluded,
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
        "warnings": warnings(o),
    });
    result::fit(object, keys)
}

/// The human summary: the convention in words, each pose with its standard errors.
pub fn human(o: &PosesOutcome, total_seconds: f64) -> String {
    let f = &o.fit;
    let keys = f.setup.keys();
    let how = match &f.solution {
        Some(s) if f.method == Method::Nonlinear => format!(
            "solver {} / loss {}: {} ({} iterations in {} solves)",
            s.report.solver, o.loss, s.report.termination, f.iterations, f.solves
        ),
        Some(s) => format!("{} model: {}", f.method.name(), s.report.termination),
        None => format!("{} closed form", f.method.name()),
    };
    let mut s = format!(
        "hand-eye calibration from target poses ({}) of {}: {} poses\n{how}\n",
        f.setup.name(),
        o.file,
        o.n
    );
    let noise = if f.noise_estimated {
        "estimated"
    } else {
        "given"
    };
    s += &format!(
        "RMS error of the predicted cTt: {:.3} mm, {:.4}°  (noise {noise}: σ_t {:.3} mm, σ_r {:.4}°)\n",
        f.rms_translation * 1e3,
        f.rms_rotation.to_degrees(),
        f.noise.0 * 1e3,
        f.noise.1.to_degrees()
    );
    for k in 0..2 {
        let p = &f.estimate[k];
        let t = p.translation.vector;
        let (r, pi, y) = p.rotation.euler_angles();
        s += &format!("{}\n", f.setup.meanings()[k]);
        s += &format!(
            "  {} t = ({:.5}, {:.5}, {:.5}) m, rpy = ({:.4}, {:.4}, {:.4})°",
            keys[k],
            t.x,
            t.y,
            t.z,
            r.to_degrees(),
            pi.to_degrees(),
            y.to_degrees()
        );
        if let Some(se) = &f.std_errors {
            let se = &se[6 * k..6 * k + 6];
            s += &format!(
                "\n    ± t ({:.3}, {:.3}, {:.3}) mm, rotation ({:.4}, {:.4}, {:.4})°",
                se[0] * 1e3,
                se[1] * 1e3,
                se[2] * 1e3,
                se[3].to_degrees(),
                se[4].to_degrees(),
                se[5].to_degrees()
            );
        }
        s += "\n";
    }
    let c = f.camera_position();
    s += &format!(
        "camera position in the {}: ({:.5}, {:.5}, {:.5}) m\n",
        match f.setup {
            Setup::EyeToHand => "robot base frame",
            Setup::EyeInHand => "hand frame",
        },
        c.x,
        c.y,
        c.z
    );
    s += &format!("flagged poses: {}\n", f.flagged.len());
    for w in warnings(o) {
        s += &format!("warning: {w}\n");
    }
    s += &format!(
        "time: fit {:.4} s, reading {:.4} s, total {:.4} s\n",
        o.solve_seconds, o.load_seconds, total_seconds
    );
    s
}

/// `--report DIR`: report.json (the JSON, each row's errors, the iterations),
/// residuals_by_row.svg, cost.svg (with a solve) and report.html.
pub fn write_report(dir: &Path, o: &PosesOutcome, total_seconds: f64) -> Result<(), CliError> {
    let mut doc = json(o, total_seconds);
    let f = &o.fit;
    doc["row_translation_errors_mm"] =
        json!(f.row_errors.iter().map(|e| e.0 * 1e3).collect::<Vec<_>>());
    doc["row_rotation_errors_deg"] = json!(
        f.row_errors
            .iter()
            .map(|e| e.1.to_degrees())
            .collect::<Vec<_>>()
    );
    let report = f.solution.as_ref().map(|s| &s.report);
    let write_file = super::plots::start_report(dir, doc, report)?;
    // Each row's size in σ: translation and rotation errors over the noise, combined.
    let sizes: Vec<f64> = f
        .row_errors
        .iter()
        .map(|(t, r)| ((t / f.noise.0).powi(2) + (r / f.noise.1).powi(2)).sqrt())
        .collect();
    let flagged: Vec<usize> = f.flagged.iter().map(|r| r.0).collect();
    write_file(
        "residuals_by_row.svg",
        &super::plots::by_row(&sizes, &flagged, super::plots::Unit::Sigma)?,
    )?;
    let cost = match report {
        Some(r) => {
            write_file("cost.svg", &super::plots::cost_plot(r)?)?;
            r#"<h2>Cost per iteration (last solve)</h2><img src="cost.svg" alt="cost per iteration">"#
        }
        None => "",
    };
    let summary = super::plots::escape(&human(o, total_seconds));
    let log = super::plots::escape(
        &report.map_or("(closed form: no iterations)".into(), |r| r.to_string()),
    );
    write_file(
        "report.html",
        &format!(
            r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>nlls report: hand-eye-poses</title>
<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto}} pre{{background:#f5f5f5;padding:1em;overflow-x:auto}} img{{max-width:100%}}</style>
</head><body>
<h1>nlls fit: hand-eye-poses</h1>
<h2>Result</h2><pre>{summary}</pre>
<h2>Each pose's error (in σ: translation and rotation over their noise)</h2><img src="residuals_by_row.svg" alt="error per pose">
{cost}
<h2>Iteration log</h2><pre>{log}</pre>
<p>All numbers: <a href="report.json">report.json</a>.</p>
</body></html>
"#
        ),
    )?;
    Ok(())
}
