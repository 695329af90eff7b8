//! Seeded calibration sets for tests, benches and the demo, drawn as `shared/bench/
//! make_datasets.py --kind camera` draws them: a 1280 × 1024 camera with OpenCV's distortion
//! sees a 9 × 6 board (25 mm squares) 0.4–1.0 m away, anywhere in the image, tilted up to 45°
//! and rolled up to 30°; a view with a corner outside the image (less 5 px) is drawn again.

use super::{Camera, CameraData, Intrinsics};
use crate::sampling::Rng;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// The true camera and poses of a synthetic set.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraTruth {
    /// The intrinsics.
    pub intrinsics: Intrinsics,
    /// `cTt` per view.
    pub poses: Vec<Isometry3<f64>>,
    /// `[1280, 1024]`.
    pub image_size: [u32; 2],
}

impl CameraData {
    /// `views` views of a 9 × 6 board with Gaussian pixel noise `noise` (px per axis);
    /// returns the data and the true intrinsics ([`CameraData::synthetic_with_truth`] for the
    /// poses too).
    pub fn synthetic(views: usize, noise: f64, seed: u64) -> (Self, Intrinsics) {
        let (data, truth) = Self::synthetic_with_truth(views, [9, 6], noise, seed);
        (data, truth.intrinsics)
    }

    /// `views` views of a `board` (inner corners, columns × rows, 25 mm squares) with pixel
    /// noise `noise`, and the truth.
    pub fn synthetic_with_truth(
        views: usize,
        board: [usize; 2],
        noise: f64,
        seed: u64,
    ) -> (Self, CameraTruth) {
        let mut rng = Rng::new(seed);
        let (w, h) = (1280.0, 1024.0);
        let fx = rng.uniform(1000.0, 1200.0);
        let k = Intrinsics {
            fx,
            fy: fx * rng.uniform(0.995, 1.005),
            cx: (w - 1.0) / 2.0 + rng.uniform(-20.0, 20.0),
            cy: (h - 1.0) / 2.0 + rng.uniform(-20.0, 20.0),
            k1: rng.uniform(-0.25, -0.15),
            k2: rng.uniform(0.05, 0.15),
            p1: rng.uniform(-0.001, 0.001),
            p2: rng.uniform(-0.001, 0.001),
            k3: rng.uniform(-0.02, 0.02),
        };
        let (grid, centre) = board_grid(board);
        let lateral = [0.9 * (w / 2.0) / k.fx, 0.9 * (h / 2.0) / k.fy];
        let draw = |rng: &mut Rng| {
            let z = rng.uniform(0.4, 1.0);
            let at = Vector3::new(
                rng.uniform(-lateral[0], lateral[0]) * z,
                rng.uniform(-lateral[1], lateral[1]) * z,
                z,
            );
            let q = tilt_and_roll(rng);
            Isometry3::from_parts(Translation3::from(at - q * centre), q)
        };
        // Within the undistorted radius 1 (45° from the axis), as make_datasets.py draws.
        let pixel = |c: Point3<f64>| {
            let r2 = (c.x / c.z).powi(2) + (c.y / c.z).powi(2);
            let uv = k.project([c.x, c.y, c.z])?;
            (r2 <= 1.0).then_some(uv)
        };
        let (data, poses) = draw_views(&mut rng, &grid, views, 1000, draw, pixel, noise);
        (
            data,
            CameraTruth {
                intrinsics: k,
                poses,
                image_size: [1280, 1024],
            },
        )
    }
}

impl CameraData {
    /// `views` views of a 9 × 6 board (25 mm squares) through `camera` into a 1280 × 1024
    /// image, with pixel noise `noise`: each board 0.25–0.6 m away in a direction up to
    /// `max_angle_deg` from the axis (past 90° for the wide-angle models), facing the camera
    /// within 45° and rolled up to 30°, every corner inside the image (less 5 px) and within
    /// `max_angle_deg`. Returns the data and each view's `cTt`.
    ///
    /// ```
    /// use nlls_problems::camera::{Camera, CameraData, CameraModel};
    /// let cam = Camera::new(CameraModel::Eucm, vec![380.0, 381.0, 641.0, 510.0, 0.62, 1.05])
    ///     .unwrap();
    /// let (data, poses) = CameraData::synthetic_lens(&cam, 12, 0.3, 95.0, 1);
    /// assert_eq!((data.num_views(), poses.len()), (12, 12));
    /// ```
    pub fn synthetic_lens(
        camera: &Camera,
        views: usize,
        noise: f64,
        max_angle_deg: f64,
        seed: u64,
    ) -> (Self, Vec<Isometry3<f64>>) {
        let mut rng = Rng::new(seed);
        let (grid, centre) = board_grid([9, 6]);
        let limit = max_angle_deg.to_radians();
        let draw = |rng: &mut Rng| {
            // A direction uniform over the cap of the sphere within the limit.
            let theta = (1.0 - rng.uniform(0.0, 1.0) * (1.0 - limit.cos())).acos();
            let phi = rng.uniform(0.0, std::f64::consts::TAU);
            let dir = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            let at = dir * rng.uniform(0.25, 0.6);
            // Facing the camera: the board's z along the direction, then tilted and rolled.
            let face = UnitQuaternion::rotation_between(&Vector3::z(), &dir)
                .unwrap_or_else(UnitQuaternion::identity);
            let q = face * tilt_and_roll(rng);
            Isometry3::from_parts(Translation3::from(at - q * centre), q)
        };
        let pixel = |c: Point3<f64>| {
            let uv = camera.project([c.x, c.y, c.z])?;
            (c.x.hypot(c.y).atan2(c.z) <= limit).then_some(uv)
        };
        let (data, poses) = draw_views(&mut rng, &grid, views, 10_000, draw, pixel, noise);
        (data, poses)
    }
}

/// The image the synthetic sets are drawn into, and the margin every corner keeps from its
/// border (px).
pub(crate) const IMAGE: [f64; 2] = [1280.0, 1024.0];
pub(crate) const MARGIN: f64 = 5.0;

/// A `board` of inner corners (columns × rows, 25 mm squares) in the target frame, and its
/// centre.
pub(crate) fn board_grid(board: [usize; 2]) -> (Vec<[f64; 3]>, Vector3<f64>) {
    let s = 0.025;
    let grid = (0..board[1])
        .flat_map(|j| (0..board[0]).map(move |i| [i as f64 * s, j as f64 * s, 0.0]))
        .collect();
    let centre = Vector3::new(
        (board[0] as f64 - 1.0) * s / 2.0,
        (board[1] as f64 - 1.0) * s / 2.0,
        0.0,
    );
    (grid, centre)
}

/// A tilt of up to 45° about an axis of random direction in the target's plane, after a roll
/// of up to 30° about its normal.
pub(crate) fn tilt_and_roll(rng: &mut Rng) -> UnitQuaternion<f64> {
    let phi = rng.uniform(0.0, std::f64::consts::TAU);
    let tilt = UnitQuaternion::from_axis_angle(
        &Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0)),
        rng.uniform(0.0, 45f64.to_radians()),
    );
    let roll = UnitQuaternion::from_axis_angle(
        &Vector3::z_axis(),
        rng.uniform(-30f64.to_radians(), 30f64.to_radians()),
    );
    tilt * roll
}

/// Views of `grid` until `views` are kept or `tries_per_view · views` are drawn: `draw` gives
/// a candidate `cTt`, `pixel` the pixel of a corner's camera-frame point (`None` refuses the
/// view), and a view is kept when every corner lands inside [`IMAGE`] less [`MARGIN`]; each
/// kept corner gets Gaussian noise `noise` per axis.
fn draw_views(
    rng: &mut Rng,
    grid: &[[f64; 3]],
    views: usize,
    tries_per_view: usize,
    draw: impl Fn(&mut Rng) -> Isometry3<f64>,
    pixel: impl Fn(Point3<f64>) -> Option<[f64; 2]>,
    noise: f64,
) -> (CameraData, Vec<Isometry3<f64>>) {
    let [w, h] = IMAGE;
    let inside = |uv: &[f64; 2]| {
        (MARGIN..=w - 1.0 - MARGIN).contains(&uv[0]) && (MARGIN..=h - 1.0 - MARGIN).contains(&uv[1])
    };
    let mut poses = Vec::with_capacity(views);
    let mut rows = Vec::with_capacity(views * grid.len());
    let mut tries = 0;
    while poses.len() < views && tries < tries_per_view * views.max(1) {
        tries += 1;
        let pose = draw(rng);
        let pixels: Option<Vec<[f64; 2]>> = grid
            .iter()
            .map(|p| pixel(pose * Point3::from(*p)).filter(inside))
            .collect();
        let Some(pixels) = pixels else { continue };
        let view = poses.len() as u64;
        for (p, uv) in grid.iter().zip(pixels) {
            let uv = [uv[0] + noise * rng.gauss(), uv[1] + noise * rng.gauss()];
            rows.push((view, *p, uv, None));
        }
        poses.push(pose);
    }
    let data = super::read::group(rows.into_iter(), None)
        .expect("a synthetic board is planar with 4 or more corners per view");
    (data, poses)
}
