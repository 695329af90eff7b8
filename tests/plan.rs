//! Planning the next measurements, checked by Monte Carlo: the planned poses give the precision
//! of twice as many random ones, and the predicted standard errors are the realized spread.

use nalgebra::{Isometry3, Point3};
use nlls::LevenbergMarquardt;
use nlls::problems::hand_eye::{HandEye, HandEyeEstimate};
use nlls::problems::plan;
use nlls::problems::synth::{Rng, Spec};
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

/// `poses` and `k` distinct candidates drawn at random.
fn with_random(
    poses: &[Isometry3<f64>],
    candidates: &[Isometry3<f64>],
    k: usize,
    g: &mut Rng,
) -> Vec<Isometry3<f64>> {
    let mut all = poses.to_vec();
    let mut taken = vec![false; candidates.len()];
    while all.len() < poses.len() + k {
        let c = (g.next_f64() * candidates.len() as f64) as usize;
        if !std::mem::replace(&mut taken[c], true) {
            all.push(candidates[c]);
        }
    }
    all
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
    let s = HandEye::synthetic(seed, Spec::new(8).with_sigma(SIGMA));
    let truth = s.truth;
    let poses = s.data.arm_poses();
    // 500 candidates from the same generator.
    let candidates = HandEye::synthetic(seed + 1000, Spec::new(500))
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
        with_random(&poses, &candidates, 10, g)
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
    let s = HandEye::synthetic(13, Spec::new(6));
    let r = s.data.arm_poses()[0].rotation;
    let poses: Vec<Isometry3<f64>> = s
        .data
        .arm_poses()
        .iter()
        .map(|p| Isometry3::from_parts(p.translation, r))
        .collect();
    let data = measure(&s.truth, &poses, &mut Rng::new(1));
    assert!(data.fit_v2(&LevenbergMarquardt::default(), None).is_err());
    let start = plan::hand_eye_v2_degenerate_start(&data).unwrap().estimate;
    let mut candidates: Vec<Isometry3<f64>> = poses.iter().skip(1).copied().collect();
    candidates.push(HandEye::synthetic(14, Spec::new(1)).data.arm_poses()[0]);
    let d = plan::hand_eye_v2(&data, &start, &candidates, None).unwrap();
    let p = design::plan(&d.information, &d.candidates, &Criterion::DOptimal, 2).unwrap();
    assert_eq!(p.undetermined.len(), 3, "{:?}", p.undetermined);
    // One new orientation fixes two of the three directions, not the third: a rotation
    // about one axis leaves h_p along it free.
    assert_eq!(p.chosen[0], candidates.len() - 1);
    assert!(p.determined_after.is_none());
}

/// A calibration set of `poses` seen by `truth` (a 9 × 6 board, 25 mm squares), corners outside
/// the 1280 × 1024 image dropped, pixel noise `noise`.
fn camera_views(
    truth: &nlls::problems::camera::Intrinsics,
    poses: &[Isometry3<f64>],
    noise: f64,
    g: &mut Rng,
) -> nlls::problems::camera::CameraData {
    let mut corners = Vec::new();
    for (v, pose) in poses.iter().enumerate() {
        for j in 0..6 {
            for i in 0..9 {
                let t_p = [i as f64 * 0.025, j as f64 * 0.025, 0.0];
                let c = pose * Point3::from(t_p);
                if let Some(uv) = truth.project([c.x, c.y, c.z]) {
                    if (0.0..=1279.0).contains(&uv[0]) && (0.0..=1023.0).contains(&uv[1]) {
                        let uv = [uv[0] + noise * g.gauss(), uv[1] + noise * g.gauss()];
                        corners.push((v as u64, t_p, uv));
                    }
                }
            }
        }
    }
    nlls::problems::camera::CameraData::try_new(&corners).unwrap()
}

#[test]
fn five_planned_board_poses_beat_ten_random_ones() {
    use nlls::problems::camera::{CalibrationSettings, CameraData};
    let (noise, draws) = (0.2, 100);
    let settings = CalibrationSettings::default().with_image_size([1280, 1024]);
    let solver = LevenbergMarquardt::default();
    let (mut planned_mse, mut random_mse) = ([0.0; 2], [0.0; 2]);
    for seed in 1..=3 {
        let (data, truth) = CameraData::synthetic_with_truth(10, [9, 6], noise, seed);
        let k = truth.intrinsics;
        let candidates = CameraData::synthetic_with_truth(500, [9, 6], 0.0, seed + 1000)
            .1
            .poses;
        let fit = data.calibrate(&solver, &settings).unwrap();
        let d = plan::camera(&data, &fit, &settings, &candidates, [1280, 1024]).unwrap();
        // The current prediction is the fit's own standard errors.
        let p = design::plan(
            &d.design.information,
            &d.design.candidates,
            &Criterion::DOptimal,
            5,
        )
        .unwrap();
        let current = p.current.as_ref().unwrap();
        let fit_se = fit.std_errors.unwrap();
        for (c, &i) in d.free.iter().enumerate() {
            let s = (d.sigma2 * current[c * 9 + c]).sqrt();
            assert!(
                (s / fit_se[i] - 1.0).abs() < 1e-6,
                "{i}: {s} vs {}",
                fit_se[i]
            );
        }
        let truth_poses = &truth.poses;
        let mut g = Rng::new(seed + 2000);
        let (mut sq_planned, mut sq_random) = ([0.0; 4], [0.0; 4]);
        let errors = |poses: &[Isometry3<f64>], g: &mut Rng| {
            let data = camera_views(&k, poses, noise, g);
            let f = data
                .calibrate(&solver, &settings)
                .unwrap()
                .intrinsics()
                .unwrap();
            [f.fx - k.fx, f.fy - k.fy, f.cx - k.cx, f.cy - k.cy]
        };
        for _ in 0..draws {
            let planned: Vec<Isometry3<f64>> = truth_poses
                .iter()
                .copied()
                .chain(p.chosen.iter().map(|&c| candidates[c]))
                .collect();
            for (s, e) in sq_planned.iter_mut().zip(errors(&planned, &mut g)) {
                *s += e * e;
            }
            let random = with_random(truth_poses, &candidates, 10, &mut g);
            for (s, e) in sq_random.iter_mut().zip(errors(&random, &mut g)) {
                *s += e * e;
            }
        }
        // Predicted σ (true noise, Λ⁻¹ at the first fit) against the realized spread.
        let after = p.after[4].as_ref().unwrap();
        let mut ratios = [0.0; 4];
        for (i, r) in ratios.iter_mut().enumerate() {
            let c = d.free.iter().position(|&f| f == i).unwrap();
            let predicted = noise * after[c * 9 + c].sqrt();
            *r = (sq_planned[i] / draws as f64).sqrt() / predicted;
        }
        eprintln!(
            "seed {seed}: MSE planned 5 (f, c) {:.3} {:.3} px², random 10 {:.3} {:.3}; realized/predicted σ (fx fy cx cy) {ratios:.2?}",
            (sq_planned[0] + sq_planned[1]) / draws as f64,
            (sq_planned[2] + sq_planned[3]) / draws as f64,
            (sq_random[0] + sq_random[1]) / draws as f64,
            (sq_random[2] + sq_random[3]) / draws as f64,
        );
        for (i, r) in ratios.iter().enumerate() {
            assert!(
                (0.8..=1.2).contains(r),
                "seed {seed}, intrinsic {i}: {r:.3}"
            );
        }
        planned_mse[0] += sq_planned[0] + sq_planned[1];
        planned_mse[1] += sq_planned[2] + sq_planned[3];
        random_mse[0] += sq_random[0] + sq_random[1];
        random_mse[1] += sq_random[2] + sq_random[3];
    }
    assert!(
        planned_mse[0] <= random_mse[0],
        "focal lengths: {planned_mse:?} vs {random_mse:?}"
    );
    assert!(
        planned_mse[1] <= random_mse[1],
        "principal point: {planned_mse:?} vs {random_mse:?}"
    );
}

#[test]
fn five_poses_planned_for_the_translations_beat_ten_random_ones_on_every_setup() {
    // Relative A-optimal on the camera translation and h_p (`--target c_T_arm.t,h_p`): each
    // setup's planned 5 no worse than a random 10 on both, up to the sampling noise of two
    // MSEs over 200 draws (~9 % on their ratio), and the pooled MSEs below by a margin.
    let target = Criterion::RelativeAOptimal(vec![0, 1, 2, 6, 7, 8]);
    let mut pooled = [0.0; 4];
    for seed in 1..=10 {
        let (mse, ratios) = planned_against_random(seed, &target);
        let (t, h) = (mse[0] / mse[2], mse[1] / mse[3]);
        eprintln!("seed {seed}: MSE planned / random: t {t:.3}, h_p {h:.3}; σ {ratios:.2?}");
        assert!(t <= 1.1 && h <= 1.1, "seed {seed}: t {t:.3}, h_p {h:.3}");
        for (p, v) in pooled.iter_mut().zip(mse) {
            *p += v;
        }
    }
    let [pt, ph, rt, rh] = pooled;
    assert!(
        pt <= 0.9 * rt,
        "translation: planned {pt:.3e} vs random {rt:.3e}"
    );
    assert!(ph <= 0.9 * rh, "h_p: planned {ph:.3e} vs random {rh:.3e}");
}
