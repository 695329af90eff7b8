//! The full-pose model `C_i = X · B_i · Z` and its residual, weighted by the rotation and
//! translation noise of the measured `C_i = cTt_i`.
//!
//! Both setups are this one equation (`super::Setup` says which pose is which):
//! - eye-to-hand: `cTt_i = cTarm · armTh_i · hTt`: `X = cTarm`, `B_i = armTh_i`, `Z = hTt`;
//! - eye-in-hand: `armTh_i · hTc · cTt_i = armTt` gives `cTt_i = cTh · armTh_i⁻¹ · armTt`:
//!   `X = cTh = hTc⁻¹`, `B_i = armTh_i⁻¹`, `Z = armTt`.
//!
//! With the prediction `P_i = X B_i Z` the residual of row i is (6 values)
//! `[(t_P − t_C) / σ_t, log(R_P R_Cᵀ) / σ_r]`: the translation error and the rotation vector of
//! the rotation error, both in the camera frame, where the generator (and a PnP detector) puts
//! the noise. The unknowns move by the lecture's update, `X(k+1) = X(k) · T(q)`.
//!
//! Derivatives at `q = 0` (tangent order `[x, y, z, α, β, γ]` per pose, X then Z), with
//! `u = R_B t_Z + t_B` (so `t_P = R_X u + t_X`):
//! - translation rows: `∂/∂t_X = R_X`, `∂/∂θ_X = −R_X [u]×`, `∂/∂t_Z = R_P`, `∂/∂θ_Z = 0`;
//! - rotation rows: `R_P` moves to `exp(w) R_P` with `w = R_X θ_X + R_P θ_Z`, and
//!   `log(exp(w) E) = e + J_l⁻¹(e) w + O(w²)` for `E = R_P R_Cᵀ`, `e = log E`, so
//!   `∂/∂θ_X = J_l⁻¹(e) R_X`, `∂/∂θ_Z = J_l⁻¹(e) R_P` (`J_l` the left Jacobian of SO(3)).

use crate::geometry::{Se3, log_so3};
use nalgebra::{Matrix3, SMatrix, Vector3};
use nlls_solvers::{EvalError, Problem, Scalar};

/// One row of the model: the known pose `B_i` and the measured `C_i = cTt_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Rotation of `B_i`.
    pub rb: Matrix3<f64>,
    /// Translation of `B_i`.
    pub tb: Vector3<f64>,
    /// Rotation of `C_i`.
    pub rc: Matrix3<f64>,
    /// Translation of `C_i`.
    pub tc: Vector3<f64>,
}

/// The cross-product matrix `[v]×`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    v.cross_matrix()
}

/// `log R` of a rotation matrix.
pub fn log_matrix(r: &Matrix3<f64>) -> Vector3<f64> {
    let a = [
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        r[(1, 0)],
        r[(1, 1)],
        r[(1, 2)],
        r[(2, 0)],
        r[(2, 1)],
        r[(2, 2)],
    ];
    Vector3::from(log_so3(&a))
}

/// The inverse left Jacobian of SO(3), `J_l⁻¹(φ) = I − ½[φ]× + c(θ)[φ]×²` with
/// `c = 1/θ² − (1 + cos θ)/(2θ sin θ)` (its series `1/12 + θ²/720 + θ⁴/30240` near zero).
pub fn inverse_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let c = left_jacobian_c(phi.norm_squared());
    let k = skew(phi);
    Matrix3::identity() - 0.5 * k + c * k * k
}

/// The coefficient `c(θ)` of [`inverse_left_jacobian`] from `θ²`.
#[inline]
fn left_jacobian_c(th2: f64) -> f64 {
    if th2 < 1e-4 {
        // The series of c(θ); the next term, θ⁶/1209600, is below 1e-18 here.
        1.0 / 12.0 + th2 * (1.0 / 720.0 + th2 / 30240.0)
    } else {
        let th = th2.sqrt();
        1.0 / th2 - (1.0 + th.cos()) / (2.0 * th * th.sin())
    }
}

/// The model as an nlls [`Problem`]: rows `C_i = X B_i Z`, parameters `[X (12), Z (12)]` in
/// the [`Se3`] stored form, noise `σ_t` (m) and `σ_r` (rad) per component.
#[derive(Debug, Clone)]
pub struct PosesProblem<'a> {
    rows: &'a [Row],
    sigma_t: f64,
    sigma_r: f64,
    /// Per-row weights (IRLS for a robust loss, 0 for a row left out), or all 1.
    weights: Option<&'a [f64]>,
    manifold: (Se3, Se3),
}

impl<'a> PosesProblem<'a> {
    /// The problem over `rows` with translation noise `sigma_t` and rotation noise `sigma_r`.
    pub fn new(rows: &'a [Row], sigma_t: f64, sigma_r: f64) -> Self {
        Self {
            rows,
            sigma_t,
            sigma_r,
            weights: None,
            manifold: (Se3::default(), Se3::default()),
        }
    }

    /// With row `i`'s residual multiplied by `√weights[i]` (one weight per row, ≥ 0).
    pub fn with_weights(mut self, weights: &'a [f64]) -> Self {
        self.weights = Some(weights);
        self
    }

    fn weight(&self, i: usize) -> f64 {
        self.weights.map_or(1.0, |w| w[i])
    }

    /// The accumulated normal equations of the rows in `range`, split into the translation
    /// rows' and the rotation rows' parts (`JᵀJ` of each, 12 × 12, weighted), with `Jᵀr`;
    /// `record(i, ‖r_t‖², ‖r_r‖²)` gets each row's unweighted whitened squared norms.
    pub(crate) fn normal_parts(
        &self,
        x: &[f64],
        range: std::ops::Range<usize>,
        mut record: impl FnMut(usize, f64, f64),
    ) -> NormalParts {
        let (rx, tx, rz, tz) = unpack(x);
        let (wt, wr) = (1.0 / self.sigma_t, 1.0 / self.sigma_r);
        // Translation rows: Σu, Σ(|u|²I − uuᵀ), ΣR_BZ, Σ[u]×R_BZ, Σv, Σu×v, ΣR_BZᵀv.
        let mut su = Vector3::zeros();
        let mut suu = Matrix3::zeros();
        let mut sbz = Matrix3::zeros();
        let mut subz = Matrix3::zeros();
        let (mut sv, mut suv, mut sbzv) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        // Rotation rows: ΣQ, ΣQ R_P, ΣR_PᵀQ R_P, Σa, ΣR_Pᵀa.
        let mut sq = Matrix3::zeros();
        let mut sqp = Matrix3::zeros();
        let mut spqp = Matrix3::zeros();
        let (mut sa, mut spa) = (Vector3::zeros(), Vector3::zeros());
        let (mut cost_t, mut cost_r) = (0.0, 0.0);
        let mut count = 0.0;
        for i in range {
            let (row, wi) = (&self.rows[i], self.weight(i));
            let rbz = row.rb * rz;
            let u = row.rb * tz + row.tb;
            let rp = rx * rbz;
            let rt = (rx * u + tx - row.tc) * wt;
            let e = log_matrix(&(rp * row.rc.transpose()));
            let rr = e * wr;
            let (nt, nr) = (rt.norm_squared(), rr.norm_squared());
            record(i, nt, nr);
            if wi == 0.0 {
                continue;
            }
            cost_t += wi * nt;
            cost_r += wi * nr;
            count += wi;
            // Weighted: J_iᵀJ_i and J_iᵀr_i scale by w_i.
            let v = rx.transpose() * rt * wi;
            su += u * wi;
            suu += (Matrix3::identity() * u.norm_squared() - u * u.transpose()) * wi;
            sbz += rbz * wi;
            subz += skew(&u) * rbz * wi;
            sv += v;
            suv += u.cross(&v);
            sbzv += rbz.transpose() * v;
            // W = J_l⁻¹(e) = I − ½K + cK² with K = [e]×, Kᵀ = −K, K⁴ = −θ²K², so
            // Q = WᵀW = I + d K², d = 2c − ¼ − c²θ², and K² = eeᵀ − θ²I; rotated by R_P it is
            // R_PᵀQR_P = I + d(ψψᵀ − θ²I) with ψ = R_Pᵀe. And Wᵀr_r = r_r, as K e = 0.
            let th2 = e.norm_squared();
            let c = left_jacobian_c(th2);
            let d = wi * (2.0 * c - 0.25 - c * c * th2);
            let psi = rp.transpose() * e;
            let diag = wi - d * th2;
            sq += Matrix3::from_diagonal_element(diag) + e * e.transpose() * d;
            // Q R_P = (1 − dθ²) R_P + d e ψᵀ.
            sqp += rp * diag + e * psi.transpose() * d;
            spqp += Matrix3::from_diagonal_element(diag) + psi * psi.transpose() * d;
            let a = rr * wi;
            sa += a;
            spa += rp.transpose() * a;
        }
        let (wt2, wr2) = (wt * wt, wr * wr);
        let eye = Matrix3::identity();
        // Upper blocks (t_X at 0, θ_X at 3, t_Z at 6, θ_Z at 9), mirrored below.
        let mut ht = SMatrix::<f64, 12, 12>::zeros();
        ht.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(eye * count * wt2));
        ht.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-skew(&su) * wt2));
        ht.fixed_view_mut::<3, 3>(3, 3).copy_from(&(suu * wt2));
        ht.fixed_view_mut::<3, 3>(0, 6).copy_from(&(sbz * wt2));
        ht.fixed_view_mut::<3, 3>(3, 6).copy_from(&(subz * wt2));
        ht.fixed_view_mut::<3, 3>(6, 6)
            .copy_from(&(eye * count * wt2));
        let mut hr = SMatrix::<f64, 12, 12>::zeros();
        hr.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(rx.transpose() * sq * rx * wr2));
        hr.fixed_view_mut::<3, 3>(3, 9)
            .copy_from(&(rx.transpose() * sqp * wr2));
        hr.fixed_view_mut::<3, 3>(9, 9).copy_from(&(spqp * wr2));
        for h in [&mut ht, &mut hr] {
            for i in 0..12 {
                for j in 0..i {
                    h[(i, j)] = h[(j, i)];
                }
            }
        }
        let mut g = [0.0; 12];
        let gt = [sv * wt, suv * wt, sbzv * wt];
        for k in 0..3 {
            g[k] = gt[0][k];
            g[3 + k] = gt[1][k] + (rx.transpose() * sa)[k] * wr;
            g[6 + k] = gt[2][k];
            g[9 + k] = spa[k] * wr;
        }
        NormalParts {
            translation: ht,
            rotation: hr,
            gradient: g,
            cost_t,
            cost_r,
        }
    }
}

/// The normal equations of a range of rows, split by residual kind.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NormalParts {
    /// `JᵀJ` of the translation rows.
    pub translation: SMatrix<f64, 12, 12>,
    /// `JᵀJ` of the rotation rows.
    pub rotation: SMatrix<f64, 12, 12>,
    /// `Jᵀr` of all rows.
    pub gradient: [f64; 12],
    /// `Σ‖r_t‖²` (whitened).
    pub cost_t: f64,
    /// `Σ‖r_r‖²` (whitened).
    pub cost_r: f64,
}

/// `(R_X, t_X, R_Z, t_Z)` of the stored parameters.
pub(crate) fn unpack(x: &[f64]) -> (Matrix3<f64>, Vector3<f64>, Matrix3<f64>, Vector3<f64>) {
    let r = |o: usize| Matrix3::from_row_slice(&x[o + 3..o + 12]);
    let t = |o: usize| Vector3::new(x[o], x[o + 1], x[o + 2]);
    (r(0), t(0), r(12), t(12))
}

/// `a · b` of row-major 3 × 3 matrices of any scalar type.
#[inline]
fn mul<D: Scalar>(a: &[D; 9], b: &[D; 9]) -> [D; 9] {
    std::array::from_fn(|ij| {
        let (i, j) = (ij / 3, ij % 3);
        a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j]
    })
}

/// `a · v`.
#[inline]
fn apply<D: Scalar>(a: &[D; 9], v: &[D; 3]) -> [D; 3] {
    std::array::from_fn(|i| a[3 * i] * v[0] + a[3 * i + 1] * v[1] + a[3 * i + 2] * v[2])
}

fn row_major<D: Scalar>(m: &Matrix3<f64>) -> [D; 9] {
    std::array::from_fn(|ij| D::from(m[(ij / 3, ij % 3)]))
}

impl Problem for PosesProblem<'_> {
    type Manifold = (Se3, Se3);
    fn manifold(&self) -> &(Se3, Se3) {
        &self.manifold
    }
    fn num_blocks(&self) -> usize {
        self.rows.len()
    }
    fn block_size(&self) -> usize {
        6
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, out: &mut [D]) -> Result<(), EvalError> {
        let row = &self.rows[i];
        let part = |o: usize| -> ([D; 9], [D; 3]) {
            (
                std::array::from_fn(|k| x[o + 3 + k]),
                [x[o], x[o + 1], x[o + 2]],
            )
        };
        let ((rx, tx), (rz, tz)) = (part(0), part(12));
        let rb: [D; 9] = row_major(&row.rb);
        let rbz = mul(&rb, &rz);
        let rp = mul(&rx, &rbz);
        let btz = apply(&rb, &tz);
        let u: [D; 3] = std::array::from_fn(|k| btz[k] + row.tb[k]);
        let xu = apply(&rx, &u);
        // E = R_P R_Cᵀ: E[i][j] = Σ_k R_P[i][k] R_C[j][k].
        let e: [D; 9] = std::array::from_fn(|ij| {
            let (a, b) = (ij / 3, ij % 3);
            (0..3).fold(D::from(0.0), |s, k| s + rp[3 * a + k] * row.rc[(b, k)])
        });
        let w = log_so3(&e);
        let s = self.weight(i).sqrt();
        for k in 0..3 {
            out[k] = (xu[k] + tx[k] - row.tc[k]) * (s / self.sigma_t);
            out[3 + k] = w[k] * (s / self.sigma_r);
        }
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let row = &self.rows[i];
        let (rx, tx, rz, tz) = unpack(x);
        let rp = rx * row.rb * rz;
        let u = row.rb * tz + row.tb;
        let s = self.weight(i).sqrt();
        let (ft, fr) = (s / self.sigma_t, s / self.sigma_r);
        let rt = (rx * u + tx - row.tc) * ft;
        let e = log_matrix(&(rp * row.rc.transpose()));
        let w = inverse_left_jacobian(&e);
        let blocks_t = [rx, -rx * skew(&u), rp, Matrix3::zeros()];
        let blocks_r = [Matrix3::zeros(), w * rx, Matrix3::zeros(), w * rp];
        for k in 0..3 {
            r[k] = rt[k];
            r[3 + k] = e[k] * fr;
            for (b, (mt, mr)) in blocks_t.iter().zip(&blocks_r).enumerate() {
                for c in 0..3 {
                    j[k * 12 + 3 * b + c] = mt[(k, c)] * ft;
                    j[(3 + k) * 12 + 3 * b + c] = mr[(k, c)] * fr;
                }
            }
        }
        Ok(())
    }
    /// The sums of `normal_parts` (the two kinds of row added): about 300 flops a row instead of the
    /// ~900 of `JᵀJ` from 6 × 12 blocks, and the rotation's `J_l⁻¹` kept exactly.
    fn has_normal_equations(&self) -> bool {
        true
    }
    fn normal_equations(
        &self,
        x: &[f64],
        blocks: std::ops::Range<usize>,
        h: &mut [f64],
        g: &mut [f64],
        squared_norms: &mut [f64],
    ) -> Option<Result<f64, EvalError>> {
        let first = blocks.start;
        let p = self.normal_parts(x, blocks, |i, nt, nr| {
            squared_norms[i - first] = self.weight(i) * (nt + nr);
        });
        let cost = 0.5 * (p.cost_t + p.cost_r);
        if !cost.is_finite() {
            let bad = squared_norms
                .iter()
                .position(|v| !v.is_finite())
                .unwrap_or(0);
            return Some(Err(EvalError::NonFinite { block: first + bad }));
        }
        for i in 0..12 {
            for k in 0..12 {
                h[i * 12 + k] = p.translation[(i, k)] + p.rotation[(i, k)];
            }
        }
        g.copy_from_slice(&p.gradient);
        Some(Ok(cost))
    }
}
