//! Hand-eye calibration from the corners (`nlls fit hand-eye-corners`): the truth recovered
//! within the reported standard errors in both setups, with the arm poses exact or noisy; the
//! pose-chain Jacobian against dual numbers and differences; bad files refused with file and
//! line.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use nlls::problems::camera::chain::{AnalyticChainReprojection, Chain, ChainReprojection};
use nlls::problems::camera::{Camera, CameraData, CameraModel};
use nlls::problems::geometry::{Se3, pose_to_params};
use nlls::problems::hand_eye_corners::{CornersSettings, HandEyeCorners};
use nlls::problems::hand_eye_poses::Setup;
use nlls::{
    AutoDiff, BlockProblem, Euclidean, LevenbergMarquardt, Numeric, Options, check_block_jacobians,
};

fn solver() -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        initial_damping: 1e-8,
        ..Options::default()
    })
}

/// The rotation angle (rad) and translation distance (m) between two poses.
fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.inverse() * b).rotation.angle(),
        (a.translation.vector - b.translation.vector).norm(),
    )
}

#[test]
fn both_setups_are_recovered_within_their_standard_errors() {
    let arm_noise = (1e-4, 0.02f64.to_radians());
    for setup in [Setup::EyeInHand, Setup::EyeToHand] {
        // Exact arm poses fitted as exact, then noisy ones with their prior.
        for noisy in [false, true] {
            let drawn = if noisy { arm_noise } else { (0.0, 0.0) };
            let (data, truth) = HandEyeCorners::synthetic(setup, 30, 0.3, drawn, 4);
            let settings = CornersSettings {
                arm_noise: noisy.then_some(arm_noise),
                ..CornersSettings::default()
            };
            let fit = data.fit(&solver(), &settings).unwrap();
            assert!(
                !fit.warnings.iter().any(|w| w.contains("taken as exact")),
                "{setup:?}: {:?}",
                fit.warnings
            );
            assert!(
                fit.solution.report.is_usable(),
                "{setup:?}: {}",
                fit.solution.report
            );
            let se = fit.std_errors.unwrap();
            for p in 0..2 {
                let (rot, trans) = pose_error(&fit.estimate[p], &truth.estimate[p]);
                let st = (se[6 * p..6 * p + 3].iter().map(|s| s * s).sum::<f64>()).sqrt();
                let sr = (se[6 * p + 3..6 * p + 6].iter().map(|s| s * s).sum::<f64>()).sqrt();
                // The error's norm over the norm of its σ: within 4 of it.
                assert!(
                    trans < 4.0 * st,
                    "{setup:?} noisy {noisy} pose {p}: {trans} m, σ {st}"
                );
                assert!(
                    rot < 4.0 * sr,
                    "{setup:?} noisy {noisy} pose {p}: {rot} rad, σ {sr}"
                );
                assert!(st < 5e-3 && sr < 0.01, "{setup:?}: σ {st} m, {sr} rad");
            }
            let cse = &fit.camera_std_errors.as_ref().unwrap()[0];
            let err = fit.camera().params[0] - truth.cameras[0].params[0];
            assert!(
                err.abs() < 4.0 * cse[0],
                "{setup:?}: fx off by {err}, σ {}",
                cse[0]
            );
            eprintln!(
                "{setup:?} noisy {noisy}: rms {} px, iterations {}",
                fit.rms_px,
                fit.solution.report.num_iterations()
            );
            assert!(
                (fit.rms_px - 0.3 * 2f64.sqrt()).abs() < 0.05,
                "{}",
                fit.rms_px
            );
            assert!(fit.flagged_corners.is_empty());
            assert_eq!(fit.covariance_order.len(), 9 + 12);
        }
    }
}

#[test]
fn a_rig_on_the_hand_is_recovered_with_its_cameras() {
    use nlls::problems::rig::RigSettings;
    let cam = |fx: f64| {
        Camera::new(
            CameraModel::OpenCv,
            vec![fx, fx, 640.0, 512.0, -0.1, 0.04, 0.0, 0.0, 0.0],
        )
        .unwrap()
    };
    let rig = [
        Isometry3::identity(),
        Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, -0.05, 0.02),
        ),
    ];
    let arm_noise = (1e-4, 0.02f64.to_radians());
    for setup in [Setup::EyeInHand, Setup::EyeToHand] {
        let (data, truth) = HandEyeCorners::synthetic_rig(
            setup,
            &[cam(1000.0), cam(1100.0)],
            &rig,
            30,
            0.3,
            arm_noise,
            6,
        );
        assert_eq!(data.rig().num_cameras(), 2);
        let settings = CornersSettings {
            arm_noise: Some(arm_noise),
            cameras: RigSettings::default().try_with_fixed("k3").unwrap(),
        };
        let fit = data.fit(&solver(), &settings).unwrap();
        assert!(fit.solution.report.is_usable(), "{}", fit.solution.report);
        assert_eq!(fit.cameras.len(), 2);
        let se = fit.std_errors.unwrap();
        for p in 0..2 {
            let (rot, trans) = pose_error(&fit.estimate[p], &truth.estimate[p]);
            let st = (se[6 * p..6 * p + 3].iter().map(|s| s * s).sum::<f64>()).sqrt();
            let sr = (se[6 * p + 3..6 * p + 6].iter().map(|s| s * s).sum::<f64>()).sqrt();
            assert!(trans < 4.0 * st, "{setup:?} pose {p}: {trans} m, σ {st}");
            assert!(rot < 4.0 * sr, "{setup:?} pose {p}: {rot} rad, σ {sr}");
        }
        let rse = &fit.rig_std_errors.as_ref().unwrap()[1];
        let (_, trans) = pose_error(&fit.rig[1], &rig[1]);
        let st = rse.translation.iter().map(|s| s * s).sum::<f64>().sqrt();
        assert!(
            trans < 4.0 * st && st > 0.0,
            "{setup:?}: rig {trans} m, σ {st}"
        );
        assert_eq!(fit.camera_rms_px.len(), 2);
        assert!(fit.covariance_order.iter().any(|n| n == "rig1.t.x"));
    }
}

#[test]
fn noisy_arm_poses_taken_as_exact_are_named() {
    let arm_noise = (1e-4, 0.02f64.to_radians());
    for setup in [Setup::EyeInHand, Setup::EyeToHand] {
        let (data, _) = HandEyeCorners::synthetic(setup, 30, 0.3, arm_noise, 5);
        let fit = data.fit(&solver(), &CornersSettings::default()).unwrap();
        assert!(
            fit.warnings
                .iter()
                .any(|w| w.contains("taken as exact") && w.contains("--arm-noise")),
            "{setup:?}: {:?}",
            fit.warnings
        );
    }
}

#[test]
fn the_chain_jacobian_matches_dual_numbers_and_differences() {
    let camera = Camera::new(
        CameraModel::Fisheye,
        vec![520.0, 521.0, 641.0, 512.0, 0.03, -0.006, 0.001, -0.0003],
    )
    .unwrap();
    let pose = |x: f64, y: f64, z: f64, r: [f64; 3]| {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
        )
    };
    // Three poses whose chain puts the target 0.5 m in front of the camera, in each order.
    let a = pose(0.05, -0.02, 0.1, [0.1, -0.2, 0.3]);
    let b = pose(0.3, 0.1, -0.2, [-0.3, 0.2, 0.1]);
    let c = pose(-0.1, 0.2, 0.05, [0.05, 0.3, -0.2]);
    for links in [
        vec![true, false],
        vec![true, true, false],
        vec![false, false, false],
        vec![true, true, true, false],
        vec![true, false, false, false],
    ] {
        let chain = Chain::new(&links);
        // The last pose makes c_p land in front: c = F_1 … F_{K−1} · X_K · t_p.
        let mut front = Isometry3::identity();
        let given = [a, b, c];
        for (f, &inv) in links[..links.len() - 1].iter().enumerate() {
            let x = given[f];
            front *= if inv { x.inverse() } else { x };
        }
        let last = front.inverse() * pose(-0.1, 0.05, 0.5, [0.2, 0.1, -0.4]);
        let build = |which: u8| {
            let mut p = BlockProblem::new();
            let k = p
                .add_parameter_block(&camera.params, Euclidean::new(8))
                .unwrap();
            let mut blocks = vec![k];
            for (f, x) in given[..links.len() - 1].iter().chain([&last]).enumerate() {
                let _ = f;
                blocks.push(
                    p.add_parameter_block(&pose_to_params(x), Se3::default())
                        .unwrap(),
                );
            }
            for (i, j) in [(0, 0), (3, 1), (8, 5), (4, 2)] {
                let r = ChainReprojection {
                    t_p: [i as f64 * 0.025, j as f64 * 0.025, 0.0],
                    uv: [600.0, 500.0],
                    model: CameraModel::Fisheye,
                    chain,
                };
                match (which, links.len()) {
                    (0, _) => p.add_residual_block(AnalyticChainReprojection(r), &blocks),
                    (1, 2) => p.add_residual_block(AutoDiff::<_, 2, 20>::new(r), &blocks),
                    (1, 3) => p.add_residual_block(AutoDiff::<_, 2, 26>::new(r), &blocks),
                    (1, _) => p.add_residual_block(AutoDiff::<_, 2, 32>::new(r), &blocks),
                    _ => p.add_residual_block(Numeric::<_, 2>::new(r), &blocks),
                }
                .unwrap();
            }
            p
        };
        let analytic = build(0);
        let dual = check_block_jacobians(&analytic, &build(1)).unwrap();
        assert!(dual.max_relative_error < 1e-10, "{links:?}: {dual:?}");
        let fd = check_block_jacobians(&analytic, &build(2)).unwrap();
        assert!(fd.max_relative_error < 1e-6, "{links:?}: {fd:?}");
    }
}

#[test]
fn bad_files_are_refused_with_file_and_line() {
    let dir = std::env::temp_dir().join(format!("nlls-hec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (data, _) = HandEyeCorners::synthetic(Setup::EyeInHand, 6, 0.3, (1e-4, 3e-4), 2);
    let mut corners = String::from("view,x,y,z,u,v\n");
    for c in data.rig().corners() {
        let id = data.rig().instant_ids()[c.instant];
        corners += &format!(
            "{id},{},{},{},{},{}\n",
            c.t_p[0], c.t_p[1], c.t_p[2], c.uv[0], c.uv[1]
        );
    }
    let corners_path = dir.join("corners.csv");
    std::fs::write(&corners_path, corners).unwrap();
    let poses = |extra: &str| {
        let mut s = String::from("instant,tx,ty,tz,qw,qx,qy,qz\n");
        for (i, a) in data.arm_poses().iter().enumerate() {
            let q = a.rotation.quaternion();
            let t = a.translation.vector;
            s += &format!(
                "{i},{},{},{},{},{},{},{}\n",
                t.x, t.y, t.z, q.w, q.i, q.j, q.k
            );
        }
        s + extra
    };
    let path = dir.join("poses.csv");
    std::fs::write(&path, poses("")).unwrap();
    assert!(HandEyeCorners::from_csv(&corners_path, &path, Setup::EyeInHand).is_ok());
    // An instant in the poses file with no corners: its line.
    std::fs::write(&path, poses("17,0.5,0,0.4,1,0,0,0\n")).unwrap();
    let e = HandEyeCorners::from_csv(&corners_path, &path, Setup::EyeInHand).unwrap_err();
    assert_eq!(e.line, Some(8), "{e}");
    assert!(
        e.to_string()
            .contains("instant 17 has an arm pose but no corners"),
        "{e}"
    );
    assert!(e.to_string().contains("poses.csv"), "{e}");
    // An instant with corners and no arm pose.
    let short: String = poses("")
        .lines()
        .take(6)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&path, short).unwrap();
    let e = HandEyeCorners::from_csv(&corners_path, &path, Setup::EyeInHand).unwrap_err();
    assert!(
        e.to_string()
            .contains("instant 5 has corners but no arm pose"),
        "{e}"
    );
    // A quaternion that is not a rotation.
    std::fs::write(
        &path,
        poses("").replacen(",1,0,0,0", ",2,0,0,0", 1) + "9,0,0,0,2,0,0,0\n",
    )
    .unwrap();
    let e = HandEyeCorners::from_csv(&corners_path, &path, Setup::EyeInHand).unwrap_err();
    assert!(e.to_string().contains("quaternion norm"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn arm_rotations_about_one_axis_are_refused_naming_the_poses_that_trade() {
    // Eye-to-hand, the board on the hand turned only about the base's vertical: the board's
    // offset on the hand along its own axis that stays vertical, and c_T_arm's along the base
    // vertical, trade exactly (armTh_i · T(d e) = T(d e_z) · armTh_i for every i). The fit
    // is refused before the solve, in the poses' names, with the axis and the remedy.
    let camera = Camera::new(
        CameraModel::OpenCv,
        vec![1000.0, 1001.0, 641.0, 509.0, -0.1, 0.04, 0.0, 0.0, 0.0],
    )
    .unwrap();
    let w = Vector3::new(0.6, 0.0, 0.2);
    let cam_pos = Vector3::new(0.6, -0.8, 0.6);
    let look = (w - cam_pos).normalize();
    let x = Vector3::x();
    let base_r_c = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
        x,
        look.cross(&x),
        look,
    ]));
    let base_t_c = Isometry3::from_parts(
        Translation3::from(cam_pos),
        UnitQuaternion::from_rotation_matrix(&base_r_c),
    );
    let c_t_arm = base_t_c.inverse();
    // The board faces the camera at θ = 0 (its normal −look) and turns about the vertical.
    let tilt = UnitQuaternion::rotation_between(&Vector3::z(), &(-look)).unwrap();
    let h_t_t = Isometry3::from_parts(
        Translation3::new(0.01, 0.02, 0.05),
        UnitQuaternion::from_euler_angles(0.1, -0.05, 0.2),
    );
    let mut corners = Vec::new();
    let mut arm = Vec::new();
    for i in 0..15u64 {
        let f = i as f64;
        let theta = -0.6 + 1.2 * f / 14.0;
        let shift = Vector3::new(
            0.08 * (1.3 * f).sin(),
            0.06 * (0.7 * f).cos(),
            0.05 * (2.1 * f).sin(),
        );
        let base_t_board = Isometry3::from_parts(
            Translation3::from(w + shift),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta) * tilt,
        );
        arm.push((i, base_t_board * h_t_t.inverse()));
        for r in 0..6 {
            for c in 0..9 {
                let t_p = [c as f64 * 0.03 - 0.12, r as f64 * 0.03 - 0.075, 0.0];
                let p = c_t_arm * base_t_board * Point3::from(t_p);
                let uv = camera.project([p.x, p.y, p.z]).unwrap();
                // A deterministic ±0.2 px of noise.
                let k = (i * 54 + r * 9 + c) as f64;
                corners.push((
                    i,
                    t_p,
                    [uv[0] + 0.2 * (7.3 * k).sin(), uv[1] + 0.2 * (3.1 * k).cos()],
                ));
            }
        }
    }
    let data = CameraData::try_new(&corners).unwrap();
    let data = HandEyeCorners::new(Setup::EyeToHand, data, &arm).unwrap();
    let e = data
        .fit(&solver(), &CornersSettings::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("only about one axis"), "{e}");
    assert!(e.contains("h_T_t") && e.contains("c_T_arm"), "{e}");
    assert!(e.contains("rotate the hand about a second axis"), "{e}");
    // The axis named, in the hand frame: the one armTh_i's rotations keep vertical,
    // h_R_t · tilt⁻¹ · e_z (either sign).
    let axis = h_t_t.rotation * tilt.inverse_transform_vector(&Vector3::z());
    let words = |a: Vector3<f64>| format!("[{:.3}, {:.3}, {:.3}]", a.x, a.y, a.z);
    assert!(
        e.contains(&words(axis)) || e.contains(&words(-axis)),
        "{e}: expected {}",
        words(axis)
    );
}
