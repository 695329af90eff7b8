//! Which measurements to make next: the information of the data so far and the Jacobians of candidate measurements, both at the current estimate, ready for
//! the greedy planner of [`nlls_solvers::design`].
//!
//! A candidate is what the user can choose before measuring: an arm pose `armTh` (hand-eye), a
//! point `b_p` (registration), a point on the plane. Its Jacobian at the estimate does not need
//! the measured value: the candidate problem is built with the values the estimate predicts
//! (`c_p = cTarm · armTh · h_p`, `a_p = aTb · b_p`, the point projected onto the plane), so its
//! residuals are zero and its Jacobian is the one a real measurement would have.
//!
//! Each module of rows plans in its own file ([`Module::design`](crate::module::Module::design));
//! the camera's and the board poses' designs are here.

use crate::FitError;
use crate::camera::{
    AnalyticReprojection, CalibrationSettings, CameraData, CameraFit, Reprojection,
};
use crate::geometry::{POSE_COLUMNS, Se3, pose_to_params};
use crate::geometry::{read_arm_pose, stored_to_pose};
use crate::hand_eye_poses::{HandEyePoses, PosesFit};
use crate::io::{DataError, for_each_part_with_optional};
use crate::row_sigma::{SIGMA_COLUMN, read_point_rows, read_sigma};
use nalgebra::DMatrix;
use nalgebra::{Isometry3, Point3};
use nlls_solvers::design::Candidates;
use nlls_solvers::{BlockProblem, Euclidean, Subset};
use std::path::Path;

use crate::module::PointRows;
pub use crate::module::{DegenerateStart, Design};
pub use crate::sampling::{sample_points, sample_poses};

// Aliases kept for one release: each module plans its own measurements, in its file.
pub use crate::hand_eye::{
    degenerate_start_v2 as hand_eye_v2_degenerate_start, design_v1 as hand_eye_v1,
    design_v2 as hand_eye_v2,
};
pub use crate::pivot::{degenerate_start as pivot_degenerate_start, design as pivot};
pub use crate::plane::sample_plane_points;
pub use crate::plane::{degenerate_start as plane_degenerate_start, design as plane, onto_plane};
pub use crate::registration::{
    degenerate_start as registration_degenerate_start, design as registration,
};
pub use crate::sphere::{
    degenerate_start as sphere_degenerate_start, design as sphere, onto_sphere,
};

/// A camera calibration's design: the information of the intrinsics (each view's pose
/// marginalized out, as the fit's covariance of the intrinsics does) and one candidate per
/// board pose.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraDesign {
    /// Information and candidates over the free intrinsics.
    pub design: Design,
    /// The free parameters, as indices into the model's [`param_names`](crate::camera::CameraModel::param_names):
    /// the tangent coordinates of [`Design`], in order.
    pub free: Vec<usize>,
    /// σ̂² of the fit (px²): the covariance is `σ̂² Λ⁻¹`.
    pub sigma2: f64,
    /// The degrees of freedom of σ̂²: residuals less unknowns.
    pub dof: usize,
    /// Corners of the target each candidate would show inside the image.
    pub visible_corners: Vec<usize>,
}

/// Camera calibration: candidate board poses `cTt`. Each candidate view shows the target's
/// points (those of the data's fullest view) that project inside the `image_size`; its
/// information about the intrinsics is what remains after its own pose is estimated from it
/// (the Schur complement `A − B C⁻¹ Bᵀ` of the view's normal equations), so a view that adds
/// a pose as well as corners is ranked by what it teaches about the camera.
pub fn camera(
    data: &CameraData,
    fit: &CameraFit,
    settings: &CalibrationSettings,
    c_t_t: &[Isometry3<f64>],
    image_size: [u32; 2],
) -> Result<CameraDesign, FitError> {
    let k = &fit.camera;
    let (model, n) = (k.model, k.model.num_params());
    let (aspect, fixed) = settings.held(k);
    let free: Vec<usize> = (0..n).filter(|&i| !fixed[i]).collect();
    if free.is_empty() {
        return Err(FitError::Degenerate(
            "every intrinsic is held: there is nothing to plan for".into(),
        ));
    }
    let t = free.len();
    let build = |e: nlls_solvers::BuildError| FitError::Solve(e.into());
    let mut problem = BlockProblem::new();
    let k_block = if t == n {
        problem.add_parameter_block(&k.params, Euclidean::new(n))
    } else {
        let held: Vec<usize> = (0..n).filter(|&i| fixed[i]).collect();
        problem.add_parameter_block(&k.params, Subset::new(Euclidean::new(n), &held)?)
    }
    .map_err(build)?;
    // The views in order: the data's, then the candidates'; `view_of[b]` per residual block.
    let mut view_of = Vec::new();
    let mut add_view = |problem: &mut BlockProblem,
                        pose: &Isometry3<f64>,
                        corners: &mut dyn Iterator<Item = ([f64; 3], [f64; 2])>|
     -> Result<usize, FitError> {
        let v = problem
            .add_parameter_block(&pose_to_params(pose), Se3::default())
            .map_err(build)?;
        let view = view_of.last().map_or(0, |&(w, _): &(usize, usize)| w + 1);
        let mut count = 0;
        for (t_p, uv) in corners {
            let r = Reprojection {
                t_p,
                uv,
                aspect,
                model,
            };
            problem
                .add_residual_block(AnalyticReprojection(r), &[k_block, v])
                .map_err(build)?;
            count += 1;
        }
        view_of.push((view, count));
        Ok(count)
    };
    for (v, pose) in fit.poses.iter().enumerate() {
        let mut corners = data
            .corners()
            .iter()
            .filter(|c| c.view == v)
            .map(|c| (c.t_p, c.uv));
        add_view(&mut problem, pose, &mut corners)?;
    }
    let board: Vec<[f64; 3]> = {
        let fullest = (0..fit.poses.len())
            .max_by_key(|&v| data.corners().iter().filter(|c| c.view == v).count())
            .unwrap_or(0);
        data.corners()
            .iter()
            .filter(|c| c.view == fullest)
            .map(|c| c.t_p)
            .collect()
    };
    let [w, h] = image_size.map(|s| s as f64 - 1.0);
    let mut visible_corners = Vec::with_capacity(c_t_t.len());
    for pose in c_t_t {
        let mut corners = board.iter().filter_map(|p| {
            let c = pose * Point3::from(*p);
            let uv = k.project([c.x, c.y, c.z])?;
            ((0.0..=w).contains(&uv[0]) && (0.0..=h).contains(&uv[1])).then_some((*p, uv))
        });
        visible_corners.push(add_view(&mut problem, pose, &mut corners)?);
    }
    // Per view: A = Σ J_kᵀJ_k, B = Σ J_kᵀJ_p, C = Σ J_pᵀJ_p, and S = A − B C⁻¹ Bᵀ.
    let eval = problem.evaluator();
    let (mut r, mut j) = ([0.0; 2], vec![0.0; 2 * (t + 6)]);
    let mut block = 0;
    let mut information = DMatrix::zeros(t, t);
    let mut candidates = Candidates::new(t);
    let data_views = fit.poses.len();
    for &(view, count) in &view_of {
        let mut jk = DMatrix::zeros(2 * count, t);
        let mut jp = DMatrix::zeros(2 * count, 6);
        for c in 0..count {
            eval.linearize(block, &mut r, &mut j)
                .map_err(|e| FitError::Solve(nlls_solvers::Error::InitialEvaluation(e)))?;
            for row in 0..2 {
                for col in 0..t {
                    jk[(2 * c + row, col)] = j[row * (t + 6) + col];
                }
                for col in 0..6 {
                    jp[(2 * c + row, col)] = j[row * (t + 6) + t + col];
                }
            }
            block += 1;
        }
        let s = marginal(&jk, &jp);
        if view < data_views {
            information += s;
        } else {
            candidates.push(&rows_of(&s))?;
        }
    }
    let norms = &fit.solution.block_norms;
    // Residuals less the unknowns the data determine: from a degenerate start
    // ([`CameraData::degenerate_start`]) the intrinsics' undetermined directions fit nothing.
    let lost = nlls_solvers::design::undetermined(information.transpose().as_slice(), t)?.len();
    let dof = (2 * norms.len()).saturating_sub(t - lost + 6 * data_views);
    if dof == 0 {
        return Err(FitError::Degenerate(
            "no redundancy: as many residuals as unknowns, the noise level is unknown".into(),
        ));
    }
    let sigma2 = norms.iter().map(|v| v * v).sum::<f64>() / dof as f64;
    Ok(CameraDesign {
        design: Design {
            information: information.transpose().as_slice().to_vec(),
            candidates,
        },
        free,
        sigma2,
        dof,
        visible_corners,
    })
}

/// `JkᵀJk − JkᵀJp (JpᵀJp)⁻¹ JpᵀJk`: the information about the intrinsics once the view's pose
/// is estimated too (`Jk⊥ᵀJk⊥`, `Jk⊥` the part of `Jk` orthogonal to `Jp`'s columns); zero when
/// the view's corners cannot determine its pose.
fn marginal(jk: &DMatrix<f64>, jp: &DMatrix<f64>) -> DMatrix<f64> {
    let t = jk.ncols();
    if jk.nrows() < 8 {
        return DMatrix::zeros(t, t);
    }
    // By orthogonal projection, not `A − B C⁻¹ Bᵀ`: the normal equations' cancellation leaves
    // ~cond(C)·ε of `A` where the view's pose absorbs a change of the intrinsics exactly (the
    // focal length against the distance of a fronto-parallel view), and the planner must see
    // such a direction as free, not as weakly determined.
    let qr = jp.clone().qr();
    let r = qr.r();
    let top = r.diagonal().iter().fold(0.0f64, |m, d| m.max(d.abs()));
    if r.diagonal().iter().any(|d| !(d.abs() > 1e-12 * top)) {
        return DMatrix::zeros(t, t);
    }
    let q = qr.q();
    let free = jk - &q * (q.transpose() * jk);
    free.transpose() * free
}

/// Rows `R` with `RᵀR = S` for a symmetric positive semi-definite `S` (its eigenvectors scaled
/// by √λ, the negligible ones dropped).
fn rows_of(s: &DMatrix<f64>) -> Vec<f64> {
    let eig = s.clone().symmetric_eigen();
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let mut rows = Vec::new();
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 1e-14 * max {
            rows.extend(eig.eigenvectors.column(i).iter().map(|v| v * l.sqrt()));
        }
    }
    rows
}

/// Hand-eye from target poses (either setup): candidate arm poses `armTh`, each predicting a
/// `cTt` measured with the fit's noise. The design is over the coordinates of
/// [`PosesFit::std_errors`] (each pose's translation in its output frame, then its left
/// rotation), whitened by the fit's noise, so `Λ⁻¹` is the covariance
/// [`PosesFit::covariance`] itself and A-optimal targets name those coordinates. The rows the
/// fit left out (flagged under a robust loss) carry no information.
pub fn hand_eye_poses(
    data: &HandEyePoses,
    fit: &PosesFit,
    arm_t_h: &[Isometry3<f64>],
) -> Result<Design, FitError> {
    if fit.covariance.is_none() {
        return Err(FitError::Degenerate(
            "the fit has no covariance (a closed-form method, or singular data): plan from the \
             nonlinear fit"
                .into(),
        ));
    }
    hand_eye_poses_at(data, &fit.estimate, fit.noise, &fit.excluded, arm_t_h)
}

/// [`hand_eye_poses`] at any `estimate` (keyed as [`PosesFit::estimate`]) with the noise
/// `(σ_t, σ_r)`, the rows `excluded` carrying no information: for a
/// [`HandEyePoses::degenerate_start`](crate::hand_eye_poses::HandEyePoses::degenerate_start),
/// whose information is singular along what the data leave undetermined.
pub fn hand_eye_poses_at(
    data: &HandEyePoses,
    estimate: &[Isometry3<f64>; 2],
    (sigma_t, sigma_r): (f64, f64),
    excluded: &[usize],
    arm_t_h: &[Isometry3<f64>],
) -> Result<Design, FitError> {
    let x = data.to_params(estimate);
    let mut weights = vec![1.0; data.len()];
    for &i in excluded {
        weights[i] = 0.0;
    }
    let candidates = HandEyePoses::new(data.setup(), arm_t_h, &data.predicted(estimate, arm_t_h))
        .map_err(|e| {
        FitError::Data(DataError {
            message: format!("candidates: {}", e.message),
            ..e
        })
    })?;
    let tangent = Design::new(
        &data.problem(sigma_t, sigma_r).with_weights(&weights),
        &candidates.problem(sigma_t, sigma_r),
        &x,
    )?;
    // Outputs y = G δ: Λ_y = G⁻ᵀ Λ G⁻¹ and each candidate's rows R G⁻¹.
    let g = DMatrix::from_iterator(12, 12, data.output_jacobian_at(estimate).iter().copied());
    let g_inv = g.try_inverse().ok_or_else(|| {
        FitError::Degenerate("the output coordinates are singular at the estimate".into())
    })?;
    let lambda = DMatrix::from_row_slice(12, 12, &tangent.information);
    let out = g_inv.transpose() * lambda * &g_inv;
    let mut candidates = Candidates::new(12);
    for c in 0..tangent.candidates.len() {
        let rows = tangent.candidates.rows(c);
        let r = DMatrix::from_row_slice(rows.len() / 12, 12, rows) * &g_inv;
        candidates.push(r.transpose().as_slice())?;
    }
    Ok(Design {
        information: out.transpose().as_slice().to_vec(),
        candidates,
    })
}

/// Candidates as read, with their `sigma` column when the file has one.
pub type WithSigmas<T> = (Vec<T>, Option<Vec<f64>>);

/// Candidate arm poses from a CSV file of columns `tx,ty,tz,qw,qx,qy,qz` (the hand-eye format
/// without the measured `c_p`), optionally `sigma`; errors name the file and line.
pub fn read_pose_candidates(path: &Path) -> Result<WithSigmas<Isometry3<f64>>, DataError> {
    let (file, name) = crate::io::open(path)?;
    let mut columns = [SIGMA_COLUMN; 8];
    columns[..7].copy_from_slice(&POSE_COLUMNS);
    let (mut poses, mut sigmas) = (Vec::new(), Vec::new());
    let convert = |r: [f64; 8], _line: usize| {
        let (rm, t) = read_arm_pose(&r[..7])?;
        Ok((stored_to_pose(&rm, &t), read_sigma(r[7])?))
    };
    for_each_part_with_optional(file, &name, columns, 7, convert, |part| {
        for (p, s) in part {
            poses.push(p);
            sigmas.extend(s);
        }
    })?;
    Ok((poses, (!sigmas.is_empty()).then_some(sigmas)))
}

/// Candidate points from a CSV file of `columns` (one per coordinate, 1 to 6), optionally
/// `sigma`; errors name the file and line.
pub fn read_point_candidates(
    path: &Path,
    columns: &[&'static str],
) -> Result<(PointRows, Option<Vec<f64>>), DataError> {
    fn read<const N: usize, const M: usize>(
        path: &Path,
        columns: &[&'static str],
    ) -> Result<(PointRows, Option<Vec<f64>>), DataError> {
        let (file, name) = crate::io::open(path)?;
        let all: [&'static str; M] =
            std::array::from_fn(|k| if k < N { columns[k] } else { SIGMA_COLUMN });
        let (points, sigmas) = read_point_rows::<N, M, _>(file, &name, all)?;
        Ok((
            PointRows::from_rows(&points),
            (!sigmas.is_empty()).then_some(sigmas),
        ))
    }
    match columns.len() {
        1 => read::<1, 2>(path, columns),
        2 => read::<2, 3>(path, columns),
        3 => read::<3, 4>(path, columns),
        4 => read::<4, 5>(path, columns),
        5 => read::<5, 6>(path, columns),
        6 => read::<6, 7>(path, columns),
        n => Err(DataError::new(format!(
            "candidate points of {n} coordinates: 1 to 6 are read"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand_eye::HandEye;
    use crate::registration::Registration;
    use crate::synth::Spec;
    use nlls_solvers::LevenbergMarquardt;
    use nlls_solvers::design::{self, Criterion};

    #[test]
    fn the_current_prediction_is_the_fits_covariance() {
        let s = HandEye::synthetic(3, Spec::new(12).with_sigma(1e-3));
        let fit = s.data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
        let cov = fit.solution.covariance.as_ref().unwrap();
        let d = hand_eye_v2(&s.data, &fit.estimate, &s.data.arm_poses(), None).unwrap();
        let p = design::plan(&d.information, &d.candidates, &Criterion::DOptimal, 0).unwrap();
        let current = p.current.unwrap();
        for (a, b) in current.iter().zip(&cov.matrix) {
            assert!(
                (cov.sigma2 * a - b).abs() < 1e-8 * b.abs().max(1e-12),
                "{a} {b}"
            );
        }
    }

    #[test]
    fn hand_eye_poses_current_prediction_is_the_fits_standard_errors() {
        use crate::hand_eye_poses::{PosesSettings, Setup};
        for setup in [Setup::EyeToHand, Setup::EyeInHand] {
            let (data, _) = HandEyePoses::synthetic(setup, 15, 0.0, 5);
            let fit = data
                .fit(&LevenbergMarquardt::default(), &PosesSettings::default())
                .unwrap();
            let more = HandEyePoses::synthetic(setup, 40, 0.0, 6).0.poses().0;
            let d = hand_eye_poses(&data, &fit, &more).unwrap();
            let p = design::plan(&d.information, &d.candidates, &Criterion::DOptimal, 3).unwrap();
            // Λ⁻¹ is the fit's covariance, entry by entry.
            let now = p.current.as_ref().unwrap();
            for (a, b) in now.iter().zip(fit.covariance.as_ref().unwrap()) {
                assert!(
                    (a - b).abs() < 1e-6 * b.abs().max(1e-12),
                    "{setup:?}: {a} vs {b}"
                );
            }
            let after = p.after[2].as_ref().unwrap();
            assert!((0..12).all(|i| after[i * 13] <= now[i * 13]));
        }
    }

    #[test]
    fn re_adding_the_data_halves_the_variance() {
        // The candidates are the data's own poses: adding all of them doubles Λ.
        let s = Registration::synthetic(4, Spec::new(10).with_sigma(1e-3));
        let fit = s.data.fit(&LevenbergMarquardt::default(), None).unwrap();
        let d = registration(&s.data, &fit.estimate, s.data.b(), None).unwrap();
        let p = design::plan(&d.information, &d.candidates, &Criterion::DOptimal, 10).unwrap();
        let (before, after) = (p.current.unwrap(), p.after[9].clone().unwrap());
        for (a, b) in before.iter().zip(&after) {
            assert!((a - 2.0 * b).abs() < 1e-9 * a.abs().max(1e-12));
        }
    }

    #[test]
    fn samples_stay_in_the_widened_range() {
        let s = HandEye::synthetic(5, Spec::new(10));
        let poses = s.data.arm_poses();
        let c = sample_poses(&poses, 200, 0.1, 7).unwrap();
        assert_eq!(c, sample_poses(&poses, 200, 0.1, 7).unwrap());
        for p in &c {
            assert!(p.translation.vector.iter().all(|v| v.abs() < 1.0));
        }
        let pts = sample_points(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], 100, 0.2, 1).unwrap();
        assert!(pts.iter().any(|p| p[1].abs() > 0.05));
        assert!(
            pts.iter()
                .all(|p| (-0.2..=1.2).contains(&p[0]) && p[1].abs() <= 0.2)
        );
        assert!(sample_points::<3>(&[], 1, 0.1, 1).is_err());
        // Any dimension: 2-D points in their widened box.
        let flat = sample_points(&[[0.0, 0.0], [2.0, 1.0]], 50, 0.1, 3).unwrap();
        assert!(
            flat.iter()
                .all(|p| (-0.2..=2.2).contains(&p[0]) && (-0.2..=1.2).contains(&p[1]))
        );
        assert!(sample_poses(&poses, 1, f64::NAN, 1).is_err());
    }
}
