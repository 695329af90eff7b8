//! A known noise σ per measurement row (`with_sigmas`, the CSV column `sigma`): the Jacobians
//! and the fused normal equations stay exact, and on rows of mixed precision the weighted fit
//! is the better one and reports the right standard errors, relative and known σ alike.

use nalgebra::Vector3;
use nlls::problems::geometry::{Se3Update, pose_to_params};
use nlls::problems::hand_eye::{HandEye, estimate_to_params};
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::problems::synth::{Rng, Spec};
use nlls::solvers::check_jacobians;
use nlls::{JacobianSource, LevenbergMarquardt, Options, Problem};

/// Half the rows 1 mm, half 10 mm, alternating.
fn mixed(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| if i % 2 == 0 { 1e-3 } else { 1e-2 })
        .collect()
}

fn assert_jacobians<P: Problem>(p: &P, x: &[f64], what: &str) {
    let ad = check_jacobians(p, x, JacobianSource::Analytic, JacobianSource::AutoDiff).unwrap();
    assert!(ad.max_relative_error < 1e-12, "{what}: {ad:?}");
    assert!(ad.max_residual_difference < 1e-10, "{what}: {ad:?}");
}

/// Analytic = autodiff with σ_i, and the fused normal equations (analytic) give the same fit
/// as the stacked autodiff Jacobian: same cost, same estimate, same covariance.
#[test]
fn weighted_jacobians_and_normal_equations_are_exact() {
    let mut g = Rng::new(3);
    let sigmas = |n: usize, g: &mut Rng| (0..n).map(|_| g.uniform(1e-4, 1e-2)).collect();
    let reg = Registration::synthetic(1, Spec::new(50).with_sigma(1e-3)).data;
    let reg = reg.clone().with_sigmas(sigmas(reg.len(), &mut g)).unwrap();
    let he = HandEye::synthetic(
        2,
        Spec::new(50).with_sigma(1e-3).with_max_marker_offset(0.3),
    );
    let (he, he_truth) = (he.data.clone(), he.truth);
    let he = he.clone().with_sigmas(sigmas(he.len(), &mut g)).unwrap();
    let pl = Plane::synthetic(3, Spec::new(50).with_sigma(1e-3));
    let (pl, pl_truth) = (pl.data.clone(), pl.truth);
    let pl = pl.clone().with_sigmas(sigmas(pl.len(), &mut g)).unwrap();
    let x = pose_to_params(&g.pose()).to_vec();
    assert_jacobians(&reg.problem(Se3Update::Lecture), &x, "registration");
    let v1 = he.registration_v1(he_truth.h_p).unwrap();
    assert!(v1.inverse_sigmas().is_some());
    assert_jacobians(&v1.problem(Se3Update::Lecture), &x, "hand-eye v1");
    let xe = estimate_to_params(&he_truth);
    assert_jacobians(&he.problem_v2(Se3Update::Lecture), &xe, "hand-eye v2");
    let n = pl_truth.normal;
    assert_jacobians(&pl.problem(), &[n.x, n.y, n.z, 0.3], "plane");

    let solvers = [JacobianSource::Analytic, JacobianSource::AutoDiff].map(|jacobian| {
        LevenbergMarquardt::new(Options {
            jacobian,
            ..Options::default()
        })
    });
    let fits = solvers.map(|s| {
        [
            reg.fit(&s, None).unwrap().solution,
            he.fit_v1(he_truth.h_p, &s, None).unwrap().solution,
            he.fit_v2(&s, None).unwrap().solution,
            pl.fit(&s, None).unwrap().solution,
        ]
    });
    for (k, (a, b)) in fits[0].iter().zip(&fits[1]).enumerate() {
        let (ca, cb) = (a.report.final_cost, b.report.final_cost);
        assert!((ca - cb).abs() <= 1e-9 * ca, "module {k}: {ca} vs {cb}");
        for (p, q) in a.params.iter().zip(&b.params) {
            assert!(
                (p - q).abs() < 1e-9 * (1.0 + q.abs()),
                "module {k}: {p} vs {q}"
            );
        }
        let (sa, sb) = (
            a.covariance.as_ref().unwrap().std_errors(),
            b.covariance.as_ref().unwrap().std_errors(),
        );
        for (p, q) in sa.iter().zip(&sb) {
            assert!((p - q).abs() < 1e-6 * q, "module {k}: {p} vs {q}");
        }
    }
}

/// The empirical spread over `runs` fits against the mean reported standard error.
fn spread_over_reported(errors: &[Vec<f64>], reported: &[f64]) -> Vec<f64> {
    let runs = errors.len() as f64;
    (0..reported.len())
        .map(|k| {
            let mean = errors.iter().map(|e| e[k]).sum::<f64>() / runs;
            let var = errors.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (runs - 1.0);
            var.sqrt() / reported[k]
        })
        .collect()
}

/// Registration of 100 pairs, half measured to 1 mm and half to 10 mm, 300 noisy copies: the
/// weighted fit's spread matches its reported standard errors within 15 % in every tangent
/// direction, both with σ̂ estimated and with the σ_i taken as known, and its translation is
/// at least twice as precise as the unweighted fit's.
#[test]
fn mixed_precision_registration_is_weighted_and_its_errors_are_right() {
    let base = Registration::synthetic(8, Spec::new(100).with_sigma(0.0));
    let (a0, b) = (base.data.a().to_vec(), base.data.b().to_vec());
    let truth = base.truth;
    let sigmas = mixed(a0.len());
    let lm = LevenbergMarquardt::default();
    let mut g = Rng::new(21);
    let runs = 300;
    let (mut errors, mut plain_errors) = (Vec::new(), Vec::new());
    let (mut relative, mut known) = (vec![0.0; 6], vec![0.0; 6]);
    for _ in 0..runs {
        let a: Vec<[f64; 3]> = a0
            .iter()
            .zip(&sigmas)
            .map(|(p, s)| {
                let e = g.gauss3(*s);
                [p[0] + e.x, p[1] + e.y, p[2] + e.z]
            })
            .collect();
        let plain = Registration::new(a, b.clone()).unwrap();
        let weighted = plain.clone().with_sigmas(sigmas.clone()).unwrap();
        let tangent_error = |e: nalgebra::Isometry3<f64>| {
            let r = e.rotation;
            let dt = r.inverse() * (truth.translation.vector - e.translation.vector);
            let dr = (r.inverse() * truth.rotation).scaled_axis();
            vec![dt.x, dt.y, dt.z, dr.x, dr.y, dr.z]
        };
        let fit = weighted.fit(&lm, None).unwrap();
        errors.push(tangent_error(fit.estimate));
        plain_errors.push(tangent_error(plain.fit(&lm, None).unwrap().estimate));
        let c = fit.solution.covariance.clone().unwrap();
        for (k, s) in c.std_errors().iter().enumerate() {
            relative[k] += s / runs as f64;
        }
        for (k, s) in c.with_known_sigma().std_errors().iter().enumerate() {
            known[k] += s / runs as f64;
        }
    }
    for (what, reported) in [("σ̂ estimated", &relative), ("σ known", &known)] {
        let ratios = spread_over_reported(&errors, reported);
        println!("registration, {what}: spread / reported {ratios:.3?}");
        for r in ratios {
            assert!((r - 1.0).abs() < 0.15, "{what}: {r}");
        }
    }
    let rms = |e: &[Vec<f64>], k: usize| {
        (e.iter().map(|v| v[k] * v[k]).sum::<f64>() / runs as f64).sqrt()
    };
    for k in 0..3 {
        let (w, p) = (rms(&errors, k), rms(&plain_errors, k));
        println!("translation {k}: weighted {w:.2e} m, unweighted {p:.2e} m");
        assert!(
            w < 0.5 * p,
            "translation {k}: weighted {w} vs unweighted {p}"
        );
    }
}

/// The same for a plane of 200 points and hand-eye ver.2 of 100 poses (rows of mixed
/// precision): the normal's, the offset's and every ver.2 unknown's spread within 15 % of the
/// reported standard errors.
#[test]
fn mixed_precision_plane_and_hand_eye_report_the_right_errors() {
    let lm = LevenbergMarquardt::default();
    let runs = 300;
    let mut g = Rng::new(4);

    let base = Plane::synthetic(6, Spec::new(200).with_sigma(0.0));
    let (points, truth) = (base.data.points().to_vec(), base.truth);
    let sigmas = mixed(points.len());
    let (mut errors, mut reported) = (Vec::new(), vec![0.0; 3]);
    for _ in 0..runs {
        let noisy: Vec<[f64; 3]> = points
            .iter()
            .zip(&sigmas)
            .map(|(p, s)| {
                let e = truth.normal * (s * g.gauss());
                [p[0] + e.x, p[1] + e.y, p[2] + e.z]
            })
            .collect();
        let plane = Plane::new(noisy)
            .unwrap()
            .with_sigmas(sigmas.clone())
            .unwrap();
        let fit = plane.fit(&lm, None).unwrap();
        let n = fit.estimate.normal;
        // Tangent coordinates of the normal at the estimate: the tilt towards the truth.
        let (b1, b2) = nlls::problems::geometry::tangent_basis(&[n.x, n.y, n.z]);
        let d = truth.normal - n;
        let dot = |b: [f64; 3]| b[0] * d.x + b[1] * d.y + b[2] * d.z;
        errors.push(vec![dot(b1), dot(b2), truth.offset - fit.estimate.offset]);
        for (k, s) in fit
            .solution
            .covariance
            .unwrap()
            .std_errors()
            .iter()
            .enumerate()
        {
            reported[k] += s / runs as f64;
        }
    }
    let ratios = spread_over_reported(&errors, &reported);
    println!("plane: spread / reported {ratios:.3?}");
    for r in ratios {
        assert!((r - 1.0).abs() < 0.15, "plane: {r}");
    }

    let base = HandEye::synthetic(
        5,
        Spec::new(100).with_sigma(0.0).with_max_marker_offset(0.3),
    );
    let (poses, truth) = (base.data.arm_poses(), base.truth);
    let sigmas = mixed(poses.len());
    let (mut errors, mut reported) = (Vec::new(), vec![0.0; 9]);
    for _ in 0..runs {
        let c_p = base
            .data
            .camera_points()
            .iter()
            .zip(&sigmas)
            .map(|(p, s)| {
                let e = g.gauss3(*s);
                [p[0] + e.x, p[1] + e.y, p[2] + e.z]
            })
            .collect();
        let he = HandEye::new(poses.clone(), c_p)
            .unwrap()
            .with_sigmas(sigmas.clone())
            .unwrap();
        let fit = he.fit_v2(&lm, Some(truth)).unwrap();
        let e = fit.estimate;
        let r = e.c_t_arm.rotation;
        let dt = r.inverse() * (truth.c_t_arm.translation.vector - e.c_t_arm.translation.vector);
        let dr = (r.inverse() * truth.c_t_arm.rotation).scaled_axis();
        let dh: Vector3<f64> = truth.h_p - e.h_p;
        errors.push(vec![dt.x, dt.y, dt.z, dr.x, dr.y, dr.z, dh.x, dh.y, dh.z]);
        for (k, s) in fit
            .solution
            .covariance
            .unwrap()
            .std_errors()
            .iter()
            .enumerate()
        {
            reported[k] += s / runs as f64;
        }
    }
    let ratios = spread_over_reported(&errors, &reported);
    println!("hand-eye ver.2: spread / reported {ratios:.3?}");
    for r in ratios {
        assert!((r - 1.0).abs() < 0.15, "hand-eye: {r}");
    }
}

/// The `sigma` column: read when present (any position), refused with its line when not a
/// positive number; files without it read as before.
#[test]
fn the_sigma_column_is_read_and_checked() {
    let text = "x,y,z,sigma\n0,0,0,0.001\n1,0,0,0.002\n0,1,0,0.004\n1,1,0.001,0.001\n";
    let plane = Plane::from_reader(text.as_bytes(), "p.csv").unwrap();
    assert_eq!(
        plane.inverse_sigmas().unwrap(),
        &[1000.0, 500.0, 250.0, 1000.0]
    );
    let plain = Plane::from_reader("x,y,z\n0,0,0\n1,0,0\n0,1,0\n".as_bytes(), "p.csv").unwrap();
    assert!(plain.inverse_sigmas().is_none());
    let bad = Plane::from_reader("x,y,z,sigma\n0,0,0,0.001\n1,0,0,0\n".as_bytes(), "p.csv");
    assert_eq!(
        bad.unwrap_err().to_string(),
        "p.csv:3: column sigma: 0 is not a positive standard deviation"
    );
    let reg = "sigma,ax,ay,az,bx,by,bz\n0.5,1,2,3,1,2,3\n";
    let reg = Registration::from_reader(reg.as_bytes(), "r.csv").unwrap();
    assert_eq!(reg.inverse_sigmas().unwrap(), &[2.0]);
    let he = "tx,ty,tz,qw,qx,qy,qz,cx,cy,cz,sigma\n0,0,0,1,0,0,0,1,2,3,-1\n";
    let e = HandEye::from_reader(he.as_bytes(), "h.csv").unwrap_err();
    assert!(
        e.to_string().starts_with("h.csv:2: column sigma: -1"),
        "{e}"
    );
}
