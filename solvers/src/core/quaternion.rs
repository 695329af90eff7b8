//! Unit quaternions as a manifold, for rotations as users bring them (ROS, Eigen, OpenCV
//! poses): 4 stored numbers `(w, x, y, z)`, 3 degrees of freedom.

use crate::{Manifold, Scalar};

/// The unit quaternions `q = (w, x, y, z)`, scalar first, updated on the right as the
/// lecture's poses are: `q ⊞ δ = q ⊗ exp(δ/2)`, `δ` the rotation vector of the increment in
/// the rotated frame. Retractions re-normalize.
///
/// ```
/// use nlls_solvers::{Manifold, UnitQuaternion};
/// let mut out = [0.0; 4];
/// // A quarter turn about z from the identity.
/// UnitQuaternion.retract(&[1.0, 0.0, 0.0, 0.0], &[0.0, 0.0, std::f64::consts::FRAC_PI_2], &mut out);
/// let h = std::f64::consts::FRAC_1_SQRT_2;
/// assert!((out[0] - h).abs() < 1e-15 && (out[3] - h).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UnitQuaternion;

impl Manifold for UnitQuaternion {
    fn ambient_size(&self) -> usize {
        4
    }
    fn tangent_size(&self) -> usize {
        3
    }
    fn plus<D: Scalar>(&self, x: &[f64], delta: &[D], out: &mut [D]) {
        let w = [delta[0], delta[1], delta[2]];
        let e = crate::core::rotation::angle_axis_to_quaternion(&w);
        // x ⊗ e, Hamilton product with x plain.
        out[0] = e[0] * x[0] - e[1] * x[1] - e[2] * x[2] - e[3] * x[3];
        out[1] = e[1] * x[0] + e[0] * x[1] + e[3] * x[2] - e[2] * x[3];
        out[2] = e[2] * x[0] - e[3] * x[1] + e[0] * x[2] + e[1] * x[3];
        out[3] = e[3] * x[0] + e[2] * x[1] - e[1] * x[2] + e[0] * x[3];
    }
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]) {
        // e = x* ⊗ y, the shorter of ±e.
        let (w0, v0) = (x[0], [-x[1], -x[2], -x[3]]);
        let mut e = [
            y[0] * w0 - y[1] * v0[0] - y[2] * v0[1] - y[3] * v0[2],
            y[1] * w0 + y[0] * v0[0] + y[3] * v0[1] - y[2] * v0[2],
            y[2] * w0 - y[3] * v0[0] + y[0] * v0[1] + y[1] * v0[2],
            y[3] * w0 + y[2] * v0[0] - y[1] * v0[1] + y[0] * v0[2],
        ];
        if e[0].re() < 0.0 {
            e = e.map(|v| -v);
        }
        // δ = 2 atan2(|v|, w) v / |v|, by its series in |v|²/w² near zero (no sqrt at 0).
        let s2 = e[1] * e[1] + e[2] * e[2] + e[3] * e[3];
        let f = if s2.re() < 1e-6 * e[0].re() * e[0].re() {
            let t = s2 / (e[0] * e[0]);
            (-t / 3.0 + t * t / 5.0 + 1.0) * 2.0 / e[0]
        } else {
            let s = s2.sqrt();
            s.atan2(e[0]) * 2.0 / s
        };
        for i in 0..3 {
            out[i] = e[i + 1] * f;
        }
    }
    fn retract(&self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        self.plus(x, delta, out);
        let n = out.iter().map(|v| v * v).sum::<f64>().sqrt();
        out.iter_mut().for_each(|v| *v /= n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_update_composes_on_the_right_and_rotates_by_the_vector() {
        // q = 90° about x; δ = 90° about the rotated frame's z.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let q = [h, h, 0.0, 0.0];
        let mut out = [0.0; 4];
        UnitQuaternion.retract(&q, &[0.0, 0.0, std::f64::consts::FRAC_PI_2], &mut out);
        // (h, h, 0, 0) ⊗ (h, 0, 0, h) = (½, ½, −½, ½).
        for (a, b) in out.iter().zip([0.5, 0.5, -0.5, 0.5]) {
            assert!((a - b).abs() < 1e-15, "{out:?}");
        }
        let mut s = [0.0; 3];
        UnitQuaternion.tangent_scale(&q, &mut s);
        assert_eq!(s, [1.0; 3]);
    }
}
