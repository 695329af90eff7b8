//! Camera rigs (`nlls fit rig`): the truth recovered within the noise for rigs of 1, 2 and 4
//! cameras with mixed models and missed instants, the closed-form Jacobian against dual
//! numbers and differences, an undetermined rig named as such, bad files refused with file
//! and line.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use nlls::problems::camera::{CalibrationSettings, Camera, CameraModel};
use nlls::problems::rig::{RigData, RigSettings};
use nlls::{JacobianSource, LevenbergMarquardt, Options, check_block_jacobians};

fn solver() -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        initial_damping: 1e-8,
        ..Options::default()
    })
}

fn opencv(fx: f64) -> Camera {
    Camera::new(
        CameraModel::OpenCv,
        vec![
            fx,
            fx * 1.001,
            643.0,
            509.0,
            -0.12,
            0.05,
            0.0006,
            -0.0004,
            0.0,
        ],
    )
    .unwrap()
}

fn fisheye() -> Camera {
    Camera::new(
        CameraModel::Fisheye,
        vec![520.0, 521.0, 641.0, 512.0, 0.03, -0.006, 0.001, -0.0003],
    )
    .unwrap()
}

/// `rig_T_cam` with a translation (m) and a yaw about the rig's y axis (degrees).
fn pose(x: f64, y: f64, yaw_deg: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(0.01, yaw_deg.to_radians(), -0.02),
    )
}

/// The rotation angle between two rig poses (rad) and their translation difference (m).
fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (
        d.rotation.angle(),
        (a.translation.vector - b.translation.vector).norm(),
    )
}

#[test]
fn a_stereo_rig_is_recovered_within_its_standard_errors() {
    let cameras = [opencv(1000.0), opencv(1080.0)];
    let rig = [Isometry3::identity(), pose(0.15, 0.01, -4.0)];
    let (data, _) = RigData::synthetic(&cameras, &rig, 20, 0.3, 11);
    assert_eq!(data.num_cameras(), 2);
    let fit = data.calibrate(&solver(), &RigSettings::default()).unwrap();
    assert!(fit.solution.report.is_usable(), "{}", fit.solution.report);
    let cse = fit.camera_std_errors.as_ref().unwrap();
    for (k, cam) in cameras.iter().enumerate() {
        for (i, se) in cse[k].iter().enumerate().take(4) {
            let err = fit.cameras[k].params[i] - cam.params[i];
            assert!(
                err.abs() < 4.0 * se,
                "camera {k} parameter {i}: off by {err}, σ {se}"
            );
        }
    }
    let rse = fit.rig_std_errors.as_ref().unwrap();
    assert_eq!(rse[0].translation, [0.0; 3]);
    for a in 0..3 {
        let err = fit.rig[1].translation.vector[a] - rig[1].translation.vector[a];
        assert!(err.abs() < 4.0 * rse[1].translation[a], "axis {a}: {err}");
        assert!(rse[1].translation[a] > 0.0 && rse[1].translation[a] < 2e-3);
    }
    // The joint fit is no worse than the cameras alone: its cost is the pipeline's at most
    // (the joint problem has the cameras' own minima as a special case only when the rig is
    // free; it is not, so only the pixels' RMS is compared to the noise).
    // √(Σ‖e‖²/N) of 2-D errors of 0.3 px per axis: 0.3 √2.
    assert!(
        (fit.rms_px - 0.3 * 2f64.sqrt()).abs() < 0.05,
        "rms {}",
        fit.rms_px
    );
    assert!(fit.flagged_instants.is_empty());
}

#[test]
fn a_rig_of_one_camera_is_a_camera_calibration() {
    let cameras = [opencv(1000.0)];
    let (data, _) = RigData::synthetic(&cameras, &[Isometry3::identity()], 15, 0.3, 5);
    let fit = data.calibrate(&solver(), &RigSettings::default()).unwrap();
    let alone = data
        .camera_data(0)
        .unwrap()
        .calibrate(&solver(), &CalibrationSettings::default())
        .unwrap();
    let (a, b) = (
        fit.solution.report.final_cost,
        alone.solution.report.final_cost,
    );
    assert!((a - b).abs() <= 1e-9 * b, "{a} vs {b}");
    for i in 0..9 {
        let d = fit.cameras[0].params[i] - alone.camera.params[i];
        assert!(d.abs() <= 1e-3 * alone.std_errors.as_ref().unwrap()[i].max(1e-12));
    }
}

#[test]
fn four_mixed_cameras_with_missed_instants_are_recovered() {
    let cameras = [opencv(1000.0), fisheye(), opencv(1150.0), fisheye()];
    let rig = [
        Isometry3::identity(),
        pose(0.12, 0.0, 8.0),
        pose(-0.1, 0.05, -10.0),
        pose(0.02, -0.11, 3.0),
    ];
    let (data, _) = RigData::synthetic(&cameras, &rig, 40, 0.3, 2);
    let shared = data.shared_instants();
    // Some camera misses the target at some instant.
    assert!((0..4).any(|k| shared[k * 4 + k] < data.num_instants()));
    let models = [
        CameraModel::OpenCv,
        CameraModel::Fisheye,
        CameraModel::OpenCv,
        CameraModel::Fisheye,
    ];
    let settings = RigSettings::default().with_models(&models);
    let fit = data.calibrate(&solver(), &settings).unwrap();
    assert!(fit.solution.report.is_usable(), "{}", fit.solution.report);
    let rse = fit.rig_std_errors.as_ref().unwrap();
    for k in 1..4 {
        let (rot, trans) = pose_error(&fit.rig[k], &rig[k]);
        let st = rse[k].translation.iter().cloned().fold(0.0, f64::max);
        let sr = rse[k].rotation.iter().cloned().fold(0.0, f64::max);
        assert!(trans < 5.0 * st, "camera {k}: {trans} m, σ {st}");
        assert!(rot < 5.0 * sr, "camera {k}: {rot} rad, σ {sr}");
    }
    for k in 0..4 {
        assert_eq!(fit.cameras[k].model, models[k]);
        let se = &fit.camera_std_errors.as_ref().unwrap()[k];
        let err = fit.cameras[k].params[0] - cameras[k].params[0];
        assert!(
            err.abs() < 5.0 * se[0],
            "camera {k}: fx off by {err}, σ {}",
            se[0]
        );
        assert!((fit.camera_rms_px[k] - 0.3 * 2f64.sqrt()).abs() < 0.06);
    }
}

#[test]
fn the_closed_form_jacobian_matches_dual_numbers_and_differences() {
    let cameras = [opencv(1000.0), fisheye()];
    let rig = [Isometry3::identity(), pose(0.12, 0.02, 6.0)];
    let (data, _) = RigData::synthetic(&cameras, &rig, 8, 0.3, 9);
    for held in ["", "k3,1:k4", "0:intrinsics"] {
        let settings = |jacobian| RigSettings {
            jacobian,
            ..RigSettings::default()
                .with_models(&[CameraModel::OpenCv, CameraModel::Fisheye])
                .try_with_fixed(held)
                .unwrap()
        };
        let analytic = data
            .block_problem(&solver(), &settings(JacobianSource::Analytic))
            .unwrap()
            .problem;
        // At the same values: the starts' own fits differ in their last digits.
        let build = |j| {
            let mut p = data.block_problem(&solver(), &settings(j)).unwrap().problem;
            for i in 0..p.num_parameter_blocks() {
                let b = p.parameter_block(i).unwrap();
                let a = analytic.parameter_block(i).unwrap();
                p.set_values(b, analytic.values(a).unwrap()).unwrap();
            }
            p
        };
        let dual = check_block_jacobians(&analytic, &build(JacobianSource::AutoDiff)).unwrap();
        assert!(dual.max_relative_error < 1e-10, "{held:?}: {dual:?}");
        let fd = check_block_jacobians(&analytic, &build(JacobianSource::Numeric)).unwrap();
        assert!(fd.max_relative_error < 1e-5, "{held:?}: {fd:?}");
    }
}

#[test]
fn held_intrinsics_and_rig_stay_where_they_were_given() {
    let cameras = [opencv(1000.0), opencv(1080.0)];
    let rig = [Isometry3::identity(), pose(0.15, 0.0, -3.0)];
    let (data, _) = RigData::synthetic(&cameras, &rig, 15, 0.3, 4);
    let settings = RigSettings {
        starts: cameras.iter().cloned().map(Some).collect(),
        start_rig: Some(rig.to_vec()),
        ..RigSettings::default()
            .try_with_fixed("intrinsics,rig")
            .unwrap()
    };
    let fit = data.calibrate(&solver(), &settings).unwrap();
    for (k, cam) in cameras.iter().enumerate() {
        assert_eq!(fit.cameras[k].params, cam.params);
        assert_eq!(fit.camera_std_errors.as_ref().unwrap()[k], vec![0.0; 9]);
    }
    let (rot, trans) = pose_error(&fit.rig[1], &rig[1]);
    assert!(rot < 1e-12 && trans < 1e-12);
}

#[test]
fn cameras_that_never_see_the_target_together_are_named() {
    let cameras = [opencv(1000.0), opencv(1080.0)];
    let rig = [Isometry3::identity(), pose(0.15, 0.0, -3.0)];
    let (data, _) = RigData::synthetic(&cameras, &rig, 24, 0.3, 8);
    // Camera 0 keeps the first half of the instants, camera 1 the second.
    let half = data.num_instants() as u64 / 2;
    let rows: Vec<_> = data
        .corners()
        .iter()
        .map(|c| (data.instant_ids()[c.instant], c.camera, c.t_p, c.uv))
        .filter(|&(i, c, _, _)| (c == 0) == (i < half))
        .collect();
    let split = RigData::try_new(&rows).unwrap();
    let e = split
        .calibrate(&solver(), &RigSettings::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("never see the target at the same instant"),
        "{e}"
    );
    assert!(e.contains("relative pose is undetermined"), "{e}");
}

#[test]
fn bad_files_are_refused_with_file_and_line() {
    let dir = std::env::temp_dir().join(format!("nlls-rig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, rows: &[String]| {
        let path = dir.join(name);
        let mut text = "instant,camera,x,y,z,u,v\n".to_string();
        for r in rows {
            text += r;
            text += "\n";
        }
        std::fs::write(&path, text).unwrap();
        path
    };
    let view = |instant: u64, camera: usize, n: usize| -> Vec<String> {
        (0..n)
            .map(|i| {
                let (x, y) = ((i % 3) as f64 * 0.03, (i / 3) as f64 * 0.03);
                format!(
                    "{instant},{camera},{x},{y},0,{},{}",
                    300.0 + 900.0 * x,
                    200.0 + 900.0 * y
                )
            })
            .collect()
    };
    // A view of 3 corners: refused at its first line.
    let mut rows = view(0, 0, 6);
    rows.extend(view(0, 1, 3));
    let path = write("few.csv", &rows);
    let e = RigData::from_csv(&path).unwrap_err();
    assert_eq!(e.line, Some(8), "{e}");
    assert!(e.file.as_deref().unwrap().ends_with("few.csv"));
    assert!(
        e.to_string()
            .contains("instant 0 of camera 1 has 3 point(s)"),
        "{e}"
    );
    // Camera 1 missing between 0 and 2.
    let mut rows = view(0, 0, 6);
    rows.extend(view(0, 2, 6));
    let e = RigData::from_csv(&write("gap.csv", &rows)).unwrap_err();
    assert!(e.to_string().contains("camera 1 has no corners"), "{e}");
    assert_eq!(e.line, Some(8));
    // A camera index without a model: two models for three cameras.
    let mut rows = view(0, 0, 6);
    rows.extend(view(0, 1, 6));
    rows.extend(view(0, 2, 6));
    let data = RigData::from_csv(&write("models.csv", &rows)).unwrap();
    let settings = RigSettings::default().with_models(&[CameraModel::OpenCv, CameraModel::Fisheye]);
    let e = data
        .calibrate(&solver(), &settings)
        .unwrap_err()
        .to_string();
    assert!(e.contains("camera 2 has no model"), "{e}");
    assert!(e.contains("models.csv") && e.contains("14"), "{e}");
    // A held name no camera's model has.
    let settings = RigSettings::default().try_with_fixed("xi").unwrap();
    let e = data
        .calibrate(&solver(), &settings)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no parameter \"xi\""), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_joint_problem_names_its_blocks_for_the_solver_s_messages() {
    // What a singular JᵀJ's free directions are spelled in: each camera's free parameters
    // by the model's names (the held k3 not among them), the rig and target poses by their
    // notation and instant.
    let cameras = [opencv(1000.0), opencv(1080.0)];
    let rig = [Isometry3::identity(), pose(0.15, 0.01, -4.0)];
    let (data, _) = RigData::synthetic(&cameras, &rig, 12, 0.3, 3);
    let settings = RigSettings::default().try_with_fixed("k3").unwrap();
    let blocks = data.block_problem(&solver(), &settings).unwrap();
    let p = &blocks.problem;
    let name = |b, c| p.coordinate_name(b, c).unwrap();
    assert_eq!(name(blocks.intrinsics[1], 0), "camera 1 fx");
    assert_eq!(name(blocks.intrinsics[1], 7), "camera 1 p2");
    assert_eq!(p.coordinate_name(blocks.intrinsics[1], 8), None);
    assert_eq!(name(blocks.rig[1], 2), "camera 1 rig_T_cam z");
    let first = data.instant_ids()[0];
    assert_eq!(
        name(blocks.targets[0], 5),
        format!("instant {first} rig_T_t γ")
    );
}
