//! `nlls fit rig FILE.csv`: a rig of cameras fixed to each other, calibrated jointly from
//! the corners, with the conventions of the other kinds (JSON with `--json`, the iteration
//! log on stderr, `--report DIR`).

use super::CliError;
use super::args::ModelArg;
use super::bal::with_ceres_tolerances;
use super::camera::{CAMERA_INITIAL_DAMPING, camera_json};
use super::fit::{FitArgs, solve_warnings, timed_fit};
use super::init::pose_json;
use super::result::{self, FitKeys, Outliers};
use nlls::Options;
use nlls::problems::camera::CameraModel;
use nlls::problems::rig::{RigData, RigFit, RigSettings};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// A finished rig calibration.
#[derive(Debug, Clone)]
pub struct RigOutcome {
    /// The file read.
    pub file: String,
    /// The corners.
    pub data: RigData,
    /// The settings used.
    pub settings: RigSettings,
    /// The fit.
    pub fit: RigFit,
    /// Seconds for reading the file.
    pub load_seconds: f64,
    /// Seconds for the start (each camera alone) and the joint solve (median with
    /// `--repeat`).
    pub solve_seconds: f64,
}

/// Calibrates the rig file of `args`.
pub fn run(args: &FitArgs) -> Result<RigOutcome, CliError> {
    let (options, settings) = setup(args)?;
    let t = Instant::now();
    let data = if args.file.as_os_str() == "-" {
        RigData::from_reader(std::io::stdin().lock(), "<stdin>")
    } else {
        RigData::from_csv(&args.file)
    }
    .map_err(|e| CliError::BadInput(e.to_string()))?;
    calibrate(args, data, options, settings, t.elapsed().as_secs_f64())
}

/// Calibrates loaded corners with the options of `args`, as `nlls fit rig` does after
/// reading the file.
pub fn calibrate(
    args: &FitArgs,
    data: RigData,
    options: Options,
    settings: RigSettings,
    load_seconds: f64,
) -> Result<RigOutcome, CliError> {
    let (fit, solve_seconds) = timed_fit(args, options, None, |solver| {
        data.calibrate(solver, &settings)
    })?;
    if let Some((format, path)) = super::export::parse(args.export.as_deref())? {
        let size = settings.image_size.ok_or_else(|| {
            CliError::BadInput("--export needs --image-size (the files record it)".into())
        })?;
        let text = super::export::rig_text(format, &fit.cameras, &fit.rig, size)?;
        super::export::write(&path, &text, Some(&fit.solution.report))?;
    }
    Ok(RigOutcome {
        file: args.file.display().to_string(),
        data,
        settings,
        fit,
        load_seconds,
        solve_seconds,
    })
}

/// The solver options and rig settings of `args`, checked.
pub fn setup(args: &FitArgs) -> Result<(Options, RigSettings), CliError> {
    if args.marker.is_some()
        || args.write_bal.is_some()
        || args.init.is_some()
        || args.fix_aspect_ratio
    {
        return Err(CliError::BadInput(
            "--marker, --write-bal, --init and --fix-aspect-ratio do not apply to rig".into(),
        ));
    }
    if super::export::parse(args.export.as_deref())?.is_some() && args.image_size.is_none() {
        return Err(CliError::BadInput(
            "--export needs --image-size (the files record it)".into(),
        ));
    }
    camera_settings(args)
}

/// The solver options and the cameras' settings of `args` (`--model`, `--fix`, the loss, the
/// Jacobian, the image size), for a rig and for hand-eye from corners.
pub(super) fn camera_settings(args: &FitArgs) -> Result<(Options, RigSettings), CliError> {
    let (model, models) = match &args.model {
        None => (CameraModel::OpenCv, Vec::new()),
        Some(ModelArg::One(m)) => (*m, Vec::new()),
        Some(ModelArg::PerCamera(v)) => (CameraModel::OpenCv, v.clone()),
    };
    let mut options = with_ceres_tolerances(
        args,
        Options {
            linear_solver: args.linear_solver.into(),
            // As a camera's: the start is each camera's own minimum, where the Gauss-Newton
            // model holds.
            initial_damping: CAMERA_INITIAL_DAMPING,
            threads: args.threads as usize,
            ..Options::default()
        },
    );
    if models
        .iter()
        .chain([&model])
        .any(|m| matches!(m, CameraModel::Rational | CameraModel::RationalThinPrism))
        && args.max_iterations.is_none()
    {
        options.max_iterations = super::camera::RATIONAL_MAX_ITERATIONS;
    }
    options
        .validate()
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let mut settings = RigSettings {
        model,
        models,
        image_size: args.image_size,
        loss: args.loss,
        jacobian: args.jacobian.into(),
        ..RigSettings::default()
    };
    if let Some(fix) = &args.fix {
        settings = settings
            .try_with_fixed(fix)
            .map_err(|e| CliError::BadInput(format!("--fix: {e}")))?;
    }
    Ok((options, settings))
}

fn warnings(o: &RigOutcome) -> Vec<String> {
    solve_warnings(&o.fit.warnings, &o.fit.solution.report)
}

/// The JSON object of `--json`.
pub fn json(o: &RigOutcome, total_seconds: f64) -> Value {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let per_camera: Vec<(String, f64)> = f
        .camera_rms_px
        .iter()
        .enumerate()
        .map(|(k, &v)| (format!("camera {k}"), v))
        .collect();
    let components: Vec<(&str, f64, &str)> = per_camera
        .iter()
        .map(|(n, v)| (n.as_str(), *v, "px"))
        .collect();
    let units = result::coordinate_units(&f.covariance_order);
    let keys = FitKeys {
        covariance: f.covariance.as_ref().map_or(Value::Null, |c| {
            result::covariance(
                &f.covariance_order,
                &units,
                "each camera's free parameters; each free rig pose perturbed as rig_T_cam · T(q), \
                 the translation along the camera's axes and the rotation about them",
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
        rms: result::rms(f.rms_px, "px", &components),
        timings: result::timings(
            o.load_seconds,
            o.solve_seconds,
            total_seconds,
            &[
                ("start_seconds", f.start_seconds),
                (
                    "joint_seconds",
                    f.solution.report.timings.total.as_secs_f64(),
                ),
            ],
        ),
        extras: &[
            "cameras",
            "instants",
            "instant_ids",
            "image_size",
            "fixed",
            "camera_rms_px",
            "instant_rms_px",
            "shared_instants",
            "start",
            "flagged_instants",
        ],
    };
    let n = o.data.num_cameras();
    let shared = o.data.shared_instants();
    let mut object = json!({
        "problem": "rig",
        "file": o.file,
        "n": o.data.len(),
        "cameras": n,
        "instants": o.data.num_instants(),
        "instant_ids": f.instant_ids,
        "image_size": o.settings.image_size,
        "fixed": o.settings.held.iter().map(ToString::to_string).collect::<Vec<_>>(),
        "camera_rms_px": f.camera_rms_px,
        "instant_rms_px": f.instant_rms_px,
        "shared_instants": shared.chunks(n.max(1)).map(<[usize]>::to_vec).collect::<Vec<_>>(),
        "estimate": {
            "cameras": f.cameras.iter().map(|c| camera_json(c.model, &c.params, true)).collect::<Vec<_>>(),
            "rig": f.rig.iter().map(pose_json).collect::<Vec<_>>(),
            "rig_T_t": f.targets.iter().map(pose_json).collect::<Vec<_>>(),
            "image_size": o.settings.image_size,
        },
        "std_errors": match (&f.camera_std_errors, &f.rig_std_errors) {
            (Some(c), Some(p)) => json!({
                "cameras": c.iter().zip(&f.cameras).map(|(s, cam)| camera_json(cam.model, s, false)).collect::<Vec<_>>(),
                "rig": p.iter().map(|e| json!({
                    "translation_m": e.translation,
                    "rotation_deg": e.rotation.map(f64::to_degrees),
                })).collect::<Vec<_>>(),
            }),
            _ => Value::Null,
        },
        "start": {
            "cameras": f.starts.iter().map(|c| camera_json(c.model, &c.params, true)).collect::<Vec<_>>(),
            "rig": f.start_rig.iter().map(pose_json).collect::<Vec<_>>(),
        },
        "flagged_instants": f.flagged_instants.iter().map(|&j| f.instant_ids[j]).collect::<Vec<_>>(),
        "warnings": warnings(o),
        // Every kind's (deprecated) top-level times, read by scripts of all kinds alike.
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
    });
    result::add_report(&mut object, r);
    result::fit_extras_only(object, keys)
}

/// The human summary.
pub fn human(o: &RigOutcome, total_seconds: f64) -> String {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let mut s = format!(
        "rig calibration of {}: {} cameras, {} corners at {} instants\n\
         solver {} / {} Jacobian / loss {}: {} ({} iterations)\n\
         RMS reprojection error {:.4} px\n",
        o.file,
        o.data.num_cameras(),
        o.data.len(),
        o.data.num_instants(),
        r.solver,
        r.jacobian,
        r.loss,
        r.termination,
        r.num_iterations(),
        f.rms_px,
    );
    let shared = o.data.shared_instants();
    let n = o.data.num_cameras();
    for (k, cam) in f.cameras.iter().enumerate() {
        s += &format!(
            "camera {k} ({} model, {} instants, RMS {:.4} px)\n",
            cam.model,
            shared[k * n + k],
            f.camera_rms_px[k]
        );
        let names = cam.model.param_names();
        let width = names.iter().map(|n| n.len()).max().unwrap_or(3);
        for (i, name) in names.iter().enumerate() {
            let se = match &f.camera_std_errors {
                Some(se) if se[k][i] == 0.0 => "held".to_string(),
                Some(se) => format!("± {:.3e}", se[k][i]),
                None => "± ?".to_string(),
            };
            let unit = if i < 4 { " px" } else { "" };
            s += &format!("  {name:<width$} {:>14.6}{unit:<3}  {se}\n", cam.params[i]);
        }
        if k == 0 {
            s += "  rig_T_cam: the identity (camera 0 is the rig's frame)\n";
            continue;
        }
        let t = f.rig[k].translation.vector;
        let (roll, pitch, yaw) = f.rig[k].rotation.euler_angles();
        let se = f.rig_std_errors.as_ref().map(|e| &e[k]);
        s += &format!(
            "  rig_T_cam t = [{:.6}, {:.6}, {:.6}] m{}, rpy = [{:.4}, {:.4}, {:.4}]°{}\n",
            t.x,
            t.y,
            t.z,
            se.map_or(String::new(), |e| format!(
                " (± {:.3} mm)",
                1e3 * e.translation.iter().cloned().fold(0.0, f64::max)
            )),
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees(),
            se.map_or(String::new(), |e| format!(
                " (± {:.4}°)",
                e.rotation.iter().cloned().fold(0.0, f64::max).to_degrees()
            )),
        );
    }
    s += &format!(
        "flagged corners: {}; flagged instants: {}\n",
        f.flagged_corners.len(),
        f.flagged_instants.len()
    );
    s += &result::summary_end(&warnings(o), o.solve_seconds, o.load_seconds, total_seconds);
    s
}

/// `--report DIR`: report.json (the JSON, each corner's error vector and the iterations),
/// cost.svg and report.html.
pub fn write_report(dir: &Path, o: &RigOutcome, total_seconds: f64) -> Result<(), CliError> {
    let mut doc = json(o, total_seconds);
    doc["corner_residuals_px"] = json!(o.fit.residuals(&o.data));
    super::plots::write_basic(
        dir,
        "rig",
        doc,
        &human(o, total_seconds),
        &o.fit.solution.report,
    )
}
