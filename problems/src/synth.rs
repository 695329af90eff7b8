//! Seeded synthetic data with ground truth, for tests, benches and the demo.
//!
//! The same seed always gives the same data (SplitMix64, Box-Muller), on every machine.
//! Distributions follow `shared/bench/make_datasets.py`: registration points in a 1 m cube,
//! hand-eye arm poses with the hand pointing down and tilted about a random axis, plane points
//! on a disc; sphere points on a cap of a 50 mm sphere and pivot poses tilted in a cone about a
//! fixed tip (as `scripts/make_sphere_pivot.py` makes them); gross outliers replace a chosen
//! fraction of the rows.

use crate::hand_eye::{HandEye, HandEyeEstimate};
use crate::pivot::{Pivot, PivotEstimate};
use crate::plane::{Plane, PlaneEstimate};
use crate::registration::Registration;
use crate::sphere::{Sphere, SphereEstimate};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

pub use crate::sampling::Rng;

/// Synthetic data with the truth it was made from.
#[derive(Debug, Clone)]
pub struct Synthetic<D, T> {
    /// The measurements.
    pub data: D,
    /// The ground truth.
    pub truth: T,
    /// Rows made gross outliers (0-based).
    pub outlier_rows: Vec<usize>,
}

/// What to generate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    /// Rows.
    pub n: usize,
    /// Measurement noise (metres, per axis).
    pub sigma: f64,
    /// Fraction of rows made gross outliers.
    pub outliers: f64,
    /// Hand-eye: largest tilt of the hand from pointing down (degrees).
    pub max_tilt_deg: f64,
    /// Hand-eye: largest marker offset per axis (metres).
    pub max_marker_offset: f64,
    /// Sphere: the aperture of the measured cap (degrees; 360 is the whole sphere).
    pub cap_deg: f64,
}

impl Spec {
    /// `n` rows with 1 mm noise, no outliers, tilts up to 60°, marker offsets up to 0.15 m,
    /// a 60° sphere cap.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            sigma: 1e-3,
            outliers: 0.0,
            max_tilt_deg: 60.0,
            max_marker_offset: 0.15,
            cap_deg: 60.0,
        }
    }
    /// The same with a sphere cap of aperture `cap_deg` degrees.
    pub fn with_cap_deg(self, cap_deg: f64) -> Self {
        Self { cap_deg, ..self }
    }
    /// The same with noise `sigma`.
    pub fn with_sigma(self, sigma: f64) -> Self {
        Self { sigma, ..self }
    }
    /// The same with an outlier fraction.
    pub fn with_outliers(self, outliers: f64) -> Self {
        Self { outliers, ..self }
    }
    /// The same with a tilt limit.
    pub fn with_max_tilt_deg(self, max_tilt_deg: f64) -> Self {
        Self {
            max_tilt_deg,
            ..self
        }
    }
    /// The same with a marker-offset limit.
    pub fn with_max_marker_offset(self, max_marker_offset: f64) -> Self {
        Self {
            max_marker_offset,
            ..self
        }
    }
}

/// Point pairs `a_p = aTb · b_p + noise`; outliers get a random `a_p` in a 4 m cube.
pub fn registration(seed: u64, spec: Spec) -> Synthetic<Registration, Isometry3<f64>> {
    let mut g = Rng::new(seed);
    let truth = g.pose();
    let (mut a, mut b, mut bad) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..spec.n {
        let bp = Point3::new(
            g.uniform(-0.5, 0.5),
            g.uniform(-0.5, 0.5),
            g.uniform(-0.5, 0.5),
        );
        let mut ap = truth * bp + g.gauss3(spec.sigma);
        if g.chance(spec.outliers) {
            ap = Point3::new(
                g.uniform(-2.0, 2.0),
                g.uniform(-2.0, 2.0),
                g.uniform(-2.0, 2.0),
            );
            bad.push(i);
        }
        a.push([ap.x, ap.y, ap.z]);
        b.push([bp.x, bp.y, bp.z]);
    }
    Synthetic {
        data: Registration::new(a, b).expect("finite"),
        truth,
        outlier_rows: bad,
    }
}

/// Arm poses in a 0.4 × 0.6 × 0.4 m box, hand down, tilted up to `max_tilt_deg`; a random
/// camera pose and marker offset; outliers move `c_p` by ~10 cm.
pub fn hand_eye(seed: u64, spec: Spec) -> Synthetic<HandEye, HandEyeEstimate> {
    let mut g = Rng::new(seed);
    let c_t_arm = g.pose();
    let m = spec.max_marker_offset;
    let h_p = Vector3::new(g.uniform(-m, m), g.uniform(-m, m), g.uniform(-m, m));
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let (mut poses, mut c_p, mut bad) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..spec.n {
        let axis = g.axis();
        let tilt =
            UnitQuaternion::from_axis_angle(&axis, g.uniform(0.0, spec.max_tilt_deg).to_radians());
        let t = Translation3::new(
            g.uniform(0.3, 0.7),
            g.uniform(-0.3, 0.3),
            g.uniform(0.2, 0.6),
        );
        let arm_t_h = Isometry3::from_parts(t, down * tilt);
        let mut p = c_t_arm * arm_t_h * Point3::from(h_p) + g.gauss3(spec.sigma);
        if g.chance(spec.outliers) {
            p += g.gauss3(0.1);
            bad.push(i);
        }
        poses.push(arm_t_h);
        c_p.push([p.x, p.y, p.z]);
    }
    Synthetic {
        data: HandEye::new(poses, c_p).expect("finite"),
        truth: HandEyeEstimate { c_t_arm, h_p },
        outlier_rows: bad,
    }
}

/// Points on a disc of radius 0.5 m in a random plane; outliers move 5–30 cm along the normal.
pub fn plane(seed: u64, spec: Spec) -> Synthetic<Plane, PlaneEstimate> {
    let mut g = Rng::new(seed);
    let frame = g.pose();
    let normal = frame.rotation * Vector3::z();
    let (mut pts, mut bad) = (Vec::new(), Vec::new());
    for i in 0..spec.n {
        let (r, th) = (
            0.5 * g.next_f64().sqrt(),
            g.uniform(0.0, std::f64::consts::TAU),
        );
        let mut p = frame * Point3::new(r * th.cos(), r * th.sin(), 0.0) + g.gauss3(spec.sigma);
        if g.chance(spec.outliers) {
            p += normal * g.uniform(0.05, 0.3);
            bad.push(i);
        }
        pts.push([p.x, p.y, p.z]);
    }
    let truth = PlaneEstimate {
        normal,
        offset: normal.dot(&frame.translation.vector),
    };
    Synthetic {
        data: Plane::new(pts).expect("finite"),
        truth,
        outlier_rows: bad,
    }
}

/// The radius of the generated sphere: 50 mm, a common calibration sphere.
pub const SPHERE_RADIUS: f64 = 0.05;

/// Points on a cap of aperture `spec.cap_deg` about a random axis of a sphere of radius
/// [`SPHERE_RADIUS`] centred in the 1 m cube, uniform over the cap's area, with noise
/// `spec.sigma` per axis; outliers move 5–20 mm out along the normal (dust, a reflection).
pub fn sphere(seed: u64, spec: Spec) -> Synthetic<Sphere, SphereEstimate> {
    let mut g = Rng::new(seed);
    let center = Vector3::new(
        g.uniform(-0.5, 0.5),
        g.uniform(-0.5, 0.5),
        g.uniform(-0.5, 0.5),
    );
    let frame = g.rotation();
    let min_cos = (0.5 * spec.cap_deg.clamp(0.0, 360.0)).to_radians().cos();
    let (mut pts, mut bad) = (Vec::new(), Vec::new());
    for i in 0..spec.n {
        let cos = g.uniform(min_cos, 1.0);
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let phi = g.uniform(0.0, std::f64::consts::TAU);
        let u = frame * Vector3::new(sin * phi.cos(), sin * phi.sin(), cos);
        let mut p = center + u * SPHERE_RADIUS + g.gauss3(spec.sigma);
        if g.chance(spec.outliers) {
            p += u * g.uniform(0.005, 0.02);
            bad.push(i);
        }
        pts.push([p.x, p.y, p.z]);
    }
    Synthetic {
        data: Sphere::new(pts).expect("finite"),
        truth: SphereEstimate {
            center,
            radius: SPHERE_RADIUS,
        },
        outlier_rows: bad,
    }
}

/// Arm poses of a tool pivoting about a fixed point: the tool pointing down, tilted by up to
/// `spec.max_tilt_deg` about a random horizontal axis and turned by up to ±90° about its own
/// axis; a tip offset of 10–25 cm along the tool and up to 2 cm across, a pivot point in
/// front of the arm. The tip position gets noise `spec.sigma` per axis; outliers are off by
/// 5–30 mm (the tip slipped in the divot).
pub fn pivot(seed: u64, spec: Spec) -> Synthetic<Pivot, PivotEstimate> {
    let mut g = Rng::new(seed);
    let h_p = Vector3::new(
        g.uniform(-0.02, 0.02),
        g.uniform(-0.02, 0.02),
        g.uniform(0.1, 0.25),
    );
    let arm_p = Vector3::new(
        g.uniform(0.3, 0.7),
        g.uniform(-0.3, 0.3),
        g.uniform(0.0, 0.2),
    );
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let (mut poses, mut bad) = (Vec::new(), Vec::new());
    for i in 0..spec.n {
        let phi = g.uniform(0.0, std::f64::consts::TAU);
        let axis = Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0));
        let tilt =
            UnitQuaternion::from_axis_angle(&axis, g.uniform(0.0, spec.max_tilt_deg.to_radians()));
        let spin = UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            g.uniform(-1.0, 1.0) * std::f64::consts::FRAC_PI_2,
        );
        let rotation = tilt * down * spin;
        let mut tip = arm_p + g.gauss3(spec.sigma);
        if g.chance(spec.outliers) {
            tip += g.axis().into_inner() * g.uniform(0.005, 0.03);
            bad.push(i);
        }
        // armTh · h_p = tip: the hand's origin sits at tip − armRh · h_p.
        let t = tip - rotation * h_p;
        poses.push(Isometry3::from_parts(Translation3::from(t), rotation));
    }
    Synthetic {
        data: Pivot::new(poses).expect("finite"),
        truth: PivotEstimate { h_p, arm_p },
        outlier_rows: bad,
    }
}
