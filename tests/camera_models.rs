//! The lens models of `nlls fit camera --model`: each calibrated from data its own model
//! generated (past 90° for the wide-angle ones), from its closed-form start.

use nlls::problems::camera::{CalibrationSettings, Camera, CameraData, CameraModel};
use nlls::{LevenbergMarquardt, Options};

/// A typical lens of each model on a 1280 × 1024 sensor, and how far from the axis it sees.
fn lens(model: CameraModel) -> (Camera, f64) {
    let (params, fov): (Vec<f64>, f64) = match model {
        CameraModel::OpenCv => (
            vec![
                1100.0, 1102.0, 645.0, 515.0, -0.2, 0.08, 0.0008, -0.0005, -0.01,
            ],
            35.0,
        ),
        CameraModel::Rational => (
            vec![
                900.0, 901.0, 645.0, 515.0, 0.3, -0.05, 0.0008, -0.0005, 0.01, 0.55, -0.02, 0.004,
            ],
            45.0,
        ),
        CameraModel::RationalThinPrism => (
            vec![
                900.0, 901.0, 645.0, 515.0, 0.3, -0.05, 0.0008, -0.0005, 0.01, 0.55, -0.02, 0.004,
                0.001, -0.0005, 0.0008, 0.0002,
            ],
            45.0,
        ),
        CameraModel::Fisheye => (
            vec![330.0, 331.0, 642.0, 509.0, 0.04, -0.008, 0.002, -0.0005],
            95.0,
        ),
        CameraModel::DoubleSphere => (vec![280.0, 281.0, 642.0, 509.0, -0.15, 0.58], 95.0),
        CameraModel::Eucm => (vec![380.0, 381.0, 642.0, 509.0, 0.62, 1.05], 95.0),
    };
    (Camera::new(model, params).unwrap(), fov)
}

#[test]
fn held_parameters_of_another_model_are_refused() {
    let (truth, fov) = lens(CameraModel::Fisheye);
    let (data, _) = CameraData::synthetic_lens(&truth, 8, 0.3, fov, 1);
    // `fixed` named for opencv (9 entries), then the model changed behind the builder's back.
    let mut settings = CalibrationSettings::default().try_with_fixed("k3").unwrap();
    settings.model = CameraModel::Fisheye;
    let err = data
        .calibrate(&solver(), &settings)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("9 entries") && err.contains("fisheye model has 8"),
        "{err}"
    );
    // Through `with_model` they are cleared instead.
    let settings = CalibrationSettings::default()
        .try_with_fixed("k3")
        .unwrap()
        .with_model(CameraModel::Fisheye)
        .with_image_size([1280, 1024]);
    assert!(settings.fixed.is_empty());
    assert!(data.calibrate(&solver(), &settings).is_ok());
}

fn solver() -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        initial_damping: 1e-8,
        ..Options::default()
    })
}

#[test]
fn every_model_recovers_its_truth_from_its_closed_form_start() {
    for (model, seed) in CameraModel::ALL
        .into_iter()
        .flat_map(|m| (11..if m.is_wide_angle() { 16 } else { 12 }).map(move |s| (m, s)))
    {
        let (truth, fov) = lens(model);
        let (data, _) = CameraData::synthetic_lens(&truth, 20, 0.3, fov, seed);
        let settings = CalibrationSettings::default()
            .with_image_size([1280, 1024])
            .with_model(model);
        let fit = data
            .calibrate(&solver(), &settings)
            .unwrap_or_else(|e| panic!("{model} seed {seed}: {e}"));
        assert!(fit.solution.report.is_usable(), "{model}");
        // ‖e‖ of 0.3 px per axis is 0.3 √2 px, less the unknowns' share of the residuals.
        let unknowns = (model.num_params() + 6 * data.num_views()) as f64;
        let expected = 0.3 * (2.0 * (1.0 - unknowns / (2.0 * data.len() as f64))).sqrt();
        assert!(
            (fit.rms_px / expected - 1.0).abs() < 0.05,
            "{model}: RMS {} vs {expected}",
            fit.rms_px
        );
        let se = fit.std_errors.clone().expect("standard errors");
        // The rational terms trade numerator against denominator (OpenCV's too): their values
        // are not determined one by one (σ of k1 ≈ 0.6 here), the projection and the
        // tangential terms are. The thin-prism terms also trade with the principal point and
        // the tangential terms over a valley too flat for the linear σ: started at the truth,
        // the fit ends at cx 92 px away with a higher cost than from the closed form. There
        // only the focal lengths are compared.
        let rational = matches!(
            model,
            CameraModel::Rational | CameraModel::RationalThinPrism
        );
        let prism = model == CameraModel::RationalThinPrism;
        // The double sphere's ξ trades with f over a 190° field: two minima of nearly equal
        // cost, the noise choosing. The fit must be the lower one, and say when the other is
        // as likely.
        // The rational terms' trade is said in words (`camera::dependence`), on every
        // rational fit and on no other model's.
        let dependent = fit.warnings.iter().any(|w| w.contains("nearly dependent"));
        assert_eq!(
            dependent, rational,
            "{model} seed {seed}: {:?}",
            fit.warnings
        );
        let two_minima = fit.warnings.iter().any(|w| w.contains("two minima"));
        if two_minima {
            println!("{model} seed {seed}: two minima");
        }
        if model == CameraModel::DoubleSphere {
            let mut at_truth = settings.clone();
            at_truth.start = Some(truth.clone());
            let from_truth = data.calibrate(&solver(), &at_truth).unwrap();
            let (ours, theirs) = (
                fit.solution.report.final_cost,
                from_truth.solution.report.final_cost,
            );
            assert!(
                ours <= theirs * (1.0 + 1e-9),
                "seed {seed}: cost {ours} vs {theirs} from the truth"
            );
            // Where it does, the standard errors cover both minima (the check below).
        }
        for (i, name) in model.param_names().iter().enumerate() {
            if (rational && name.starts_with('k')) || (prism && i >= 2) {
                continue;
            }
            let err = fit.camera.params[i] - truth.params[i];
            assert!(
                err.abs() < 5.0 * se[i] + 1e-12,
                "{model} seed {seed} {name}: {} vs truth {} (σ {})",
                fit.camera.params[i],
                truth.params[i],
                se[i]
            );
        }
        let f0 = fit.start.params[0];
        println!(
            "{model}: start fx {f0:.1}, fit {:.1}, rms {:.3}",
            fit.camera.params[0], fit.rms_px
        );
    }
}

/// A fisheye set past 90° as a `view,x,y,z,u,v` file.
fn fisheye_file(dir: &std::path::Path) -> std::path::PathBuf {
    let (truth, fov) = lens(CameraModel::Fisheye);
    let (data, _) = CameraData::synthetic_lens(&truth, 20, 0.3, fov, 3);
    let mut text = String::from("view,x,y,z,u,v\n");
    for c in data.corners() {
        text += &format!(
            "{},{},{},{},{},{}\n",
            c.view, c.t_p[0], c.t_p[1], c.t_p[2], c.uv[0], c.uv[1]
        );
    }
    let path = dir.join("fisheye.csv");
    std::fs::write(&path, text).unwrap();
    path
}

fn nlls(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_nlls"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_command_line_fits_a_model_by_name_and_refuses_what_it_cannot_hold() {
    let dir = std::env::temp_dir().join(format!("nlls-camera-models-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = fisheye_file(&dir);
    let file = file.to_str().unwrap();
    let (ok, out, err) = nlls(&[
        "fit",
        "camera",
        file,
        "--model",
        "fisheye",
        "--image-size",
        "1280x1024",
        "--fix",
        "k4",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["estimate"]["camera"]["model"], "fisheye");
    assert_eq!(v["estimate"]["camera"]["k4"], 0.0);
    assert!(v["std_errors"]["camera"]["k1"].as_f64().unwrap() > 0.0);
    assert_eq!(v["fixed"], serde_json::json!(["k4"]));
    assert_eq!(v["covariance"]["order"].as_array().unwrap().len(), 8);
    // The estimate feeds back as a guess, model and all.
    let init = dir.join("init.json");
    std::fs::write(&init, v["estimate"].to_string()).unwrap();
    let (ok, out, err) = nlls(&[
        "fit",
        "camera",
        file,
        "--init",
        init.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{err}");
    let again: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(again["estimate"]["camera"]["model"], "fisheye");

    // Fitted with a pinhole model, the fisheye set is not refused (the homographies put every
    // corner in front) but named as a misfit.
    let (ok, out, _) = nlls(&["fit", "camera", file, "--image-size", "1280x1024"]);
    assert!(
        ok && out.contains("disagree with the opencv model") && out.contains("--model"),
        "{out}"
    );
    let refused = |args: &[&str], words: &[&str]| {
        let (ok, _, err) = nlls(args);
        assert!(!ok, "{args:?} was accepted");
        for w in words {
            assert!(err.contains(w), "{args:?}: {err}");
        }
    };
    refused(
        &["fit", "camera", file, "--model", "kb4"],
        &["kb4", "double-sphere"],
    );
    refused(
        &["fit", "camera", file, "--model", "fisheye", "--fix", "p1"],
        &["fisheye", "p1", "k4"],
    );
    refused(
        &[
            "fit",
            "camera",
            file,
            "--model",
            "double-sphere",
            "--image-size",
            "1280x1024",
            "--export",
            "ros",
            "/dev/null",
        ],
        &["ROS", "double-sphere"],
    );
    // A start that cannot see every corner is refused, naming the corner, its angle and the
    // model's limit: EUCM at α = 0 is a pinhole, and the poses fitted above put corners at 95°.
    let guess = dir.join("pinhole_eucm.json");
    let start = serde_json::json!({
        "camera": {"model": "eucm", "fx": 330, "fy": 330, "cx": 640, "cy": 512, "alpha": 0.0, "beta": 1.0},
        "c_T_t": v["estimate"]["c_T_t"],
    });
    std::fs::write(&guess, start.to_string()).unwrap();
    refused(
        &["fit", "camera", file, "--init", guess.to_str().unwrap()],
        &[
            "outside the eucm model's field of view (90.0° there)",
            "from the optical axis",
        ],
    );
    // A guess of one model with --model of another.
    refused(
        &[
            "fit",
            "camera",
            file,
            "--init",
            guess.to_str().unwrap(),
            "--model",
            "fisheye",
        ],
        &["eucm", "fisheye"],
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn holding_the_rational_models_highest_terms_removes_the_dependence_it_warns_of() {
    let (truth, fov) = lens(CameraModel::Rational);
    let mut held = truth.clone();
    // The truth's k3, k5, k6 are small; held at 0, the fit keeps k1, k2, k4.
    for i in [8, 10, 11] {
        held.params[i] = 0.0;
    }
    for seed in 21..24 {
        let (data, _) = CameraData::synthetic_lens(&held, 20, 0.3, fov, seed);
        let settings = CalibrationSettings::default()
            .with_image_size([1280, 1024])
            .with_model(CameraModel::Rational);
        let free = data.calibrate(&solver(), &settings).unwrap();
        // All free, the trade is said, or is exact to working precision (no σ at all).
        assert!(
            free.warnings
                .iter()
                .any(|w| w.contains("nearly dependent") || w.contains("no standard errors")),
            "seed {seed}: {:?}",
            free.warnings
        );
        let settings = settings.try_with_fixed("k3,k5,k6").unwrap();
        let fit = data.calibrate(&solver(), &settings).unwrap();
        assert!(
            !fit.warnings.iter().any(|w| w.contains("nearly dependent")),
            "seed {seed}: {:?}",
            fit.warnings
        );
        // Its k1, k2, k4 are then the lens's, within the noise.
        let se = fit.std_errors.clone().unwrap();
        for i in [4, 5, 9] {
            let err = fit.camera.params[i] - held.params[i];
            assert!(
                err.abs() < 4.0 * se[i],
                "seed {seed} param {i}: {err} (σ {})",
                se[i]
            );
        }
    }
}

#[test]
fn a_rational_fit_without_standard_errors_names_the_terms_that_trade() {
    // On these seeds JᵀJ is singular to working precision on this machine (or nearly so on
    // another's rounding): either way the warning names the rational terms, in the model's
    // words, and what to hold, not a block and coordinate of the solver.
    let (truth, fov) = lens(CameraModel::Rational);
    for seed in [23, 57] {
        let (data, _) = CameraData::synthetic_lens(&truth, 20, 0.3, fov, seed);
        let settings = CalibrationSettings::default()
            .with_image_size([1280, 1024])
            .with_model(CameraModel::Rational);
        let fit = data.calibrate(&solver(), &settings).unwrap();
        let w = fit
            .warnings
            .iter()
            .find(|w| w.contains("dependent"))
            .unwrap_or_else(|| panic!("seed {seed}: {:?}", fit.warnings));
        assert!(w.contains("k1") && w.contains("k4"), "seed {seed}: {w}");
        assert!(w.contains("--fix k3,k5,k6"), "seed {seed}: {w}");
        assert!(!w.contains("parameter block"), "seed {seed}: {w}");
        assert_eq!(
            w.starts_with("no standard errors"),
            fit.std_errors.is_none()
        );
    }
}

#[test]
fn a_held_aspect_ratio_is_not_taken_for_a_dependence() {
    // With fx = a · fy, fx and fy are correlated exactly by the setting; only the data's own
    // trades are warned of.
    let (truth, fov) = lens(CameraModel::OpenCv);
    let (data, _) = CameraData::synthetic_lens(&truth, 20, 0.3, fov, 5);
    let settings = CalibrationSettings {
        fix_aspect_ratio: true,
        ..CalibrationSettings::default().with_image_size([1280, 1024])
    };
    let fit = data.calibrate(&solver(), &settings).unwrap();
    let cov = fit.covariance.clone().expect("a covariance");
    let n = CameraModel::OpenCv.num_params();
    // The reported covariance has fx moving with fy…
    let rho = cov[1] / (cov[0] * cov[n + 1]).sqrt();
    assert!((rho - 1.0).abs() < 1e-9, "{rho}");
    // …and no warning says so.
    assert!(
        !fit.warnings.iter().any(|w| w.contains("dependent")),
        "{:?}",
        fit.warnings
    );
}
