//! Seeded synthetic data with ground truth, following `shared/bench/make_datasets.py --kind
//! hand-eye-poses` (its geometry and noise model; not its random stream).

use super::{HandEyePoses, Setup};
use crate::sampling::Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// The generator's noise: `cTt` translation (m) and rotation (rad) per component, on the
/// left (camera frame); `armTh` translation (m) and rotation (rad) on the right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseNoise {
    /// `cTt` translation σ per component (m).
    pub t: f64,
    /// `cTt` rotation σ per rotation-vector component (rad).
    pub r: f64,
    /// `armTh` translation σ (m).
    pub arm_t: f64,
    /// `armTh` rotation σ (rad).
    pub arm_r: f64,
}

impl Default for PoseNoise {
    /// The generator's defaults: 0.5 mm, 0.1°, 0.1 mm, 0.01°.
    fn default() -> Self {
        Self {
            t: 0.0005,
            r: 0.1f64.to_radians(),
            arm_t: 0.0001,
            arm_r: 0.01f64.to_radians(),
        }
    }
}

fn look_at(eye: Vector3<f64>, centre: Vector3<f64>) -> Isometry3<f64> {
    // Camera z toward the centre, x roughly horizontal: cTw with w the arm base.
    let z = (centre - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let w_r_c = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    let w_t_c = Isometry3::from_parts(
        Translation3::from(eye),
        UnitQuaternion::from_rotation_matrix(&w_r_c),
    );
    w_t_c.inverse()
}

fn view_pose(rng: &mut Rng, depth: (f64, f64), lateral: (f64, f64)) -> Isometry3<f64> {
    let z = rng.uniform(depth.0, depth.1);
    let p = Vector3::new(
        rng.uniform(-lateral.0, lateral.0) * z,
        rng.uniform(-lateral.1, lateral.1) * z,
        z,
    );
    let phi = rng.uniform(0.0, std::f64::consts::TAU);
    let tilt = UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0)),
        rng.uniform(0.0, 45f64.to_radians()),
    );
    let roll =
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.uniform(-60.0, 60.0).to_radians());
    Isometry3::from_parts(Translation3::from(p), tilt * roll)
}

fn noisy(
    rng: &mut Rng,
    pose: &Isometry3<f64>,
    sigma_t: f64,
    sigma_r: f64,
    left: bool,
) -> Isometry3<f64> {
    let dq = UnitQuaternion::from_scaled_axis(rng.gauss3(sigma_r));
    let q = if left {
        dq * pose.rotation
    } else {
        pose.rotation * dq
    };
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + rng.gauss3(sigma_t)),
        q,
    )
}

impl HandEyePoses {
    /// `n` poses of `setup` with the generator's default noise and a share `outliers` of the
    /// rows' `cTt` moved by 5–15° and 3 cm; the truth in [`Setup::keys`] order.
    pub fn synthetic(
        setup: Setup,
        n: usize,
        outliers: f64,
        seed: u64,
    ) -> (Self, [Isometry3<f64>; 2]) {
        let (data, truth, _) = Self::synthetic_with(setup, n, PoseNoise::default(), outliers, seed);
        (data, truth)
    }

    /// [`HandEyePoses::synthetic`] with the noise given; also returns the outlier rows.
    pub fn synthetic_with(
        setup: Setup,
        n: usize,
        noise: PoseNoise,
        outliers: f64,
        seed: u64,
    ) -> (Self, [Isometry3<f64>; 2], Vec<usize>) {
        let mut rng = Rng::new(seed);
        let yaw = |rng: &mut Rng| {
            UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                rng.uniform(-std::f64::consts::PI, std::f64::consts::PI),
            )
        };
        let (truth, depth, lateral) = match setup {
            Setup::EyeToHand => {
                let centre = Vector3::new(
                    0.5 + rng.uniform(-0.05, 0.05),
                    rng.uniform(-0.05, 0.05),
                    0.35 + rng.uniform(-0.05, 0.05),
                );
                let (az, el, dist) = (
                    rng.uniform(-40.0, 40.0).to_radians(),
                    rng.uniform(20.0, 40.0).to_radians(),
                    rng.uniform(1.0, 1.3),
                );
                let eye = centre
                    + Vector3::new(
                        dist * el.cos() * az.cos(),
                        dist * el.cos() * az.sin(),
                        dist * el.sin(),
                    );
                let c_t_arm = look_at(eye, centre);
                let tilt = UnitQuaternion::from_axis_angle(
                    &rng.axis(),
                    rng.uniform(0.0, 20f64.to_radians()),
                );
                let h_t_t = Isometry3::from_parts(
                    Translation3::new(
                        rng.uniform(-0.04, 0.04),
                        rng.uniform(-0.04, 0.04),
                        rng.uniform(0.05, 0.12),
                    ),
                    yaw(&mut rng) * tilt,
                );
                ([c_t_arm, h_t_t], (dist - 0.4, dist + 0.1), (0.3, 0.25))
            }
            Setup::EyeInHand => {
                let flip =
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
                let arm_t_t = Isometry3::from_parts(
                    Translation3::new(
                        rng.uniform(0.45, 0.65),
                        rng.uniform(-0.15, 0.15),
                        rng.uniform(0.0, 0.05),
                    ),
                    yaw(&mut rng) * flip,
                );
                let tilt = UnitQuaternion::from_axis_angle(
                    &rng.axis(),
                    rng.uniform(0.0, 15f64.to_radians()),
                );
                let h_t_c = Isometry3::from_parts(
                    Translation3::new(
                        rng.uniform(-0.06, 0.06),
                        rng.uniform(-0.06, 0.06),
                        rng.uniform(0.03, 0.10),
                    ),
                    yaw(&mut rng) * tilt,
                );
                ([h_t_c, arm_t_t], (0.3, 0.7), (0.1, 0.1))
            }
        };
        let (mut arm, mut cam, mut bad) =
            (Vec::with_capacity(n), Vec::with_capacity(n), Vec::new());
        for i in 0..n {
            let c_t_t = view_pose(&mut rng, depth, lateral);
            let arm_t_h = match setup {
                Setup::EyeToHand => truth[0].inverse() * c_t_t * truth[1].inverse(),
                Setup::EyeInHand => truth[1] * c_t_t.inverse() * truth[0].inverse(),
            };
            let mut meas = noisy(&mut rng, &c_t_t, noise.t, noise.r, true);
            arm.push(noisy(&mut rng, &arm_t_h, noise.arm_t, noise.arm_r, false));
            if rng.next_f64() < outliers {
                let angle = rng.uniform(5.0, 15.0).to_radians();
                let dq = UnitQuaternion::from_axis_angle(&rng.axis(), angle);
                meas = Isometry3::from_parts(
                    Translation3::from(meas.translation.vector + rng.gauss3(0.03)),
                    dq * meas.rotation,
                );
                bad.push(i);
            }
            cam.push(meas);
        }
        let data = Self::new(setup, &arm, &cam).expect("finite synthetic poses");
        (data, truth, bad)
    }
}
