//! Pose graphs (`problems::pose_graph`): 2-D and 3-D graphs from odometry starts recovered
//! within the noise with χ² at its degrees of freedom, a wrong loop closure flagged and
//! resisted by a robust loss, g2o files read and written back (`FIX` lines held), bad files
//! refused with file and line; the residuals' Jacobians against differences; the chordal and
//! spanning-tree starts; a free gauge and a part joined to nothing named, a prior fixing it.

use nlls::problems::geometry::{Se3, pose_to_params};
use nlls::problems::pose_graph::{
    GraphGauge, GraphInit, GraphSettings, PoseGraph, RelativePose2, RelativePose3, Vertex,
};
use nlls::{
    AutoDiff, BlockProblem, LevenbergMarquardt, Loss, Numeric, Options, check_block_jacobians,
};

fn solver() -> LevenbergMarquardt {
    LevenbergMarquardt::new(Options::default())
}

/// Whether the estimate is as far from the truth as the noise puts it: `χ²(truth) − χ²(fit)`
/// is χ² with as many degrees of freedom as there are unknowns (the model nearly linear at this
/// noise), so it lies within 5 of its standard deviations of its mean.
fn within_the_noise(graph: &PoseGraph, truth: Vec<Vertex>, chi2_fit: f64) {
    let at_truth = PoseGraph::new(
        graph.ids().iter().copied().zip(truth).collect(),
        graph.edges().to_vec(),
    )
    .unwrap()
    .fit(&solver(), &GraphSettings::default())
    .unwrap();
    let chi2_truth = 2.0 * at_truth.solution.report.initial_cost;
    let dim = if graph.is_3d() { 6 } else { 3 };
    let p = (dim * (graph.vertices().len() - 1)) as f64;
    let excess = chi2_truth - chi2_fit;
    assert!(
        (excess - p).abs() < 5.0 * (2.0 * p).sqrt(),
        "χ²(truth) − χ²(fit) = {excess:.1}, expected {p} ± {:.1}",
        (2.0 * p).sqrt()
    );
}

#[test]
fn a_3d_graph_from_odometry_is_recovered_with_chi2_at_its_dof() {
    let (graph, truth) = PoseGraph::synthetic_3d(200, 0.02, 0.004, 1);
    let start_error: f64 = graph
        .vertices()
        .iter()
        .zip(&truth)
        .map(|(v, t)| match v {
            Vertex::Se3(p) => (p.translation.vector - t.translation.vector).norm(),
            _ => unreachable!(),
        })
        .fold(0.0, f64::max);
    let fit = graph.fit(&solver(), &GraphSettings::default()).unwrap();
    assert!(fit.solution.report.is_usable(), "{}", fit.solution.report);
    let worst: f64 = fit
        .vertices
        .iter()
        .zip(&truth)
        .map(|(v, t)| match v {
            Vertex::Se3(p) => (p.translation.vector - t.translation.vector).norm(),
            _ => unreachable!(),
        })
        .fold(0.0, f64::max);
    assert!(
        worst < 0.25 * start_error,
        "worst {worst} m, start {start_error} m"
    );
    within_the_noise(
        &graph,
        truth.iter().map(|t| Vertex::Se3(*t)).collect(),
        fit.chi2,
    );
    let dof = 6 * (graph.edges().len() - (graph.vertices().len() - 1));
    let ratio = fit.chi2 / dof as f64;
    assert!((ratio - 1.0).abs() < 0.15, "χ²/dof {ratio}");
    assert!(fit.flagged_edges.is_empty(), "{:?}", fit.flagged_edges);
    assert!(fit.warnings.is_empty(), "{:?}", fit.warnings);
}

#[test]
fn a_2d_graph_is_recovered_and_a_wrong_loop_closure_is_flagged() {
    let (graph, truth) = PoseGraph::synthetic_2d(160, 0.02, 0.004, 3);
    let fit = graph.fit(&solver(), &GraphSettings::default()).unwrap();
    let clean = fit.clone();
    let dof = 3 * (graph.edges().len() - (graph.vertices().len() - 1));
    assert!(
        (fit.chi2 / dof as f64 - 1.0).abs() < 0.2,
        "{}",
        fit.chi2 / dof as f64
    );
    within_the_noise(
        &graph,
        truth.iter().map(|t| Vertex::Se2(*t)).collect(),
        fit.chi2,
    );
    // One loop closure replaced by a wrong one (1 m off).
    let mut edges = graph.edges().to_vec();
    let k = edges.iter().position(|e| e.to > e.from + 1).unwrap();
    if let Vertex::Se2(m) = &mut edges[k].measured {
        m[0] += 1.0;
    }
    let vertices: Vec<(u64, Vertex)> = graph
        .ids()
        .iter()
        .copied()
        .zip(graph.vertices().iter().copied())
        .collect();
    let bad = PoseGraph::new(vertices, edges).unwrap();
    let fit = bad.fit(&solver(), &GraphSettings::default()).unwrap();
    assert_eq!(
        fit.flagged_edges.first().map(|f| f.0),
        Some(k),
        "{:?}",
        fit.flagged_edges
    );
    assert!(fit.warnings.iter().any(|w| w.contains("suspect edge")));
    let robust = bad
        .fit(
            &solver(),
            &GraphSettings {
                loss: Loss::Cauchy(3.0),
                ..Default::default()
            },
        )
        .unwrap();
    // The robust fit stays where the clean graph's fit is; the plain one is pulled away.
    let distance = |f: &nlls::problems::pose_graph::GraphFit| {
        f.vertices
            .iter()
            .zip(&clean.vertices)
            .map(|(v, c)| {
                let (Vertex::Se2(p), Vertex::Se2(q)) = (v, c) else {
                    unreachable!()
                };
                (p[0] - q[0]).hypot(p[1] - q[1])
            })
            .fold(0.0, f64::max)
    };
    assert!(
        distance(&robust) < 0.2 * distance(&fit),
        "robust {} m, plain {} m",
        distance(&robust),
        distance(&fit)
    );
}

#[test]
fn the_3d_residual_differentiates_as_differences_do() {
    let (graph, _) = PoseGraph::synthetic_3d(12, 0.02, 0.004, 5);
    let build = |dual: bool| {
        let mut p = BlockProblem::new();
        let blocks: Vec<_> = graph
            .vertices()
            .iter()
            .map(|v| match v {
                Vertex::Se3(x) => p
                    .add_parameter_block(&pose_to_params(x), Se3::default())
                    .unwrap(),
                _ => unreachable!(),
            })
            .collect();
        for e in graph.edges() {
            let Vertex::Se3(m) = e.measured else {
                unreachable!()
            };
            let r = m.rotation.to_rotation_matrix();
            let r_ab = std::array::from_fn(|k| r[(k / 3, k % 3)]);
            let t = m.translation.vector;
            let cost = RelativePose3 {
                t_ab: [t.x, t.y, t.z],
                r_ab,
            };
            let pair = [blocks[e.from], blocks[e.to]];
            if dual {
                p.add_residual_block(AutoDiff::<_, 6, 12>::new(cost), &pair)
                    .unwrap();
            } else {
                p.add_residual_block(Numeric::<_, 6>::new(cost), &pair)
                    .unwrap();
            }
        }
        p
    };
    let check = check_block_jacobians(&build(true), &build(false)).unwrap();
    assert!(check.max_relative_error < 1e-6, "{check:?}");
}

#[test]
fn g2o_files_round_trip_and_bad_ones_are_refused_with_their_line() {
    let dir = std::env::temp_dir().join(format!("nlls-g2o-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for three in [false, true] {
        let graph = if three {
            PoseGraph::synthetic_3d(50, 0.02, 0.004, 2).0
        } else {
            PoseGraph::synthetic_2d(50, 0.02, 0.004, 2).0
        };
        let path = dir.join("g.g2o");
        graph.write_g2o(&path, graph.vertices()).unwrap();
        let back = PoseGraph::from_g2o(&path).unwrap();
        assert_eq!(back.ids(), graph.ids());
        assert_eq!(back.edges().len(), graph.edges().len());
        for (a, b) in back.edges().iter().zip(graph.edges()) {
            assert_eq!(a.information, b.information);
            assert_eq!((a.from, a.to), (b.from, b.to));
        }
        let (f1, f2) = (
            graph.fit(&solver(), &GraphSettings::default()).unwrap(),
            back.fit(&solver(), &GraphSettings::default()).unwrap(),
        );
        assert!(
            (f1.chi2 - f2.chi2).abs() <= 1e-9 * f1.chi2,
            "{} vs {}",
            f1.chi2,
            f2.chi2
        );
    }
    let bad = |text: &str| {
        let path = dir.join("bad.g2o");
        std::fs::write(&path, text).unwrap();
        PoseGraph::from_g2o(&path).unwrap_err()
    };
    let v = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n";
    let e = bad(&format!("{v}EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n"));
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.to_string().contains("has 10 values, expected 11"), "{e}");
    let e = bad(&format!("{v}EDGE_SE2 0 7 1 0 0 1 0 0 1 0 1\n"));
    assert!(
        e.to_string().contains("names a vertex the file lacks") && e.line == Some(3),
        "{e}"
    );
    let e = bad(&format!("{v}FIX 4\n"));
    assert!(
        e.to_string()
            .contains("FIX names vertex 4, which the file lacks")
            && e.line == Some(3),
        "{e}"
    );
    let e = bad(&format!("{v}VERTEX_XY 2 0 0\n"));
    assert!(
        e.to_string().contains("VERTEX_XY: not a pose-graph record"),
        "{e}"
    );
    // An information matrix that is not positive definite: refused at the fit, with its line.
    let path = dir.join("npd.g2o");
    std::fs::write(&path, format!("{v}EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n")).unwrap();
    let graph = PoseGraph::from_g2o(&path).unwrap();
    let e = graph
        .fit(&solver(), &GraphSettings::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3") && e.contains("0 → 1"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Fits `graph` from `init` with Ceres' tolerances (as `nlls fit pose-graph` does).
fn fit_from(graph: &PoseGraph, init: GraphInit) -> nlls::problems::pose_graph::GraphFit {
    let tight = LevenbergMarquardt::new(Options {
        max_iterations: 200,
        ..Options::default()
    });
    graph
        .fit(
            &tight,
            &GraphSettings {
                init,
                ..Default::default()
            },
        )
        .unwrap()
}

#[test]
fn the_chordal_start_reaches_the_minimum_the_truth_does_where_odometry_drifts() {
    // M3500's shape: 3 500 poses on a Manhattan grid, heading noise that makes the composed
    // odometry drift by radians.
    let (graph, truth) = PoseGraph::synthetic_manhattan(3500, 0.05, 0.06, 4);
    assert!(
        (5300..5600).contains(&graph.edges().len()),
        "{}",
        graph.edges().len()
    );
    let at_truth = PoseGraph::new(
        graph
            .ids()
            .iter()
            .copied()
            .zip(truth.iter().map(|t| Vertex::Se2(*t)))
            .collect(),
        graph.edges().to_vec(),
    )
    .unwrap();
    let best = fit_from(&at_truth, GraphInit::File).chi2;
    let chordal = fit_from(&graph, GraphInit::Chordal);
    assert!(chordal.solution.report.is_usable());
    assert!(
        (chordal.chi2 / best - 1.0).abs() < 1e-6,
        "chordal {} against {best} from the truth",
        chordal.chi2
    );
    assert!(chordal.warnings.is_empty(), "{:?}", chordal.warnings);
    // From the file's odometry the fit ends in another minimum, and says so.
    let from_file = fit_from(&graph, GraphInit::File);
    assert!(
        from_file.chi2 > 2.0 * best,
        "{} against {best}",
        from_file.chi2
    );
    assert!(
        from_file
            .warnings
            .iter()
            .any(|w| w.contains("--init chordal")),
        "{:?}",
        from_file.warnings
    );
}

#[test]
fn the_odometry_start_composes_the_edges_along_a_spanning_tree() {
    // Noise-free edges: every start is the truth.
    let (graph, truth) = PoseGraph::synthetic_3d(120, 1e-9, 1e-9, 6);
    for init in [GraphInit::Odometry, GraphInit::Chordal] {
        let start = graph.start(init).unwrap();
        for (s, t) in start.iter().zip(&truth) {
            let Vertex::Se3(s) = s else { unreachable!() };
            assert!(
                (s.translation.vector - t.translation.vector).norm() < 1e-6,
                "{init:?}"
            );
            assert!(s.rotation.angle_to(&t.rotation) < 1e-6, "{init:?}");
        }
    }
    let (graph, truth) = PoseGraph::synthetic_manhattan(300, 1e-9, 1e-9, 6);
    for init in [GraphInit::Odometry, GraphInit::Chordal] {
        for (s, t) in graph.start(init).unwrap().iter().zip(&truth) {
            let Vertex::Se2(s) = s else { unreachable!() };
            let turn = (s[2] - t[2]) / std::f64::consts::TAU;
            assert!((s[0] - t[0]).hypot(s[1] - t[1]) < 1e-6, "{init:?}");
            assert!((turn - turn.round()).abs() < 1e-7, "{init:?}");
        }
    }
    assert_eq!("chordal".parse::<GraphInit>(), Ok(GraphInit::Chordal));
    assert!("spanning".parse::<GraphInit>().is_err());
}

#[test]
fn a_free_gauge_is_reported_and_a_prior_fixes_it() {
    for three in [true, false] {
        let (graph, _) = if three {
            let (g, t) = PoseGraph::synthetic_3d(400, 0.02, 0.004, 7);
            (g, t.len())
        } else {
            let (g, t) = PoseGraph::synthetic_2d(400, 0.02, 0.004, 7);
            (g, t.len())
        };
        let dim = if three { 6 } else { 3 };
        let held = graph.fit(&solver(), &GraphSettings::default()).unwrap();
        assert_eq!(held.free_directions, 0);
        let free = graph
            .fit(
                &solver(),
                &GraphSettings {
                    gauge: GraphGauge::Free,
                    ..Default::default()
                },
            )
            .unwrap();
        // The same minimum, and the gauge named: every pose moves along each free direction.
        assert!(
            (free.chi2 / held.chi2 - 1.0).abs() < 1e-6,
            "{} {}",
            free.chi2,
            held.chi2
        );
        assert_eq!(free.free_directions, dim, "{:?}", free.warnings);
        let w = free
            .warnings
            .iter()
            .find(|w| w.contains("gauge"))
            .expect("the free gauge is named");
        assert!(w.contains(&format!("{dim} direction(s)")), "{w}");
        assert!(w.contains("moving 400 pose(s)"), "{w}");
        // A prior on the first pose: determined, and the first pose stays near its start.
        let prior = graph
            .fit(
                &solver(),
                &GraphSettings {
                    gauge: GraphGauge::Prior {
                        sigma_t: 1e-3,
                        sigma_r: 1e-4,
                    },
                    ..Default::default()
                },
            )
            .unwrap();
        assert_eq!(prior.free_directions, 0, "{:?}", prior.warnings);
        assert_eq!(prior.edge_sigmas.len(), graph.edges().len());
        assert!((prior.chi2 / held.chi2 - 1.0).abs() < 1e-6);
        let moved = match (&prior.vertices[0], &graph.vertices()[0]) {
            (Vertex::Se3(a), Vertex::Se3(b)) => {
                (a.translation.vector - b.translation.vector).norm()
            }
            (Vertex::Se2(a), Vertex::Se2(b)) => (a[0] - b[0]).hypot(a[1] - b[1]),
            _ => unreachable!(),
        };
        assert!(moved < 1e-6, "{moved}");
    }
}

#[test]
fn a_part_of_the_graph_joined_to_nothing_is_named() {
    let (graph, _) = PoseGraph::synthetic_3d(120, 0.02, 0.004, 8);
    // Cut every edge between the first 60 poses and the rest.
    let kept: Vec<_> = graph
        .edges()
        .iter()
        .filter(|e| (e.from < 60) == (e.to < 60))
        .cloned()
        .collect();
    let cut = PoseGraph::new(
        graph
            .ids()
            .iter()
            .copied()
            .zip(graph.vertices().iter().copied())
            .collect(),
        kept,
    )
    .unwrap();
    assert_eq!(
        cut.connected_to_anchor().iter().filter(|c| !**c).count(),
        60
    );
    let fit = cut.fit(&solver(), &GraphSettings::default()).unwrap();
    assert_eq!(fit.free_directions, 6, "{:?}", fit.warnings);
    assert!(
        fit.warnings.iter().any(|w| w
            .contains("60 vertex(es) no path of edges joins to the held pose")
            && w.contains("moving 60 pose(s)")),
        "{:?}",
        fit.warnings
    );
}

#[test]
fn fix_lines_hold_their_vertices_and_round_trip() {
    let (graph, _) = PoseGraph::synthetic_2d(80, 0.02, 0.004, 9);
    let held_first = graph.fit(&solver(), &GraphSettings::default()).unwrap();
    let graph = graph.with_fixed(vec![5]).unwrap();
    let dir = std::env::temp_dir().join(format!("nlls-pg-fix-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("fix.g2o");
    graph.write_g2o(&path, graph.vertices()).unwrap();
    let read = PoseGraph::from_g2o(&path).unwrap();
    assert_eq!(read.fixed(), &[5]);
    assert_eq!(read.anchor(), 5);
    for init in [GraphInit::File, GraphInit::Chordal] {
        let fit = fit_from(&read, init);
        // Vertex 5 stays where the file puts it; the first moves; the minimum is the same.
        assert_eq!(fit.vertices[5], read.vertices()[5]);
        assert_ne!(fit.vertices[0], read.vertices()[0]);
        assert!((fit.chi2 / held_first.chi2 - 1.0).abs() < 1e-6, "{init:?}");
        assert_eq!(fit.free_directions, 0);
    }
    assert!(graph.clone().with_fixed(vec![80]).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_2d_residual_differentiates_as_differences_do() {
    let (graph, _) = PoseGraph::synthetic_2d(60, 0.02, 0.004, 5);
    let build = |dual: bool| {
        let mut p = BlockProblem::new();
        let blocks: Vec<_> = graph
            .vertices()
            .iter()
            .map(|v| match v {
                Vertex::Se2(x) => p.add_parameter_block(x, nlls::Euclidean::new(3)).unwrap(),
                _ => unreachable!(),
            })
            .collect();
        for e in graph.edges() {
            let Vertex::Se2(measured) = e.measured else {
                unreachable!()
            };
            let cost = RelativePose2 { measured };
            let pair = [blocks[e.from], blocks[e.to]];
            if dual {
                p.add_residual_block(AutoDiff::<_, 3, 6>::new(cost), &pair)
                    .unwrap();
            } else {
                p.add_residual_block(Numeric::<_, 3>::new(cost), &pair)
                    .unwrap();
            }
        }
        p
    };
    let check = check_block_jacobians(&build(true), &build(false)).unwrap();
    assert!(check.max_relative_error < 1e-6, "{check:?}");
}
