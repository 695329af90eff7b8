//! The closed-form start of the wide-angle models (fisheye, double sphere, EUCM), which needs
//! no guess and works past 90° from the axis, where a pinhole's homographies do not exist.
//!
//! It follows Scaramuzza, Martinelli and Siegwart (2006): about the centre `c` (the image
//! centre, or the corners' when the size is unknown), a corner `(u', v') = uv − c` is the image
//! of the ray `(u', v', f(ρ))`, `ρ = |(u', v')|`, `f` a polynomial. For a planar target point
//! `(a, b)` in a view with pose `[r1 r2 t]`, `λ (u', v', f(ρ)) = a r1 + b r2 + t`.
//!
//! 1. Per view, the third row of the cross product, `u' (r21 a + r22 b + t2) − v' (r11 a + r12 b
//!    + t1) = 0`, is linear and free of `f`: the null vector of a 6-column system.
//! 2. `r31, r32` follow from `r1 ⊥ r2`, `|r1| = |r2|` (up to one sign, chosen per view by which
//!    fits step 3 better).
//! 3. The other two rows are linear in `f`'s coefficients and each view's `t3`: one small least
//!    squares over all views, each `t3` eliminated.
//! 4. The angle θ of every corner from the axis then follows, and the model's radial function
//!    is fitted to `(θ, ρ)` linearly: Kannala–Brandt's `ρ = f (θ + k1 θ³ + k2 θ⁵)`; for the
//!    unified models, linear in `(α, f)` at each `ξ` (double sphere) or `β` (EUCM) of a scan.
//! 5. Each view's pose from its rays under that camera: the homography from the plane to the
//!    rays (a DLT on `ray × H (a, b, 1) = 0`), decomposed.

use super::homography::{PlanarView, StartError, apply, normalization, null_vector};
use super::lens::{Camera, CameraModel};
use crate::geometry::nearest_rotation;
use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Translation3, Vector3};

/// The first two rows of a view's `[r1 r2 t]` (normalized plane coordinates, `|r1| = 1`) and
/// the two choices of `(r31, r32)`.
struct Rows {
    r: [f64; 6],
    r3: [f64; 2],
}

/// Corners of a view about the centre in units of `scale`, and the plane normalized.
struct Centred {
    uv: Vec<[f64; 2]>,
    plane: Vec<[f64; 2]>,
}

/// A start: the camera and each view's `cTt`.
pub(crate) type Start = (Camera, Vec<Isometry3<f64>>);

/// The polynomial `f(ρ) = a0 + a2 ρ² + a3 ρ³ + a4 ρ⁴` (Scaramuzza's, without `a1`).
const POLY: usize = 4;

fn powers(rho: f64) -> [f64; POLY] {
    [1.0, rho * rho, rho * rho * rho, rho * rho * rho * rho]
}

/// Step 1 and 2 of one view; `None` where its corners do not determine them.
fn rows(v: &Centred) -> Option<Rows> {
    let mut m = SMatrix::<f64, 6, 6>::zeros();
    for (p, q) in v.plane.iter().zip(&v.uv) {
        let row = SVector::<f64, 6>::from([
            -q[1] * p[0],
            -q[1] * p[1],
            q[0] * p[0],
            q[0] * p[1],
            -q[1],
            q[0],
        ]);
        m += row * row.transpose();
    }
    let x = null_vector(&m)?;
    let [r11, r12, r21, r22, t1, t2] = [x[0], x[1], x[2], x[3], x[4], x[5]];
    // r31 r32 = −(r11 r12 + r21 r22) = b, r31² − r32² = (r12² + r22²) − (r11² + r21²) = c.
    let b = -(r11 * r12 + r21 * r22);
    let c = (r12 * r12 + r22 * r22) - (r11 * r11 + r21 * r21);
    let z = 0.5 * (c + (c * c + 4.0 * b * b).sqrt());
    let (r31, r32) = if z > 1e-12 * (r11 * r11 + r21 * r21 + r12 * r12 + r22 * r22) {
        let r31 = z.sqrt();
        (r31, b / r31)
    } else {
        (0.0, (-c).max(0.0).sqrt())
    };
    let norm = (r11 * r11 + r21 * r21 + r31 * r31).sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return None;
    }
    let mut r = [r11, r12, r21, r22, t1, t2].map(|v| v / norm);
    // λ > 0: the corners lie where the rows put them, not opposite.
    let side: f64 = v
        .plane
        .iter()
        .zip(&v.uv)
        .map(|(p, q)| {
            q[0] * (r[0] * p[0] + r[1] * p[1] + r[4]) + q[1] * (r[2] * p[0] + r[3] * p[1] + r[5])
        })
        .sum();
    if side < 0.0 {
        r = r.map(|v| -v);
    }
    Some(Rows {
        r,
        r3: [r31 / norm, r32 / norm],
    })
}

/// One view's normal equations of step 3 over `[a (POLY), t3]`, for `r3` = `sign · rows.r3`.
struct Normal {
    gg: SMatrix<f64, POLY, POLY>,
    gh: SVector<f64, POLY>,
    hh: f64,
    gy: SVector<f64, POLY>,
    hy: f64,
    yy: f64,
}

fn normal(v: &Centred, rows: &Rows, sign: f64) -> Normal {
    let r = &rows.r;
    let (r31, r32) = (sign * rows.r3[0], sign * rows.r3[1]);
    let mut n = Normal {
        gg: SMatrix::zeros(),
        gh: SVector::zeros(),
        hh: 0.0,
        gy: SVector::zeros(),
        hy: 0.0,
        yy: 0.0,
    };
    for (p, q) in v.plane.iter().zip(&v.uv) {
        let pw = SVector::<f64, POLY>::from(powers(q[0].hypot(q[1])));
        let q3 = r31 * p[0] + r32 * p[1];
        let rr = [
            r[0] * p[0] + r[1] * p[1] + r[4],
            r[2] * p[0] + r[3] * p[1] + r[5],
        ];
        // f(ρ) R_c − q_c t3 = q_c Q for the rows c = 1, 2.
        for c in 0..2 {
            let g = pw * rr[c];
            let (h, y) = (-q[c], q[c] * q3);
            n.gg += g * g.transpose();
            n.gh += g * h;
            n.hh += h * h;
            n.gy += g * y;
            n.hy += h * y;
            n.yy += y * y;
        }
    }
    n
}

/// Step 3 over some views' normal equations: `a` and each view's `t3`, and the residual sum
/// of squares; `None` where singular.
fn solve(normals: &[&Normal]) -> Option<(SVector<f64, POLY>, Vec<f64>, f64)> {
    let mut a = SMatrix::<f64, POLY, POLY>::zeros();
    let mut b = SVector::<f64, POLY>::zeros();
    for n in normals {
        if !(n.hh > 0.0) {
            return None;
        }
        a += n.gg - n.gh * n.gh.transpose() / n.hh;
        b += n.gy - n.gh * (n.hy / n.hh);
    }
    let x = a.cholesky()?.solve(&b);
    let t3: Vec<f64> = normals
        .iter()
        .map(|n| (n.hy - n.gh.dot(&x)) / n.hh)
        .collect();
    let rss = normals
        .iter()
        .zip(&t3)
        .map(|(n, &t)| {
            // ‖G x + h t − y‖² from the normal equations.
            x.dot(&(n.gg * x)) + n.hh * t * t + n.yy + 2.0 * t * n.gh.dot(&x)
                - 2.0 * x.dot(&n.gy)
                - 2.0 * t * n.hy
        })
        .sum();
    x.iter().all(|v| v.is_finite()).then_some((x, t3, rss))
}

/// The start of a wide-angle `model` from planar views about `centre` (pixels): of the
/// [`candidates`], the one whose corners reproject best.
pub(crate) fn closed_form(
    views: &[PlanarView],
    centre: [f64; 2],
    model: CameraModel,
) -> Result<(Camera, Vec<Isometry3<f64>>), StartError> {
    let mut best: Option<(f64, Camera, Vec<Isometry3<f64>>)> = None;
    for (camera, poses) in candidates(views, centre, model)? {
        let cost = reprojection_cost(&camera, views, &poses);
        if best.as_ref().is_none_or(|b| cost < b.0) {
            best = Some((cost, camera, poses));
        }
    }
    let (_, camera, poses) = best.expect("candidates returns one or more");
    Ok((camera, poses))
}

/// The starts of a wide-angle `model` with their poses: one for the fisheye and EUCM, one per
/// branch of ξ for the double sphere (the fit from each is compared by
/// [`CameraData::calibrate`](super::CameraData::calibrate): the start's reprojection error
/// does not tell the branches apart).
pub(crate) fn candidates(
    views: &[PlanarView],
    centre: [f64; 2],
    model: CameraModel,
) -> Result<Vec<Start>, StartError> {
    let scale = views
        .iter()
        .flat_map(|v| v.uv.iter())
        .map(|p| (p[0] - centre[0]).hypot(p[1] - centre[1]))
        .fold(0.0, f64::max);
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(StartError::Intrinsics(
            "the corners do not spread over the image".into(),
        ));
    }
    let centred: Vec<Centred> = views
        .iter()
        .map(|v| {
            let t = normalization(&v.plane);
            Centred {
                uv: v
                    .uv
                    .iter()
                    .map(|p| [(p[0] - centre[0]) / scale, (p[1] - centre[1]) / scale])
                    .collect(),
                plane: v.plane.iter().map(|p| apply(&t, *p)).collect(),
            }
        })
        .collect();
    // Steps 1–2 where a view has enough corners (5 unknowns up to scale).
    let found: Vec<(usize, Rows)> = centred
        .iter()
        .enumerate()
        .filter(|(_, v)| v.uv.len() >= 6)
        .filter_map(|(i, v)| rows(v).map(|r| (i, r)))
        .collect();
    // Step 3: each view's sign of (r31, r32). Flipping it flips f and t3 with it (the
    // equations stay true), so the residual cannot choose: f(0) > 0 does (a ray through the
    // centre looks forward), from the view alone; then all views together.
    let chosen: Vec<(usize, &Rows, Normal, f64)> = found
        .iter()
        .filter_map(|(i, r)| {
            let plus = normal(&centred[*i], r, 1.0);
            let (a, _, _) = solve(&[&plus])?;
            Some(if a[0] < 0.0 {
                (*i, r, normal(&centred[*i], r, -1.0), -1.0)
            } else {
                (*i, r, plus, 1.0)
            })
        })
        .collect();
    let fronto = || {
        StartError::Intrinsics(
            "the views do not determine the focal length (all nearly fronto-parallel, or too \
             few corners per view); tilt the target by 20–45° about different axes"
                .into(),
        )
    };
    let normals: Vec<&Normal> = chosen.iter().map(|c| &c.2).collect();
    let (a, t3, _) = solve(&normals).ok_or_else(fronto)?;
    if !(a[0] > 0.0) {
        return Err(fronto());
    }
    // Step 4: (θ, ρ) of every corner, ρ in pixels.
    let mut samples = Vec::new();
    for ((i, rows, _, sign), t3) in chosen.iter().zip(&t3) {
        let r = &rows.r;
        for (p, q) in centred[*i].plane.iter().zip(&centred[*i].uv) {
            let x = r[0] * p[0] + r[1] * p[1] + r[4];
            let y = r[2] * p[0] + r[3] * p[1] + r[5];
            let z = sign * (rows.r3[0] * p[0] + rows.r3[1] * p[1]) + t3;
            samples.push((x.hypot(y).atan2(z), scale * q[0].hypot(q[1])));
        }
    }
    let found: Vec<Start> = radial_fit(model, &samples, centre)
        .into_iter()
        .filter_map(|camera| Some((camera.clone(), poses_for(&camera, views).ok()?)))
        .collect();
    if found.is_empty() {
        return Err(fronto());
    }
    Ok(found)
}

/// Σ‖uv(camera, pose) − uv‖² over the views' corners (infinite where one is out of view).
fn reprojection_cost(camera: &Camera, views: &[PlanarView], poses: &[Isometry3<f64>]) -> f64 {
    views
        .iter()
        .zip(poses)
        .map(|(v, pose)| {
            let c_t_p = pose * v.t_t_p;
            v.plane
                .iter()
                .zip(&v.uv)
                .map(|(p, q)| {
                    let c = c_t_p * nalgebra::Point3::new(p[0], p[1], 0.0);
                    camera.project([c.x, c.y, c.z]).map_or(f64::INFINITY, |u| {
                        (u[0] - q[0]).powi(2) + (u[1] - q[1]).powi(2)
                    })
                })
                .sum::<f64>()
        })
        .sum()
}

/// Step 4's linear fits of the model's radial function to `(θ, ρ)` samples: the candidates
/// (one for the fisheye; the double sphere's best on each branch of ξ, whose minima are
/// separate: a start at ξ = 0 ends at ξ = +0.23 for a lens of ξ = −0.17).
fn radial_fit(model: CameraModel, samples: &[(f64, f64)], centre: [f64; 2]) -> Vec<Camera> {
    let [cx, cy] = centre;
    match model {
        CameraModel::Fisheye => {
            // ρ = f θ + (f k1) θ³ + (f k2) θ⁵.
            let mut a = Matrix3::<f64>::zeros();
            let mut b = Vector3::<f64>::zeros();
            for &(t, rho) in samples {
                let g = Vector3::new(t, t.powi(3), t.powi(5));
                a += g * g.transpose();
                b += g * rho;
            }
            let Some(x) = a.cholesky().map(|c| c.solve(&b)) else {
                return Vec::new();
            };
            let f = x[0];
            (f > 0.0)
                .then(|| Camera {
                    model,
                    params: vec![f, f, cx, cy, x[1] / f, x[2] / f, 0.0, 0.0],
                })
                .into_iter()
                .collect()
        }
        CameraModel::DoubleSphere | CameraModel::Eucm => {
            // For a unit ray at θ the image radius is ρ = f sin θ / (α d + (1 − α) k): double
            // sphere k = ξ + cos θ, d = √(sin²θ + k²); EUCM k = cos θ, d = √(β sin²θ + cos²θ).
            // At a fixed ξ (β) that is linear in (α, f): α ρ (d − k) − f sin θ = −ρ k. The
            // shape parameter is scanned (its branches are separate minima of the fit: a
            // start at ξ = 0 ends at ξ = +0.23 for a lens of ξ = −0.17), the best of the
            // linear fits by their error in ρ kept, per branch (ξ < 0 and ξ ≥ 0).
            // ξ = 0 itself is left out: there a change of ξ is, to first order, one of f and
            // α (the branches meet), and a fit started there stalls on that ridge.
            let shapes: Vec<f64> = if model == CameraModel::DoubleSphere {
                (-60..=90)
                    .filter(|i: &i32| i.abs() >= 5)
                    .map(|i| i as f64 * 0.01)
                    .collect()
            } else {
                (1..=60).map(|i| i as f64 * 0.05).collect()
            };
            let geometry = |shape: f64, t: f64| {
                let (s, c) = t.sin_cos();
                if model == CameraModel::DoubleSphere {
                    let k = shape + c;
                    ((s * s + k * k).sqrt(), k)
                } else {
                    ((shape * s * s + c * c).sqrt(), c)
                }
            };
            let mut best: [Option<(f64, [f64; 3])>; 2] = [None, None];
            for shape in shapes {
                let mut a = nalgebra::Matrix2::<f64>::zeros();
                let mut b = nalgebra::Vector2::<f64>::zeros();
                for &(t, rho) in samples {
                    let (d, k) = geometry(shape, t);
                    let g = nalgebra::Vector2::new(rho * (d - k), -t.sin());
                    a += g * g.transpose();
                    b += g * (-rho * k);
                }
                let Some(x) = a.cholesky().map(|c| c.solve(&b)) else {
                    continue;
                };
                let (alpha, f) = (x[0].clamp(0.0, 0.95), x[1]);
                if !(f > 0.0) {
                    continue;
                }
                let err: f64 = samples
                    .iter()
                    .map(|&(t, rho)| {
                        let (d, k) = geometry(shape, t);
                        let den = alpha * d + (1.0 - alpha) * k;
                        if den > 0.0 {
                            (rho - f * t.sin() / den).powi(2)
                        } else {
                            f64::INFINITY
                        }
                    })
                    .sum();
                let branch = &mut best[usize::from(shape >= 0.0)];
                if err.is_finite() && branch.is_none_or(|(e, _)| err < e) {
                    *branch = Some((err, [shape, alpha, f]));
                }
            }
            best.into_iter()
                .flatten()
                .map(|(_, [shape, alpha, f])| {
                    let d = if model == CameraModel::Eucm {
                        [alpha, shape]
                    } else {
                        [shape, alpha]
                    };
                    Camera {
                        model,
                        params: vec![f, f, cx, cy, d[0], d[1]],
                    }
                })
                .collect()
        }
        _ => Vec::new(),
    }
}

/// Each view's pose `cTt` under `camera`, from the homography of its plane to its corners'
/// rays (step 5).
pub(crate) fn poses_for(
    camera: &Camera,
    views: &[PlanarView],
) -> Result<Vec<Isometry3<f64>>, StartError> {
    views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let (plane, rays): (Vec<[f64; 2]>, Vec<[f64; 3]>) = v
                .plane
                .iter()
                .zip(&v.uv)
                .filter_map(|(p, q)| Some((*p, camera.unproject(*q)?)))
                .unzip();
            let c_t_p = plane_pose(&plane, &rays).ok_or(StartError::Homography(i))?;
            Ok(c_t_p * v.t_t_p.inverse())
        })
        .collect()
}

/// The plane's pose from points `(a, b)` on it and the unit rays that see them; `None` with
/// fewer than 4 or a degenerate set.
fn plane_pose(plane: &[[f64; 2]], rays: &[[f64; 3]]) -> Option<Isometry3<f64>> {
    if plane.len() < 4 {
        return None;
    }
    let t = normalization(plane);
    let mut m = SMatrix::<f64, 9, 9>::zeros();
    for (p, r) in plane.iter().zip(rays) {
        let q = apply(&t, *p);
        let q = [q[0], q[1], 1.0];
        // The rows of ray × (H q) = 0 over H's rows [h1, h2, h3].
        let mut rows = [SVector::<f64, 9>::zeros(); 3];
        for c in 0..3 {
            rows[0][6 + c] = r[1] * q[c];
            rows[0][3 + c] = -r[2] * q[c];
            rows[1][c] = r[2] * q[c];
            rows[1][6 + c] = -r[0] * q[c];
            rows[2][3 + c] = r[0] * q[c];
            rows[2][c] = -r[1] * q[c];
        }
        for row in &rows {
            m += row * row.transpose();
        }
    }
    let h = null_vector(&m)?;
    let h = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]) * t;
    let (c1, c2, c3): (Vector3<f64>, Vector3<f64>, Vector3<f64>) =
        (h.column(0).into(), h.column(1).into(), h.column(2).into());
    let mut s = 2.0 / (c1.norm() + c2.norm());
    if !s.is_finite() {
        return None;
    }
    // In front of the rays: H (a, b, 1) along each ray, not against it.
    let along: f64 = plane
        .iter()
        .zip(rays)
        .map(|(p, r)| (h * Vector3::new(p[0], p[1], 1.0)).dot(&Vector3::from(*r)))
        .sum();
    if along < 0.0 {
        s = -s;
    }
    let (r1, r2) = (c1 * s, c2 * s);
    let rot = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    Some(Isometry3::from_parts(
        Translation3::from(c3 * s),
        nearest_rotation(&rot),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraData;

    #[test]
    fn the_start_is_near_the_focal_length_past_90_degrees() {
        for (model, params) in [
            (
                CameraModel::Fisheye,
                vec![330.0, 331.0, 642.0, 509.0, 0.04, -0.008, 0.002, -0.0005],
            ),
            (
                CameraModel::DoubleSphere,
                vec![280.0, 281.0, 642.0, 509.0, -0.15, 0.58],
            ),
            (
                CameraModel::Eucm,
                vec![380.0, 381.0, 642.0, 509.0, 0.62, 1.05],
            ),
        ] {
            let truth = Camera::new(model, params).unwrap();
            for seed in 1..=5 {
                let (data, _) = CameraData::synthetic_lens(&truth, 20, 0.3, 95.0, seed);
                let views: Vec<PlanarView> = data
                    .planar_views()
                    .into_iter()
                    .map(Option::unwrap)
                    .collect();
                let found = candidates(&views, [639.5, 511.5], model)
                    .unwrap_or_else(|e| panic!("{model} seed {seed}: {e:?}"));
                assert!(found.iter().all(|(_, poses)| poses.len() == 20));
                // The fisheye's start is its own model (within 5 %, issue 42's bar); the unified
                // models' ξ (β) trades with f over these angles: one of the starts (the double
                // sphere has one per branch of ξ) is within 20 %.
                let bar = if model == CameraModel::Fisheye {
                    0.05
                } else {
                    0.2
                };
                let closest = found
                    .iter()
                    .map(|(c, _)| (c.params[0] / truth.params[0] - 1.0).abs())
                    .fold(f64::INFINITY, f64::min);
                assert!(closest < bar, "{model} seed {seed}: fx off by {closest}");
            }
        }
    }
}
