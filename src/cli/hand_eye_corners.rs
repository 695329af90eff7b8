//! `nlls fit hand-eye-corners CORNERS.csv --arm-poses POSES.csv --setup S`: hand-eye from the
//! corners themselves, with the conventions of the other kinds (JSON with `--json`, the
//! iteration log on stderr, `--report DIR`).

use super::CliError;
use super::camera::camera_json;
use super::fit::{FitArgs, solve_warnings, timed_fit};
use super::init::pose_json;
use super::result::{self, FitKeys, Outliers};
use nlls::Options;
use nlls::problems::hand_eye_corners::{CornersFit, CornersSettings, HandEyeCorners};
use nlls::problems::hand_eye_poses::Setup;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// A finished fit.
#[derive(Debug, Clone)]
pub struct CornersOutcome {
    /// The corners file read.
    pub file: String,
    /// The data.
    pub data: HandEyeCorners,
    /// The settings used.
    pub settings: CornersSettings,
    /// The fit.
    pub fit: CornersFit,
    /// Seconds for reading the files.
    pub load_seconds: f64,
    /// Seconds for the start and the joint solve (median with `--repeat`).
    pub solve_seconds: f64,
}

/// Fits the files of `args`.
pub fn run(args: &FitArgs) -> Result<CornersOutcome, CliError> {
    let (setup, options, settings) = prepare(args)?;
    let poses = args.arm_poses.as_deref().ok_or_else(|| {
        CliError::BadInput(
            "hand-eye-corners needs --arm-poses POSES.csv (armTh per instant)".into(),
        )
    })?;
    let t = Instant::now();
    let data = HandEyeCorners::from_csv(&args.file, poses, setup)
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    fit(args, data, options, settings, t.elapsed().as_secs_f64())
}

/// Fits loaded data with the options of `args`.
pub fn fit(
    args: &FitArgs,
    data: HandEyeCorners,
    options: Options,
    settings: CornersSettings,
    load_seconds: f64,
) -> Result<CornersOutcome, CliError> {
    let (fit, solve_seconds) =
        timed_fit(args, options, None, |solver| data.fit(solver, &settings))?;
    if let Some((format, path)) = super::export::parse_pose(args.export.as_deref())? {
        // The camera in the frame it is fixed to: the hand (eye-in-hand) or the base.
        let (parent, pose) = match fit.setup {
            Setup::EyeInHand => ("tool0", fit.estimate[0]),
            Setup::EyeToHand => ("base_link", fit.estimate[0].inverse()),
        };
        let text = super::export::pose_text(format, parent, "camera_link", &pose);
        super::export::write(&path, &text, Some(&fit.solution.report))?;
    }
    Ok(CornersOutcome {
        file: args.file.display().to_string(),
        data,
        settings,
        fit,
        load_seconds,
        solve_seconds,
    })
}

/// The setup, solver options and settings of `args`, checked.
pub fn prepare(args: &FitArgs) -> Result<(Setup, Options, CornersSettings), CliError> {
    if args.marker.is_some() || args.write_bal.is_some() || args.init.is_some() {
        return Err(CliError::BadInput(
            "--marker, --write-bal and --init do not apply to hand-eye-corners".into(),
        ));
    }
    let setup: Setup = args
        .setup
        .ok_or_else(|| {
            CliError::BadInput(
                "hand-eye-corners needs --setup eye-in-hand (camera on the hand, target fixed) \
                 or --setup eye-to-hand (camera fixed, target on the hand)"
                    .into(),
            )
        })?
        .into();
    if args.fix_aspect_ratio {
        return Err(CliError::BadInput(
            "--fix-aspect-ratio does not apply to hand-eye-corners".into(),
        ));
    }
    let (options, cameras) = super::rig::camera_settings(args)?;
    Ok((
        setup,
        options,
        CornersSettings {
            cameras,
            arm_noise: args.arm_noise,
        },
    ))
}

fn warnings(o: &CornersOutcome) -> Vec<String> {
    solve_warnings(&o.fit.warnings, &o.fit.solution.report)
}

/// The JSON object of `--json`.
pub fn json(o: &CornersOutcome, total_seconds: f64) -> Value {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let keys = f.setup.keys();
    let one = f.cameras.len() == 1;
    let cameras = |c: &[nlls::problems::camera::Camera]| -> Value {
        if one {
            camera_json(c[0].model, &c[0].params, true)
        } else {
            c.iter()
                .map(|c| camera_json(c.model, &c.params, true))
                .collect()
        }
    };
    let camera_key = if one { "camera" } else { "cameras" };
    let mut estimate = serde_json::Map::new();
    estimate.insert(camera_key.into(), cameras(&f.cameras));
    if !one {
        estimate.insert("rig".into(), f.rig.iter().map(pose_json).collect());
    }
    let mut start = serde_json::Map::new();
    start.insert(camera_key.into(), cameras(&f.start.0));
    for (k, key) in keys.iter().enumerate() {
        estimate.insert(key.to_string(), pose_json(&f.estimate[k]));
        start.insert(key.to_string(), pose_json(&f.start.1[k]));
    }
    estimate.insert("setup".into(), json!(f.setup.name()));
    estimate.insert("image_size".into(), json!(o.settings.cameras.image_size));
    let std_errors = match (&f.camera_std_errors, &f.rig_std_errors, &f.std_errors) {
        (Some(c), Some(r), Some(p)) => {
            let se = |s: &[f64]| {
                json!({
                    "t": [s[0], s[1], s[2]],
                    "rot_deg": [s[3].to_degrees(), s[4].to_degrees(), s[5].to_degrees()],
                })
            };
            let mut v = json!({keys[0]: se(&p[..6]), keys[1]: se(&p[6..])});
            let named: Vec<Value> = c
                .iter()
                .zip(&f.cameras)
                .map(|(s, cam)| camera_json(cam.model, s, false))
                .collect();
            if one {
                v["camera"] = named[0].clone();
            } else {
                v["cameras"] = Value::Array(named);
                v["rig"] = r
                    .iter()
                    .map(|e| {
                        json!({
                            "translation_m": e.translation,
                            "rotation_deg": e.rotation.map(f64::to_degrees),
                        })
                    })
                    .collect();
            }
            v
        }
        _ => Value::Null,
    };
    let units = result::coordinate_units(&f.covariance_order);
    let extras: &'static [&'static str] = &[
        "setup",
        "convention",
        "instants",
        "instant_ids",
        "instant_rms_px",
        "arm_noise",
        "start",
    ];
    let per_camera: Vec<(String, f64)> = f
        .camera_rms_px
        .iter()
        .enumerate()
        .map(|(k, &v)| (format!("camera {k}"), v))
        .collect();
    let keys_ = FitKeys {
        covariance: f.covariance.as_ref().map_or(Value::Null, |c| {
            result::covariance(
                &f.covariance_order,
                &units,
                "the camera's free parameters; each pose's t along its output frame and rot a \
                 small rotation exp(ω) applied on the left, ω in the same frame (as \
                 hand-eye-poses)",
                c,
            )
        }),
        outliers: Some(Outliers::from_test(
            "corner",
            nlls::solvers::outlier_test(
                &f.solution.block_norms[..o.data.len()],
                &nlls::solvers::BlockSizes::Uniform(2),
                nlls::solvers::OUTLIER_FAMILY_RATE,
            ),
            (2, o.data.len()),
            "px",
            false,
        )),
        rms: result::rms(
            f.rms_px,
            "px",
            &if one {
                Vec::new()
            } else {
                per_camera
                    .iter()
                    .map(|(n, v)| (n.as_str(), *v, "px"))
                    .collect()
            },
        ),
        timings: result::timings(o.load_seconds, o.solve_seconds, total_seconds, &[]),
        extras,
    };
    let mut object = json!({
        "problem": "hand-eye-corners",
        "file": o.file,
        "n": o.data.len(),
        "setup": f.setup.name(),
        "convention": f.setup.meanings(),
        "instants": f.instant_ids.len(),
        "instant_ids": f.instant_ids,
        "instant_rms_px": f.instant_rms_px,
        "arm_noise": o.settings.arm_noise.map(|(t, r)| json!({"t": t, "rot_deg": r.to_degrees()})),
        "estimate": Value::Object(estimate),
        "std_errors": std_errors,
        "start": Value::Object(start),
        "warnings": warnings(o),
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
    });
    result::add_report(&mut object, r);
    result::fit_extras_only(object, keys_)
}

/// The human summary.
pub fn human(o: &CornersOutcome, total_seconds: f64) -> String {
    let (f, r) = (&o.fit, &o.fit.solution.report);
    let mut s = format!(
        "hand-eye from corners ({}) of {}: {} corners at {} instants, arm poses {}\n\
         solver {} / {} Jacobian / loss {}: {} ({} iterations)\n\
         RMS reprojection error {:.4} px\n",
        f.setup.name(),
        o.file,
        o.data.len(),
        f.instant_ids.len(),
        o.settings
            .arm_noise
            .map_or("exact".to_string(), |(t, r)| format!(
                "with noise {:.3} mm, {:.4}°",
                1e3 * t,
                r.to_degrees()
            )),
        r.solver,
        r.jacobian,
        r.loss,
        r.termination,
        r.num_iterations(),
        f.rms_px,
    );
    for (k, cam) in f.cameras.iter().enumerate() {
        s += &format!(
            "camera {k} ({} model, RMS {:.4} px):",
            cam.model, f.camera_rms_px[k]
        );
        for (i, n) in cam.model.param_names().iter().enumerate() {
            let se = f
                .camera_std_errors
                .as_ref()
                .map_or(String::new(), |e| format!(" ± {:.2e}", e[k][i]));
            s += &format!(" {n} {:.6}{se}", cam.params[i]);
        }
        s += "\n";
        if k > 0 {
            let t = f.rig[k].translation.vector;
            s += &format!(
                "  rig_T_cam t = ({:.5}, {:.5}, {:.5}) m (the rig's frame is camera 0's)\n",
                t.x, t.y, t.z
            );
        }
    }
    let keys = f.setup.keys();
    for k in 0..2 {
        let t = f.estimate[k].translation.vector;
        let (roll, pitch, yaw) = f.estimate[k].rotation.euler_angles();
        s += &format!("{}\n", f.setup.meanings()[k]);
        s += &format!(
            "  {} t = ({:.5}, {:.5}, {:.5}) m, rpy = ({:.4}, {:.4}, {:.4})°",
            keys[k],
            t.x,
            t.y,
            t.z,
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees()
        );
        if let Some(se) = &f.std_errors {
            let st = se[6 * k..6 * k + 3].iter().cloned().fold(0.0, f64::max);
            let sr = se[6 * k + 3..6 * k + 6].iter().cloned().fold(0.0, f64::max);
            s += &format!(" (± {:.3} mm, ± {:.4}°)", 1e3 * st, sr.to_degrees());
        }
        s += "\n";
    }
    s += &format!("flagged corners: {}\n", f.flagged_corners.len());
    s += &result::summary_end(&warnings(o), o.solve_seconds, o.load_seconds, total_seconds);
    s
}

/// `--report DIR`: report.json, cost.svg and report.html.
pub fn write_report(dir: &Path, o: &CornersOutcome, total_seconds: f64) -> Result<(), CliError> {
    super::plots::write_basic(
        dir,
        "hand-eye-corners",
        json(o, total_seconds),
        &human(o, total_seconds),
        &o.fit.solution.report,
    )
}
