//! Closed-form starts for `C_i = X · B_i · Z` (no guess needed), each usable on its own.
//!
//! - [`kronecker`] (AX = ZB on the absolute poses, as Shah's method): the rotations satisfy
//!   `R_C_i R_Zᵀ = R_X R_B_i`, linear and homogeneous in `(R_X, R_Zᵀ)`:
//!   `(I ⊗ R_C_i) vec R_Zᵀ − (R_B_iᵀ ⊗ I) vec R_X = 0`. Its normal matrix is
//!   `[[nI, −K], [−Kᵀ, nI]]` with `K = Σ R_B_i ⊗ R_C_i` (9 × 9), so the least-squares null
//!   vector is the leading singular pair of `K`: one 9 × 9 SVD, whatever n. Both are then
//!   projected onto SO(3) and the translations solved from
//!   `[I, R_X R_B_i] [t_X; t_Z] = t_C_i − R_X t_B_i` (6 unknowns, least squares).
//! - [`park_martin`] (AX = XB on motion pairs): `C_i C_j⁻¹ = X (B_i B_j⁻¹) X⁻¹`, so the
//!   rotation vectors of the two motions satisfy `α = R_X β` (orthogonal Procrustes) and
//!   `(R_A − I) t_X = R_X t_N − t_A`; `Z` is then the mean of `B_i⁻¹ X⁻¹ C_i` (the chordal
//!   mean of the rotations), as OpenCV's users average it.

use super::model::{Row, log_matrix};
use crate::geometry::nearest_rotation;
use nalgebra::{
    Isometry3, Matrix3, Matrix6, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6,
};

/// `(X, Z)` of a closed form, or why it could not give them.
pub type StartResult = Result<(Isometry3<f64>, Isometry3<f64>), String>;

fn iso(r: &Matrix3<f64>, t: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(t), nearest_rotation(r))
}

fn rot(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    *q.to_rotation_matrix().matrix()
}

/// The AX = ZB linear solution (rotations by the Kronecker form, then translations).
pub fn kronecker(rows: &[Row]) -> StartResult {
    // K[(3j + k), (3l + m)] … in column-major vec order: (P ⊗ Q)[3a + c, 3b + d] = P[a,b] Q[c,d].
    let mut k = SMatrix::<f64, 9, 9>::zeros();
    for row in rows {
        for a in 0..3 {
            for b in 0..3 {
                let p = row.rb[(a, b)];
                for c in 0..3 {
                    for d in 0..3 {
                        k[(3 * a + c, 3 * b + d)] += p * row.rc[(c, d)];
                    }
                }
            }
        }
    }
    let svd = k.svd(true, true);
    let (u, vt) = (svd.u.ok_or("no SVD")?, svd.v_t.ok_or("no SVD")?);
    let i = svd.singular_values.imax();
    // vec in column-major order: M[r, c] = vec[3c + r].
    let mut rx = Matrix3::from_fn(|r, c| u[(3 * c + r, i)]);
    let mut rzt = Matrix3::from_fn(|r, c| vt[(i, 3 * c + r)]);
    if rx.determinant() < 0.0 {
        rx = -rx;
        rzt = -rzt;
    }
    if !(rx.determinant() > 0.0 && rzt.determinant() > 0.0) {
        return Err("the rotations do not determine X and Z (no consistent solution)".into());
    }
    let rx = rot(&nearest_rotation(&rx));
    let rz = rot(&nearest_rotation(&rzt.transpose()));
    let (tx, tz) = translations(rows, &rx)?;
    Ok((iso(&rx, tx), iso(&rz, tz)))
}

/// `t_X, t_Z` for a given `R_X`: `t_C_i − R_X t_B_i = t_X + R_X R_B_i t_Z`, least squares by
/// a truncated pseudo-inverse (directions the poses leave free get no component).
fn translations(rows: &[Row], rx: &Matrix3<f64>) -> Result<(Vector3<f64>, Vector3<f64>), String> {
    let mut n = Matrix6::<f64>::zeros();
    let mut rhs = Vector6::<f64>::zeros();
    let mut sa = Matrix3::zeros();
    let mut sy = Vector3::zeros();
    let mut say = Vector3::zeros();
    for row in rows {
        let a = rx * row.rb;
        let y = row.tc - rx * row.tb;
        sa += a;
        sy += y;
        say += a.transpose() * y;
    }
    let count = rows.len() as f64;
    n.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * count));
    n.fixed_view_mut::<3, 3>(0, 3).copy_from(&sa);
    n.fixed_view_mut::<3, 3>(3, 0).copy_from(&sa.transpose());
    n.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(Matrix3::identity() * count));
    rhs.fixed_rows_mut::<3>(0).copy_from(&sy);
    rhs.fixed_rows_mut::<3>(3).copy_from(&say);
    let svd = n.svd(true, true);
    let tol = 1e-10 * svd.singular_values.max();
    let z = svd.solve(&rhs, tol).map_err(|e| e.to_string())?;
    Ok((z.fixed_rows::<3>(0).into(), z.fixed_rows::<3>(3).into()))
}

/// The motion pairs the AX = XB forms use: consecutive rows and rows half the data apart
/// (2n pairs at most, linear in n; far-apart rows of a recorded trajectory differ more).
fn pairs(n: usize) -> impl Iterator<Item = (usize, usize)> {
    let half = n / 2;
    (0..n.saturating_sub(1)).map(|i| (i, i + 1)).chain(
        (0..n.saturating_sub(half))
            .filter(move |_| half > 1)
            .map(move |i| (i, i + half)),
    )
}

/// Park and Martin's AX = XB solution on motion pairs; `Z` averaged over the rows.
pub fn park_martin(rows: &[Row]) -> StartResult {
    // Camera motion A = C_i C_j⁻¹ and known motion N = B_i B_j⁻¹ of each pair, made once
    // for both passes: (R_A, R_N, t_A = t_Ci − R_A t_Cj, t_N = t_Bi − R_N t_Bj).
    let motions: Vec<_> = pairs(rows.len())
        .map(|(i, j)| {
            let (a, b) = (&rows[i], &rows[j]);
            let ra = a.rc * b.rc.transpose();
            let rn = a.rb * b.rb.transpose();
            (ra, rn, a.tc - ra * b.tc, a.tb - rn * b.tb)
        })
        .collect();
    if motions.len() < 2 {
        return Err("AX = XB needs at least 3 poses".into());
    }
    let m: Matrix3<f64> = motions
        .iter()
        .map(|(ra, rn, _, _)| log_matrix(ra) * log_matrix(rn).transpose())
        .sum();
    let rx = rot(&nearest_rotation(&m));
    // (R_A − I) t_X = R_X t_N − t_A.
    let mut n = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (ra, _, ta, tn) in &motions {
        let c = ra - Matrix3::identity();
        n += c.transpose() * c;
        rhs += c.transpose() * (rx * tn - ta);
    }
    let svd = n.svd(true, true);
    let tol = 1e-10 * svd.singular_values.max();
    let tx = svd.solve(&rhs, tol).map_err(|e| e.to_string())?;
    let x = iso(&rx, tx);
    Ok((x, mean_z(rows, &x)))
}

/// `Z` as the mean of `B_i⁻¹ X⁻¹ C_i`: the chordal mean of the rotations, the mean of the
/// translations.
pub fn mean_z(rows: &[Row], x: &Isometry3<f64>) -> Isometry3<f64> {
    let xi = x.inverse();
    let (rxi, txi) = (rot(&xi.rotation), xi.translation.vector);
    let mut sr = Matrix3::zeros();
    let mut st = Vector3::zeros();
    for row in rows {
        // B⁻¹ = (R_Bᵀ, −R_Bᵀ t_B); X⁻¹ C = (R_X⁻¹ R_C, R_X⁻¹ t_C + t_X⁻¹).
        let r = row.rb.transpose() * rxi * row.rc;
        let t = row.rb.transpose() * (rxi * row.tc + txi - row.tb);
        sr += r;
        st += t;
    }
    iso(&sr, st / rows.len() as f64)
}
