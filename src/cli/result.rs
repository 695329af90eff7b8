//! The result schema: the keys every `--json` object of `nlls fit`, `nlls plan` and
//! `nlls bench` shares, whatever the kind (`docs/result.schema.json` describes them).
//!
//! Each kind's writer builds its object and hands it to [`fit`] (`nlls fit`) or [`tagged`]
//! (`nlls plan`, `nlls bench`), which add the shared keys. A fit's shared keys:
//! - `schema_version`, `command` (`"fit"`), `problem`;
//! - `estimate`, `std_errors` and `covariance` (`{order, units, frame, matrix}` or `null`);
//! - `outliers`: the rows judged bad (`{unit, rows, sigmas, p_values, threshold_sigmas, test}`,
//!   or `null` when the test was not run);
//! - `rms`: `{value, units, components}`;
//! - `warnings`, `usable`, `termination`, `timings`;
//! - `extras`: what only this kind has, under one key.
//!
//! Keys that older releases wrote at the top level (`rms_px`, `outlier_rows`,
//! `flagged_corners`, `solve_seconds`, …) stay for one release and are marked deprecated in
//! the schema.

use nlls::solvers::{OUTLIER_FAMILY_RATE, OutlierTest, chi2_quantile};
use serde_json::{Value, json};

/// The version of the result schema the objects follow (`schema_version`).
pub const SCHEMA_VERSION: u32 = 1;

/// The rows a fit's outlier test flagged (the χ² test of [`nlls::solvers::outlier_test`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Outliers {
    /// What a row index counts: `"row"` (of the file), `"corner"`, `"observation"`, `"edge"`.
    pub unit: &'static str,
    /// The flagged rows, worst first.
    pub rows: Vec<usize>,
    /// Each flagged row's `√(‖r_i‖²/σ̂²)`.
    pub sigmas: Vec<f64>,
    /// Each flagged row's Bonferroni-adjusted p-value.
    pub p_values: Vec<f64>,
    /// The residuals per row (the test's degrees of freedom per row).
    pub row_size: usize,
    /// The rows tested.
    pub tested: usize,
    /// The test's noise estimate σ̂ per residual.
    pub sigma: f64,
    /// The units of `sigma`.
    pub sigma_units: &'static str,
    /// Whether each row's leverage was removed before the test (studentized rows).
    pub leverage_removed: bool,
    /// The `pull` object ([`pull`]), or `Value::Null` where it was not computed.
    pub pull: Value,
}

impl Outliers {
    /// The outcome of `test` on `tested` rows of `row_size` residuals (`unit`: what a row
    /// index counts), σ̂ in `sigma_units`; no pull.
    pub fn from_test(
        unit: &'static str,
        test: OutlierTest,
        (row_size, tested): (usize, usize),
        sigma_units: &'static str,
        leverage_removed: bool,
    ) -> Self {
        Self {
            unit,
            rows: test.rows,
            sigmas: test.sigmas,
            p_values: test.p_values,
            row_size,
            tested,
            sigma: test.sigma,
            sigma_units,
            leverage_removed,
            pull: Value::Null,
        }
    }

    /// The `outliers` object: rows with their size in σ, Bonferroni p-values and the threshold
    /// in the same σ, and how the test was run.
    pub fn json(&self) -> Value {
        let b = self.row_size.max(1);
        let m = self.tested.max(1) as f64;
        let threshold = chi2_quantile(b, OUTLIER_FAMILY_RATE / m).sqrt();
        json!({
            "unit": self.unit,
            "rows": self.rows,
            "sigmas": self.sigmas,
            "p_values": self.p_values,
            "threshold_sigmas": threshold,
            "pull": self.pull,
            "test": {
                "name": "chi2-bonferroni",
                "family_rate": OUTLIER_FAMILY_RATE,
                "row_size": b,
                "tested": self.tested,
                "sigma": self.sigma,
                "sigma_units": self.sigma_units,
                "leverage_removed": self.leverage_removed,
            },
        })
    }
}

/// The `pull` object: how far the flagged rows move the estimate (the full fit less the
/// refit without them), per tangent coordinate `order`, in its units and in standard errors.
pub fn pull(p: &nlls::solvers::Pull, order: &[String], warning_sigmas: f64) -> Value {
    json!({
        "order": order,
        "shift": p.shift,
        "shift_sigmas": p.shift_sigmas,
        "max_sigmas": p.max_sigmas().1,
        "warning_sigmas": warning_sigmas,
        "rows_left_out": p.rows.len(),
    })
}

/// The `rms` object: the fit error in `units`, and its parts when it has several.
pub fn rms(value: f64, units: &str, components: &[(&str, f64, &str)]) -> Value {
    json!({
        "value": value,
        "units": units,
        "components": components
            .iter()
            .map(|(name, value, units)| json!({"name": name, "value": value, "units": units}))
            .collect::<Vec<_>>(),
    })
}

/// The `covariance` object of an `n × n` row-major `matrix` over the named tangent
/// coordinates `order` (with their `units`), `frame` saying how they perturb the estimate.
pub fn covariance(order: &[String], units: &[&str], frame: &str, matrix: &[f64]) -> Value {
    let n = order.len();
    debug_assert_eq!(units.len(), n);
    debug_assert_eq!(matrix.len(), n * n);
    json!({
        "order": order,
        "units": units,
        "frame": frame,
        "matrix": matrix.chunks(n.max(1)).map(|r| r.to_vec()).collect::<Vec<_>>(),
    })
}

/// The units of covariance coordinates named `who.coordinate` (`camera1.fx`, `rig1.t.x`,
/// `h_T_c.rot.z`): px for the pinhole's four, m for a translation, rad for a rotation, 1 for
/// the rest (distortion).
pub fn coordinate_units(order: &[String]) -> Vec<&'static str> {
    order
        .iter()
        .map(|name| match name.split_once('.').map_or("", |(_, c)| c) {
            "fx" | "fy" | "cx" | "cy" => "px",
            c if c.starts_with("t.") => "m",
            c if c.starts_with("rot.") => "rad",
            _ => "1",
        })
        .collect()
}

/// The names of a pose's six tangent coordinates, `key.t.x … key.rot.z`, and their units.
pub fn pose_coordinates(key: &str) -> (Vec<String>, Vec<&'static str>) {
    let names = ["t.x", "t.y", "t.z", "rot.x", "rot.y", "rot.z"]
        .iter()
        .map(|c| format!("{key}.{c}"))
        .collect();
    (names, vec!["m", "m", "m", "rad", "rad", "rad"])
}

/// The `timings` object: load, solve and total wall time, and any finer split.
pub fn timings(load: f64, solve: f64, total: f64, more: &[(&str, f64)]) -> Value {
    let mut v = json!({"load_seconds": load, "solve_seconds": solve, "total_seconds": total});
    for (k, s) in more {
        v[*k] = json!(s);
    }
    v
}

/// A fit's shared keys, beside those its writer put in `object`.
pub struct FitKeys {
    /// The `covariance` object, or `Value::Null`.
    pub covariance: Value,
    /// The outlier test's outcome; `None` when it was not run.
    pub outliers: Option<Outliers>,
    /// The `rms` object.
    pub rms: Value,
    /// The `timings` object.
    pub timings: Value,
    /// Keys of `object` that only this kind has: copied under `extras`.
    pub extras: &'static [&'static str],
}

/// Adds the shared keys of a fit to its kind's `object`.
pub fn fit(mut object: Value, keys: FitKeys) -> Value {
    let extras: serde_json::Map<String, Value> = keys
        .extras
        .iter()
        .filter_map(|k| Some((k.to_string(), object.get(*k)?.clone())))
        .collect();
    object["schema_version"] = json!(SCHEMA_VERSION);
    object["command"] = json!("fit");
    object["covariance"] = keys.covariance;
    object["outliers"] = keys.outliers.map_or(Value::Null, |o| o.json());
    object["rms"] = keys.rms;
    object["timings"] = keys.timings;
    object["extras"] = Value::Object(extras);
    object
}

/// A kind new in this schema version: the shared keys as [`fit`] adds them, and its own
/// keys under `extras` only (the top-level copies the older kinds keep are their deprecated
/// names).
pub fn fit_extras_only(object: Value, keys: FitKeys) -> Value {
    let own = keys.extras;
    let mut v = fit(object, keys);
    if let Some(map) = v.as_object_mut() {
        for k in own {
            map.remove(*k);
        }
    }
    v
}

/// Sets the solve's keys every fit reports from its [`Report`](nlls::Report): the solver,
/// Jacobian, linear solver and loss used, the termination and whether the estimate is usable,
/// the iterations and the solver's events, the initial and final cost.
pub fn add_report(object: &mut Value, r: &nlls::Report) {
    object["solver"] = json!(r.solver);
    object["jacobian"] = json!(r.jacobian);
    object["linear_solver"] = json!(r.linear_solver);
    object["loss"] = json!(r.loss.to_string());
    object["termination"] = json!(r.termination.name());
    object["usable"] = json!(r.is_usable());
    object["iterations"] = json!(r.num_iterations());
    object["solver_events"] = json!(r.events.iter().map(|e| e.to_string()).collect::<Vec<_>>());
    object["initial_cost"] = json!(r.initial_cost);
    object["final_cost"] = json!(r.final_cost);
}

/// The summary's last lines, as every kind prints them: each warning, then the times.
pub fn summary_end(warnings: &[String], solve: f64, load: f64, total: f64) -> String {
    let mut s = String::new();
    for w in warnings {
        s += &format!("warning: {w}\n");
    }
    s += &format!("time: solve {solve:.4} s, reading {load:.4} s, total {total:.4} s\n");
    s
}

/// Adds the shared keys of `nlls plan` or `nlls bench` (`command`) to `object`.
pub fn tagged(mut object: Value, command: &str) -> Value {
    object["schema_version"] = json!(SCHEMA_VERSION);
    object["command"] = json!(command);
    if object.get("warnings").is_none() {
        object["warnings"] = json!([]);
    }
    object
}
