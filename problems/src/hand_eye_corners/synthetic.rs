//! Seeded hand-eye sets from corners, for tests and figures: 1280 × 1024 cameras and a 9 × 6
//! board (25 mm squares); the camera (a rig's camera 0) 0.35–0.7 m from the board, in a
//! direction up to 40° off the board's normal, aimed so that the board lands anywhere in the
//! image, rolled freely; a camera sees an instant when every corner lands in its image (less
//! 5 px), and an instant is kept when a camera sees it. The arm poses are measured with
//! Gaussian noise (per component: translation in metres, a small rotation applied on the
//! right in radians).

use super::{HandEyeCorners, read};
use crate::camera::synthetic::{IMAGE, MARGIN, board_grid};
use crate::camera::{Camera, CameraModel};
use crate::hand_eye_poses::Setup;
use crate::rig::RigData;
use crate::sampling::Rng;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

/// The truth of a synthetic set.
#[derive(Debug, Clone, PartialEq)]
pub struct CornersTruth {
    /// The cameras (one, for a camera).
    pub cameras: Vec<Camera>,
    /// Their poses in the rig (camera 0's the identity).
    pub rig: Vec<Isometry3<f64>>,
    /// The two poses in [`Setup::keys`] order (the rig's frame is camera 0's).
    pub estimate: [Isometry3<f64>; 2],
    /// The true arm poses, per instant.
    pub arm: Vec<Isometry3<f64>>,
}

/// The rotation whose z axis points along `dir`, rolled by `roll` about it.
fn looking(dir: Vector3<f64>, roll: f64) -> UnitQuaternion<f64> {
    let z = dir.normalize();
    let helper = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x = helper.cross(&z).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    UnitQuaternion::from_rotation_matrix(&r)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
}

impl HandEyeCorners {
    /// `instants` views of the board by one camera (OpenCV's model, drawn around fx 1100)
    /// with pixel noise `pixel_noise` (px per axis) and arm noise `arm_noise` (m, rad per
    /// component); returns the data and the truth.
    ///
    /// ```
    /// use nlls_problems::hand_eye_corners::HandEyeCorners;
    /// use nlls_problems::hand_eye_poses::Setup;
    /// let (data, truth) = HandEyeCorners::synthetic(Setup::EyeInHand, 12, 0.3, (1e-4, 3e-4), 1);
    /// assert_eq!((data.arm_poses().len(), truth.arm.len()), (12, 12));
    /// ```
    pub fn synthetic(
        setup: Setup,
        instants: usize,
        pixel_noise: f64,
        arm_noise: (f64, f64),
        seed: u64,
    ) -> (Self, CornersTruth) {
        let mut rng = Rng::new(seed);
        let fx = rng.uniform(1000.0, 1200.0);
        let camera = Camera::new(
            CameraModel::OpenCv,
            vec![
                fx,
                fx * rng.uniform(0.995, 1.005),
                639.5 + rng.uniform(-20.0, 20.0),
                511.5 + rng.uniform(-20.0, 20.0),
                rng.uniform(-0.25, -0.15),
                rng.uniform(0.05, 0.15),
                rng.uniform(-0.001, 0.001),
                rng.uniform(-0.001, 0.001),
                rng.uniform(-0.02, 0.02),
            ],
        )
        .expect("nine parameters");
        draw(
            &mut rng,
            setup,
            &[camera],
            &[Isometry3::identity()],
            instants,
            pixel_noise,
            arm_noise,
        )
    }

    /// The same for a rig: `cameras` posed in the rig at `rig` (`rig_T_cam`, camera 0's the
    /// identity) on the hand (eye-in-hand) or fixed (eye-to-hand).
    ///
    /// # Panics
    /// `cameras` and `rig` of different lengths or empty, or no camera that sees the board.
    pub fn synthetic_rig(
        setup: Setup,
        cameras: &[Camera],
        rig: &[Isometry3<f64>],
        instants: usize,
        pixel_noise: f64,
        arm_noise: (f64, f64),
        seed: u64,
    ) -> (Self, CornersTruth) {
        assert!(!cameras.is_empty() && cameras.len() == rig.len());
        let mut rng = Rng::new(seed);
        draw(
            &mut rng,
            setup,
            cameras,
            rig,
            instants,
            pixel_noise,
            arm_noise,
        )
    }
}

fn draw(
    rng: &mut Rng,
    setup: Setup,
    cameras: &[Camera],
    rig: &[Isometry3<f64>],
    instants: usize,
    pixel_noise: f64,
    arm_noise: (f64, f64),
) -> (HandEyeCorners, CornersTruth) {
    let (grid, centre) = board_grid([9, 6]);
    let small = |rng: &mut Rng, t: f64, r: f64| {
        let axis = Unit::new_normalize(Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()));
        Isometry3::from_parts(
            Translation3::new(rng.uniform(-t, t), rng.uniform(-t, t), rng.uniform(-t, t)),
            UnitQuaternion::from_axis_angle(&axis, rng.uniform(0.0, r)),
        )
    };
    // The fixed pose: the camera (rig) on the flange (eye-in-hand) or the board on it
    // (eye-to-hand), a few centimetres off the flange and turned.
    let on_hand = Isometry3::translation(0.0, 0.0, 0.05) * small(rng, 0.04, 0.5);
    // The other: the board on the table in the base, or the camera in the base looking at
    // the workspace.
    let in_base = match setup {
        Setup::EyeInHand => Isometry3::translation(0.6, 0.1, 0.0) * small(rng, 0.05, 0.3),
        Setup::EyeToHand => Isometry3::from_parts(
            Translation3::new(0.6, -0.8, 0.6),
            looking(Vector3::new(0.0, 1.0, -0.6), rng.uniform(-0.3, 0.3)),
        ),
    };
    let [w, h] = IMAGE;
    let inside = |uv: &[f64; 2]| {
        (MARGIN..=w - 1.0 - MARGIN).contains(&uv[0]) && (MARGIN..=h - 1.0 - MARGIN).contains(&uv[1])
    };
    let mut arm = Vec::with_capacity(instants);
    let mut rows = Vec::new();
    let mut tries = 0;
    while arm.len() < instants {
        tries += 1;
        assert!(tries < 10_000 * instants.max(1), "no view of the board");
        // Camera 0's pose in the board's frame: a direction off the normal, aimed off the
        // board's centre so that the board lands anywhere in the image.
        let theta = rng.uniform(0.0, 40f64.to_radians());
        let phi = rng.uniform(0.0, std::f64::consts::TAU);
        let dir = Vector3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        );
        let dist = rng.uniform(0.35, 0.7);
        let at = centre + dir * dist;
        let aim =
            centre + Vector3::new(rng.uniform(-0.35, 0.35), rng.uniform(-0.28, 0.28), 0.0) * dist;
        let t_t_c = Isometry3::from_parts(
            Translation3::from(at),
            looking(
                aim - at,
                rng.uniform(-std::f64::consts::PI, std::f64::consts::PI),
            ),
        );
        let c_t_t = t_t_c.inverse();
        let seen: Vec<(usize, Vec<[f64; 2]>)> = cameras
            .iter()
            .zip(rig)
            .enumerate()
            .filter_map(|(k, (cam, r))| {
                let ck_t_t = r.inverse() * c_t_t;
                let pixels: Option<Vec<[f64; 2]>> = grid
                    .iter()
                    .map(|p| {
                        let c = ck_t_t * Point3::from(*p);
                        cam.project([c.x, c.y, c.z]).filter(inside)
                    })
                    .collect();
                Some((k, pixels?))
            })
            .collect();
        if seen.is_empty() {
            continue;
        }
        let arm_t_h = match setup {
            // armTh · h_T_c · c_T_t = arm_T_t.
            Setup::EyeInHand => in_base * t_t_c * on_hand.inverse(),
            // c_T_arm · armTh · h_T_t = c_T_t.
            Setup::EyeToHand => in_base * c_t_t * on_hand.inverse(),
        };
        let instant = arm.len() as u64;
        for (k, pixels) in seen {
            for (p, uv) in grid.iter().zip(pixels) {
                let uv = [
                    uv[0] + pixel_noise * rng.gauss(),
                    uv[1] + pixel_noise * rng.gauss(),
                ];
                rows.push((instant, k, *p, uv));
            }
        }
        arm.push(arm_t_h);
    }
    let measured: Vec<(u64, Isometry3<f64>, Option<usize>)> = arm
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let (t, r) = arm_noise;
            let d = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * t;
            let w = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * r;
            let noisy = Isometry3::from_parts(
                Translation3::from(a.translation.vector + d),
                a.rotation * UnitQuaternion::from_scaled_axis(w),
            );
            (i as u64, noisy, None)
        })
        .collect();
    let data = RigData::try_new(&rows).expect("a synthetic board makes valid views");
    let data = read::matched(setup, data, measured.into_iter(), None)
        .expect("every instant has its arm pose");
    // The setup's keys: h_T_c, arm_T_t (eye-in-hand); c_T_arm, h_T_t (eye-to-hand).
    let estimate = match setup {
        Setup::EyeInHand => [on_hand, in_base],
        Setup::EyeToHand => [in_base.inverse(), on_hand],
    };
    (
        data,
        CornersTruth {
            cameras: cameras.to_vec(),
            rig: rig.to_vec(),
            estimate,
            arm,
        },
    )
}
