//! The solver core on problems with known answers: minima, rank deficiency, non-finite
//! residuals, options, observers, robust losses; properties over random problems.

use nlls::solvers::{IterationRecord, check_jacobians};
use nlls::{
    Control, Error, Euclidean, EvalError, GaussNewton, JacobianSource, LevenbergMarquardt,
    LinearSolver, Loss, Method, Options, Problem, Scalar, Solver, Termination,
};
use proptest::prelude::*;

/// r_i = Σ_k a_ik x_k − b_i: linear least squares.
struct Linear {
    a: Vec<Vec<f64>>,
    b: Vec<f64>,
    space: Euclidean,
}

impl Problem for Linear {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.b.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let mut s = D::from(-self.b[i]);
        for (a, &xk) in self.a[i].iter().zip(x) {
            s += xk * *a;
        }
        r[0] = s;
        Ok(())
    }
}

/// y = b0 exp(b1 t), with an analytic Jacobian that can be made wrong on purpose.
struct ExpFit {
    t: Vec<f64>,
    y: Vec<f64>,
    space: Euclidean,
    wrong: bool,
}

impl Problem for ExpFit {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.t.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        r[0] = b[0] * (b[1] * self.t[i]).exp() - self.y[i];
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, b: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        let e = (b[1] * self.t[i]).exp();
        r[0] = b[0] * e - self.y[i];
        j[0] = e;
        j[1] = b[0] * self.t[i] * e * if self.wrong { 1.01 } else { 1.0 };
        Ok(())
    }
}

fn exp_fit(b: [f64; 2], n: usize, noise: f64) -> ExpFit {
    let t: Vec<f64> = (0..n).map(|i| i as f64 / n as f64).collect();
    // Deterministic "noise": alternating signs, so the minimum is not the truth but close.
    let y = t
        .iter()
        .enumerate()
        .map(|(i, t)| b[0] * (b[1] * t).exp() + noise * if i % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    ExpFit {
        t,
        y,
        space: Euclidean::new(2),
        wrong: false,
    }
}

fn rosenbrock_like() -> Linear {
    Linear {
        a: vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![1.0, 1.0]],
        b: vec![1.0, 2.0, 3.0],
        space: Euclidean::new(2),
    }
}

#[test]
fn both_solvers_both_linear_solvers_recover_an_exponential() {
    let p = exp_fit([2.0, -1.5], 50, 0.0);
    for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
        for ls in [LinearSolver::DenseQr, LinearSolver::DenseNormalCholesky] {
            for jac in [
                JacobianSource::Analytic,
                JacobianSource::AutoDiff,
                JacobianSource::Numeric,
            ] {
                let o = Options {
                    linear_solver: ls,
                    jacobian: jac,
                    ..Options::default()
                };
                let s = method.with_options(o).solve(&p, &[1.0, 0.0]).unwrap();
                assert!(
                    s.report.termination.is_converged(),
                    "{method:?} {ls:?} {jac:?}: {}",
                    s.report
                );
                assert!(
                    (s.params[0] - 2.0).abs() < 1e-8 && (s.params[1] + 1.5).abs() < 1e-8,
                    "{:?}",
                    s.params
                );
                assert!(s.report.final_cost < 1e-18);
            }
        }
    }
}

#[test]
fn report_is_ceres_like_and_consistent() {
    let p = exp_fit([2.0, -1.5], 50, 1e-3);
    let s = LevenbergMarquardt::default()
        .solve(&p, &[1.0, 0.0])
        .unwrap();
    let r = &s.report;
    assert!(r.is_usable());
    assert!(r.final_cost < r.initial_cost);
    assert_eq!(r.num_residuals, 50);
    assert_eq!(r.num_parameters, 2);
    assert!(r.jacobian_evaluations >= r.num_accepted());
    assert_eq!(r.jacobian, "analytic");
    assert_eq!(r.linear_solver, "qr");
    // The recorded costs never increase on accepted steps and end at the final cost.
    let accepted: Vec<&IterationRecord> = r.iterations.iter().filter(|i| i.accepted).collect();
    assert!(accepted.windows(2).all(|w| w[1].cost <= w[0].cost));
    assert_eq!(r.iterations.last().unwrap().cost, r.final_cost);
    let text = r.to_string();
    assert!(
        text.contains("iter") && text.contains("termination") && text.contains("final cost"),
        "{text}"
    );
    // The covariance exists and σ̂² = 2·cost/(m − n).
    let cov = s.covariance.as_ref().unwrap();
    assert!((cov.sigma2 - 2.0 * r.final_cost / 48.0).abs() < 1e-18);
}

#[test]
fn last_accepted_step_is_kept() {
    let p = exp_fit([2.0, -1.5], 30, 1e-3);
    let s = LevenbergMarquardt::default()
        .solve(&p, &[1.0, 0.0])
        .unwrap();
    let mut r = [0.0];
    let cost: f64 = (0..30)
        .map(|i| {
            p.residual(&s.params, i, &mut r).unwrap();
            0.5 * r[0] * r[0]
        })
        .sum();
    assert_eq!(cost, s.report.final_cost);
}

/// r = (b0 + b1) t − y: only the sum is determined.
struct SumOnly {
    t: Vec<f64>,
    space: Euclidean,
}

impl Problem for SumOnly {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.t.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        r[0] = (b[0] + b[1]) * self.t[i] - 3.0 * self.t[i] * self.t[i];
        Ok(())
    }
}

#[test]
fn rank_deficiency_is_reported_never_nan() {
    let p = SumOnly {
        t: vec![1.0, 2.0, 3.0, 4.0],
        space: Euclidean::new(2),
    };
    for ls in [LinearSolver::DenseQr, LinearSolver::DenseNormalCholesky] {
        let o = Options {
            linear_solver: ls,
            ..Options::default()
        };
        let gn = GaussNewton::new(o.clone()).solve(&p, &[0.0, 0.0]).unwrap();
        assert_eq!(gn.report.termination, Termination::RankDeficient, "{ls:?}");
        assert!(!gn.report.is_usable());
        assert!(gn.params.iter().all(|v| v.is_finite()));
        let lm = LevenbergMarquardt::new(o).solve(&p, &[0.0, 0.0]).unwrap();
        assert!(
            lm.params.iter().all(|v| v.is_finite()),
            "{ls:?}: {:?}",
            lm.params
        );
        assert_eq!(lm.conditioning.as_ref().unwrap().rank, 1, "{ls:?}");
        assert!(lm.covariance.is_none());
        // The null direction is (1, −1)/√2: b0 and b1 trade off.
        let d = &lm.conditioning.as_ref().unwrap().null_directions[0];
        assert!(
            (d[0] + d[1]).abs() < 1e-6 && (d[0].abs() - 0.5f64.sqrt()).abs() < 1e-6,
            "{d:?}"
        );
    }
}

/// r = sqrt(b) − 1 per block, undefined for b < 0, plus a pull towards negative values.
struct SqrtDomain {
    space: Euclidean,
}

impl Problem for SqrtDomain {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        2
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        if i == 0 {
            if b[0].re() < 0.0 {
                return Err(EvalError::OutOfDomain {
                    block: i,
                    reason: "b < 0".into(),
                });
            }
            r[0] = b[0].sqrt() - 1.0;
        } else {
            r[0] = (b[0] + 0.5) * 0.1;
        }
        Ok(())
    }
}

#[test]
fn steps_into_undefined_regions_are_rejected_not_fatal() {
    let p = SqrtDomain {
        space: Euclidean::new(1),
    };
    for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
        let s = method
            .with_options(Options::default())
            .solve(&p, &[0.01])
            .unwrap();
        assert!(
            s.params[0] >= 0.0 && s.params[0].is_finite(),
            "{method:?}: {:?}",
            s.params
        );
        assert!(s.report.final_cost <= s.report.initial_cost);
    }
}

/// r_i = x − i with an analytic Jacobian that is NaN in block 7 only.
struct NanJacobian(Euclidean);

impl Problem for NanJacobian {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.0
    }
    fn num_blocks(&self) -> usize {
        10
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        r[0] = x[0] - i as f64;
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&self, x: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        r[0] = x[0] - i as f64;
        j[0] = if i == 7 { f64::NAN } else { 1.0 };
        Ok(())
    }
}

/// A Jacobian that is not finite is blamed on its own block, not on block 0.
#[test]
fn a_non_finite_jacobian_names_its_block() {
    for linear_solver in [LinearSolver::DenseQr, LinearSolver::DenseNormalCholesky] {
        let lm = LevenbergMarquardt::new(Options {
            linear_solver,
            jacobian: JacobianSource::Analytic,
            ..Options::default()
        });
        let e = lm
            .solve(&NanJacobian(Euclidean::new(1)), &[0.0])
            .unwrap_err();
        assert!(
            matches!(
                e,
                Error::InitialEvaluation(EvalError::NonFinite { block: 7 })
            ),
            "{linear_solver:?}: {e:?}"
        );
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let p = exp_fit([2.0, -1.5], 10, 0.0);
    let lm = LevenbergMarquardt::default();
    assert!(matches!(
        lm.solve(&p, &[1.0]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        lm.solve(&p, &[f64::NAN, 0.0]),
        Err(Error::NonFiniteStart)
    ));
    // exp overflows at the start: the residual is not finite there.
    assert!(matches!(
        lm.solve(&p, &[1.0, 1e308]),
        Err(Error::InitialEvaluation(_))
    ));
    let few = exp_fit([2.0, -1.5], 1, 0.0);
    assert!(matches!(
        lm.solve(&few, &[1.0, 0.0]),
        Err(Error::NotEnoughData {
            residuals: 1,
            unknowns: 2
        })
    ));
    let bad = Options {
        gradient_tolerance: f64::NAN,
        ..Options::default()
    };
    assert!(matches!(
        LevenbergMarquardt::new(bad).solve(&p, &[1.0, 0.0]),
        Err(Error::InvalidOptions(_))
    ));
    let bad = Options {
        loss: Loss::Cauchy(-1.0),
        ..Options::default()
    };
    assert!(matches!(
        GaussNewton::new(bad).solve(&p, &[1.0, 0.0]),
        Err(Error::InvalidOptions(_))
    ));
    let no_analytic = Options {
        jacobian: JacobianSource::Analytic,
        ..Options::default()
    };
    assert!(matches!(
        LevenbergMarquardt::new(no_analytic).solve(&rosenbrock_like(), &[0.0, 0.0]),
        Err(Error::NoAnalyticJacobian)
    ));
}

#[test]
fn observer_sees_every_iteration_and_can_stop() {
    let p = exp_fit([2.0, -1.5], 40, 1e-3);
    let mut seen = 0;
    let mut obs = |r: &IterationRecord, x: &[f64]| {
        seen += 1;
        assert_eq!(r.iteration, seen);
        assert_eq!(x.len(), 2);
        if r.iteration == 2 {
            Control::Stop
        } else {
            Control::Continue
        }
    };
    let s = LevenbergMarquardt::default()
        .solve_with_observer(&p, &[1.0, 0.0], &mut obs)
        .unwrap();
    assert_eq!(s.report.termination, Termination::ObserverStopped);
    assert_eq!(s.report.num_iterations(), 2);
    assert!(s.report.is_usable());
}

#[test]
fn max_iterations_is_reported() {
    let p = exp_fit([2.0, -1.5], 40, 1e-3);
    let o = Options {
        max_iterations: 1,
        ..Options::default()
    };
    let s = LevenbergMarquardt::new(o).solve(&p, &[1.0, 0.0]).unwrap();
    assert_eq!(s.report.termination, Termination::MaxIterations);
    assert_eq!(s.report.num_iterations(), 1);
}

#[test]
fn checker_catches_a_wrong_analytic_jacobian() {
    let mut p = exp_fit([2.0, -1.5], 20, 0.0);
    let ok = check_jacobians(
        &p,
        &[1.3, 0.4],
        JacobianSource::Analytic,
        JacobianSource::AutoDiff,
    )
    .unwrap();
    assert!(ok.max_relative_error < 1e-14, "{ok:?}");
    p.wrong = true;
    let bad = check_jacobians(
        &p,
        &[1.3, 0.4],
        JacobianSource::Analytic,
        JacobianSource::Numeric,
    )
    .unwrap();
    assert!(bad.max_relative_error > 5e-3, "{bad:?}");
    assert_eq!(bad.worst.2, 1, "the wrong column is found");
}

#[test]
fn cauchy_loss_resists_gross_outliers() {
    // A line y = 1 + 2t with every fifth point moved far off.
    let t: Vec<f64> = (0..50).map(|i| i as f64 / 10.0).collect();
    let b: Vec<f64> = t
        .iter()
        .enumerate()
        .map(|(i, t)| 1.0 + 2.0 * t + if i % 5 == 0 { 30.0 } else { 0.0 })
        .collect();
    let p = Linear {
        a: t.iter().map(|t| vec![1.0, *t]).collect(),
        b,
        space: Euclidean::new(2),
    };
    let plain = LevenbergMarquardt::default()
        .solve(&p, &[0.0, 0.0])
        .unwrap();
    assert!(
        (plain.params[0] - 1.0).abs() > 1.0,
        "least squares is pulled off: {:?}",
        plain.params
    );
    for loss in [
        Loss::Cauchy(0.5),
        Loss::Huber(0.5),
        Loss::SoftL1(0.5),
        Loss::Tukey(3.0),
    ] {
        for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
            let o = Options {
                loss,
                ..Options::default()
            };
            // Start from the least-squares answer, as a user would; Tukey is not convex and
            // needs a start inside its scale (the Cauchy answer).
            let start = if matches!(loss, Loss::Tukey(_)) {
                vec![1.05, 1.98]
            } else {
                plain.params.clone()
            };
            let s = method.with_options(o).solve(&p, &start).unwrap();
            // Redescending Tukey ignores the outliers; Cauchy still feels a pull ~ a²/30 each;
            // Huber and soft-L1 a bounded one, ~ a each.
            let tol = match loss {
                Loss::Tukey(_) => 1e-6,
                Loss::Cauchy(_) => 1e-2,
                _ => 0.5,
            };
            assert!(
                (s.params[0] - 1.0).abs() < tol && (s.params[1] - 2.0).abs() < tol / 5.0,
                "{loss:?} {method:?}: {:?}",
                s.params
            );
        }
    }
}

fn solve_normal_equations(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    // Tiny dense solve by Gaussian elimination with partial pivoting, independent of nlls.
    let n = a[0].len();
    let mut m = vec![vec![0.0; n + 1]; n];
    for (row, bi) in a.iter().zip(b) {
        for i in 0..n {
            for j in 0..n {
                m[i][j] += row[i] * row[j];
            }
            m[i][n] += row[i] * bi;
        }
    }
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))
            .unwrap();
        m.swap(c, p);
        for r in 0..n {
            if r != c {
                let f = m[r][c] / m[c][c];
                let pivot_row = m[c].clone();
                for (x, p) in m[r][c..].iter_mut().zip(&pivot_row[c..]) {
                    *x -= f * p;
                }
            }
        }
    }
    (0..n).map(|i| m[i][n] / m[i][i]).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Linear problems: one Gauss-Newton step lands on the least-squares solution; LM agrees.
    #[test]
    fn linear_problems_are_solved_exactly(
        n in 1usize..6,
        extra in 0usize..10,
        seed in proptest::collection::vec(-1.0f64..1.0, 200),
    ) {
        let m = n + extra + 1;
        let a: Vec<Vec<f64>> = (0..m).map(|i| (0..n).map(|k| seed[(i * n + k) % 200] + if i % n == k { 2.0 } else { 0.0 }).collect()).collect();
        let b: Vec<f64> = (0..m).map(|i| seed[(i * 7 + 3) % 200] * 3.0).collect();
        let expected = solve_normal_equations(&a, &b);
        let p = Linear { a, b, space: Euclidean::new(n) };
        for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
            for ls in [LinearSolver::DenseQr, LinearSolver::DenseNormalCholesky] {
                let o = Options { linear_solver: ls, ..Options::default() };
                let s = method.with_options(o).solve(&p, &vec![0.0; n]).unwrap();
                prop_assert!(s.report.is_usable());
                for (x, e) in s.params.iter().zip(&expected) {
                    prop_assert!((x - e).abs() < 1e-7 * (1.0 + e.abs()), "{:?} {:?}: {:?} vs {:?}", method, ls, s.params, expected);
                }
            }
        }
    }

    /// Noise-free exponentials are recovered from a distant start; all Jacobian sources agree.
    #[test]
    fn exponentials_are_recovered(b0 in 0.5f64..5.0, b1 in -3.0f64..1.0) {
        let p = exp_fit([b0, b1], 25, 0.0);
        let s = LevenbergMarquardt::default().solve(&p, &[1.0, 0.0]).unwrap();
        prop_assert!((s.params[0] - b0).abs() < 1e-7 * b0 && (s.params[1] - b1).abs() < 1e-7, "{:?} vs {:?}", s.params, (b0, b1));
        // Central differences step a coordinate relative to its size (as MINPACK and Ceres):
        // one within 1e-2 of zero gets a step whose rounding alone exceeds 1e-7 here, so the
        // agreement is checked away from zero.
        let at = [b0 * 0.7, b1 + 0.3];
        prop_assume!(at[1].abs() > 1e-2);
        let c = check_jacobians(&p, &at, JacobianSource::AutoDiff, JacobianSource::Numeric).unwrap();
        prop_assert!(c.max_relative_error < 1e-7, "{:?} at {:?}", c, at);
    }
}

/// `a_p = aTb · b_p` with some of the pose's tangent coordinates held: a custom model on
/// `Subset<Se3>`, differentiated by dual numbers through the subset's `plus`.
struct HeldPose {
    a: Vec<[f64; 3]>,
    b: Vec<[f64; 3]>,
    space: nlls::Subset<nlls::problems::geometry::Se3>,
}

impl Problem for HeldPose {
    type Manifold = nlls::Subset<nlls::problems::geometry::Se3>;
    fn manifold(&self) -> &Self::Manifold {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.a.len()
    }
    fn block_size(&self) -> usize {
        3
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let p = nlls::problems::geometry::rotate(&x[3..12], &self.b[i]);
        for k in 0..3 {
            r[k] = p[k] + x[k] - self.a[i][k];
        }
        Ok(())
    }
}

#[test]
fn held_coordinates_stay_and_the_free_ones_are_solved() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use nlls::problems::geometry::{Se3, params_to_pose, pose_to_params};
    let truth = Isometry3::from_parts(
        Translation3::new(0.3, -0.2, 1.1),
        UnitQuaternion::from_euler_angles(0.4, -0.3, 1.2),
    );
    let b: Vec<[f64; 3]> = (0..40)
        .map(|i| {
            let f = i as f64;
            [(0.7 * f).sin(), (1.3 * f).cos(), 0.05 * f - 1.0]
        })
        .collect();
    let a = b
        .iter()
        .map(|p| {
            (truth * nalgebra::Point3::from(Vector3::from(*p)))
                .coords
                .into()
        })
        .collect();
    let autodiff = Options {
        jacobian: JacobianSource::AutoDiff,
        ..Options::default()
    };
    // Rotation held at the truth, translation started 0.5 m off: the translation is found.
    let start = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), truth.rotation);
    let p = HeldPose {
        a,
        b,
        space: nlls::Subset::new(Se3::default(), &[3, 4, 5]).unwrap(),
    };
    let s = LevenbergMarquardt::new(autodiff.clone())
        .solve(&p, &pose_to_params(&start))
        .unwrap();
    let got = params_to_pose(&s.params);
    assert!((got.translation.vector - truth.translation.vector).norm() < 1e-9);
    assert!(got.rotation.angle_to(&truth.rotation) < 1e-12);
    assert_eq!(s.covariance.as_ref().unwrap().matrix.len(), 9);
    let c = check_jacobians(
        &p,
        &s.params,
        JacobianSource::AutoDiff,
        JacobianSource::Numeric,
    )
    .unwrap();
    assert!(c.max_relative_error < 1e-6, "{c:?}");
    // Translation held at a wrong value: it stays, bit for bit, and the rotation moves.
    let wrong = Isometry3::from_parts(
        Translation3::new(0.3, -0.2, 1.0),
        UnitQuaternion::identity(),
    );
    let p = HeldPose {
        space: nlls::Subset::new(Se3::default(), &[0, 1, 2]).unwrap(),
        ..p
    };
    let s = LevenbergMarquardt::new(autodiff.clone())
        .solve(&p, &pose_to_params(&wrong))
        .unwrap();
    assert_eq!(&s.params[..3], &[0.3, -0.2, 1.0]);
    assert!(params_to_pose(&s.params).rotation.angle_to(&truth.rotation) < 0.1);
    // Everything held: a typed error, not a solve.
    let p = HeldPose {
        space: nlls::Subset::new(Se3::default(), &[0, 1, 2, 3, 4, 5]).unwrap(),
        ..p
    };
    assert_eq!(
        LevenbergMarquardt::new(autodiff).solve(&p, &pose_to_params(&wrong)),
        Err(Error::NoUnknowns)
    );
}

/// Several rigid views of one point set with an unknown common scale:
/// `a_kj = T_k · (s · b_j)`, unknowns `(s, T_1 … T_K)` on `(Euclidean, Repeat<Se3>)`.
struct ScaledViews {
    b: Vec<[f64; 3]>,
    /// `a[k][j]`, the points seen in view k.
    a: Vec<Vec<[f64; 3]>>,
    space: (Euclidean, nlls::Repeat<nlls::problems::geometry::Se3>),
}

impl Problem for ScaledViews {
    type Manifold = (Euclidean, nlls::Repeat<nlls::problems::geometry::Se3>);
    fn manifold(&self) -> &Self::Manifold {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.a.len() * self.b.len()
    }
    fn block_size(&self) -> usize {
        3
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let (k, j) = (i / self.b.len(), i % self.b.len());
        let pose = &x[1 + 12 * k..1 + 12 * (k + 1)];
        let p = nlls::problems::geometry::rotate(&pose[3..12], &self.b[j]);
        for c in 0..3 {
            r[c] = p[c] * x[0] + pose[c] - self.a[k][j][c];
        }
        Ok(())
    }
}

#[test]
fn repeated_pose_blocks_and_a_shared_unknown_are_solved_together() {
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
    use nlls::problems::geometry::{Se3, params_to_pose, pose_to_params};
    let scale = 1.25;
    let views: Vec<Isometry3<f64>> = (0..4)
        .map(|k| {
            let f = k as f64;
            Isometry3::from_parts(
                Translation3::new(0.2 * f, -0.1 * f, 1.0 + 0.05 * f),
                UnitQuaternion::from_euler_angles(0.3 * f, -0.2, 0.5 * f - 0.4),
            )
        })
        .collect();
    let b: Vec<[f64; 3]> = (0..30)
        .map(|j| {
            let f = j as f64;
            [(0.9 * f).sin(), (0.4 * f).cos(), 0.03 * f]
        })
        .collect();
    let a = views
        .iter()
        .map(|t| {
            b.iter()
                .map(|p| (t * Point3::from(Vector3::from(*p) * scale)).coords.into())
                .collect()
        })
        .collect();
    let p = ScaledViews {
        b,
        a,
        space: (Euclidean::new(1), nlls::Repeat::new(Se3::default(), 4)),
    };
    // Start: scale 1, every view turned by 0.2 rad and moved by 10 cm.
    let mut x0 = vec![1.0];
    for t in &views {
        let off = Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.2, 0.0, 0.0),
        );
        x0.extend(pose_to_params(&(t * off)));
    }
    for source in [JacobianSource::AutoDiff, JacobianSource::Numeric] {
        let options = Options {
            jacobian: source,
            ..Options::default()
        };
        let s = LevenbergMarquardt::new(options).solve(&p, &x0).unwrap();
        assert!(s.report.is_usable(), "{source:?}: {}", s.report);
        assert!(
            (s.params[0] - scale).abs() < 1e-8,
            "{source:?}: {}",
            s.params[0]
        );
        for (k, t) in views.iter().enumerate() {
            let got = params_to_pose(&s.params[1 + 12 * k..13 + 12 * k]);
            assert!((got.translation.vector - t.translation.vector).norm() < 1e-8);
            assert!(got.rotation.angle_to(&t.rotation) < 1e-8);
        }
        assert_eq!(s.report.num_parameters, 25);
    }
    let c = check_jacobians(&p, &x0, JacobianSource::AutoDiff, JacobianSource::Numeric).unwrap();
    assert!(c.max_relative_error < 1e-6, "{c:?}");
}

/// y = (a + b) t + (c + d) e^{0.1 t}: a trades with b and c with d, two independent
/// redundancies.
struct TwoRedundancies {
    t: Vec<f64>,
    y: Vec<f64>,
    space: Euclidean,
}

impl Problem for TwoRedundancies {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.t.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, p: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let t = self.t[i];
        r[0] = (p[0] + p[1]) * t + (p[2] + p[3]) * (0.1 * t).exp() - self.y[i];
        Ok(())
    }
}

#[test]
fn free_directions_are_named_by_the_pairs_that_trade() {
    let t: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
    let y = t.iter().map(|t| 3.0 * t + 2.0 * (0.1 * t).exp()).collect();
    let p = TwoRedundancies {
        t,
        y,
        space: Euclidean::new(4),
    };
    for ls in [LinearSolver::DenseQr, LinearSolver::DenseNormalCholesky] {
        let options = Options {
            linear_solver: ls,
            ..Options::default()
        };
        let s = LevenbergMarquardt::new(options)
            .solve(&p, &[1.0, 0.5, 0.3, 0.2])
            .unwrap();
        let c = s.conditioning.as_ref().unwrap();
        assert_eq!(c.rank, 2, "{ls:?}");
        let support = |d: &Vec<f64>| (0..4).filter(|&i| d[i].abs() > 1e-8).collect::<Vec<_>>();
        let pairs: Vec<Vec<usize>> = c.null_directions.iter().map(support).collect();
        assert_eq!(
            pairs,
            vec![vec![0, 1], vec![2, 3]],
            "{ls:?}: {:?}",
            c.null_directions
        );
        for d in &c.null_directions {
            let (i, j) = (support(d)[0], support(d)[1]);
            assert!((d[i] + d[j]).abs() < 1e-8, "{ls:?}: {d:?}");
        }
    }
}

/// r = x²: Gauss-Newton halves x on every step and every step is a good one (gain ratio
/// 15/16), so Nielsen's rule divides μ by 3 each time; it stops at its floor.
struct Square(Euclidean);

impl Problem for Square {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.0
    }
    fn num_blocks(&self) -> usize {
        1
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, x: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
        r[0] = x[0] * x[0];
        Ok(())
    }
}

#[test]
fn the_damping_has_a_floor() {
    let options = Options {
        max_iterations: 200,
        function_tolerance: 0.0,
        gradient_tolerance: 0.0,
        parameter_tolerance: 0.0,
        ..Options::default()
    };
    let s = LevenbergMarquardt::new(options)
        .solve(&Square(Euclidean::new(1)), &[1.0])
        .unwrap();
    let damping: Vec<f64> = s.report.iterations.iter().map(|r| r.damping).collect();
    // 1e-4 / 3^k passes 1e-30 after 55 steps: without the floor it would go on to 1e-99.
    assert!(damping.len() > 100, "{:?}", s.report.termination);
    assert_eq!(
        damping.iter().copied().fold(f64::INFINITY, f64::min),
        LevenbergMarquardt::MIN_DAMPING
    );
    assert!(s.params[0].abs() < 1e-12, "{}", s.params[0]);
}

/// Two nearly parallel columns, `1` and `1 + e·t`: the scaled Jacobian's smallest singular
/// value is about `e/7` of the largest. Both linear solvers count the rank with one tolerance
/// (`RANK_TOLERANCE`), so the same data never turn degenerate because `Auto` switched from QR
/// to Cholesky past 1024 rows.
#[test]
fn qr_and_cholesky_agree_on_the_rank() {
    for (e, rank) in [(1e-4, 2), (1e-8, 1)] {
        let t: Vec<f64> = (0..50).map(|i| i as f64 / 49.0).collect();
        let p = Linear {
            a: t.iter().map(|&t| vec![1.0, 1.0 + e * t]).collect(),
            b: t.iter().map(|&t| 1.0 + (7.0 * t).sin() * 1e-3).collect(),
            space: Euclidean::new(2),
        };
        for ls in [LinearSolver::DenseQr, LinearSolver::DenseNormalCholesky] {
            let o = Options {
                linear_solver: ls,
                ..Options::default()
            };
            let s = LevenbergMarquardt::new(o).solve(&p, &[0.0, 0.0]).unwrap();
            let c = s.conditioning.unwrap();
            assert_eq!(c.rank, rank, "e = {e}, {ls:?}: {:?}", c.singular_values);
            assert_eq!(c.rank_tolerance, nlls::solvers::RANK_TOLERANCE);
            assert_eq!(s.covariance.is_some(), rank == 2, "e = {e}, {ls:?}");
        }
    }
}

/// y = a0 + a1 t + b0 t² + b1 t³ + b2 t⁴ with b1 held: the covariance read by component, and
/// the held coordinate mapped back into its block with zero variance.
struct Poly {
    t: Vec<f64>,
    y: Vec<f64>,
    space: (Euclidean, nlls::Subset<Euclidean>),
}

impl Problem for Poly {
    type Manifold = (Euclidean, nlls::Subset<Euclidean>);
    fn manifold(&self) -> &Self::Manifold {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.t.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let t = self.t[i];
        r[0] = x[0] + x[1] * t + x[2] * t * t + x[3] * t.powi(3) + x[4] * t.powi(4) - self.y[i];
        Ok(())
    }
}

#[test]
fn standard_errors_are_read_by_component_and_held_coordinates_map_back() {
    use nlls::Manifold;
    let t: Vec<f64> = (0..40).map(|i| i as f64 / 39.0).collect();
    let y = t
        .iter()
        .enumerate()
        .map(|(i, t)| 1.0 + 2.0 * t + 0.5 * t.powi(3) + if i % 2 == 0 { 1e-3 } else { -1e-3 })
        .collect();
    let space = (
        Euclidean::new(2),
        nlls::Subset::new(Euclidean::new(3), &[1]).unwrap(),
    );
    let problem = Poly { t, y, space };
    let o = Options {
        jacobian: JacobianSource::AutoDiff,
        ..Options::default()
    };
    let s = LevenbergMarquardt::new(o)
        .solve(&problem, &[0.0, 0.0, 0.0, 0.5, 0.0])
        .unwrap();
    let cov = s.covariance.unwrap();
    let all = cov.std_errors();
    assert_eq!(all.len(), 4);
    let parts = problem.space.components();
    assert_eq!(parts[1].ambient, 2..5);
    assert_eq!(parts[1].tangent, 2..4);
    let line = cov.block(parts[0].tangent.clone()).unwrap();
    assert_eq!(line.std_errors(), all[0..2]);
    let curve = problem
        .space
        .1
        .expand_covariance(&cov.block(parts[1].tangent.clone()).unwrap())
        .unwrap();
    assert_eq!(curve.std_errors(), [all[2], 0.0, all[3]]);
    assert_eq!(curve.get(0, 2), cov.get(2, 3));
    assert_eq!(s.params[parts[1].ambient.start + 1], 0.5);
    let named = line.std_errors_named(&["a0", "a1"]).unwrap();
    assert_eq!(named[1], ("a1", all[1]));
    assert!(cov.block(3..5).is_none());
}

/// r_i = u_i + c u_i² − b_i with u_i = Σ_k a_ik x_k: a mildly nonlinear model that takes
/// several damped iterations from 0.
struct Quadratic {
    a: Vec<Vec<f64>>,
    b: Vec<f64>,
    c: f64,
    space: Euclidean,
}

impl Problem for Quadratic {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.b.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, x: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        let mut u = D::from(0.0);
        for (a, &xk) in self.a[i].iter().zip(x) {
            u += xk * *a;
        }
        r[0] = u + u * u * self.c - self.b[i];
        Ok(())
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// The QR path pivots its columns (the largest norm first) and maps the step, the model's
    /// predicted reduction and the covariance back to the unknowns' order: with column scales
    /// rising from 10⁻² to 10² (so the pivoting reverses them), every iteration — cost, step,
    /// damping, gain ratio — and the standard errors match the Cholesky path's.
    #[test]
    fn the_pivoted_qr_path_matches_cholesky_iteration_by_iteration(
        n in 2usize..7,
        seed in proptest::collection::vec(-1.0f64..1.0, 40 * 7 + 40),
        c in 0.05f64..0.3,
    ) {
        let m = 40;
        let scale = |k: usize| 10f64.powf(-2.0 + 4.0 * k as f64 / (n - 1) as f64);
        let a: Vec<Vec<f64>> = (0..m)
            .map(|i| (0..n).map(|k| seed[i * 7 + k] * scale(k)).collect())
            .collect();
        let b: Vec<f64> = (0..m).map(|i| 0.5 + seed[40 * 7 + i]).collect();
        let p = Quadratic { a, b, c, space: Euclidean::new(n) };
        let solve = |ls| {
            let o = Options { linear_solver: ls, max_iterations: 30, ..Options::default() };
            LevenbergMarquardt::new(o).solve(&p, &vec![0.0; n]).unwrap()
        };
        let qr = solve(LinearSolver::DenseQr);
        let ch = solve(LinearSolver::DenseNormalCholesky);
        let close = |x: f64, y: f64, what: &str| {
            prop_assert!(
                (x - y).abs() <= 1e-6 * x.abs().max(y.abs()) + 1e-12,
                "{what}: QR {x} vs Cholesky {y}"
            );
            Ok(())
        };
        let (rq, rc) = (&qr.report.iterations, &ch.report.iterations);
        prop_assert!(rq.len() >= 2, "{} iterations", rq.len());
        for (q, h) in rq.iter().zip(rc).take(6) {
            prop_assert_eq!(q.accepted, h.accepted);
            close(q.cost, h.cost, "cost")?;
            close(q.step_norm, h.step_norm, "step norm")?;
            close(q.damping, h.damping, "damping")?;
            // The actual reduction is a difference of costs: compared only where it is not
            // rounding of the cost itself.
            if q.cost_change.abs() > 1e-3 * q.cost {
                close(q.gain_ratio, h.gain_ratio, "gain ratio")?;
            }
        }
        for (x, y) in qr.params.iter().zip(&ch.params) {
            close(*x, *y, "estimate")?;
        }
        let (sq, sc) = (
            qr.covariance.unwrap().std_errors(),
            ch.covariance.unwrap().std_errors(),
        );
        for (x, y) in sq.iter().zip(&sc) {
            close(*x, *y, "standard error")?;
        }
    }
}
