//! The closed-form start for a target that is not planar (a calibration cube, two boards at an
//! angle): per view, the 3 × 4 projection `P ~ K [R | t]` by the normalized DLT, `K` and `R`
//! from its left 3 × 3 by an RQ decomposition. The intrinsics are the median over such views
//! (zero skew, distortion from zero); each view's pose comes from `K⁻¹ P`, or from its
//! homography where a view sees only a planar part of the target.

use super::homography::{PlanarView, StartError, apply, homography, normalization, null_vector};
use super::model::Intrinsics;
use super::zhang::{plane_pose, undistorted};
use crate::geometry::nearest_rotation;
use nalgebra::{Isometry3, Matrix3, Matrix4, SMatrix, Translation3, Vector3};

/// One view's points (target frame) and pixels, with its plane frame when the points are on
/// a plane.
pub(crate) struct View<'a> {
    /// The target points.
    pub t_p: Vec<[f64; 3]>,
    /// The pixels.
    pub uv: Vec<[f64; 2]>,
    /// The view as a plane, if it is one.
    pub planar: Option<&'a PlanarView>,
}

/// 3-D Hartley normalization: centroid to the origin, mean distance √3.
fn normalization3(points: &[[f64; 3]]) -> Matrix4<f64> {
    let n = points.len() as f64;
    let c = points
        .iter()
        .fold(Vector3::zeros(), |s, p| s + Vector3::from(*p) / n);
    let mean = points
        .iter()
        .map(|p| (Vector3::from(*p) - c).norm())
        .sum::<f64>()
        / n;
    let s = if mean > 0.0 { 3f64.sqrt() / mean } else { 1.0 };
    let mut t = Matrix4::identity() * s;
    t[(3, 3)] = 1.0;
    for i in 0..3 {
        t[(i, 3)] = -s * c[i];
    }
    t
}

/// `P` with `uv ~ P (t_p, 1)` by the normalized DLT; `None` with fewer than 6 points or when
/// they do not determine it.
pub(crate) fn projection(t_p: &[[f64; 3]], uv: &[[f64; 2]]) -> Option<SMatrix<f64, 3, 4>> {
    if t_p.len() < 6 {
        return None;
    }
    let tx = normalization3(t_p);
    let tu = normalization(uv);
    let mut ata = SMatrix::<f64, 12, 12>::zeros();
    for (p, q) in t_p.iter().zip(uv) {
        let x = tx * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0);
        let [u, v] = apply(&tu, *q);
        let rows = [
            [
                x[0],
                x[1],
                x[2],
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                -u * x[0],
                -u * x[1],
                -u * x[2],
                -u,
            ],
            [
                0.0,
                0.0,
                0.0,
                0.0,
                x[0],
                x[1],
                x[2],
                1.0,
                -v * x[0],
                -v * x[1],
                -v * x[2],
                -v,
            ],
        ];
        for row in &rows {
            let r = nalgebra::SVector::<f64, 12>::from_row_slice(row);
            ata += r * r.transpose();
        }
    }
    let z = null_vector(&ata)?;
    let pn = SMatrix::<f64, 3, 4>::from_row_slice(z.as_slice());
    let p = tu.try_inverse()? * pn * tx;
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// `(fx, fy, cx, cy)` of a projection (`M = K R` by RQ, skew dropped).
fn intrinsics_of(p: &SMatrix<f64, 3, 4>) -> Option<[f64; 4]> {
    let mut m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into();
    if m.determinant() < 0.0 {
        m = -m;
    }
    // RQ by the QR of the row-reversed transpose: with J the reversal, (J M)ᵀ = Q R gives
    // M = (J Rᵀ J)(J Qᵀ).
    let j = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let qr = (j * m).transpose().qr();
    let mut k = j * qr.r().transpose() * j;
    for c in 0..3 {
        if k[(c, c)] < 0.0 {
            for r in 0..3 {
                k[(r, c)] = -k[(r, c)];
            }
        }
    }
    let k = k / k[(2, 2)];
    let out = [k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]];
    (out.iter().all(|v| v.is_finite()) && out[0] > 0.0 && out[1] > 0.0).then_some(out)
}

/// `cTt` from a projection and the intrinsics: `[R | t] ~ K⁻¹ P`, scaled to det R = 1.
fn pose_from_projection(k: &Intrinsics, p: &SMatrix<f64, 3, 4>) -> Option<Isometry3<f64>> {
    let k_inv = k.pinhole_inverse();
    let a = k_inv * p;
    let m: Matrix3<f64> = a.fixed_view::<3, 3>(0, 0).into();
    let det = m.determinant();
    if !(det.abs() > 0.0 && det.is_finite()) {
        return None;
    }
    let s = 1.0 / det.cbrt();
    let t: Vector3<f64> = a.column(3) * s;
    Some(Isometry3::from_parts(
        Translation3::from(t),
        nearest_rotation(&(m * s)),
    ))
}

/// One view's pose for intrinsics `k` (its corners undistorted with them first).
fn pose(k: &Intrinsics, i: usize, v: &View<'_>) -> Result<Isometry3<f64>, StartError> {
    let ideal = undistorted(k, &v.uv);
    match v.planar {
        Some(pv) => {
            let h = homography(&pv.plane, &ideal).ok_or(StartError::Homography(i))?;
            Ok(plane_pose(k, &h) * pv.t_t_p.inverse())
        }
        None => projection(&v.t_p, &ideal)
            .and_then(|p| pose_from_projection(k, &p))
            .ok_or(StartError::Homography(i)),
    }
}

/// The start from views of which at least one is not planar: the intrinsics from the median
/// of the non-planar views' projections, each view's pose for them.
pub(crate) fn closed_form(
    views: &[View<'_>],
) -> Result<(Intrinsics, Vec<Isometry3<f64>>), StartError> {
    let mut ks: Vec<[f64; 4]> = views
        .iter()
        .filter(|v| v.planar.is_none())
        .filter_map(|v| projection(&v.t_p, &v.uv).and_then(|p| intrinsics_of(&p)))
        .collect();
    if ks.is_empty() {
        return Err(StartError::Intrinsics(
            "no view's projection determines the intrinsics (the target's non-planar views \
             are degenerate)"
                .into(),
        ));
    }
    let k: [f64; 4] = std::array::from_fn(|c| {
        ks.sort_by(|a, b| a[c].total_cmp(&b[c]));
        ks[ks.len() / 2][c]
    });
    let k = Intrinsics::pinhole(k[0], k[1], k[2], k[3]);
    let poses = poses_for(&k, views)?;
    Ok((k, poses))
}

/// Each view's pose for given intrinsics.
pub(crate) fn poses_for(
    k: &Intrinsics,
    views: &[View<'_>],
) -> Result<Vec<Isometry3<f64>>, StartError> {
    views
        .iter()
        .enumerate()
        .map(|(i, v)| pose(k, i, v))
        .collect()
}
