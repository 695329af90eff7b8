//! Planning the next measurements, checked by Monte Carlo: the planned poses give the precision
//! of twice as many random ones, and the predicted standard errors are the realized spread.

use nalgebra::{Isometry3, Point3, Vector3};
use nlls::LevenbergMarquardt;
use nlls::problems::hand_eye::{HandEye, HandEyeEstimate};
use nlls::problems::plan;
use nlls::problems::synth::{self, Rng, Spec};
use nlls::solvers::design::{self, Criterion};

const SIGMA: f64 = 1e-3;

/// Measurements of `poses` with fresh noise.
fn measure(truth: &HandEyeEstimate, poses: &[Isometry3<f64>], g: &mut Rng) -> HandEye {
    let c_p = poses
        .iter()
        .map(|a| {
            let p = truth.c_t_arm * a * Point3::from(truth.h_p) + g.gauss3(SIGMA);
            [p.x, p.y, p.z]
        })
        .collect();
    HandEye::new(poses.iter().copied(), c_p).unwrap()
}

/// Mean squared errors (camera translation, h_p) and each coordinate's RMS error of 9, over
/// `draws` noise draws of the data at `poses(draw)`.
fn monte_carlo(
    truth: &HandEyeEstimate,
    draws: usize,
    seed: u64,
    mut poses: impl FnMut(&mut Rng) -> Vec<Isometry3<f64>>,
) -> (f64, f64, [f64; 6]) {
    let mut g = Rng::new(seed);
    let (mut t2, mut h2) = (0.0, 0.0);
    let mut per = [0.0; 6];
    for _ in 0..draws {
        let p = poses(&mut g);
        let data = measure(truth, &p, &mut g);
        let fit = data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
        let dt = fit.estimate.c_t_arm.translation.vector - truth.c_t_arm.translation.vector;
        let dh = fit.estimate.h_p - truth.h_p;
        t2 += dt.norm_squared();
        h2 += dh.norm_squared();
        for k in 0..3 {
            per[k] += dt[k] * dt[k];
            per[3 + k] += dh[k] * dh[k];
        }
    }
    let d = draws as f64;
    (t2 / d, h2 / d, per.map(|v| (v / d).sqrt()))
}

/// Predicted σ of the camera translation (in the arm base frame, as `std_errors`) and of h_p
/// from `Λ⁻¹` and the true σ.
fn predicted(inv: &[f64], truth: &HandEyeEstimate) -> [f64; 6] {
    let r = truth.c_t_arm.rotation.to_rotation_matrix();
    let c = nalgebra::Matrix3::from_fn(|i, j| inv[i * 9 + j]);
    let world = r.matrix() * c * r.matrix().transpose();
    let mut out = [0.0; 6];
    for k in 0..3 {
        out[k] = SIGMA * world[(k, k)].sqrt();
        out[3 + k] = SIGMA * inv[(6 + k) * 9 + 6 + k].sqrt();
    }
    out
}

/// One seed's figures: the MSEs of 8 + 5 planned and 8 + 10 random poses, and the ratios of
/// realized to predicted σ per coordinate (camera translation x, y, z; h_p x, y, z).
fn planned_against_random(seed: u64, criterion: &Criterion) -> ([f64; 4], [f64; 6]) {
    let draws = 200;
    let s = synth::hand_eye(seed, Spec::new(8).with_sigma(SIGMA));
    let truth = s.truth;
    let poses = s.data.arm_poses();
    // 500 candidates from the same generator.
    let candidates = synth::hand_eye(seed + 1000, Spec::new(500))
        .data
        .arm_poses();
    let fit = s.data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
    let d = plan::hand_eye_v2(&s.data, &fit.estimate, &candidates, None).unwrap();
    let p = design::plan(&d.information, &d.candidates, criterion, 5).unwrap();
    let planned: Vec<Isometry3<f64>> = poses
        .iter()
        .copied()
        .chain(p.chosen.iter().map(|&c| candidates[c]))
        .collect();
    let (pt, ph, realized) = monte_carlo(&truth, draws, seed + 2000, |_| planned.clone());
    // A new random 10 for every draw: the expectation over the choice as well as the noise.
    let (rt, rh, _) = monte_carlo(&truth, draws, seed + 3000, |g| {
        let mut all = poses.clone();
        let mut taken = vec![false; candidates.len()];
        while all.len() < poses.len() + 10 {
            let c = (g.next_f64() * candidates.len() as f64) as usize;
            if !std::mem::replace(&mut taken[c], true) {
                all.push(candidates[c]);
            }
        }
        all
    });
    // The prediction: at the estimate from the first 8, with the true σ.
    let pred = predicted(p.after[4].as_ref().unwrap(), &truth);
    (
        [pt, ph, rt, rh],
        std::array::from_fn(|k| realized[k] / pred[k]),
    )
}

#[test]
fn five_planned_hand_eye_poses_beat_ten_random_ones() {
    // Pooled over five setups (each MSE over 200 draws carries ~6 % sampling noise, so a
    // single setup can tie either way); the prediction is checked on each.
    let mut pooled = [0.0; 4];
    for seed in 1..=5 {
        let (mse, ratios) = planned_against_random(seed, &Criterion::DOptimal);
        eprintln!(
            "seed {seed}: MSE planned 5 (t, h_p) {:.3e} {:.3e}, random 10 {:.3e} {:.3e}; realized/predicted σ {ratios:.2?}",
            mse[0], mse[1], mse[2], mse[3]
        );
        for (p, v) in pooled.iter_mut().zip(mse) {
            *p += v;
        }
        for (k, r) in ratios.iter().enumerate() {
            assert!(
                (0.8..=1.2).contains(r),
                "seed {seed}, coordinate {k}: ratio {r:.3}"
            );
        }
    }
    let [pt, ph, rt, rh] = pooled;
    assert!(pt <= rt, "translation: planned {pt:.3e} > random {rt:.3e}");
    assert!(ph <= rh, "h_p: planned {ph:.3e} > random {rh:.3e}");
}

#[test]
fn one_hand_orientation_is_named_and_fixed_by_the_first_planned_pose() {
    // Every pose with the same orientation: h_p and the camera translation are confounded.
    let s = synth::hand_eye(13, Spec::new(6));
    let r = s.data.arm_poses()[0].rotation;
    let poses: Vec<Isometry3<f64>> = s
        .data
        .arm_poses()
        .iter()
        .map(|p| Isometry3::from_parts(p.translation, r))
        .collect();
    let data = measure(&s.truth, &poses, &mut Rng::new(1));
    assert!(data.fit_v2(&LevenbergMarquardt::default(), None).is_err());
    let start = plan::hand_eye_v2_degenerate_start(&data).unwrap();
    let mut candidates: Vec<Isometry3<f64>> = poses.iter().skip(1).copied().collect();
    candidates.push(synth::hand_eye(14, Spec::new(1)).data.arm_poses()[0]);
    let d = plan::hand_eye_v2(&data, &start, &candidates, None).unwrap();
    let p = design::plan(&d.information, &d.candidates, &Criterion::DOptimal, 2).unwrap();
    assert_eq!(p.undetermined.len(), 3, "{:?}", p.undetermined);
    // One new orientation fixes two of the three directions, not the third: a rotation
    // about one axis leaves h_p along it free.
    assert_eq!(p.chosen[0], candidates.len() - 1);
    assert!(p.determined_after.is_none());
    let _ = Vector3::<f64>::zeros();
}
