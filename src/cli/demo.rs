//! `nlls demo` (and `cargo run --release` with no arguments): every module on bundled data,
//! each estimate against its reference.

use nalgebra::Vector3;
use nlls::problems::camera::{CalibrationSettings, CameraData};
use nlls::problems::hand_eye_poses::{HandEyePoses, PosesSettings, Setup};
use nlls::problems::module::{Example, Module};
use nlls::problems::modules::{self, Visitor};
use nlls::{LevenbergMarquardt, Method, nist};
use std::time::Instant;

/// MoveIt Calibration's eye-to-hand test samples with the board's full pose (BSD-3-Clause,
/// data/real/LICENSE.moveit_calibration).
const MOVEIT_POSES_CSV: &str = include_str!("../../data/real/moveit_eye_to_hand_poses.csv");
/// The camera position in the arm base frame that MoveIt's test expects (metres).
const MOVEIT_CAMERA: [f64; 3] = [0.659, -0.249, 0.830];

fn line(name: &str, what: String, secs: f64) -> String {
    format!("{name:<28} {what}  ({:.2} ms)\n", secs * 1e3)
}

/// Runs the demo and returns its text.
pub fn run() -> String {
    let lm = LevenbergMarquardt::default();
    let mut out = String::from(
        "nlls demo: every problem module on bundled data, Levenberg-Marquardt, analytic Jacobians\n\n",
    );

    struct Examples;
    impl Visitor for Examples {
        type Output = Vec<Example>;
        fn visit<M: Module>(self) -> Vec<Example> {
            M::examples()
        }
    }
    for name in modules::NAMES {
        for example in modules::visit(name, Examples).unwrap_or_default() {
            out += &match example.outcome {
                Ok(what) => line(&example.label, what, example.seconds),
                Err(e) => format!("{}: failed: {e}\n", example.label),
            };
        }
    }

    let t = Instant::now();
    let data = HandEyePoses::from_reader(
        MOVEIT_POSES_CSV.as_bytes(),
        "data/real/moveit_eye_to_hand_poses.csv",
        Setup::EyeToHand,
    )
    .expect("bundled data");
    match data.fit(&lm, &PosesSettings::default()) {
        Ok(fit) => {
            let cam = fit.camera_position();
            let d = (cam - Vector3::from(MOVEIT_CAMERA)).norm();
            let se = fit.std_errors.unwrap_or([f64::NAN; 12]);
            out += &line(
                "hand-eye poses, MoveIt real",
                format!(
                    "{} board poses, eye-to-hand, no guess: camera in base [{:.4}, {:.4}, {:.4}] m, {:.2} mm from MoveIt's; c_T_arm.t ± {:.2} mm (largest axis); RMS {:.2} mm, {:.3}°",
                    data.len(),
                    cam.x,
                    cam.y,
                    cam.z,
                    d * 1e3,
                    se[..3].iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
                    fit.rms_translation * 1e3,
                    fit.rms_rotation.to_degrees()
                ),
                t.elapsed().as_secs_f64(),
            );
        }
        Err(e) => out += &format!("hand-eye poses, MoveIt real: failed: {e}\n"),
    }

    let t = Instant::now();
    let (data, truth) = CameraData::synthetic_with_truth(20, [9, 6], 0.2, 1);
    let settings = CalibrationSettings::default().with_image_size(truth.image_size);
    match data.calibrate(&lm, &settings) {
        Ok(fit) => {
            let k = fit.camera.params.clone();
            let se = fit.std_errors.clone().unwrap_or(vec![f64::NAN; 9]);
            out += &line(
                "camera, synthetic",
                format!(
                    "20 views of a 9x6 board, 0.2 px noise, no guess: fx {:.1} ± {:.1} (truth {:.1}), \
                     k1 {:.4} ± {:.4} (truth {:.4}); RMS {:.3} px",
                    k[0], se[0], truth.intrinsics.fx, k[4], se[4], truth.intrinsics.k1, fit.rms_px
                ),
                t.elapsed().as_secs_f64(),
            );
        }
        Err(e) => out += &format!("camera, synthetic: failed: {e}\n"),
    }

    let t = Instant::now();
    let cases = nist::solve_all(
        &nist::bundled(),
        Method::LevenbergMarquardt,
        &nist::suite_options(),
    );
    let sum = nist::Summary::of(&cases);
    out += &line(
        "NIST StRD (27 x 2 starts)",
        format!(
            "LRE >= 6 on {}/{} cases, mean LRE {:.2} (nlls nist data/nist for the table)",
            sum.lre6, sum.cases, sum.mean_lre
        ),
        t.elapsed().as_secs_f64(),
    );
    out
}
