//! The calibration modules: Jacobians (analytic = autodiff = numeric), truth recovered from
//! each module's own start, solvers agree, the real MoveIt eye-to-hand data.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use nlls::problems::geometry::{Se3Update, pose_to_params};
use nlls::problems::hand_eye::{HandEye, HandEyeEstimate, estimate_to_params};
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::solvers::check_jacobians;
use nlls::{JacobianSource, LevenbergMarquardt, Method, Options, Problem};
use proptest::prelude::*;
use std::path::PathBuf;

fn bundled(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A small deterministic generator (SplitMix64) for test data.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
    fn gauss(&mut self) -> f64 {
        (-2.0 * self.next().max(1e-300).ln()).sqrt() * (std::f64::consts::TAU * self.next()).cos()
    }
    fn rotation(&mut self) -> UnitQuaternion<f64> {
        let q = nalgebra::Quaternion::new(self.gauss(), self.gauss(), self.gauss(), self.gauss());
        UnitQuaternion::from_quaternion(q)
    }
    fn pose(&mut self) -> Isometry3<f64> {
        let t = Translation3::new(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        );
        Isometry3::from_parts(t, self.rotation())
    }
}

fn hand_eye_data(seed: u64, n: usize, tilt_deg: f64, sigma: f64) -> (HandEye, HandEyeEstimate) {
    let mut g = Rng(seed);
    let c_t_arm = g.pose();
    let h_p = Vector3::new(
        g.uniform(-0.3, 0.3),
        g.uniform(-0.3, 0.3),
        g.uniform(-0.3, 0.3),
    );
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let mut poses = Vec::new();
    let mut c_p = Vec::new();
    for _ in 0..n {
        let axis = nalgebra::Unit::new_normalize(Vector3::new(g.gauss(), g.gauss(), g.gauss()));
        let tilt = UnitQuaternion::from_axis_angle(&axis, g.uniform(0.0, tilt_deg).to_radians());
        let a = Isometry3::from_parts(
            Translation3::new(
                g.uniform(0.3, 0.7),
                g.uniform(-0.3, 0.3),
                g.uniform(0.2, 0.6),
            ),
            down * tilt,
        );
        let p = c_t_arm * a * Point3::from(h_p);
        c_p.push([
            p.x + sigma * g.gauss(),
            p.y + sigma * g.gauss(),
            p.z + sigma * g.gauss(),
        ]);
        poses.push(a);
    }
    (
        HandEye::new(poses, c_p).unwrap(),
        HandEyeEstimate { c_t_arm, h_p },
    )
}

fn registration_data(seed: u64, n: usize, sigma: f64) -> (Registration, Isometry3<f64>) {
    let mut g = Rng(seed);
    let truth = g.pose();
    let b: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            [
                g.uniform(-0.5, 0.5),
                g.uniform(-0.5, 0.5),
                g.uniform(-0.5, 0.5),
            ]
        })
        .collect();
    let a = b
        .iter()
        .map(|p| {
            let q = truth * Point3::from(*p);
            [
                q.x + sigma * g.gauss(),
                q.y + sigma * g.gauss(),
                q.z + sigma * g.gauss(),
            ]
        })
        .collect();
    (Registration::new(a, b).unwrap(), truth)
}

fn plane_data(seed: u64, n: usize, sigma: f64) -> (Plane, Vector3<f64>, f64) {
    let mut g = Rng(seed);
    let frame = g.pose();
    let pts = (0..n)
        .map(|_| {
            let p = frame
                * Point3::new(
                    g.uniform(-0.5, 0.5),
                    g.uniform(-0.5, 0.5),
                    sigma * g.gauss(),
                );
            [p.x, p.y, p.z]
        })
        .collect();
    let normal = frame.rotation * Vector3::z();
    (
        Plane::new(pts).unwrap(),
        normal,
        normal.dot(&frame.translation.vector),
    )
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
    let mut g = Rng(9);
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
