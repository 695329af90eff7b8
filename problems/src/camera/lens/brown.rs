//! OpenCV's pinhole models (Brown–Conrady): the point on the plane `z = 1`, `x' = x/z`,
//! `y' = y/z`, `r² = x'² + y'²`, bent by radial, tangential and thin-prism terms in OpenCV's
//! `distCoeffs` order `k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4`:
//!
//! `x'' = x' ρ + 2 p1 x'y' + p2 (r² + 2x'²) + s1 r² + s2 r⁴`,
//! `y'' = y' ρ + p1 (r² + 2y'²) + 2 p2 x'y' + s3 r² + s4 r⁴`,
//! `ρ = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)`.
//!
//! Each model is a prefix of that list (the absent terms zero): [`OpenCv`] the first 5,
//! [`Rational`] 8, [`RationalThinPrism`] all 12. Points must be in front (`z > 0`).

use super::Lens;
use nlls_solvers::Scalar;

/// OpenCV's default model: `k1 k2 p1 p2 k3` (`cv2.calibrateCamera`, flags 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OpenCv;

/// OpenCV's `CALIB_RATIONAL_MODEL`: `k1 k2 p1 p2 k3 k4 k5 k6`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rational;

/// OpenCV's `CALIB_RATIONAL_MODEL | CALIB_THIN_PRISM_MODEL`: the rational terms, then
/// `s1 s2 s3 s4`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RationalThinPrism;

const NAMES: [&str; 12] = [
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4",
];
const ZEROS: [f64; 12] = [0.0; 12];

/// `(x'', y'')` of `(x', y')` with the first `d.len()` (5, 8 or 12) terms.
#[inline(always)]
fn distort<D: Scalar>(d: &[D], x: D, y: D) -> [D; 2] {
    let (k1, k2, p1, p2, k3) = (d[0], d[1], d[2], d[3], d[4]);
    let r2 = x * x + y * y;
    let mut radial = r2 * (r2 * (r2 * k3 + k2) + k1) + 1.0;
    if d.len() >= 8 {
        // By the reciprocal: `map_jacobian` needs it for every quotient, and the same
        // expression here is then computed once where both are inlined.
        radial *= (r2 * (r2 * (r2 * d[7] + d[6]) + d[5]) + 1.0).recip();
    }
    let xy2 = x * y * 2.0;
    let mut out = [
        x * radial + p1 * xy2 + p2 * (r2 + x * x * 2.0),
        y * radial + p1 * (r2 + y * y * 2.0) + p2 * xy2,
    ];
    if d.len() >= 12 {
        out[0] += r2 * (d[8] + d[9] * r2);
        out[1] += r2 * (d[10] + d[11] * r2);
    }
    out
}

#[inline(always)]
fn map<D: Scalar>(d: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
    if c_p[2].re().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let iz = c_p[2].recip();
    let m = distort(d, c_p[0] * iz, c_p[1] * iz);
    (m[0].re().is_finite() && m[1].re().is_finite()).then_some(m)
}

/// `map` with `∂m/∂d` (2 × n) and `∂m/∂c_p` (2 × 3).
#[inline(always)]
fn map_jacobian(d: &[f64], c_p: [f64; 3], dd: &mut [f64], dp: &mut [f64; 6]) -> Option<[f64; 2]> {
    let n = d.len();
    if !(c_p[2] > 0.0) {
        return None;
    }
    let iz = 1.0 / c_p[2];
    let (x, y) = (c_p[0] * iz, c_p[1] * iz);
    let mut full = ZEROS;
    full[..n].copy_from_slice(d);
    let [k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4] = full;
    let r2 = x * x + y * y;
    let (r4, r6) = (r2 * r2, r2 * r2 * r2);
    // `distort`'s expressions, so that both compute them once (one division for every
    // quotient of the rational terms; absent terms: den = 1).
    let num = r2 * (r2 * (r2 * k3 + k2) + k1) + 1.0;
    let iden = if n >= 8 {
        (r2 * (r2 * (r2 * k6 + k5) + k4) + 1.0).recip()
    } else {
        1.0
    };
    let radial = num * iden;
    let xy2 = 2.0 * x * y;
    // The point itself as `map` computes it, so that a linearization's residual is the
    // evaluation's to the bit.
    let m = distort(d, x, y);
    // ∂m/∂d over the full list, then the model's prefix.
    let (ax, ay) = (x * iden, y * iden);
    let (bx, by) = (-ax * radial, -ay * radial);
    let gx = [
        ax * r2,
        ax * r4,
        xy2,
        r2 + 2.0 * x * x,
        ax * r6,
        bx * r2,
        bx * r4,
        bx * r6,
        r2,
        r4,
        0.0,
        0.0,
    ];
    let gy = [
        ay * r2,
        ay * r4,
        r2 + 2.0 * y * y,
        xy2,
        ay * r6,
        by * r2,
        by * r4,
        by * r6,
        0.0,
        0.0,
        r2,
        r4,
    ];
    dd[..n].copy_from_slice(&gx[..n]);
    dd[n..2 * n].copy_from_slice(&gy[..n]);
    // ∂m/∂(x', y'), with g = ∂ρ/∂r².
    let dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
    let dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2);
    let g = (dnum - radial * dden) * iden;
    let (px, py) = (s1 + 2.0 * s2 * r2, s3 + 2.0 * s4 * r2);
    let dxx = radial + 2.0 * x * x * g + 2.0 * p1 * y + 6.0 * p2 * x + 2.0 * x * px;
    let dxy = 2.0 * x * y * g + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * y * px;
    let dyx = 2.0 * x * y * g + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * x * py;
    let dyy = radial + 2.0 * y * y * g + 6.0 * p1 * y + 2.0 * p2 * x + 2.0 * y * py;
    // ∂(x', y')/∂c_p = [[1/z, 0, −x'/z], [0, 1/z, −y'/z]].
    *dp = [
        dxx * iz,
        dxy * iz,
        -(dxx * x + dxy * y) * iz,
        dyx * iz,
        dyy * iz,
        -(dyx * x + dyy * y) * iz,
    ];
    (m[0].is_finite() && m[1].is_finite()).then_some(m)
}

/// The ray of `m` by fixed-point iteration on `(x', y')` (OpenCV's `undistortPoints`), checked
/// by mapping back: `None` where it does not converge (beyond where the polynomial folds).
fn unmap(d: &[f64], m: [f64; 2]) -> Option<[f64; 3]> {
    let (mut x, mut y) = (m[0], m[1]);
    for _ in 0..200 {
        let f = distort(d, x, y);
        let (ex, ey) = (f[0] - m[0], f[1] - m[1]);
        // Newton on the 2 × 2 Jacobian converges where the fixed point is slow (strong k4..k6).
        let (mut dd, mut dp) = ([0.0; 24], [0.0; 6]);
        map_jacobian(d, [x, y, 1.0], &mut dd[..2 * d.len()], &mut dp)?;
        let (a, b, c, e) = (dp[0], dp[1], dp[3], dp[4]);
        let det = a * e - b * c;
        if !(det.abs() > 1e-300) {
            return None;
        }
        let sx = (e * ex - b * ey) / det;
        let sy = (a * ey - c * ex) / det;
        x -= sx;
        y -= sy;
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        if sx.abs() + sy.abs() < 1e-15 * (1.0 + x.abs() + y.abs()) {
            break;
        }
    }
    let back = distort(d, x, y);
    let err = (back[0] - m[0]).hypot(back[1] - m[1]);
    let norm = (x * x + y * y + 1.0).sqrt();
    (err < 1e-12 * (1.0 + m[0].abs() + m[1].abs())).then_some([x / norm, y / norm, 1.0 / norm])
}

macro_rules! brown_lens {
    ($t:ty, $name:literal, $n:literal) => {
        impl Lens for $t {
            const NAME: &'static str = $name;
            const DISTORTION: &'static [&'static str] = {
                let (head, _) = NAMES.split_at($n);
                head
            };
            const ZERO: &'static [f64] = {
                let (head, _) = ZEROS.split_at($n);
                head
            };
            #[inline(always)]
            fn map<D: Scalar>(d: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
                map(&d[..$n], c_p)
            }
            #[inline(always)]
            fn map_jacobian(
                d: &[f64],
                c_p: [f64; 3],
                dd: &mut [f64],
                dp: &mut [f64; 6],
            ) -> Option<[f64; 2]> {
                map_jacobian(&d[..$n], c_p, dd, dp)
            }
            fn unmap(d: &[f64], m: [f64; 2]) -> Option<[f64; 3]> {
                unmap(&d[..$n], m)
            }
        }
    };
}

brown_lens!(OpenCv, "opencv", 5);
brown_lens!(Rational, "rational", 8);
brown_lens!(RationalThinPrism, "rational-thin-prism", 12);
