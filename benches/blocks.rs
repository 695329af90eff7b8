//! The parameter-block core on the multi-view model (4 intrinsics + one pose per view, 100
//! points a view, each 2-residual block touching 10 unknowns): whole solves of 10 iterations,
//! analytic and dual-number costs, from 10 to 1000 views, and the same model on the one-block
//! `Problem` trait at 20 views for comparison (and, at 20 views, the block problem without
//! its closing dense analysis, which the one-block trait always runs).
//!
//! `cargo bench --bench blocks`. Per residual block and iteration: divide a line's time by
//! (views × 100 × 10). The problem is built outside the timed closure.

use criterion::measurement::WallTime;
use criterion::{BatchSize, BenchmarkGroup, Criterion, criterion_group, criterion_main};
use nlls::problems::pinhole::Views;
use nlls::{BlockProblem, LevenbergMarquardt, Options, Solver};
use std::hint::black_box;

const POINTS: usize = 100;
const ITERATIONS: usize = 10;

fn options(threads: usize) -> Options {
    Options {
        max_iterations: ITERATIONS,
        // Every solve runs all its iterations.
        function_tolerance: 0.0,
        gradient_tolerance: 0.0,
        parameter_tolerance: 0.0,
        threads,
        ..Options::default()
    }
}

/// Times whole solves on `threads` threads of the problems `make` builds (outside the timing).
fn solves(
    g: &mut BenchmarkGroup<'_, WallTime>,
    name: String,
    threads: usize,
    make: impl Fn() -> BlockProblem,
) {
    g.bench_function(name, |b| {
        b.iter_batched(
            &make,
            |mut p| {
                black_box(
                    LevenbergMarquardt::new(options(threads))
                        .solve_blocks(&mut p)
                        .unwrap(),
                )
            },
            BatchSize::LargeInput,
        )
    });
}

fn multiview(c: &mut Criterion) {
    let mut g = c.benchmark_group("multiview");
    g.sample_size(10);
    for views in [10, 20, 100, 1000] {
        let data = Views::synthetic(views, POINTS, 0.2, 1);
        let start = data.perturbed_start(2);
        let problem = |analytic| data.block_problem(&start, analytic).unwrap().0;
        for (name, analytic) in [("analytic", true), ("autodiff", false)] {
            solves(&mut g, format!("blocks/{name}/{views}"), 1, || {
                problem(analytic)
            });
        }
        if views == 1000 {
            let name = format!("blocks/autodiff-2-threads/{views}");
            solves(&mut g, name, 2, || problem(false));
        }
        if views == 20 {
            // Without the closing dense analysis (rank, conditioning and covariance from an
            // eigendecomposition of the whole JᵀJ), as a caller that asks
            // BlockProblem::covariance for the blocks it needs solves.
            for (name, analytic) in [("analytic", true), ("autodiff", false)] {
                let name = format!("blocks/{name}-without-analysis/{views}");
                solves(&mut g, name, 1, || {
                    let mut p = problem(analytic);
                    p.set_dense_analysis(false);
                    p
                });
            }
            let (dense, x0) = data.dense_problem(&start);
            g.bench_function(format!("dense-trait/autodiff/{views}"), |b| {
                b.iter(|| {
                    black_box(
                        LevenbergMarquardt::new(options(1))
                            .solve(&dense, &x0)
                            .unwrap(),
                    )
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, multiview);
criterion_main!(benches);
