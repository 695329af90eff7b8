//! The reprojection residual of a rig: a target point seen by camera `k` at instant `j`,
//! through the camera's pose in the rig and the target's.
//!
//! `c_p = rig_T_cam⁻¹ · rig_T_t · t_p = R_rcᵀ (R_rt t_p + t_rt − t_rc)`, then the camera's
//! pixel `uv(camera, c_p)` ([`Lens`](crate::camera::Lens)).

use crate::camera::CameraModel;
use crate::camera::lens::project_px;
use crate::camera::model::{PixelJacobian, outside, sizes};
use crate::geometry::rotate;
use nlls_solvers::{Cost, EvalError, PlusJacobians, Residual, Scalar};

/// `uv(camera, rig_T_cam⁻¹ · rig_T_t · t_p) − uv_measured` (pixels) over the parameter blocks
/// `[camera (the model's parameters), rig_T_cam (Se3), rig_T_t (Se3)]`, generic for dual
/// numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigReprojection {
    /// The point in the target frame, metres.
    pub t_p: [f64; 3],
    /// The pixel it was detected at.
    pub uv: [f64; 2],
    /// The lens model of the camera block.
    pub model: CameraModel,
}

impl Residual for RigReprojection {
    #[inline(always)]
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (rig, target) = (b[1], b[2]);
        let rp = rotate(&target[3..12], &self.t_p);
        let d = [
            rp[0] + target[0] - rig[0],
            rp[1] + target[1] - rig[1],
            rp[2] + target[2] - rig[2],
        ];
        // R_rcᵀ d: the stored rotation is row-major, its transpose reads it by columns.
        let q = &rig[3..12];
        let c_p = [
            q[0] * d[0] + q[3] * d[1] + q[6] * d[2],
            q[1] * d[0] + q[4] * d[1] + q[7] * d[2],
            q[2] * d[0] + q[5] * d[1] + q[8] * d[2],
        ];
        let uv = project_px(self.model, b[0], None, c_p).ok_or_else(|| outside(self.model))?;
        r[0] = uv[0] - self.uv[0];
        r[1] = uv[1] - self.uv[1];
        Ok(())
    }
}

/// [`RigReprojection`] with its Jacobian in closed form: the lens' rows `∂uv/∂camera` and
/// `∂uv/∂c_p` (shared with [`AnalyticReprojection`](crate::camera::AnalyticReprojection))
/// chained through the lecture's columns of both pose updates, `rig_T_cam · T(q_c)` and
/// `rig_T_t · T(q_t)`:
/// - `∂c_p/∂(x, y, z)_c = −I`, `∂c_p/∂(α, β, γ)_c = [c_p]×` (column i: `c_p × e_i`);
/// - `∂c_p/∂(x, y, z)_t = cRt e_i`, `∂c_p/∂(α, β, γ)_t = (cRt e_i) × (cRt t_p)`, with
///   `cRt = R_rcᵀ R_rt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticRigReprojection(pub RigReprojection);

impl Cost for AnalyticRigReprojection {
    fn num_residuals(&self) -> usize {
        2
    }
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError> {
        self.0.residual(params, residuals)
    }
    #[inline]
    fn linearize(
        &self,
        b: &[&[f64]],
        plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let model = self.0.model;
        let Ok(rig) = <&[f64; 12]>::try_from(b[1]) else {
            return Err(sizes(model, 1));
        };
        let Ok(target) = <&[f64; 12]>::try_from(b[2]) else {
            return Err(sizes(model, 2));
        };
        let (q, rt) = (&rig[3..12], &target[3..12]);
        let rp = rotate(rt, &self.0.t_p);
        let d = [
            rp[0] + target[0] - rig[0],
            rp[1] + target[1] - rig[1],
            rp[2] + target[2] - rig[2],
        ];
        // R_rcᵀ v.
        let back = |v: [f64; 3]| {
            [
                q[0] * v[0] + q[3] * v[1] + q[6] * v[2],
                q[1] * v[0] + q[4] * v[1] + q[7] * v[2],
                q[2] * v[0] + q[5] * v[1] + q[8] * v[2],
            ]
        };
        let c = back(d);
        let px = PixelJacobian::new(model, None, b[0], c, self.0.uv)?;
        r.copy_from_slice(&px.r);
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        // cRt t_p, for the target's rotation columns.
        let ct = back(rp);
        let t0 = plus.tangent_size(0);
        let stride = t0 + 12;
        px.write_camera_columns(plus, j, stride);
        for i in 0..3 {
            let mut e = [0.0; 3];
            e[i] = 1.0;
            // The rig pose: −e_i and c_p × e_i.
            let rot_c = cross(c, e);
            j[t0 + i] = -px.du[i];
            j[stride + t0 + i] = -px.dv[i];
            j[t0 + 3 + i] = dot(&px.du, &rot_c);
            j[stride + t0 + 3 + i] = dot(&px.dv, &rot_c);
            // The target pose: cRt e_i and (cRt e_i) × (cRt t_p).
            let col_t = back([rt[i], rt[3 + i], rt[6 + i]]);
            let col_r = cross(col_t, ct);
            j[t0 + 6 + i] = dot(&px.du, &col_t);
            j[stride + t0 + 6 + i] = dot(&px.dv, &col_t);
            j[t0 + 9 + i] = dot(&px.du, &col_r);
            j[stride + t0 + 9 + i] = dot(&px.dv, &col_r);
        }
        Ok(())
    }
}
