//! Starts for data the fits refuse as degenerate (every pose with one hand orientation,
//! points on a line): a point of the set of equally good fits and the noise estimated there,
//! from which `nlls plan` names what the data leave free and which measurement fixes it.

use crate::FitError;
use crate::geometry::{Se3Update, pose_to_params};
use crate::hand_eye::{HandEye, HandEyeEstimate, estimate_to_params};
use crate::observability::{centroid_scatter, scatter_rank};
use crate::pivot::{Pivot, PivotEstimate};
use crate::plane::{Plane, PlaneEstimate};
use crate::registration::Registration;
use crate::sphere::{Sphere, SphereEstimate};
use nalgebra::{DMatrix, Isometry3, Translation3, UnitQuaternion, Vector3};
use nlls_solvers::design::information;
use nlls_solvers::{JacobianSource, Problem};

/// An estimate to plan from where the fit refuses the data as degenerate, with the noise
/// estimated from the residuals there: `σ̂² = Σ‖r‖² / (m − rank)`, the rank being what the data
/// do determine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DegenerateStart<E> {
    /// Where to linearize: a point of the set of equally good fits.
    pub estimate: E,
    /// `σ̂²` (the data's units, squared).
    pub sigma2: f64,
    /// Its degrees of freedom `m − rank`.
    pub dof: usize,
}

fn degenerate_start<P: Problem, E>(
    problem: &P,
    x: &[f64],
    estimate: E,
) -> Result<DegenerateStart<E>, FitError> {
    let n = nlls_solvers::Manifold::tangent_size(problem.manifold());
    let info = information(problem, x, JacobianSource::Analytic)?;
    let rank = n - nlls_solvers::design::undetermined(&info, n)?.len();
    let mut r = vec![0.0; problem.block_size()];
    let mut ss = 0.0;
    for b in 0..problem.num_blocks() {
        problem
            .residual(x, b, &mut r)
            .map_err(|e| FitError::Solve(nlls_solvers::Error::InitialEvaluation(e)))?;
        ss += r.iter().map(|v| v * v).sum::<f64>();
    }
    let dof = problem.num_residuals().saturating_sub(rank);
    if dof == 0 || !(ss > 0.0) {
        return Err(FitError::Degenerate(
            "and no redundancy to estimate the noise from: give the sigma column with \
             --known-sigma"
                .into(),
        ));
    }
    Ok(DegenerateStart {
        estimate,
        sigma2: ss / dof as f64,
        dof,
    })
}

/// Hand-eye ver.2 where the fit refuses the data (every pose with the same hand orientation,
/// or rotations about one axis): the registration of `c_p` to the hand positions (`h_p = 0`),
/// refined by Levenberg-Marquardt, whose damping leaves the undetermined directions where they
/// started. The information there is singular along those directions, which the plan names.
pub fn hand_eye_v2_degenerate_start(
    data: &HandEye,
) -> Result<DegenerateStart<HandEyeEstimate>, FitError> {
    let t: Vec<[f64; 3]> = data
        .arm_poses()
        .iter()
        .map(|p| p.translation.vector.into())
        .collect();
    let start = HandEyeEstimate {
        c_t_arm: Registration::new(data.camera_points().to_vec(), t)?.kabsch()?,
        h_p: Vector3::zeros(),
    };
    let solver = nlls_solvers::LevenbergMarquardt::default();
    let problem = data.problem_v2(Se3Update::Lecture);
    let x0 = estimate_to_params(&start);
    let e = match nlls_solvers::Solver::solve(&solver, &problem, &x0) {
        Ok(s) if s.report.is_usable() => crate::hand_eye::params_to_estimate(&s.params),
        _ => start,
    };
    degenerate_start(&problem, &estimate_to_params(&e), e)
}

/// A plane through points on one line (or one point), which the fit refuses: through their
/// centroid, its normal perpendicular to the line (any such; the rotation about the line is
/// what the data leave free).
pub fn plane_degenerate_start(data: &Plane) -> Result<DegenerateStart<PlaneEstimate>, FitError> {
    let (c, line) = centroid_and_line(data.points());
    let (u, _) = crate::geometry::tangent_basis(line.as_slice());
    let normal = Vector3::from(u);
    let e = PlaneEstimate {
        normal,
        offset: normal.dot(&c),
    };
    degenerate_start(
        &data.problem(),
        &[normal.x, normal.y, normal.z, e.offset],
        e,
    )
}

/// The centroid of `points` and the direction they spread most along (the scatter's largest
/// eigenvector).
fn centroid_and_line(points: &[[f64; 3]]) -> (Vector3<f64>, Vector3<f64>) {
    let (c, scatter, size) = centroid_scatter(points);
    let (_, _, v) = scatter_rank(&scatter, size, points.len());
    (c, v[2])
}

/// A registration of points on one line, which the fit refuses: the centroids matched and the
/// lines' directions aligned by the smallest rotation (the rotation about the line is what the
/// data leave free).
pub fn registration_degenerate_start(
    data: &Registration,
) -> Result<DegenerateStart<Isometry3<f64>>, FitError> {
    let (ca, mut da) = centroid_and_line(data.a());
    let (cb, db) = centroid_and_line(data.b());
    // Orient a's direction as b's maps: the first and last points' order along the line.
    let (a0, a1) = (
        Vector3::from(data.a()[0]),
        Vector3::from(data.a()[data.len() - 1]),
    );
    let (b0, b1) = (
        Vector3::from(data.b()[0]),
        Vector3::from(data.b()[data.len() - 1]),
    );
    if (a1 - a0).dot(&da) * (b1 - b0).dot(&db) < 0.0 {
        da = -da;
    }
    let r = UnitQuaternion::rotation_between(&db, &da).unwrap_or_else(|| {
        // Opposite directions: a half turn about any perpendicular axis.
        let (u, _) = crate::geometry::tangent_basis(db.as_slice());
        UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::from(u)),
            std::f64::consts::PI,
        )
    });
    let pose = Isometry3::from_parts(Translation3::from(ca - r * cb), r);
    degenerate_start(
        &data.problem(Se3Update::Lecture),
        &pose_to_params(&pose),
        pose,
    )
}

/// A sphere through points in one plane (on a circle or a flat patch), which the fit refuses:
/// the circle fitted to them in their plane (the algebraic fit in two dimensions), as the sphere
/// centred on it. Every sphere through that circle fits as well: the centre along the plane's
/// normal, with the radius following, is what the data leave free. Points on a line or in one
/// spot are refused (they do not even fix a circle).
pub fn sphere_degenerate_start(data: &Sphere) -> Result<DegenerateStart<SphereEstimate>, FitError> {
    let points = data.points();
    let (c, scatter, size) = centroid_scatter(points);
    let (rank, _, v) = scatter_rank(&scatter, size, points.len());
    if rank < 2 {
        return Err(FitError::Degenerate(
            "the points lie on one line or in one spot: not even a circle to plan from".into(),
        ));
    }
    // In-plane coordinates q = (u·(p − c), w·(p − c)); ‖q‖² = 2 a·q + k by least squares.
    let (u, w) = (v[2], v[1]);
    let mut n = nalgebra::Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    for p in points {
        let d = Vector3::from(*p) - c;
        let q = [d.dot(&u), d.dot(&w)];
        let row = Vector3::new(2.0 * q[0], 2.0 * q[1], 1.0);
        n += row * row.transpose();
        b += row * (q[0] * q[0] + q[1] * q[1]);
    }
    let z = n.cholesky().map(|l| l.solve(&b)).ok_or_else(|| {
        FitError::Degenerate("the points do not determine a circle in their plane".into())
    })?;
    let r2 = z[2] + z[0] * z[0] + z[1] * z[1];
    if !(r2 > 0.0 && r2.is_finite()) {
        return Err(FitError::Degenerate(
            "the points do not determine a circle in their plane".into(),
        ));
    }
    let center = c + u * z[0] + w * z[1];
    let e = SphereEstimate {
        center,
        radius: r2.sqrt(),
    };
    degenerate_start(
        &data.problem(),
        &[center.x, center.y, center.z, e.radius],
        e,
    )
}

/// A pivot calibration from poses that all share one orientation or rotate about one axis,
/// which the fit refuses: the minimum-norm least-squares solution of the linear equations
/// `armRh_i · h_p − arm_p = −arm_t_h_i` (SVD), which moves nothing along what the data leave
/// free (the tip along the rotation axis, with the pivot following).
pub fn pivot_degenerate_start(data: &Pivot) -> Result<DegenerateStart<PivotEstimate>, FitError> {
    let poses = data.arm_poses();
    let Some(first) = poses.first() else {
        return Err(FitError::Degenerate("no poses to plan from".into()));
    };
    // Translations relative to the first pose's, so that far-off poses keep their digits.
    let t0 = first.translation.vector;
    let mut a = DMatrix::<f64>::zeros(3 * poses.len(), 6);
    let mut b = nalgebra::DVector::<f64>::zeros(3 * poses.len());
    for (i, pose) in poses.iter().enumerate() {
        let r = pose.rotation.to_rotation_matrix();
        let t = pose.translation.vector - t0;
        for row in 0..3 {
            for col in 0..3 {
                a[(3 * i + row, col)] = r[(row, col)];
            }
            a[(3 * i + row, 3 + row)] = -1.0;
            b[3 * i + row] = -t[row];
        }
    }
    let svd = a.svd(true, true);
    let tol = 1e-10 * svd.singular_values.max();
    let x = svd
        .solve(&b, tol)
        .map_err(|e| FitError::Degenerate(format!("the pivot equations cannot be solved: {e}")))?;
    let e = PivotEstimate {
        h_p: Vector3::new(x[0], x[1], x[2]),
        arm_p: Vector3::new(x[3], x[4], x[5]) + t0,
    };
    let params = [e.h_p.x, e.h_p.y, e.h_p.z, e.arm_p.x, e.arm_p.y, e.arm_p.z];
    degenerate_start(&data.problem(), &params, e)
}
