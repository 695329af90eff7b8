//! The Snavely (Bundler) camera of the BAL files, as a residual block over one camera and one
//! point.
//!
//! Camera `[ω (angle-axis, 3), t (3), f, k1, k2]`, point `X` (3): `P = R(ω)·X + t`,
//! `p = −P / P_z` (the camera looks down its −Z axis, so a point in front has `P_z < 0`),
//! `r(p) = 1 + k1‖p‖² + k2‖p‖⁴`, predicted pixel `f · r(p) · p`, residual = predicted − observed.
//!
//! The projection is defined for every `P_z ≠ 0`, and evaluated as Ceres' bundle adjuster
//! evaluates it on both sides of the camera: the published BAL files have points behind their
//! cameras at the start values (31 in the first Ladybug file), and a solve's early iterates
//! may put more there. Only `P_z = 0` (or a non-finite `P_z`) is outside the model's domain.

use nlls_solvers::rotation::angle_axis_rotate;
use nlls_solvers::{Cost, EvalError, PlusJacobians, Residual, Scalar};

/// Parameters per camera: angle-axis (3), translation (3), focal length, k1, k2.
pub const CAMERA_SIZE: usize = 9;
/// Parameters per point.
pub const POINT_SIZE: usize = 3;

/// The error of a point on the camera's plane `P_z = 0` (or of a non-finite `P_z`), where
/// the projection `−P/P_z` divides by zero.
fn on_the_camera_plane() -> EvalError {
    EvalError::OutOfDomain {
        block: 0,
        reason: "the point lies on the camera's plane (P_z = 0): its projection −P/P_z is not \
                 defined"
            .into(),
    }
}

/// `P_z` of `point` in the coordinates of `camera` (`P = R(ω)·X + t`; < 0 in front).
pub(crate) fn depth(camera: &[f64; CAMERA_SIZE], point: &[f64; POINT_SIZE]) -> f64 {
    let c = camera;
    angle_axis_rotate(&[c[0], c[1], c[2]], point)[2] + c[5]
}

/// Whether `P_z` can be divided by: nonzero and finite (NaN fails both tests).
#[inline(always)]
fn projectable(pz: f64) -> bool {
    pz != 0.0 && pz.is_finite()
}

/// The reprojection residual of one observation, generic over [`Scalar`] for dual numbers:
/// blocks `[camera, point]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnavelyReprojection {
    /// The observed pixel (x, y), origin at the image centre, y up.
    pub observed: [f64; 2],
}

impl Residual for SnavelyReprojection {
    #[inline(always)]
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (cam, x) = (b[0], b[1]);
        let rx = angle_axis_rotate(&[cam[0], cam[1], cam[2]], &[x[0], x[1], x[2]]);
        let p: [D; 3] = std::array::from_fn(|i| rx[i] + cam[3 + i]);
        if !projectable(p[2].re()) {
            return Err(on_the_camera_plane());
        }
        let iz = -p[2].recip();
        let (u, v) = (p[0] * iz, p[1] * iz);
        let rho2 = u * u + v * v;
        let scale = cam[6] * ((cam[7] + cam[8] * rho2) * rho2 + 1.0);
        r[0] = scale * u - self.observed[0];
        r[1] = scale * v - self.observed[1];
        Ok(())
    }
}

/// [`SnavelyReprojection`] with its Jacobian in closed form: 2 residuals × 12 columns
/// (camera 9, then point 3).
///
/// With `Q = R(ω)·X`, `P = Q + t`, `p = −P/P_z`:
/// - `∂pred/∂p = s·I + g·p pᵀ`, `s = f·r(p)`, `g = 2f(k1 + 2k2‖p‖²)`;
/// - `∂p/∂P = iz · [I₂ | p]` with `iz = −1/P_z`;
/// - `∂P/∂t = I`, `∂P/∂X = R`, `∂P/∂ω = −[Q]× J_l(ω)`, the left Jacobian of SO(3)
///   `J_l = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²` (series near θ = 0);
/// - `∂pred/∂(f, k1, k2) = (r(p), f‖p‖², f‖p‖⁴) · p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticSnavely(pub SnavelyReprojection);

/// `θ²` below which the series of the rotation coefficients are used (next terms < 1e-20).
const SERIES_BELOW: f64 = 1e-6;

/// `sin θ/θ`, `(1 − cos θ)/θ²` and `(θ − sin θ)/θ³` as functions of `θ²`.
#[inline(always)]
fn coefficients(t2: f64) -> (f64, f64, f64) {
    if t2 < SERIES_BELOW {
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        let a = s / t;
        (a, (1.0 - c) / t2, (1.0 - a) / t2)
    }
}

impl Cost for AnalyticSnavely {
    fn num_residuals(&self) -> usize {
        2
    }
    fn tangent_size(&self) -> Option<usize> {
        Some(CAMERA_SIZE + POINT_SIZE)
    }
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError> {
        self.0.residual(params, residuals)
    }
    #[inline]
    fn linearize(
        &self,
        b: &[&[f64]],
        _plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let (cam, x) = (b[0], b[1]);
        let w = [cam[0], cam[1], cam[2]];
        let (a, bb, c) = coefficients(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        // K = [ω]×, R = I + a K + b K², J_l = I + b K + c K².
        let k = [0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0];
        let k2: [f64; 9] = std::array::from_fn(|i| {
            let (row, col) = (i / 3, i % 3);
            k[3 * row] * k[col] + k[3 * row + 1] * k[3 + col] + k[3 * row + 2] * k[6 + col]
        });
        let eye = |i: usize| if i.is_multiple_of(4) { 1.0 } else { 0.0 };
        let rot: [f64; 9] = std::array::from_fn(|i| eye(i) + a * k[i] + bb * k2[i]);
        let jl: [f64; 9] = std::array::from_fn(|i| eye(i) + bb * k[i] + c * k2[i]);
        let q: [f64; 3] = std::array::from_fn(|i| {
            rot[3 * i] * x[0] + rot[3 * i + 1] * x[1] + rot[3 * i + 2] * x[2]
        });
        let p3 = [q[0] + cam[3], q[1] + cam[4], q[2] + cam[5]];
        if !projectable(p3[2]) {
            return Err(on_the_camera_plane());
        }
        let iz = -1.0 / p3[2];
        let (u, v) = (p3[0] * iz, p3[1] * iz);
        let (f, k1, kk2) = (cam[6], cam[7], cam[8]);
        let rho2 = u * u + v * v;
        let radial = 1.0 + (k1 + kk2 * rho2) * rho2;
        let s = f * radial;
        r[0] = s * u - self.0.observed[0];
        r[1] = s * v - self.0.observed[1];
        // ∂pred/∂(u, v).
        let g = 2.0 * f * (k1 + 2.0 * kk2 * rho2);
        let d = [s + g * u * u, g * u * v, g * u * v, s + g * v * v];
        // ∂(u, v)/∂P = iz · [[1, 0, u], [0, 1, v]].
        // ∂pred/∂P (2 × 3) = d · ∂(u, v)/∂P.
        let dp = [
            iz * d[0],
            iz * d[1],
            iz * (d[0] * u + d[1] * v),
            iz * d[2],
            iz * d[3],
            iz * (d[2] * u + d[3] * v),
        ];
        // ∂P/∂ω = −[Q]× J_l.
        let qx = [0.0, -q[2], q[1], q[2], 0.0, -q[0], -q[1], q[0], 0.0];
        let dw: [f64; 9] = std::array::from_fn(|i| {
            let (row, col) = (i / 3, i % 3);
            -(qx[3 * row] * jl[col] + qx[3 * row + 1] * jl[3 + col] + qx[3 * row + 2] * jl[6 + col])
        });
        for row in 0..2 {
            let dpr = &dp[3 * row..3 * row + 3];
            let out = &mut j[12 * row..12 * row + 12];
            for col in 0..3 {
                out[col] = dpr[0] * dw[col] + dpr[1] * dw[3 + col] + dpr[2] * dw[6 + col];
                out[3 + col] = dpr[col];
                out[9 + col] = dpr[0] * rot[col] + dpr[1] * rot[3 + col] + dpr[2] * rot[6 + col];
            }
            let pr = if row == 0 { u } else { v };
            out[6] = radial * pr;
            out[7] = f * rho2 * pr;
            out[8] = f * rho2 * rho2 * pr;
        }
        Ok(())
    }
}
