//! Bundle adjustment on seeded BAL scenes (`BalProblem::synthetic`, 4 observations per
//! point): whole solves of 5 Levenberg-Marquardt iterations with the closed-form and the
//! dual-number Snavely Jacobian, the dense and the sparse Schur complement, at two sizes.
//!
//! `cargo bench --bench bundle_adjustment`. Per observation and iteration: divide a line's
//! time by (observations × 5); the problem is built outside the timed closure. For the
//! comparison with Ceres on the standard BAL files, `scripts/compare_bal.py`.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nlls::problems::bundle_adjustment::{BalJacobian, BalProblem, BundleSettings};
use nlls::{LevenbergMarquardt, LinearSolver, Options, Solver};
use std::hint::black_box;

const ITERATIONS: usize = 5;

fn solver(linear_solver: LinearSolver) -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        max_iterations: ITERATIONS,
        // Every solve runs all its iterations.
        function_tolerance: 0.0,
        gradient_tolerance: 0.0,
        parameter_tolerance: 0.0,
        linear_solver,
        ..Options::default()
    })
}

fn bundle(c: &mut Criterion) {
    let mut g = c.benchmark_group("bundle_adjustment");
    g.sample_size(10);
    for (cameras, points) in [(49, 7776), (200, 30000)] {
        let (_, start) = BalProblem::synthetic(cameras, points, 4, 0.5, 1);
        let cases = [
            (
                "analytic/sparse-schur",
                BalJacobian::Analytic,
                LinearSolver::SparseSchur,
            ),
            (
                "autodiff/sparse-schur",
                BalJacobian::AutoDiff,
                LinearSolver::SparseSchur,
            ),
            (
                "analytic/dense-schur",
                BalJacobian::Analytic,
                LinearSolver::DenseSchur,
            ),
        ];
        for (name, jacobian, linear) in cases {
            let settings = BundleSettings {
                jacobian,
                ..BundleSettings::default()
            };
            let s = solver(linear);
            g.bench_function(format!("{name}/{cameras}"), |b| {
                b.iter_batched(
                    || start.block_problem(&settings).unwrap().problem,
                    |mut p| black_box(s.solve_blocks(&mut p).unwrap()),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    g.finish();
}

/// Evaluation alone: every observation's residual and Jacobian once, through the block
/// problem's evaluator built outside the timed closure (as `nlls bench jacobians bal` times
/// it): `jacobian/bal/<source>/<observations>`.
fn evaluation(c: &mut Criterion) {
    let (_, start) = BalProblem::synthetic(49, 7776, 4, 0.5, 1);
    for (name, jacobian) in [
        ("analytic", BalJacobian::Analytic),
        ("autodiff", BalJacobian::AutoDiff),
        ("numeric", BalJacobian::Numeric),
    ] {
        let blocks = start
            .block_problem(&BundleSettings {
                jacobian,
                ..BundleSettings::default()
            })
            .unwrap();
        let eval = blocks.problem.evaluator();
        let n = eval.num_residual_blocks();
        let (mut r, mut j) = ([0.0; 2], [0.0; 2 * 12]);
        c.bench_function(&format!("jacobian/bal/{name}/{n}"), |b| {
            b.iter(|| {
                let mut s = 0.0;
                for i in 0..n {
                    s += eval.linearize(i, &mut r, &mut j).unwrap();
                }
                black_box(s)
            })
        });
    }
}

criterion_group!(benches, bundle, evaluation);
criterion_main!(benches);
