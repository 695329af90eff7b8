//! Planar views and their homographies: the normalized DLT (Hartley's normalization, the
//! null vector of `AᵀA` by inverse iteration) that every closed-form start of the camera
//! module builds on.

use nalgebra::{Isometry3, Matrix3, SMatrix};

/// One view as the start sees it: target points in the target's plane frame (2-D) and pixels.
#[derive(Debug, Clone)]
pub(crate) struct PlanarView {
    /// `(a, b)` of each point in the plane frame `tTp` (`t_p = tTp · (a, b, 0)`).
    pub plane: Vec<[f64; 2]>,
    /// The detected pixels.
    pub uv: Vec<[f64; 2]>,
    /// The plane frame in the target frame.
    pub t_t_p: Isometry3<f64>,
}

/// Why the closed form fails, in the problem's terms.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum StartError {
    /// View `index` (0-based among the views) has a degenerate homography.
    Homography(usize),
    /// The homographies do not determine the intrinsics.
    Intrinsics(String),
}

/// The unit vector nearest the null space of a symmetric positive semi-definite `m`, by
/// inverse iteration (a Cholesky factorization and a few triangular solves, cheaper than an
/// eigendecomposition); `None` if `m` is not positive semi-definite.
pub(crate) fn null_vector<const N: usize>(
    m: &SMatrix<f64, N, N>,
) -> Option<nalgebra::SVector<f64, N>> {
    // The shift keeps the factorization defined when the null space is exact (noise-free data).
    let shift = 1e-13 * m.trace() / N as f64;
    let chol = (m + SMatrix::<f64, N, N>::identity() * shift).cholesky()?;
    let mut v = nalgebra::SVector::<f64, N>::from_fn(|i, _| 1.0 + 0.1 * i as f64).normalize();
    // Each solve shrinks the other directions by (λ₁ + shift) / (λᵢ + shift).
    for _ in 0..6 {
        v = chol.solve(&v);
        let norm = v.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        v /= norm;
    }
    Some(v)
}

/// Hartley's normalization of 2-D points: centroid to the origin, mean distance √2.
pub(crate) fn normalization(points: &[[f64; 2]]) -> Matrix3<f64> {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p[0] / n, b + p[1] / n));
    let mean = points
        .iter()
        .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let s = if mean > 0.0 {
        std::f64::consts::SQRT_2 / mean
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

pub(crate) fn apply(t: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    [t[(0, 0)] * p[0] + t[(0, 2)], t[(1, 1)] * p[1] + t[(1, 2)]]
}

/// The homography `uv ~ H (a, b, 1)` by the normalized DLT; `None` when the points do not
/// determine it (fewer than 4, collinear, or all the same pixel).
pub(crate) fn homography(plane: &[[f64; 2]], uv: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if plane.len() < 4 {
        return None;
    }
    let (tp, tu) = (normalization(plane), normalization(uv));
    // AᵀA of the DLT rows [pᵀ, 0, −u pᵀ] and [0, pᵀ, −v pᵀ], p = (x, y, 1): its 3 × 3 blocks
    // are Σ p pᵀ weighted by 1, −u, −v and u² + v², so per point the six products of p pᵀ
    // times four weights (9 × 9 whatever the number of points).
    let mut moments = [[0.0; 6]; 4];
    for (p, q) in plane.iter().zip(uv) {
        let [x, y] = apply(&tp, *p);
        let [u, v] = apply(&tu, *q);
        let m = [x * x, x * y, x, y * y, y, 1.0];
        for (sums, w) in moments.iter_mut().zip([1.0, u, v, u * u + v * v]) {
            for (s, &mk) in sums.iter_mut().zip(&m) {
                *s += w * mk;
            }
        }
    }
    let block = |k: usize, sign: f64| {
        let [xx, xy, x, yy, y, one] = moments[k].map(|v| sign * v);
        Matrix3::new(xx, xy, x, xy, yy, y, x, y, one)
    };
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    let (pp, up, vp, ww) = (block(0, 1.0), block(1, -1.0), block(2, -1.0), block(3, 1.0));
    ata.fixed_view_mut::<3, 3>(0, 0).copy_from(&pp);
    ata.fixed_view_mut::<3, 3>(3, 3).copy_from(&pp);
    ata.fixed_view_mut::<3, 3>(0, 6).copy_from(&up);
    ata.fixed_view_mut::<3, 3>(3, 6).copy_from(&vp);
    ata.fixed_view_mut::<3, 3>(6, 6).copy_from(&ww);
    // The null vector by inverse iteration; then the smallest eigenvalue once its direction
    // is lifted to the top of the spectrum, which is the second smallest of AᵀA: a second
    // (near) null direction means the points do not pin the homography down. Two Cholesky
    // factorizations instead of a 9 × 9 eigendecomposition, in every view of every start.
    ata.fill_lower_triangle_with_upper_triangle();
    let h = null_vector(&ata)?;
    let scale = ata.trace();
    let lifted = ata + h * h.transpose() * scale;
    let v = null_vector(&lifted)?;
    let second = v.dot(&(lifted * v));
    if !(second > 1e-10 * scale) {
        return None;
    }
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let full = tu.try_inverse()? * hn * tp;
    let scale = full[(2, 2)];
    let h = if scale.abs() > 1e-12 * full.norm() {
        full / scale
    } else {
        full / full.norm()
    };
    h.iter().all(|v| v.is_finite()).then_some(h)
}
