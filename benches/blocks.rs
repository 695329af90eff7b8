//! The parameter-block core on the multi-view model (4 intrinsics + one pose per view, 100
//! points a view, each 2-residual block touching 10 unknowns): whole solves of 10 iterations,
//! analytic and dual-number costs, from 10 to 1000 views, and the same model on the one-block
//! `Problem` trait at 20 views for comparison (and, at 20 views, the block problem without
//! its closing dense analysis, which the one-block trait always runs).
//!
//! `cargo bench --bench blocks`. Per residual block and iteration: divide a line's time by
//! (views × 100 × 10). The problem is built outside the timed closure.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nlls::problems::pinhole::Views;
use nlls::{LevenbergMarquardt, Options, Solver};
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

fn multiview(c: &mut Criterion) {
    let mut g = c.benchmark_group("multiview");
    g.sample_size(10);
    for views in [10, 20, 100, 1000] {
        let data = Views::synthetic(views, POINTS, 0.2, 1);
        let start = data.perturbed_start(2);
        for (name, analytic) in [("analytic", true), ("autodiff", false)] {
            g.bench_function(format!("blocks/{name}/{views}"), |b| {
                b.iter_batched(
                    || data.block_problem(&start, analytic).unwrap().0,
                    |mut p| {
                        black_box(
                            LevenbergMarquardt::new(options(1))
                                .solve_blocks(&mut p)
                                .unwrap(),
                        )
                    },
                    BatchSize::LargeInput,
                )
            });
        }
        if views == 1000 {
            g.bench_function(format!("blocks/autodiff-2-threads/{views}"), |b| {
                b.iter_batched(
                    || data.block_problem(&start, false).unwrap().0,
                    |mut p| {
                        black_box(
                            LevenbergMarquardt::new(options(2))
                                .solve_blocks(&mut p)
                                .unwrap(),
                        )
                    },
                    BatchSize::LargeInput,
                )
            });
        }
        if views == 20 {
            // Without the closing dense analysis (rank, conditioning and covariance from an
            // eigendecomposition of the whole JᵀJ), as a caller that asks
            // BlockProblem::covariance for the blocks it needs solves.
            g.bench_function(format!("blocks/autodiff-without-analysis/{views}"), |b| {
                b.iter_batched(
                    || {
                        let mut p = data.block_problem(&start, false).unwrap().0;
                        p.set_dense_analysis(false);
                        p
                    },
                    |mut p| {
                        black_box(
                            LevenbergMarquardt::new(options(1))
                                .solve_blocks(&mut p)
                                .unwrap(),
                        )
                    },
                    BatchSize::LargeInput,
                )
            });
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
