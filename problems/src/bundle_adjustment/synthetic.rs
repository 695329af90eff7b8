//! Seeded bundle-adjustment scenes for tests and benches (the shape of
//! `shared/bench/make_bal.py`, smaller and without Python).

use super::{BalObservation, BalProblem, SnavelyReprojection};
use crate::sampling::Rng;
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
            let look = facing_away_along(&centre.normalize());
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

impl BalProblem {
    /// A dense camera graph as `make_bal.py --graph plaza` makes one (the regime of the
    /// community-photo sets): `cameras` cameras 9–11 units from the centre of a plaza at
    /// heights −1..2, each looking at the centre, and `points` points in a cylinder of radius
    /// 3 and height ±1.5 in the middle, each seen by `track` (k uniform in the range, at least
    /// 2) of the cameras that have it in view, with Gaussian pixel noise of `noise` px; `k1`
    /// is drawn from `±distortion`. Every pair of cameras shares points, so the reduced
    /// camera system is dense. Returns the truth and a start made as [`BalProblem::synthetic`]
    /// makes one.
    pub fn synthetic_plaza(
        cameras: usize,
        points: usize,
        track: std::ops::RangeInclusive<usize>,
        noise: f64,
        distortion: f64,
        seed: u64,
    ) -> (Self, Self) {
        let mut rng = Rng::new(seed ^ 0x91A2A);
        let cameras = cameras.max(2);
        let mut cams = Vec::with_capacity(cameras);
        for i in 0..cameras {
            let phi = std::f64::consts::TAU * (i as f64 + rng.uniform(-0.3, 0.3)) / cameras as f64;
            let r = rng.uniform(9.0, 11.0);
            let centre = Vector3::new(r * phi.cos(), rng.uniform(-1.0, 2.0), r * phi.sin());
            let look = facing_away_along(&Vector3::new(centre.x, 0.0, centre.z).normalize());
            let turn = Vector3::new(
                rng.gauss() * 3f64.to_radians(),
                rng.gauss() * 5f64.to_radians(),
                rng.gauss() * 2f64.to_radians(),
            );
            let rot = Rotation3::from_scaled_axis(turn) * look;
            let fk = [
                rng.uniform(500.0, 1000.0),
                rng.uniform(-distortion, distortion),
                rng.uniform(-0.005, 0.005),
            ];
            cams.push(camera(&rot, &centre, fk));
        }
        let (lo, hi) = (
            *track.start().max(&2),
            *track.end().max(track.start()).max(&2),
        );
        let mut pts = Vec::with_capacity(points);
        let mut observations = Vec::new();
        let mut seeing = Vec::with_capacity(cameras);
        while pts.len() < points {
            let (rho, angle) = (
                3.0 * rng.next_f64().sqrt(),
                rng.uniform(0.0, std::f64::consts::TAU),
            );
            let x = [rho * angle.cos(), rng.uniform(-1.5, 1.5), rho * angle.sin()];
            seeing.clear();
            seeing.extend((0..cameras).filter(|&i| visible(&cams[i], &x).is_some()));
            if seeing.len() < 2 {
                continue;
            }
            let k = (lo + (rng.next_f64() * (hi - lo + 1) as f64) as usize).min(seeing.len());
            // k of the cameras in view, by a partial shuffle, then in camera order.
            for a in 0..k {
                let b =
                    a + (rng.next_f64() * (seeing.len() - a) as f64) as usize % (seeing.len() - a);
                seeing.swap(a, b);
            }
            let chosen = &mut seeing[..k];
            chosen.sort_unstable();
            let j = pts.len();
            for &i in chosen.iter() {
                let xy = visible(&cams[i], &x).expect("in view");
                observations.push(BalObservation {
                    camera: i,
                    point: j,
                    xy: [xy[0] + noise * rng.gauss(), xy[1] + noise * rng.gauss()],
                });
            }
            pts.push(x);
        }
        let truth = Self {
            cameras: cams,
            points: pts,
            observations,
        };
        let mut start = truth.clone();
        for c in &mut start.cameras {
            let r = Rotation3::from_scaled_axis(Vector3::new(c[0], c[1], c[2]));
            let centre = centre_of(c) + rng.gauss3(0.1);
            let r = Rotation3::from_scaled_axis(rng.gauss3(1f64.to_radians())) * r;
            *c = camera(&r, &centre, [c[6] * (1.0 + 0.02 * rng.gauss()), 0.0, 0.0]);
        }
        for p in &mut start.points {
            let d = rng.gauss3(0.1);
            *p = [p[0] + d.x, p[1] + d.y, p[2] + d.z];
        }
        (truth, start)
    }
}

/// The world → camera rotation of a camera whose +Z axis is `z` (a unit vector with no
/// vertical part) and whose +Y is the world's: a BAL camera looks down its −Z, so it faces
/// against `z` (towards the scene's centre for `z` pointing out of it).
fn facing_away_along(z: &Vector3<f64>) -> Rotation3<f64> {
    let y = Vector3::y();
    let x = y.cross(z);
    Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]))
}

/// The BAL camera `[ω, t, f, k1, k2]` with world → camera rotation `r`, its centre in the
/// world and `(f, k1, k2)`: `t = −r · centre`.
fn camera(r: &Rotation3<f64>, centre: &Vector3<f64>, fk: [f64; 3]) -> [f64; 9] {
    let t = -(r * centre);
    let w = r.scaled_axis();
    [w.x, w.y, w.z, t.x, t.y, t.z, fk[0], fk[1], fk[2]]
}

/// What the published BAL files have and a clean synthetic scene lacks, for
/// [`BalProblem::with_quirks`]. [`Quirks::published`] sets all of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quirks {
    /// Points nearly at infinity (1 000–5 000 times the scene's radius), each seen by 2–3
    /// neighbouring cameras, whose start is triangulated on the wrong side: flipped through
    /// their cameras, behind all of them. The Snavely projection maps `P` and `−P` to the
    /// same pixel, so such a start explains its observations to within the parallax, as a
    /// noisy triangulation of nearly parallel rays does in the published files.
    pub behind: usize,
    /// Points far away (50–500 times the scene's radius), seen by up to 8 cameras that have
    /// them in view; their start depth is off by up to ±30 %.
    pub far: usize,
    /// The fraction of points cut down to the first two cameras of their track.
    pub two_view: f64,
    /// Cameras added that see only 4–6 points each.
    pub weak_cameras: usize,
    /// The world scaled by this and moved by [`Quirks::offset`] (pixels do not change):
    /// published coordinates run to 10³–10⁴.
    pub scale: f64,
    /// The world's translation, after the scale.
    pub offset: [f64; 3],
}

impl Quirks {
    /// None of them: the scene as [`BalProblem::synthetic`] makes it.
    pub fn none() -> Self {
        Self {
            behind: 0,
            far: 0,
            two_view: 0.0,
            weak_cameras: 0,
            scale: 1.0,
            offset: [0.0; 3],
        }
    }

    /// All of them, sized for a scene of `points` points: about 30 observations behind a
    /// camera at the start per 8 000 points (the first published file, 49 cameras and 7 776
    /// points, has 31), 1 % far points, 4 % two-view points, 3 weakly seen cameras,
    /// coordinates scaled by 100 and moved by thousands.
    pub fn published(points: usize) -> Self {
        Self {
            behind: (points / 650).max(1),
            far: (points / 100).max(1),
            two_view: 0.04,
            weak_cameras: 3,
            scale: 100.0,
            offset: [3000.0, -2000.0, 5000.0],
        }
    }
}

/// A camera's centre `C = −Rᵀt`.
fn centre_of(c: &[f64; 9]) -> Vector3<f64> {
    let r = Rotation3::from_scaled_axis(Vector3::new(c[0], c[1], c[2]));
    -(r.inverse() * Vector3::new(c[3], c[4], c[5]))
}

/// The direction a camera looks in, in the world (its −Z axis).
fn view_of(c: &[f64; 9]) -> Vector3<f64> {
    let r = Rotation3::from_scaled_axis(Vector3::new(c[0], c[1], c[2]));
    -(r.inverse() * Vector3::z())
}

/// The noise-free pixel of `x` in camera `c`, if it is in front and inside a 1024 × 768
/// image.
fn visible(c: &[f64; 9], x: &[f64; 3]) -> Option<[f64; 2]> {
    if super::snavely::depth(c, x) >= 0.0 {
        return None;
    }
    let mut xy = [0.0; 2];
    SnavelyReprojection { observed: [0.0; 2] }
        .residual(&[c, x], &mut xy)
        .ok()?;
    (xy[0].abs() < 512.0 && xy[1].abs() < 384.0).then_some(xy)
}

/// The scene's pieces that [`BalProblem::with_quirks`] adds to, with its generator.
struct Scene {
    truth: BalProblem,
    start: BalProblem,
    rng: Rng,
    noise: f64,
    radius: f64,
}

impl Scene {
    /// Observation of `point` at `x` by `camera`, with noise, if it is in view.
    fn observe(&mut self, camera: usize, point: usize, x: &[f64; 3]) -> Option<BalObservation> {
        let xy = visible(&self.truth.cameras[camera], x)?;
        Some(BalObservation {
            camera,
            point,
            xy: [
                xy[0] + self.noise * self.rng.gauss(),
                xy[1] + self.noise * self.rng.gauss(),
            ],
        })
    }

    /// A point `distance` away along a random camera's view (up to 3° off its axis), seen by
    /// up to `most` of the cameras nearest it in index that have it in view; `None` when
    /// fewer than two do.
    fn far_point(&mut self, distance: f64, most: usize) -> Option<([f64; 3], Vec<BalObservation>)> {
        let cameras = self.truth.cameras.len();
        let i = (self.rng.next_f64() * cameras as f64) as usize % cameras;
        let c = &self.truth.cameras[i];
        let off = Rotation3::from_scaled_axis(self.rng.gauss3(1.5f64.to_radians()));
        let x = centre_of(c) + off * view_of(c) * distance;
        let x = [x.x, x.y, x.z];
        let point = self.truth.points.len();
        let mut seen = Vec::new();
        for step in 0..cameras {
            // i, i + 1, i − 1, i + 2, …
            let k = step.div_ceil(2);
            let j = if step % 2 == 1 {
                (i + k) % cameras
            } else {
                (i + cameras - k % cameras) % cameras
            };
            if seen.len() == most || (step > 0 && k >= cameras.div_ceil(2)) {
                break;
            }
            if let Some(o) = self.observe(j, point, &x) {
                seen.push(o);
            }
        }
        (seen.len() >= 2).then_some((x, seen))
    }
}

impl BalProblem {
    /// Adds the published files' quirks to a scene of [`BalProblem::synthetic`] (its truth and
    /// start, made with pixel noise `noise`): returns the new truth and start. The
    /// observations stay sorted by point, then camera. Same inputs, same scene.
    pub fn with_quirks(
        truth: &Self,
        start: &Self,
        quirks: &Quirks,
        noise: f64,
        seed: u64,
    ) -> (Self, Self) {
        let radius = truth
            .cameras
            .iter()
            .map(|c| centre_of(c).norm())
            .fold(0.0, f64::max);
        let mut s = Scene {
            truth: truth.clone(),
            start: start.clone(),
            rng: Rng::new(seed ^ 0xBA1_F11E),
            noise,
            radius,
        };
        // Two-view points: the first two observations of a track kept.
        if quirks.two_view > 0.0 {
            let mut seen = vec![0usize; s.truth.points.len()];
            let cut: Vec<bool> = (0..s.truth.points.len())
                .map(|_| s.rng.next_f64() < quirks.two_view)
                .collect();
            s.truth.observations.retain(|o| {
                seen[o.point] += 1;
                !cut[o.point] || seen[o.point] <= 2
            });
        }
        // Far points, their start depth off by up to 30 %.
        for _ in 0..quirks.far {
            let distance = s.radius * s.rng.uniform(50.0, 500.0);
            if let Some((x, seen)) = s.far_point(distance, 8) {
                let depth = 1.0 + s.rng.uniform(-0.3, 0.3);
                let c = centre_of(&s.start.cameras[seen[0].camera]);
                let y = c + (Vector3::from(x) - c) * depth;
                s.truth.points.push(x);
                s.start.points.push([y.x, y.y, y.z]);
                s.truth.observations.extend(seen);
            }
        }
        // Points at infinity triangulated behind their cameras: flipped through the centroid
        // of the cameras that see them.
        for _ in 0..quirks.behind {
            let distance = s.radius * s.rng.uniform(1000.0, 5000.0);
            let most = 2 + usize::from(s.rng.next_f64() < 0.5);
            if let Some((x, seen)) = s.far_point(distance, most) {
                let centroid = seen
                    .iter()
                    .map(|o| centre_of(&s.start.cameras[o.camera]))
                    .sum::<Vector3<f64>>()
                    / seen.len() as f64;
                let y = centroid - (Vector3::from(x) - centroid) * s.rng.uniform(0.5, 2.0);
                s.truth.points.push(x);
                s.start.points.push([y.x, y.y, y.z]);
                s.truth.observations.extend(seen);
            }
        }
        // Weakly seen cameras: on the ring, looking inwards, seeing 4–6 of the points.
        for _ in 0..quirks.weak_cameras {
            s.add_weak_camera();
        }
        s.truth.observations.sort_by_key(|o| (o.point, o.camera));
        s.start.observations = s.truth.observations.clone();
        // Published coordinates: the world scaled and moved.
        let offset = Vector3::from(quirks.offset);
        for problem in [&mut s.truth, &mut s.start] {
            for c in &mut problem.cameras {
                let r = Rotation3::from_scaled_axis(Vector3::new(c[0], c[1], c[2]));
                let centre = centre_of(c) * quirks.scale + offset;
                *c = camera(&r, &centre, [c[6], c[7], c[8]]);
            }
            for p in &mut problem.points {
                let x = Vector3::from(*p) * quirks.scale + offset;
                *p = [x.x, x.y, x.z];
            }
        }
        (s.truth, s.start)
    }
}

impl Scene {
    /// A camera on the ring, looking inwards, that sees 4–6 of the scene's inner points (not
    /// added when fewer are in view).
    fn add_weak_camera(&mut self) {
        let phi = self.rng.uniform(0.0, std::f64::consts::TAU);
        let centre = Vector3::new(self.radius * phi.cos(), 0.0, self.radius * phi.sin());
        let look = facing_away_along(&centre.normalize());
        let f = self.rng.uniform(500.0, 1000.0);
        let cam = camera(&look, &centre, [f, self.rng.uniform(-0.08, 0.02), 0.0]);
        let index = self.truth.cameras.len();
        self.truth.cameras.push(cam);
        let want = 4 + (self.rng.next_f64() * 3.0) as usize;
        let points = self.truth.points.len();
        let first = (self.rng.next_f64() * points as f64) as usize % points;
        let mut seen = Vec::new();
        for k in 0..points {
            if seen.len() == want {
                break;
            }
            let j = (first + k * 7919) % points;
            let x = self.truth.points[j];
            if let Some(o) = self.observe(index, j, &x) {
                seen.push(o);
            }
        }
        if seen.len() < 4 {
            self.truth.cameras.pop();
            return;
        }
        let r = Rotation3::from_scaled_axis(self.rng.gauss3(1f64.to_radians())) * look;
        let moved = centre + self.rng.gauss3(0.01 * self.radius);
        let fk = [f * (1.0 + 0.02 * self.rng.gauss()), 0.0, 0.0];
        self.start.cameras.push(camera(&r, &moved, fk));
        self.truth.observations.extend(seen);
    }
}
