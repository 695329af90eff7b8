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

/// Points of any dimension, row by row: what a module of points plans over (3-D for a sphere,
/// 2-D for a circle).
///
/// ```
/// use nlls_problems::module::PointRows;
/// let p = PointRows::from_rows(&[[1.0, 2.0], [3.0, 4.0]]);
/// assert_eq!((p.dim(), p.len()), (2, 2));
/// assert_eq!(p.to_rows::<2>().unwrap()[1], [3.0, 4.0]);
/// assert!(p.to_rows::<3>().is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PointRows {
    dim: usize,
    coords: Vec<f64>,
}

impl PointRows {
    /// The points of `rows`.
    pub fn from_rows<const N: usize>(rows: &[[f64; N]]) -> Self {
        Self {
            dim: N,
            coords: rows.iter().flatten().copied().collect(),
        }
    }
    /// The points of `dim` coordinates each in `coords`, row by row.
    pub(crate) fn from_flat(dim: usize, coords: Vec<f64>) -> Self {
        debug_assert!(dim > 0 && coords.len().is_multiple_of(dim));
        Self { dim, coords }
    }
    /// The points of `dim` coordinates each in `coords`, row by row, or an error when `dim` is
    /// 0 or does not divide the coordinates' count.
    pub fn try_from_flat(dim: usize, coords: Vec<f64>) -> Result<Self, DataError> {
        if dim == 0 || !coords.len().is_multiple_of(dim) {
            return Err(DataError::new(format!(
                "{} coordinates are not whole points of {dim}",
                coords.len()
            )));
        }
        Ok(Self { dim, coords })
    }
    /// Coordinates per point.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Points.
    pub fn len(&self) -> usize {
        self.coords.len() / self.dim.max(1)
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.coords.is_empty()
    }
    /// Point `i` (panics beyond [`Self::len`], as indexing does).
    pub fn row(&self, i: usize) -> &[f64] {
        &self.coords[i * self.dim..(i + 1) * self.dim]
    }
    /// The points, each a slice of [`Self::dim`] coordinates.
    pub fn iter(&self) -> std::slice::ChunksExact<'_, f64> {
        self.coords.chunks_exact(self.dim.max(1))
    }
    /// The points as arrays of `N`, or an error naming both dimensions.
    pub fn to_rows<const N: usize>(&self) -> Result<Vec<[f64; N]>, DataError> {
        if self.dim != N && !self.is_empty() {
            return Err(DataError::new(format!(
                "points of {} coordinates where {N} are needed (shape (n, {N}))",
                self.dim
            )));
        }
        Ok(self.iter().map(|p| std::array::from_fn(|k| p[k])).collect())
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
    let (lo, hi) = widened_box(t.iter().map(|p| p.as_slice()), 3, margin);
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

/// `n` points of any dimension uniform in the bounding box of `points` grown by `margin` of its
/// extent on each side (a flat box, as for points on a plane, stays flat but for the margin of
/// the largest extent, so that candidates can leave a line). Seeded.
pub fn sample_points<const N: usize>(
    points: &[[f64; N]],
    n: usize,
    margin: f64,
    seed: u64,
) -> Result<Vec<[f64; N]>, FitError> {
    sample_point_rows(&PointRows::from_rows(points), n, margin, seed)?
        .to_rows()
        .map_err(FitError::Data)
}

/// [`sample_points`] over points of a dimension known at run time.
pub(crate) fn sample_point_rows(
    points: &PointRows,
    n: usize,
    margin: f64,
    seed: u64,
) -> Result<PointRows, FitError> {
    check_sampling(points.len(), margin)?;
    let (lo, hi) = widened_box(points.iter(), points.dim(), margin);
    let mut g = Rng::new(seed);
    let dim = points.dim();
    let mut rows = Vec::with_capacity(n * dim);
    for _ in 0..n {
        rows.extend((0..dim).map(|k| g.uniform(lo[k], hi[k])));
    }
    Ok(PointRows::from_flat(dim, rows))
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

/// The bounding box of points of `dim` coordinates grown by `margin` of each extent, and every
/// axis by at least `margin` of the largest extent (so a degenerate box, all points on a line,
/// still has width).
pub(crate) fn widened_box<'a>(
    points: impl Iterator<Item = &'a [f64]>,
    dim: usize,
    margin: f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for p in points {
        for k in 0..dim {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let largest = (0..dim).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    for k in 0..dim {
        let grow = (margin * (hi[k] - lo[k])).max(margin * largest);
        lo[k] -= grow;
        hi[k] += grow;
    }
    (lo, hi)
}
