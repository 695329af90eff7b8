//! SE(3) and the unit sphere as nlls manifolds, with the lecture's small update.
//!
//! A pose `aTb` maps b-coordinates to a: `a_p = aRb · b_p + a_t_b`. Its parameters are stored
//! as 12 numbers, `[t (3), R row-major (9)]`, so residuals apply it without conversions.
//!
//! The lecture's update: `T(k+1) = T(k) · T(q)` with
//! `T(q) = Txyz(x, y, z) · Tα(α) · Tβ(β) · Tγ(γ)` (rotations about x, y, z). At `q = 0` its
//! derivative is `∂T/∂x = [0 e_x; 0 0]`, …, `∂T/∂α = [[e_x]× 0; 0 0]`, …, so for
//! `f(q) = aTb · T(q) · p` the columns are `aRb·e_x, aRb·e_y, aRb·e_z` and `aRb·(e_i × p)`.
//! The exponential-map update `T · exp(ξ)` has the same derivative at `ξ = 0`.

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use nlls_solvers::{Manifold, Scalar};

/// How a small tangent step `q = (x, y, z, α, β, γ)` moves a pose (applied on the right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Se3Update {
    /// The lecture's `T(q) = Txyz(x,y,z) · Rx(α) · Ry(β) · Rz(γ)`.
    #[default]
    Lecture,
    /// The exponential map `exp([v, ω])` of SE(3).
    Exponential,
}

/// The tangent coordinates of a pose step, as messages name them (`x y z` in metres along the
/// pose's own axes, `α β γ` its rotations about them).
pub const POSE_TANGENT_NAMES: [&str; 6] = ["x", "y", "z", "α", "β", "γ"];

/// SE(3) as a manifold: 12 stored numbers, 6 degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Se3 {
    /// The update rule.
    pub update: Se3Update,
}

impl Se3 {
    /// SE(3) with the given update.
    pub fn new(update: Se3Update) -> Self {
        Self { update }
    }
}

/// The 12 stored numbers of a pose: `[t, R row-major]`.
pub fn pose_to_params(pose: &Isometry3<f64>) -> [f64; 12] {
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let t = pose.translation.vector;
    [
        t.x,
        t.y,
        t.z,
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ]
}

/// The pose of 12 stored numbers (the rotation re-orthonormalized).
pub fn params_to_pose(p: &[f64]) -> Isometry3<f64> {
    let m = Matrix3::new(p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]);
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), nearest_rotation(&m))
}

/// The columns of a pose in a CSV row: translation, then the quaternion `w, x, y, z`.
pub const POSE_COLUMNS: [&str; 7] = ["tx", "ty", "tz", "qw", "qx", "qy", "qz"];

/// An arm pose of a CSV row `tx,ty,tz,qw,qx,qy,qz` in stored form; the quaternion is
/// normalized, and one whose norm is off 1 by more than 10⁻³ is refused (a typo, not rounding).
pub(crate) fn read_arm_pose(r: &[f64]) -> Result<([f64; 9], [f64; 3]), String> {
    let q = Quaternion::new(r[3], r[4], r[5], r[6]);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(format!(
            "quaternion norm {norm} is not 1 (q = {}, {}, {}, {})",
            r[3], r[4], r[5], r[6]
        ));
    }
    let pose = Isometry3::from_parts(
        Translation3::new(r[0], r[1], r[2]),
        UnitQuaternion::from_quaternion(q),
    );
    Ok(stored(&pose))
}

/// The pose of [`stored`] form.
pub(crate) fn stored_to_pose(r: &[f64; 9], t: &[f64; 3]) -> Isometry3<f64> {
    let mut x = [0.0; 12];
    x[..3].copy_from_slice(t);
    x[3..].copy_from_slice(r);
    params_to_pose(&x)
}

/// A pose as `(R row-major, t)`.
pub(crate) fn stored(p: &Isometry3<f64>) -> ([f64; 9], [f64; 3]) {
    let x = pose_to_params(p);
    (x[3..12].try_into().expect("9 entries"), [x[0], x[1], x[2]])
}

/// `r` (row-major) made the rotation nearest to it. `R · dR` of two rotations is one to
/// rounding, and one Newton–Schulz step `R ← R (3I − RᵀR) / 2` squares its error (it is the
/// polar factor's iteration, exact at a rotation); where the result is still off (a matrix far
/// from a rotation, or a reflection) the SVD's [`nearest_rotation`] decides. The step costs two
/// 3 × 3 products where the SVD costs an iteration, once per pose per solver step.
pub(crate) fn orthonormalize(r: &mut [f64; 9]) {
    let prod = |a: &[f64; 9], b: &[f64; 9], ta: bool| -> [f64; 9] {
        std::array::from_fn(|ij| {
            let (i, j) = (ij / 3, ij % 3);
            (0..3)
                .map(|k| if ta { a[k * 3 + i] } else { a[i * 3 + k] } * b[k * 3 + j])
                .sum()
        })
    };
    let rtr = prod(r, r, true);
    let mut m = rtr.map(|v| -0.5 * v);
    for d in [0, 4, 8] {
        m[d] += 1.5;
    }
    let next = prod(r, &m, false);
    let check = prod(&next, &next, true);
    let off = (0..9)
        .map(|i| (check[i] - if i % 4 == 0 { 1.0 } else { 0.0 }).abs())
        .fold(0.0, f64::max);
    let det = next[0] * (next[4] * next[8] - next[5] * next[7])
        - next[1] * (next[3] * next[8] - next[5] * next[6])
        + next[2] * (next[3] * next[7] - next[4] * next[6]);
    if off <= 1e-14 && det > 0.0 {
        *r = next;
    } else {
        let nearest = nearest_rotation(&Matrix3::from_row_slice(r)).to_rotation_matrix();
        *r = std::array::from_fn(|ij| nearest[(ij / 3, ij % 3)]);
    }
}

/// The rotation nearest to `m` in the Frobenius norm (SVD; reflections flipped).
pub fn nearest_rotation(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(u * d * vt))
}

/// `R · p` for a row-major rotation of any scalar type and a plain point.
#[inline]
pub fn rotate<D: Scalar>(r: &[D], p: &[f64; 3]) -> [D; 3] {
    [
        r[0] * p[0] + r[1] * p[1] + r[2] * p[2],
        r[3] * p[0] + r[4] * p[1] + r[5] * p[2],
        r[6] * p[0] + r[7] * p[1] + r[8] * p[2],
    ]
}

/// `R · v` for a row-major rotation and a vector of the same scalar type.
#[inline]
pub fn rotate_d<D: Scalar>(r: &[D], v: &[D; 3]) -> [D; 3] {
    [
        r[0] * v[0] + r[1] * v[1] + r[2] * v[2],
        r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
        r[6] * v[0] + r[7] * v[1] + r[8] * v[2],
    ]
}

/// The incremental rotation (row-major) and translation of a tangent step.
fn increment<D: Scalar>(update: Se3Update, q: &[D]) -> ([D; 9], [D; 3]) {
    let one = D::from(1.0);
    let zero = D::from(0.0);
    match update {
        Se3Update::Lecture => {
            // Rx(α) Ry(β) Rz(γ), sin/cos of duals: exact derivatives at 0.
            let (sa, ca) = q[3].sin_cos();
            let (sb, cb) = q[4].sin_cos();
            let (sg, cg) = q[5].sin_cos();
            let r = [
                cb * cg,
                -(cb * sg),
                sb,
                ca * sg + sa * sb * cg,
                ca * cg - sa * sb * sg,
                -(sa * cb),
                sa * sg - ca * sb * cg,
                sa * cg + ca * sb * sg,
                ca * cb,
            ];
            (r, [q[0], q[1], q[2]])
        }
        Se3Update::Exponential => {
            let w = [q[3], q[4], q[5]];
            let th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
            // a = sin θ/θ, b = (1 − cos θ)/θ², c = (θ − sin θ)/θ³ as functions of θ², by series
            // near 0 so that dual numbers never meet 0/0 or sqrt(0).
            let (a, b, c) = if th2.re() < 1e-6 {
                (
                    one - th2 / 6.0 + th2 * th2 / 120.0,
                    D::from(0.5) - th2 / 24.0 + th2 * th2 / 720.0,
                    D::from(1.0 / 6.0) - th2 / 120.0 + th2 * th2 / 5040.0,
                )
            } else {
                let th = th2.sqrt();
                let (s, co) = th.sin_cos();
                (s / th, (one - co) / th2, (th - s) / (th2 * th))
            };
            // K = [w]×; R = I + a K + b K², V = I + b K + c K².
            let k = [zero, -w[2], w[1], w[2], zero, -w[0], -w[1], w[0], zero];
            let mut k2 = [zero; 9];
            for i in 0..3 {
                for j in 0..3 {
                    k2[i * 3 + j] =
                        k[i * 3] * k[j] + k[i * 3 + 1] * k[3 + j] + k[i * 3 + 2] * k[6 + j];
                }
            }
            let mut r = [zero; 9];
            let mut v = [zero; 9];
            for i in 0..9 {
                let id = if i % 4 == 0 { one } else { zero };
                r[i] = id + a * k[i] + b * k2[i];
                v[i] = id + b * k[i] + c * k2[i];
            }
            let t = rotate_d(&v, &[q[0], q[1], q[2]]);
            (r, t)
        }
    }
}

impl Manifold for Se3 {
    fn ambient_size(&self) -> usize {
        12
    }
    fn tangent_size(&self) -> usize {
        6
    }
    fn plus<D: Scalar>(&self, x: &[f64], q: &[D], out: &mut [D]) {
        let (dr, dt) = increment(self.update, q);
        // T · T(q): t' = t + R dt, R' = R dR.
        for i in 0..3 {
            let row = &x[3 + 3 * i..6 + 3 * i];
            out[i] = dt[0] * row[0] + dt[1] * row[1] + dt[2] * row[2] + x[i];
            for j in 0..3 {
                out[3 + 3 * i + j] = dr[j] * row[0] + dr[3 + j] * row[1] + dr[6 + j] * row[2];
            }
        }
    }
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], q: &mut [D]) {
        // T_x⁻¹ T_y: dt = R_xᵀ (t_y − t_x), dR = R_xᵀ R_y.
        let rx = &x[3..12];
        let dt: [D; 3] = std::array::from_fn(|j| {
            (0..3).fold(D::from(0.0), |s, i| s + (y[i] - x[i]) * rx[3 * i + j])
        });
        let dr: [D; 9] = std::array::from_fn(|ab| {
            let (a, b) = (ab / 3, ab % 3);
            (0..3).fold(D::from(0.0), |s, i| s + y[3 + 3 * i + b] * rx[3 * i + a])
        });
        match self.update {
            Se3Update::Lecture => {
                // dR = Rx(α) Ry(β) Rz(γ): dR₀₂ = sin β, dR₁₂ = −sin α cos β, dR₂₂ = cos α cos β,
                // dR₀₁ = −cos β sin γ, dR₀₀ = cos β cos γ.
                q[..3].copy_from_slice(&dt);
                q[3] = (-dr[5]).atan2(dr[8]);
                q[4] = dr[2].atan2((dr[5] * dr[5] + dr[8] * dr[8]).sqrt());
                q[5] = (-dr[1]).atan2(dr[0]);
            }
            Se3Update::Exponential => {
                let w = log_so3(&dr);
                // V⁻¹ = I − ½K + e K², e = (1 − θ sin θ / (2(1 − cos θ))) / θ².
                let th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
                let e = if th2.re() < 1e-6 {
                    th2 / 720.0 + 1.0 / 12.0
                } else {
                    let th = th2.sqrt();
                    let (sn, cs) = th.sin_cos();
                    (-(th * sn) / ((-cs + 1.0) * 2.0) + 1.0) / th2
                };
                let kt = [
                    w[1] * dt[2] - w[2] * dt[1],
                    w[2] * dt[0] - w[0] * dt[2],
                    w[0] * dt[1] - w[1] * dt[0],
                ];
                let kkt = [
                    w[1] * kt[2] - w[2] * kt[1],
                    w[2] * kt[0] - w[0] * kt[2],
                    w[0] * kt[1] - w[1] * kt[0],
                ];
                for i in 0..3 {
                    q[i] = dt[i] - kt[i] * 0.5 + kkt[i] * e;
                    q[3 + i] = w[i];
                }
            }
        }
    }
    fn retract(&self, x: &[f64], q: &[f64], out: &mut [f64]) {
        self.plus(x, q, out);
        // Keep R exactly orthonormal over many steps.
        let r: &mut [f64; 9] = (&mut out[3..12]).try_into().expect("12 stored values");
        orthonormalize(r);
    }
    /// In closed form, the same for both updates (both are `I + [ω]×` to first order):
    /// `∂t'/∂(x, y, z) = R`, `∂R'/∂ω_k = R [e_k]×`, and zero across. The dual-number default
    /// would evaluate `plus` (three sines and cosines) once per tangent column.
    fn plus_jacobian(&self, x: &[f64], out: &mut [f64]) {
        let out = &mut out[..72];
        out.fill(0.0);
        let r = &x[3..12];
        for i in 0..3 {
            for c in 0..3 {
                out[i * 6 + c] = r[3 * i + c];
            }
            let ri = [r[3 * i], r[3 * i + 1], r[3 * i + 2]];
            // rows[k][j] = (R [e_k]×)_ij.
            let rows = [
                [0.0, ri[2], -ri[1]],
                [-ri[2], 0.0, ri[0]],
                [ri[1], -ri[0], 0.0],
            ];
            for (k, row) in rows.iter().enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    out[(3 + 3 * i + j) * 6 + 3 + k] = v;
                }
            }
        }
    }
}

/// `log R` as a rotation vector, for any scalar type (`r` row-major): the angle from
/// `atan2(sin θ, cos θ)` with `sin θ · axis = vee(R − Rᵀ)/2`, by its series near zero so that
/// dual numbers never meet 0/0.
///
/// Accurate for angles below π − 1e-3; near π the axis is ill-determined in this form (the
/// small steps of [`Se3`] and the errors of single measurements are far from π).
pub fn log_so3<D: Scalar>(r: &[D; 9]) -> [D; 3] {
    let v = [
        (r[7] - r[5]) * 0.5,
        (r[2] - r[6]) * 0.5,
        (r[3] - r[1]) * 0.5,
    ];
    let s2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let c = (r[0] + r[4] + r[8] - 1.0) * 0.5;
    let f = if s2.re() < 1e-4 && c.re() > 0.0 {
        // θ / sin θ = asin(s)/s as a series in s² = sin²θ (the next term, 63 s¹⁰/2816, is
        // below 1e-21 here): measurement errors are small angles, so this is the common path.
        s2 * (s2 * (s2 * (s2 * (35.0 / 1152.0) + 5.0 / 112.0) + 3.0 / 40.0) + 1.0 / 6.0) + 1.0
    } else {
        let s = s2.sqrt();
        s.atan2(c) / s
    };
    v.map(|x| x * f)
}

/// The unit sphere S² (plane normals): 3 stored numbers, 2 degrees of freedom.
///
/// `n ⊞ u = (n + u₁ b₁ + u₂ b₂) / ‖·‖` with `b₁, b₂` an orthonormal basis of the tangent plane
/// at `n`: a retraction that is smooth at `u = 0` for dual numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UnitSphere;

/// An orthonormal basis of the plane orthogonal to the unit vector `n`.
pub fn tangent_basis(n: &[f64]) -> ([f64; 3], [f64; 3]) {
    let n = Vector3::new(n[0], n[1], n[2]);
    // The axis least aligned with n gives a well-conditioned cross product.
    let a = if n.x.abs() < 0.6 {
        Vector3::x()
    } else if n.y.abs() < 0.6 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let b1 = n.cross(&a).normalize();
    let b2 = n.cross(&b1);
    ([b1.x, b1.y, b1.z], [b2.x, b2.y, b2.z])
}

impl Manifold for UnitSphere {
    fn ambient_size(&self) -> usize {
        3
    }
    fn tangent_size(&self) -> usize {
        2
    }
    fn minus<D: Scalar>(&self, y: &[D], x: &[f64], out: &mut [D]) {
        // y = (x + u₁b₁ + u₂b₂)/‖·‖ with b ⊥ x, so u_i = (b_i · y)/(x · y).
        let (b1, b2) = tangent_basis(x);
        let xy = y[0] * x[0] + y[1] * x[1] + y[2] * x[2];
        out[0] = (y[0] * b1[0] + y[1] * b1[1] + y[2] * b1[2]) / xy;
        out[1] = (y[0] * b2[0] + y[1] * b2[1] + y[2] * b2[2]) / xy;
    }
    fn plus<D: Scalar>(&self, x: &[f64], u: &[D], out: &mut [D]) {
        let (b1, b2) = tangent_basis(x);
        let v: [D; 3] = std::array::from_fn(|i| u[0] * b1[i] + u[1] * b2[i] + x[i]);
        let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        for i in 0..3 {
            out[i] = v[i] / norm;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlls_solvers::num_dual::DualSVec64;

    fn pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 1.1),
            UnitQuaternion::from_euler_angles(0.4, -1.1, 2.5),
        )
    }

    #[test]
    fn params_round_trip() {
        let p = pose();
        let q = params_to_pose(&pose_to_params(&p));
        assert!((p.translation.vector - q.translation.vector).norm() < 1e-15);
        assert!(p.rotation.angle_to(&q.rotation) < 1e-14);
    }

    #[test]
    fn zero_step_is_identity_and_derivative_is_exact_at_zero() {
        for update in [Se3Update::Lecture, Se3Update::Exponential] {
            let m = Se3::new(update);
            let x = pose_to_params(&pose());
            let q: Vec<DualSVec64<6>> = (0..6)
                .map(|k| DualSVec64::<6>::from_re(0.0).derivative(k))
                .collect();
            let mut out = vec![DualSVec64::<6>::from_re(0.0); 12];
            m.plus(&x, &q, &mut out);
            let r = pose().rotation.to_rotation_matrix();
            for k in 0..12 {
                assert!((out[k].re - x[k]).abs() < 1e-15);
            }
            // ∂t/∂(x,y,z) = R, ∂R/∂α = R [e_x]×, ...
            for k in 0..3 {
                let d = out[k]
                    .eps
                    .unwrap_generic(nalgebra::Const::<6>, nalgebra::U1);
                for c in 0..3 {
                    assert!((d[c] - r[(k, c)]).abs() < 1e-15, "{update:?}");
                }
                for c in 3..6 {
                    assert_eq!(d[c], 0.0);
                }
            }
            for axis in 0..3 {
                let e = Vector3::ith(axis, 1.0);
                let expected = r.matrix() * e.cross_matrix();
                for i in 0..3 {
                    for j in 0..3 {
                        let d = out[3 + 3 * i + j]
                            .eps
                            .unwrap_generic(nalgebra::Const::<6>, nalgebra::U1);
                        assert!((d[3 + axis] - expected[(i, j)]).abs() < 1e-14, "{update:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn closed_form_plus_jacobian_equals_the_dual_derivatives_of_plus() {
        let poses = [
            pose(),
            Isometry3::identity(),
            Isometry3::from_parts(
                Translation3::new(-2.0, 0.5, 0.0),
                UnitQuaternion::from_euler_angles(3.0, 0.2, -0.7),
            ),
        ];
        for update in [Se3Update::Lecture, Se3Update::Exponential] {
            let m = Se3::new(update);
            for p in &poses {
                let x = pose_to_params(p);
                let q: Vec<DualSVec64<6>> = (0..6)
                    .map(|k| DualSVec64::<6>::from_re(0.0).derivative(k))
                    .collect();
                let mut y = vec![DualSVec64::<6>::from_re(0.0); 12];
                m.plus(&x, &q, &mut y);
                let mut j = [f64::NAN; 72];
                m.plus_jacobian(&x, &mut j);
                for (r, v) in y.iter().enumerate() {
                    let d = v.eps.unwrap_generic(nalgebra::Const::<6>, nalgebra::U1);
                    for c in 0..6 {
                        assert_eq!(j[r * 6 + c], d[c], "{update:?} row {r} column {c}");
                    }
                }
            }
        }
    }

    #[test]
    fn exponential_update_matches_nalgebra() {
        let m = Se3::new(Se3Update::Exponential);
        let x = pose_to_params(&pose());
        let q = [0.1, -0.3, 0.2, 0.5, -0.2, 0.7];
        let mut out = [0.0; 12];
        m.plus(&x, &q, &mut out);
        let w = Vector3::new(q[3], q[4], q[5]);
        let dr = Rotation3::new(w);
        let expected = pose().rotation.to_rotation_matrix() * dr;
        let got = Matrix3::new(
            out[3], out[4], out[5], out[6], out[7], out[8], out[9], out[10], out[11],
        );
        assert!((got - expected.matrix()).norm() < 1e-14);
    }

    /// ‖RᵀR − I‖ (max entry) and det R of a row-major rotation.
    fn orthonormality(r: &[f64; 9]) -> (f64, f64) {
        let m = Matrix3::from_row_slice(r);
        (
            (m.transpose() * m - Matrix3::identity()).abs().max(),
            m.determinant(),
        )
    }

    #[test]
    fn retract_keeps_the_rotation_orthonormal_over_many_steps() {
        for update in [Se3Update::Lecture, Se3Update::Exponential] {
            let m = Se3::new(update);
            let mut x = pose_to_params(&pose());
            let mut expected = pose();
            for k in 0..2000 {
                let f = k as f64;
                let q = [0.01, -0.02, 0.0, 0.3 * f.sin(), 0.2 * f.cos(), -0.25];
                let mut out = [0.0; 12];
                m.retract(&x, &q, &mut out);
                let mut unchecked = [0.0; 12];
                m.plus(&x, &q, &mut unchecked);
                expected = params_to_pose(&unchecked);
                x = out;
            }
            let r: [f64; 9] = x[3..].try_into().unwrap();
            let (off, det) = orthonormality(&r);
            assert!(
                off < 1e-15 && (det - 1.0).abs() < 1e-15,
                "{update:?}: {off:e} {det}"
            );
            let got = params_to_pose(&x);
            assert!(
                got.rotation.angle_to(&expected.rotation) < 1e-14,
                "{update:?}"
            );
        }
    }

    #[test]
    fn orthonormalize_takes_the_nearest_rotation_of_a_matrix_far_from_one() {
        // Far off (scaled and sheared) and a reflection: the SVD's answer, a proper rotation.
        let scaled = [1.3, 0.2, 0.0, -0.1, 0.8, 0.1, 0.0, 0.05, 1.1];
        let reflection = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0];
        for m in [scaled, reflection] {
            let mut r = m;
            orthonormalize(&mut r);
            let (off, det) = orthonormality(&r);
            assert!(off < 1e-14 && (det - 1.0).abs() < 1e-14, "{m:?}: {r:?}");
            let nearest = nearest_rotation(&Matrix3::from_row_slice(&m)).to_rotation_matrix();
            assert!((Matrix3::from_row_slice(&r) - nearest.matrix()).abs().max() < 1e-14);
        }
        // A rotation off by rounding moves by rounding only.
        let mut r: [f64; 9] = pose_to_params(&pose())[3..].try_into().unwrap();
        r[4] *= 1.0 + 4e-16;
        let before = r;
        orthonormalize(&mut r);
        assert!((0..9).all(|i| (r[i] - before[i]).abs() < 1e-15));
        assert!(orthonormality(&r).0 < 1e-15);
    }

    #[test]
    fn sphere_stays_on_the_sphere() {
        let n = Vector3::new(0.3, -0.5, 0.8).normalize();
        let mut out = [0.0; 3];
        UnitSphere.plus(&[n.x, n.y, n.z], &[0.2, -0.7], &mut out);
        assert!(((out[0] * out[0] + out[1] * out[1] + out[2] * out[2]) - 1.0).abs() < 1e-15);
        let (b1, b2) = tangent_basis(&[n.x, n.y, n.z]);
        let dot = |a: &[f64; 3], b: &[f64]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        assert!(dot(&b1, &[n.x, n.y, n.z]).abs() < 1e-15 && dot(&b2, &b1).abs() < 1e-15);
    }
}
