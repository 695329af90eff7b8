//! Seeded bundle-adjustment scenes for tests and benches (the shape of
//! `shared/bench/make_bal.py`, smaller and without Python).

use super::{BalObservation, BalProblem, SnavelyReprojection};
use crate::synth::Rng;
use nalgebra::{Rotation3, Vector3};
use nlls_solvers::Residual;

impl BalProblem {
    /// `cameras` cameras on a ring looking at its centre, `points` points in the disc inside,
    /// each seen by `track` consecutive cameras (at least 2) with Gaussian pixel noise of
    /// `noise` px. Returns the truth and a start as `make_bal.py` makes one: cameras turned by
    /// about 1°, their centres moved by 1 % of the ring's radius, focal lengths off by 2 %,
    /// k1 = k2 = 0, points moved by 1 % of the radius.
    pub fn synthetic(
        cameras: usize,
        points: usize,
        track: usize,
        noise: f64,
        seed: u64,
    ) -> (Self, Self) {
        let mut rng = Rng::new(seed);
        let cameras = cameras.max(2);
        let track = track.clamp(2, cameras);
        let radius = (cameras as f64 * 1.2 / std::f64::consts::TAU).max(12.0);
        let mut cams = Vec::with_capacity(cameras);
        for i in 0..cameras {
            let phi = std::f64::consts::TAU * i as f64 / cameras as f64;
            let centre = Vector3::new(radius * phi.cos(), 0.0, radius * phi.sin());
            // World → camera: the camera's +Z points away from the centre (it looks down −Z).
            let z = centre.normalize();
            let y = Vector3::y();
            let x = y.cross(&z);
            let look = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
                x.transpose(),
                y.transpose(),
                z.transpose(),
            ]));
            let r = Rotation3::from_scaled_axis(rng.gauss3(0.035)) * look;
            cams.push(camera(
                &r,
                &centre,
                [
                    rng.uniform(500.0, 1000.0),
                    rng.uniform(-0.08, 0.02),
                    rng.uniform(-0.005, 0.005),
                ],
            ));
        }
        let mut pts = Vec::with_capacity(points);
        let mut observations = Vec::with_capacity(points * track);
        for j in 0..points {
            let (rho, angle) = (
                0.45 * radius * rng.uniform(0.0, 1.0).sqrt(),
                rng.uniform(0.0, std::f64::consts::TAU),
            );
            let p = [rho * angle.cos(), rng.uniform(-1.0, 1.0), rho * angle.sin()];
            let first = (rng.uniform(0.0, cameras as f64) as usize).min(cameras - 1);
            for k in 0..track {
                let camera = (first + k) % cameras;
                let mut xy = [0.0; 2];
                SnavelyReprojection { observed: [0.0; 2] }
                    .residual(&[&cams[camera], &p], &mut xy)
                    .expect("every point is inside the ring, in front of every camera");
                observations.push(BalObservation {
                    camera,
                    point: j,
                    xy: [xy[0] + noise * rng.gauss(), xy[1] + noise * rng.gauss()],
                });
            }
            pts.push(p);
        }
        let truth = Self {
            cameras: cams,
            points: pts,
            observations,
        };
        let mut start = truth.clone();
        for c in &mut start.cameras {
            let r = Rotation3::from_scaled_axis(Vector3::new(c[0], c[1], c[2]));
            let t = Vector3::new(c[3], c[4], c[5]);
            let centre = -(r.inverse() * t) + rng.gauss3(0.01 * radius);
            let r = Rotation3::from_scaled_axis(rng.gauss3(1f64.to_radians())) * r;
            *c = camera(&r, &centre, [c[6] * (1.0 + 0.02 * rng.gauss()), 0.0, 0.0]);
        }
        for p in &mut start.points {
            let d = rng.gauss3(0.01 * radius);
            *p = [p[0] + d.x, p[1] + d.y, p[2] + d.z];
        }
        (truth, start)
    }
}

/// The BAL camera `[ω, t, f, k1, k2]` with world → camera rotation `r`, its centre in the
/// world and `(f, k1, k2)`: `t = −r · centre`.
fn camera(r: &Rotation3<f64>, centre: &Vector3<f64>, fk: [f64; 3]) -> [f64; 9] {
    let t = -(r * centre);
    let w = r.scaled_axis();
    [w.x, w.y, w.z, t.x, t.y, t.z, fk[0], fk[1], fk[2]]
}
