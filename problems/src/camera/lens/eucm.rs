//! The extended unified camera model (Khomutenko, Garcia, Martinet 2016): a unified
//! (sphere-then-pinhole) model whose sphere is an ellipsoid of shape `β`:
//!
//! `ρ = √(β (x² + y²) + z²)`, `m = (x, y) / (α ρ + (1 − α) z)`.
//!
//! It represents points with `z > −w ρ`, `w = α/(1 − α)` for α ≤ 0.5 and `(1 − α)/α`
//! otherwise (Basalt's `ExtendedUnifiedCamera`); α ∈ [0, 1], β > 0. With β = 1 it is the
//! unified model (Mei, Geyer) of `ξ = α/(1 − α)`.

use super::{Lens, maps_back, over_denominator};
use nlls_solvers::Scalar;

/// The extended unified model: `alpha beta`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Eucm;

fn w(alpha: f64) -> f64 {
    if alpha <= 0.5 {
        alpha / (1.0 - alpha)
    } else {
        (1.0 - alpha) / alpha
    }
}

/// The largest angle from the axis the model represents (radians), for `d = [α, β]`.
pub(super) fn max_angle(d: &[f64]) -> f64 {
    // z = −w ρ with ρ² = β sin²θ + cos²θ (unit ray): tan θ = −√(1 − w²)/(w √β) past 90°.
    let (w, beta) = (w(d[0]), d[1]);
    if !(beta > 0.0) || w >= 1.0 {
        return std::f64::consts::PI;
    }
    std::f64::consts::PI - ((1.0 - w * w).sqrt()).atan2(w * beta.sqrt())
}

fn in_domain(alpha: f64, beta: f64, z: f64, rho: f64) -> bool {
    (0.0..=1.0).contains(&alpha) && beta > 0.0 && z > -w(alpha) * rho
}

impl Lens for Eucm {
    const NAME: &'static str = "eucm";
    const DISTORTION: &'static [&'static str] = &["alpha", "beta"];
    const ZERO: &'static [f64] = &[0.5, 1.0];

    #[inline(always)]
    fn map<D: Scalar>(d: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
        let [x, y, z] = c_p;
        let (alpha, beta) = (d[0], d[1]);
        let rho = (beta * (x * x + y * y) + z * z).sqrt();
        if !in_domain(alpha.re(), beta.re(), z.re(), rho.re()) {
            return None;
        }
        let den = alpha * rho + (-alpha + 1.0) * z;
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
        let (alpha, beta) = (d[0], d[1]);
        let r2 = x * x + y * y;
        let rho = (beta * r2 + z * z).sqrt();
        if !in_domain(alpha, beta, z, rho) {
            return None;
        }
        let den = alpha * rho + (1.0 - alpha) * z;
        // ∂den/∂α = ρ − z, ∂den/∂β = α r²/(2ρ).
        let den_d = [rho - z, alpha * r2 / (2.0 * rho)];
        let den_p = [
            alpha * beta * x / rho,
            alpha * beta * y / rho,
            alpha * z / rho + 1.0 - alpha,
        ];
        over_denominator([x, y], den, den_d, den_p, dd, dp)
    }

    /// Khomutenko et al.'s closed-form inverse.
    fn unmap(d: &[f64], m: [f64; 2]) -> Option<[f64; 3]> {
        let (alpha, beta) = (d[0], d[1]);
        let r2 = m[0] * m[0] + m[1] * m[1];
        if !((0.0..=1.0).contains(&alpha) && beta > 0.0 && r2.is_finite()) {
            return None;
        }
        let disc = 1.0 - (2.0 * alpha - 1.0) * beta * r2;
        if !(disc >= 0.0) {
            return None;
        }
        let mz = (1.0 - beta * alpha * alpha * r2) / (alpha * disc.sqrt() + 1.0 - alpha);
        let norm = (r2 + mz * mz).sqrt();
        maps_back::<Self>(d, m, [m[0] / norm, m[1] / norm, mz / norm])
    }
}
