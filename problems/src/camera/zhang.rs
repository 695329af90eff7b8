//! The closed-form start of a camera calibration from a planar target (Zhang, "A flexible new
//! technique for camera calibration", 2000), no guess needed:
//!
//! 1. the lens distortion, one two-term division model for all views, with each view's
//!    homography `H ~ K [r1 r2 t]` from the target plane to the undistorted corners
//!    ([`division`]: Gauss-Newton from no distortion and the normalized DLT). Ignored,
//!    OpenCV's `k1 ≈ −0.2` moves corners by tens of pixels and biases the focal lengths by
//!    ~10 %;
//! 2. the intrinsics from `B = K⁻ᵀ K⁻¹`: each view gives `h1ᵀ B h2 = 0` and
//!    `h1ᵀ B h1 = h2ᵀ B h2`, linear in the entries of `B` (zero skew: four unknowns up to
//!    scale, two with the principal point given);
//! 3. the principal point from step 2 where four or more views determine it (it lands within
//!    5 % of the image centre), the distortion re-centred on it and steps 1–2 repeated once;
//!    else held at the image centre, as OpenCV's start holds it;
//! 4. each view's pose from `K⁻¹ H`, the rotation projected onto SO(3), and OpenCV's
//!    `k1, k2` fitted to the division model over the corners.

use super::division;
use super::homography::{PlanarView, StartError, homography};
use super::model::Intrinsics;
use crate::geometry::nearest_rotation;
use nalgebra::{DMatrix, Isometry3, Matrix3, Translation3, Vector3};

/// The closed-form intrinsics (`k1, k2` estimated, `p1 = p2 = k3 = 0`) and each view's pose
/// `cTt`. `principal_point` is the image centre where the image size is known: the
/// distortion's centre and the principal point when the views do not pin one down (OpenCV's
/// start always holds it there).
pub(crate) fn closed_form(
    views: &[PlanarView],
    principal_point: Option<[f64; 2]>,
) -> Result<(Intrinsics, Vec<Isometry3<f64>>), StartError> {
    let count = views.iter().map(|v| v.uv.len()).sum::<usize>() as f64;
    let centroid = views
        .iter()
        .flat_map(|v| v.uv.iter())
        .fold([0.0; 2], |s, p| [s[0] + p[0] / count, s[1] + p[1] / count]);
    let first = division::fit(views, principal_point.unwrap_or(centroid))?;
    // The principal point from the homographies (Zhang's five unknowns of B), and the
    // distortion re-centred on it once (unless it is within a pixel): held at the image
    // centre instead, the focal lengths are off by up to 2 % when the true point is 20 px
    // away. Few views, or a point far from the centre, mean it is not determined: then the
    // image centre.
    let acceptable = |f: &[f64; 4]| match principal_point {
        None => true,
        Some(c) => {
            views.len() >= MIN_VIEWS_FREE_PRINCIPAL_POINT
                && (f[2] - c[0]).abs() <= MAX_PRINCIPAL_OFFSET * (2.0 * c[0] + 1.0)
                && (f[3] - c[1]).abs() <= MAX_PRINCIPAL_OFFSET * (2.0 * c[1] + 1.0)
        }
    };
    let free = |fit: &division::DivisionFit| {
        intrinsics(&fit.homographies, None)
            .ok()
            .filter(|f| acceptable(f))
    };
    let (fit, [fx, fy, cx, cy]) = match free(&first) {
        None => {
            let f = intrinsics(&first.homographies, principal_point)?;
            (first, f)
        }
        Some(f) if (f[2] - first.centre[0]).hypot(f[3] - first.centre[1]) < 1.0 => (first, f),
        Some(f) => {
            let again = first.recentred(views, [f[2], f[3]])?;
            match free(&again) {
                Some(g) => (again, g),
                None => (first, f),
            }
        }
    };
    let mut k = Intrinsics::pinhole(fx, fy, cx, cy);
    // k1, k2 of the polynomial model that matches the division model over the corners:
    // x_d − x_u = x_u (k1 r_u² + k2 r_u⁴) in normalized coordinates.
    let (mut a, mut b) = (
        nalgebra::Matrix2::<f64>::zeros(),
        nalgebra::Vector2::zeros(),
    );
    for d in views.iter().flat_map(|v| v.uv.iter()) {
        let u = fit.undistort(*d);
        let xu = [(u[0] - k.cx) / k.fx, (u[1] - k.cy) / k.fy];
        let xd = [(d[0] - k.cx) / k.fx, (d[1] - k.cy) / k.fy];
        let r2 = xu[0] * xu[0] + xu[1] * xu[1];
        for c in 0..2 {
            let row = nalgebra::Vector2::new(xu[c] * r2, xu[c] * r2 * r2);
            a += row * row.transpose();
            b += row * (xd[c] - xu[c]);
        }
    }
    if let Some(d) = a.try_inverse().map(|inv| inv * b) {
        if d.iter().all(|v| v.is_finite()) {
            (k.k1, k.k2) = (d[0], d[1]);
        }
    }
    let planes: Vec<Isometry3<f64>> = fit.homographies.iter().map(|h| plane_pose(&k, h)).collect();
    // Face-on views map the target by affine homographies, which say nothing of the focal
    // length: from them Zhang's system returns what the noise makes of it (tens of times the
    // truth, or no real value). The tilts hold whatever that focal length is.
    let max_tilt = planes
        .iter()
        .map(|p| (p.rotation * Vector3::z()).z.abs().min(1.0).acos())
        .fold(0.0, f64::max);
    if max_tilt < MIN_FOCAL_TILT {
        return Err(StartError::Intrinsics(format!(
            "every view is within {:.0}° of fronto-parallel: the homographies do not determine \
             the focal length (it trades off against the distance); tilt the target by 20–45 \
             degrees about different axes",
            MIN_FOCAL_TILT.to_degrees()
        )));
    }
    let poses = planes
        .iter()
        .zip(views)
        .map(|(c_t_p, v)| c_t_p * v.t_t_p.inverse())
        .collect();
    Ok((k, poses))
}

/// Views below which the principal point is held at the image centre: four views give four
/// redundant constraints on Zhang's four free intrinsics; with three, the free point made the
/// start worse on generated sets.
const MIN_VIEWS_FREE_PRINCIPAL_POINT: usize = 4;

/// The largest offset of a free principal point from the image centre, as a fraction of the
/// image's size per axis, before the start holds it at the centre instead: lenses put it
/// within a few percent; farther means the views did not determine it.
const MAX_PRINCIPAL_OFFSET: f64 = 0.05;

/// The corners with the distortion of `k` removed, in pixels of the ideal pinhole.
pub(crate) fn undistorted(k: &Intrinsics, uv: &[[f64; 2]]) -> Vec<[f64; 2]> {
    uv.iter()
        .map(|p| match k.undistort(*p) {
            Some([x, y]) => [k.fx * x + k.cx, k.fy * y + k.cy],
            None => *p,
        })
        .collect()
}

/// The focal length of square pixels (`fx = fy`, no skew) with the principal point at
/// `centre`, from the views Zhang's closed form cannot use (one view, or views parallel to each
/// other): each homography `H ~ K [r1 r2 t]` gives `h1ᵀ B h2 = 0` and `h1ᵀ B h1 = h2ᵀ B h2` with
/// `B = K⁻ᵀK⁻¹`, linear in `1/f²` once `H` is moved to the principal point. `None` where they
/// do not determine it (every view fronto-parallel: `f` trades with the distance).
pub(crate) fn square_pixel_focal(views: &[PlanarView], centre: [f64; 2]) -> Option<f64> {
    let hs: Vec<Matrix3<f64>> = views
        .iter()
        .filter_map(|v| homography(&v.plane, &v.uv))
        .collect();
    let (mut aa, mut ab, mut scale2) = (0.0, 0.0, 0.0);
    let mut rows = Vec::new();
    for h in &hs {
        let shift = Matrix3::new(1.0, 0.0, -centre[0], 0.0, 1.0, -centre[1], 0.0, 0.0, 1.0);
        let g = shift * h;
        let g = g / g.norm();
        let (a, b) = (g.column(0), g.column(1));
        // a_i u + b_i = 0, u = 1/f²: the image-plane parts scaled by u, the third row not.
        rows.push((a[0] * b[0] + a[1] * b[1], a[2] * b[2]));
        rows.push((
            a[0] * a[0] + a[1] * a[1] - b[0] * b[0] - b[1] * b[1],
            a[2] * a[2] - b[2] * b[2],
        ));
        scale2 += a[0] * a[0] + a[1] * a[1] + b[0] * b[0] + b[1] * b[1];
    }
    for (a, b) in &rows {
        aa += a * a;
        ab += a * b;
    }
    // Fronto-parallel views have a = 0 in both rows (r1, r2 in the image plane): nothing to
    // solve from.
    if rows.is_empty() || !(aa > 1e-12 * scale2 * scale2) {
        return None;
    }
    let u = -ab / aa;
    if !(u > 0.0 && u.is_finite()) {
        return None;
    }
    let f = 1.0 / u.sqrt();
    // Both rows scale with the square of the views' tilt: below a few degrees the noise sets f
    // (a fronto-parallel set's many times the truth), so none. The tilt is measured with a
    // focal length of the image's size, not with `f`: a wrong, long `f` reads the same
    // perspective as a large tilt.
    let typical = 2.0 * centre[0].max(centre[1]).max(1.0);
    let k = Intrinsics::pinhole(typical, typical, centre[0], centre[1]);
    let tilt = hs
        .iter()
        .map(|h| {
            let r = plane_pose(&k, h).rotation.to_rotation_matrix();
            r[(2, 0)].hypot(r[(2, 1)])
        })
        .fold(0.0, f64::max);
    (tilt > MIN_FOCAL_TILT.sin()).then_some(f)
}

/// The least tilt (rad) of some view for [`square_pixel_focal`] to trust the focal length.
const MIN_FOCAL_TILT: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// `(fx, fy, cx, cy)` from the homographies (zero skew).
fn intrinsics(
    hs: &[Matrix3<f64>],
    principal_point: Option<[f64; 2]>,
) -> Result<[f64; 4], StartError> {
    // Work in pixels scaled to about 1 around the principal point (or the homographies'
    // centre): B's entries then have comparable size.
    let centre = principal_point.unwrap_or_else(|| {
        let n = hs.len() as f64;
        hs.iter().fold([0.0; 2], |c, h| {
            [
                c[0] + h[(0, 2)] / h[(2, 2)] / n,
                c[1] + h[(1, 2)] / h[(2, 2)] / n,
            ]
        })
    });
    let scale = hs
        .iter()
        .map(|h| (h[(0, 0)].abs() + h[(1, 1)].abs()) / h[(2, 2)].abs().max(1e-300))
        .sum::<f64>()
        / hs.len() as f64;
    let scale = if scale.is_finite() && scale > 0.0 {
        1.0 / scale
    } else {
        1.0
    };
    let n = Matrix3::new(
        scale,
        0.0,
        -scale * centre[0],
        0.0,
        scale,
        -scale * centre[1],
        0.0,
        0.0,
        1.0,
    );
    let hs: Vec<Matrix3<f64>> = hs.iter().map(|h| n * h).collect();
    // v_ij · b = h_iᵀ B h_j for b = [B11, B22, B13, B23, B33] (B12 = 0: zero skew).
    let v = |h: &Matrix3<f64>, i: usize, j: usize| {
        let (a, b) = (h.column(i), h.column(j));
        [
            a[0] * b[0],
            a[1] * b[1],
            a[2] * b[0] + a[0] * b[2],
            a[2] * b[1] + a[1] * b[2],
            a[2] * b[2],
        ]
    };
    let unknowns: &[usize] = if principal_point.is_some() {
        &[0, 1, 4]
    } else {
        &[0, 1, 2, 3, 4]
    };
    let mut rows = Vec::with_capacity(2 * hs.len());
    for h in &hs {
        let (v12, v11, v22) = (v(h, 0, 1), v(h, 0, 0), v(h, 1, 1));
        rows.push(unknowns.iter().map(|&c| v12[c]).collect::<Vec<_>>());
        rows.push(unknowns.iter().map(|&c| v11[c] - v22[c]).collect());
    }
    if rows.len() < unknowns.len() - 1 {
        return Err(StartError::Intrinsics(format!(
            "{} views give {} constraints on the {} intrinsics: add views",
            hs.len(),
            rows.len(),
            unknowns.len() - 1
        )));
    }
    let m = DMatrix::from_fn(rows.len().max(unknowns.len()), unknowns.len(), |r, c| {
        rows.get(r).map_or(0.0, |row| row[c])
    });
    let svd = m.svd(false, true);
    let vt = svd
        .v_t
        .ok_or_else(|| StartError::Intrinsics("SVD failed".into()))?;
    let mut order: Vec<usize> = (0..unknowns.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]));
    let (s0, s1) = (svd.singular_values[order[0]], svd.singular_values[order[1]]);
    if !(s1 > 1e-9 * svd.singular_values.max()) || !s0.is_finite() {
        return Err(StartError::Intrinsics(
            "the views' homographies do not determine the focal lengths (views nearly \
             parallel to each other: tilt the target about different axes)"
                .into(),
        ));
    }
    let sol = vt.row(order[0]);
    let mut b = [0.0; 5];
    for (k, &c) in unknowns.iter().enumerate() {
        b[c] = sol[k];
    }
    let [b11, b22, b13, b23, b33] = b;
    let (cx, cy) = (-b13 / b11, -b23 / b22);
    let lambda = b33 + b13 * cx + b23 * cy;
    let (fx2, fy2) = (lambda / b11, lambda / b22);
    if !(fx2 > 0.0 && fy2 > 0.0) {
        return Err(StartError::Intrinsics(
            "the homographies give no real focal length (views nearly fronto-parallel or \
             too few views: tilt the target by 20–45 degrees about different axes)"
                .into(),
        ));
    }
    let (fx, fy) = (fx2.sqrt() / scale, fy2.sqrt() / scale);
    let (cx, cy) = (cx / scale + centre[0], cy / scale + centre[1]);
    Ok([fx, fy, cx, cy])
}

/// The target plane's pose in the camera from `H ~ K [r1 r2 t]`, in front of the camera.
pub(crate) fn plane_pose(k: &Intrinsics, h: &Matrix3<f64>) -> Isometry3<f64> {
    let k_inv = k.pinhole_inverse();
    let a = k_inv * h;
    let (a1, a2, a3): (Vector3<f64>, Vector3<f64>, Vector3<f64>) =
        (a.column(0).into(), a.column(1).into(), a.column(2).into());
    let mut s = 2.0 / (a1.norm() + a2.norm());
    if a3.z * s < 0.0 {
        s = -s;
    }
    let (r1, r2, t) = (a1 * s, a2 * s, a3 * s);
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    Isometry3::from_parts(Translation3::from(t), nearest_rotation(&r))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One view of a 9 × 6 board (25 mm) at `pose` through a pinhole of `f` at (640, 512).
    fn view(f: f64, pose: &Isometry3<f64>) -> PlanarView {
        let mut plane = Vec::new();
        let mut uv = Vec::new();
        for j in 0..6 {
            for i in 0..9 {
                let p = [i as f64 * 0.025, j as f64 * 0.025];
                let c = pose * nalgebra::Point3::new(p[0], p[1], 0.0);
                plane.push(p);
                uv.push([f * c.x / c.z + 640.0, f * c.y / c.z + 512.0]);
            }
        }
        PlanarView {
            plane,
            uv,
            t_t_p: Isometry3::identity(),
        }
    }

    #[test]
    fn one_tilted_view_gives_the_focal_length_and_fronto_parallel_views_none() {
        let centre = [640.0, 512.0];
        let tilted = Isometry3::new(Vector3::new(-0.1, -0.06, 0.5), Vector3::new(0.5, 0.3, 0.0));
        let f = square_pixel_focal(&[view(1100.0, &tilted)], centre).unwrap();
        assert!((f - 1100.0).abs() < 1e-6 * 1100.0, "{f}");
        // Fronto-parallel, and tilted by less than the threshold: f is not trusted.
        for angle in [0.0, 0.03] {
            let pose = Isometry3::new(Vector3::new(-0.1, -0.06, 0.5), Vector3::x() * angle);
            let views: Vec<PlanarView> = (0..3).map(|_| view(1100.0, &pose)).collect();
            assert_eq!(square_pixel_focal(&views, centre), None, "{angle}");
        }
    }

    #[test]
    fn the_principal_point_is_found_where_the_views_determine_it_else_held() {
        // Noise-free views through f = 1100 at (640, 512).
        let views: Vec<PlanarView> = [
            Vector3::new(0.5, 0.3, 0.0),
            Vector3::new(-0.4, 0.2, 0.3),
            Vector3::new(0.1, -0.5, -0.2),
            Vector3::new(-0.2, -0.3, 0.1),
            Vector3::new(0.3, -0.2, 0.4),
        ]
        .iter()
        .map(|r| view(1100.0, &Isometry3::new(Vector3::new(-0.1, -0.06, 0.5), *r)))
        .collect();
        let at = |views: &[PlanarView], centre: [f64; 2]| {
            let (k, _) = closed_form(views, Some(centre)).unwrap();
            [k.cx, k.cy, k.fx]
        };
        // The image centre 20 px away: the views' own point, and the focal length exact.
        let [cx, cy, fx] = at(&views, [620.0, 500.0]);
        assert!(
            (cx - 640.0).abs() < 1e-6 && (cy - 512.0).abs() < 1e-6 && (fx - 1100.0).abs() < 1e-6,
            "{cx} {cy} {fx}"
        );
        // 100 px away (more than 5 % of the image width), or three views: the image centre.
        assert_eq!(at(&views, [540.0, 512.0])[..2], [540.0, 512.0]);
        assert_eq!(at(&views[..3], [620.0, 500.0])[..2], [620.0, 500.0]);
    }
}
