//! Seeded sampling, public through [`crate::synth`] and [`crate::plan`]: the generator of the
//! synthetic data ([`Rng`], what to make: [`Spec`], the data with its truth: [`Synthetic`]),
//! and candidate measurements drawn around the data so far (`nlls plan --sample`).
//!
//! The same seed always gives the same data (SplitMix64, Box-Muller), on every machine. Each
//! module makes its own data (`Sphere::synthetic`), with the distributions of
//! `shared/bench/make_datasets.py`; gross outliers replace a chosen fraction of the rows.

use crate::FitError;
use crate::io::DataError;
use nalgebra::{Isometry3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};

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

/// A deterministic random generator (SplitMix64).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// The generator of `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    pub fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next_f64()
    }
    /// Standard normal.
    pub fn gauss(&mut self) -> f64 {
        let u = self.next_f64().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.next_f64()).cos()
    }
    /// A normal 3-vector with standard deviation `sigma` per axis.
    pub fn gauss3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * sigma
    }
    /// A uniformly distributed rotation.
    pub fn rotation(&mut self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(Quaternion::new(
            self.gauss(),
            self.gauss(),
            self.gauss(),
            self.gauss(),
        ))
    }
    /// A random unit axis.
    pub fn axis(&mut self) -> Unit<Vector3<f64>> {
        Unit::new_normalize(self.gauss3(1.0))
    }
    /// A pose with a uniform rotation and translation in [−1, 1]³.
    pub fn pose(&mut self) -> Isometry3<f64> {
        let t = Translation3::new(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        );
        Isometry3::from_parts(t, self.rotation())
    }
    /// Whether a row becomes an outlier, with probability `p`.
    pub(crate) fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.next_f64() < p
    }
}

/// `n` poses drawn from the range `poses` span, widened by `margin` (a fraction): positions
/// uniform in their bounding box grown by `margin` of its extent on each side; orientations
/// on the arc between two of the given ones (chosen at random, the arc extended by `margin` at
/// both ends), then tilted about a random axis by up to `margin · 90°`, so that data with a
/// single orientation still yields new ones. Seeded: the same seed gives the same poses.
pub fn sample_poses(
    poses: &[Isometry3<f64>],
    n: usize,
    margin: f64,
    seed: u64,
) -> Result<Vec<Isometry3<f64>>, FitError> {
    check_sampling(poses.len(), margin)?;
    let t: Vec<[f64; 3]> = poses.iter().map(|p| p.translation.vector.into()).collect();
    let (lo, hi) = widened_box(&t, margin);
    let mut g = Rng::new(seed);
    Ok((0..n)
        .map(|_| {
            let pos = Translation3::new(
                g.uniform(lo[0], hi[0]),
                g.uniform(lo[1], hi[1]),
                g.uniform(lo[2], hi[2]),
            );
            let a = poses[(g.next_f64() * poses.len() as f64) as usize % poses.len()].rotation;
            let b = poses[(g.next_f64() * poses.len() as f64) as usize % poses.len()].rotation;
            let s = g.uniform(-margin, 1.0 + margin);
            // slerp outside [0, 1] extrapolates along the same great circle.
            let arc = a * UnitQuaternion::from_scaled_axis((a.inverse() * b).scaled_axis() * s);
            let tilt = UnitQuaternion::from_axis_angle(
                &g.axis(),
                g.uniform(0.0, margin * std::f64::consts::FRAC_PI_2),
            );
            Isometry3::from_parts(pos, arc * tilt)
        })
        .collect())
}

/// `n` points uniform in the bounding box of `points` grown by `margin` of its extent on each
/// side (a flat box, as for points on a plane, stays flat but for the margin of the largest
/// extent, so that candidates can leave a line). Seeded.
pub fn sample_points(
    points: &[[f64; 3]],
    n: usize,
    margin: f64,
    seed: u64,
) -> Result<Vec<[f64; 3]>, FitError> {
    check_sampling(points.len(), margin)?;
    let (lo, hi) = widened_box(points, margin);
    let mut g = Rng::new(seed);
    Ok((0..n)
        .map(|_| std::array::from_fn(|k| g.uniform(lo[k], hi[k])))
        .collect())
}

pub(crate) fn check_sampling(len: usize, margin: f64) -> Result<(), FitError> {
    if len == 0 {
        return Err(FitError::Data(DataError::new(
            "no measurements to sample candidates around",
        )));
    }
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(FitError::Data(DataError::new(format!(
            "the sampling margin must be a finite fraction ≥ 0, got {margin}"
        ))));
    }
    Ok(())
}

/// The bounding box grown by `margin` of each extent, and every axis by at least `margin` of
/// the largest extent (so a degenerate box, all points on a line, still has width).
pub(crate) fn widened_box(points: &[[f64; 3]], margin: f64) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let largest = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    for k in 0..3 {
        let grow = (margin * (hi[k] - lo[k])).max(margin * largest);
        lo[k] -= grow;
        hi[k] += grow;
    }
    (lo, hi)
}
