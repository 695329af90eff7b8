//! Bundle adjustment (BAL files, the Snavely camera): the minimum reached with every linear
//! solver, the closed-form Jacobian against dual numbers and differences, the file format
//! and its errors, robust losses.

use nlls::problems::FitError;
use nlls::problems::bundle_adjustment::{
    BalJacobian, BalObservation, BalProblem, BundleSettings, Quirks,
};
use nlls::{LevenbergMarquardt, LinearSolver, Loss, Options, check_block_jacobians};
use std::path::Path;

fn solver(linear_solver: LinearSolver, threads: usize) -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options {
        linear_solver,
        threads,
        ..Options::default()
    })
}

/// A copy of `start` adjusted with `kind` on one thread: the fit, asserted usable.
fn usable_fit(
    start: &BalProblem,
    kind: LinearSolver,
) -> nlls::problems::bundle_adjustment::BundleFit {
    let mut bal = start.clone();
    let fit = bal
        .bundle_adjust(&solver(kind, 1), &BundleSettings::default())
        .unwrap();
    let report = &fit.solution.report;
    assert!(report.is_usable(), "{kind:?}: {}", report.termination);
    fit
}

/// `2·cost/σ²` at the least-squares minimum is χ² with `2m − 9C − 3P + 7` degrees of freedom
/// (the 7 of the similarity gauge): within 5 of its standard deviations.
fn assert_at_the_minimum(bal: &BalProblem, cost: f64, noise: f64) {
    let dof =
        (2 * bal.observations.len() + 7 - 9 * bal.cameras.len() - 3 * bal.points.len()) as f64;
    let chi2 = 2.0 * cost / (noise * noise);
    assert!(
        (chi2 - dof).abs() < 5.0 * (2.0 * dof).sqrt(),
        "χ² {chi2} for {dof} degrees of freedom"
    );
}

#[test]
fn every_linear_solver_reaches_the_minimum_below_the_truth() {
    let (truth, start) = BalProblem::synthetic(12, 400, 4, 0.5, 3);
    let truth_cost = truth.cost().unwrap();
    let mut costs = Vec::new();
    for kind in [
        LinearSolver::Auto,
        LinearSolver::SparseSchur,
        LinearSolver::DenseSchur,
        LinearSolver::SparseNormalCholesky,
    ] {
        let mut bal = start.clone();
        let fit = bal
            .bundle_adjust(&solver(kind, 1), &BundleSettings::default())
            .unwrap();
        let report = &fit.solution.report;
        assert!(report.is_usable(), "{kind:?}: {}", report.termination);
        assert!(fit.initial_rms_px > 5.0, "a start far from the minimum");
        assert!(fit.final_cost < truth_cost, "{kind:?}");
        assert_at_the_minimum(&bal, fit.final_cost, 0.5);
        costs.push(fit.final_cost);
    }
    // Auto takes the Schur complement onto the cameras; all land on the same minimum.
    for c in &costs {
        assert!((c / costs[0] - 1.0).abs() < 1e-6, "{costs:?}");
    }
}

#[test]
fn autodiff_and_threads_give_the_same_minimum() {
    let (_, start) = BalProblem::synthetic(10, 300, 5, 0.5, 4);
    let mut a = start.clone();
    let fa = a
        .bundle_adjust(
            &solver(LinearSolver::SparseSchur, 1),
            &BundleSettings::default(),
        )
        .unwrap();
    let mut b = start.clone();
    let settings = BundleSettings {
        jacobian: BalJacobian::AutoDiff,
        ..BundleSettings::default()
    };
    let fb = b
        .bundle_adjust(&solver(LinearSolver::SparseSchur, 2), &settings)
        .unwrap();
    assert_eq!(fb.solution.report.jacobian, "autodiff");
    assert!((fa.final_cost / fb.final_cost - 1.0).abs() < 1e-8);
    for (p, q) in a.points.iter().zip(&b.points) {
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() < 1e-5 * (1.0 + p[k].abs()));
        }
    }
}

/// The closed-form Jacobian against dual numbers and central differences, over rotations from
/// exactly zero (the series) through small to large angles.
#[test]
fn analytic_jacobian_matches_autodiff_and_differences() {
    let (_, mut bal) = BalProblem::synthetic(6, 60, 3, 0.5, 5);
    // Give the cameras distortion and a range of rotation angles.
    let angles = [0.0, 1e-9, 1e-4, 0.3, 1.5, 3.0];
    for (c, &angle) in bal.cameras.iter_mut().zip(&angles) {
        let w = nalgebra::Vector3::new(c[0], c[1], c[2]);
        let axis = if w.norm() > 0.0 {
            w.normalize()
        } else {
            nalgebra::Vector3::x()
        };
        let r_old = nalgebra::Rotation3::from_scaled_axis(w);
        let r_new = nalgebra::Rotation3::from_scaled_axis(axis * angle);
        // Keep every point in front: move the camera frame with the rotation.
        let t = nalgebra::Vector3::new(c[3], c[4], c[5]);
        let centre = -(r_old.inverse() * t);
        let t = -(r_new * centre);
        let s = r_new.scaled_axis();
        *c = [s.x, s.y, s.z, t.x, t.y, t.z, c[6], -0.05, 0.004];
    }
    bal.observations.retain(|o| {
        let c = &bal.cameras[o.camera];
        let r = nalgebra::Rotation3::from_scaled_axis(nalgebra::Vector3::new(c[0], c[1], c[2]));
        let p = r * nalgebra::Vector3::from(bal.points[o.point])
            + nalgebra::Vector3::new(c[3], c[4], c[5]);
        p.z < -1.0
    });
    assert!(bal.observations.len() > 50);
    let build = |jacobian| {
        bal.block_problem(&BundleSettings {
            jacobian,
            loss: Loss::Trivial,
        })
        .unwrap()
        .problem
    };
    let analytic = build(BalJacobian::Analytic);
    let dual = build(BalJacobian::AutoDiff);
    let check = check_block_jacobians(&analytic, &dual).unwrap();
    assert!(check.max_relative_error < 1e-12, "{check:?}");
    // R·X as a matrix product against Rodrigues on the point: rounding only.
    assert!(check.max_residual_difference < 1e-9, "{check:?}");
    // Central differences, through the generic residual.
    let mut numeric = nlls::BlockProblem::new();
    let cams: Vec<_> = bal
        .cameras
        .iter()
        .map(|c| {
            numeric
                .add_parameter_block(c, nlls::Euclidean::new(9))
                .unwrap()
        })
        .collect();
    let pts: Vec<_> = bal
        .points
        .iter()
        .map(|p| {
            numeric
                .add_parameter_block(p, nlls::Euclidean::new(3))
                .unwrap()
        })
        .collect();
    for o in &bal.observations {
        let r = nlls::problems::bundle_adjustment::SnavelyReprojection { observed: o.xy };
        numeric
            .add_residual_block(
                nlls::Numeric::<_, 2>::new(r),
                &[cams[o.camera], pts[o.point]],
            )
            .unwrap();
    }
    let check = check_block_jacobians(&analytic, &numeric).unwrap();
    assert!(check.max_relative_error < 1e-6, "{check:?}");
    // A wrong column is caught: compare with the problem of other observations.
    let mut wrong = bal.clone();
    wrong.cameras[3][8] += 0.01;
    let other = wrong
        .block_problem(&BundleSettings::default())
        .unwrap()
        .problem;
    assert!(check_block_jacobians(&analytic, &other).is_err());
}

#[test]
fn a_file_reads_back_exactly_as_written() {
    let (_, bal) = BalProblem::synthetic(4, 30, 3, 0.5, 6);
    let mut text = Vec::new();
    bal.write_to(&mut text).unwrap();
    let back = BalProblem::from_reader(text.as_slice(), "round-trip").unwrap();
    assert_eq!(back, bal);
}

fn read(text: &str) -> String {
    BalProblem::from_reader(text.as_bytes(), "f.txt")
        .unwrap_err()
        .to_string()
}

#[test]
fn malformed_files_are_refused_with_the_line() {
    let camera = "0\n0\n0\n0\n0\n0\n500\n0\n0\n";
    let point = "0\n0\n-5\n";
    let good = format!("1 1 1\n0 0 1.5 2.5\n{camera}{point}");
    assert!(BalProblem::from_reader(good.as_bytes(), "f.txt").is_ok());
    let cases = [
        ("".to_string(), "f.txt: empty file"),
        ("1 1\n".to_string(), "f.txt:1: expected the header"),
        ("1 1 x\n".to_string(), "f.txt:1: expected the header"),
        ("0 1 1\n".to_string(), "f.txt:1: expected the header"),
        (
            format!("1 1 1\n0 0 1.5\n{camera}{point}"),
            "f.txt:2: observation 1 of 1: expected `camera point x y`, found 3 fields",
        ),
        (
            format!("1 1 1\n1 0 1.5 2\n{camera}{point}"),
            "f.txt:2: camera index 1 is out of range (the header declares 1)",
        ),
        (
            format!("1 1 1\n0 7 1.5 2\n{camera}{point}"),
            "f.txt:2: point index 7 is out of range",
        ),
        (
            format!("1 1 1\n0 0 1.5 abc\n{camera}{point}"),
            "f.txt:2: y: \"abc\" is not a number",
        ),
        (
            format!("1 1 1\n0 0 1.5 inf\n{camera}{point}"),
            "f.txt:2: y: \"inf\" is not finite",
        ),
        (
            format!("1 1 1\n0 0 1 2\n{camera}0\n0\n"),
            "the file ends after 11 of the 12 parameter values",
        ),
        (
            "1 1 1\n0 0 1 2\n0\n0\nnan\n".to_string(),
            "f.txt:5: camera 0 parameter 2: \"nan\" is not finite",
        ),
        (
            format!("1 1 1\n0 0 1 2\n{camera}{point}7\n"),
            "f.txt:15: data after the last point",
        ),
        // The header's observation count too high, then too low.
        (
            format!("1 1 2\n0 0 1 2\n{camera}{point}"),
            "f.txt:3: observation 2 of 2: expected `camera point x y`, found 1 field (are there fewer observation lines",
        ),
        (
            format!("1 1 1\n0 0 1 2\n0 0 3 4\n{camera}{point}"),
            "f.txt:3: expected camera parameters, found an observation line",
        ),
        (
            "1 1 5\n0 0 1 2\n".to_string(),
            "f.txt:2: the file ends after 1 of 5 observations",
        ),
    ];
    for (text, expected) in cases {
        let message = read(&text);
        assert!(
            message.contains(expected),
            "{message:?} should contain {expected:?}"
        );
    }
    let missing = BalProblem::read(Path::new("/nonexistent/problem.txt")).unwrap_err();
    assert!(
        missing
            .to_string()
            .starts_with("/nonexistent/problem.txt: cannot open")
    );
}

#[test]
fn points_behind_cameras_at_the_start_are_solved_and_counted() {
    // The published files' quirks: points at infinity triangulated behind their cameras, far
    // points, two-view points, weakly seen cameras, coordinates in the thousands.
    let noise = 0.5;
    let (truth, start) = BalProblem::synthetic(16, 1600, 4, noise, 21);
    let quirks = Quirks::published(1600);
    let (truth, start) = BalProblem::with_quirks(&truth, &start, &quirks, noise, 21);
    let behind = start.behind_cameras();
    assert!(behind.count >= quirks.behind * 2, "{} behind", behind.count);
    assert!(behind.worst.iter().all(|w| w.depth > 0.0));
    assert!(behind.worst.windows(2).all(|w| w[0].depth >= w[1].depth));
    assert!(truth.behind_cameras().count == 0, "the truth is in front");
    assert!(start.points.iter().flatten().any(|v| v.abs() > 1000.0));
    // The flipped points run off along their rays towards infinity behind the cameras, where
    // the parallax vanishes: the cost creeps down by 1e-6 per iteration and more, so the
    // solve stops on Ceres' function tolerance, as `nlls fit bal` does.
    for kind in [LinearSolver::SparseSchur, LinearSolver::DenseSchur] {
        let mut bal = start.clone();
        let options = Options {
            linear_solver: kind,
            function_tolerance: 1e-6,
            ..Options::default()
        };
        let fit = bal
            .bundle_adjust(
                &LevenbergMarquardt::new(options),
                &BundleSettings::default(),
            )
            .unwrap();
        assert!(
            fit.solution.report.is_usable(),
            "{kind:?}: {}",
            fit.solution.report.termination
        );
        assert_eq!(fit.behind_at_start, behind);
        assert_eq!(fit.behind_at_solution, bal.behind_cameras());
        // The flipped points at infinity stay on the wrong side (the projection cannot tell),
        // explaining their pixels to within the parallax; the rest is at the least-squares
        // minimum, below the truth's cost.
        assert!(fit.behind_at_solution.count > 0);
        assert!(
            fit.warnings
                .iter()
                .any(|w| w.contains("behind the camera at the solution"))
        );
        assert!(fit.final_cost < truth.cost().unwrap(), "{kind:?}");
        assert_at_the_minimum(&bal, fit.final_cost, noise);
    }
}

#[test]
fn a_point_on_the_camera_plane_is_refused_naming_it_and_one_behind_is_not() {
    let (_, mut bal) = BalProblem::synthetic(4, 30, 3, 0.5, 8);
    let o = bal.observations[5];
    // A camera without rotation: P = X + t, so P_z = 0 exactly when X_z = −t_z.
    bal.cameras[o.camera][..3].copy_from_slice(&[0.0; 3]);
    let t = bal.cameras[o.camera];
    let mut on_plane = bal.clone();
    on_plane.points[o.point] = [1.0 - t[3], 2.0 - t[4], -t[5]];
    let err = on_plane
        .bundle_adjust(&solver(LinearSolver::Auto, 1), &BundleSettings::default())
        .unwrap_err();
    let FitError::Data(e) = err else {
        panic!("expected a data error, got {err:?}")
    };
    assert!(
        e.message.contains(&format!(
            "observation 5 (camera {}, point {})",
            o.camera, o.point
        )),
        "{}",
        e.message
    );
    assert!(e.message.contains("P_z = 0"), "{}", e.message);
    // Just behind the camera is evaluated, as Ceres evaluates it: P_z = 1e-3 > 0.
    let mut behind = bal.clone();
    behind.points[o.point] = [1.0 - t[3], 2.0 - t[4], 1e-3 - t[5]];
    assert!(behind.cost().unwrap().is_finite());
    assert_eq!(behind.behind_cameras().count, 1);
    assert_eq!(behind.behind_cameras().worst[0].observation, 5);
    assert!(
        BalProblem::try_new(
            bal.cameras.clone(),
            bal.points.clone(),
            vec![BalObservation {
                camera: 99,
                point: 0,
                xy: [0.0, 0.0],
            }]
        )
        .is_err()
    );
}

#[test]
fn a_robust_loss_keeps_gross_outliers_from_moving_the_points() {
    let (truth, start) = BalProblem::synthetic(10, 300, 5, 0.5, 9);
    let mut dirty = start.clone();
    for (k, o) in dirty.observations.iter_mut().enumerate() {
        if k % 50 == 7 {
            o.xy[0] += 40.0;
            o.xy[1] -= 30.0;
        }
    }
    // The gauge is free: compare shapes through the distances between points.
    let spread = |bal: &BalProblem| {
        let d = |a: &[f64; 3], b: &[f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        let n = bal.points.len();
        let errors: Vec<f64> = (0..n - 1)
            .map(|j| {
                d(&bal.points[j], &bal.points[j + 1]) / d(&truth.points[j], &truth.points[j + 1])
            })
            .collect();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errors.len() as f64).sqrt()
    };
    let mut plain = dirty.clone();
    plain
        .bundle_adjust(&solver(LinearSolver::Auto, 1), &BundleSettings::default())
        .unwrap();
    let mut robust = dirty.clone();
    let fit = robust
        .bundle_adjust(
            &solver(LinearSolver::Auto, 1),
            &BundleSettings {
                loss: Loss::Huber(1.0),
                ..BundleSettings::default()
            },
        )
        .unwrap();
    assert_eq!(fit.solution.report.loss, Loss::Huber(1.0));
    let mut clean = start.clone();
    clean
        .bundle_adjust(&solver(LinearSolver::Auto, 1), &BundleSettings::default())
        .unwrap();
    let (p, r, c) = (spread(&plain), spread(&robust), spread(&clean));
    assert!(r < 0.5 * p, "robust {r} vs plain {p}");
    assert!(r < 2.0 * c, "robust {r} vs clean {c}");
}

/// A file from the shared generator (`shared/bench/make_bal.py`), when it and Python are
/// here: the minimum is below the cost at the truth the generator reports.
#[test]
fn a_generated_bal_file_reaches_below_the_truth() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/bench/make_bal.py");
    if !script.exists() {
        eprintln!("skipped: {} is absent", script.display());
        return;
    }
    let dir = std::env::temp_dir().join(format!("nlls-bal-test-{}", std::process::id()));
    let made = std::process::Command::new("python3")
        .arg(&script)
        .args(["--cameras", "12", "--points", "800", "--seed", "2", "--out"])
        .arg(&dir)
        .output();
    match made {
        Ok(out) if out.status.success() => {}
        other => {
            eprintln!("skipped: python3 make_bal.py did not run ({other:?})");
            return;
        }
    }
    let stem = dir.join("bal_c12_p800_s2");
    let meta = std::fs::read_to_string(stem.with_extension("json")).unwrap();
    // A top-level number of the generator's JSON (`"key": value`).
    let number = |key: &str| -> f64 {
        let at = meta.find(&format!("\"{key}\":")).unwrap() + key.len() + 3;
        let rest = meta[at..].trim_start();
        let end = rest.find([',', '\n', '}']).unwrap();
        rest[..end].trim().parse().unwrap()
    };
    let mut bal = BalProblem::read(&stem.with_extension("txt")).unwrap();
    let start_cost = bal.cost().unwrap();
    assert!((start_cost / number("cost_at_start") - 1.0).abs() < 1e-6);
    let fit = bal
        .bundle_adjust(&solver(LinearSolver::Auto, 1), &BundleSettings::default())
        .unwrap();
    let truth_cost = number("cost_at_truth");
    assert!(fit.solution.report.is_usable());
    assert!(
        fit.final_cost < truth_cost,
        "{} vs {truth_cost}",
        fit.final_cost
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The cost is unchanged by a similarity of the world (7 directions): Gauss-Newton's normal
/// equations are singular and it says so; Levenberg-Marquardt converges; the covariance of a
/// gauge-free problem is refused, and with the gauge fixed (two cameras held) it is given.
#[test]
fn the_gauge_freedom_is_named_not_solved_through() {
    let (_, start) = BalProblem::synthetic(6, 80, 4, 0.5, 12);
    let mut gn = start.clone();
    let fit = gn
        .bundle_adjust(
            &nlls::GaussNewton::new(Options::default()),
            &BundleSettings::default(),
        )
        .unwrap();
    assert_eq!(
        fit.solution.report.termination,
        nlls::Termination::RankDeficient
    );
    assert!(
        fit.warnings
            .iter()
            .any(|w| w.contains("similarity of the world"))
    );
    let mut lm = start.clone();
    let fit = lm
        .bundle_adjust(&solver(LinearSolver::Auto, 1), &BundleSettings::default())
        .unwrap();
    assert!(fit.solution.report.is_usable());
    let mut blocks = lm.block_problem(&BundleSettings::default()).unwrap();
    let point = blocks.points[3];
    let err = blocks.problem.covariance(&[point]).unwrap_err();
    assert!(err.to_string().contains("singular"), "{err}");
    blocks.problem.set_constant(blocks.cameras[0]).unwrap();
    blocks.problem.set_constant(blocks.cameras[3]).unwrap();
    let cov = blocks.problem.covariance(&[point]).unwrap();
    let se = cov.std_errors(point).unwrap();
    // Half a pixel at a few hundred pixels of focal length, ~10 units away: millimetres to
    // centimetres, finite and positive.
    assert!(
        se.iter().all(|s| s.is_finite() && *s > 0.0 && *s < 1.0),
        "{se:?}"
    );
}

/// Enough cameras for the Schur complement's S blocks to split over two threads, enough
/// observations for the passes: the same bits on one and on two threads.
#[test]
fn two_threads_give_the_same_bits() {
    let (_, start) = BalProblem::synthetic(120, 3000, 5, 0.5, 13);
    let run = |threads| {
        let mut bal = start.clone();
        let fit = bal
            .bundle_adjust(
                &solver(LinearSolver::SparseSchur, threads),
                &BundleSettings::default(),
            )
            .unwrap();
        (fit.solution.report.final_cost, bal)
    };
    let ((c1, b1), (c2, b2)) = (run(1), run(2));
    assert_eq!(c1.to_bits(), c2.to_bits());
    assert_eq!(b1, b2);
}

#[test]
fn iterative_schur_reaches_the_sparse_schur_minimum_and_auto_takes_it_for_dense_camera_graphs() {
    let (_, start) = BalProblem::synthetic(20, 2000, 6, 0.5, 12);
    let solve = |kind| usable_fit(&start, kind);
    let (direct, iterative) = (
        solve(LinearSolver::SparseSchur),
        solve(LinearSolver::IterativeSchur),
    );
    let gap = (iterative.final_cost / direct.final_cost - 1.0).abs();
    assert!(gap <= 1e-8, "relative cost gap {gap:e}");
    let report = &iterative.solution.report;
    assert_eq!(report.linear_solver, "iterative-schur");
    assert!(report.linear_iterations() >= report.num_iterations());
    assert!(report.iterations.iter().all(|r| r.linear_iterations <= 500));
    assert_eq!(direct.solution.report.linear_iterations(), 0);
    // The ring's reduced system is sparse: Auto factors it.
    assert_eq!(
        solve(LinearSolver::Auto).solution.report.linear_solver,
        "dense-schur"
    );
}

#[test]
fn a_dense_camera_graph_is_solved_by_conjugate_gradients_to_the_direct_minimum() {
    // 120 cameras round a plaza, every pair sharing points: the reduced system (1 080
    // unknowns) is dense, and Auto solves it iteratively. Also with strong distortion and
    // short tracks (worse conditioning): the inner iterations stay bounded, the minimum is
    // the one the factorization reaches.
    for (track, distortion, seed) in [(10..=30, 0.05, 1), (3..=6, 0.3, 2)] {
        let (truth, start) = BalProblem::synthetic_plaza(120, 1500, track, 0.5, distortion, seed);
        assert_eq!(truth.behind_cameras().count, 0);
        let solve = |kind| usable_fit(&start, kind);
        let (auto, direct) = (solve(LinearSolver::Auto), solve(LinearSolver::SparseSchur));
        let report = &auto.solution.report;
        assert_eq!(report.linear_solver, "iterative-schur", "seed {seed}");
        let per_step = report.linear_iterations() as f64 / report.num_iterations() as f64;
        assert!(
            per_step < 100.0,
            "seed {seed}: {per_step} inner iterations per step"
        );
        let gap = (auto.final_cost / direct.final_cost - 1.0).abs();
        assert!(gap <= 1e-8, "seed {seed}: relative cost gap {gap:e}");
        assert!(auto.final_cost < truth.cost().unwrap());
        eprintln!(
            "seed {seed}: {} steps, {per_step:.1} inner iterations per step",
            report.num_iterations()
        );
    }
}
