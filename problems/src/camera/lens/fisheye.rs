//! OpenCV's fisheye model (Kannala–Brandt, `cv2.fisheye`): the angle `θ` of `c_p` from the
//! optical axis is distorted, `θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`, and the point lands
//! at distance `θ_d` from the centre in its own direction: `m = θ_d (x, y) / r`, `r = √(x² + y²)`.
//!
//! `θ = atan2(r, z)`, so a point behind the image plane (`z ≤ 0`, θ ≥ 90°) still has an image,
//! up to straight back (θ = π); OpenCV computes `θ = atan(r / z)` and mirrors those points, so
//! the two agree below 90°. On the axis (`r → 0`) `m → (x, y)/z`.

use super::Lens;
use nlls_solvers::Scalar;

/// Kannala–Brandt with four terms: `k1 k2 k3 k4`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fisheye;

/// Below this `r / |c_p|` the point is on the axis: the pinhole limit, first order.
const ON_AXIS: f64 = 1e-9;

/// `θ_d / θ` at `θ² = t`.
#[inline(always)]
fn poly<D: Scalar>(d: &[D], t: D) -> D {
    t * (t * (t * (t * d[3] + d[2]) + d[1]) + d[0]) + 1.0
}

impl Lens for Fisheye {
    const NAME: &'static str = "fisheye";
    const DISTORTION: &'static [&'static str] = &["k1", "k2", "k3", "k4"];
    const ZERO: &'static [f64] = &[0.0; 4];

    #[inline(always)]
    fn map<D: Scalar>(d: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
        let [x, y, z] = c_p;
        let r2 = x * x + y * y;
        let norm2 = r2 + z * z;
        if !(norm2.re() > 0.0 && norm2.re().is_finite()) {
            return None;
        }
        if r2.re() <= ON_AXIS * ON_AXIS * norm2.re() {
            // The limit of θ_d / r: 1 / z, in front only.
            if !(z.re() > 0.0) {
                return None;
            }
            let iz = z.recip();
            return Some([x * iz, y * iz]);
        }
        let r = r2.sqrt();
        let theta = r.atan2(z);
        if !(theta.re() < std::f64::consts::PI) {
            return None;
        }
        let s = theta * poly(d, theta * theta) / r;
        Some([x * s, y * s])
    }

    #[inline]
    fn map_jacobian(
        d: &[f64],
        c_p: [f64; 3],
        dd: &mut [f64],
        dp: &mut [f64; 6],
    ) -> Option<[f64; 2]> {
        let [x, y, z] = c_p;
        let r2 = x * x + y * y;
        let norm2 = r2 + z * z;
        if !(norm2 > 0.0 && norm2.is_finite()) {
            return None;
        }
        if r2 <= ON_AXIS * ON_AXIS * norm2 {
            if !(z > 0.0) {
                return None;
            }
            let iz = 1.0 / z;
            dd[..8].fill(0.0);
            *dp = [iz, 0.0, -x * iz * iz, 0.0, iz, -y * iz * iz];
            return Some([x * iz, y * iz]);
        }
        let r = r2.sqrt();
        let theta = r.atan2(z);
        if !(theta < std::f64::consts::PI) {
            return None;
        }
        let t2 = theta * theta;
        let theta_d = theta * poly(d, t2);
        let s = theta_d / r;
        // ∂θ_d/∂θ, and θ's partials: ∂θ/∂r = z/|c_p|², ∂θ/∂z = −r/|c_p|².
        let dtheta_d =
            1.0 + t2 * (3.0 * d[0] + t2 * (5.0 * d[1] + t2 * (7.0 * d[2] + t2 * 9.0 * d[3])));
        let (th_r, th_z) = (z / norm2, -r / norm2);
        // s = θ_d / r: ∂s/∂r = (θ_d' θ_r r − θ_d) / r², ∂s/∂z = θ_d' θ_z / r.
        let s_r = (dtheta_d * th_r * r - theta_d) / r2;
        let s_z = dtheta_d * th_z / r;
        let (ux, uy) = (x / r, y / r);
        *dp = [
            s + x * s_r * ux,
            x * s_r * uy,
            x * s_z,
            y * s_r * ux,
            s + y * s_r * uy,
            y * s_z,
        ];
        // ∂m/∂k_i = θ^(2i+3) (x, y) / r.
        let mut p = theta * t2 / r;
        for i in 0..4 {
            dd[i] = x * p;
            dd[4 + i] = y * p;
            p *= t2;
        }
        Some([x * s, y * s])
    }

    /// θ from `θ_d = |m|` by Newton's method on the polynomial (from θ = θ_d), refused where
    /// `θ_d(θ)` is not increasing on the way or θ would reach π.
    fn unmap(d: &[f64], m: [f64; 2]) -> Option<[f64; 3]> {
        let theta_d = m[0].hypot(m[1]);
        if !theta_d.is_finite() {
            return None;
        }
        if theta_d < 1e-300 {
            return Some([0.0, 0.0, 1.0]);
        }
        let mut theta = theta_d.min(3.0);
        for _ in 0..100 {
            let t2 = theta * theta;
            let f = theta * poly(d, t2) - theta_d;
            let df =
                1.0 + t2 * (3.0 * d[0] + t2 * (5.0 * d[1] + t2 * (7.0 * d[2] + t2 * 9.0 * d[3])));
            if !(df > 0.0) {
                return None;
            }
            let step = f / df;
            theta -= step;
            if !(theta.is_finite() && theta > 0.0) {
                return None;
            }
            if step.abs() < 1e-15 * (1.0 + theta) {
                break;
            }
        }
        if !(theta < std::f64::consts::PI) {
            return None;
        }
        let back = theta * poly(d, theta * theta);
        if (back - theta_d).abs() > 1e-12 * (1.0 + theta_d) {
            return None;
        }
        let (s, c) = theta.sin_cos();
        Some([s * m[0] / theta_d, s * m[1] / theta_d, c])
    }
}
