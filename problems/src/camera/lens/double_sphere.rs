//! The double-sphere model (Usenko, Demmel, Cremers 2018): the point is projected onto a unit
//! sphere, then onto a second sphere shifted by `ξ` along the axis, then by a pinhole shifted
//! by `α/(1 − α)`:
//!
//! `d1 = |c_p|`, `k = ξ d1 + z`, `d2 = √(x² + y² + k²)`, `m = (x, y) / (α d2 + (1 − α) k)`.
//!
//! It represents points with `z > −w2 d1`, `w1 = α/(1 − α)` for α ≤ 0.5 and `(1 − α)/α`
//! otherwise, `w2 = (w1 + ξ)/√(2 w1 ξ + ξ² + 1)` (Basalt's `DoubleSphereCamera`); α ∈ [0, 1].

use super::{Lens, maps_back, over_denominator};
use nlls_solvers::Scalar;

/// The double-sphere model: `xi alpha`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DoubleSphere;

/// `w2`: the model represents points with `z > −w2 |c_p|`.
fn w2(xi: f64, alpha: f64) -> f64 {
    let w1 = if alpha <= 0.5 {
        alpha / (1.0 - alpha)
    } else {
        (1.0 - alpha) / alpha
    };
    (w1 + xi) / (2.0 * w1 * xi + xi * xi + 1.0).sqrt()
}

/// The largest angle from the axis the model represents (radians), for `d = [ξ, α]`.
pub(super) fn max_angle(d: &[f64]) -> f64 {
    // z = −w2 |c_p| is the cone at angle acos(−w2).
    (-w2(d[0], d[1])).clamp(-1.0, 1.0).acos()
}

fn in_domain(xi: f64, alpha: f64, z: f64, d1: f64) -> bool {
    (0.0..=1.0).contains(&alpha) && xi.is_finite() && z > -w2(xi, alpha) * d1
}

impl Lens for DoubleSphere {
    const NAME: &'static str = "double-sphere";
    const DISTORTION: &'static [&'static str] = &["xi", "alpha"];
    const ZERO: &'static [f64] = &[0.0, 0.5];

    #[inline(always)]
    fn map<D: Scalar>(d: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
        let [x, y, z] = c_p;
        let (xi, alpha) = (d[0], d[1]);
        let r2 = x * x + y * y;
        let d1 = (r2 + z * z).sqrt();
        if !in_domain(xi.re(), alpha.re(), z.re(), d1.re()) {
            return None;
        }
        let k = xi * d1 + z;
        let d2 = (r2 + k * k).sqrt();
        let den = alpha * d2 + (-alpha + 1.0) * k;
        if !(den.re() > 0.0) {
            return None;
        }
        let inv = den.recip();
        Some([x * inv, y * inv])
    }

    #[inline]
    fn map_jacobian(
        d: &[f64],
        c_p: [f64; 3],
        dd: &mut [f64],
        dp: &mut [f64; 6],
    ) -> Option<[f64; 2]> {
        let [x, y, z] = c_p;
        let (xi, alpha) = (d[0], d[1]);
        let r2 = x * x + y * y;
        let d1 = (r2 + z * z).sqrt();
        if !in_domain(xi, alpha, z, d1) {
            return None;
        }
        let k = xi * d1 + z;
        let d2 = (r2 + k * k).sqrt();
        let den = alpha * d2 + (1.0 - alpha) * k;
        // ∂den/∂ξ = d1 (α k/d2 + 1 − α), ∂den/∂α = d2 − k.
        let den_d = [d1 * (alpha * k / d2 + 1.0 - alpha), d2 - k];
        // k's partials: ξ c_p / d1 + e_z; d2's: (x, y, 0)/d2 + k ∂k / d2.
        let k_p = [xi * x / d1, xi * y / d1, xi * z / d1 + 1.0];
        let own = [x, y, 0.0];
        let den_p: [f64; 3] =
            std::array::from_fn(|i| alpha * (own[i] + k * k_p[i]) / d2 + (1.0 - alpha) * k_p[i]);
        over_denominator([x, y], den, den_d, den_p, dd, dp)
    }

    /// Usenko et al.'s closed-form inverse.
    fn unmap(d: &[f64], m: [f64; 2]) -> Option<[f64; 3]> {
        let (xi, alpha) = (d[0], d[1]);
        let r2 = m[0] * m[0] + m[1] * m[1];
        if !((0.0..=1.0).contains(&alpha) && r2.is_finite()) {
            return None;
        }
        let disc = 1.0 - (2.0 * alpha - 1.0) * r2;
        if !(disc >= 0.0) {
            return None;
        }
        let mz = (1.0 - alpha * alpha * r2) / (alpha * disc.sqrt() + 1.0 - alpha);
        let inner = mz * mz + (1.0 - xi * xi) * r2;
        if !(inner >= 0.0) {
            return None;
        }
        let s = (mz * xi + inner.sqrt()) / (mz * mz + r2);
        let ray = [s * m[0], s * m[1], s * mz - xi];
        let norm = (ray[0] * ray[0] + ray[1] * ray[1] + ray[2] * ray[2]).sqrt();
        // Only rays the forward map takes back to m (the other root lies outside the view).
        maps_back::<Self>(d, m, ray.map(|v| v / norm))
    }
}
