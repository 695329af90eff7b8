//! Rotations for residuals written with dual numbers: the angle-axis exponential (Rodrigues)
//! and unit quaternions, exact in their derivatives at the zero rotation.
//!
//! **The trap.** nalgebra's `Rotation3::new(ω)` and `UnitQuaternion::from_scaled_axis(ω)`
//! return the identity when the angle is exactly zero (and the quaternion also below ε),
//! dropping the dual parts: at `ω = 0`, where a solver linearizes an angle-axis update, the
//! Jacobian they give is all zeros. These functions branch on the value of `θ²` alone and use
//! the series in `θ²` near zero, so the derivative survives.
//!
//! ```
//! use nlls_solvers::num_dual::{DualNum, DualSVec64};
//! use nlls_solvers::rotation::angle_axis_rotate;
//! // d(R(ω) p)/dω at ω = 0 is −[p]×.
//! let w: [DualSVec64<3>; 3] = std::array::from_fn(|i| DualSVec64::from_re(0.0).derivative(i));
//! let p = [1.0, 2.0, 3.0].map(DualSVec64::<3>::from_re);
//! let rp = angle_axis_rotate(&w, &p);
//! let d = rp[0].eps.unwrap_generic(nalgebra::Const::<3>, nalgebra::U1);
//! assert_eq!([d[0], d[1], d[2]], [0.0, 3.0, -2.0]);
//! ```

use crate::Scalar;

/// `θ²` below which the series are used (their next terms are below 1e-22).
const SERIES_BELOW: f64 = 1e-6;

/// `sin θ / θ` and `(1 − cos θ) / θ²` as functions of `θ²`.
#[inline]
fn rodrigues_coefficients<D: Scalar>(t2: D) -> (D, D) {
    if t2.re() < SERIES_BELOW {
        (
            -t2 / 6.0 + t2 * t2 / 120.0 + 1.0,
            -t2 / 24.0 + t2 * t2 / 720.0 + 0.5,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        (s / t, (-c + 1.0) / t2)
    }
}

#[inline]
fn cross<D: Scalar>(a: &[D; 3], b: &[D; 3]) -> [D; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `exp([ω]×) p`: rotates `p` by the angle-axis vector `ω` (angle `‖ω‖`, radians).
#[inline]
pub fn angle_axis_rotate<D: Scalar>(w: &[D; 3], p: &[D; 3]) -> [D; 3] {
    let t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let (a, b) = rodrigues_coefficients(t2);
    let wp = cross(w, p);
    let wwp = cross(w, &wp);
    std::array::from_fn(|i| p[i] + wp[i] * a + wwp[i] * b)
}

/// `exp([ω]×)` as a row-major 3 × 3 matrix.
#[inline]
pub fn angle_axis_to_matrix<D: Scalar>(w: &[D; 3]) -> [D; 9] {
    let t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let (a, b) = rodrigues_coefficients(t2);
    let zero = D::from(0.0);
    let k = [zero, -w[2], w[1], w[2], zero, -w[0], -w[1], w[0], zero];
    std::array::from_fn(|idx| {
        let (i, j) = (idx / 3, idx % 3);
        let k2: D = (0..3).fold(zero, |s, m| s + k[i * 3 + m] * k[m * 3 + j]);
        let id = if i == j { D::from(1.0) } else { zero };
        id + k[idx] * a + k2 * b
    })
}

/// `q p q*`: rotates `p` by the unit quaternion `q = (w, x, y, z)` (scalar first; not
/// normalized here).
#[inline]
pub fn quaternion_rotate<D: Scalar>(q: &[D; 4], p: &[D; 3]) -> [D; 3] {
    let u = [q[1], q[2], q[3]];
    // p + 2w (u × p) + 2 u × (u × p)
    let up = cross(&u, p);
    let uup = cross(&u, &up);
    std::array::from_fn(|i| p[i] + (up[i] * q[0] + uup[i]) * 2.0)
}

/// The unit quaternion `(w, x, y, z)` of the angle-axis vector `ω`.
#[inline]
pub fn angle_axis_to_quaternion<D: Scalar>(w: &[D; 3]) -> [D; 4] {
    let t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    // cos(θ/2) and sin(θ/2)/θ as functions of θ².
    let (c, s) = if t2.re() < SERIES_BELOW {
        (
            -t2 / 8.0 + t2 * t2 / 384.0 + 1.0,
            -t2 / 48.0 + t2 * t2 / 3840.0 + 0.5,
        )
    } else {
        let t = t2.sqrt();
        let (sh, ch) = (t * 0.5).sin_cos();
        (ch, sh / t)
    };
    [c, w[0] * s, w[1] * s, w[2] * s]
}
