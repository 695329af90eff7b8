//! Camera calibration (OpenCV's model from a planar target): the closed-form Jacobian against
//! dual numbers and differences, Zhang's start, the truth recovered within the reported
//! standard errors (Monte-Carlo), held intrinsics, warnings, and the file's errors.

use nlls::nalgebra::Isometry3;
use nlls::problems::FitError;
use nlls::problems::camera::{
    AnalyticReprojection, CalibrationSettings, CameraData, CameraModel, Intrinsics, Reprojection,
};
use nlls::problems::geometry::{Se3, pose_to_params};
use nlls::solvers::{AutoDiff, Numeric, Subset};
use nlls::{
    BlockProblem, Euclidean, JacobianSource, LevenbergMarquardt, Options, check_block_jacobians,
};

fn lm() -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        initial_damping: 1e-8,
        ..Options::default()
    })
}

fn settings() -> CalibrationSettings {
    CalibrationSettings::default().with_image_size([1280, 1024])
}

/// One corner's residual block three ways over the same parameter blocks (the intrinsics
/// block optionally a `Subset`).
fn jacobian_problems(
    k: &Intrinsics,
    pose: &Isometry3<f64>,
    held: &[usize],
    aspect: Option<f64>,
) -> [BlockProblem; 3] {
    let corners = [[0.1, 0.05, 0.0], [-0.08, 0.12, 0.01], [0.2, -0.1, 0.0]];
    let uv = [700.0, 500.0];
    std::array::from_fn(|kind| {
        let mut p = BlockProblem::new();
        let kb = if held.is_empty() {
            p.add_parameter_block(&k.to_array(), Euclidean::new(9))
        } else {
            p.add_parameter_block(&k.to_array(), Subset::new(Euclidean::new(9), held).unwrap())
        }
        .unwrap();
        let pb = p
            .add_parameter_block(&pose_to_params(pose), Se3::default())
            .unwrap();
        let tangent = 9 - held.len() + 6;
        for t_p in corners {
            let r = Reprojection {
                t_p,
                uv,
                aspect,
                model: CameraModel::OpenCv,
            };
            match (kind, tangent) {
                (0, _) => p.add_residual_block(AnalyticReprojection(r), &[kb, pb]),
                (1, 15) => p.add_residual_block(AutoDiff::<_, 2, 15>::new(r), &[kb, pb]),
                (1, 12) => p.add_residual_block(AutoDiff::<_, 2, 12>::new(r), &[kb, pb]),
                (1, 11) => p.add_residual_block(AutoDiff::<_, 2, 11>::new(r), &[kb, pb]),
                _ => p.add_residual_block(Numeric::<_, 2>::new(r), &[kb, pb]),
            }
            .unwrap();
        }
        p
    })
}

#[test]
fn the_closed_form_jacobian_matches_dual_numbers_and_differences() {
    let (_, truth) = CameraData::synthetic_with_truth(3, [9, 6], 0.0, 5);
    let k = Intrinsics {
        p1: 0.004,
        p2: -0.003,
        k3: 0.05,
        ..truth.intrinsics
    };
    for (held, aspect) in [
        (&[][..], None),
        (&[6, 7, 8][..], None),
        (&[0, 2, 3][..], Some(1.01)),
    ] {
        let [analytic, dual, numeric] = jacobian_problems(&k, &truth.poses[1], held, aspect);
        let c = check_block_jacobians(&analytic, &dual).unwrap();
        assert!(c.max_relative_error < 1e-10, "{held:?}: dual {c:?}");
        let c = check_block_jacobians(&analytic, &numeric).unwrap();
        assert!(c.max_relative_error < 1e-5, "{held:?}: numeric {c:?}");
    }
}

#[test]
fn undistort_inverts_the_model() {
    let (_, truth) = CameraData::synthetic_with_truth(1, [9, 6], 0.0, 2);
    let k = truth.intrinsics;
    for xy in [[0.0, 0.0], [0.3, -0.2], [-0.5, 0.4], [0.55, 0.45]] {
        let d = k.distort(xy);
        let uv = [k.fx * d[0] + k.cx, k.fy * d[1] + k.cy];
        let back = k.undistort(uv).unwrap();
        assert!((back[0] - xy[0]).abs() < 1e-9 && (back[1] - xy[1]).abs() < 1e-9);
    }
}

#[test]
fn zhangs_start_is_near_the_truth() {
    // Issue 13's figure: the closed-form start alone within 2 % of the truth on fx and fy, on
    // every seed of 1–100 (20 views, 0.2 px). What is left is the division model's mismatch
    // with OpenCV's k1, k2, k3, p1, p2 (about 1 % at worst).
    let (mut within, mut worst) = (0, 0.0f64);
    for seed in 1..=100 {
        let (data, truth) = CameraData::synthetic_with_truth(20, [9, 6], 0.2, seed);
        let (k, poses) = data.closed_form(&settings()).unwrap();
        let k = k.to_intrinsics().unwrap();
        let t = truth.intrinsics;
        let e = (k.fx / t.fx - 1.0).abs().max((k.fy / t.fy - 1.0).abs());
        worst = worst.max(e);
        within += usize::from(e <= 0.02);
        // Poses: typically within 1° and 1 cm; a far, steep view can be 3.5° and 1.5 cm off
        // (seeds 1–100).
        let mut rots = Vec::new();
        for (p, q) in poses.iter().zip(&truth.poses) {
            let (rot, trans) = nlls::problems::pinhole::pose_error(p, q);
            assert!(
                rot < 0.1 && trans < 0.03,
                "seed {seed}: pose {rot} rad {trans} m"
            );
            rots.push(rot);
        }
        rots.sort_by(f64::total_cmp);
        assert!(
            rots[rots.len() / 2] < 0.02,
            "seed {seed}: median pose error {rots:?}"
        );
    }
    println!(
        "start within 2 % on fx, fy: {within} of 100 seeds; worst {:.2} %",
        100.0 * worst
    );
    assert!(within == 100, "{within} within 2 %, worst {worst}");
}

#[test]
fn zhangs_start_without_the_image_size_finds_the_principal_point() {
    // No image centre to hold the principal point at: the distortion is centred on the
    // corners' centroid first, then on the principal point Zhang's free system finds (the
    // generator draws it within 20 px of the image centre, the views anywhere in the image).
    let (mut within, mut worst, mut pps) = (0, 0.0f64, Vec::new());
    for seed in 1..=100 {
        let (data, truth) = CameraData::synthetic_with_truth(20, [9, 6], 0.2, seed);
        let (k, _) = data.closed_form(&CalibrationSettings::default()).unwrap();
        let k = k.to_intrinsics().unwrap();
        let t = truth.intrinsics;
        let e = (k.fx / t.fx - 1.0).abs().max((k.fy / t.fy - 1.0).abs());
        worst = worst.max(e);
        within += usize::from(e <= 0.02);
        let pp = (k.cx - t.cx).hypot(k.cy - t.cy);
        pps.push(pp);
    }
    pps.sort_by(f64::total_cmp);
    println!(
        "without the image size: {within} of 100 within 2 %, worst {:.2} %; principal point \
         off by {:.1} px (median), {:.1} px (worst)",
        100.0 * worst,
        pps[50],
        pps[99]
    );
    // Seeds 1–100 read 98 within 2 %, worst 2.4 %, the principal point 10 px off (median).
    assert!(
        within >= 95 && worst < 0.04 && pps[50] < 15.0,
        "{within} within 2 %, worst {worst}, principal point {pps:?}"
    );
}

#[test]
fn the_truth_is_within_the_reported_standard_errors() {
    // Monte-Carlo over 100 seeds (20 views, 0.2 px): the intrinsics' errors divided by their
    // standard errors have unit spread, and ≥ 99 % lie within 3 (issue 13's figure).
    // The view and corner tests run at a family-wise rate of 1 % per fit: over 100 clean
    // fits a few flags may come by chance, not more.
    // The views' poses likewise: the truth's translation (camera frame) and rotation (the
    // small rotation of est⁻¹·truth, target frame) against the reported pose errors.
    let (mut sum2, mut count, mut within3, mut flagged) = (0.0, 0, 0, 0);
    let mut pose_z = Vec::new();
    for seed in 0..100 {
        let (data, truth) = CameraData::synthetic_with_truth(20, [9, 6], 0.2, 1000 + seed);
        let fit = data.calibrate(&lm(), &settings()).unwrap();
        let pose_se = fit
            .pose_std_errors
            .as_ref()
            .expect("clean data: pose errors");
        for ((est, tru), s) in fit.poses.iter().zip(&truth.poses).zip(pose_se) {
            let dt = tru.translation.vector - est.translation.vector;
            let dr = (est.rotation.inverse() * tru.rotation).scaled_axis();
            for i in 0..3 {
                pose_z.push(dt[i] / s.translation[i]);
                pose_z.push(dr[i] / s.rotation[i]);
            }
        }
        let se = fit.std_errors.clone().unwrap();
        for ((e, t), s) in fit
            .intrinsics()
            .unwrap()
            .to_array()
            .iter()
            .zip(truth.intrinsics.to_array())
            .zip(se)
        {
            let z = (e - t) / s;
            sum2 += z * z;
            count += 1;
            within3 += usize::from(z.abs() <= 3.0);
        }
        // The RMS of 2-D errors with 0.2 px per axis is 0.28 px, less the fitted share.
        assert!(
            (0.25..0.31).contains(&fit.rms_px),
            "seed {seed}: {}",
            fit.rms_px
        );
        flagged += usize::from(!fit.warnings.is_empty() || !fit.flagged_corners.is_empty());
    }
    let spread = (sum2 / count as f64).sqrt();
    println!("z spread {spread:.3}; within 3σ {within3} of {count}; {flagged} fits flagged");
    let pose_spread = (pose_z.iter().map(|z| z * z).sum::<f64>() / pose_z.len() as f64).sqrt();
    let pose_within = pose_z.iter().filter(|z| z.abs() <= 3.0).count();
    println!(
        "poses: z spread {pose_spread:.3}; within 3σ {pose_within} of {}",
        pose_z.len()
    );
    assert!(
        (0.85..1.15).contains(&pose_spread),
        "pose z spread {pose_spread}"
    );
    assert!(
        pose_within * 100 >= 99 * pose_z.len(),
        "poses: {pose_within} of {} within 3σ",
        pose_z.len()
    );
    assert!((0.85..1.15).contains(&spread), "z spread {spread}");
    assert!(
        within3 * 100 >= 99 * count,
        "{within3} of {count} within 3σ"
    );
    assert!(
        flagged <= 5,
        "{flagged} of 100 clean fits flagged something"
    );
}

#[test]
fn dual_numbers_and_central_differences_reach_the_same_minimum() {
    let (data, _) = CameraData::synthetic_with_truth(10, [9, 6], 0.2, 4);
    let a = data.calibrate(&lm(), &settings()).unwrap();
    let mut s = settings().try_with_fixed("k3").unwrap();
    let b = data.calibrate(&lm(), &s).unwrap();
    assert_eq!(b.intrinsics().unwrap().k3, 0.0);
    assert_eq!(b.std_errors.clone().unwrap()[8], 0.0);
    assert!(b.rms_px >= a.rms_px);
    for source in [JacobianSource::AutoDiff, JacobianSource::Numeric] {
        s.jacobian = source;
        let c = data.calibrate(&lm(), &s).unwrap();
        for (x, y) in b
            .intrinsics()
            .unwrap()
            .to_array()
            .iter()
            .zip(c.intrinsics().unwrap().to_array())
        {
            assert!(
                (x - y).abs() <= 1e-6 * x.abs().max(1e-3),
                "{source:?}: {x} vs {y}"
            );
        }
        let (se_b, se_c) = (b.std_errors.clone().unwrap(), c.std_errors.clone().unwrap());
        for (x, y) in se_b.iter().zip(se_c) {
            assert!(
                (x - y).abs() <= 1e-4 * x.abs().max(1e-12),
                "{source:?}: σ {x} vs {y}"
            );
        }
    }
}

#[test]
fn held_intrinsics_and_aspect_ratio_stay() {
    let (data, _) = CameraData::synthetic_with_truth(10, [9, 6], 0.2, 6);
    let mut s = settings().try_with_fixed("p1,p2,k3,cx,cy").unwrap();
    s.fix_aspect_ratio = true;
    let start = data.closed_form(&s).unwrap().0.to_intrinsics().unwrap();
    let fit = data.calibrate(&lm(), &s).unwrap();
    let k = fit.intrinsics().unwrap();
    assert_eq!(
        (k.p1, k.p2, k.k3, k.cx, k.cy),
        (0.0, 0.0, 0.0, start.cx, start.cy)
    );
    assert!((k.fx / k.fy - start.fx / start.fy).abs() < 1e-12);
    assert_ne!(k.fy, start.fy);
    let se = fit.std_errors.clone().unwrap();
    assert!(se[1] > 0.0 && (se[0] / se[1] - k.fx / k.fy).abs() < 1e-12);
}

#[test]
fn an_outlier_corner_and_a_bad_view_are_flagged() {
    let (data, _) = CameraData::synthetic_with_truth(12, [9, 6], 0.2, 8);
    let mut rows: Vec<(u64, [f64; 3], [f64; 2])> = data
        .corners()
        .iter()
        .map(|c| (data.view_ids()[c.view], c.t_p, c.uv))
        .collect();
    rows[100].2[0] += 10.0;
    // View 5 off by a 2 px blur in every corner: a bad detection.
    let mut rng = 1u64;
    for r in rows.iter_mut().filter(|r| r.0 == 5) {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        r.2[1] += 2.0 * (((rng >> 11) as f64 / (1u64 << 53) as f64) - 0.5) * 3.0;
    }
    let data = CameraData::try_new(&rows).unwrap();
    let fit = data.calibrate(&lm(), &settings()).unwrap();
    assert_eq!(fit.flagged_corners.first().map(|c| c.0), Some(100));
    assert_eq!(fit.flagged_views.first(), Some(&5));
    assert!(
        fit.warnings.iter().any(|w| w.contains("5 (")),
        "{:?}",
        fit.warnings
    );
}

#[test]
fn fronto_parallel_views_are_warned_about() {
    let (data, truth) = CameraData::synthetic_with_truth(8, [9, 6], 0.2, 9);
    // The same board, seen square-on, near the image centre.
    let k = truth.intrinsics;
    let mut rows = Vec::new();
    for v in 0..8u64 {
        let yaw = 0.3 * v as f64;
        let pose = Isometry3::new(
            nlls::nalgebra::Vector3::new(-0.1 + 0.01 * v as f64, -0.06, 0.9),
            nlls::nalgebra::Vector3::new(0.02 * (v % 3) as f64, 0.01, yaw),
        );
        for c in data.corners().iter().filter(|c| c.view == 0) {
            let p = pose * nlls::nalgebra::Point3::from(c.t_p);
            rows.push((v, c.t_p, k.project([p.x, p.y, p.z]).unwrap()));
        }
    }
    let data = CameraData::try_new(&rows).unwrap();
    let fit = data.calibrate(&lm(), &settings());
    let warnings = match fit {
        Ok(fit) => fit.warnings,
        Err(FitError::Degenerate(m)) => vec![m],
        Err(e) => panic!("{e}"),
    };
    let all = warnings.join("\n");
    assert!(all.contains("fronto-parallel"), "{all}");
}

#[test]
fn a_target_that_is_not_planar_is_calibrated_from_its_projections() {
    // Two boards at a right angle (a calibration corner): the 9 × 6 board and a 9 × 4 one
    // standing up from its first row toward the camera, seen in the generator's views.
    let (data, truth) = CameraData::synthetic_with_truth(12, [9, 6], 0.0, 21);
    let k = truth.intrinsics;
    let mut rng = 7u64;
    let mut noise = || {
        // Uniform with σ = 0.2 px.
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.2 * 12f64.sqrt()
    };
    let mut rows = Vec::new();
    for (v, pose) in truth.poses.iter().enumerate() {
        let board = data.corners().iter().filter(|c| c.view == v).map(|c| c.t_p);
        let wall =
            (0..9).flat_map(|i| (1..5).map(move |j| [0.025 * i as f64, 0.0, -0.025 * j as f64]));
        for t_p in board.chain(wall) {
            let c = pose * nlls::nalgebra::Point3::from(t_p);
            let uv = k.project([c.x, c.y, c.z]).unwrap();
            rows.push((v as u64, t_p, [uv[0] + noise(), uv[1] + noise()]));
        }
    }
    let data = CameraData::try_new(&rows).unwrap();
    let (start, _) = data.closed_form(&settings()).unwrap();
    let start = start.to_intrinsics().unwrap();
    assert!(
        (start.fx / k.fx - 1.0).abs() < 0.1,
        "start {start:?} vs {k:?}"
    );
    let fit = data.calibrate(&lm(), &settings()).unwrap();
    let se = fit.std_errors.clone().unwrap();
    for (i, (e, t)) in fit
        .intrinsics()
        .unwrap()
        .to_array()
        .iter()
        .zip(k.to_array())
        .enumerate()
    {
        assert!((e - t).abs() < 4.0 * se[i], "{i}: {e} vs {t} ± {}", se[i]);
    }
    assert!(fit.rms_px < 0.3, "{}", fit.rms_px);
}

#[test]
fn bad_files_are_refused_with_the_line() {
    let cases = [
        (
            "view,x,y,z,u,v\n0,0,0,0,1,1\n0,1,0,0,2,1\n0,0,1,0,1,2\n",
            ":2:",
            "at least 4",
        ),
        (
            "view,x,y,z,u,v\n0,0,0,0,1,1\n0,1,0,0,2,1\n0,2,0,0,3,1\n0,3,0,0,4,1\n",
            ":2:",
            "collinear",
        ),
        (
            "view,x,y,z,u,v\n0.5,0,0,0,1,1\n",
            ":2:",
            "not a non-negative integer",
        ),
        (
            "view,x,y,z,u,v\n-1,0,0,0,1,1\n",
            ":2:",
            "not a non-negative integer",
        ),
        (
            "view,x,y,z,u,v\n0,0,0,0,1,1\n0,1,0,0,2,1\n0,0,1,0,1,2\n0,1,1,0,2,2\n1,0,0,0,1,1\n",
            ":6:",
            "view 1 has 1 point",
        ),
        (
            "view,x,y,z,u,v\n0,0,0,0,1,1\n0,1,0,0,2,1\n0,0,1,0,1,2\n0,1,1,1,2,2\n",
            ":2:",
            "not on one plane",
        ),
        ("view,x,y,z,u\n0,0,0,0,1\n", ":1:", "missing column"),
    ];
    for (text, line, what) in cases {
        let e = CameraData::from_reader(text.as_bytes(), "f.csv").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("f.csv") && msg.contains(line) && msg.contains(what),
            "{text:?}: {msg}"
        );
    }
}

#[test]
fn the_shared_generator_file_is_calibrated_to_the_truth() {
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/bench/make_datasets.py");
    if !script.exists() {
        eprintln!("skipped: {} is absent", script.display());
        return;
    }
    let dir = std::env::temp_dir().join(format!("nlls-camera-{}", std::process::id()));
    let ran = std::process::Command::new("python3")
        .arg(&script)
        .args(["--kind", "camera", "--views", "20", "--seed", "2", "--out"])
        .arg(&dir)
        .output();
    match ran {
        Ok(o) if o.status.success() => {}
        other => {
            eprintln!("skipped: python3 make_datasets.py did not run ({other:?})");
            return;
        }
    }
    let data = CameraData::from_csv(&dir.join("camera_9x6_v20_s2.csv")).unwrap();
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("camera_9x6_v20_s2.truth.json")).unwrap(),
    )
    .unwrap();
    let fit = data.calibrate(&lm(), &settings()).unwrap();
    let se = fit.std_errors.clone().unwrap();
    for (i, name) in nlls::problems::camera::INTRINSIC_NAMES.iter().enumerate() {
        let t = truth["camera"][name].as_f64().unwrap();
        let e = fit.intrinsics().unwrap().to_array()[i];
        assert!(
            (e - t).abs() < 4.0 * se[i],
            "{name}: {e} vs {t} ± {}",
            se[i]
        );
    }
    assert_eq!(fit.poses.len(), 20);
    std::fs::remove_dir_all(&dir).ok();
}
