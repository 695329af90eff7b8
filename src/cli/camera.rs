//! `nlls fit camera FILE.csv`: camera calibration from a planar target, with the conventions
//! of the other kinds (JSON with `--json`, the iteration log on stderr, `--report DIR`); the
//! JSON `estimate` has the truth file's keys, so it can be fed back with `--init`.

use super::CliError;
use super::args::ModelArg;
use super::bal::with_ceres_tolerances;
use super::fit::{FitArgs, solve_warnings, timed_fit};
use super::init::{InitFile, pose_json};
use super::result::{self, FitKeys, Outliers};
use nlls::Options;
use nlls::problems::camera::{CalibrationSettings, CameraData, CameraFit, CameraModel};
use plotters::prelude::*;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// The initial Levenberg-Marquardt damping of `nlls fit camera`, relative to diag(JᵀJ).
pub const CAMERA_INITIAL_DAMPING: f64 = 1e-8;

/// The iteration limit of `nlls fit camera --model rational` (and the thin prism) unless
/// `--max-iterations` says otherwise.
pub const RATIONAL_MAX_ITERATIONS: usize = 300;

pub use super::args::parse_image_size;

/// A finished calibration.
#[derive(Debug, Clone)]
pub struct CameraOutcome {
    /// The file read.
    pub file: String,
    /// The corners.
    pub data: CameraData,
    /// The settings used.
    pub settings: CalibrationSettings,
    /// The fit.
    pub fit: CameraFit,
    /// Seconds for reading the file.
    pub load_seconds: f64,
    /// Seconds for the start and the solve (median with `--repeat`).
    pub solve_seconds: f64,
}

/// Calibrates the file of `args`.
pub fn run(args: &FitArgs) -> Result<CameraOutcome, CliError> {
    let init = args.init.as_deref().map(InitFile::from_file).transpose()?;
    // The options are checked before the file is read.
    setup(args, init.as_ref())?;
    let t = Instant::now();
    let data = if args.file.as_os_str() == "-" {
        CameraData::from_reader(std::io::stdin().lock(), "<stdin>")
    } else {
        CameraData::from_csv(&args.file)
    }
    .map_err(|e| CliError::BadInput(e.to_string()))?;
    calibrate(args, data, init.as_ref(), t.elapsed().as_secs_f64())
}

/// Calibrates loaded corners with the options of `args` (its `file` and `init` are not read:
/// `init` is the parsed guess), as `nlls fit camera` does after reading the file.
pub fn calibrate(
    args: &FitArgs,
    data: CameraData,
    init: Option<&InitFile>,
    load_seconds: f64,
) -> Result<CameraOutcome, CliError> {
    let (options, settings) = setup(args, init)?;
    let (fit, solve_seconds) = timed_fit(args, options, args.init.as_deref(), |solver| {
        data.calibrate(solver, &settings)
    })?;
    if let Some((format, path)) = super::export::parse(args.export.as_deref())? {
        let size = settings.image_size.ok_or_else(|| {
            CliError::BadInput("--export needs --image-size (the files record it)".into())
        })?;
        let text = super::export::camera_text(format, &fit.camera, size, fit.rms_px)?;
        super::export::write(&path, &text, Some(&fit.solution.report))?;
    }
    Ok(CameraOutcome {
        file: args.file.display().to_string(),
        data,
        settings,
        fit,
        load_seconds,
        solve_seconds,
    })
}

/// The solver options and calibration settings of `args` and the guess, checked.
pub(super) fn setup(
    args: &FitArgs,
    init: Option<&InitFile>,
) -> Result<(Options, CalibrationSettings), CliError> {
    if args.marker.is_some() || args.write_bal.is_some() {
        return Err(CliError::BadInput(
            "--marker and --write-bal do not apply to camera".into(),
        ));
    }
    if super::export::parse(args.export.as_deref())?.is_some() && args.image_size.is_none() {
        return Err(CliError::BadInput(
            "--export needs --image-size (the files record it)".into(),
        ));
    }
    // Ceres' tolerances, as for bal: the start is within a few percent, and a relative
    // decrease below 1e-6 moves the RMS error by less than 1e-6 of itself (10⁻⁷ px).
    let mut options = with_ceres_tolerances(
        args,
        Options {
            linear_solver: args.linear_solver.into(),
            // The closed-form start is within a few percent: the Gauss-Newton model holds
            // from the first step, and Ceres' initial damping (1e-4 of diag JᵀJ) only holds
            // back the correlated distortion terms for 3 extra iterations (`cargo bench
            // --bench camera` prints them: 4 at 1e-8, 7 at 1e-4, at 20 and 200 views, the
            // same minimum). A step that fails still raises the damping.
            initial_damping: CAMERA_INITIAL_DAMPING,
            threads: args.threads as usize,
            ..Options::default()
        },
    );
    // The rational terms' numerator and denominator share a nearly null direction (a
    // common factor of both): from the closed form, Levenberg-Marquardt follows that valley
    // for 20–75 iterations, past Ceres' 50.
    let model_arg = match &args.model {
        None => None,
        Some(ModelArg::One(m)) => Some(*m),
        Some(ModelArg::PerCamera(_)) => {
            return Err(CliError::BadInput(
                "--model CAMERA=MODEL is for a rig (nlls fit rig); a camera takes one model".into(),
            ));
        }
    };
    if matches!(
        model_arg,
        Some(CameraModel::Rational | CameraModel::RationalThinPrism)
    ) && args.max_iterations.is_none()
    {
        options.max_iterations = RATIONAL_MAX_ITERATIONS;
    }
    options
        .validate()
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    // The model: --model, else the guess's, else opencv; a guess of another model is refused.
    let start = init.and_then(|i| i.camera.clone());
    let model = match (model_arg, &start) {
        (Some(m), Some(k)) if k.model != m => {
            return Err(CliError::BadInput(format!(
                "--init: the guess is a {} camera and --model is {m}",
                k.model
            )));
        }
        (Some(m), _) => m,
        (None, Some(k)) => k.model,
        (None, None) => CameraModel::OpenCv,
    };
    let mut settings = CalibrationSettings {
        image_size: args.image_size.or(init.and_then(|i| i.image_size)),
        model,
        loss: args.loss,
        fix_aspect_ratio: args.fix_aspect_ratio,
        jacobian: args.jacobian.into(),
        start,
        ..CalibrationSettings::default()
    };
    if let Some(poses) = init.and_then(|i| i.c_t_t.as_ref()) {
        if settings.start.is_none() {
            return Err(CliError::BadInput(
                "--init: c_T_t needs the camera key too".into(),
            ));
        }
        settings.start_poses = Some(
            poses
                .iter()
                .map(|p| p.to_pose("c_T_t"))
                .collect::<Result<_, _>>()?,
        );
    }
    if let Some(fix) = &args.fix {
        settings = settings
            .try_with_fixed(fix)
            .map_err(|e| CliError::BadInput(format!("--fix: {e}")))?;
    }
    Ok((options, settings))
}

/// `{"model": …, "fx": …, …}`: a camera's values by name (`with_model` names the model
/// first, as `estimate.camera` does, so it can be fed back with `--init`).
pub(super) fn camera_json(model: CameraModel, v: &[f64], with_model: bool) -> Value {
    let mut map = serde_json::Map::new();
    if with_model {
        map.insert("model".into(), json!(model.name()));
    }
    for (k, v) in model.param_names().iter().zip(v) {
        map.insert(k.to_string(), json!(v));
    }
    Value::Object(map)
}

fn warnings(o: &CameraOutcome) -> Vec<String> {
    solve_warnings(&o.fit.warnings, &o.fit.solution.report)
}

/// The JSON object of `--json`.
pub fn json(o: &CameraOutcome, total_seconds: f64) -> Value {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let model = f.camera.model;
    let param_names = model.param_names();
    let fixed: Vec<&str> = param_names
        .iter()
        .enumerate()
        .filter(|(i, _)| o.settings.is_fixed(*i))
        .map(|(_, n)| *n)
        .collect();
    let names: Vec<String> = param_names.iter().map(|n| format!("camera.{n}")).collect();
    let units: Vec<&str> = (0..param_names.len())
        .map(|i| if i < 4 { "px" } else { "1" })
        .collect();
    let keys = FitKeys {
        covariance: f.covariance.as_ref().map_or(Value::Null, |c| {
            result::covariance(
                &names,
                &units,
                "the intrinsics themselves (zero for held ones)",
                c,
            )
        }),
        outliers: Some(Outliers::from_test(
            "corner",
            f.solution.outlier_test(),
            (2, f.solution.block_norms.len()),
            "px",
            f.solution.studentized_norms.is_some(),
        )),
        rms: result::rms(f.rms_px, "px", &[]),
        timings: result::timings(o.load_seconds, o.solve_seconds, total_seconds, &[]),
        extras: &[
            "views",
            "view_ids",
            "image_size",
            "fixed",
            "fix_aspect_ratio",
            "view_rms_px",
            "start",
            "flagged_corner_errors_px",
            "flagged_views",
        ],
    };
    let mut object = json!({
        "problem": "camera",
        "file": o.file,
        "n": o.data.len(),
        "views": o.data.num_views(),
        "view_ids": f.view_ids,
        "image_size": o.settings.image_size,
        "fixed": fixed,
        "fix_aspect_ratio": o.settings.fix_aspect_ratio,
        "rms_px": f.rms_px,
        "view_rms_px": f.view_rms_px,
        "estimate": {
            "camera": camera_json(model, &f.camera.params, true),
            "c_T_t": f.poses.iter().map(pose_json).collect::<Vec<_>>(),
            "image_size": o.settings.image_size,
        },
        "std_errors": f.std_errors.as_ref().map(|s| {
            let mut v = json!({"camera": camera_json(model, s, false)});
            if let Some(p) = &f.pose_std_errors {
                v["c_T_t"] = p
                    .iter()
                    .map(|e| json!({
                        "translation_m": e.translation,
                        "rotation_deg": e.rotation.map(f64::to_degrees),
                    }))
                    .collect();
            }
            v
        }),
        "start": {"camera": camera_json(model, &f.start.params, true)},
        "flagged_corners": f.flagged_corners.iter().map(|c| c.0).collect::<Vec<_>>(),
        "flagged_corner_errors_px": f.flagged_corners.iter().map(|c| c.1).collect::<Vec<_>>(),
        "flagged_views": f.flagged_views.iter().map(|&v| f.view_ids[v]).collect::<Vec<_>>(),
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
        "warnings": warnings(o),
    });
    result::add_report(&mut object, r);
    result::fit(object, keys)
}

/// The human summary.
pub fn human(o: &CameraOutcome, total_seconds: f64) -> String {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let mut s = format!(
        "camera calibration of {} ({} model): {} corners in {} views{}\n\
         solver {} / {} Jacobian / loss {}: {} ({} iterations)\n\
         RMS reprojection error {:.4} px\n",
        o.file,
        f.camera.model,
        o.data.len(),
        o.data.num_views(),
        o.settings
            .image_size
            .map_or(String::new(), |[w, h]| format!(", image {w}×{h}")),
        r.solver,
        r.jacobian,
        r.loss,
        r.termination,
        r.num_iterations(),
        f.rms_px,
    );
    let k = &f.camera.params;
    let names = f.camera.model.param_names();
    let width = names.iter().map(|n| n.len()).max().unwrap_or(3);
    for (i, name) in names.iter().enumerate() {
        let held = o.settings.is_fixed(i) || (i == 0 && o.settings.fix_aspect_ratio);
        let se = match (&f.std_errors, held) {
            (_, true) => "held".to_string(),
            (Some(se), false) => format!("± {:.3e}", se[i]),
            (None, false) => "± ?".to_string(),
        };
        let unit = if i < 4 { " px" } else { "" };
        s += &format!("  {name:<width$} {:>14.6}{unit:<3}  {se}\n", k[i]);
    }
    if let Some(p) = &f.pose_std_errors {
        // The views' pose errors at a glance: the largest of each kind.
        let worst = |m: fn(&nlls::problems::camera::PoseStdErrors) -> f64| {
            p.iter().map(m).fold(0.0, f64::max)
        };
        s += &format!(
            "view poses: ± {:.3} mm in translation, ± {:.4}° in rotation at most (per view in --json)\n",
            1e3 * worst(|e| e.translation.iter().cloned().fold(0.0, f64::max)),
            worst(|e| e.rotation.iter().cloned().fold(0.0, f64::max)).to_degrees(),
        );
    }
    s += "per-view RMS (px):";
    for (id, rms) in f.view_ids.iter().zip(&f.view_rms_px) {
        s += &format!(" {id}:{rms:.3}");
    }
    s += "\n";
    let worst: Vec<String> = f
        .flagged_corners
        .iter()
        .take(5)
        .map(|&(i, e)| {
            let c = &o.data.corners()[i];
            format!("row {i} (view {}, {e:.2} px)", f.view_ids[c.view])
        })
        .collect();
    s += &format!(
        "flagged corners: {}{}{}\n",
        f.flagged_corners.len(),
        if worst.is_empty() { "" } else { ": " },
        worst.join(", ")
    );
    s += &result::summary_end(&warnings(o), o.solve_seconds, o.load_seconds, total_seconds);
    s
}

fn plot_error(e: impl std::fmt::Display) -> CliError {
    CliError::Failed(format!("cannot draw the report: {e}"))
}

/// The residual vectors over the image, magnified so the largest is 5 % of the width.
fn residual_plot(o: &CameraOutcome) -> Result<String, CliError> {
    let residuals = o.fit.residuals(&o.data);
    let corners = o.data.corners();
    let [w, h] = o.settings.image_size.unwrap_or_else(|| {
        let (mu, mv) = corners.iter().fold((1.0f64, 1.0f64), |(a, b), c| {
            (a.max(c.uv[0] + 1.0), b.max(c.uv[1] + 1.0))
        });
        [mu.ceil() as u32, mv.ceil() as u32]
    });
    let largest = residuals
        .iter()
        .map(|e| e[0].hypot(e[1]))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-12);
    let gain = 0.05 * w as f64 / largest;
    let mut flagged = vec![false; corners.len()];
    for &(i, _) in &o.fit.flagged_corners {
        flagged[i] = true;
    }
    let mut svg = String::new();
    {
        let width = 800u32;
        let height = (width as f64 * h as f64 / w as f64).round() as u32 + 60;
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("reprojection errors over the image (×{gain:.0})"),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(50)
            // v grows downwards, as in the image.
            .build_cartesian_2d(0.0..w as f64, h as f64..0.0)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("u (px)")
            .y_desc("v (px)")
            .draw()
            .map_err(plot_error)?;
        chart
            .draw_series(corners.iter().zip(&residuals).zip(&flagged).filter_map(
                |((c, e), &bad)| {
                    let colour = if bad { RED } else { BLUE };
                    e[0].is_finite().then(|| {
                        PathElement::new(
                            vec![
                                (c.uv[0], c.uv[1]),
                                (c.uv[0] + gain * e[0], c.uv[1] + gain * e[1]),
                            ],
                            colour.stroke_width(1),
                        )
                    })
                },
            ))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The RMS error of each view.
fn view_plot(o: &CameraOutcome) -> Result<String, CliError> {
    let rms = &o.fit.view_rms_px;
    let top = rms.iter().copied().fold(0.0, f64::max).max(1e-12) * 1.1;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 360)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("RMS reprojection error per view", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..rms.len() as f64, 0.0..top)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("view (in id order)")
            .y_desc("px")
            .draw()
            .map_err(plot_error)?;
        chart
            .draw_series(rms.iter().enumerate().map(|(i, &v)| {
                let colour = if o.fit.flagged_views.contains(&i) {
                    RED
                } else {
                    BLUE
                };
                Rectangle::new(
                    [(i as f64 + 0.1, 0.0), (i as f64 + 0.9, v)],
                    colour.mix(0.7).filled(),
                )
            }))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The offline page of the report: the summary, the plots, the iteration log.
fn html(o: &CameraOutcome, total_seconds: f64) -> String {
    let summary = super::plots::escape(&human(o, total_seconds));
    let log = super::plots::escape(&o.fit.solution.report.to_string());
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>nlls report: camera</title>
<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto}} pre{{background:#f5f5f5;padding:1em;overflow-x:auto}} img{{max-width:100%}}</style>
</head><body>
<h1>nlls fit: camera</h1>
<h2>Result</h2><pre>{summary}</pre>
<h2>Reprojection errors over the image</h2><img src="residual_vectors.svg" alt="error vectors over the image">
<h2>RMS error per view</h2><img src="view_rms.svg" alt="RMS error per view">
<h2>Cost per iteration</h2><img src="cost.svg" alt="cost per iteration">
<h2>Iteration log</h2><pre>{log}</pre>
<p>All numbers: <a href="report.json">report.json</a>.</p>
</body></html>
"#
    )
}

/// `--report DIR`: report.json (the JSON, each corner's error vector and the iterations),
/// cost.svg, residual_vectors.svg, view_rms.svg and report.html.
pub fn write_report(dir: &Path, o: &CameraOutcome, total_seconds: f64) -> Result<(), CliError> {
    let mut doc = json(o, total_seconds);
    doc["corner_residuals_px"] = json!(o.fit.residuals(&o.data));
    let write_file = super::plots::start_report(dir, doc, Some(&o.fit.solution.report))?;
    write_file(
        "cost.svg",
        &super::plots::cost_plot(&o.fit.solution.report)?,
    )?;
    write_file("residual_vectors.svg", &residual_plot(o)?)?;
    write_file("view_rms.svg", &view_plot(o)?)?;
    write_file("report.html", &html(o, total_seconds))?;
    Ok(())
}
