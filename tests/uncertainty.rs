//! How sure a result is, which rows are bad, and whether the data determine the unknowns:
//! covariance against Monte Carlo, robust fits with outliers, degenerate data as typed errors.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use nlls::problems::FitError;
use nlls::problems::hand_eye::HAND_EYE_V2_NAMES;
use nlls::problems::hand_eye::HandEye;
use nlls::problems::observability::check_solution;
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::problems::synth::{Rng, Spec};
use nlls::{LevenbergMarquardt, Loss, Options, Solver};
use std::path::{Path, PathBuf};

fn degenerate(r: Result<impl std::fmt::Debug, FitError>) -> String {
    match r {
        Err(FitError::Degenerate(m)) => m,
        other => panic!("expected a Degenerate error, got {other:?}"),
    }
}

/// Poses whose hand rotations are `rot(i)`, at varied positions; c_p noise-free.
fn hand_eye_with(rot: impl Fn(usize, &mut Rng) -> UnitQuaternion<f64>, n: usize) -> HandEye {
    let mut g = Rng::new(3);
    let c_t_arm = g.pose();
    let h_p = Vector3::new(0.02, -0.03, 0.1);
    let poses: Vec<Isometry3<f64>> = (0..n)
        .map(|i| {
            let r = rot(i, &mut g);
            Isometry3::from_parts(
                Translation3::new(
                    g.uniform(0.3, 0.7),
                    g.uniform(-0.3, 0.3),
                    g.uniform(0.2, 0.6),
                ),
                r,
            )
        })
        .collect();
    let c_p = poses
        .iter()
        .map(|a| {
            let p = c_t_arm * a * Point3::from(h_p) + g.gauss3(1e-3);
            [p.x, p.y, p.z]
        })
        .collect();
    HandEye::new(poses, c_p).unwrap()
}

#[test]
fn ver2_with_one_hand_orientation_is_refused() {
    let he = hand_eye_with(|_, _| UnitQuaternion::from_euler_angles(3.0, 0.1, 0.2), 30);
    let m = degenerate(he.fit_v2(&LevenbergMarquardt::default(), None));
    assert_eq!(
        m,
        "every pose has the same hand orientation: h_p and the camera translation cannot be separated"
    );
}

#[test]
fn ver2_with_rotations_about_one_axis_names_the_axis() {
    let axis = Unit::new_normalize(Vector3::new(0.0, 0.0, 1.0));
    let base = UnitQuaternion::from_euler_angles(3.0, 0.0, 0.0);
    let he = hand_eye_with(
        |i, _| base * UnitQuaternion::from_axis_angle(&axis, 0.1 * i as f64),
        30,
    );
    let m = degenerate(he.fit_v2(&LevenbergMarquardt::default(), None));
    assert_eq!(
        m,
        "the hand rotates only about one axis ([0.000, 0.000, 1.000] in the hand frame): h_p along that axis cannot be determined"
    );
    // The same degeneracy seen from the solution: the scaled Jacobian's null direction.
    let sol = LevenbergMarquardt::default()
        .solve(
            &he.problem_v2(Default::default()),
            &[
                0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
            ],
        )
        .unwrap();
    let m = degenerate(check_solution(&sol, &HAND_EYE_V2_NAMES));
    assert!(
        m.starts_with("the data determine only 8 of 9 unknowns; free: "),
        "{m}"
    );
    assert!(
        m.contains("h_p z") && m.contains("camera translation"),
        "{m}"
    );
}

#[test]
fn registration_with_collinear_or_identical_points_is_refused() {
    let b: Vec<[f64; 3]> = (0..10)
        .map(|i| [0.1 * i as f64, 0.2 * i as f64, 0.0])
        .collect();
    let a = b.iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect();
    let reg = Registration::new(a, b).unwrap();
    let m = degenerate(reg.fit(&LevenbergMarquardt::default(), None));
    assert_eq!(
        m,
        "the points lie on one line (direction [0.447, 0.894, 0.000] in frame b): the rotation about that line cannot be determined"
    );
    let same = Registration::new(vec![[1.0, 2.0, 3.0]; 5], vec![[0.0, 1.0, 0.0]; 5]).unwrap();
    assert_eq!(
        degenerate(same.fit(&LevenbergMarquardt::default(), None)),
        "all points coincide (identical rows): the rotation cannot be determined"
    );
    let two = Registration::new(
        vec![[1.0, 2.0, 3.0], [0.0, 0.0, 1.0]],
        vec![[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
    )
    .unwrap();
    assert_eq!(
        degenerate(two.fit(&LevenbergMarquardt::default(), None)),
        "2 point pairs for 6 unknowns: a rigid transform needs at least 3 points not on one line"
    );
}

#[test]
fn too_few_rows_for_ver2_and_degenerate_planes_are_refused() {
    let he = hand_eye_with(|_, g| g.rotation(), 2);
    assert_eq!(
        degenerate(he.fit_v2(&LevenbergMarquardt::default(), None)),
        "2 arm poses for 9 unknowns: ver.2 needs at least 3 poses with the hand rotated about two axes"
    );
    let lm = LevenbergMarquardt::default();
    let two = Plane::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]).unwrap();
    assert_eq!(
        degenerate(two.fit(&lm, None)),
        "2 points: a plane needs at least 3 points not on one line"
    );
    let line = Plane::new((0..5).map(|i| [i as f64, 2.0 * i as f64, 1.0]).collect()).unwrap();
    assert!(degenerate(line.fit(&lm, None)).starts_with("the points lie on one line"));
    let same = Plane::new(vec![[1.0, 1.0, 1.0]; 6]).unwrap();
    assert!(degenerate(same.fit(&lm, None)).starts_with("all points coincide (identical rows)"));
}

#[test]
fn a_weakly_determined_marker_gives_a_warning_naming_it() {
    // Tilts of at most 0.05°: h_p is barely separable from the camera translation.
    let s = HandEye::synthetic(4, Spec::new(200).with_sigma(1e-4).with_max_tilt_deg(0.05));
    let fit = s.data.fit_v2(&LevenbergMarquardt::default(), None).unwrap();
    assert_eq!(fit.warnings.len(), 1, "{:?}", fit.warnings);
    assert!(
        fit.warnings[0].starts_with("weakly determined") && fit.warnings[0].contains("h_p"),
        "{:?}",
        fit.warnings
    );
    let ok = HandEye::synthetic(4, Spec::new(200))
        .data
        .fit_v2(&LevenbergMarquardt::default(), None)
        .unwrap();
    assert!(ok.warnings.is_empty(), "{:?}", ok.warnings);
}

/// 300 noisy realizations of one ver.2 set: the spread of the estimates matches the predicted
/// standard errors within 15 % in every tangent direction.
#[test]
fn monte_carlo_spread_matches_the_covariance() {
    let base = HandEye::synthetic(5, Spec::new(60).with_sigma(0.0).with_max_marker_offset(0.3));
    let poses = base.data.arm_poses();
    let truth = base.truth;
    let lm = LevenbergMarquardt::default();
    let runs = 300;
    let mut g = Rng::new(77);
    let mut errors: Vec<[f64; 9]> = Vec::new();
    let mut predicted = [0.0; 9];
    for _ in 0..runs {
        let c_p = base
            .data
            .camera_points()
            .iter()
            .map(|p| {
                [
                    p[0] + 1e-3 * g.gauss(),
                    p[1] + 1e-3 * g.gauss(),
                    p[2] + 1e-3 * g.gauss(),
                ]
            })
            .collect();
        let he = HandEye::new(poses.clone(), c_p).unwrap();
        let fit = he.fit_v2(&lm, Some(truth)).unwrap();
        let e = fit.estimate;
        // The error in the estimate's tangent coordinates: truth = estimate ⊞ δ.
        let r = e.c_t_arm.rotation;
        let dt = r.inverse() * (truth.c_t_arm.translation.vector - e.c_t_arm.translation.vector);
        let dr = (r.inverse() * truth.c_t_arm.rotation).scaled_axis();
        let dh = truth.h_p - e.h_p;
        errors.push([dt.x, dt.y, dt.z, dr.x, dr.y, dr.z, dh.x, dh.y, dh.z]);
        let se = fit.solution.covariance.as_ref().unwrap().std_errors();
        for k in 0..9 {
            predicted[k] += se[k] / runs as f64;
        }
    }
    for k in 0..9 {
        let mean = errors.iter().map(|e| e[k]).sum::<f64>() / runs as f64;
        let sd =
            (errors.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (runs - 1) as f64).sqrt();
        let ratio = sd / predicted[k];
        assert!(
            (ratio - 1.0).abs() < 0.15,
            "{}: empirical {sd:.3e} vs predicted {:.3e}",
            HAND_EYE_V2_NAMES[k],
            predicted[k]
        );
    }
}

fn precision_recall(flagged: &[usize], truth: &[usize]) -> (f64, f64) {
    let hits = flagged.iter().filter(|r| truth.contains(r)).count() as f64;
    (
        hits / flagged.len().max(1) as f64,
        hits / truth.len().max(1) as f64,
    )
}

fn cauchy() -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        loss: Loss::Cauchy(3e-3),
        ..Options::default()
    })
}

#[test]
fn cauchy_with_20_percent_outliers_on_synthetic_data() {
    for seed in 1..4 {
        let clean = HandEye::synthetic(seed, Spec::new(1000));
        let dirty = HandEye::synthetic(seed, Spec::new(1000).with_outliers(0.2));
        let e_clean = clean.data.fit_v2(&cauchy(), None).unwrap().estimate;
        let fit = dirty.data.fit_v2(&cauchy(), None).unwrap();
        let hp_clean = (e_clean.h_p - clean.truth.h_p).norm();
        let hp_dirty = (fit.estimate.h_p - dirty.truth.h_p).norm();
        // Twice the clean error, with a floor at the clean run's own standard error.
        assert!(
            hp_dirty < 2.0 * hp_clean.max(1e-4),
            "seed {seed}: {hp_dirty} vs {hp_clean}"
        );
        let (p, r) = precision_recall(&fit.solution.outlier_rows(), &dirty.outlier_rows);
        assert!(
            p >= 0.95 && r >= 0.95,
            "seed {seed}: precision {p}, recall {r}"
        );

        let clean = Plane::synthetic(seed, Spec::new(1000));
        let dirty = Plane::synthetic(seed, Spec::new(1000).with_outliers(0.2));
        let n_clean = clean.data.fit(&cauchy(), None).unwrap().estimate.normal;
        let fit = dirty.data.fit(&cauchy(), None).unwrap();
        let angle = |a: Vector3<f64>, b: Vector3<f64>| a.dot(&b).abs().min(1.0).acos();
        let (ec, ed) = (
            angle(n_clean, clean.truth.normal),
            angle(fit.estimate.normal, dirty.truth.normal),
        );
        assert!(ed < 2.0 * ec.max(1e-4), "seed {seed}: plane {ed} vs {ec}");
        let (p, r) = precision_recall(&fit.solution.outlier_rows(), &dirty.outlier_rows);
        assert!(
            p >= 0.95 && r >= 0.95,
            "seed {seed}: plane precision {p}, recall {r}"
        );
    }
}

fn shared_generator() -> Option<PathBuf> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/bench/make_datasets.py");
    let python = std::process::Command::new("python3")
        .arg("--version")
        .output()
        .is_ok();
    if script.exists() && python {
        Some(script)
    } else {
        println!("skipped: {} or python3 is absent", script.display());
        None
    }
}

fn truth_rows(path: &Path) -> (serde_json::Value, Vec<usize>) {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let rows = serde_json::from_value(v["outlier_rows"].clone()).unwrap();
    (v, rows)
}

/// The acceptance data: `make_datasets.py --outliers 0.2`, hand-eye ver.2 and plane.
#[test]
fn cauchy_with_20_percent_outliers_on_the_shared_generator() {
    let Some(script) = shared_generator() else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("nlls-outliers-{}", std::process::id()));
    for extra in [&[][..], &["--outliers", "0.2"][..]] {
        let ok = std::process::Command::new("python3")
            .arg(&script)
            .args(["--kind", "all", "--n", "1000", "--seed", "3", "--out"])
            .arg(&dir)
            .args(extra)
            .output()
            .unwrap()
            .status
            .success();
        assert!(ok, "make_datasets.py runs");
    }
    let vec3 = |v: &serde_json::Value| {
        Vector3::new(
            v[0].as_f64().unwrap(),
            v[1].as_f64().unwrap(),
            v[2].as_f64().unwrap(),
        )
    };
    let he_err = |stem: &str| {
        let he = HandEye::from_csv(&dir.join(format!("{stem}.csv"))).unwrap();
        let (truth, rows) = truth_rows(&dir.join(format!("{stem}.truth.json")));
        let fit = he.fit_v2(&cauchy(), None).unwrap();
        (
            (fit.estimate.h_p - vec3(&truth["h_p"])).norm(),
            fit.solution.outlier_rows(),
            rows,
        )
    };
    let (clean, _, _) = he_err("hand_eye_n1000_s3");
    let (dirty, flagged, rows) = he_err("hand_eye_n1000_s3_o0.2");
    println!("hand-eye ver.2 h_p error: clean {clean:.2e} m, 20 % outliers {dirty:.2e} m");
    assert!(dirty < 2.0 * clean.max(1e-4));
    let (p, r) = precision_recall(&flagged, &rows);
    assert!(p >= 0.95 && r >= 0.95, "hand-eye precision {p}, recall {r}");
    let pl_err = |stem: &str| {
        let pl = Plane::from_csv(&dir.join(format!("{stem}.csv"))).unwrap();
        let (truth, rows) = truth_rows(&dir.join(format!("{stem}.truth.json")));
        let fit = pl.fit(&cauchy(), None).unwrap();
        (
            fit.estimate
                .normal
                .dot(&vec3(&truth["normal"]))
                .abs()
                .min(1.0)
                .acos(),
            fit.solution.outlier_rows(),
            rows,
        )
    };
    let (clean, _, _) = pl_err("plane_n1000_s3");
    let (dirty, flagged, rows) = pl_err("plane_n1000_s3_o0.2");
    println!("plane normal error: clean {clean:.2e} rad, 20 % outliers {dirty:.2e} rad");
    assert!(dirty < 2.0 * clean.max(1e-4));
    let (p, r) = precision_recall(&flagged, &rows);
    assert!(p >= 0.95 && r >= 0.95, "plane precision {p}, recall {r}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `y = a + b x` at 200 points `x ∈ [−1, 1]`, one residual per row.
struct Line {
    x: Vec<f64>,
    y: Vec<f64>,
    space: nlls::Euclidean,
}

impl nlls::Problem for Line {
    type Manifold = nlls::Euclidean;
    fn manifold(&self) -> &nlls::Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.x.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: nlls::Scalar>(
        &self,
        p: &[D],
        i: usize,
        r: &mut [D],
    ) -> Result<(), nlls::EvalError> {
        r[0] = p[0] + p[1] * self.x[i] - self.y[i];
        Ok(())
    }
}

/// The reported standard errors of a robust fit against the spread of its estimates over
/// 400 noisy copies: for every loss, on clean data and with 10 % outliers at 20 σ (the issue's
/// cases), within 15 %. σ̂²(J̃ᵀJ̃)⁻¹ of the reweighted Jacobian was off by 1.27–1.75× on clean
/// data and 0.5× with outliers; the sandwich is what the solver reports now.
#[test]
fn robust_losses_report_standard_errors_that_match_the_spread() {
    let m = 200;
    let x: Vec<f64> = (0..m)
        .map(|i| -1.0 + 2.0 * i as f64 / (m - 1) as f64)
        .collect();
    let cases = [
        (Loss::Huber(0.5), 0.0),
        (Loss::Cauchy(0.5), 0.0),
        (Loss::SoftL1(1.0), 0.0),
        (Loss::Tukey(4.685), 0.0),
        (Loss::Huber(1.345), 0.1),
        (Loss::Cauchy(2.385), 0.1),
        (Loss::Tukey(4.685), 0.1),
    ];
    for (loss, share) in cases {
        let lm = LevenbergMarquardt::new(Options {
            loss,
            ..Options::default()
        });
        let mut g = Rng::new(11);
        let runs = 400;
        let (mut est, mut se) = (Vec::new(), [0.0; 2]);
        for _ in 0..runs {
            let y: Vec<f64> = x
                .iter()
                .map(|&xi| {
                    let outlier = g.next_f64() < share;
                    1.0 + 0.5 * xi
                        + g.gauss()
                        + if outlier {
                            20.0 * g.gauss().signum()
                        } else {
                            0.0
                        }
                })
                .collect();
            let line = Line {
                x: x.clone(),
                y,
                space: nlls::Euclidean::new(2),
            };
            let fit = lm.solve(&line, &[1.0, 0.5]).unwrap();
            let s = fit.covariance.as_ref().expect("covariance").std_errors();
            se[0] += s[0] / runs as f64;
            se[1] += s[1] / runs as f64;
            est.push([fit.params[0], fit.params[1]]);
        }
        for k in 0..2 {
            let mean = est.iter().map(|e| e[k]).sum::<f64>() / runs as f64;
            let sd =
                (est.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (runs - 1) as f64).sqrt();
            let ratio = sd / se[k];
            println!("{loss} outliers {share}: coefficient {k}: spread / reported {ratio:.3}");
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "{loss} outliers {share}: coefficient {k}: {ratio}"
            );
        }
    }
}

/// One row of the line on parameter blocks: `a` and `b` as two blocks of one value each.
struct LineRow {
    x: f64,
    y: f64,
}

impl nlls::solvers::Residual for LineRow {
    fn residual<D: nlls::Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), nlls::EvalError> {
        r[0] = p[0][0] + p[1][0] * self.x - self.y;
        Ok(())
    }
}

/// The same Monte-Carlo on a `BlockProblem` (its covariance of chosen blocks, from the sparse
/// factorization): the sandwich under every loss, within 15 % of the spread.
#[test]
fn block_problems_under_robust_losses_report_standard_errors_that_match_the_spread() {
    use nlls::solvers::{AutoDiff, BlockProblem, Euclidean};
    let m = 200;
    let x: Vec<f64> = (0..m)
        .map(|i| -1.0 + 2.0 * i as f64 / (m - 1) as f64)
        .collect();
    for (loss, share) in [
        (Loss::Huber(0.5), 0.0),
        (Loss::Cauchy(2.385), 0.1),
        (Loss::Tukey(4.685), 0.1),
    ] {
        let lm = LevenbergMarquardt::default();
        let mut g = Rng::new(12);
        let runs = 300;
        let (mut est, mut se) = (Vec::new(), [0.0; 2]);
        for _ in 0..runs {
            let mut problem = BlockProblem::new();
            let a = problem
                .add_parameter_block(&[1.0], Euclidean::new(1))
                .unwrap();
            let b = problem
                .add_parameter_block(&[0.5], Euclidean::new(1))
                .unwrap();
            for &xi in &x {
                let outlier = g.next_f64() < share;
                let y = 1.0
                    + 0.5 * xi
                    + g.gauss()
                    + if outlier {
                        20.0 * g.gauss().signum()
                    } else {
                        0.0
                    };
                let id = problem
                    .add_residual_block(AutoDiff::<_, 1, 2>::new(LineRow { x: xi, y }), &[a, b])
                    .unwrap();
                problem.set_loss(id, loss).unwrap();
            }
            let fit = lm.solve_blocks(&mut problem).unwrap();
            assert!(
                fit.covariance.is_none(),
                "the reweighted σ̂²(J̃ᵀJ̃)⁻¹ is not reported"
            );
            let c = problem.covariance(&[a, b]).unwrap();
            se[0] += c.get(0, 0).sqrt() / runs as f64;
            se[1] += c.get(1, 1).sqrt() / runs as f64;
            est.push([problem.values(a).unwrap()[0], problem.values(b).unwrap()[0]]);
        }
        for k in 0..2 {
            let mean = est.iter().map(|e| e[k]).sum::<f64>() / runs as f64;
            let sd =
                (est.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (runs - 1) as f64).sqrt();
            let ratio = sd / se[k];
            println!(
                "blocks, {loss} outliers {share}: coefficient {k}: spread / reported {ratio:.3}"
            );
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "{loss} outliers {share}: coefficient {k}: {ratio}"
            );
        }
    }
}

/// A line through 200 points in [0, 1] and one far out at x = 20, whose leverage h is 0.96: the
/// fit passes close to it, so its raw residual is √(1 − h) of its noise and a gross error e
/// there shrinks to (1 − h)·e. The studentized norms the outlier test takes undo that: on
/// clean data their mean square at the lever row is the noise variance (the raw one is 1 − h
/// of it), and a 30 σ error at the lever row, which the raw test misses (its residual is about
/// 1.5 σ), is flagged (about 6 σ studentized).
#[test]
fn the_outlier_test_removes_leverage() {
    let mut x: Vec<f64> = (0..200).map(|i| i as f64 / 199.0).collect();
    x.push(20.0);
    let lever = x.len() - 1;
    let lm = LevenbergMarquardt::default();
    let mut g = Rng::new(5);
    let runs = 400;
    let (mut raw, mut studentized) = (0.0, 0.0);
    for _ in 0..runs {
        let y: Vec<f64> = x.iter().map(|&xi| 1.0 + 0.5 * xi + g.gauss()).collect();
        let line = Line {
            x: x.clone(),
            y,
            space: nlls::Euclidean::new(2),
        };
        let mut fit = lm.solve(&line, &[0.0, 0.0]).unwrap();
        assert!(fit.studentized_norms.is_none());
        fit.studentize(&line, &Options::default()).unwrap();
        let s = fit.studentized_norms.as_ref().expect("studentized norms");
        raw += fit.block_norms[lever].powi(2) / runs as f64;
        studentized += s[lever].powi(2) / runs as f64;
    }
    println!("lever row: mean square raw {raw:.3}, studentized {studentized:.3} (noise 1)");
    assert!((studentized - 1.0).abs() < 0.2, "{studentized}");
    assert!(raw < 0.1, "{raw}");

    let mut y: Vec<f64> = x.iter().map(|&xi| 1.0 + 0.5 * xi + g.gauss()).collect();
    y[lever] += 30.0;
    let line = Line {
        x: x.clone(),
        y,
        space: nlls::Euclidean::new(2),
    };
    let mut fit = lm.solve(&line, &[0.0, 0.0]).unwrap();
    assert!(fit.outlier_test().rows.is_empty(), "the raw test misses it");
    fit.studentize(&line, &Options::default()).unwrap();
    let test = fit.outlier_test();
    println!(
        "30 σ at the lever row: raw {:.2}, studentized {:.2}, flagged {:?} at {:?} σ",
        fit.block_norms[lever],
        fit.studentized_norms.as_ref().unwrap()[lever],
        test.rows,
        test.sigmas
    );
    assert!(fit.block_norms[lever] < 2.5);
    assert_eq!(test.rows, vec![lever]);
}

/// Under Huber, one-sided gross errors bias the plane's offset by about a standard error; the
/// pull of the flagged rows (the refit without them) predicts that bias, on average within
/// 0.5 σ, and on clean files it stays below the CLI's warning level.
#[test]
fn the_pull_of_flagged_rows_predicts_the_bias_of_a_bounded_loss() {
    let huber = LevenbergMarquardt::new(Options {
        loss: Loss::Huber(0.002),
        ..Options::default()
    });
    let seeds = 40;
    let (mut predicted, mut realized, mut large) = (0.0, 0.0, 0);
    for seed in 1..=seeds {
        let s = Plane::synthetic(100 + seed, Spec::new(1000).with_outliers(0.1));
        let fit = s.data.fit(&huber, None).unwrap();
        let rows = fit.solution.outlier_rows();
        let pull = nlls::solvers::pull(&huber, &s.data.problem(), &fit.solution, &rows).unwrap();
        assert!(pull.refit_usable && pull.rows == rows);
        // The offset is the third tangent coordinate, along the estimate's normal.
        let sign = fit.estimate.normal.dot(&s.truth.normal).signum();
        let se = fit.solution.covariance.as_ref().unwrap().std_errors()[2];
        predicted += sign * pull.shift_sigmas[2];
        realized += (sign * fit.estimate.offset - s.truth.offset) / se;
        large += (pull.max_sigmas().1 > 0.5) as usize;
    }
    let (predicted, realized) = (predicted / seeds as f64, realized / seeds as f64);
    assert!(realized > 0.5, "the bias the test is about: {realized} σ");
    assert!(
        (predicted - realized).abs() < 0.5,
        "predicted {predicted} σ, realized {realized} σ"
    );
    assert!(large as f64 >= 0.9 * seeds as f64, "{large} of {seeds}");
    let mut clean_large = 0;
    for seed in 1..=seeds {
        let s = Plane::synthetic(200 + seed, Spec::new(1000));
        let fit = s.data.fit(&huber, None).unwrap();
        let rows = fit.solution.outlier_rows();
        if rows.is_empty() {
            continue;
        }
        let pull = nlls::solvers::pull(&huber, &s.data.problem(), &fit.solution, &rows).unwrap();
        clean_large += (pull.max_sigmas().1 > 0.5) as usize;
    }
    assert!(
        clean_large <= 1,
        "{clean_large} of {seeds} clean fits pulled"
    );
}
