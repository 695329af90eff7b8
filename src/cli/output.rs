//! What `nlls fit` prints: the human summary and the JSON object.

use super::fit::{Estimate, Outcome};
use super::init::{pose_json, vec_json};
use super::result::{self, FitKeys, Outliers};
use nalgebra::{Isometry3, Matrix3, Vector3};
use serde_json::{Value, json};

/// Standard errors in the problem's units.
#[derive(Debug, Clone, PartialEq)]
pub enum StdErrors {
    /// Pose: translation (m, in the target frame), rotation (degrees about the frame's own axes),
    /// and h_p (m) when estimated.
    Pose {
        /// Translation, metres.
        translation_m: [f64; 3],
        /// Rotation about the frame's x, y, z axes, degrees.
        rotation_deg: [f64; 3],
        /// Marker offset, metres.
        h_p_m: Option<[f64; 3]>,
    },
    /// Plane: the normal's tilt about two tangent axes (degrees) and the offset (m).
    Plane {
        /// Normal tilt, degrees.
        normal_deg: [f64; 2],
        /// Offset, metres.
        offset_m: f64,
    },
    /// Sphere: the centre's coordinates and the radius (m).
    Sphere {
        /// Centre, metres.
        center: [f64; 3],
        /// Radius, metres.
        radius: f64,
    },
    /// Pivot: the tip offset and the pivot point (m).
    Pivot {
        /// Tip in the hand frame, metres.
        h_p: [f64; 3],
        /// Pivot in the arm base frame, metres.
        arm_p: [f64; 3],
    },
}

/// The standard errors of an outcome, if its covariance exists.
pub fn std_errors(o: &Outcome) -> Option<StdErrors> {
    Some(std_errors_of(&o.estimate, o.solution.covariance.as_ref()?))
}

/// The standard errors in the problem's units of a tangent covariance at `estimate` (the
/// fit's, or one predicted by `nlls plan`).
pub fn std_errors_of(estimate: &Estimate, cov: &nlls::solvers::Covariance) -> StdErrors {
    let se = cov.std_errors();
    match *estimate {
        Estimate::Pose {
            pose,
            h_p_estimated,
            ..
        } => {
            // The tangent translation is in the pose's own frame (t' = t + R δt): rotate it.
            let r = pose.rotation.to_rotation_matrix();
            let c = Matrix3::from_fn(|i, j| cov.get(i, j));
            let world = r.matrix() * c * r.matrix().transpose();
            StdErrors::Pose {
                translation_m: [0, 1, 2].map(|i| world[(i, i)].max(0.0).sqrt()),
                rotation_deg: [3, 4, 5].map(|i| se[i].to_degrees()),
                h_p_m: h_p_estimated.then(|| [se[6], se[7], se[8]]),
            }
        }
        Estimate::Plane(_) => StdErrors::Plane {
            normal_deg: [se[0].to_degrees(), se[1].to_degrees()],
            offset_m: se[2],
        },
        Estimate::Sphere(_) => StdErrors::Sphere {
            center: [se[0], se[1], se[2]],
            radius: se[3],
        },
        Estimate::Pivot(_) => StdErrors::Pivot {
            h_p: [se[0], se[1], se[2]],
            arm_p: [se[3], se[4], se[5]],
        },
    }
}

/// The `std_errors` object of the JSON (null without a covariance).
pub fn std_errors_json(s: &Option<StdErrors>) -> Value {
    match s {
        None => Value::Null,
        Some(StdErrors::Pose {
            translation_m,
            rotation_deg,
            h_p_m,
        }) => {
            let mut v = json!({"translation_m": translation_m, "rotation_deg": rotation_deg});
            if let Some(h) = h_p_m {
                v["h_p_m"] = json!(h);
            }
            v
        }
        Some(StdErrors::Plane {
            normal_deg,
            offset_m,
        }) => json!({"normal_deg": normal_deg, "offset_m": offset_m}),
        Some(StdErrors::Sphere { center, radius }) => json!({"center": center, "radius": radius}),
        Some(StdErrors::Pivot { h_p, arm_p }) => json!({"h_p": h_p, "arm_p": arm_p}),
    }
}

/// The estimate with the format's truth-file keys (so it can be fed back with `--init`).
pub fn estimate_json(e: &Estimate) -> Value {
    match e {
        Estimate::Pose { key, pose, h_p, .. } => {
            let mut v = json!({});
            v[*key] = pose_json(pose);
            if let Some(h) = h_p {
                v["h_p"] = vec_json(h);
            }
            v
        }
        Estimate::Plane(p) => json!({"normal": vec_json(&p.normal), "offset": p.offset}),
        Estimate::Sphere(e) => json!({"center": vec_json(&e.center), "radius": e.radius}),
        Estimate::Pivot(e) => json!({"h_p": vec_json(&e.h_p), "arm_p": vec_json(&e.arm_p)}),
    }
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
        "std_errors": std_errors_json(&std_errors(o)),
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

fn mm(v: &Vector3<f64>) -> String {
    format!("[{:.4}, {:.4}, {:.4}] mm", v.x * 1e3, v.y * 1e3, v.z * 1e3)
}

fn pose_lines(key: &str, p: &Isometry3<f64>, out: &mut String) {
    let mut q = *p.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    let (roll, pitch, yaw) = p.rotation.euler_angles();
    out.push_str(&format!("{key}\n"));
    out.push_str(&format!(
        "  translation        {}\n",
        mm(&p.translation.vector)
    ));
    out.push_str(&format!(
        "  quaternion (wxyz)  [{:.9}, {:.9}, {:.9}, {:.9}]\n",
        q.w, q.i, q.j, q.k
    ));
    out.push_str(&format!(
        "  roll, pitch, yaw   [{:.6}, {:.6}, {:.6}] deg\n",
        roll.to_degrees(),
        pitch.to_degrees(),
        yaw.to_degrees()
    ));
    match p.rotation.axis_angle() {
        Some((axis, angle)) => out.push_str(&format!(
            "  axis, angle        [{:.6}, {:.6}, {:.6}], {:.6} deg\n",
            axis.x,
            axis.y,
            axis.z,
            angle.to_degrees()
        )),
        None => out.push_str("  axis, angle        (identity)\n"),
    }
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
    let se = std_errors(o);
    match &o.estimate {
        Estimate::Pose {
            key,
            pose,
            h_p,
            h_p_estimated,
        } => {
            pose_lines(key, pose, &mut out);
            if let Some(h) = h_p {
                out.push_str(&format!(
                    "h_p{}  {}\n",
                    if *h_p_estimated { "" } else { " (given)" },
                    mm(h)
                ));
            }
            if let Some(StdErrors::Pose {
                translation_m,
                rotation_deg,
                h_p_m,
            }) = &se
            {
                out.push_str(&format!(
                    "\nstandard errors\n  translation        {}\n",
                    mm(&Vector3::from(*translation_m))
                ));
                out.push_str(&format!(
                    "  rotation           [{:.6}, {:.6}, {:.6}] deg about the frame's x, y, z\n",
                    rotation_deg[0], rotation_deg[1], rotation_deg[2]
                ));
                if let Some(h) = h_p_m {
                    out.push_str(&format!(
                        "  h_p                {}\n",
                        mm(&Vector3::from(*h))
                    ));
                }
            }
        }
        Estimate::Plane(p) => {
            out.push_str(&format!(
                "plane n · p = d\n  normal             [{:.9}, {:.9}, {:.9}]\n  offset             {:.4} mm\n",
                p.normal.x,
                p.normal.y,
                p.normal.z,
                p.offset * 1e3
            ));
            if let Some(StdErrors::Plane {
                normal_deg,
                offset_m,
            }) = &se
            {
                out.push_str(&format!(
                    "\nstandard errors\n  normal             [{:.6}, {:.6}] deg (tilt about two in-plane axes)\n  offset             {:.4} mm\n",
                    normal_deg[0],
                    normal_deg[1],
                    offset_m * 1e3
                ));
            }
        }
        Estimate::Sphere(e) => {
            out.push_str(&format!(
                "sphere ‖p − c‖ = r\n  centre             {}\n  radius             {:.4} mm\n",
                mm(&e.center),
                e.radius * 1e3
            ));
            if let Some(StdErrors::Sphere { center, radius }) = &se {
                out.push_str(&format!(
                    "\nstandard errors\n  centre             {}\n  radius             {:.4} mm\n",
                    mm(&Vector3::from(*center)),
                    radius * 1e3
                ));
            }
        }
        Estimate::Pivot(e) => {
            out.push_str(&format!(
                "pivot armTh · h_p = arm_p\n  h_p (tip, hand)    {}\n  arm_p (pivot)      {}\n",
                mm(&e.h_p),
                mm(&e.arm_p)
            ));
            if let Some(StdErrors::Pivot { h_p, arm_p }) = &se {
                out.push_str(&format!(
                    "\nstandard errors\n  h_p                {}\n  arm_p              {}\n",
                    mm(&Vector3::from(*h_p)),
                    mm(&Vector3::from(*arm_p))
                ));
            }
        }
    }
    if se.is_none() {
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
