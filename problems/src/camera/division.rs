//! The lens distortion of the closed-form start, found before any intrinsics are known: one
//! two-term division model for all views,
//!
//! `p_u = c + (p_d − c) / g`, `g = 1 + λ1 r² + λ2 r⁴`, `r = |p_d − c| / s`,
//!
//! that makes every view's corners the image of the flat target under a homography (a pinhole
//! maps a plane by a homography; distortion bends its lines: the plumb-line idea). It is fitted
//! by Gauss-Newton over `(λ1, λ2)` and every view's homography together, the homographies
//! eliminated per view (the Schur complement of their 8 × 8 blocks, as a bundle adjuster
//! eliminates points), starting from no distortion and each view's DLT homography.
//!
//! The residual of a corner is `g q − d`: `d = (p_d − c)/s` the corner and `q` the homography's
//! image of its target point, both about `c` in units of `s`. It is the corner's distance from
//! the model in the image, to first order, and it is linear in `λ`, so the fit converges in a
//! few steps. One model for all views is what makes `λ2` determined: fitted per view, the two
//! terms trade off against each other and against each homography.

use super::homography::{PlanarView, StartError, apply, homography, normalization};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2};

/// A fitted division model and each view's homography of the undistorted corners.
#[derive(Debug, Clone)]
pub(crate) struct DivisionFit {
    /// The distortion centre `c` (pixels).
    pub centre: [f64; 2],
    /// The unit `s` of `r` (pixels): the largest distance of a corner from `c`.
    pub scale: f64,
    /// `(λ1, λ2)`.
    pub lambda: [f64; 2],
    /// Per view, `H` with `p_u ~ H (a, b, 1)` in pixels, `(a, b)` the target's plane
    /// coordinates.
    pub homographies: Vec<Matrix3<f64>>,
}

impl DivisionFit {
    /// The pixel `p_d` with the model's distortion removed.
    pub fn undistort(&self, p: [f64; 2]) -> [f64; 2] {
        let d = [
            (p[0] - self.centre[0]) / self.scale,
            (p[1] - self.centre[1]) / self.scale,
        ];
        let g = factor(self.lambda, d[0] * d[0] + d[1] * d[1]);
        [
            self.centre[0] + self.scale * d[0] / g,
            self.centre[1] + self.scale * d[1] / g,
        ]
    }

    /// The model fitted again about another `centre`, from this one's λ and homographies.
    pub fn recentred(
        &self,
        views: &[PlanarView],
        centre: [f64; 2],
    ) -> Result<DivisionFit, StartError> {
        let data = prepare(views, centre, self.scale);
        let from_pixels = to_pixels(centre, self.scale).try_inverse();
        let moved: Option<Vec<Matrix3<f64>>> = data
            .iter()
            .zip(&self.homographies)
            .map(|(v, h)| unit_h33(from_pixels? * h * v.tp.try_inverse()?))
            .collect();
        let hs = match moved {
            Some(hs) => hs,
            None => dlt_homographies(views, &data)?,
        };
        Ok(refine(&data, hs, self.lambda, centre, self.scale))
    }
}

/// `g = 1 + λ1 r² + λ2 r⁴`: the corner's distance from the centre over the undistorted one's.
fn factor(lambda: [f64; 2], r2: f64) -> f64 {
    1.0 + r2 * (lambda[0] + r2 * lambda[1])
}

/// The least `g` a corner may have: below it the model folds the image over within the corners.
const MIN_FACTOR: f64 = 0.2;

/// One view in the fit's coordinates: the target points normalized (Hartley), the corners
/// about the centre in units of the scale, and `r²` of each corner.
struct View {
    plane: Vec<[f64; 2]>,
    d: Vec<[f64; 2]>,
    r2: Vec<f64>,
    /// `tp` of the plane normalization, to return the homography in the target's coordinates.
    tp: Matrix3<f64>,
}

/// The division model about `centre` and the views' homographies; a view whose corners do not
/// determine a homography is [`StartError::Homography`]. Where the views do not determine the
/// distortion (too few corners, or a step that would fold the image), the model stops at the
/// last λ that lowered the residuals (λ = 0 at worst: the start then proceeds without it).
pub(crate) fn fit(views: &[PlanarView], centre: [f64; 2]) -> Result<DivisionFit, StartError> {
    let scale = views
        .iter()
        .flat_map(|v| v.uv.iter())
        .map(|p| (p[0] - centre[0]).hypot(p[1] - centre[1]))
        .fold(0.0, f64::max)
        .max(1.0);
    let data = prepare(views, centre, scale);
    let hs = dlt_homographies(views, &data)?;
    Ok(refine(&data, hs, [0.0; 2], centre, scale))
}

/// The DLT homography of each view's distorted corners, from its normalized plane (h33 = 1).
fn dlt_homographies(views: &[PlanarView], data: &[View]) -> Result<Vec<Matrix3<f64>>, StartError> {
    views
        .iter()
        .zip(data)
        .enumerate()
        .map(|(i, (v, view))| {
            homography(&v.plane, &view.d)
                .and_then(|h| unit_h33(h * view.tp.try_inverse()?))
                .ok_or(StartError::Homography(i))
        })
        .collect()
}

/// The views in the fit's coordinates.
fn prepare(views: &[PlanarView], centre: [f64; 2], scale: f64) -> Vec<View> {
    views
        .iter()
        .map(|v| {
            let tp = normalization(&v.plane);
            let d: Vec<[f64; 2]> =
                v.uv.iter()
                    .map(|p| [(p[0] - centre[0]) / scale, (p[1] - centre[1]) / scale])
                    .collect();
            View {
                plane: v.plane.iter().map(|p| apply(&tp, *p)).collect(),
                r2: d.iter().map(|p| p[0] * p[0] + p[1] * p[1]).collect(),
                d,
                tp,
            }
        })
        .collect()
}

/// `h / h33`, `None` where h33 is (near) zero.
fn unit_h33(h: Matrix3<f64>) -> Option<Matrix3<f64>> {
    (h[(2, 2)].abs() > 1e-12 * h.norm() && h.iter().all(|v| v.is_finite())).then(|| h / h[(2, 2)])
}

/// Pixels from the fit's coordinates about `centre` in units of `scale`.
fn to_pixels(centre: [f64; 2], scale: f64) -> Matrix3<f64> {
    Matrix3::new(scale, 0.0, centre[0], 0.0, scale, centre[1], 0.0, 0.0, 1.0)
}

/// Gauss-Newton from `lambda` and the homographies `hs` (normalized plane to the fit's
/// coordinates, h33 = 1), each step halved until the residuals fall.
fn refine(
    data: &[View],
    mut hs: Vec<Matrix3<f64>>,
    mut lambda: [f64; 2],
    centre: [f64; 2],
    scale: f64,
) -> DivisionFit {
    let mut cost = total_cost(data, &hs, lambda).unwrap_or(f64::INFINITY);
    for _ in 0..MAX_STEPS {
        let Some((dl, dhs)) = gauss_newton_step(data, &hs, lambda) else {
            break;
        };
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..8 {
            let trial_l = [lambda[0] + t * dl[0], lambda[1] + t * dl[1]];
            let trial_h: Vec<Matrix3<f64>> = hs
                .iter()
                .zip(&dhs)
                .map(|(h, dh)| {
                    let mut h = *h;
                    for (k, v) in dh.iter().enumerate() {
                        h[(k / 3, k % 3)] += t * v;
                    }
                    h
                })
                .collect();
            if let Some(c) = total_cost(data, &trial_h, trial_l) {
                if c < cost {
                    accepted = Some((trial_l, trial_h, c));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((l, h, c)) = accepted else { break };
        // A full step that lowers the residuals by less than this has converged: the next
        // would move λ by far less than the corners' noise does.
        let done = t == 1.0 && cost - c <= 1e-4 * cost;
        (lambda, hs, cost) = (l, h, c);
        if done {
            break;
        }
    }
    let to_pixels = to_pixels(centre, scale);
    DivisionFit {
        centre,
        scale,
        lambda,
        homographies: data
            .iter()
            .zip(&hs)
            .map(|(v, h)| to_pixels * h * v.tp)
            .collect(),
    }
}

/// Gauss-Newton steps at most (from no distortion a few suffice).
const MAX_STEPS: usize = 20;

/// The share of a term's effect on the residuals left once the homographies have absorbed
/// what they can, below which the corners do not determine it (on generated 10- to 50-view
/// sets it is ~1e-3; rings seen face-on, where only noise tells the terms from a scale, 2e-7).
const UNDETERMINED: f64 = 1e-6;

/// The homography's image `q` of normalized plane point `(a, b)` and its `w`.
fn image(h: &Matrix3<f64>, [a, b]: [f64; 2]) -> ([f64; 2], f64) {
    let w = h[(2, 0)] * a + h[(2, 1)] * b + h[(2, 2)];
    let x = h[(0, 0)] * a + h[(0, 1)] * b + h[(0, 2)];
    let y = h[(1, 0)] * a + h[(1, 1)] * b + h[(1, 2)];
    ([x / w, y / w], w)
}

/// `Σ |g q − d|²`; `None` where a corner's `g` falls below [`MIN_FACTOR`] or a target point
/// maps to infinity.
fn total_cost(data: &[View], hs: &[Matrix3<f64>], lambda: [f64; 2]) -> Option<f64> {
    let mut sum = 0.0;
    for (v, h) in data.iter().zip(hs) {
        for ((p, d), &r2) in v.plane.iter().zip(&v.d).zip(&v.r2) {
            let g = factor(lambda, r2);
            let (q, w) = image(h, *p);
            if !(g >= MIN_FACTOR && w.abs() > 0.0) {
                return None;
            }
            sum += (g * q[0] - d[0]).powi(2) + (g * q[1] - d[1]).powi(2);
        }
    }
    sum.is_finite().then_some(sum)
}

/// One Gauss-Newton step `(Δλ, ΔH per view)`, the homographies eliminated: per view the normal
/// blocks `U` (8 × 8, the homography's entries but h33), `W` (8 × 2) and its gradient, then
/// `(V − Σ Wᵀ U⁻¹ W) Δλ = −(b_λ − Σ Wᵀ U⁻¹ b_H)` and `ΔH = −U⁻¹ (b_H + W Δλ)`. `None` where a
/// view's block or the reduced 2 × 2 system is singular.
fn gauss_newton_step(
    data: &[View],
    hs: &[Matrix3<f64>],
    lambda: [f64; 2],
) -> Option<([f64; 2], Vec<SVector<f64, 8>>)> {
    let (mut v_ll, mut absorbed) = (Matrix2::<f64>::zeros(), Matrix2::<f64>::zeros());
    let mut rhs = Vector2::<f64>::zeros();
    let mut per_view = Vec::with_capacity(data.len());
    for (v, h) in data.iter().zip(hs) {
        // Per corner, with X = (g/w)(a, b, 1), Y its first two entries, Q = |q|², E = q·e
        // and ρ = (r², r⁴): the x and y rows share X, so U's two 3 × 3 diagonal blocks are one
        // Σ X Xᵀ, its (x|y, h31 h32) blocks −Σ q_x|y X Yᵀ, its last block Σ Q Y Yᵀ; W and the
        // gradients likewise.
        let (mut xx, mut qxy, mut qyy) = ([0.0; 6], [[0.0; 6]; 2], [0.0; 3]);
        let (mut w0, mut w2) = ([[0.0; 6]; 2], [0.0; 4]);
        let (mut bx, mut by) = ([[0.0; 3]; 2], [0.0; 2]);
        for ((p, d), &r2) in v.plane.iter().zip(&v.d).zip(&v.r2) {
            let g = factor(lambda, r2);
            let (q, hw) = image(h, *p);
            let k = g / hw;
            let x = [k * p[0], k * p[1], k];
            let (big_q, rho) = (q[0] * q[0] + q[1] * q[1], [r2, r2 * r2]);
            let e = [g * q[0] - d[0], g * q[1] - d[1]];
            let big_e = q[0] * e[0] + q[1] * e[1];
            let mut o = 0;
            for i in 0..3 {
                for j in i..3 {
                    xx[o] += x[i] * x[j];
                    o += 1;
                }
            }
            for c in 0..2 {
                for i in 0..3 {
                    for j in 0..2 {
                        qxy[c][2 * i + j] += q[c] * x[i] * x[j];
                        w0[c][2 * i + j] += q[c] * x[i] * rho[j];
                    }
                    bx[c][i] += e[c] * x[i];
                }
            }
            qyy[0] += big_q * x[0] * x[0];
            qyy[1] += big_q * x[0] * x[1];
            qyy[2] += big_q * x[1] * x[1];
            for i in 0..2 {
                for j in 0..2 {
                    w2[2 * i + j] -= big_q * x[i] * rho[j];
                }
                by[i] -= big_e * x[i];
            }
            v_ll[(0, 0)] += big_q * rho[0] * rho[0];
            v_ll[(0, 1)] += big_q * rho[0] * rho[1];
            v_ll[(1, 1)] += big_q * rho[1] * rho[1];
            rhs[0] += big_e * rho[0];
            rhs[1] += big_e * rho[1];
        }
        let mut u = SMatrix::<f64, 8, 8>::zeros();
        let mut w = SMatrix::<f64, 8, 2>::zeros();
        let mut bh = SVector::<f64, 8>::zeros();
        for (c, base) in [(0usize, 0usize), (1, 3)] {
            let mut o = 0;
            for i in 0..3 {
                for j in i..3 {
                    u[(base + i, base + j)] = xx[o];
                    o += 1;
                }
                for j in 0..2 {
                    u[(base + i, 6 + j)] = -qxy[c][2 * i + j];
                    w[(base + i, j)] = w0[c][2 * i + j];
                }
                bh[base + i] = bx[c][i];
            }
        }
        u[(6, 6)] = qyy[0];
        u[(6, 7)] = qyy[1];
        u[(7, 7)] = qyy[2];
        for i in 0..2 {
            for j in 0..2 {
                w[(6 + i, j)] = w2[2 * i + j];
            }
            bh[6 + i] = by[i];
        }
        u.fill_lower_triangle_with_upper_triangle();
        let chol = u.cholesky()?;
        let uw = chol.solve(&w);
        let ub = chol.solve(&bh);
        absorbed += w.transpose() * uw;
        rhs -= w.transpose() * ub;
        per_view.push((uw, ub));
    }
    v_ll[(1, 0)] = v_ll[(0, 1)];
    let s = v_ll - absorbed;
    // The share of each term's effect the homographies cannot absorb: where it is nil, the
    // corners do not determine that term (too few per view, or all near the centre), and the
    // step keeps it (λ2 alone, or both).
    let determined = |i: usize| s[(i, i)] > UNDETERMINED * v_ll[(i, i)];
    let dl = if determined(0)
        && determined(1)
        && s[(0, 0)] * s[(1, 1)] - s[(0, 1)].powi(2) > UNDETERMINED * s[(0, 0)] * s[(1, 1)]
    {
        -(s.cholesky()?.solve(&rhs))
    } else if determined(0) {
        Vector2::new(-rhs[0] / s[(0, 0)], 0.0)
    } else {
        return None;
    };
    let dhs = per_view
        .iter()
        .map(|(uw, ub)| -(ub + uw * dl))
        .collect::<Vec<_>>();
    (dl.iter().all(|x| x.is_finite()) && dhs.iter().all(|d| d.iter().all(|x| x.is_finite())))
        .then_some(([dl[0], dl[1]], dhs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point3, Vector3};

    const CENTRE: [f64; 2] = [652.0, 498.0];
    /// The generating model's unit of `r` (pixels).
    const UNIT: f64 = 800.0;

    /// The pixel `p_d` whose undistortion under `lambda` about [`CENTRE`] is `p_u`: Newton on
    /// `r_u = r_d / g(r_d)`.
    fn distort(lambda: [f64; 2], p_u: [f64; 2]) -> [f64; 2] {
        let u = [(p_u[0] - CENTRE[0]) / UNIT, (p_u[1] - CENTRE[1]) / UNIT];
        let ru = u[0].hypot(u[1]);
        let mut rd = ru;
        for _ in 0..50 {
            let g = 1.0 + lambda[0] * rd * rd + lambda[1] * rd.powi(4);
            let dg = 2.0 * lambda[0] * rd + 4.0 * lambda[1] * rd.powi(3);
            rd -= (rd / g - ru) / ((g - rd * dg) / (g * g));
        }
        let s = if ru > 0.0 { rd / ru } else { 1.0 };
        [CENTRE[0] + UNIT * u[0] * s, CENTRE[1] + UNIT * u[1] * s]
    }

    /// Views of a 9 × 6 board (25 mm) through a pinhole of f = 1000 at [`CENTRE`], the corners
    /// distorted by `lambda`; also the ideal pixels.
    fn views(lambda: [f64; 2]) -> (Vec<PlanarView>, Vec<Vec<[f64; 2]>>) {
        let poses = [
            Isometry3::new(Vector3::new(-0.1, -0.06, 0.5), Vector3::new(0.5, 0.3, 0.0)),
            Isometry3::new(Vector3::new(0.05, -0.1, 0.6), Vector3::new(-0.4, 0.2, 0.3)),
            Isometry3::new(Vector3::new(-0.2, 0.05, 0.7), Vector3::new(0.1, -0.5, -0.2)),
            Isometry3::new(Vector3::new(0.1, 0.1, 0.45), Vector3::new(-0.2, -0.3, 0.1)),
        ];
        let mut out = Vec::new();
        let mut ideal = Vec::new();
        for pose in &poses {
            let (mut plane, mut uv, mut id) = (Vec::new(), Vec::new(), Vec::new());
            for j in 0..6 {
                for i in 0..9 {
                    let p = [i as f64 * 0.025, j as f64 * 0.025];
                    let c = pose * Point3::new(p[0], p[1], 0.0);
                    let pu = [
                        1000.0 * c.x / c.z + CENTRE[0],
                        1000.0 * c.y / c.z + CENTRE[1],
                    ];
                    plane.push(p);
                    uv.push(distort(lambda, pu));
                    id.push(pu);
                }
            }
            out.push(PlanarView {
                plane,
                uv,
                t_t_p: Isometry3::identity(),
            });
            ideal.push(id);
        }
        (out, ideal)
    }

    /// The largest distance (px) between the fit's undistorted corners and `ideal`, and between
    /// its homographies' images of the target and `ideal`.
    fn errors(fit: &DivisionFit, views: &[PlanarView], ideal: &[Vec<[f64; 2]>]) -> (f64, f64) {
        let (mut undistortion, mut mapping) = (0.0f64, 0.0f64);
        for ((v, id), h) in views.iter().zip(ideal).zip(&fit.homographies) {
            for ((p, d), u) in v.plane.iter().zip(&v.uv).zip(id) {
                let q = fit.undistort(*d);
                undistortion = undistortion.max((q[0] - u[0]).hypot(q[1] - u[1]));
                let x = h * Vector3::new(p[0], p[1], 1.0);
                mapping = mapping.max((x[0] / x[2] - u[0]).hypot(x[1] / x[2] - u[1]));
            }
        }
        (undistortion, mapping)
    }

    #[test]
    fn recovers_a_division_model_and_the_homographies_exactly() {
        // Corners moved by up to ~60 px (λ1 = −0.2 at the unit radius).
        let (views, ideal) = views([-0.2, 0.05]);
        let fit = fit(&views, CENTRE).unwrap();
        let (undistortion, mapping) = errors(&fit, &views, &ideal);
        assert!(
            undistortion < 1e-6 && mapping < 1e-6,
            "{undistortion} {mapping}"
        );
        // Without distortion the model stays at none.
        let (views, _) = views_without_distortion();
        let fit = super::fit(&views, CENTRE).unwrap();
        assert!(
            fit.lambda.iter().all(|l| l.abs() < 1e-9),
            "{:?}",
            fit.lambda
        );
    }

    fn views_without_distortion() -> (Vec<PlanarView>, Vec<Vec<[f64; 2]>>) {
        views([0.0, 0.0])
    }

    #[test]
    fn recentring_reaches_the_fit_about_the_new_centre() {
        let (views, ideal) = views([-0.2, 0.05]);
        let off = fit(&views, [CENTRE[0] - 25.0, CENTRE[1] + 15.0]).unwrap();
        // About the wrong centre the model cannot be exact: pixels off.
        assert!(errors(&off, &views, &ideal).0 > 0.1);
        let back = off.recentred(&views, CENTRE).unwrap();
        let (undistortion, mapping) = errors(&back, &views, &ideal);
        assert!(
            undistortion < 1e-6 && mapping < 1e-6,
            "{undistortion} {mapping}"
        );
    }

    #[test]
    fn a_degenerate_view_is_named_and_too_few_corners_leave_no_distortion() {
        let (mut views, _) = views([-0.2, 0.05]);
        // View 2's corners on one line.
        let line = &mut views[2];
        for (p, q) in line.plane.iter_mut().zip(line.uv.iter_mut()) {
            p[1] = 0.0;
            q[1] = 500.0 + 0.3 * q[0];
        }
        assert_eq!(fit(&views, CENTRE).unwrap_err(), StartError::Homography(2));
        // One view of 4 corners: a homography fits them exactly, whatever λ.
        let mut one = views[0].clone();
        for list in [&mut one.plane, &mut one.uv] {
            *list = vec![list[0], list[8], list[45], list[53]];
        }
        let fit = fit(&[one.clone(), one], CENTRE).unwrap();
        assert_eq!(fit.lambda, [0.0, 0.0]);
        assert!(fit.homographies[0].iter().all(|v| v.is_finite()));
    }

    #[test]
    fn terms_the_homographies_absorb_are_not_fitted() {
        // Rings of 12 points seen face-on, centred on the distortion centre, each at its own
        // distance and with a noise of ~0.1 px: within a view every corner has the same r, so
        // both terms only scale the ring, which its homography absorbs. A step along them
        // would fit the noise with any λ.
        let mut noise = 0.37f64;
        let views: Vec<PlanarView> = [0.4, 0.6, 0.9]
            .iter()
            .map(|&z| {
                let (mut plane, mut uv) = (Vec::new(), Vec::new());
                for k in 0..12 {
                    let a = k as f64 * std::f64::consts::TAU / 12.0;
                    let p = [0.1 * a.cos(), 0.1 * a.sin()];
                    noise = (noise * 7919.0).fract();
                    let e = 0.2 * (noise - 0.5);
                    plane.push(p);
                    uv.push([
                        CENTRE[0] + 1000.0 * p[0] / z + e,
                        CENTRE[1] + 1000.0 * p[1] / z - e,
                    ]);
                }
                PlanarView {
                    plane,
                    uv,
                    t_t_p: Isometry3::identity(),
                }
            })
            .collect();
        let data = prepare(&views, CENTRE, 200.0);
        let hs = dlt_homographies(&views, &data).unwrap();
        assert!(gauss_newton_step(&data, &hs, [0.0; 2]).is_none());
        assert_eq!(fit(&views, CENTRE).unwrap().lambda, [0.0, 0.0]);
    }
}
