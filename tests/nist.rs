//! NIST StRD: every problem from both starts, LM to LRE ≥ 6; GN ends cleanly; analytic
//! Jacobians agree with dual numbers and central differences; certified standard deviations.

use nlls::nist::{self, Dataset, NistProblem};
use nlls::solvers::check_jacobians;
use nlls::{JacobianSource, Method};
use std::path::PathBuf;

/// The bundled copies (`data/nist/`); the NIST files in `../shared/data/nist` when present must
/// be the same bytes.
fn datasets() -> Option<Vec<Dataset>> {
    let sets = nist::bundled();
    assert_eq!(sets.len(), 27, "all 27 datasets");
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/nist");
    if shared.join("Misra1a.dat").exists() {
        let from_dir = nist::load_dir(&shared).expect("NIST files parse");
        assert_eq!(
            from_dir, sets,
            "the bundled copies match ../shared/data/nist"
        );
    } else {
        println!(
            "note: {} is absent; using the bundled copies only",
            shared.display()
        );
    }
    Some(sets)
}

/// Every one of the 54 cases usable and at LRE ≥ 6; the misses named.
fn assert_lre_6_on_all_54(cases: &[nist::Case]) {
    let bad: Vec<String> = cases
        .iter()
        .filter(|c| c.lre < 6.0 || !c.usable)
        .map(|c| {
            format!(
                "{}/{}: LRE {:.2} ({})",
                c.problem, c.start, c.lre, c.termination
            )
        })
        .collect();
    assert!(bad.is_empty(), "cases below LRE 6: {bad:?}");
    assert_eq!(cases.len(), 54);
}

#[test]
fn levenberg_marquardt_reaches_lre_6_on_all_54_cases() {
    let Some(sets) = datasets() else { return };
    let cases = nist::solve_all(&sets, Method::LevenbergMarquardt, &nist::suite_options());
    print!("{}", nist::table(&cases));
    assert_lre_6_on_all_54(&cases);
    // One iteration budget for the whole solve, the plateau retry (BoxBOD from start 1)
    // included: a retry used to get a budget of its own.
    let limit = nist::suite_options().max_iterations;
    for c in &cases {
        assert!(
            c.iterations <= limit,
            "{}/{}: {}",
            c.problem,
            c.start,
            c.iterations
        );
    }
}

/// Moré's trust region (MINPACK's algorithm) with the suite's tolerances: the certified
/// values to 6 digits on every case too (mean LRE 9.0 against Levenberg-Marquardt's 9.3).
#[test]
fn the_trust_region_solver_reaches_lre_6_on_all_54_cases() {
    let Some(sets) = datasets() else { return };
    let cases = nist::solve_all(&sets, Method::TrustRegion, &nist::suite_options());
    print!("{}", nist::table(&cases));
    assert_lre_6_on_all_54(&cases);
}

#[test]
fn gauss_newton_ends_with_a_reason_never_nan() {
    let Some(sets) = datasets() else { return };
    let cases = nist::solve_all(&sets, Method::GaussNewton, &nist::suite_options());
    print!("{}", nist::table(&cases));
    for c in &cases {
        assert!(
            !c.termination.starts_with("error"),
            "{}/{}: {}",
            c.problem,
            c.start,
            c.termination
        );
        assert!(
            c.rss.is_finite(),
            "{}/{}: RSS {}",
            c.problem,
            c.start,
            c.rss
        );
        assert!(
            c.params.iter().all(|p| p.is_finite()),
            "{}/{}",
            c.problem,
            c.start
        );
    }
    // GN is the lecture's method: it must still solve most of the suite.
    let solved = cases.iter().filter(|c| c.lre >= 6.0).count();
    assert!(solved >= 40, "GN solved only {solved}/54");
}

#[test]
fn analytic_jacobians_match_autodiff_and_numeric() {
    let Some(sets) = datasets() else { return };
    let mut checked = 0;
    for d in &sets {
        let p = NistProblem::from_dataset(d).unwrap();
        if !p.model.has_analytic() {
            continue;
        }
        for x in [&d.starts[0], &d.starts[1], &d.certified] {
            let ad =
                check_jacobians(&p, x, JacobianSource::Analytic, JacobianSource::AutoDiff).unwrap();
            assert!(
                ad.max_relative_error < 1e-12,
                "{} analytic vs autodiff: {ad:?}",
                d.name
            );
            let nd =
                check_jacobians(&p, x, JacobianSource::Analytic, JacobianSource::Numeric).unwrap();
            assert!(
                nd.max_relative_error < 1e-6,
                "{} analytic vs numeric: {nd:?}",
                d.name
            );
        }
        checked += 1;
    }
    assert!(
        checked >= 3,
        "at least three models have analytic Jacobians, found {checked}"
    );
}

#[test]
fn autodiff_matches_numeric_on_every_model() {
    let Some(sets) = datasets() else { return };
    for d in &sets {
        let p = NistProblem::from_dataset(d).unwrap();
        let c = check_jacobians(
            &p,
            &d.certified,
            JacobianSource::AutoDiff,
            JacobianSource::Numeric,
        )
        .unwrap();
        assert!(c.max_relative_error < 1e-5, "{}: {c:?}", d.name);
    }
}

#[test]
fn certified_standard_deviations_to_three_digits() {
    let Some(sets) = datasets() else { return };
    for d in &sets {
        let c = nist::solve_case(d, 2, Method::LevenbergMarquardt, &nist::suite_options());
        let se = c
            .std_errors
            .unwrap_or_else(|| panic!("{}: no covariance", d.name));
        // σ̂ comes from residuals; each is computed to about ε·|y|, so where they are at the
        // data's own rounding (Lanczos1: RSS 1.4e-25) σ̂ itself is known only to about
        // ε·mean|y|·√(m / RSS) relative (1.7e-3 there, below 1e-9 on every other problem).
        let m = d.y.len() as f64;
        let mean_y = d.y.iter().map(|v| v.abs()).sum::<f64>() / m;
        let tolerance = 5e-4 + f64::EPSILON * mean_y * (m / d.certified_rss).sqrt();
        for (k, (s, cert)) in se.iter().zip(&d.certified_std).enumerate() {
            let rel = (s - cert).abs() / cert;
            assert!(
                rel < tolerance,
                "{} b{}: {s} vs certified {cert} (rel {rel:.1e})",
                d.name,
                k + 1
            );
        }
    }
}

/// The restart with geodesic acceleration runs on BoxBOD from start 1 alone, is recorded in its
/// report, and is what solves it: without it that case fails and the other 53 are unchanged.
#[test]
fn the_plateau_restart_runs_where_it_helps_and_is_recorded() {
    let Some(sets) = datasets() else { return };
    let with = nist::solve_all(&sets, Method::LevenbergMarquardt, &nist::suite_options());
    let without_options = nlls::Options {
        geodesic_acceleration: false,
        ..nist::suite_options()
    };
    let without = nist::solve_all(&sets, Method::LevenbergMarquardt, &without_options);
    for (a, b) in with.iter().zip(&without) {
        let boxbod_1 = a.problem == "BoxBOD" && a.start == 1;
        if boxbod_1 {
            assert_eq!(a.events.len(), 2, "{:?}", a.events);
            assert!(a.events[0].contains("restarting from the start"));
            assert!(a.events[1].contains("keeping it"));
            assert!(a.lre >= 6.0 && b.lre < 1.0, "{} vs {}", a.lre, b.lre);
        } else {
            assert!(
                a.events.is_empty(),
                "{}/{}: {:?}",
                a.problem,
                a.start,
                a.events
            );
            assert_eq!(a.params, b.params, "{}/{}", a.problem, a.start);
        }
        assert!(b.events.is_empty());
    }
}
