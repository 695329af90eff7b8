//! Per calibration module: Jacobian analytic vs dual numbers vs central differences (one
//! linearization pass, evaluation only), the whole solve GN vs LM, QR vs Cholesky, for
//! n = 10² … 10⁵, and the sphere and pivot fits against their closed forms.
//!
//! `cargo bench --bench modules` (add `-- jacobian/hand_eye_v2` to pick a group). Criterion
//! prints each time; the autodiff / analytic ratio per module is the ratio of the two
//! `jacobian/<module>/…` lines of the same n.

use criterion::{Criterion, criterion_group, criterion_main};
use nlls::problems::geometry::{Se3Update, pose_to_params};
use nlls::problems::hand_eye::HandEye;
use nlls::problems::hand_eye::estimate_to_params;
use nlls::problems::hand_eye_poses::{HandEyePoses, Method as PosesMethod, PosesSettings, Setup};
use nlls::problems::pivot::Pivot;
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::problems::sphere::Sphere;
use nlls::problems::synth::Spec;
use nlls::solvers::Linearizer;
use nlls::{JacobianSource, LevenbergMarquardt, LinearSolver, Manifold, Method, Options, Problem};
use std::hint::black_box;

const SIZES: [usize; 4] = [100, 1_000, 10_000, 100_000];
const SOURCES: [JacobianSource; 3] = [
    JacobianSource::Analytic,
    JacobianSource::AutoDiff,
    JacobianSource::Numeric,
];

/// Evaluation alone: one pass of residual + Jacobian over every block of `p` at `x`, per
/// available source, the `Linearizer` built outside the timed closure (as
/// `nlls bench jacobians` times it): `jacobian/<module>/<source>/<n>`.
fn bench_sources<P: Problem>(c: &mut Criterion, module: &str, p: &P, x: &[f64]) {
    let (bs, n) = (p.block_size(), p.manifold().tangent_size());
    for source in SOURCES {
        let Ok(mut lin) = Linearizer::new(p, source) else {
            continue; // no analytic Jacobian
        };
        let (mut r, mut j) = (vec![0.0; bs], vec![0.0; bs * n]);
        let blocks = p.num_blocks();
        c.bench_function(
            &format!("jacobian/{module}/{}/{blocks}", source.name()),
            |b| {
                b.iter(|| {
                    lin.prepare(black_box(x));
                    let mut s = 0.0;
                    for i in 0..blocks {
                        lin.linearize(x, i, &mut r, &mut j).unwrap();
                        s += r[0] + j[0];
                    }
                    black_box(s)
                })
            },
        );
    }
}

fn jacobians(c: &mut Criterion) {
    for &n in &SIZES {
        let reg = Registration::synthetic(1, Spec::new(n));
        let he = HandEye::synthetic(1, Spec::new(n));
        let pl = Plane::synthetic(1, Spec::new(n));
        let sp = Sphere::synthetic(1, Spec::new(n));
        let pv = Pivot::synthetic(1, Spec::new(n).with_max_tilt_deg(30.0));
        let v1 = he.data.registration_v1(he.truth.h_p).unwrap();
        let pl_x = [
            pl.truth.normal.x,
            pl.truth.normal.y,
            pl.truth.normal.z,
            pl.truth.offset,
        ];
        let (c_s, h, a) = (sp.truth.center, pv.truth.h_p, pv.truth.arm_p);
        bench_sources(
            c,
            "registration",
            &reg.data.problem(Se3Update::Lecture),
            &pose_to_params(&reg.truth),
        );
        bench_sources(
            c,
            "hand_eye_v1",
            &v1.problem(Se3Update::Lecture),
            &pose_to_params(&he.truth.c_t_arm),
        );
        bench_sources(
            c,
            "hand_eye_v2",
            &he.data.problem_v2(Se3Update::Lecture),
            &estimate_to_params(&he.truth),
        );
        bench_sources(c, "plane", &pl.data.problem(), &pl_x);
        bench_sources(
            c,
            "sphere",
            &sp.data.problem(),
            &[c_s.x, c_s.y, c_s.z, sp.truth.radius],
        );
        bench_sources(
            c,
            "pivot",
            &pv.data.problem(),
            &[h.x, h.y, h.z, a.x, a.y, a.z],
        );
    }
    // hand-eye from target poses on the bundled MoveIt poses, at Park–Martin's start with its
    // noise estimate as the whitening (as `nlls bench jacobians hand-eye-poses` runs it):
    // `jacobian/hand_eye_poses/<source>/<poses>`.
    let real = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/real/moveit_eye_to_hand_poses.csv"
    );
    let poses = HandEyePoses::from_csv(std::path::Path::new(real), Setup::EyeToHand).unwrap();
    let settings = PosesSettings {
        method: PosesMethod::Park,
        ..PosesSettings::default()
    };
    let fit = poses
        .fit(&LevenbergMarquardt::default(), &settings)
        .unwrap();
    bench_sources(
        c,
        "hand_eye_poses",
        &poses.problem(fit.noise.0, fit.noise.1),
        &poses.to_params(&fit.estimate),
    );
}

fn solves(c: &mut Criterion) {
    let configs = [
        (
            "lm-cholesky",
            Method::LevenbergMarquardt,
            LinearSolver::DenseNormalCholesky,
        ),
        ("lm-qr", Method::LevenbergMarquardt, LinearSolver::DenseQr),
        (
            "gn-cholesky",
            Method::GaussNewton,
            LinearSolver::DenseNormalCholesky,
        ),
        ("gn-qr", Method::GaussNewton, LinearSolver::DenseQr),
    ];
    for &n in &SIZES {
        let he = HandEye::synthetic(1, Spec::new(n));
        let reg = Registration::synthetic(1, Spec::new(n));
        let pl = Plane::synthetic(1, Spec::new(n));
        for (name, method, linear) in configs {
            let s = method.with_options(Options {
                linear_solver: linear,
                ..Options::default()
            });
            c.bench_function(&format!("solve/hand_eye_v2/{name}/{n}"), |b| {
                b.iter(|| he.data.fit_v2(&s, None).unwrap())
            });
            c.bench_function(&format!("solve/registration/{name}/{n}"), |b| {
                b.iter(|| reg.data.fit(&s, None).unwrap())
            });
            c.bench_function(&format!("solve/plane/{name}/{n}"), |b| {
                b.iter(|| pl.data.fit(&s, None).unwrap())
            });
        }
        let ad = Method::LevenbergMarquardt.with_options(Options {
            jacobian: JacobianSource::AutoDiff,
            ..Options::default()
        });
        c.bench_function(&format!("solve/hand_eye_v2/lm-autodiff/{n}"), |b| {
            b.iter(|| he.data.fit_v2(&ad, None).unwrap())
        });
    }
}

/// The nonlinear fit against its closed form alone (the start it refines), for the two
/// modules whose closed form is a single pass: `fit/<module>/closed-form/<n>` against
/// `fit/<module>/lm/<n>`.
fn closed_forms(c: &mut Criterion) {
    let lm = Method::LevenbergMarquardt.with_options(Options::default());
    for n in [1_000, 100_000] {
        let sphere = Sphere::synthetic(1, Spec::new(n));
        let pivot = Pivot::synthetic(1, Spec::new(n).with_max_tilt_deg(30.0));
        c.bench_function(&format!("fit/sphere/closed-form/{n}"), |b| {
            b.iter(|| sphere.data.closed_form().unwrap())
        });
        c.bench_function(&format!("fit/sphere/lm/{n}"), |b| {
            b.iter(|| sphere.data.fit(&lm, None).unwrap())
        });
        c.bench_function(&format!("fit/pivot/closed-form/{n}"), |b| {
            b.iter(|| pivot.data.closed_form().unwrap())
        });
        c.bench_function(&format!("fit/pivot/lm/{n}"), |b| {
            b.iter(|| pivot.data.fit(&lm, None).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).warm_up_time(std::time::Duration::from_millis(300)).measurement_time(std::time::Duration::from_secs(1));
    targets = jacobians, solves, closed_forms
}
criterion_main!(benches);
