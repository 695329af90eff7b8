//! What `nlls fit` prints: the human summary and the JSON object.

use super::fit::{Estimate, Outcome};
use super::init::pose_json;
use super::result::{self, FitKeys, Outliers};
use nlls::problems::module::{Quantity, StdError};
use serde_json::{Value, json};

/// The `std_errors` object of the JSON (null without a covariance): each [`StdError`] under
/// its key, a number or a list.
pub fn std_errors_json(s: Option<&[StdError]>) -> Value {
    let Some(s) = s else {
        return Value::Null;
    };
    let mut v = json!({});
    for e in s {
        v[e.key] = if e.scalar {
            json!(e.values[0])
        } else {
            json!(e.values)
        };
    }
    v
}

/// A quantity as JSON: a pose as `{"t", "q_wxyz"}`, a vector as a list, a number.
pub fn quantity_json(q: &Quantity) -> Value {
    match q {
        Quantity::Pose(p) => pose_json(p),
        Quantity::Vector(v) => json!(v),
        Quantity::Scalar(x) => json!(x),
    }
}

/// The estimate with the format's truth-file keys (so it can be fed back with `--init`).
pub fn estimate_json(e: &Estimate) -> Value {
    let mut v = json!({});
    for (key, q) in &e.values {
        v[*key] = quantity_json(q);
    }
    v
}

/// The `outliers` object's content of a dense fit.
pub fn outliers(o: &Outcome) -> Outliers {
    Outliers {
        pull: o.pull.as_ref().map_or(Value::Null, |p| {
            result::pull(
                p,
                &o.estimate.tangent_coordinates().0,
                super::fit::PULL_WARNING_SIGMAS,
            )
        }),
        ..Outliers::from_test(
            "row",
            o.solution.outlier_test(),
            (o.solution.block_sizes.get(0), o.solution.block_norms.len()),
            if o.weighted { "sigma" } else { "m" },
            o.solution.studentized_norms.is_some(),
        )
    }
}

/// The `--json` object.
pub fn json(o: &Outcome, total_seconds: f64) -> Value {
    let r = &o.solution.report;
    let units = if o.weighted { "sigma" } else { "m" };
    let covariance = o.solution.covariance.as_ref().map_or(Value::Null, |c| {
        let (order, u, frame) = o.estimate.tangent_coordinates();
        result::covariance(&order, &u, frame, &c.matrix)
    });
    let keys = FitKeys {
        covariance,
        outliers: Some(outliers(o)),
        rms: result::rms(o.solution.rms_block_norm(), units, &[]),
        timings: result::timings(o.load_seconds, o.solve_seconds, total_seconds, &[]),
        extras: &["max_residual"],
    };
    let mut object = json!({
        "problem": o.problem,
        "n": o.n,
        "rms_residual": o.solution.rms_block_norm(),
        "max_residual": o.solution.block_norms.iter().copied().fold(0.0, f64::max),
        "residual_units": if o.weighted { "sigma" } else { "m" },
        "solve_seconds": o.solve_seconds,
        "load_seconds": o.load_seconds,
        "total_seconds": total_seconds,
        "estimate": estimate_json(&o.estimate),
        "std_errors": std_errors_json(o.estimate.std_errors.as_deref()),
        "outlier_rows": o.solution.outlier_rows(),
        "outlier_test": {
            "family_rate": nlls::solvers::OUTLIER_FAMILY_RATE,
            "sigma": o.solution.outlier_test().sigma,
            "leverage_removed": o.solution.studentized_norms.is_some(),
        },
        "warnings": o.warnings,
    });
    result::add_report(&mut object, r);
    result::fit(object, keys)
}

/// The human-readable summary (stdout).
pub fn human(o: &Outcome, total_seconds: f64) -> String {
    let r = &o.solution.report;
    let mut out = format!(
        "{}: {} rows, {}, {} Jacobian, {} linear solver{}\n\n",
        o.problem,
        o.n,
        r.solver,
        r.jacobian,
        r.linear_solver,
        match r.loss {
            nlls::Loss::Trivial => String::new(),
            loss => format!(", loss {loss}"),
        }
    );
    out.push_str(&o.estimate.summary);
    if o.estimate.std_errors.is_none() {
        out.push_str(
            "\nstandard errors    unavailable (the data do not determine every unknown)\n",
        );
    }
    let norms = &o.solution.block_norms;
    let (imax, max) = norms
        .iter()
        .enumerate()
        .fold((0, 0.0), |a, (i, &v)| if v > a.1 { (i, v) } else { a });
    out.push_str(&if o.weighted {
        format!(
            "\nrow residual       RMS {:.3} σ, max {:.3} σ (row {imax}; each row over its sigma)\n",
            o.solution.rms_block_norm(),
            max
        )
    } else {
        format!(
            "\nrow residual       RMS {:.4} mm, max {:.4} mm (row {imax})\n",
            o.solution.rms_block_norm() * 1e3,
            max * 1e3
        )
    });
    let test = o.solution.outlier_test();
    let shown: Vec<String> = test
        .rows
        .iter()
        .zip(&test.sigmas)
        .take(20)
        .map(|(i, z)| format!("{i} ({z:.1}σ)"))
        .collect();
    out.push_str(&format!(
        "outlier rows       {}{}{} (χ² test{}, {} % false alarms per file)\n",
        test.rows.len(),
        if test.rows.is_empty() { "" } else { ": " },
        shown.join(", ") + if test.rows.len() > 20 { ", ..." } else { "" },
        if o.solution.studentized_norms.is_some() {
            " with leverage removed"
        } else {
            ""
        },
        100.0 * test.family_rate
    ));
    out.push_str(&format!(
        "termination        {} ({}), {} iterations, cost {:.6e} -> {:.6e}\n",
        r.termination,
        if r.is_usable() {
            "usable"
        } else {
            "not usable"
        },
        r.num_iterations(),
        r.initial_cost,
        r.final_cost
    ));
    out.push_str(&format!(
        "time               load {:.6} s, solve {:.6} s, total {:.6} s\n",
        o.load_seconds, o.solve_seconds, total_seconds
    ));
    for w in &o.warnings {
        out.push_str(&format!("warning: {w}\n"));
    }
    out
}
