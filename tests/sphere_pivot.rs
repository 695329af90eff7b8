//! Sphere fitting and pivot calibration: Jacobians (analytic = autodiff = numeric, fused =
//! block by block), the truth recovered within its reported standard errors over 100 seeds,
//! degenerate data refused in the problem's terms, the CSV kinds read and checked.

use nalgebra::{Isometry3, Point3, Vector3};
use nlls::problems::FitError;
use nlls::problems::pivot::Pivot;
use nlls::problems::sphere::Sphere;
use nlls::problems::synth::{Rng, Spec};
use nlls::solvers::check_jacobians;
use nlls::{JacobianSource, LevenbergMarquardt, Loss, Manifold, Method, Options, Problem};

fn assert_jacobians<P: Problem>(p: &P, x: &[f64], what: &str) {
    let ad = check_jacobians(p, x, JacobianSource::Analytic, JacobianSource::AutoDiff).unwrap();
    assert!(
        ad.max_relative_error < 1e-12,
        "{what}: analytic vs autodiff {ad:?}"
    );
    assert!(ad.max_residual_difference < 1e-14, "{what}: {ad:?}");
    let nd = check_jacobians(p, x, JacobianSource::Analytic, JacobianSource::Numeric).unwrap();
    assert!(
        nd.max_relative_error < 1e-7,
        "{what}: analytic vs numeric {nd:?}"
    );
}

/// `JᵀJ`, `Jᵀr` and the cost block by block from the analytic Jacobian, against the fused
/// pass.
fn assert_fused_matches<P: Problem>(p: &P, x: &[f64], what: &str) {
    let n = p.manifold().tangent_size();
    let b = p.block_size();
    let (mut h0, mut g0, mut c0) = (vec![0.0; n * n], vec![0.0; n], 0.0);
    let (mut r, mut j) = (vec![0.0; b], vec![0.0; b * n]);
    for i in 0..p.num_blocks() {
        p.jacobian(x, i, &mut r, &mut j).unwrap();
        for k in 0..b {
            c0 += 0.5 * r[k] * r[k];
            for a in 0..n {
                g0[a] += j[k * n + a] * r[k];
                for c in 0..n {
                    h0[a * n + c] += j[k * n + a] * j[k * n + c];
                }
            }
        }
    }
    let (mut h, mut g) = (vec![0.0; n * n], vec![0.0; n]);
    let mut norms = vec![f64::NAN; p.num_blocks()];
    let c = p
        .normal_equations(x, 0..p.num_blocks(), &mut h, &mut g, &mut norms)
        .expect("a fused path")
        .unwrap();
    let hs = h0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let gs = g0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (a, b) in h.iter().zip(&h0) {
        assert!((a - b).abs() <= 1e-12 * hs, "{what} JᵀJ: {a} vs {b}");
    }
    for (a, b) in g.iter().zip(&g0) {
        assert!((a - b).abs() <= 1e-10 * gs, "{what} Jᵀr: {a} vs {b}");
    }
    assert!((c - c0).abs() <= 1e-12 * c0, "{what} cost: {c} vs {c0}");
    assert!((2.0 * c - norms.iter().sum::<f64>()).abs() <= 1e-12 * c0);
}

#[test]
fn jacobians_and_fused_passes_agree() {
    let mut g = Rng::new(4);
    // An odd count: the sphere's pass takes the rows in pairs, and the last one alone.
    let s = Sphere::synthetic(1, Spec::new(41));
    let p = Pivot::synthetic(2, Spec::new(41));
    let sigmas: Vec<f64> = (0..41).map(|i| 1e-3 * (1.0 + (i % 3) as f64)).collect();
    let ws = s.data.clone().with_sigmas(sigmas.clone()).unwrap();
    let wp = p.data.clone().with_sigmas(sigmas).unwrap();
    for _ in 0..5 {
        let c = s.truth.center + g.gauss3(0.01);
        let xs = [c.x, c.y, c.z, 0.05 + g.uniform(-0.01, 0.01)];
        let (h, a) = (p.truth.h_p + g.gauss3(0.05), p.truth.arm_p + g.gauss3(0.05));
        let xp = [h.x, h.y, h.z, a.x, a.y, a.z];
        for (what, sphere) in [("sphere", &s.data), ("weighted sphere", &ws)] {
            assert_jacobians(&sphere.problem(), &xs, what);
            assert_fused_matches(&sphere.problem(), &xs, what);
        }
        for (what, pivot) in [("pivot", &p.data), ("weighted pivot", &wp)] {
            assert_jacobians(&pivot.problem(), &xp, what);
            assert_fused_matches(&pivot.problem(), &xp, what);
        }
    }
}

/// A centre on a data point leaves that row without a normal: the fused pass refuses it by
/// its index, whether the row is first or second of a pair or the odd one out.
#[test]
fn a_centre_on_a_point_is_refused_by_its_row() {
    let s = Sphere::synthetic(3, Spec::new(41));
    let p = s.data.problem();
    let (mut h, mut g, mut norms) = ([0.0; 16], [0.0; 4], vec![0.0; 41]);
    for row in [0, 1, 2, 7, 39, 40] {
        let q = s.data.points()[row];
        let x = [q[0], q[1], q[2], 0.05];
        let e = p
            .normal_equations(&x, 0..41, &mut h, &mut g, &mut norms)
            .expect("a fused path")
            .unwrap_err();
        assert!(
            matches!(e, nlls::EvalError::OutOfDomain { block, .. } if block == row),
            "row {row}: {e:?}"
        );
        // And from a range starting at an odd row: the index is the problem's, not the range's.
        if row >= 1 {
            let e = p
                .normal_equations(&x, 1..41, &mut h, &mut g, &mut norms[1..])
                .expect("a fused path")
                .unwrap_err();
            assert!(
                matches!(e, nlls::EvalError::OutOfDomain { block, .. } if block == row),
                "row {row} from 1: {e:?}"
            );
        }
    }
}

/// Noise-free data: both closed forms are exact, and the refinement keeps them.
#[test]
fn noise_free_data_give_the_truth() {
    let lm = LevenbergMarquardt::default();
    for seed in 0..5 {
        let s = Sphere::synthetic(seed, Spec::new(200).with_sigma(0.0));
        let c = s.data.closed_form().unwrap();
        assert!((c.center - s.truth.center).norm() < 1e-10, "seed {seed}");
        assert!((c.radius - s.truth.radius).abs() < 1e-10);
        let fit = s.data.fit(&lm, None).unwrap();
        assert!((fit.estimate.center - s.truth.center).norm() < 1e-10);
        let p = Pivot::synthetic(seed, Spec::new(30).with_sigma(0.0));
        let c = p.data.closed_form().unwrap();
        assert!((c.h_p - p.truth.h_p).norm() < 1e-10, "seed {seed}");
        assert!((c.arm_p - p.truth.arm_p).norm() < 1e-10);
        let fit = p.data.fit(&lm, None).unwrap();
        assert!((fit.estimate.h_p - p.truth.h_p).norm() < 1e-10);
    }
}

/// Over the seeds (each with its own truth and geometry), how many have coordinate k within
/// 3 reported standard errors, and the RMS of the error over its reported standard error
/// (1 when the reported errors are right).
struct Coverage {
    within: Vec<usize>,
    rms_z: Vec<f64>,
}

fn coverage(errors: &[Vec<f64>], std_errors: &[Vec<f64>]) -> Coverage {
    let runs = errors.len() as f64;
    let n = errors[0].len();
    let z = |k: usize| errors.iter().zip(std_errors).map(move |(e, s)| e[k] / s[k]);
    Coverage {
        within: (0..n)
            .map(|k| z(k).filter(|z| z.abs() <= 3.0).count())
            .collect(),
        rms_z: (0..n)
            .map(|k| (z(k).map(|z| z * z).sum::<f64>() / runs).sqrt())
            .collect(),
    }
}

/// The figure: 1 mm noise on a 60° cap of a 50 mm sphere (1000 points), 100 seeds:
/// every centre coordinate (and the radius) within its reported 3σ in at least 99 seeds, and
/// the errors over their reported standard errors have an RMS within 20 % of 1.
#[test]
fn sphere_centre_is_within_its_reported_errors() {
    let lm = LevenbergMarquardt::default();
    let (mut errors, mut ses) = (Vec::new(), Vec::new());
    for seed in 0..100 {
        let s = Sphere::synthetic(seed, Spec::new(1000));
        let fit = s.data.fit(&lm, None).unwrap();
        let e = fit.estimate;
        errors.push(vec![
            e.center.x - s.truth.center.x,
            e.center.y - s.truth.center.y,
            e.center.z - s.truth.center.z,
            e.radius - s.truth.radius,
        ]);
        ses.push(fit.solution.covariance.unwrap().std_errors());
    }
    let c = coverage(&errors, &ses);
    println!(
        "sphere, 60° cap of 50 mm, 1 mm noise, 1000 points, 100 seeds: within 3σ {:?} (x, y, z, r); RMS of error / reported σ {:.3?}; mean σ(centre x) {:.3} mm",
        c.within,
        c.rms_z,
        ses.iter().map(|s| s[0]).sum::<f64>() / 100.0 * 1e3
    );
    assert!(c.within.iter().all(|&w| w >= 99), "{:?}", c.within);
    assert!(
        c.rms_z.iter().all(|r| (0.8..1.2).contains(r)),
        "{:?}",
        c.rms_z
    );
}

/// The sphere's closed form corrects the linear fit's bias on a cap (the linear fit alone
/// fails this test): its cost is within 0.1 % of the geometric minimum, and its centre within
/// the minimum's reported standard error, on caps from 30° to the whole sphere, near and far
/// from the origin.
#[test]
fn the_sphere_closed_form_starts_next_to_the_geometric_minimum() {
    let lm = LevenbergMarquardt::default();
    for (cap, offset) in [
        (30.0, 0.0),
        (60.0, 0.0),
        (60.0, 1e3),
        (120.0, 0.0),
        (360.0, 0.0),
    ] {
        for seed in 0..10 {
            let s = Sphere::synthetic(seed, Spec::new(2000).with_cap_deg(cap));
            let moved: Vec<[f64; 3]> = s
                .data
                .points()
                .iter()
                .map(|p| [p[0] + offset, p[1] - offset, p[2] + offset])
                .collect();
            let data = Sphere::new(moved).unwrap();
            let start = data.closed_form().unwrap();
            let fit = data.fit(&lm, None).unwrap();
            let report = &fit.solution.report;
            let excess = report.initial_cost / report.final_cost - 1.0;
            let se = fit.solution.covariance.unwrap().std_errors();
            let off = start.center - fit.estimate.center;
            let what = format!("cap {cap}°, offset {offset} m, seed {seed}");
            assert!(
                excess < 1e-3,
                "{what}: start cost {excess:.2e} above the minimum"
            );
            for k in 0..3 {
                assert!(
                    off[k].abs() < se[k],
                    "{what}: centre {k} off by {} (σ {})",
                    off[k],
                    se[k]
                );
            }
            assert!(
                (start.radius - fit.estimate.radius).abs() < se[3],
                "{what}: radius"
            );
        }
    }
}

/// 30 poses tilted up to 30°, 1 mm tip noise, 100 seeds: every coordinate of h_p and arm_p
/// within its reported 3σ in at least 99 seeds, the RMS of error / σ within 20 % of 1.
#[test]
fn pivot_tip_is_within_its_reported_errors() {
    let lm = LevenbergMarquardt::default();
    let (mut errors, mut ses) = (Vec::new(), Vec::new());
    for seed in 0..100 {
        let p = Pivot::synthetic(seed, Spec::new(30).with_max_tilt_deg(30.0));
        let fit = p.data.fit(&lm, None).unwrap();
        let (h, a) = (
            fit.estimate.h_p - p.truth.h_p,
            fit.estimate.arm_p - p.truth.arm_p,
        );
        errors.push(vec![h.x, h.y, h.z, a.x, a.y, a.z]);
        ses.push(fit.solution.covariance.unwrap().std_errors());
    }
    let c = coverage(&errors, &ses);
    println!(
        "pivot, 30 poses, tilt ≤ 30°, 1 mm noise, 100 seeds: within 3σ {:?} (h_p, arm_p); RMS of error / reported σ {:.3?}",
        c.within, c.rms_z
    );
    assert!(c.within.iter().all(|&w| w >= 99), "{:?}", c.within);
    assert!(
        c.rms_z.iter().all(|r| (0.8..1.2).contains(r)),
        "{:?}",
        c.rms_z
    );
}

/// The pivot is linear: its closed form is the least-squares minimum, so the refinement does
/// not move it.
#[test]
fn the_pivot_closed_form_is_the_minimum() {
    let p = Pivot::synthetic(7, Spec::new(200));
    let c = p.data.closed_form().unwrap();
    let fit = p.data.fit(&LevenbergMarquardt::default(), None).unwrap();
    assert!((fit.estimate.h_p - c.h_p).norm() < 1e-12);
    assert!((fit.estimate.arm_p - c.arm_p).norm() < 1e-12);
}

/// Gross rows among good ones: flagged, and a robust loss recovers the truth.
#[test]
fn outliers_are_flagged_and_a_robust_loss_recovers_the_truth() {
    let s = Sphere::synthetic(3, Spec::new(500).with_outliers(0.05));
    let plain = s.data.fit(&LevenbergMarquardt::default(), None).unwrap();
    let flagged = plain.solution.outlier_rows();
    let found = s
        .outlier_rows
        .iter()
        .filter(|i| flagged.contains(i))
        .count();
    assert!(
        found * 10 >= s.outlier_rows.len() * 8,
        "{found} of {}",
        s.outlier_rows.len()
    );
    let robust = Method::LevenbergMarquardt.with_options(Options {
        loss: Loss::Cauchy(2e-3),
        ..Options::default()
    });
    let fit = s.data.fit(&robust, None).unwrap();
    let se = fit.solution.covariance.unwrap().std_errors();
    let err = fit.estimate.center - s.truth.center;
    for k in 0..3 {
        assert!(
            err[k].abs() <= 4.0 * se[k],
            "centre {k}: {} vs σ {}",
            err[k],
            se[k]
        );
    }

    let p = Pivot::synthetic(3, Spec::new(100).with_outliers(0.05));
    let plain = p.data.fit(&LevenbergMarquardt::default(), None).unwrap();
    let flagged = plain.solution.outlier_rows();
    assert!(
        p.outlier_rows.iter().all(|i| flagged.contains(i)),
        "{flagged:?} vs {:?}",
        p.outlier_rows
    );
}

fn message(e: FitError) -> String {
    match e {
        FitError::Degenerate(m) => m,
        other => panic!("expected Degenerate, got {other:?}"),
    }
}

#[test]
fn degenerate_spheres_are_named() {
    let lm = LevenbergMarquardt::default();
    // On a circle: every sphere through it fits.
    let circle: Vec<[f64; 3]> = (0..30)
        .map(|i| {
            let a = i as f64 * 0.2;
            [0.1 + 0.05 * a.cos(), 0.2 + 0.05 * a.sin(), 0.3]
        })
        .collect();
    let m = message(Sphere::new(circle).unwrap().fit(&lm, None).unwrap_err());
    assert!(
        m.contains("one plane") && m.contains("[0.000, 0.000, 1.000]"),
        "{m}"
    );
    let line: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 2.0 * i as f64, 0.0]).collect();
    let m = message(Sphere::new(line).unwrap().closed_form().unwrap_err());
    assert!(m.contains("one line"), "{m}");
    let few = vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let m = message(Sphere::new(few).unwrap().closed_form().unwrap_err());
    assert!(m.contains("3 points"), "{m}");
    assert!(Sphere::new(vec![[f64::NAN, 0.0, 0.0]]).is_err());
}

#[test]
fn degenerate_pivots_are_named() {
    let lm = LevenbergMarquardt::default();
    let h_p = Vector3::new(0.0, 0.01, 0.2);
    let arm_p = Vector3::new(0.5, 0.0, 0.1);
    let placed = |axis_angle: Vector3<f64>| {
        let rot = Isometry3::rotation(axis_angle);
        let tip = rot * Point3::from(h_p);
        Isometry3::from_parts((arm_p - tip.coords).into(), rot.rotation)
    };
    // Turning about the hand's z axis only: h_p z cannot be told from arm_p.
    let one_axis: Vec<_> = (0..10)
        .map(|i| placed(Vector3::z() * (0.3 * i as f64)))
        .collect();
    let m = message(Pivot::new(one_axis).unwrap().fit(&lm, None).unwrap_err());
    assert!(
        m.contains("only about one axis") && m.contains("[0.000, 0.000, 1.000]"),
        "{m}"
    );
    let same = vec![placed(Vector3::x() * 0.2); 5];
    let m = message(Pivot::new(same).unwrap().closed_form().unwrap_err());
    assert!(m.contains("same orientation"), "{m}");
    let m = message(
        Pivot::new(vec![placed(Vector3::x())])
            .unwrap()
            .closed_form()
            .unwrap_err(),
    );
    assert!(m.contains("1 arm pose"), "{m}");
}

#[test]
fn the_csv_kinds_are_read_and_checked() {
    let dir = std::env::temp_dir().join(format!("nlls-sphere-pivot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sphere = dir.join("sphere.csv");
    std::fs::write(
        &sphere,
        "x,y,z\n0.05,0,0\n0,0.05,0\n0,0,0.05\n-0.05,0,0\n0,-0.05,0\n",
    )
    .unwrap();
    let fit = Sphere::from_csv(&sphere)
        .unwrap()
        .fit(&LevenbergMarquardt::default(), None)
        .unwrap();
    assert!(fit.estimate.center.norm() < 1e-12 && (fit.estimate.radius - 0.05).abs() < 1e-12);
    std::fs::write(&sphere, "x,y,z,sigma\n1,2,3,0.001\n1,2,4,0\n").unwrap();
    let e = Sphere::from_csv(&sphere).unwrap_err();
    assert_eq!(e.line, Some(3), "{e}");
    let pivot = dir.join("pivot.csv");
    std::fs::write(
        &pivot,
        "tx,ty,tz,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,0,0.5,0,0,0\n",
    )
    .unwrap();
    let e = Pivot::from_csv(&pivot).unwrap_err();
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.to_string().contains("quaternion"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
