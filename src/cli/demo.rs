//! `nlls demo` (and `cargo run --release` with no arguments): every module on bundled data,
//! each estimate against its reference.

use nalgebra::Vector3;
use nlls::problems::camera::{CalibrationSettings, CameraData};
use nlls::problems::hand_eye::HandEye;
use nlls::problems::hand_eye_poses::{HandEyePoses, PosesSettings, Setup};
use nlls::problems::synth::{self, Spec};
use nlls::{LevenbergMarquardt, Method, nist};
use std::time::Instant;

/// MoveIt Calibration's eye-to-hand test samples (BSD-3-Clause, data/real/LICENSE.moveit_calibration).
const MOVEIT_CSV: &str = include_str!("../../data/real/moveit_eye_to_hand.csv");
/// The same samples with the board's full pose (kind hand-eye-poses).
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

    let t = Instant::now();
    let data = HandEye::from_reader(MOVEIT_CSV.as_bytes(), "data/real/moveit_eye_to_hand.csv")
        .expect("bundled data");
    match data.fit_v2(&lm, None) {
        Ok(fit) => {
            let cam = fit.estimate.c_t_arm.inverse().translation.vector;
            let d = (cam - Vector3::from(MOVEIT_CAMERA)).norm();
            out += &line(
                "hand-eye ver.2, MoveIt real",
                format!(
                    "{} poses, no guess: camera in base [{:.4}, {:.4}, {:.4}] m vs MoveIt [{:.3}, {:.3}, {:.3}]: {:.2} mm apart; RMS {:.3} mm",
                    data.len(),
                    cam.x,
                    cam.y,
                    cam.z,
                    MOVEIT_CAMERA[0],
                    MOVEIT_CAMERA[1],
                    MOVEIT_CAMERA[2],
                    d * 1e3,
                    fit.rms_residual() * 1e3
                ),
                t.elapsed().as_secs_f64(),
            );
        }
        Err(e) => out += &format!("hand-eye ver.2, MoveIt real: failed: {e}\n"),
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
                    "{} board poses, eye-to-hand, no guess: camera in base [{:.4}, {:.4}, {:.4}] m, {:.2} mm from MoveIt's;                      c_T_arm.t ± {:.2} mm (largest axis); RMS {:.2} mm, {:.3}°",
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

    let spec = Spec::new(1000);
    let t = Instant::now();
    let s = synth::registration(1, spec);
    if let Ok(fit) = s.data.fit(&lm, None) {
        out += &line(
            "registration, synthetic",
            format!(
                "1000 points, 1 mm noise: rotation error {:.4} deg, translation error {:.4} mm",
                fit.estimate
                    .rotation
                    .angle_to(&s.truth.rotation)
                    .to_degrees(),
                (fit.estimate.translation.vector - s.truth.translation.vector).norm() * 1e3
            ),
            t.elapsed().as_secs_f64(),
        );
    }

    let t = Instant::now();
    let s = synth::hand_eye(1, spec);
    if let Ok(fit) = s.data.fit_v1(s.truth.h_p, &lm, None) {
        out += &line(
            "hand-eye ver.1, synthetic",
            format!(
                "1000 poses, h_p known: rotation error {:.4} deg, translation error {:.4} mm",
                fit.estimate
                    .rotation
                    .angle_to(&s.truth.c_t_arm.rotation)
                    .to_degrees(),
                (fit.estimate.translation.vector - s.truth.c_t_arm.translation.vector).norm() * 1e3
            ),
            t.elapsed().as_secs_f64(),
        );
    }
    let t = Instant::now();
    if let Ok(fit) = s.data.fit_v2(&lm, None) {
        out += &line(
            "hand-eye ver.2, synthetic",
            format!(
                "1000 poses, no guess: rotation error {:.4} deg, h_p error {:.4} mm",
                fit.estimate
                    .c_t_arm
                    .rotation
                    .angle_to(&s.truth.c_t_arm.rotation)
                    .to_degrees(),
                (fit.estimate.h_p - s.truth.h_p).norm() * 1e3
            ),
            t.elapsed().as_secs_f64(),
        );
    }

    let t = Instant::now();
    let s = synth::plane(1, spec);
    if let Ok(fit) = s.data.fit(&lm, None) {
        let cos = fit.estimate.normal.dot(&s.truth.normal);
        out += &line(
            "plane, synthetic",
            format!(
                "1000 points, 1 mm noise: normal error {:.4} deg, offset error {:.4} mm",
                cos.abs().min(1.0).acos().to_degrees(),
                (fit.estimate.offset * cos.signum() - s.truth.offset).abs() * 1e3
            ),
            t.elapsed().as_secs_f64(),
        );
    }

    let t = Instant::now();
    let s = synth::sphere(1, spec);
    match s.data.fit(&lm, None) {
        Ok(fit) => {
            let se = fit
                .solution
                .covariance
                .map(|c| c.std_errors())
                .unwrap_or(vec![f64::NAN; 4]);
            out += &line(
                "sphere, synthetic",
                format!(
                    "1000 points on a 60° cap of a 50 mm sphere, 1 mm noise: centre error {:.3} mm (σ {:.3}, {:.3}, {:.3} mm), radius {:.3} ± {:.3} mm",
                    (fit.estimate.center - s.truth.center).norm() * 1e3,
                    se[0] * 1e3,
                    se[1] * 1e3,
                    se[2] * 1e3,
                    fit.estimate.radius * 1e3,
                    se[3] * 1e3
                ),
                t.elapsed().as_secs_f64(),
            );
        }
        Err(e) => out += &format!("sphere, synthetic: failed: {e}\n"),
    }

    let t = Instant::now();
    let s = synth::pivot(1, Spec::new(30).with_max_tilt_deg(30.0));
    match s.data.fit(&lm, None) {
        Ok(fit) => {
            let se = fit
                .solution
                .covariance
                .map(|c| c.std_errors())
                .unwrap_or(vec![f64::NAN; 6]);
            out += &line(
                "pivot, synthetic",
                format!(
                    "30 poses tilted up to 30°, 1 mm noise: tip h_p error {:.3} mm (σ up to {:.3} mm), pivot arm_p error {:.3} mm",
                    (fit.estimate.h_p - s.truth.h_p).norm() * 1e3,
                    se[..3].iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
                    (fit.estimate.arm_p - s.truth.arm_p).norm() * 1e3
                ),
                t.elapsed().as_secs_f64(),
            );
        }
        Err(e) => out += &format!("pivot, synthetic: failed: {e}\n"),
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
