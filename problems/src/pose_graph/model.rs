//! The relative-pose residuals of a pose graph, as Ceres' `pose_graph_2d` and `pose_graph_3d`
//! examples write them, so that the costs compare one for one.

use nlls_solvers::{EvalError, Residual, Scalar};

/// The 3-D edge `a → b` measured as `a_T_b = (t_ab, R_ab)`, over the blocks `[a, b]`
/// ([`Se3`](crate::geometry::Se3), 12 stored):
/// `r = [R_aᵀ (t_b − t_a) − t_ab, 2 vec(q_ab · q̂_abᵀ)]`, `q̂_ab` the estimate's `R_aᵀ R_b`
/// (Ceres' `PoseGraph3dErrorTerm`; `2 vec(q)` from the rotation matrix
/// `Δ = R_ab R̂_abᵀ` as `vee(Δ − Δᵀ) / √(1 + tr Δ)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativePose3 {
    /// The measured translation of `b` in `a`.
    pub t_ab: [f64; 3],
    /// The measured rotation, row-major.
    pub r_ab: [f64; 9],
}

impl Residual for RelativePose3 {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (pa, pb) = (b[0], b[1]);
        let ra = &pa[3..12];
        let rb = &pb[3..12];
        let d = [pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]];
        // R_aᵀ d.
        let local = [
            ra[0] * d[0] + ra[3] * d[1] + ra[6] * d[2],
            ra[1] * d[0] + ra[4] * d[1] + ra[7] * d[2],
            ra[2] * d[0] + ra[5] * d[1] + ra[8] * d[2],
        ];
        for i in 0..3 {
            r[i] = local[i] - self.t_ab[i];
        }
        // R̂_ab = R_aᵀ R_b, column j of it is R_aᵀ (column j of R_b).
        let mut est = [D::from(0.0); 9];
        for j in 0..3 {
            let col = [rb[j], rb[3 + j], rb[6 + j]];
            let c = [
                ra[0] * col[0] + ra[3] * col[1] + ra[6] * col[2],
                ra[1] * col[0] + ra[4] * col[1] + ra[7] * col[2],
                ra[2] * col[0] + ra[5] * col[1] + ra[8] * col[2],
            ];
            for i in 0..3 {
                est[3 * i + j] = c[i];
            }
        }
        // Δ = R_ab R̂_abᵀ: Δ[i][j] = Σ_k R_ab[i][k] R̂[j][k].
        let m = &self.r_ab;
        let delta = |i: usize, j: usize| {
            est[3 * j] * m[3 * i] + est[3 * j + 1] * m[3 * i + 1] + est[3 * j + 2] * m[3 * i + 2]
        };
        let trace = delta(0, 0) + delta(1, 1) + delta(2, 2);
        let scale = (trace + 1.0).sqrt();
        if !(scale.re() > 1e-9) {
            return Err(EvalError::OutOfDomain {
                block: 1,
                reason: "the edge's rotation error is 180°: its quaternion has no sign".into(),
            });
        }
        r[3] = (delta(2, 1) - delta(1, 2)) / scale;
        r[4] = (delta(0, 2) - delta(2, 0)) / scale;
        r[5] = (delta(1, 0) - delta(0, 1)) / scale;
        Ok(())
    }
}

/// The 2-D edge `a → b` measured as `(x_ab, y_ab, θ_ab)`, over the blocks `[a, b]` (each
/// `[x, y, θ]`): `r = [R(θ_a)ᵀ (p_b − p_a) − p_ab, wrap(θ_b − θ_a − θ_ab)]` (Ceres'
/// `PoseGraph2dErrorTerm`), the angle wrapped into (−π, π].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativePose2 {
    /// The measured `[x, y, θ]` of `b` in `a`.
    pub measured: [f64; 3],
}

impl Residual for RelativePose2 {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (pa, pb) = (b[0], b[1]);
        let (c, s) = (pa[2].cos(), pa[2].sin());
        let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
        r[0] = c * dx + s * dy - self.measured[0];
        r[1] = c * dy - s * dx - self.measured[1];
        let angle = pb[2] - pa[2] - self.measured[2];
        // The turn count from the value alone: a constant offset, no derivative.
        let turns = (angle.re() / std::f64::consts::TAU).round();
        r[2] = angle - turns * std::f64::consts::TAU;
        Ok(())
    }
}
