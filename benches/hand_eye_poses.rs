//! Hand-eye calibration from target poses on seeded sets (`HandEyePoses::synthetic`, the
//! generator's default noise): the closed forms alone and the whole weighted fit (start,
//! reweighting solves, covariance) as `nlls fit hand-eye-poses` runs it, at 30 poses (the
//! issue's comparison with OpenCV) and 10⁵ poses, both setups. The data are made outside the
//! timed closure.
//!
//! `cargo bench --bench hand_eye_poses`. For OpenCV's seven methods on the same files,
//! `scripts/compare_hand_eye_poses.py`.

use criterion::{Criterion, criterion_group, criterion_main};
use nlls::LevenbergMarquardt;
use nlls::problems::hand_eye_poses::{HandEyePoses, Method, PosesSettings, Setup};
use std::hint::black_box;

fn hand_eye_poses(c: &mut Criterion) {
    let mut g = c.benchmark_group("hand_eye_poses");
    g.sample_size(20);
    // The CLI's options are the solver's defaults.
    let lm = LevenbergMarquardt::default();
    for (setup, name) in [
        (Setup::EyeToHand, "eye-to-hand"),
        (Setup::EyeInHand, "eye-in-hand"),
    ] {
        for n in [30, 100_000] {
            let (data, _) = HandEyePoses::synthetic(setup, n, 0.0, 1);
            let fit = data.fit(&lm, &PosesSettings::default()).unwrap();
            eprintln!(
                "{name} {n} poses: {} iterations in {} solves",
                fit.iterations, fit.solves
            );
            for method in [Method::Nonlinear, Method::Shah, Method::Park] {
                if n > 30 && method != Method::Nonlinear {
                    continue;
                }
                let settings = PosesSettings {
                    method,
                    ..PosesSettings::default()
                };
                g.bench_function(format!("{}/{name}/{n}", method.name()), |b| {
                    b.iter(|| black_box(data.fit(&lm, &settings).unwrap()))
                });
            }
        }
    }
    g.finish();
}

criterion_group!(benches, hand_eye_poses);
criterion_main!(benches);
