//! Camera calibration on seeded sets (`CameraData::synthetic_with_truth`, 9 × 6 board,
//! 0.2 px): Zhang's closed-form start alone, and whole calibrations (start, Levenberg-Marquardt
//! with `nlls fit camera`'s options, the intrinsics' covariance) with the closed-form and the
//! dual-number Jacobian, and with Ceres' initial damping, at 20 and 200 views. The data are
//! made outside the timed closure.
//!
//! `cargo bench --bench camera`; it also prints the iterations at either initial damping. For
//! the comparison with OpenCV's `calibrateCamera` on the same files,
//! `scripts/compare_camera.py`.

use criterion::{Criterion, criterion_group, criterion_main};
use nlls::problems::camera::{CalibrationSettings, CameraData};
use nlls::{JacobianSource, LevenbergMarquardt, Options};
use std::hint::black_box;

fn camera(c: &mut Criterion) {
    let mut g = c.benchmark_group("camera");
    g.sample_size(20);
    // As `nlls fit camera`; `ceres` differs in the initial damping alone (Ceres' 1e-4).
    let options = Options {
        max_iterations: 50,
        function_tolerance: 1e-6,
        gradient_tolerance: 1e-10,
        parameter_tolerance: 1e-8,
        initial_damping: 1e-8,
        ..Options::default()
    };
    let lm = LevenbergMarquardt::new(options.clone());
    let ceres = LevenbergMarquardt::new(Options {
        initial_damping: 1e-4,
        ..options
    });
    for views in [20, 200] {
        let (data, truth) = CameraData::synthetic_with_truth(views, [9, 6], 0.2, 1);
        let settings = CalibrationSettings::default().with_image_size(truth.image_size);
        g.bench_function(format!("closed-form/{views}"), |b| {
            b.iter(|| black_box(data.closed_form(&settings).unwrap()))
        });
        let iterations = |s: &LevenbergMarquardt| {
            let fit = data.calibrate(s, &settings).unwrap();
            (fit.solution.report.num_iterations(), fit.rms_px)
        };
        eprintln!(
            "camera {views} views: (iterations, RMS px) with initial damping 1e-8 {:?}, 1e-4 {:?}",
            iterations(&lm),
            iterations(&ceres)
        );
        g.bench_function(format!("calibrate/analytic/{views}"), |b| {
            b.iter(|| black_box(data.calibrate(&lm, &settings).unwrap()))
        });
        g.bench_function(format!("calibrate/analytic-damping-1e-4/{views}"), |b| {
            b.iter(|| black_box(data.calibrate(&ceres, &settings).unwrap()))
        });
        let dual = CalibrationSettings {
            jacobian: JacobianSource::AutoDiff,
            ..settings.clone()
        };
        g.bench_function(format!("calibrate/autodiff/{views}"), |b| {
            b.iter(|| black_box(data.calibrate(&lm, &dual).unwrap()))
        });
    }
    g.finish();
}

/// Evaluation alone: every corner's residual and Jacobian once at Zhang's start, through the
/// block problem's evaluator built outside the timed closure (as `nlls bench jacobians
/// camera` times it): `jacobian/camera/<source>/<corners>`.
fn evaluation(c: &mut Criterion) {
    let (data, truth) = CameraData::synthetic_with_truth(20, [9, 6], 0.2, 1);
    for (name, jacobian) in [
        ("analytic", JacobianSource::Analytic),
        ("autodiff", JacobianSource::AutoDiff),
        ("numeric", JacobianSource::Numeric),
    ] {
        let settings = CalibrationSettings {
            jacobian,
            ..CalibrationSettings::default().with_image_size(truth.image_size)
        };
        let blocks = data.block_problem(&settings).unwrap();
        let eval = blocks.problem.evaluator();
        let n = eval.num_residual_blocks();
        let (mut r, mut j) = ([0.0; 2], [0.0; 2 * 15]);
        c.bench_function(&format!("jacobian/camera/{name}/{n}"), |b| {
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

criterion_group!(benches, camera, evaluation);
criterion_main!(benches);
