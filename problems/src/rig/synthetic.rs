//! Seeded rig sets for tests and benches: a 9 × 6 board (25 mm squares) 0.5–1.2 m in front
//! of the rig, in a direction up to 25° off its z axis, tilted up to 45° and rolled up to
//! 30°; each camera sees it at an instant when every corner lands in its 1280 × 1024 image
//! (less 5 px), so cameras miss some instants.

use super::{RigData, read};
use crate::camera::Camera;
use crate::camera::synthetic::{IMAGE, MARGIN, board_grid, tilt_and_roll};
use crate::sampling::Rng;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

impl RigData {
    /// `instants` instants of the board seen by `cameras` posed in the rig at `rig`
    /// (`rig_T_cam`, camera 0's the identity), each seen by at least one camera, with
    /// Gaussian pixel noise `noise` (px per axis). Returns the data and each instant's
    /// `rig_T_t`.
    ///
    /// # Panics
    /// `cameras` and `rig` of different lengths or empty, or a rig no board can be seen by
    /// (after 1000 tries per instant).
    pub fn synthetic(
        cameras: &[Camera],
        rig: &[Isometry3<f64>],
        instants: usize,
        noise: f64,
        seed: u64,
    ) -> (Self, Vec<Isometry3<f64>>) {
        assert!(!cameras.is_empty() && cameras.len() == rig.len());
        let mut rng = Rng::new(seed);
        let (grid, centre) = board_grid([9, 6]);
        let [w, h] = IMAGE;
        let inside = |uv: &[f64; 2]| {
            (MARGIN..=w - 1.0 - MARGIN).contains(&uv[0])
                && (MARGIN..=h - 1.0 - MARGIN).contains(&uv[1])
        };
        let limit = 25f64.to_radians();
        let mut rows = Vec::new();
        let mut targets = Vec::with_capacity(instants);
        let mut tries = 0;
        while targets.len() < instants {
            tries += 1;
            assert!(
                tries < 1000 * instants.max(1),
                "no camera of the rig sees the board"
            );
            let theta = (1.0 - rng.uniform(0.0, 1.0) * (1.0 - limit.cos())).acos();
            let phi = rng.uniform(0.0, std::f64::consts::TAU);
            let dir = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            let at = dir * rng.uniform(0.5, 1.2);
            let q = tilt_and_roll(&mut rng);
            let pose = Isometry3::from_parts(Translation3::from(at - q * centre), q);
            let instant = targets.len() as u64;
            let mut seen = false;
            for (k, (cam, r)) in cameras.iter().zip(rig).enumerate() {
                let c_t_t = r.inverse() * pose;
                let pixels: Option<Vec<[f64; 2]>> = grid
                    .iter()
                    .map(|p| {
                        let c = c_t_t * Point3::from(*p);
                        cam.project([c.x, c.y, c.z]).filter(inside)
                    })
                    .collect();
                let Some(pixels) = pixels else { continue };
                seen = true;
                for (p, uv) in grid.iter().zip(pixels) {
                    let uv = [uv[0] + noise * rng.gauss(), uv[1] + noise * rng.gauss()];
                    rows.push((instant, k, *p, uv, None));
                }
            }
            if seen {
                targets.push(pose);
            }
        }
        let data = read::group(rows, None).expect("a synthetic board makes valid views");
        (data, targets)
    }
}
