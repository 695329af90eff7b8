//! The calibration modules: Jacobians (analytic = autodiff = numeric), truth recovered from
//! each module's own start, solvers agree, the real MoveIt eye-to-hand data.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use nlls::problems::geometry::{Se3Update, pose_to_params};
use nlls::problems::hand_eye::{HandEye, HandEyeEstimate, estimate_to_params};
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::problems::synth::{Rng, Spec};
use nlls::solvers::check_jacobians;
use nlls::{JacobianSource, LevenbergMarquardt, Method, Options, Problem};
use proptest::prelude::*;
use std::path::PathBuf;

fn bundled(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn hand_eye_data(seed: u64, n: usize, tilt_deg: f64, sigma: f64) -> (HandEye, HandEyeEstimate) {
    let spec = Spec::new(n)
        .with_sigma(sigma)
        .with_max_tilt_deg(tilt_deg)
        .with_max_marker_offset(0.3);
    let s = HandEye::synthetic(seed, spec);
    (s.data, s.truth)
}

fn registration_data(seed: u64, n: usize, sigma: f64) -> (Registration, Isometry3<f64>) {
    let s = Registration::synthetic(seed, Spec::new(n).with_sigma(sigma));
    (s.data, s.truth)
}

fn plane_data(seed: u64, n: usize, sigma: f64) -> (Plane, Vector3<f64>, f64) {
    let s = Plane::synthetic(seed, Spec::new(n).with_sigma(sigma));
    (s.data, s.truth.normal, s.truth.offset)
}

fn assert_jacobians<P: Problem>(p: &P, x: &[f64], what: &str) {
    let ad = check_jacobians(p, x, JacobianSource::Analytic, JacobianSource::AutoDiff).unwrap();
    assert!(
        ad.max_relative_error < 1e-12,
        "{what}: analytic vs autodiff {ad:?}"
    );
    assert!(ad.max_residual_difference < 1e-14, "{what}: {ad:?}");
    let nd = check_jacobians(p, x, JacobianSource::Analytic, JacobianSource::Numeric).unwrap();
    assert!(
        nd.max_relative_error < 1e-8,
        "{what}: analytic vs numeric {nd:?}"
    );
}

#[test]
fn jacobians_agree_for_every_module_and_update() {
    let (reg, truth) = registration_data(1, 20, 0.0);
    let (he, est) = hand_eye_data(2, 20, 60.0, 0.0);
    let (pl, n, d) = plane_data(3, 20, 0.0);
    let mut g = Rng::new(9);
    for update in [Se3Update::Lecture, Se3Update::Exponential] {
        for x in [
            pose_to_params(&truth).to_vec(),
            pose_to_params(&g.pose()).to_vec(),
        ] {
            assert_jacobians(&reg.problem(update), &x, "registration");
            let v1 = he.registration_v1(est.h_p).unwrap();
            assert_jacobians(&v1.problem(update), &x, "hand-eye v1");
        }
        for e in [
            est,
            HandEyeEstimate {
                c_t_arm: g.pose(),
                h_p: Vector3::new(0.1, -0.2, 0.05),
            },
        ] {
            assert_jacobians(
                &he.problem_v2(update),
                &estimate_to_params(&e),
                "hand-eye v2",
            );
        }
    }
    assert_jacobians(&pl.problem(), &[n.x, n.y, n.z, d], "plane");
    let m = Vector3::new(0.3, -0.9, 0.2).normalize();
    assert_jacobians(&pl.problem(), &[m.x, m.y, m.z, 0.7], "plane");
}

#[test]
fn gn_and_lm_analytic_and_autodiff_agree_on_every_module() {
    let (reg, _) = registration_data(4, 200, 1e-3);
    let (he, _) = hand_eye_data(5, 200, 60.0, 1e-3);
    let (pl, _, _) = plane_data(6, 200, 1e-3);
    let mut costs = vec![Vec::new(); 4];
    for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
        for jac in [JacobianSource::Analytic, JacobianSource::AutoDiff] {
            let s = method.with_options(Options {
                jacobian: jac,
                ..Options::default()
            });
            costs[0].push(reg.fit(&s, None).unwrap().solution.report.final_cost);
            costs[1].push(
                he.fit_v1(Vector3::new(0.0, 0.0, 0.1), &s, None)
                    .unwrap()
                    .solution
                    .report
                    .final_cost,
            );
            costs[2].push(he.fit_v2(&s, None).unwrap().solution.report.final_cost);
            costs[3].push(pl.fit(&s, None).unwrap().solution.report.final_cost);
        }
    }
    for (m, c) in costs.iter().enumerate() {
        for v in c {
            assert!((v - c[0]).abs() <= 1e-10 * c[0], "module {m}: {c:?}");
        }
    }
}

#[test]
fn moveit_eye_to_hand_ver2_without_a_guess() {
    let data = HandEye::from_csv(&bundled("data/real/moveit_eye_to_hand.csv")).unwrap();
    assert_eq!(data.len(), 50);
    let fit = data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
    assert!(fit.solution.report.is_usable(), "{}", fit.solution.report);
    let rms = fit.rms_residual();
    let camera = fit.estimate.c_t_arm.inverse().translation.vector;
    println!(
        "RMS {:.3} mm, camera in base {camera:?}, h_p {:?}",
        rms * 1e3,
        fit.estimate.h_p
    );
    assert!((rms - 4.55e-3).abs() < 0.01e-3, "RMS {rms}");
    let reference = Vector3::new(0.659, -0.249, 0.830);
    assert!((camera - reference).norm() < 3e-3, "camera {camera:?}");
}

fn registration_cost(reg: &Registration, t: &Isometry3<f64>) -> f64 {
    reg.a()
        .iter()
        .zip(reg.b())
        .map(|(a, b)| 0.5 * (t * Point3::from(*b) - Point3::from(*a)).norm_squared())
        .sum()
}

fn plane_cost(pl: &Plane, n: &Vector3<f64>, d: f64) -> f64 {
    pl.points()
        .iter()
        .map(|p| 0.5 * (n.dot(&Vector3::from(*p)) - d).powi(2))
        .sum()
}

fn hand_eye_cost(he: &HandEye, e: &HandEyeEstimate) -> f64 {
    he.residual_norms(e).iter().map(|r| 0.5 * r * r).sum()
}

#[test]
fn kabsch_returns_a_rotation_for_mirrored_data() {
    // a is b mirrored in z: the unconstrained orthogonal fit is a reflection (det −1).
    let mut g = Rng::new(11);
    let b: Vec<[f64; 3]> = (0..40)
        .map(|_| {
            [
                g.uniform(-1.0, 1.0),
                g.uniform(-1.0, 1.0),
                g.uniform(-0.5, 0.5),
            ]
        })
        .collect();
    let a: Vec<[f64; 3]> = b.iter().map(|p| [p[0], p[1], -p[2]]).collect();
    let reg = Registration::new(a, b).unwrap();
    let k = reg.kabsch().unwrap();
    let r: Matrix3<f64> = *k.rotation.to_rotation_matrix().matrix();
    assert!((r.determinant() - 1.0).abs() < 1e-12);
    // It is the constrained minimum: no solve from random starts finds a lower cost.
    let best = registration_cost(&reg, &k);
    let lm = LevenbergMarquardt::default();
    for _ in 0..20 {
        let f = reg.fit(&lm, Some(g.pose())).unwrap();
        assert!(
            f.solution.report.final_cost >= best * (1.0 - 1e-10),
            "{} < {best}",
            f.solution.report.final_cost
        );
    }
    let f = reg.fit(&lm, None).unwrap();
    assert!((f.solution.report.final_cost - best).abs() <= 1e-10 * best);
}

#[test]
fn ver2_needs_no_guess_when_arm_translations_lie_in_one_plane() {
    let s = HandEye::synthetic(
        21,
        Spec::new(60).with_sigma(0.0).with_max_marker_offset(0.3),
    );
    // The same rotations, every translation at z = 0.4: cRarm·arm_t and d are confounded in
    // the linear model's cRarm unknowns; M still carries cRarm.
    let mut g = Rng::new(5);
    let poses: Vec<Isometry3<f64>> = (0..60)
        .map(|_| {
            let axis = g.axis();
            let rot = nalgebra::UnitQuaternion::from_axis_angle(&axis, g.uniform(0.2, 1.2));
            Isometry3::from_parts(
                nalgebra::Translation3::new(g.uniform(0.3, 0.7), g.uniform(-0.3, 0.3), 0.4),
                rot,
            )
        })
        .collect();
    let c_p = poses
        .iter()
        .map(|a| {
            let p = s.truth.c_t_arm * a * Point3::from(s.truth.h_p);
            [p.x, p.y, p.z]
        })
        .collect();
    let he = HandEye::new(poses, c_p).unwrap();
    let f = he.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
    assert!(
        (f.estimate.h_p - s.truth.h_p).norm() < 1e-9,
        "{:?} vs {:?}",
        f.estimate.h_p,
        s.truth.h_p
    );
    assert!(
        f.estimate
            .c_t_arm
            .rotation
            .angle_to(&s.truth.c_t_arm.rotation)
            < 1e-9
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Noisy data: each module reaches the global minimum (the closed form where there is one,
    /// else the best of a multi-start), and its errors against the truth are consistent with
    /// the covariance it reports.
    #[test]
    fn noisy_data_reaches_the_global_minimum(seed in 0u64..1_000_000, tilt in 10.0f64..90.0) {
        let sigma = 1e-3;
        let lm = LevenbergMarquardt::default();
        let (reg, truth) = registration_data(seed, 100, sigma);
        let f = reg.fit(&lm, None).unwrap();
        let c = registration_cost(&reg, &reg.kabsch().unwrap());
        prop_assert!((f.solution.report.final_cost - c).abs() <= 1e-10 * c);
        let se = f.solution.covariance.as_ref().unwrap().std_errors();
        let t_rms = (se[0] * se[0] + se[1] * se[1] + se[2] * se[2]).sqrt();
        let r_rms = (se[3] * se[3] + se[4] * se[4] + se[5] * se[5]).sqrt();
        prop_assert!((f.estimate.translation.vector - truth.translation.vector).norm() < 6.0 * t_rms);
        prop_assert!(f.estimate.rotation.angle_to(&truth.rotation) < 6.0 * r_rms);

        let (he, est) = hand_eye_data(seed, 100, tilt, sigma);
        let f1 = he.fit_v1(est.h_p, &lm, None).unwrap();
        let reg1 = he.registration_v1(est.h_p).unwrap();
        let c1 = registration_cost(&reg1, &reg1.kabsch().unwrap());
        prop_assert!((f1.solution.report.final_cost - c1).abs() <= 1e-10 * c1);

        let f2 = he.fit_v2(&lm, None).unwrap();
        let mut g = Rng::new(seed);
        let mut best = f64::INFINITY;
        for k in 0..5 {
            let mut start = est;
            if k > 0 {
                let d = nalgebra::UnitQuaternion::from_axis_angle(&g.axis(), 0.3);
                start.c_t_arm = Isometry3::from_parts(
                    (start.c_t_arm.translation.vector + g.gauss3(0.1)).into(),
                    start.c_t_arm.rotation * d,
                );
                start.h_p += g.gauss3(0.05);
            }
            best = best.min(he.fit_v2(&lm, Some(start)).unwrap().solution.report.final_cost);
        }
        prop_assert!(f2.solution.report.final_cost <= best * (1.0 + 1e-10), "{} vs {best}", f2.solution.report.final_cost);
        prop_assert!((hand_eye_cost(&he, &f2.estimate) - f2.solution.report.final_cost).abs() <= 1e-12 * best.max(1e-30));
        let se = f2.solution.covariance.as_ref().unwrap().std_errors();
        let hp_rms = (se[6] * se[6] + se[7] * se[7] + se[8] * se[8]).sqrt();
        prop_assert!((f2.estimate.h_p - est.h_p).norm() < 6.0 * hp_rms, "h_p error {} vs {hp_rms}", (f2.estimate.h_p - est.h_p).norm());

        let (pl, n, _) = plane_data(seed, 100, sigma);
        let fp = pl.fit(&lm, None).unwrap();
        let cf = pl.closed_form().unwrap();
        let cc = plane_cost(&pl, &cf.normal, cf.offset);
        prop_assert!((fp.solution.report.final_cost - cc).abs() <= 1e-10 * cc);
        let se = fp.solution.covariance.as_ref().unwrap().std_errors();
        let angle = fp.estimate.normal.dot(&n).abs().min(1.0).acos();
        prop_assert!(angle < 6.0 * (se[0] * se[0] + se[1] * se[1]).sqrt());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Noise-free data: truth recovered to 1e-9 from each module's own start.
    #[test]
    fn noise_free_truth_is_recovered(seed in 0u64..1_000_000, tilt in 10.0f64..90.0) {
        let lm = LevenbergMarquardt::default();
        let (reg, truth) = registration_data(seed, 30, 0.0);
        let f = reg.fit(&lm, None).unwrap();
        prop_assert!((f.estimate.translation.vector - truth.translation.vector).norm() < 1e-9);
        prop_assert!(f.estimate.rotation.angle_to(&truth.rotation) < 1e-9);

        let (he, est) = hand_eye_data(seed, 40, tilt, 0.0);
        let f1 = he.fit_v1(est.h_p, &lm, None).unwrap();
        prop_assert!((f1.estimate.translation.vector - est.c_t_arm.translation.vector).norm() < 1e-9);
        let f2 = he.fit_v2(&lm, None).unwrap();
        prop_assert!((f2.estimate.h_p - est.h_p).norm() < 1e-9, "h_p {:?} vs {:?}", f2.estimate.h_p, est.h_p);
        prop_assert!(f2.estimate.c_t_arm.rotation.angle_to(&est.c_t_arm.rotation) < 1e-9);

        let (pl, n, d) = plane_data(seed, 30, 0.0);
        let fp = pl.fit(&lm, None).unwrap();
        let s = fp.estimate.normal.dot(&n).signum();
        prop_assert!((fp.estimate.normal * s - n).norm() < 1e-9 && (fp.estimate.offset * s - d).abs() < 1e-9);
    }
}

#[test]
fn csv_loaders_read_the_exchange_format() {
    let dir = std::env::temp_dir().join(format!("nlls-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reg = Registration::synthetic(3, Spec::new(10));
    let mut text = String::from("ax,ay,az,bx,by,bz\n");
    for (a, b) in reg.data.a().iter().zip(reg.data.b()) {
        text += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?}\n",
            a[0], a[1], a[2], b[0], b[1], b[2]
        );
    }
    std::fs::write(dir.join("r.csv"), text).unwrap();
    assert_eq!(
        Registration::from_csv(&dir.join("r.csv")).unwrap(),
        reg.data
    );
    let pl = Plane::synthetic(3, Spec::new(10));
    let mut text = String::from("x,y,z\n");
    for p in pl.data.points() {
        text += &format!("{:?},{:?},{:?}\n", p[0], p[1], p[2]);
    }
    std::fs::write(dir.join("p.csv"), text).unwrap();
    assert_eq!(Plane::from_csv(&dir.join("p.csv")).unwrap(), pl.data);
    // A quaternion far from unit norm is refused, with its line.
    std::fs::write(
        dir.join("h.csv"),
        "tx,ty,tz,qw,qx,qy,qz,cx,cy,cz\n0,0,0,1,0,0,0,1,2,3\n0,0,0,0,0,0,0,1,2,3\n",
    )
    .unwrap();
    let e = HandEye::from_csv(&dir.join("h.csv")).unwrap_err();
    assert_eq!(e.line, Some(3), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Σ JᵢᵀJᵢ, Σ Jᵢᵀrᵢ and ½Σ‖rᵢ‖² block by block from the analytic Jacobian.
/// `JᵀJ`, `Jᵀr`, the cost and the squared block norms, block by block.
fn blockwise<P: Problem>(p: &P, x: &[f64]) -> (Vec<f64>, Vec<f64>, f64, Vec<f64>) {
    use nlls::Manifold;
    let n = p.manifold().tangent_size();
    let b = p.block_size();
    let (mut h, mut g, mut cost) = (vec![0.0; n * n], vec![0.0; n], 0.0);
    let mut norms = vec![0.0; p.num_blocks()];
    let (mut r, mut j) = (vec![0.0; b], vec![0.0; b * n]);
    for (i, norm) in norms.iter_mut().enumerate() {
        p.jacobian(x, i, &mut r, &mut j).unwrap();
        *norm = r.iter().map(|v| v * v).sum();
        for k in 0..b {
            cost += 0.5 * r[k] * r[k];
            for a in 0..n {
                g[a] += j[k * n + a] * r[k];
                for c in 0..n {
                    h[a * n + c] += j[k * n + a] * j[k * n + c];
                }
            }
        }
    }
    (h, g, cost, norms)
}

fn assert_fused_matches<P: Problem>(p: &P, x: &[f64], what: &str) {
    let (h0, g0, c0, n0) = blockwise(p, x);
    let (mut h, mut g) = (vec![0.0; h0.len()], vec![0.0; g0.len()]);
    let mut norms = vec![f64::NAN; n0.len()];
    let c = p
        .normal_equations(x, 0..n0.len(), &mut h, &mut g, &mut norms)
        .expect("a fused path")
        .unwrap();
    let scale = h0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (a, b) in h.iter().zip(&h0) {
        assert!((a - b).abs() <= 1e-12 * scale, "{what} JᵀJ: {a} vs {b}");
    }
    let gs = g0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (a, b) in g.iter().zip(&g0) {
        assert!((a - b).abs() <= 1e-10 * gs, "{what} Jᵀr: {a} vs {b}");
    }
    assert!((c - c0).abs() <= 1e-12 * c0, "{what} cost: {c} vs {c0}");
    for (i, (a, b)) in norms.iter().zip(&n0).enumerate() {
        assert!(
            (a - b).abs() <= 1e-12 * b.max(1e-300),
            "{what} block {i} ‖r‖²: {a} vs {b}"
        );
    }
}

#[test]
fn fused_normal_equations_equal_the_block_by_block_sums() {
    let mut g = Rng::new(31);
    let (reg, _) = registration_data(7, 50, 1e-3);
    let (he, _) = hand_eye_data(8, 50, 60.0, 1e-3);
    let (pl, _, _) = plane_data(9, 50, 1e-3);
    for _ in 0..5 {
        assert_fused_matches(
            &reg.problem(Se3Update::Lecture),
            &pose_to_params(&g.pose()),
            "registration",
        );
        let e = HandEyeEstimate {
            c_t_arm: g.pose(),
            h_p: g.gauss3(0.2),
        };
        assert_fused_matches(
            &he.problem_v2(Se3Update::Lecture),
            &estimate_to_params(&e),
            "hand-eye v2",
        );
        let n = g.gauss3(1.0).normalize();
        assert_fused_matches(
            &pl.problem(),
            &[n.x, n.y, n.z, g.uniform(-1.0, 1.0)],
            "plane",
        );
    }
}

#[test]
fn the_lectures_linear_start_reaches_the_closed_form_minimum() {
    for seed in 0..5 {
        let (he, est) = hand_eye_data(seed, 200, 60.0, 1e-3);
        let reg = he.registration_v1(est.h_p).unwrap();
        let linear = reg.linear().unwrap();
        let lm = LevenbergMarquardt::default();
        let from_linear = reg
            .fit(&lm, Some(linear))
            .unwrap()
            .solution
            .report
            .final_cost;
        let closed = registration_cost(&reg, &reg.kabsch().unwrap());
        assert!(
            (from_linear - closed).abs() <= 1e-10 * closed,
            "{from_linear} vs {closed}"
        );
    }
}

/// `Options::threads` splits the passes into ranges of blocks: the same solve to rounding, with
/// the row residuals of every row, on the fused and on the block-by-block path.
#[test]
fn threaded_passes_give_the_single_thread_solution() {
    let (he, _) = hand_eye_data(41, 30_000, 60.0, 1e-3);
    let (reg, _) = registration_data(42, 30_000, 1e-3);
    let (pl, _, _) = plane_data(43, 30_000, 1e-3);
    let solve = |threads: usize| {
        let lm = Method::LevenbergMarquardt.with_options(Options {
            threads,
            ..Options::default()
        });
        // The block-by-block passes too: dual numbers, and a robust loss.
        let dual = Method::LevenbergMarquardt.with_options(Options {
            threads,
            jacobian: JacobianSource::AutoDiff,
            loss: nlls::Loss::Huber(0.002),
            ..Options::default()
        });
        [
            he.fit_v2(&lm, None).unwrap().solution,
            reg.fit(&lm, None).unwrap().solution,
            pl.fit(&lm, None).unwrap().solution,
            he.fit_v2(&dual, None).unwrap().solution,
        ]
    };
    let one = solve(1);
    for threads in [2, 3] {
        let many = solve(threads);
        for (a, b) in one.iter().zip(&many) {
            assert!(
                (a.report.final_cost - b.report.final_cost).abs() <= 1e-12 * a.report.final_cost,
                "{threads} threads: cost {} vs {}",
                a.report.final_cost,
                b.report.final_cost
            );
            for (p, q) in a.params.iter().zip(&b.params) {
                assert!(
                    (p - q).abs() <= 1e-9 * (1.0 + p.abs()),
                    "{threads} threads: {p} vs {q}"
                );
            }
            assert_eq!(a.block_norms.len(), b.block_norms.len());
            for (p, q) in a.block_norms.iter().zip(&b.block_norms) {
                assert!(
                    (p - q).abs() <= 1e-9 * (1e-6 + p.abs()),
                    "{threads} threads: row residual {p} vs {q}"
                );
            }
        }
    }
    assert!(
        Options {
            threads: 0,
            ..Options::default()
        }
        .validate()
        .is_err()
    );
}

/// A library fit by plain least squares says when a few rows set its estimate, and a fit with
/// a robust loss does not (it is not pulled by them).
#[test]
fn dominating_outliers_are_warned_about_in_plain_fits_only() {
    let (reg, truth) = registration_data(11, 500, 1e-3);
    let (mut a, b) = (reg.a().to_vec(), reg.b().to_vec());
    a[7][1] += 50.0;
    let reg = Registration::new(a, b).unwrap();
    let plain = reg.fit(&LevenbergMarquardt::default(), None).unwrap();
    assert!(
        plain
            .warnings
            .iter()
            .any(|w| w.starts_with("1 outlier row holds") && w.contains("--loss huber:")),
        "{:?}",
        plain.warnings
    );
    assert_eq!(plain.solution.outlier_rows()[0], 7);
    assert!(plain.solution.outlier_share() > 0.99);
    let huber = LevenbergMarquardt::new(Options {
        loss: nlls::Loss::Huber(5e-3),
        ..Options::default()
    });
    let robust = reg.fit(&huber, None).unwrap();
    assert!(robust.warnings.is_empty(), "{:?}", robust.warnings);
    let error = (robust.estimate.translation.vector - truth.translation.vector).norm();
    assert!(error < 1e-3, "robust translation error {error}");
    // Gaussian noise alone: no warning.
    let (clean, _) = registration_data(11, 500, 1e-3);
    let fit = clean.fit(&LevenbergMarquardt::default(), None).unwrap();
    assert!(fit.solution.outlier_share() < 0.25 && fit.warnings.is_empty());
}

#[test]
fn a_loss_that_zeroes_every_weight_is_blamed_not_the_data() {
    let (plane, normal, offset) = plane_data(5, 200, 1e-3);
    // Tukey at 1 mm from a start 1 m off: every row is beyond the scale, every weight zero.
    let start = nlls::problems::plane::PlaneEstimate {
        normal,
        offset: offset + 1.0,
    };
    let options = Options {
        loss: nlls::Loss::Tukey(1e-3),
        ..Options::default()
    };
    let e = plane
        .fit(&LevenbergMarquardt::new(options), Some(start))
        .unwrap_err();
    let err = e.to_string();
    assert!(
        err.starts_with("the loss tukey:0.001 gives zero weight to 200 of 200 rows"),
        "{err}"
    );
    assert!(err.contains("not at fault"), "{err}");
    // The solve is kept: it ended where it started, every row's weight zero.
    let nlls::problems::FitError::LossZeroedRows { solution, .. } = e else {
        panic!("not LossZeroedRows: {e:?}");
    };
    assert_eq!(solution.block_norms.len(), 200);
    assert!((solution.params[3] - (offset + 1.0)).abs() < 1e-9);
}
