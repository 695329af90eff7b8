//! Hand-eye calibration from target poses: Jacobians, truth recovered by every method in both
//! setups, standard errors that cover the truth (Monte-Carlo), outliers, degenerate motion,
//! the real MoveIt samples.

// Poses and coordinates are indexed as in the formulas (pose k, coordinate c).
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use nlls::problems::FitError;
use nlls::problems::hand_eye_poses::{HandEyePoses, Method, PoseNoise, PosesSettings, Setup};
use nlls::solvers::check_jacobians;
use nlls::{JacobianSource, LevenbergMarquardt, Loss, Problem};
use std::path::PathBuf;

const SETUPS: [Setup; 2] = [Setup::EyeToHand, Setup::EyeInHand];

/// Translation error (m) and rotation error vector (rad, left) of `est` against `truth`, in
/// the coordinates of the fit's standard errors.
fn error(est: &Isometry3<f64>, truth: &Isometry3<f64>) -> [f64; 6] {
    let t = est.translation.vector - truth.translation.vector;
    let w = (est.rotation * truth.rotation.inverse()).scaled_axis();
    [t.x, t.y, t.z, w.x, w.y, w.z]
}

#[test]
fn analytic_jacobian_and_normal_equations_match_autodiff_and_differences() {
    for setup in SETUPS {
        let (data, truth) = HandEyePoses::synthetic(setup, 20, 0.1, 4);
        let off = Isometry3::new(
            Vector3::new(0.01, -0.02, 0.03),
            Vector3::new(0.05, 0.1, -0.07),
        );
        let weights: Vec<f64> = (0..data.len()).map(|i| [1.0, 0.3, 0.0][i % 3]).collect();
        for (est, weighted) in [
            (truth, false),
            ([truth[0] * off, off * truth[1]], false),
            (truth, true),
        ] {
            let x = data.to_params(&est);
            let p = if weighted {
                data.problem(0.0005, 0.002).with_weights(&weights)
            } else {
                data.problem(0.0005, 0.002)
            };
            let ad = check_jacobians(&p, &x, JacobianSource::Analytic, JacobianSource::AutoDiff)
                .unwrap();
            assert!(ad.max_relative_error < 1e-10, "{setup:?}: {ad:?}");
            assert!(ad.max_residual_difference < 1e-9, "{setup:?}: {ad:?}");
            let nd =
                check_jacobians(&p, &x, JacobianSource::Analytic, JacobianSource::Numeric).unwrap();
            assert!(nd.max_relative_error < 1e-6, "{setup:?}: {nd:?}");
            // The fused normal equations equal Σ JᵢᵀJᵢ, Σ Jᵢᵀrᵢ.
            let (mut h, mut g) = (vec![0.0; 144], vec![0.0; 12]);
            let mut norms = vec![0.0; data.len()];
            let cost = p
                .normal_equations(&x, 0..data.len(), &mut h, &mut g, &mut norms)
                .unwrap()
                .unwrap();
            let (mut h2, mut g2, mut c2) = (vec![0.0; 144], vec![0.0; 12], 0.0);
            let (mut r, mut j) = ([0.0; 6], [0.0; 72]);
            for i in 0..data.len() {
                p.jacobian(&x, i, &mut r, &mut j).unwrap();
                for a in 0..12 {
                    for b in 0..12 {
                        h2[a * 12 + b] +=
                            (0..6).map(|k| j[k * 12 + a] * j[k * 12 + b]).sum::<f64>();
                    }
                    g2[a] += (0..6).map(|k| j[k * 12 + a] * r[k]).sum::<f64>();
                }
                let s: f64 = r.iter().map(|v| v * v).sum();
                assert!((s - norms[i]).abs() <= 1e-9 * s.max(1.0));
                c2 += 0.5 * s;
            }
            let scale = h2.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (a, b) in h.iter().zip(&h2) {
                assert!((a - b).abs() <= 1e-12 * scale, "{setup:?}: H {a} vs {b}");
            }
            let gs = g2.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (a, b) in g.iter().zip(&g2) {
                assert!((a - b).abs() <= 1e-10 * gs, "{setup:?}: g {a} vs {b}");
            }
            assert!((cost - c2).abs() <= 1e-10 * c2);
        }
    }
}

#[test]
fn every_method_recovers_noise_free_truth_in_both_setups() {
    let exact = PoseNoise {
        t: 0.0,
        r: 0.0,
        arm_t: 0.0,
        arm_r: 0.0,
    };
    for setup in SETUPS {
        let (data, truth, _) = HandEyePoses::synthetic_with(setup, 15, exact, 0.0, 11);
        for method in [Method::Nonlinear, Method::Shah, Method::Park, Method::Point] {
            let settings = PosesSettings {
                method,
                ..PosesSettings::default()
            };
            let fit = data.fit(&LevenbergMarquardt::default(), &settings).unwrap();
            for k in 0..2 {
                let e = error(&fit.estimate[k], &truth[k]);
                let worst = e.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                assert!(worst < 1e-8, "{setup:?} {method:?} pose {k}: {e:?}");
            }
        }
    }
}

#[test]
fn standard_errors_cover_the_truth_and_clean_poses_are_not_flagged() {
    // 100 seeds per setup at the generator's default noise, 30 poses: every coordinate's
    // error over its standard error should be N(0, 1).
    let (mut inside, mut total, mut sum_z2) = (0usize, 0usize, 0.0);
    let mut flagged_fits = 0;
    for setup in SETUPS {
        for seed in 0..100 {
            let (data, truth) = HandEyePoses::synthetic(setup, 30, 0.0, 1000 + seed);
            let fit = data
                .fit(&LevenbergMarquardt::default(), &PosesSettings::default())
                .unwrap();
            let se = fit.std_errors.expect("standard errors");
            for k in 0..2 {
                let e = error(&fit.estimate[k], &truth[k]);
                for c in 0..6 {
                    let z = e[c] / se[6 * k + c];
                    inside += (z.abs() <= 3.0) as usize;
                    total += 1;
                    sum_z2 += z * z;
                }
            }
            flagged_fits += (!fit.flagged.is_empty()) as usize;
        }
    }
    let share = inside as f64 / total as f64;
    let spread = (sum_z2 / total as f64).sqrt();
    println!(
        "within 3σ: {inside}/{total}; z spread {spread:.3}; fits with a flag {flagged_fits}/200"
    );
    assert!(share >= 0.99, "{share}");
    assert!((0.85..1.15).contains(&spread), "{spread}");
    // The test's family-wise false-positive rate is 1 %: a handful of 200 at most.
    assert!(flagged_fits <= 8, "{flagged_fits}");
}

/// The estimated noise's 90 % χ² intervals (from `PosesFit::noise_dof`) cover the true σ_t and
/// σ_r in about 90 % of fits: the degrees of freedom are right. The arm is noise-free here, so
/// the camera's noise is the whole of the residuals'.
#[test]
fn the_noise_intervals_cover_the_true_noise_nine_times_in_ten() {
    let noise = PoseNoise {
        arm_t: 0.0,
        arm_r: 0.0,
        ..PoseNoise::default()
    };
    let (mut cover_t, mut cover_r, mut fits) = (0, 0, 0);
    for setup in SETUPS {
        for seed in 0..100 {
            let (data, _, _) = HandEyePoses::synthetic_with(setup, 12, noise, 0.0, 3000 + seed);
            let fit = data
                .fit(&LevenbergMarquardt::default(), &PosesSettings::default())
                .unwrap();
            let (kt, kr) = fit
                .noise_dof
                .expect("estimated noise has degrees of freedom");
            // 12 poses: 36 residuals of each kind share the 12 unknowns.
            assert!(
                (kt + kr - 60.0).abs() < 1e-6 && kt > 20.0 && kr > 20.0,
                "{kt} {kr}"
            );
            let covers = |s: f64, k: f64, truth: f64| {
                let k = k.round() as usize;
                let lo = s * (k as f64 / nlls::solvers::chi2_quantile(k, 0.05)).sqrt();
                let hi = s * (k as f64 / nlls::solvers::chi2_quantile(k, 0.95)).sqrt();
                usize::from(lo <= truth && truth <= hi)
            };
            cover_t += covers(fit.noise.0, kt, noise.t);
            cover_r += covers(fit.noise.1, kr, noise.r);
            fits += 1;
        }
    }
    println!("90 % intervals cover σ_t in {cover_t}/{fits}, σ_r in {cover_r}/{fits}");
    // Binomial(200, 0.9): 180 ± 4.2; ±3.5 sd.
    for c in [cover_t, cover_r] {
        assert!((165..=195).contains(&c), "{cover_t} {cover_r} of {fits}");
    }
}

fn bundled(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// `cTt` of row `k` moved by `deg` about a fixed axis and by `metres` along another.
fn corrupt(data: &HandEyePoses, k: usize, deg: f64, metres: f64) -> HandEyePoses {
    let (arm, mut cam) = data.poses();
    let dq = UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.8, 0.5)),
        deg.to_radians(),
    );
    let c = cam[k];
    let t = c.translation.vector + Vector3::new(0.6, 0.0, -0.8) * metres;
    cam[k] = Isometry3::from_parts(Translation3::from(t), dq * c.rotation);
    HandEyePoses::new(data.setup(), &arm, &cam).unwrap()
}

#[test]
fn a_gross_outlier_pose_is_flagged_and_the_robust_fit_ignores_it() {
    let lm = LevenbergMarquardt::default();
    let robust = PosesSettings {
        loss: Loss::Cauchy(3.0),
        ..PosesSettings::default()
    };
    for setup in SETUPS {
        for seed in 0..5 {
            let (clean, _) = HandEyePoses::synthetic(setup, 40, 0.0, 500 + seed);
            let k = 17;
            let bad = corrupt(&clean, k, 5.0, 0.03);
            let reference = clean.fit(&lm, &PosesSettings::default()).unwrap();
            let se = reference.std_errors.unwrap();
            // Least squares flags it (and says what to do) …
            let ls = bad.fit(&lm, &PosesSettings::default()).unwrap();
            assert_eq!(ls.flagged.first().map(|f| f.0), Some(k), "{setup:?} {seed}");
            assert!(
                ls.warnings.iter().any(|w| w.contains("robust loss")),
                "{:?}",
                ls.warnings
            );
            // … and the robust fit leaves it out: within one standard error of the clean fit.
            let fit = bad.fit(&lm, &robust).unwrap();
            assert_eq!(fit.flagged.first().map(|f| f.0), Some(k));
            assert_eq!(fit.excluded, vec![k]);
            for p in 0..2 {
                let d = error(&fit.estimate[p], &reference.estimate[p]);
                for c in 0..6 {
                    assert!(
                        d[c].abs() < se[6 * p + c],
                        "{setup:?} {seed}: pose {p} coordinate {c}: {} vs σ {}",
                        d[c],
                        se[6 * p + c]
                    );
                }
            }
            // On clean data the robust fit keeps every row and agrees with least squares.
            let same = clean.fit(&lm, &robust).unwrap();
            if same.excluded.is_empty() {
                for p in 0..2 {
                    let d = error(&same.estimate[p], &reference.estimate[p]);
                    assert!(d.iter().zip(&se[6 * p..]).all(|(a, s)| a.abs() < 0.01 * s));
                }
            }
        }
    }
}

#[test]
fn closed_forms_alone_land_near_the_truth_and_a_known_noise_is_used_as_given() {
    let lm = LevenbergMarquardt::default();
    for setup in SETUPS {
        let (data, truth) = HandEyePoses::synthetic(setup, 30, 0.0, 77);
        for method in [Method::Shah, Method::Park, Method::Point] {
            let fit = data
                .fit(
                    &lm,
                    &PosesSettings {
                        method,
                        ..PosesSettings::default()
                    },
                )
                .unwrap();
            assert!(fit.std_errors.is_none());
            for p in 0..2 {
                let e = error(&fit.estimate[p], &truth[p]);
                let (t, r) = (
                    Vector3::new(e[0], e[1], e[2]).norm(),
                    Vector3::new(e[3], e[4], e[5]).norm(),
                );
                assert!(
                    t < 0.005 && r < 0.5f64.to_radians(),
                    "{setup:?} {method:?} {p}: {t} m, {r} rad"
                );
            }
        }
        let noise = PoseNoise::default();
        let given = PosesSettings {
            noise: Some((noise.t, noise.r)),
            ..PosesSettings::default()
        };
        let fit = data.fit(&lm, &given).unwrap();
        assert!(!fit.noise_estimated);
        assert_eq!(fit.noise, (noise.t, noise.r));
        let estimated = data.fit(&lm, &PosesSettings::default()).unwrap();
        // The same model, weights close: standard errors within 25 % of each other.
        for (a, b) in fit
            .std_errors
            .unwrap()
            .iter()
            .zip(&estimated.std_errors.unwrap())
        {
            assert!((a / b - 1.0).abs() < 0.25, "{a} vs {b}");
        }
    }
}

#[test]
fn degenerate_motion_is_refused_with_the_direction_named() {
    let lm = LevenbergMarquardt::default();
    let (data, _) = HandEyePoses::synthetic(Setup::EyeToHand, 20, 0.0, 5);
    let (arm, _) = data.poses();
    let truth = [
        Isometry3::new(Vector3::new(0.1, 0.2, 1.2), Vector3::new(2.0, 0.3, -0.4)),
        Isometry3::new(Vector3::new(0.01, 0.02, 0.08), Vector3::new(0.1, 0.0, 0.2)),
    ];
    let measure = |arm: &[Isometry3<f64>]| -> Vec<Isometry3<f64>> {
        arm.iter().map(|a| truth[0] * a * truth[1]).collect()
    };
    // The hand rotates only about its own z axis.
    let about_z: Vec<Isometry3<f64>> = (0..10)
        .map(|i| {
            let base = arm[0];
            base * Isometry3::new(
                Vector3::new(0.01 * i as f64, 0.0, 0.0),
                Vector3::z() * (0.3 * i as f64),
            )
        })
        .collect();
    let d = HandEyePoses::new(Setup::EyeToHand, &about_z, &measure(&about_z)).unwrap();
    match d.fit(&lm, &PosesSettings::default()) {
        Err(FitError::Degenerate(m)) => {
            assert!(
                m.contains("one axis")
                    && m.contains("[0.000, 0.000, 1.000]")
                    && m.contains("hand frame"),
                "{m}"
            )
        }
        other => panic!("{other:?}"),
    }
    // Pure translations.
    let shifted: Vec<Isometry3<f64>> = (0..10)
        .map(|i| {
            Isometry3::from_parts(
                Translation3::new(0.05 * i as f64, 0.02 * (i * i) as f64, 0.0),
                arm[0].rotation,
            )
        })
        .collect();
    let d = HandEyePoses::new(Setup::EyeToHand, &shifted, &measure(&shifted)).unwrap();
    assert!(
        matches!(d.fit(&lm, &PosesSettings::default()), Err(FitError::Degenerate(m)) if m.contains("same hand orientation"))
    );
    // Two poses.
    let d = HandEyePoses::new(Setup::EyeInHand, &arm[..2], &measure(&arm[..2])).unwrap();
    assert!(
        matches!(d.fit(&lm, &PosesSettings::default()), Err(FitError::Degenerate(m)) if m.contains("at least 3"))
    );
}

#[test]
fn bad_files_are_refused_with_the_line() {
    let header = "tx,ty,tz,qw,qx,qy,qz,ttx,tty,ttz,tqw,tqx,tqy,tqz\n";
    let good = "0.1,0.2,0.3,1,0,0,0,0.1,0.2,1.0,1,0,0,0\n";
    let cases = [
        (
            format!("{header}{good}0.1,0.2,0.3,0.5,0,0,0,0.1,0.2,1.0,1,0,0,0\n"),
            "armTh quaternion",
        ),
        (
            format!("{header}{good}{good}0.1,0.2,0.3,1,0,0,0,0.1,0.2,1.0,1,0,0,nan\n"),
            ":4",
        ),
        (format!("{header}{good}0.1,0.2,0.3,1,0,0,0,0.1\n"), ":3"),
        (header.to_string(), ""),
    ];
    for (text, expect) in cases {
        let e = HandEyePoses::from_reader(text.as_bytes(), "f.csv", Setup::EyeToHand).unwrap_err();
        assert!(
            e.to_string().contains(expect) && e.to_string().contains("f.csv"),
            "{e}"
        );
    }
}

#[test]
fn moveit_samples_put_the_camera_within_2_mm_of_moveits_reference() {
    let data = HandEyePoses::from_csv(
        &bundled("data/real/moveit_eye_to_hand_poses.csv"),
        Setup::EyeToHand,
    )
    .unwrap();
    let fit = data
        .fit(&LevenbergMarquardt::default(), &PosesSettings::default())
        .unwrap();
    let reference = Vector3::new(0.659, -0.249, 0.830);
    let d = (fit.camera_position() - reference).norm();
    println!(
        "camera {:?}, {:.2} mm from MoveIt's reference",
        fit.camera_position(),
        1e3 * d
    );
    assert!(d < 0.002, "{d}");
    // MoveIt's test sees the same RMS errors: 4.59 mm, 0.089°.
    assert!(
        (fit.rms_translation - 0.00459).abs() < 0.0001
            && (fit.rms_rotation.to_degrees() - 0.089).abs() < 0.002
    );
}

#[test]
fn inverted_conventions_are_named() {
    let lm = LevenbergMarquardt::default();
    let (data, _) = HandEyePoses::synthetic(Setup::EyeToHand, 30, 0.0, 21);
    let (arm, cam) = data.poses();
    let inverted: Vec<Isometry3<f64>> = cam.iter().map(|c| c.inverse()).collect();
    let wrong = HandEyePoses::new(Setup::EyeToHand, &arm, &inverted).unwrap();
    let fit = wrong.fit(&lm, &PosesSettings::default()).unwrap();
    assert!(
        fit.warnings.iter().any(|w| w.contains("with cTt inverted")),
        "{:?}",
        fit.warnings
    );
    let swapped = HandEyePoses::new(Setup::EyeInHand, &arm, &cam).unwrap();
    let fit = swapped.fit(&lm, &PosesSettings::default()).unwrap();
    assert!(
        fit.warnings
            .iter()
            .any(|w| w.contains("--setup eye-to-hand")),
        "{:?}",
        fit.warnings
    );
    // Data that fit give no such hint.
    let fit = data.fit(&lm, &PosesSettings::default()).unwrap();
    assert!(
        fit.warnings.iter().all(|w| !w.contains("conventions")),
        "{:?}",
        fit.warnings
    );
}
