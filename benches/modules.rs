//! Per calibration module: Jacobian analytic vs dual numbers vs central differences (one
//! linearization pass), and the whole solve GN vs LM, QR vs Cholesky, for n = 10² … 10⁵.
//!
//! `cargo bench --bench modules` (add `-- jacobian/hand_eye_v2` to pick a group). Criterion
//! prints each time; the autodiff / analytic ratio per module is the ratio of the two
//! `jacobian/<module>/…` lines of the same n.

use criterion::{Criterion, criterion_group, criterion_main};
use nlls::problems::geometry::{Se3Update, pose_to_params};
use nlls::problems::hand_eye::estimate_to_params;
use nlls::problems::synth::{self, Spec};
use nlls::solvers::Linearizer;
use nlls::{JacobianSource, LinearSolver, Method, Options, Problem};
use std::hint::black_box;

const SIZES: [usize; 4] = [100, 1_000, 10_000, 100_000];
const SOURCES: [JacobianSource; 3] = [
    JacobianSource::Analytic,
    JacobianSource::AutoDiff,
    JacobianSource::Numeric,
];

/// One pass of residual + Jacobian over every block.
fn pass<P: Problem>(p: &P, source: JacobianSource, x: &[f64]) -> f64 {
    let mut lin = Linearizer::new(p, source).unwrap();
    let (mut r, mut j) = (vec![0.0; p.block_size()], vec![0.0; p.block_size() * 9]);
    lin.prepare(x);
    let mut s = 0.0;
    for i in 0..p.num_blocks() {
        lin.linearize(x, i, &mut r, &mut j).unwrap();
        s += r[0] + j[0];
    }
    s
}

fn jacobians(c: &mut Criterion) {
    for &n in &SIZES {
        let reg = synth::registration(1, Spec::new(n));
        let he = synth::hand_eye(1, Spec::new(n));
        let pl = synth::plane(1, Spec::new(n));
        let x_reg = pose_to_params(&reg.truth);
        let x_v2 = estimate_to_params(&he.truth);
        let x_pl = [
            pl.truth.normal.x,
            pl.truth.normal.y,
            pl.truth.normal.z,
            pl.truth.offset,
        ];
        let v1 = he.data.registration_v1(he.truth.h_p).unwrap();
        for source in SOURCES {
            c.bench_function(
                &format!("jacobian/registration/{}/{n}", source.name()),
                |b| {
                    b.iter(|| {
                        pass(
                            &reg.data.problem(Se3Update::Lecture),
                            source,
                            black_box(&x_reg),
                        )
                    })
                },
            );
            c.bench_function(
                &format!("jacobian/hand_eye_v1/{}/{n}", source.name()),
                |b| {
                    b.iter(|| {
                        pass(
                            &v1.problem(Se3Update::Lecture),
                            source,
                            black_box(&pose_to_params(&he.truth.c_t_arm)),
                        )
                    })
                },
            );
            c.bench_function(
                &format!("jacobian/hand_eye_v2/{}/{n}", source.name()),
                |b| {
                    b.iter(|| {
                        pass(
                            &he.data.problem_v2(Se3Update::Lecture),
                            source,
                            black_box(&x_v2),
                        )
                    })
                },
            );
            c.bench_function(&format!("jacobian/plane/{}/{n}", source.name()), |b| {
                b.iter(|| pass(&pl.data.problem(), source, black_box(&x_pl)))
            });
        }
    }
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
        let he = synth::hand_eye(1, Spec::new(n));
        let reg = synth::registration(1, Spec::new(n));
        let pl = synth::plane(1, Spec::new(n));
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
        let sphere = synth::sphere(1, Spec::new(n));
        let pivot = synth::pivot(1, Spec::new(n).with_max_tilt_deg(30.0));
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
