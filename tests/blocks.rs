//! The parameter-block core: truth recovered on a multi-view model by every linear solver,
//! the sparse, Schur and dense paths giving the same iterates, the Schur step equal to the
//! sparse Cholesky step on random structures, dual-number Jacobians against central
//! differences on every kind of block, threads giving the same bits, bounds, constant blocks,
//! weights, covariance of chosen blocks, and typed errors for bad input.

use nlls::problems::geometry::{Se3, params_to_pose, pose_to_params};
use nlls::problems::pinhole::{Reprojection, Views, pose_error};
use nlls::{
    AutoDiff, BlockProblem, BuildError, Control, Error, Euclidean, EvalError, GaussNewton,
    LevenbergMarquardt, LinearSolver, Loss, Numeric, Options, Residual, Scalar, Solver,
    Termination, Weight,
};
use proptest::prelude::*;

const SOLVERS: [LinearSolver; 5] = [
    LinearSolver::DenseQr,
    LinearSolver::DenseNormalCholesky,
    LinearSolver::SparseNormalCholesky,
    LinearSolver::DenseSchur,
    LinearSolver::SparseSchur,
];

fn with(solver: LinearSolver) -> Options {
    Options {
        linear_solver: solver,
        ..Options::default()
    }
}

/// Every iterate of a solve.
fn iterates(problem: &mut BlockProblem, options: Options) -> (Vec<Vec<f64>>, nlls::Solution) {
    let mut xs = Vec::new();
    let mut record = |_: &nlls::solvers::IterationRecord, x: &[f64]| {
        xs.push(x.to_vec());
        Control::Continue
    };
    let s = LevenbergMarquardt::new(options)
        .solve_blocks_with_observer(problem, &mut record)
        .unwrap();
    (xs, s)
}

fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let n: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    d / n.max(1e-300)
}

#[test]
fn multi_view_truth_is_recovered_by_every_linear_solver() {
    let views = Views::synthetic(12, 100, 0.2, 7);
    let start = views.perturbed_start(8);
    let (mut answers, mut gn_answers) = (Vec::new(), Vec::new());
    for solver in SOLVERS.into_iter().chain([LinearSolver::Auto]) {
        let (mut problem, k, poses) = views.block_problem(&start, true).unwrap();
        let s = LevenbergMarquardt::new(with(solver))
            .solve_blocks(&mut problem)
            .unwrap();
        assert!(s.report.is_usable(), "{solver:?}: {}", s.report);
        if solver == LinearSolver::Auto {
            // 64 unknowns eliminated (the view poses), 4 left: a dense Schur complement.
            assert_eq!(s.report.linear_solver, "dense-schur");
        } else {
            assert_eq!(s.report.linear_solver, solver.name());
        }
        let est = problem.values(k).unwrap().to_vec();
        let mut chosen = vec![k];
        chosen.extend(&poses);
        let cov = problem.covariance(&chosen).unwrap();
        let se = cov.std_errors(k).unwrap();
        for i in 0..4 {
            let z = (est[i] - views.intrinsics[i]) / se[i];
            assert!(
                z.abs() < 5.0,
                "{solver:?} intrinsic {i}: {} vs {} (σ {})",
                est[i],
                views.intrinsics[i],
                se[i]
            );
        }
        for (p, truth) in poses.iter().zip(&views.poses) {
            let (rot, trans) = pose_error(&params_to_pose(problem.values(*p).unwrap()), truth);
            let se = cov.std_errors(*p).unwrap();
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(
                rot < 5.0 * norm(&se[3..]) && trans < 5.0 * norm(&se[..3]),
                "{solver:?}: pose off by {rot} rad, {trans} m; σ {se:?}"
            );
        }
        answers.push(s.params);
        // Gauss-Newton reaches the same minimum: no linear solver takes this well-posed
        // system for a singular one.
        let (mut problem, _, _) = views.block_problem(&start, true).unwrap();
        let gn = GaussNewton::new(with(solver))
            .solve_blocks(&mut problem)
            .unwrap();
        assert!(gn.report.is_usable(), "{solver:?} GN: {}", gn.report);
        gn_answers.push(gn.params);
    }
    for a in &answers[1..] {
        assert!(relative_gap(a, &answers[0]) < 1e-9);
    }
    // Gauss-Newton stops at its own tolerances, a few parts in 10⁹ away.
    for a in &gn_answers {
        assert!(relative_gap(a, &answers[0]) < 1e-7);
    }
}

#[test]
fn sparse_schur_and_dense_paths_take_the_same_iterates() {
    let views = Views::synthetic(6, 20, 0.5, 3);
    let start = views.perturbed_start(4);
    let runs: Vec<Vec<Vec<f64>>> = SOLVERS
        .iter()
        .map(|&solver| {
            let (mut problem, _, _) = views.block_problem(&start, false).unwrap();
            iterates(&mut problem, with(solver)).0
        })
        .collect();
    assert!(runs[0].len() >= 3, "the test needs several iterations");
    for (run, solver) in runs.iter().zip(SOLVERS).skip(1) {
        assert_eq!(run.len(), runs[0].len(), "{solver:?}");
        for (a, b) in run.iter().zip(&runs[0]) {
            let gap = relative_gap(a, b);
            assert!(gap < 1e-10, "{solver:?}: iterates differ by {gap:e}");
        }
    }
}

#[test]
fn analytic_autodiff_and_numeric_jacobians_agree_per_block() {
    let views = Views::synthetic(3, 10, 0.2, 11);
    let start = views.perturbed_start(12);
    let (analytic, k, poses) = views.block_problem(&start, true).unwrap();
    let (dual, _, _) = views.block_problem(&start, false).unwrap();
    let mut numeric = BlockProblem::new();
    let kn = numeric
        .add_parameter_block(analytic.values(k).unwrap(), Euclidean::new(4))
        .unwrap();
    let pn: Vec<_> = poses
        .iter()
        .map(|p| {
            numeric
                .add_parameter_block(analytic.values(*p).unwrap(), Se3::default())
                .unwrap()
        })
        .collect();
    for o in &views.observations {
        numeric
            .add_residual_block(
                Numeric::<_, 2>::new(Reprojection {
                    t_p: o.t_p,
                    uv: o.uv,
                }),
                &[kn, pn[o.view]],
            )
            .unwrap();
    }
    for i in 0..views.observations.len() {
        let id = |p: &BlockProblem| p.residual_block(i).unwrap();
        let (ra, ja) = analytic.linearize_residual_block(id(&analytic)).unwrap();
        let (rd, jd) = dual.linearize_residual_block(id(&dual)).unwrap();
        let (rn, jn) = numeric.linearize_residual_block(id(&numeric)).unwrap();
        assert_eq!(ra, rd);
        assert_eq!(ra, rn);
        for c in 0..20 {
            assert!(
                (ja[c] - jd[c]).abs() <= 1e-9 * (1.0 + jd[c].abs()),
                "block {i} entry {c}: {} vs {}",
                ja[c],
                jd[c]
            );
            assert!(
                (jn[c] - jd[c]).abs() <= 1e-5 * (1.0 + jd[c].abs()),
                "block {i} entry {c}: {} vs {}",
                jn[c],
                jd[c]
            );
        }
    }
}

/// r_k = Σ_i sin(w_ki · x_i) over every ambient value of every parameter block.
struct Waves {
    w: Vec<f64>,
}

impl Residual for Waves {
    fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let x: Vec<D> = p.iter().flat_map(|s| s.iter().copied()).collect();
        for (k, out) in r.iter_mut().enumerate() {
            *out = D::from(0.0);
            for (i, xi) in x.iter().enumerate() {
                *out += (*xi * self.w[k * x.len() + i]).sin();
            }
        }
        Ok(())
    }
}

#[test]
fn dual_number_seeds_are_right_for_every_block_kind_position_and_width() {
    // Plain and manifold blocks alternating, so each kind starts at a nonzero column; 65
    // ambient values, more than AutoDiff keeps on the stack; 35 tangent columns.
    let mut rng = nlls::problems::synth::Rng::new(5);
    let mut dual = BlockProblem::new();
    let mut numeric = BlockProblem::new();
    let mut blocks = (Vec::new(), Vec::new());
    for plain in [2usize, 0, 3, 0, 0, 0, 0] {
        let values = if plain > 0 {
            (0..plain).map(|_| rng.uniform(-1.0, 1.0)).collect()
        } else {
            pose_to_params(&rng.pose()).to_vec()
        };
        let add = |p: &mut BlockProblem| {
            if plain > 0 {
                p.add_parameter_block(&values, Euclidean::new(plain))
            } else {
                p.add_parameter_block(&values, Se3::default())
            }
            .unwrap()
        };
        blocks.0.push(add(&mut dual));
        blocks.1.push(add(&mut numeric));
    }
    let ambient = 2 + 3 + 5 * 12;
    let w: Vec<f64> = (0..3 * ambient).map(|_| rng.uniform(-2.0, 2.0)).collect();
    dual.add_residual_block(AutoDiff::<_, 3, 35>::new(Waves { w: w.clone() }), &blocks.0)
        .unwrap();
    numeric
        .add_residual_block(Numeric::<_, 3>::new(Waves { w }), &blocks.1)
        .unwrap();
    let (rd, jd) = dual
        .linearize_residual_block(dual.residual_block(0).unwrap())
        .unwrap();
    let (rn, jn) = numeric
        .linearize_residual_block(numeric.residual_block(0).unwrap())
        .unwrap();
    assert_eq!(rd, rn);
    assert_eq!(jd.len(), 3 * 35);
    let scale = jd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (c, (d, n)) in jd.iter().zip(&jn).enumerate() {
        assert!((d - n).abs() <= 1e-6 * scale, "entry {c}: {d} vs {n}");
    }
}

/// r = A_e x_e + A_f x_f + 0.1 sin(x_e0) − b over one eliminated and up to two other blocks.
struct RandomLinear {
    a: Vec<f64>,
    b: Vec<f64>,
}

impl Residual for RandomLinear {
    fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let x: Vec<D> = p.iter().flat_map(|s| s.iter().copied()).collect();
        for (k, out) in r.iter_mut().enumerate() {
            let mut v = D::from(-self.b[k]) + x[0].sin() * 0.1;
            for (c, xc) in x.iter().enumerate() {
                v += *xc * self.a[k * x.len() + c];
            }
            *out = v;
        }
        Ok(())
    }
}

/// A random block structure: `f` shared blocks, `e` blocks each seen by a few residuals.
fn random_problem(
    f_sizes: &[usize],
    e_sizes: &[usize],
    links: &[(usize, usize, usize)],
    seed: u64,
) -> BlockProblem {
    let mut rng = nlls::problems::synth::Rng::new(seed);
    let mut problem = BlockProblem::new();
    let fs: Vec<_> = f_sizes
        .iter()
        .map(|&t| {
            problem
                .add_parameter_block(&vec![0.1; t], Euclidean::new(t))
                .unwrap()
        })
        .collect();
    let es: Vec<_> = e_sizes
        .iter()
        .map(|&t| {
            problem
                .add_parameter_block(&vec![-0.2; t], Euclidean::new(t))
                .unwrap()
        })
        .collect();
    let mut add = |e: usize, f1: Option<usize>, f2: Option<usize>| {
        let mut blocks = vec![es[e]];
        blocks.extend(f1.map(|f| fs[f]));
        blocks.extend(f2.filter(|&f| Some(f) != f1).map(|f| fs[f]));
        let n: usize = blocks
            .iter()
            .map(|b| problem.tangent_size(*b).unwrap())
            .sum();
        let a = (0..3 * n).map(|_| rng.gauss()).collect();
        let b = (0..3).map(|_| rng.gauss()).collect();
        macro_rules! add_n {
            ($($n:literal)+) => {
                match n {
                    $($n => problem.add_residual_block(AutoDiff::<_, 3, $n>::new(RandomLinear { a, b }), &blocks).unwrap(),)+
                    _ => unreachable!(),
                }
            };
        }
        add_n!(1 2 3 4 5 6 7 8 9 10 11);
    };
    for e in 0..e_sizes.len() {
        // Every eliminated block is seen twice, so that its normal block is well posed.
        add(e, None, None);
        add(e, Some(e % f_sizes.len()), None);
    }
    // And every shared block once more, so that there are never fewer residuals (3 a block)
    // than unknowns (at most 3 a block).
    for f in 0..f_sizes.len() {
        add(f % e_sizes.len(), Some(f), None);
    }
    for &(e, f1, f2) in links {
        add(
            e % e_sizes.len(),
            Some(f1 % f_sizes.len()),
            Some(f2 % f_sizes.len()),
        );
    }
    problem
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// The damped step through the Schur complement, dense or sparse, equals the sparse and
    /// dense Cholesky steps of the whole system.
    #[test]
    fn schur_step_equals_the_sparse_cholesky_step(
        f_sizes in prop::collection::vec(1usize..4, 1..4),
        e_sizes in prop::collection::vec(1usize..4, 2..8),
        links in prop::collection::vec((0usize..8, 0usize..4, 0usize..4), 0..10),
        seed in 0u64..1000,
    ) {
        let mut first = Vec::new();
        for solver in [LinearSolver::SparseNormalCholesky, LinearSolver::DenseSchur, LinearSolver::SparseSchur, LinearSolver::DenseNormalCholesky] {
            let mut problem = random_problem(&f_sizes, &e_sizes, &links, seed);
            let e: Vec<_> = (f_sizes.len()..f_sizes.len() + e_sizes.len()).map(|i| problem.parameter_block(i).unwrap()).collect();
            problem.set_elimination_group(Some(&e)).unwrap();
            let options = Options { max_iterations: 1, ..with(solver) };
            let (xs, _) = iterates(&mut problem, options);
            if first.is_empty() {
                first = xs;
            } else {
                prop_assert_eq!(xs.len(), first.len());
                for (a, b) in xs.iter().zip(&first) {
                    prop_assert!(relative_gap(a, b) < 1e-10, "{:?}: {:e}", solver, relative_gap(a, b));
                }
            }
        }
    }
}

#[test]
fn the_result_has_the_same_bits_on_one_and_two_threads() {
    // 5000 residual blocks: enough for the passes to split over two threads.
    let views = Views::synthetic(100, 50, 0.3, 21);
    let start = views.perturbed_start(22);
    for solver in [
        LinearSolver::SparseNormalCholesky,
        LinearSolver::DenseSchur,
        LinearSolver::SparseSchur,
    ] {
        let solve = |threads| {
            let (mut problem, _, _) = views.block_problem(&start, false).unwrap();
            let options = Options {
                threads,
                max_iterations: 5,
                ..with(solver)
            };
            LevenbergMarquardt::new(options)
                .solve_blocks(&mut problem)
                .unwrap()
        };
        let (one, two) = (solve(1), solve(2));
        assert_eq!(
            one.report.final_cost.to_bits(),
            two.report.final_cost.to_bits(),
            "{solver:?}"
        );
        assert!(
            one.params
                .iter()
                .zip(&two.params)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{solver:?}"
        );
        assert_eq!(one.report.iterations.len(), two.report.iterations.len());
    }
}

/// y = a · exp(b t) with (a, b) one block.
struct Decay {
    t: f64,
    y: f64,
}

impl Residual for Decay {
    fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        r[0] = p[0][0] * (p[0][1] * self.t).exp() - self.y;
        Ok(())
    }
}

fn decay(a: f64, b: f64, start: [f64; 2]) -> (BlockProblem, nlls::ParameterBlockId) {
    let mut problem = BlockProblem::new();
    let p = problem
        .add_parameter_block(&start, Euclidean::new(2))
        .unwrap();
    for i in 0..30 {
        let t = i as f64 * 0.1;
        problem
            .add_residual_block(
                AutoDiff::<_, 1, 2>::new(Decay {
                    t,
                    y: a * (b * t).exp(),
                }),
                &[p],
            )
            .unwrap();
    }
    (problem, p)
}

#[test]
fn bounds_keep_every_step_inside_and_the_solution_on_the_bound() {
    for solver in [LinearSolver::DenseQr, LinearSolver::SparseNormalCholesky] {
        let (mut problem, p) = decay(3.0, -1.0, [1.0, -0.5]);
        problem.set_bounds(p, 0, 0.5, 2.0).unwrap();
        let mut inside = true;
        let mut check = |_: &nlls::solvers::IterationRecord, x: &[f64]| {
            inside &= (0.5..=2.0).contains(&x[0]);
            Control::Continue
        };
        let s = LevenbergMarquardt::new(with(solver))
            .solve_blocks_with_observer(&mut problem, &mut check)
            .unwrap();
        assert!(inside, "{solver:?}: an iterate left the bounds");
        let v = problem.values(p).unwrap();
        assert_eq!(v[0], 2.0, "{solver:?}: {}", s.report);
        // Given a = 2, the best b fits 2 e^{bt} to 3 e^{−t}: less negative than −1.
        assert!(v[1] > -1.0 && v[1] < -0.5, "{solver:?}: b = {}", v[1]);
    }
}

#[test]
fn a_constant_block_keeps_its_bits_and_is_released_again() {
    let views = Views::synthetic(4, 100, 0.2, 5);
    let start = views.perturbed_start(6);
    let (mut problem, k, _) = views.block_problem(&start, false).unwrap();
    problem.set_constant(k).unwrap();
    let before = problem.values(k).unwrap().to_vec();
    let s = LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    assert_eq!(s.report.num_parameters, 24);
    assert_eq!(problem.values(k).unwrap(), &before[..]);
    let held = s.report.final_cost;
    problem.set_variable(k).unwrap();
    let s = LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    assert_eq!(s.report.num_parameters, 28);
    assert!(s.report.final_cost < held);
    let se = problem.covariance(&[k]).unwrap().std_errors(k).unwrap();
    let v = problem.values(k).unwrap();
    for i in 0..4 {
        assert!(
            ((v[i] - views.intrinsics[i]) / se[i]).abs() < 4.0,
            "intrinsic {i}: {} ± {}",
            v[i],
            se[i]
        );
    }
}

/// A 6-D prior on a pose, r = y ⊟ y₀ (`Manifold::minus`, generic in y): a second block size
/// beside the 2-D reprojections.
struct PosePrior {
    prior: [f64; 12],
}

impl Residual for PosePrior {
    fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        use nlls::Manifold;
        Se3::default().minus(p[0], &self.prior, r);
        Ok(())
    }
}

#[test]
fn weighted_pose_priors_mix_with_reprojections() {
    let views = Views::synthetic(5, 20, 0.2, 31);
    let start = views.perturbed_start(32);
    let (mut problem, _, poses) = views.block_problem(&start, false).unwrap();
    // A tight prior (1 µm, 1 µrad) on view 0 at a pose 5 mm off the truth: the solution sits
    // at the prior, not at the pixels.
    let mut target = views.poses[0];
    target.translation.vector.x += 0.005;
    let prior = pose_to_params(&target);
    let id = problem
        .add_residual_block(AutoDiff::<_, 6, 6>::new(PosePrior { prior }), &[poses[0]])
        .unwrap();
    let w: Vec<f64> = (0..36)
        .map(|i| if i % 7 == 0 { 1e6 } else { 0.0 })
        .collect();
    problem.set_weight(id, Weight::SqrtInformation(w)).unwrap();
    LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    let got = params_to_pose(problem.values(poses[0]).unwrap());
    let (rot, trans) = pose_error(&got, &target);
    assert!(
        trans < 1e-5 && rot < 1e-5,
        "{trans} m, {rot} rad from the prior"
    );
    // σ weights scale the cost by 1/σ².
    let (mut a, _) = decay(2.0, -0.3, [1.0, 0.0]);
    let (mut b, _) = decay(2.0, -0.3, [1.0, 0.0]);
    for i in 0..b.num_residual_blocks() {
        b.set_weight(b.residual_block(i).unwrap(), Weight::Sigma(0.5))
            .unwrap();
    }
    let o = Options {
        max_iterations: 0,
        ..Options::default()
    };
    let ca = LevenbergMarquardt::new(o.clone())
        .solve_blocks(&mut a)
        .unwrap()
        .report
        .initial_cost;
    let cb = LevenbergMarquardt::new(o)
        .solve_blocks(&mut b)
        .unwrap()
        .report
        .initial_cost;
    assert!((cb / ca - 4.0).abs() < 1e-12);
}

#[test]
fn the_covariance_of_chosen_blocks_is_the_dense_covariance_restricted() {
    let views = Views::synthetic(5, 20, 0.3, 41);
    let start = views.perturbed_start(42);
    let (mut problem, k, poses) = views.block_problem(&start, true).unwrap();
    let s = LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    let dense = s
        .covariance
        .as_ref()
        .expect("34 unknowns: the dense analysis runs");
    let cov = problem.covariance(&[poses[2], k]).unwrap();
    // k is tangent 0..4, poses[0] 4..10, poses[1] 10..16, poses[2] 16..22.
    let index: Vec<usize> = (16..22).chain(0..4).collect();
    for (a, &i) in index.iter().enumerate() {
        for (b, &j) in index.iter().enumerate() {
            let (x, y) = (cov.get(a, b), dense.get(i, j));
            assert!(
                (x - y).abs() <= 1e-7 * (dense.get(i, i) * dense.get(j, j)).sqrt(),
                "({i},{j}): {x} vs {y}"
            );
        }
    }
    assert_eq!(cov.std_errors(k).unwrap().len(), 4);
    assert_eq!(cov.between(k, poses[2]).unwrap().len(), 24);
}

#[test]
fn the_covariance_outside_the_elimination_group_is_kept_from_the_solve_and_exact() {
    // The intrinsics' covariance after a Schur solve comes from the reduced system of the
    // solve's last linearization; it must equal the dense covariance restricted, as must the
    // one from a Schur model made afresh and the full path (a pose among the chosen blocks).
    let views = Views::synthetic(5, 20, 0.3, 41);
    let start = views.perturbed_start(42);
    let (mut reference, _, _) = views.block_problem(&start, true).unwrap();
    let dense = LevenbergMarquardt::default()
        .solve_blocks(&mut reference)
        .unwrap()
        .covariance
        .expect("34 unknowns: the dense analysis runs");
    let (mut problem, k, poses) = views.block_problem(&start, true).unwrap();
    problem.set_elimination_group(Some(&poses)).unwrap();
    problem.set_dense_analysis(false);
    let s = LevenbergMarquardt::new(with(LinearSolver::DenseSchur))
        .solve_blocks(&mut problem)
        .unwrap();
    assert!(s.covariance.is_none());
    let kept = problem.covariance(&[k]).unwrap();
    // The eliminated blocks' covariance and their cross terms are kept as well: poses[2],
    // k and poses[0] against the dense covariance (k is tangent 0..4, pose i 4 + 6i..).
    let mixed = problem.covariance(&[poses[2], k, poses[0]]).unwrap();
    let index: Vec<usize> = (16..22).chain(0..4).chain(4..10).collect();
    for (a, &i) in index.iter().enumerate() {
        for (b, &j) in index.iter().enumerate() {
            let (x, y) = (mixed.get(a, b), dense.get(i, j));
            assert!(
                (x - y).abs() <= 1e-7 * (dense.get(i, i) * dense.get(j, j)).sqrt(),
                "mixed ({i},{j}): {x} vs {y}"
            );
        }
    }
    let values = problem.values(k).unwrap().to_vec();
    // Setting the same values drops what the solve kept: the Schur model is made again.
    problem.set_values(k, &values).unwrap();
    let fresh = problem.covariance(&[k]).unwrap();
    let full = problem.covariance(&[k, poses[0]]).unwrap();
    for (name, c) in [("kept", &kept), ("fresh", &fresh), ("full", &full)] {
        for a in 0..4 {
            for b in 0..4 {
                let (x, y) = (c.get(a, b), dense.get(a, b));
                assert!(
                    (x - y).abs() <= 1e-7 * (dense.get(a, a) * dense.get(b, b)).sqrt(),
                    "{name} ({a},{b}): {x} vs {y}"
                );
            }
        }
        assert_eq!(c.dof, kept.dof);
    }
    // Moved values: the covariance is evaluated where the values now are, not kept.
    let moved: Vec<f64> = values.iter().map(|v| v * 1.05).collect();
    problem.set_values(k, &moved).unwrap();
    let there = problem.covariance(&[k]).unwrap();
    assert!((there.sigma2 / kept.sigma2 - 1.0).abs() > 1e-3);
}

#[test]
fn robust_losses_per_block_resist_gross_outliers() {
    let mut views = Views::synthetic(8, 40, 0.2, 51);
    // Every 25th pixel 40 px off.
    for o in views.observations.iter_mut().step_by(25) {
        o.uv[0] += 40.0;
    }
    let start = views.perturbed_start(52);
    let (mut plain, k, _) = views.block_problem(&start, false).unwrap();
    LevenbergMarquardt::default()
        .solve_blocks(&mut plain)
        .unwrap();
    // The robust fit starts where the plain one ended, as in practice.
    let (mut robust, kr, _) = views.block_problem(&start, false).unwrap();
    for i in 0..plain.num_parameter_blocks() {
        let (from, to) = (
            plain.parameter_block(i).unwrap(),
            robust.parameter_block(i).unwrap(),
        );
        robust.set_values(to, plain.values(from).unwrap()).unwrap();
    }
    for i in 0..robust.num_residual_blocks() {
        robust
            .set_loss(robust.residual_block(i).unwrap(), Loss::Cauchy(1.0))
            .unwrap();
    }
    LevenbergMarquardt::default()
        .solve_blocks(&mut robust)
        .unwrap();
    let err = |p: &BlockProblem, k| {
        let v = p.values(k).unwrap();
        (0..4)
            .map(|i| (v[i] - views.intrinsics[i]).abs())
            .fold(0.0, f64::max)
    };
    let se = robust.covariance(&[kr]).unwrap().std_errors(kr).unwrap();
    let v = robust.values(kr).unwrap();
    for i in 0..4 {
        let z = (v[i] - views.intrinsics[i]) / se[i];
        assert!(z.abs() < 4.0, "robust intrinsic {i} off by {z:.1} σ");
    }
    assert!(
        err(&plain, k) > 10.0 * err(&robust, kr),
        "plain {} robust {}",
        err(&plain, k),
        err(&robust, kr)
    );
}

#[test]
fn an_unused_block_is_damped_by_lm_refused_by_gn_and_named_in_the_covariance() {
    let (mut problem, _) = decay(2.0, -0.3, [1.0, 0.0]);
    let unused = problem
        .add_parameter_block(&[5.0], Euclidean::new(1))
        .unwrap();
    let lm = LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    assert!((problem.values(unused).unwrap()[0] - 5.0).abs() < 1e-9);
    let c = lm.conditioning.as_ref().unwrap();
    assert_eq!(c.rank, 2);
    assert!(
        c.null_directions[0][2].abs() > 0.99,
        "{:?}",
        c.null_directions
    );
    let (mut fresh, _) = decay(2.0, -0.3, [1.0, 0.0]);
    fresh
        .add_parameter_block(&[5.0], Euclidean::new(1))
        .unwrap();
    let gn = GaussNewton::default().solve_blocks(&mut fresh).unwrap();
    assert_eq!(gn.report.termination, Termination::RankDeficient);
    let e = problem.covariance(&[unused]).unwrap_err().to_string();
    assert!(e.contains("parameter block 1, coordinate 0"), "{e}");
}

#[test]
fn bad_input_is_refused_with_a_typed_error_where_it_is_made() {
    let mut problem = BlockProblem::new();
    let mut other = BlockProblem::new();
    let foreign = other
        .add_parameter_block(&[1.0], Euclidean::new(1))
        .unwrap();
    let a = problem
        .add_parameter_block(&[1.0, 2.0], Euclidean::new(2))
        .unwrap();
    let pose = problem
        .add_parameter_block(&pose_to_params(&Default::default()), Se3::default())
        .unwrap();
    let d = || AutoDiff::<_, 1, 2>::new(Decay { t: 0.0, y: 0.0 });
    assert!(matches!(
        problem.add_parameter_block(&[1.0], Euclidean::new(2)),
        Err(BuildError::WrongSize { .. })
    ));
    assert!(matches!(
        problem.add_parameter_block(&[f64::NAN], Euclidean::new(1)),
        Err(BuildError::NonFinite(_))
    ));
    assert!(matches!(
        problem.add_residual_block(d(), &[foreign]),
        Err(BuildError::UnknownParameterBlock(_))
    ));
    assert!(matches!(
        problem.add_residual_block(d(), &[a, a]),
        Err(BuildError::ParameterList(_))
    ));
    assert!(matches!(
        problem.add_residual_block(d(), &[]),
        Err(BuildError::ParameterList(_))
    ));
    assert!(matches!(
        problem.add_residual_block(d(), &[pose]),
        Err(BuildError::CostSize {
            expected: 2,
            found: 6
        })
    ));
    assert!(matches!(
        problem.set_bounds(pose, 0, 0.0, 1.0),
        Err(BuildError::BoundOnManifold(1))
    ));
    assert!(matches!(
        problem.set_bounds(a, 0, 1.5, 3.0),
        Err(BuildError::Bound { .. })
    ));
    assert!(matches!(
        problem.set_bounds(a, 5, 0.0, 3.0),
        Err(BuildError::Bound { .. })
    ));
    assert!(matches!(
        problem.set_bounds(a, 0, 2.0, 0.0),
        Err(BuildError::Bound { .. })
    ));
    let r = problem.add_residual_block(d(), &[a]).unwrap();
    assert!(matches!(
        problem.set_weight(r, Weight::Sigma(0.0)),
        Err(BuildError::Weight(_))
    ));
    assert!(matches!(
        problem.set_weight(r, Weight::SqrtInformation(vec![1.0; 4])),
        Err(BuildError::WrongSize { .. })
    ));
    assert!(matches!(
        problem.set_weight(r, Weight::SqrtInformation(vec![0.0])),
        Err(BuildError::Weight(_))
    ));
    assert!(matches!(
        problem.set_values(a, &[1.0]),
        Err(BuildError::WrongSize { .. })
    ));
    let b = problem
        .add_parameter_block(&[1.0, 2.0], Euclidean::new(2))
        .unwrap();
    problem
        .add_residual_block(AutoDiff::<_, 1, 4>::new(Sum), &[a, b])
        .unwrap();
    assert!(matches!(
        problem.set_elimination_group(Some(&[a, b])),
        Err(BuildError::NotIndependent(0, 2))
    ));
    // Solve-time refusals name their cause.
    let o = Options {
        linear_solver: LinearSolver::SparseSchur,
        ..Options::default()
    };
    assert!(matches!(
        LevenbergMarquardt::new(o).solve(
            &nlls::problems::pinhole::Views::synthetic(1, 4, 0.0, 1)
                .dense_problem(&Views::synthetic(1, 4, 0.0, 1).perturbed_start(1))
                .0,
            &[0.0; 16]
        ),
        Err(Error::NeedsBlockProblem("sparse-schur"))
    ));
    let mut empty = BlockProblem::new();
    let c = empty
        .add_parameter_block(&[1.0], Euclidean::new(1))
        .unwrap();
    empty.set_constant(c).unwrap();
    assert!(matches!(
        LevenbergMarquardt::default().solve_blocks(&mut empty),
        Err(Error::NoUnknowns)
    ));
}

/// r = Σ x over two blocks.
struct Sum;

impl Residual for Sum {
    fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        r[0] = p
            .iter()
            .flat_map(|s| s.iter().copied())
            .fold(D::from(0.0), |a, b| a + b);
        Ok(())
    }
}

#[test]
fn a_point_behind_the_camera_is_an_out_of_domain_error_naming_the_block() {
    let views = Views::synthetic(2, 10, 0.2, 61);
    let mut start = views.perturbed_start(62);
    // Put view 1 behind the camera.
    start.1[1].translation.vector.z = -0.5;
    let (mut problem, _, _) = views.block_problem(&start, false).unwrap();
    match LevenbergMarquardt::default().solve_blocks(&mut problem) {
        Err(Error::InitialEvaluation(EvalError::OutOfDomain { block, reason })) => {
            assert_eq!(block, 10, "the first residual block of view 1");
            assert!(reason.contains("behind the camera"));
        }
        other => panic!("{other:?}"),
    }
}

/// A residual written with nalgebra types: r = R(ω) p + t − q over an angle-axis block ω and
/// a translation block t.
struct RigidPoint {
    p: [f64; 3],
    q: [f64; 3],
    nalgebra_rotation: bool,
}

impl Residual for RigidPoint {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        use nalgebra::{Rotation3, Vector3};
        let w = Vector3::new(b[0][0], b[0][1], b[0][2]);
        let p = Vector3::new(D::from(self.p[0]), D::from(self.p[1]), D::from(self.p[2]));
        let rp = if self.nalgebra_rotation {
            Rotation3::new(w) * p
        } else {
            let v = nlls::solvers::rotation::angle_axis_rotate(&[w.x, w.y, w.z], &[p.x, p.y, p.z]);
            Vector3::new(v[0], v[1], v[2])
        };
        let t = Vector3::new(b[1][0], b[1][1], b[1][2]);
        let e = rp + t - Vector3::new(D::from(self.q[0]), D::from(self.q[1]), D::from(self.q[2]));
        r.copy_from_slice(e.as_slice());
        Ok(())
    }
}

#[test]
fn nalgebra_residuals_work_and_its_rotation_constructor_loses_the_derivative_at_zero() {
    let jacobian = |nalgebra_rotation: bool| {
        let mut problem = BlockProblem::new();
        let w = problem
            .add_parameter_block(&[0.0; 3], Euclidean::new(3))
            .unwrap();
        let t = problem
            .add_parameter_block(&[0.1, 0.2, 0.3], Euclidean::new(3))
            .unwrap();
        let cost = AutoDiff::<_, 3, 6>::new(RigidPoint {
            p: [1.0, 2.0, 3.0],
            q: [0.0; 3],
            nalgebra_rotation,
        });
        let id = problem.add_residual_block(cost, &[w, t]).unwrap();
        problem.linearize_residual_block(id).unwrap().1
    };
    // ∂(R(ω) p)/∂ω at ω = 0 is −[p]×.
    let expected = [[0.0, 3.0, -2.0], [-3.0, 0.0, 1.0], [2.0, -1.0, 0.0]];
    let ours = jacobian(false);
    let theirs = jacobian(true);
    for row in 0..3 {
        for col in 0..3 {
            assert_eq!(ours[row * 6 + col], expected[row][col]);
            // The trap this crate's rotation module avoids: nalgebra gives the identity's zeros.
            assert_eq!(theirs[row * 6 + col], 0.0);
        }
        assert_eq!(ours[row * 6 + 3 + row], 1.0);
    }
    // And a solve through nalgebra types converges.
    let mut problem = BlockProblem::new();
    let w = problem
        .add_parameter_block(&[0.1, -0.1, 0.05], Euclidean::new(3))
        .unwrap();
    let t = problem
        .add_parameter_block(&[0.0; 3], Euclidean::new(3))
        .unwrap();
    let truth = nalgebra::Rotation3::new(nalgebra::Vector3::new(0.3, -0.2, 0.5));
    for k in 0..10 {
        let p = [k as f64, (k * k) as f64 * 0.1, 1.0 - k as f64 * 0.3];
        let q = truth * nalgebra::Vector3::new(p[0], p[1], p[2])
            + nalgebra::Vector3::new(1.0, 2.0, 3.0);
        let cost = AutoDiff::<_, 3, 6>::new(RigidPoint {
            p,
            q: [q.x, q.y, q.z],
            nalgebra_rotation: false,
        });
        problem.add_residual_block(cost, &[w, t]).unwrap();
    }
    LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    let got = problem.values(w).unwrap();
    assert!(
        (got[0] - 0.3).abs() < 1e-9 && (got[1] + 0.2).abs() < 1e-9 && (got[2] - 0.5).abs() < 1e-9
    );
}

/// r = q p q* + t − target over a unit-quaternion block and a translation block.
struct QuaternionPoint {
    p: [f64; 3],
    target: [f64; 3],
}

impl Residual for QuaternionPoint {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let q = [b[0][0], b[0][1], b[0][2], b[0][3]];
        let v = nlls::solvers::rotation::quaternion_rotate(&q, &self.p.map(D::from));
        for i in 0..3 {
            r[i] = v[i] + b[1][i] - self.target[i];
        }
        Ok(())
    }
}

#[test]
fn a_unit_quaternion_block_is_solved_and_differentiated_like_the_others() {
    let truth = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.4, -0.3, 1.2));
    let t = nalgebra::Vector3::new(0.5, -1.0, 2.0);
    let build = |numeric: bool| {
        let mut problem = BlockProblem::new();
        let q = problem
            .add_parameter_block(&[1.0, 0.0, 0.0, 0.0], nlls::solvers::UnitQuaternion)
            .unwrap();
        let tb = problem
            .add_parameter_block(&[0.0; 3], Euclidean::new(3))
            .unwrap();
        for k in 0..12 {
            let p = [(k as f64).sin(), (2.0 * k as f64).cos(), 0.1 * k as f64];
            let v = truth * nalgebra::Vector3::new(p[0], p[1], p[2]) + t;
            let r = QuaternionPoint {
                p,
                target: [v.x, v.y, v.z],
            };
            if numeric {
                problem
                    .add_residual_block(Numeric::<_, 3>::new(r), &[q, tb])
                    .unwrap();
            } else {
                problem
                    .add_residual_block(AutoDiff::<_, 3, 6>::new(r), &[q, tb])
                    .unwrap();
            }
        }
        (problem, q)
    };
    let (dual, _) = build(false);
    let (numeric, _) = build(true);
    for i in 0..12 {
        let (_, jd) = dual
            .linearize_residual_block(dual.residual_block(i).unwrap())
            .unwrap();
        let (_, jn) = numeric
            .linearize_residual_block(numeric.residual_block(i).unwrap())
            .unwrap();
        for (a, b) in jd.iter().zip(&jn) {
            assert!((a - b).abs() < 1e-6, "block {i}: {jd:?} vs {jn:?}");
        }
    }
    let (mut problem, q) = build(false);
    let s = LevenbergMarquardt::default()
        .solve_blocks(&mut problem)
        .unwrap();
    assert!(s.report.is_usable());
    let v = problem.values(q).unwrap();
    let got = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        v[0], v[1], v[2], v[3],
    ));
    assert!(got.angle_to(&truth) < 1e-10, "{}", got.angle_to(&truth));
    assert!((v.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-14);
}

/// y = a + b t with the row's σ known.
struct LineRow {
    t: f64,
    y: f64,
}

impl Residual for LineRow {
    fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        r[0] = p[0][0] + p[0][1] * self.t - self.y;
        Ok(())
    }
}

#[test]
fn known_sigma_covariance_matches_the_spread_and_ignores_the_residual_scale() {
    // Monte-Carlo: 400 fits of 50 rows whose σ grows along t, weighted by 1/σ_i. The noise
    // drawn is `factor` times the σ the weights claim.
    let spread = |factor: f64, known: bool| {
        let mut rng = nlls::problems::synth::Rng::new(99);
        let (mut est, mut reported) = (Vec::new(), Vec::new());
        for _ in 0..400 {
            let mut problem = BlockProblem::new();
            let p = problem
                .add_parameter_block(&[0.0, 0.0], Euclidean::new(2))
                .unwrap();
            for i in 0..50 {
                let t = i as f64 * 0.1;
                let sigma = 0.01 * (1.0 + t);
                let y = 1.0 + 2.0 * t + factor * sigma * rng.gauss();
                let id = problem
                    .add_residual_block(AutoDiff::<_, 1, 2>::new(LineRow { t, y }), &[p])
                    .unwrap();
                problem.set_weight(id, Weight::Sigma(sigma)).unwrap();
            }
            LevenbergMarquardt::default()
                .solve_blocks(&mut problem)
                .unwrap();
            let c = problem.covariance(&[p]).unwrap();
            let c = if known { c.with_known_sigma() } else { c };
            est.push(problem.values(p).unwrap()[1]);
            reported.push(c.std_errors(p).unwrap()[1]);
        }
        let mean = est.iter().sum::<f64>() / est.len() as f64;
        let sd =
            (est.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (est.len() - 1) as f64).sqrt();
        let rep = reported.iter().sum::<f64>() / reported.len() as f64;
        (sd, rep)
    };
    // Weights right: both estimates match the empirical spread within 15 %.
    for known in [true, false] {
        let (sd, rep) = spread(1.0, known);
        assert!(
            (rep / sd - 1.0).abs() < 0.15,
            "known {known}: reported {rep}, empirical {sd}"
        );
    }
    // Noise three times what the weights claim: the known-σ errors stay where the weights put
    // them (a third of the spread), the estimated-σ errors follow the data.
    let (sd, known) = spread(3.0, true);
    assert!((known / sd - 1.0 / 3.0).abs() < 0.05, "{known} vs {sd}");
    let (sd, estimated) = spread(3.0, false);
    assert!((estimated / sd - 1.0).abs() < 0.15, "{estimated} vs {sd}");
}

/// `compare_block_jacobians` names the parameter block and coordinate of a deliberately wrong
/// analytic column, and passes a right one.
#[test]
fn the_comparison_names_a_wrong_column_of_a_block_cost() {
    use nlls::{AutoDiff, BlockProblem, Cost, EvalError, PlusJacobians, Residual, Scalar};
    /// r = a0 · sin(b0) + a1 − y, over blocks a (2) and b (1).
    struct Model(f64);
    impl Residual for Model {
        fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
            r[0] = p[0][0] * p[1][0].sin() + p[0][1] - self.0;
            Ok(())
        }
    }
    /// The closed form, with ∂r/∂b0 wrong when `wrong` (sin instead of cos).
    struct Analytic(f64, bool);
    impl Cost for Analytic {
        fn num_residuals(&self) -> usize {
            1
        }
        fn evaluate(&self, p: &[&[f64]], r: &mut [f64]) -> Result<(), EvalError> {
            r[0] = p[0][0] * p[1][0].sin() + p[0][1] - self.0;
            Ok(())
        }
        fn linearize(
            &self,
            p: &[&[f64]],
            _: &PlusJacobians<'_>,
            r: &mut [f64],
            j: &mut [f64],
        ) -> Result<(), EvalError> {
            self.evaluate(p, r)?;
            let b = p[1][0];
            j[0] = b.sin();
            j[1] = 1.0;
            j[2] = p[0][0] * if self.1 { b.sin() } else { b.cos() };
            Ok(())
        }
    }
    fn build<C: Cost + 'static>(cost: impl Fn(f64) -> C) -> BlockProblem {
        let mut p = BlockProblem::new();
        let a = p
            .add_parameter_block(&[2.0, 0.5], Euclidean::new(2))
            .unwrap();
        for i in 0..20 {
            let b = p
                .add_parameter_block(&[0.1 * i as f64], Euclidean::new(1))
                .unwrap();
            p.add_residual_block(cost(i as f64 * 0.05), &[a, b])
                .unwrap();
        }
        p
    }
    let ad = build(|y| AutoDiff::<_, 1, 3>::new(Model(y)));
    let right = build(|y| Analytic(y, false));
    let wrong = build(|y| Analytic(y, true));
    let c = nlls::compare_block_jacobians(&[
        ("autodiff", &ad),
        ("analytic", &right),
        ("wrong", &wrong),
    ])
    .unwrap();
    assert!(c.source("analytic").unwrap().disagreeing.is_empty(), "{c}");
    let w = c.source("wrong").unwrap();
    // Every b block's only coordinate is wrong; a is right.
    assert!(!w.disagreeing.is_empty(), "{c}");
    assert!(
        w.disagreeing
            .iter()
            .all(|(u, _)| u.block >= 1 && u.coordinate == 0),
        "{c}"
    );
    assert!(c.sources.iter().all(|s| s.ns_per_block > 0.0));
}

/// The trust-region solver factors a dense Jacobian: a block problem gets a typed error,
/// never a panic, and is left as it was.
#[test]
fn the_trust_region_solver_refuses_a_block_problem() {
    let views = Views::synthetic(3, 20, 0.2, 7);
    let start = views.perturbed_start(8);
    let (mut problem, k, _) = views.block_problem(&start, true).unwrap();
    let before = problem.values(k).unwrap().to_vec();
    let r = nlls::TrustRegion::default().solve_blocks(&mut problem);
    assert!(matches!(r, Err(nlls::Error::InvalidOptions(_))), "{r:?}");
    assert_eq!(problem.values(k).unwrap(), &before[..]);
}

/// `r = Σ_k c_k x_k − y` over the blocks it is given (one coordinate each).
struct LinearSum {
    coefficients: Vec<f64>,
    y: f64,
}

impl Residual for LinearSum {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        r[0] = b
            .iter()
            .zip(&self.coefficients)
            .fold(D::from(-self.y), |sum, (x, &c)| sum + x[0] * c);
        Ok(())
    }
}

#[test]
fn a_schur_solve_with_every_free_block_eliminated_is_the_block_diagonal_solve() {
    // Independent blocks (a mean each) leave no reduced system: the Schur solvers must solve
    // them block by block, not fail on an empty S, and agree with dense QR.
    let build = || {
        let mut p = BlockProblem::new();
        let blocks: Vec<_> = (0..3)
            .map(|k| {
                p.add_parameter_block(&[k as f64], Euclidean::new(1))
                    .unwrap()
            })
            .collect();
        for (k, &b) in blocks.iter().enumerate() {
            for i in 0..4 {
                let y = 10.0 * k as f64 + [0.1, -0.2, 0.3, 0.05][i];
                let cost = AutoDiff::<_, 1, 1>::new(LinearSum {
                    coefficients: vec![1.0],
                    y,
                });
                p.add_residual_block(cost, &[b]).unwrap();
            }
        }
        (p, blocks)
    };
    let (mut reference, reference_blocks) = build();
    let qr = LevenbergMarquardt::new(with(LinearSolver::DenseQr))
        .solve_blocks(&mut reference)
        .unwrap();
    for solver in [LinearSolver::DenseSchur, LinearSolver::SparseSchur] {
        for group in [false, true] {
            for gn in [false, true] {
                let (mut p, blocks) = build();
                if group {
                    p.set_elimination_group(Some(&blocks)).unwrap();
                }
                let s = if gn {
                    GaussNewton::new(with(solver)).solve_blocks(&mut p)
                } else {
                    LevenbergMarquardt::new(with(solver)).solve_blocks(&mut p)
                }
                .unwrap();
                assert_eq!(s.report.linear_solver, solver.name());
                for (k, &b) in blocks.iter().enumerate() {
                    let mean = 10.0 * k as f64 + 0.0625;
                    assert!((p.values(b).unwrap()[0] - mean).abs() < 1e-12);
                }
                assert!((s.report.final_cost - qr.report.final_cost).abs() < 1e-12);
                let (a, b) = (
                    p.covariance(&[blocks[1]]).unwrap(),
                    reference.covariance(&[reference_blocks[1]]).unwrap(),
                );
                assert!((a.get(0, 0) - b.get(0, 0)).abs() < 1e-12 * b.get(0, 0));
            }
        }
    }
}

#[test]
fn a_direction_the_schur_complement_cancels_is_refused_by_gauss_newton_as_by_the_others() {
    // Eliminated a_k and kept b_k enter only as a_k + c b_k, and the b_k are chained by
    // b_k − b_{k+1}: one gauge direction (a_k − c t, b_k + t) that S = H_ff − W A⁻¹ Wᵀ cancels
    // to rounding level (a tiny positive pivot) rather than to an exact zero. Every linear
    // solver must name it, on one pair and on a chain of 40 (a sparse S).
    let build = |n: usize, c: f64, anchored: bool| {
        let mut p = BlockProblem::new();
        let a: Vec<_> = (0..n)
            .map(|_| p.add_parameter_block(&[1.0], Euclidean::new(1)).unwrap())
            .collect();
        let b: Vec<_> = (0..n)
            .map(|_| p.add_parameter_block(&[1.0], Euclidean::new(1)).unwrap())
            .collect();
        for k in 0..n {
            for i in 0..5 {
                let cost = AutoDiff::<_, 1, 2>::new(LinearSum {
                    coefficients: vec![1.0, c],
                    y: 3.0 + 0.01 * (k + i) as f64,
                });
                p.add_residual_block(cost, &[a[k], b[k]]).unwrap();
            }
            if k + 1 < n {
                let cost = AutoDiff::<_, 1, 2>::new(LinearSum {
                    coefficients: vec![1.0, -1.0],
                    y: 0.1 * (k as f64).sin(),
                });
                p.add_residual_block(cost, &[b[k], b[k + 1]]).unwrap();
            }
        }
        if anchored {
            // a_0 = 0 fixes the gauge.
            let cost = AutoDiff::<_, 1, 1>::new(LinearSum {
                coefficients: vec![1.0],
                y: 0.0,
            });
            p.add_residual_block(cost, &[a[0]]).unwrap();
        }
        p.set_elimination_group(Some(&a)).unwrap();
        (p, b)
    };
    for (n, c) in [(1, 1.0), (40, 0.7), (40, 1.3)] {
        let mut anchored = Vec::new();
        for solver in SOLVERS {
            let (mut p, b) = build(n, c, false);
            let gn = GaussNewton::new(with(solver)).solve_blocks(&mut p).unwrap();
            assert_eq!(
                gn.report.termination,
                Termination::RankDeficient,
                "{n} pairs, c = {c}, {solver:?}"
            );
            let (mut p, _) = build(n, c, false);
            let lm = LevenbergMarquardt::new(with(solver))
                .solve_blocks(&mut p)
                .unwrap();
            assert!(lm.report.is_usable(), "{n} pairs, c = {c}, {solver:?}");
            assert!(
                p.covariance(&[b[0]]).is_err(),
                "{n} pairs, c = {c}, {solver:?}"
            );
            // With the gauge fixed, Gauss-Newton solves it, to the same point whatever the
            // linear solver.
            let (mut p, _) = build(n, c, true);
            let gn = GaussNewton::new(with(solver)).solve_blocks(&mut p).unwrap();
            assert!(gn.report.is_usable(), "{n} pairs, c = {c}, {solver:?}");
            anchored.push(gn.params);
        }
        for x in &anchored[1..] {
            assert!(relative_gap(x, &anchored[0]) < 1e-9, "{n} pairs, c = {c}");
        }
    }
}

/// Rosenbrock's valley as a block problem: one residual block over two one-coordinate blocks,
/// `r = (10 (x₂ − x₁²), 1 − x₁)` (the Schur path eliminates one of them).
struct Valley;

impl Residual for Valley {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (x1, x2) = (b[0][0], b[1][0]);
        r[0] = (x2 - x1 * x1) * D::from(10.0);
        r[1] = D::from(1.0) - x1;
        Ok(())
    }
}

#[test]
fn trial_points_linearized_in_advance_take_the_same_iterates_through_rejected_steps() {
    // Block problems factored by the Schur model linearize a trial point in advance (after an
    // accepted step) and cost it only (after a rejected one); the dense model costs every
    // trial. Both must walk the same iterates, rejected steps included.
    let build = || {
        let mut p = BlockProblem::new();
        let x1 = p.add_parameter_block(&[-1.2], Euclidean::new(1)).unwrap();
        let x2 = p.add_parameter_block(&[1.0], Euclidean::new(1)).unwrap();
        p.add_residual_block(AutoDiff::<_, 2, 2>::new(Valley), &[x1, x2])
            .unwrap();
        p
    };
    let options = |solver| Options {
        linear_solver: solver,
        initial_damping: 1e-6,
        ..Options::default()
    };
    let records = |solver| {
        let mut p = build();
        let mut recs = Vec::new();
        let mut record = |r: &nlls::solvers::IterationRecord, x: &[f64]| {
            recs.push((r.accepted, r.cost.to_bits(), x.to_vec()));
            Control::Continue
        };
        let s = LevenbergMarquardt::new(options(solver))
            .solve_blocks_with_observer(&mut p, &mut record)
            .unwrap();
        (recs, s)
    };
    let (dense, dense_solution) = records(LinearSolver::DenseNormalCholesky);
    assert!(
        dense.iter().any(|r| !r.0) && dense.iter().filter(|r| r.0).count() >= 5,
        "the test needs rejected and accepted steps: {:?}",
        dense.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    assert!(relative_gap(&dense_solution.params, &[1.0, 1.0]) < 1e-6);
    for solver in [LinearSolver::SparseNormalCholesky, LinearSolver::DenseSchur] {
        let (run, s) = records(solver);
        assert_eq!(run.len(), dense.len(), "{solver:?}");
        for (k, (a, b)) in run.iter().zip(&dense).enumerate() {
            assert_eq!(a.0, b.0, "{solver:?}: step {k} accepted differently");
            let gap = relative_gap(&a.2, &b.2);
            assert!(gap < 1e-12, "{solver:?}: iterate {k} differs by {gap:e}");
        }
        // Speculation showed: fewer residual-only passes than trials, and the rejected
        // steps' successors costed (some residual passes remain).
        let trials = run.len();
        assert!(s.report.residual_evaluations > 0, "{solver:?}");
        assert!(
            s.report.residual_evaluations < dense_solution.report.residual_evaluations,
            "{solver:?}: {} residual passes against {} of {trials} trials",
            s.report.residual_evaluations,
            dense_solution.report.residual_evaluations
        );
    }
}

/// Rosenbrock's valley, whose residuals are NaN (not an error) where `x2 < −2`: the
/// Gauss-Newton step from (−1.2, 1) lands at x2 = −3.84.
struct ValleyWithAHole {
    holes: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl Residual for ValleyWithAHole {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (x1, x2) = (b[0][0], b[1][0]);
        if x2.re() < -2.0 {
            self.holes
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            r[0] = D::from(f64::NAN);
            r[1] = D::from(f64::NAN);
            return Ok(());
        }
        r[0] = (x2 - x1 * x1) * D::from(10.0);
        r[1] = D::from(1.0) - x1;
        Ok(())
    }
}

#[test]
fn a_trial_point_with_non_finite_residuals_is_rejected_and_the_solve_goes_on() {
    for solver in [
        LinearSolver::DenseNormalCholesky,
        LinearSolver::SparseNormalCholesky,
        LinearSolver::DenseSchur,
        LinearSolver::SparseSchur,
    ] {
        let holes = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut p = BlockProblem::new();
        let x1 = p.add_parameter_block(&[-1.2], Euclidean::new(1)).unwrap();
        let x2 = p.add_parameter_block(&[1.0], Euclidean::new(1)).unwrap();
        let cost = ValleyWithAHole {
            holes: holes.clone(),
        };
        p.add_residual_block(AutoDiff::<_, 2, 2>::new(cost), &[x1, x2])
            .unwrap();
        let options = Options {
            linear_solver: solver,
            initial_damping: 1e-8,
            ..Options::default()
        };
        let s = LevenbergMarquardt::new(options)
            .solve_blocks(&mut p)
            .unwrap();
        assert!(
            holes.load(std::sync::atomic::Ordering::Relaxed) > 0,
            "{solver:?}: the hole was never hit"
        );
        let first = &s.report.iterations[0];
        assert!(
            !first.accepted,
            "{solver:?}: the step into the hole was taken"
        );
        assert!(s.report.is_usable(), "{solver:?}: {}", s.report.termination);
        assert!(
            relative_gap(&s.params, &[1.0, 1.0]) < 1e-6,
            "{solver:?}: {:?}",
            s.params
        );
        assert!(s.report.final_cost.is_finite());
    }
}

#[test]
fn an_information_matrix_is_taken_by_its_upper_square_root_and_a_bad_one_is_refused() {
    // Ω = L Lᵀ with L = [[2, 0, 0], [1, 3, 0], [-1, 0.5, 1.5]] by hand: W must be Lᵀ, so
    // that WᵀW = L Lᵀ = Ω (W = L would give LᵀL, a different matrix unless Ω is diagonal).
    let l = [[2.0, 0.0, 0.0], [1.0, 3.0, 0.0], [-1.0, 0.5, 1.5]];
    let mut omega = vec![0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            omega[i * 3 + j] = (0..3).map(|k| l[i][k] * l[j][k]).sum();
        }
    }
    struct Plain;
    impl Residual for Plain {
        fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
            r[..3].copy_from_slice(&b[0][..3]);
            Ok(())
        }
    }
    let mut p = BlockProblem::new();
    let x = p
        .add_parameter_block(&[0.3, -1.2, 2.0], Euclidean::new(3))
        .unwrap();
    let id = p
        .add_residual_block(AutoDiff::<_, 3, 3>::new(Plain), &[x])
        .unwrap();
    p.set_weight(id, Weight::Information(omega.clone()))
        .unwrap();
    let (w_r, w_j) = p.linearize_residual_block(id).unwrap();
    let r = [0.3, -1.2, 2.0];
    // W r = Lᵀ r, row by row, and the Jacobian is W itself.
    for i in 0..3 {
        let want: f64 = (0..3).map(|k| l[k][i] * r[k]).sum();
        assert!((w_r[i] - want).abs() < 1e-12, "row {i}: {} {want}", w_r[i]);
        for j in 0..3 {
            assert!((w_j[i * 3 + j] - l[j][i]).abs() < 1e-12);
        }
    }
    // The same as the square root given by hand.
    let upper: Vec<f64> = (0..9).map(|k| l[k % 3][k / 3]).collect();
    p.set_weight(id, Weight::SqrtInformation(upper)).unwrap();
    assert_eq!(p.linearize_residual_block(id).unwrap().0, w_r);
    let mut refused = |m: Vec<f64>| match p.set_weight(id, Weight::Information(m)) {
        Err(BuildError::Weight(msg)) => msg,
        Err(BuildError::WrongSize { .. }) => "wrong size".into(),
        other => panic!("{other:?}"),
    };
    let mut indefinite = omega.clone();
    indefinite[0] = -1.0;
    assert!(refused(indefinite).contains("not positive definite"));
    let mut asymmetric = omega.clone();
    asymmetric[1] += 0.5;
    assert!(refused(asymmetric).contains("not symmetric"));
    assert!(refused(vec![1.0; 3]).contains("wrong size"));
    assert!(matches!(
        p.set_weight(id, Weight::Information(vec![f64::NAN; 9])),
        Err(BuildError::NonFinite(_))
    ));
    // And BuildError is in the prelude.
    let _: Option<nlls::prelude::BuildError> = None;
}

/// `y = (a + 10 b)·t`: the data fix `a + 10 b` and leave the rest free.
struct SumSlope {
    t: f64,
    y: f64,
}

impl Residual for SumSlope {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        r[0] = (b[0][0] + b[1][1] * 10.0) * self.t - self.y;
        Ok(())
    }
}

#[test]
fn a_singular_covariance_names_the_free_direction_by_the_blocks_names() {
    // Block `left` (2 coordinates, the second unused) and `right` (2, the first unused):
    // free are left.1 and right.0 (each unseen) and (10, −1) over (left.0, right.1). Weighed
    // by their columns (right.1's is 10 times left.0's) the last is an even trade, which the
    // words must say: the raw direction would name left.0 alone.
    let build = |named: bool| {
        let mut problem = BlockProblem::new();
        let left = problem
            .add_parameter_block(&[0.5, 0.0], Euclidean::new(2))
            .unwrap();
        let right = problem
            .add_parameter_block(&[0.0, 0.5], Euclidean::new(2))
            .unwrap();
        if named {
            problem.set_names(left, "left", &["a", "unused"]).unwrap();
            problem.set_names(right, "right", &[]).unwrap();
        }
        for i in 0..20 {
            let t = 0.1 * i as f64;
            let y = 2.0 * t + if i % 2 == 0 { 0.01 } else { -0.01 };
            problem
                .add_residual_block(AutoDiff::<_, 1, 4>::new(SumSlope { t, y }), &[left, right])
                .unwrap();
        }
        LevenbergMarquardt::default()
            .solve_blocks(&mut problem)
            .unwrap();
        let e = problem.covariance(&[left]).unwrap_err().to_string();
        (e, problem.coordinate_name(right, 1))
    };
    let (named, name) = build(true);
    assert_eq!(name.as_deref(), Some("right, coordinate 1"));
    assert!(
        named.contains("0.71 left a − 0.71 right, coordinate 1"),
        "{named}"
    );
    assert!(named.contains("1.00 left unused"), "{named}");
    assert!(named.contains("1.00 right, coordinate 0"), "{named}");
    let (unnamed, _) = build(false);
    assert!(
        unnamed.contains(
            "0.71 parameter block 0, coordinate 0 − 0.71 parameter block 1, coordinate 1"
        ),
        "{unnamed}"
    );
}
