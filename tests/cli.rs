//! The `nlls` binary on files: exit codes, the JSON object, `--init` round trips, reports
//! whose SVGs parse as XML, one-line errors for bad files.

use nlls::problems::hand_eye::HandEye;
use nlls::problems::pivot::Pivot;
use nlls::problems::plane::Plane;
use nlls::problems::registration::Registration;
use nlls::problems::sphere::Sphere;
use nlls::problems::synth::{self, Spec};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn nlls(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nlls"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nlls-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_hand_eye(
    path: &Path,
    seed: u64,
    n: usize,
) -> synth::Synthetic<nlls::problems::hand_eye::HandEye, nlls::problems::hand_eye::HandEyeEstimate>
{
    // The generator's poses and points, written in the exchange format.
    let s = HandEye::synthetic(seed, Spec::new(n));
    let mut text = String::from("tx,ty,tz,qw,qx,qy,qz,cx,cy,cz\n");
    for (a, c) in s.data.arm_poses().iter().zip(s.data.camera_points()) {
        let q = a.rotation.quaternion();
        let t = a.translation.vector;
        text += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k, c[0], c[1], c[2]
        );
    }
    std::fs::write(path, text).unwrap();
    s
}

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    assert_eq!(
        text.trim().lines().count(),
        1,
        "exactly one JSON line: {text}"
    );
    serde_json::from_str(&text).unwrap()
}

#[test]
fn hand_eye_v2_json_has_every_key_and_round_trips_through_init() {
    let dir = temp_dir("he");
    let csv = dir.join("he.csv");
    let s = write_hand_eye(&csv, 7, 300);
    let v = json_of(&nlls(&["fit", "hand-eye", csv.to_str().unwrap(), "--json"]));
    for key in [
        "problem",
        "n",
        "solver",
        "jacobian",
        "termination",
        "usable",
        "iterations",
        "initial_cost",
        "final_cost",
        "rms_residual",
        "solve_seconds",
        "load_seconds",
        "total_seconds",
        "estimate",
        "std_errors",
        "outlier_rows",
        "warnings",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["problem"], "hand-eye-v2");
    assert_eq!(v["n"], 300);
    assert_eq!(v["usable"], true);
    let hp: Vec<f64> = serde_json::from_value(v["estimate"]["h_p"].clone()).unwrap();
    for k in 0..3 {
        assert!(
            (hp[k] - s.truth.h_p[k]).abs() < 1e-3,
            "{hp:?} vs {:?}",
            s.truth.h_p
        );
    }
    assert_eq!(
        v["estimate"]["c_T_arm"]["q_wxyz"].as_array().unwrap().len(),
        4
    );
    assert_eq!(v["std_errors"]["h_p_m"].as_array().unwrap().len(), 3);
    // Feeding the estimate back as --init starts at the minimum.
    let init = dir.join("init.json");
    std::fs::write(&init, v["estimate"].to_string()).unwrap();
    let w = json_of(&nlls(&[
        "fit",
        "hand-eye",
        csv.to_str().unwrap(),
        "--json",
        "--init",
        init.to_str().unwrap(),
    ]));
    let (a, b) = (
        v["final_cost"].as_f64().unwrap(),
        w["final_cost"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-9 * a, "{a} vs {b}");
    assert!((w["initial_cost"].as_f64().unwrap() - a).abs() <= 1e-9 * a);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_module_and_option_runs() {
    let dir = temp_dir("all");
    let he = dir.join("he.csv");
    let s = write_hand_eye(&he, 8, 200);
    let hp = format!("{},{},{}", s.truth.h_p.x, s.truth.h_p.y, s.truth.h_p.z);
    let v = json_of(&nlls(&[
        "fit",
        "hand-eye",
        he.to_str().unwrap(),
        "--marker",
        &hp,
        "--json",
        "--solver",
        "gn",
        "--jacobian",
        "autodiff",
        "--linear-solver",
        "cholesky",
    ]));
    assert_eq!(v["problem"], "hand-eye-v1");
    assert_eq!(v["solver"], "gauss-newton");
    assert_eq!(v["jacobian"], "autodiff");
    assert_eq!(v["linear_solver"], "cholesky");
    let reg = Registration::synthetic(3, Spec::new(100));
    let mut text = String::from("ax,ay,az,bx,by,bz\n");
    for (a, b) in reg.data.a().iter().zip(reg.data.b()) {
        text += &format!("{},{},{},{},{},{}\n", a[0], a[1], a[2], b[0], b[1], b[2]);
    }
    let rc = dir.join("reg.csv");
    std::fs::write(&rc, text).unwrap();
    let v = json_of(&nlls(&[
        "fit",
        "registration",
        rc.to_str().unwrap(),
        "--json",
        "--loss",
        "huber:0.01",
        "--jacobian",
        "numeric",
        "--damping",
        "running-max",
    ]));
    assert_eq!(v["problem"], "registration");
    assert_eq!(v["solver_events"], serde_json::json!([]));
    assert!(v["estimate"]["a_T_b"]["t"].is_array());
    let pl = Plane::synthetic(4, Spec::new(100).with_outliers(0.1));
    let mut text = String::from("x,y,z\n");
    for p in pl.data.points() {
        text += &format!("{},{},{}\n", p[0], p[1], p[2]);
    }
    let pc = dir.join("plane.csv");
    std::fs::write(&pc, text).unwrap();
    let report = dir.join("report");
    let out = nlls(&[
        "fit",
        "plane",
        pc.to_str().unwrap(),
        "--loss",
        "cauchy:0.002",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let human = String::from_utf8(out.stdout).unwrap();
    assert!(
        human.contains("normal") && human.contains("outlier rows") && human.contains("termination"),
        "{human}"
    );
    // Human output on stdout, the iteration log on stderr.
    assert!(String::from_utf8_lossy(&out.stderr).contains("iter"));
    for svg in ["cost.svg", "residual_histogram.svg", "residuals_by_row.svg"] {
        let text = std::fs::read_to_string(report.join(svg)).unwrap();
        roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{svg} is not XML: {e}"));
    }
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(doc["row_residuals"].as_array().unwrap().len(), 100);
    assert!(!doc["iteration_records"].as_array().unwrap().is_empty());
    let html = std::fs::read_to_string(report.join("report.html")).unwrap();
    assert!(html.contains("cost.svg") && html.contains("</html>"));
    // The flagged rows are the generator's outliers.
    let flagged: Vec<usize> = serde_json::from_value(doc["outlier_rows"].clone()).unwrap();
    for r in &pl.outlier_rows {
        assert!(flagged.contains(r), "outlier {r} not flagged: {flagged:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_files_get_one_line_errors_and_exit_2() {
    let dir = temp_dir("bad");
    let cases: [(&str, &[u8], &str); 11] = [
        ("empty.csv", b"", "empty"),
        ("header.csv", b"x,y,z\n", "no data rows"),
        ("cols.csv", b"x,y\n1,2\n", ":1: missing column"),
        ("extra.csv", b"x,y,z,w\n1,2,3,4\n", ":1: unexpected column"),
        ("short.csv", b"x,y,z\n1,2,3\n1,2\n", ":3:"),
        (
            "text.csv",
            b"x,y,z\n1,2,3\n1,abc,3\n",
            ":3: column y: not a number",
        ),
        (
            "nan.csv",
            b"x,y,z\n1,2,3\nNaN,2,3\n",
            ":3: column x: not finite",
        ),
        (
            "inf.csv",
            b"x,y,z\n1,2,3\n1,inf,3\n",
            ":3: column y: not finite",
        ),
        (
            "huge.csv",
            b"x,y,z\n1,2,3\n1,2,-1e300\n",
            ":3: column z: -1e300 is too large",
        ),
        (
            "garbage.csv",
            b"\x00\xff\xfe\x01\x02\n\x89PNG\r\n",
            "missing column",
        ),
        ("quote.csv", b"x,y,z\n\"1,2,3\n", ":2:"),
    ];
    for (name, bytes, expect) in cases {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        let out = nlls(&["fit", "plane", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(out.stdout.is_empty(), "{name}: stdout not empty");
        assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
        assert!(err.contains(name) && err.contains(expect), "{name}: {err}");
    }
    let out = nlls(&["fit", "plane", dir.join("missing.csv").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let good = dir.join("good.csv");
    std::fs::write(&good, "x,y,z\n0,0,0\n1,0,0\n0,1,0\n1,1,0.001\n").unwrap();
    let out = nlls(&[
        "fit",
        "plane",
        good.to_str().unwrap(),
        "--damping",
        "minpack",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("running-max"));
    let q = dir.join("q.csv");
    std::fs::write(
        &q,
        "tx,ty,tz,qw,qx,qy,qz,cx,cy,cz\n0,0,0,1,0,0,0,1,2,3\n0,0,0,0.5,0,0,0,1,2,3\n",
    )
    .unwrap();
    let out = nlls(&["fit", "hand-eye", q.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("q.csv:3: quaternion"));
    // Bad starting guesses are bad input too, and their errors name the init file.
    let he = dir.join("he.csv");
    write_hand_eye(&he, 4, 50);
    for (init, expect) in [
        (
            r#"{"c_T_arm": {"t": [1e300, 0, 0], "q_wxyz": [1, 0, 0, 0]}}"#,
            "init.json: c_T_arm: 1e300 is beyond",
        ),
        (
            r#"{"c_T_arm": {"t": [0, 0, 0], "q_wxyz": [0, 0, 0, 0]}}"#,
            "init.json: c_T_arm: the quaternion norm is 0",
        ),
        (r#"{"c_T_arm": 3}"#, "init.json:1: invalid type"),
    ] {
        let i = dir.join("init.json");
        std::fs::write(&i, init).unwrap();
        let out = nlls(&[
            "fit",
            "hand-eye",
            he.to_str().unwrap(),
            "--init",
            i.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{init}: {err}");
        assert!(
            out.stdout.is_empty() && err.contains(expect),
            "{init}: {err}"
        );
    }
    // A file that parses but cannot determine a plane: solve failure, exit 1.
    let c = dir.join("collinear.csv");
    std::fs::write(&c, "x,y,z\n1,2,3\n2,4,6\n3,6,9\n").unwrap();
    let out = nlls(&["fit", "plane", c.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// One row a hundred metres off among a thousand with millimetre noise: plain least squares
/// follows it, and the output says so; a robust loss at the suggested scale does not.
#[test]
fn a_dominating_outlier_is_warned_about() {
    let dir = temp_dir("outlier");
    let p = dir.join("he.csv");
    let s = write_hand_eye(&p, 9, 1000);
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<String> = lines[6].split(',').map(String::from).collect();
    fields[8] = "100".into();
    lines[6] = fields.join(",");
    std::fs::write(&p, lines.join("\n")).unwrap();
    let file = p.to_str().unwrap();
    let plain = json_of(&nlls(&["fit", "hand-eye", file, "--json"]));
    let warnings = plain["warnings"].as_array().unwrap();
    let warning = warnings
        .iter()
        .filter_map(Value::as_str)
        .find(|w| w.contains("of the squared residuals and pull"))
        .unwrap_or_else(|| panic!("no outlier warning: {warnings:?}"));
    assert_eq!(plain["outlier_rows"][0], 5);
    let scale = warning
        .split("--loss ")
        .nth(1)
        .and_then(|w| w.split(')').next())
        .unwrap();
    let robust = json_of(&nlls(&["fit", "hand-eye", file, "--json", "--loss", scale]));
    // Huber at that scale still leans on the 100 m row: the only warning left is its pull,
    // and the redescending loss it suggests has none.
    let left = robust["warnings"].as_array().unwrap();
    assert!(
        left.iter()
            .all(|w| w.as_str().unwrap().contains("pull the estimate under")),
        "{left:?}"
    );
    let cauchy = scale.replace("huber", "cauchy");
    let redescending = json_of(&nlls(&[
        "fit", "hand-eye", file, "--json", "--loss", &cauchy,
    ]));
    assert!(
        redescending["warnings"].as_array().unwrap().is_empty(),
        "{}",
        redescending["warnings"]
    );
    assert!(redescending["outliers"]["pull"].is_null());
    assert_eq!(plain["loss"], "none");
    let a: f64 = scale.strip_prefix("huber:").unwrap().parse().unwrap();
    assert_eq!(robust["loss"], format!("huber:{a}"));
    let t = |v: &Value| -> Vec<f64> {
        v["estimate"]["c_T_arm"]["t"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let truth = s.truth.c_t_arm.translation.vector;
    let error = |v: &Value| {
        let e = t(v);
        ((e[0] - truth.x).powi(2) + (e[1] - truth.y).powi(2) + (e[2] - truth.z).powi(2)).sqrt()
    };
    // The plain fit is off by far more than the noise; the robust one within a few mm.
    assert!(error(&plain) > 0.01, "plain error {}", error(&plain));
    assert!(error(&robust) < 0.003, "robust error {}", error(&robust));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn demo_runs_every_module() {
    let out = nlls(&[]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for m in [
        "MoveIt",
        "registration",
        "hand-eye ver.1",
        "hand-eye ver.2",
        "plane",
        "sphere",
        "pivot",
        "NIST",
    ] {
        assert!(text.contains(m), "{m} missing from the demo:\n{text}");
    }
}

#[test]
fn nist_json_has_the_documented_shape() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/nist");
    let v = json_of(&nlls(&["nist", dir.to_str().unwrap(), "--json"]));
    assert_eq!(v["cases"].as_array().unwrap().len(), 54);
    assert_eq!(v["summary"]["lre6"], 54);
    let c = &v["cases"][0];
    for key in ["problem", "start", "params", "lre", "iterations", "rss"] {
        assert!(c.get(key).is_some(), "{key}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
    /// Any damage to a good file (bytes overwritten, inserted or cut, the end lost) gives
    /// either a fit (exit 0, one JSON line), a fit marked unusable (exit 1, one JSON line with
    /// `"usable": false`, one error line) or one error line on stderr with exit 1 or 2 and
    /// nothing on stdout: never a panic.
    #[test]
    fn damaged_files_never_panic(
        kind in 0usize..4,
        edits in proptest::collection::vec((0.0f64..1.0, proptest::prelude::any::<u8>(), 0usize..3), 1..6),
        keep in 0.2f64..1.0,
    ) {
        let dir = temp_dir(&format!("damage-{kind}"));
        let good = dir.join("good.csv");
        let kind = ["hand-eye", "registration", "plane", "hand-eye-poses"][kind];
        match kind {
            "hand-eye-poses" => {
                write_poses(&good, nlls::problems::hand_eye_poses::Setup::EyeInHand, 30, 2);
            }
            "hand-eye" => {
                write_hand_eye(&good, 2, 40);
            }
            "registration" => {
                let s = Registration::synthetic(2, Spec::new(40));
                let mut t = String::from("ax,ay,az,bx,by,bz\n");
                for (a, b) in s.data.a().iter().zip(s.data.b()) {
                    t += &format!("{:?},{:?},{:?},{:?},{:?},{:?}\n", a[0], a[1], a[2], b[0], b[1], b[2]);
                }
                std::fs::write(&good, t).unwrap();
            }
            _ => {
                let s = Plane::synthetic(2, Spec::new(40));
                let mut t = String::from("x,y,z\n");
                for p in s.data.points() {
                    t += &format!("{:?},{:?},{:?}\n", p[0], p[1], p[2]);
                }
                std::fs::write(&good, t).unwrap();
            }
        }
        let mut bytes = std::fs::read(&good).unwrap();
        for (at, byte, how) in edits {
            let i = ((at * bytes.len() as f64) as usize).min(bytes.len() - 1);
            match how {
                0 => bytes[i] = byte,
                1 => bytes.insert(i, byte),
                _ => {
                    bytes.remove(i);
                }
            }
        }
        bytes.truncate((keep * bytes.len() as f64) as usize + 1);
        let bad = dir.join("bad.csv");
        std::fs::write(&bad, &bytes).unwrap();
        let out = nlls(&["fit", kind, bad.to_str().unwrap(), "--json", "--setup", "eye-in-hand"]
            [..if kind == "hand-eye-poses" { 6 } else { 4 }]);
        std::fs::remove_dir_all(&dir).ok();
        let err = String::from_utf8_lossy(&out.stderr);
        proptest::prop_assert!(!err.contains("panicked"), "{}", err);
        match out.status.code() {
            Some(0) => proptest::prop_assert_eq!(String::from_utf8_lossy(&out.stdout).trim().lines().count(), 1),
            // A solve that ran but did not converge prints its estimate marked unusable
            // (`"usable": false`, "the estimate above is not usable" on stderr), exit 1.
            Some(1) if !out.stdout.is_empty() => {
                let text = String::from_utf8_lossy(&out.stdout);
                proptest::prop_assert_eq!(text.trim().lines().count(), 1);
                let v: Value = serde_json::from_str(text.trim()).unwrap();
                proptest::prop_assert_eq!(&v["usable"], &Value::Bool(false));
                proptest::prop_assert_eq!(err.trim().lines().count(), 1, "{}", err);
            }
            Some(1 | 2) => {
                proptest::prop_assert!(out.stdout.is_empty());
                proptest::prop_assert_eq!(err.trim().lines().count(), 1, "{}", err);
            }
            code => proptest::prop_assert!(false, "exit {:?}: {}", code, err),
        }
    }
}

/// `-` reads the measurements from standard input; errors name it `<stdin>`.
#[test]
fn standard_input_is_read_for_a_dash() {
    use std::io::Write;
    let run = |text: &str, extra: &[&str]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_nlls"))
            .args(["fit", "plane", "-", "--json"])
            .args(extra)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // A refused run may exit before reading: a broken pipe is fine then.
        let _ = child.stdin.take().unwrap().write_all(text.as_bytes());
        child.wait_with_output().unwrap()
    };
    let mut text = String::from("x,y,z\n");
    for i in 0..50 {
        let (u, v) = ((i % 7) as f64, (i / 7) as f64);
        text += &format!("{u},{v},{}\n", 0.5 * u - 0.25 * v + 2.0);
    }
    let v = json_of(&run(&text, &[]));
    assert_eq!(v["n"], 50);
    let n: Vec<f64> = (0..3)
        .map(|k| v["estimate"]["normal"][k].as_f64().unwrap())
        .collect();
    // The plane z = 0.5 x − 0.25 y + 2: normal ∝ (0.5, −0.25, −1), exactly.
    let len = (0.5f64 * 0.5 + 0.25 * 0.25 + 1.0).sqrt();
    let dot = (0.5 * n[0] - 0.25 * n[1] - n[2]) / len;
    assert!((dot.abs() - 1.0).abs() < 1e-12, "{n:?}");
    let bad = run("x,y,z\n1,2\n", &[]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("<stdin>:2: 2 fields"));
    let repeat = run(&text, &["--repeat", "3"]);
    assert_eq!(repeat.status.code(), Some(2));
}

#[test]
fn bal_fit_writes_json_report_and_a_bal_file_that_reads_back() {
    use nlls::problems::bundle_adjustment::BalProblem;
    let dir = temp_dir("bal");
    let (truth, start) = BalProblem::synthetic(8, 300, 4, 0.5, 11);
    let file = dir.join("scene.txt");
    start.write(&file).unwrap();
    let out_bal = dir.join("solved.txt");
    let report = dir.join("report");
    let out = nlls(&[
        "fit",
        "bal",
        file.to_str().unwrap(),
        "--json",
        "--write-bal",
        out_bal.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let j = json_of(&out);
    for key in [
        "cameras",
        "points",
        "observations",
        "iterations",
        "initial_cost",
        "final_cost",
        "rms_px",
        "timings",
        "termination",
        "outlier_observations",
        "warnings",
        "linear_solver",
    ] {
        assert!(j.get(key).is_some(), "no {key:?} in {j}");
    }
    assert_eq!(j["cameras"], 8);
    assert_eq!(j["observations"], 1200);
    assert_eq!(j["usable"], true);
    let final_cost = j["final_cost"].as_f64().unwrap();
    assert!(final_cost < truth.cost().unwrap());
    for key in [
        "jacobian_s",
        "linear_solver_s",
        "residual_s",
        "other_s",
        "build_s",
    ] {
        assert!(j["timings"][key].as_f64().unwrap() >= 0.0);
    }
    // The written file holds the solution: its cost is the reported final cost.
    let solved = BalProblem::read(&out_bal).unwrap();
    assert!((solved.cost().unwrap() / final_cost - 1.0).abs() < 1e-12);
    assert_eq!(solved.observations, start.observations);
    for name in ["report.json", "cost.svg", "residual_histogram.svg"] {
        assert!(report.join(name).exists(), "{name}");
    }
    // The human output names the problem's sizes and the pixel error.
    let out = nlls(&["fit", "bal", file.to_str().unwrap(), "--quiet"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("8 cameras, 300 points, 1200 observations"),
        "{text}"
    );
    assert!(text.contains("RMS reprojection error"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bal_bad_input_exits_2_with_the_line() {
    let dir = temp_dir("bal-bad");
    let file = dir.join("short.txt");
    std::fs::write(&file, "2 1 2\n0 0 1.0 2.0\n1 0 3.0\n").unwrap();
    let out = nlls(&["fit", "bal", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains(&format!("{}:3: observation 2 of 2", file.display())),
        "{err}"
    );
    // Options that do not apply.
    let good = dir.join("good.txt");
    let (_, start) = nlls::problems::bundle_adjustment::BalProblem::synthetic(4, 20, 3, 0.5, 1);
    start.write(&good).unwrap();
    for args in [vec!["--linear-solver", "qr"], vec!["--marker", "0,0,0"]] {
        let mut all = vec!["fit", "bal", good.to_str().unwrap()];
        all.extend(args.iter());
        let out = nlls(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
    }
    let csv = dir.join("plane.csv");
    std::fs::write(&csv, "x,y,z\n0,0,0\n1,0,0\n0,1,0\n1,1,0.001\n").unwrap();
    let out = nlls(&[
        "fit",
        "plane",
        csv.to_str().unwrap(),
        "--write-bal",
        "x.txt",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = nlls(&[
        "fit",
        "plane",
        csv.to_str().unwrap(),
        "--linear-solver",
        "sparse-schur",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A generated calibration set in the `camera` format.
fn write_camera(path: &Path, views: usize, seed: u64) -> nlls::problems::camera::CameraTruth {
    let (data, truth) =
        nlls::problems::camera::CameraData::synthetic_with_truth(views, [9, 6], 0.2, seed);
    let mut text = String::from("view,x,y,z,u,v\n");
    for c in data.corners() {
        text += &format!(
            "{},{:?},{:?},{:?},{:?},{:?}\n",
            data.view_ids()[c.view],
            c.t_p[0],
            c.t_p[1],
            c.t_p[2],
            c.uv[0],
            c.uv[1]
        );
    }
    std::fs::write(path, text).unwrap();
    truth
}

/// A generated stereo rig in the `rig` format (`instant,camera,x,y,z,u,v`); returns camera 1's
/// true pose in the rig.
fn write_rig(path: &Path, instants: usize, seed: u64) -> nalgebra::Isometry3<f64> {
    use nlls::problems::camera::{Camera, CameraModel};
    let cam = |fx: f64| Camera::pinhole(CameraModel::OpenCv, fx, fx, 640.0, 512.0);
    let rig = [
        nalgebra::Isometry3::identity(),
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(0.12, 0.0, 0.004),
            nalgebra::UnitQuaternion::from_euler_angles(0.0, -0.04, 0.01),
        ),
    ];
    let (data, _) = nlls::problems::rig::RigData::synthetic(
        &[cam(1000.0), cam(1080.0)],
        &rig,
        instants,
        0.3,
        seed,
    );
    let mut text = String::from("instant,camera,x,y,z,u,v\n");
    for c in data.corners() {
        text += &format!(
            "{},{},{:?},{:?},{:?},{:?},{:?}\n",
            data.instant_ids()[c.instant],
            c.camera,
            c.t_p[0],
            c.t_p[1],
            c.t_p[2],
            c.uv[0],
            c.uv[1]
        );
    }
    std::fs::write(path, text).unwrap();
    rig[1]
}

/// A generated hand-eye-from-corners set: `STEM.corners.csv` and `STEM.poses.csv`; returns
/// the truth.
fn write_hand_eye_corners(
    stem: &Path,
    setup: nlls::problems::hand_eye_poses::Setup,
    seed: u64,
) -> nlls::problems::hand_eye_corners::CornersTruth {
    let (data, truth) = nlls::problems::hand_eye_corners::HandEyeCorners::synthetic(
        setup,
        20,
        0.3,
        (1e-4, 0.02f64.to_radians()),
        seed,
    );
    let mut corners = String::from("view,x,y,z,u,v\n");
    let c = data.rig();
    for k in c.corners() {
        corners += &format!(
            "{},{:?},{:?},{:?},{:?},{:?}\n",
            c.instant_ids()[k.instant],
            k.t_p[0],
            k.t_p[1],
            k.t_p[2],
            k.uv[0],
            k.uv[1]
        );
    }
    std::fs::write(stem.with_extension("corners.csv"), corners).unwrap();
    let mut poses = String::from("instant,tx,ty,tz,qw,qx,qy,qz\n");
    for (i, a) in data.arm_poses().iter().enumerate() {
        let (t, q) = (a.translation.vector, a.rotation.quaternion());
        poses += &format!(
            "{i},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k
        );
    }
    std::fs::write(stem.with_extension("poses.csv"), poses).unwrap();
    truth
}

#[test]
fn hand_eye_corners_fit_names_its_poses_as_hand_eye_poses_does() {
    use nlls::problems::hand_eye_poses::Setup;
    let dir = temp_dir("hec");
    let stem = dir.join("hec");
    let truth = write_hand_eye_corners(&stem, Setup::EyeInHand, 3);
    let corners = stem.with_extension("corners.csv");
    let poses = stem.with_extension("poses.csv");
    let (c, p) = (corners.to_str().unwrap(), poses.to_str().unwrap());
    let words = [
        "fit",
        "hand-eye-corners",
        c,
        "--arm-poses",
        p,
        "--setup",
        "eye-in-hand",
    ];
    let out = nlls(&[&words[..], &["--arm-noise", "0.0001,0.02", "--json"]].concat());
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["problem"], "hand-eye-corners");
    assert_eq!(v["estimate"]["setup"], "eye-in-hand");
    assert_eq!(v["estimate"]["camera"]["model"], "opencv");
    let t = &v["estimate"]["h_T_c"]["t"];
    let se = &v["std_errors"]["h_T_c"]["t"];
    for a in 0..3 {
        let (e, s) = (t[a].as_f64().unwrap(), se[a].as_f64().unwrap());
        let want = truth.estimate[0].translation.vector[a];
        assert!((e - want).abs() < 4.0 * s, "axis {a}: {e} vs {want} ± {s}");
    }
    assert!(
        v["extras"]["convention"][0]
            .as_str()
            .unwrap()
            .contains("h_T_c")
    );
    assert_eq!(v["covariance"]["order"][9], "h_T_c.t.x");
    // Without --arm-poses, or --setup: refused before reading.
    let out = nlls(&["fit", "hand-eye-corners", c, "--setup", "eye-in-hand"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--arm-poses"));
    let out = nlls(&["fit", "hand-eye-corners", c, "--arm-poses", p]);
    assert_eq!(out.status.code(), Some(2));
    // An arm pose for an instant the corners do not have: the poses file and its line.
    let mut text = std::fs::read_to_string(&poses).unwrap();
    text += "99,0.5,0,0.4,1,0,0,0\n";
    std::fs::write(&poses, text).unwrap();
    let out = nlls(&words);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("poses.csv:22") && e.contains("instant 99"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn rig_fit_writes_the_rig_and_refuses_a_camera_without_a_model() {
    let dir = temp_dir("rig");
    let file = dir.join("rig.csv");
    let truth = write_rig(&file, 15, 2);
    let f = file.to_str().unwrap();
    let out = nlls(&[
        "fit",
        "rig",
        f,
        "--model",
        "0=opencv,1=opencv",
        "--fix",
        "k3",
        "--json",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["problem"], "rig");
    let cameras = v["estimate"]["cameras"].as_array().unwrap();
    assert_eq!(cameras.len(), 2);
    assert_eq!(cameras[1]["model"], "opencv");
    assert_eq!(cameras[1]["k3"].as_f64(), Some(0.0));
    let t = &v["estimate"]["rig"][1]["t"];
    let se = &v["std_errors"]["rig"][1]["translation_m"];
    for a in 0..3 {
        let (e, s) = (t[a].as_f64().unwrap(), se[a].as_f64().unwrap());
        let want = truth.translation.vector[a];
        assert!((e - want).abs() < 4.0 * s, "axis {a}: {e} vs {want} ± {s}");
    }
    assert_eq!(
        v["estimate"]["rig"][0]["q_wxyz"],
        serde_json::json!([1.0, 0.0, 0.0, 0.0])
    );
    assert_eq!(v["estimate"]["rig_T_t"].as_array().unwrap().len(), 15);
    assert_eq!(v["rms"]["components"].as_array().unwrap().len(), 2);
    assert_eq!(v["extras"]["fixed"], serde_json::json!(["k3"]));
    // Human output names camera 0 as the rig's frame.
    let out = nlls(&["fit", "rig", f, "--quiet"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("camera 0 is the rig's frame"), "{text}");
    // A camera index without a model: refused with the file and the camera's first line.
    let out = nlls(&["fit", "rig", f, "--model", "0=fisheye"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("camera 1 has no model") && e.contains("rig.csv:"),
        "{e}"
    );
    // A model list with a gap is refused as an option.
    let out = nlls(&["fit", "rig", f, "--model", "0=opencv,2=fisheye"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("but not 1"));
    // A camera takes one model.
    let out = nlls(&["fit", "camera", f, "--model", "0=opencv"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn camera_fit_json_feeds_back_as_init_and_writes_a_report() {
    let dir = temp_dir("camera");
    let file = dir.join("camera.csv");
    let truth = write_camera(&file, 12, 3);
    let report = dir.join("report");
    let out = nlls(&[
        "fit",
        "camera",
        file.to_str().unwrap(),
        "--image-size",
        "1280x1024",
        "--fix",
        "k3",
        "--json",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let est = &v["estimate"]["camera"];
    let se = &v["std_errors"]["camera"];
    for (key, t) in [("fx", truth.intrinsics.fx), ("cy", truth.intrinsics.cy)] {
        let (e, s) = (est[key].as_f64().unwrap(), se[key].as_f64().unwrap());
        assert!((e - t).abs() < 4.0 * s, "{key}: {e} vs {t} ± {s}");
    }
    assert_eq!(est["k3"].as_f64(), Some(0.0));
    assert_eq!(v["fixed"], serde_json::json!(["k3"]));
    assert_eq!(v["estimate"]["c_T_t"].as_array().unwrap().len(), 12);
    assert_eq!(v["view_rms_px"].as_array().unwrap().len(), 12);
    for svg in ["cost.svg", "residual_vectors.svg", "view_rms.svg"] {
        let text = std::fs::read_to_string(report.join(svg)).unwrap();
        roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{svg}: {e}"));
    }
    let page = std::fs::read_to_string(report.join("report.html")).unwrap();
    assert!(page.contains("residual_vectors.svg") && page.contains("RMS reprojection error"));
    // The estimate as the next run's start: it is already at the minimum.
    let init = dir.join("init.json");
    std::fs::write(&init, v["estimate"].to_string()).unwrap();
    let out = nlls(&[
        "fit",
        "camera",
        file.to_str().unwrap(),
        "--init",
        init.to_str().unwrap(),
        "--fix",
        "k3",
        "--json",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let w: Value = serde_json::from_slice(&out.stdout).unwrap();
    // Both stop at Ceres' function tolerance (1e-6 relative): the RMS agrees far closer.
    let (a, b) = (v["rms_px"].as_f64().unwrap(), w["rms_px"].as_f64().unwrap());
    assert!(b <= a + 1e-7 * a && (a - b).abs() < 1e-5 * a, "{a} vs {b}");
    assert_eq!(w["image_size"], serde_json::json!([1280, 1024]));
}

#[test]
fn camera_bad_input_exits_2_with_the_line() {
    let dir = temp_dir("camera-bad");
    let file = dir.join("bad.csv");
    std::fs::write(
        &file,
        "view,x,y,z,u,v\n0,0,0,0,1,1\n0,1,0,0,2,1\n1.5,0,0,0,1,1\n",
    )
    .unwrap();
    let out = nlls(&["fit", "camera", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains(&format!("{}:4:", file.display())), "{err}");
    let good = dir.join("good.csv");
    write_camera(&good, 4, 1);
    for args in [
        vec!["--fix", "k4"],
        vec!["--image-size", "1280"],
        vec!["--marker", "0,0,0"],
    ] {
        let mut all = vec!["fit", "camera", good.to_str().unwrap()];
        all.extend(args.iter());
        let out = nlls(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
    }
    let csv = dir.join("plane.csv");
    std::fs::write(&csv, "x,y,z\n0,0,0\n1,0,0\n0,1,0\n1,1,0.001\n").unwrap();
    let out = nlls(&["fit", "plane", csv.to_str().unwrap(), "--fix", "k3"]);
    assert_eq!(out.status.code(), Some(2));
}

fn write_poses(
    path: &Path,
    setup: nlls::problems::hand_eye_poses::Setup,
    n: usize,
    seed: u64,
) -> [nalgebra::Isometry3<f64>; 2] {
    use nlls::problems::hand_eye_poses::HandEyePoses;
    let (data, truth) = HandEyePoses::synthetic(setup, n, 0.0, seed);
    let (arm, cam) = data.poses();
    let mut t = String::from("tx,ty,tz,qw,qx,qy,qz,ttx,tty,ttz,tqw,tqx,tqy,tqz\n");
    for (a, c) in arm.iter().zip(&cam) {
        let row = |p: &nalgebra::Isometry3<f64>| {
            let (v, q) = (p.translation.vector, p.rotation.quaternion());
            format!(
                "{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                v.x, v.y, v.z, q.w, q.i, q.j, q.k
            )
        };
        t += &format!("{},{}\n", row(a), row(c));
    }
    std::fs::write(path, t).unwrap();
    truth
}

#[test]
fn hand_eye_poses_json_has_the_truth_keys_feeds_back_as_init_and_writes_a_report() {
    use nlls::problems::hand_eye_poses::Setup;
    let dir = temp_dir("poses");
    for (setup, name, keys) in [
        (Setup::EyeToHand, "eye-to-hand", ["c_T_arm", "h_T_t"]),
        (Setup::EyeInHand, "eye-in-hand", ["h_T_c", "arm_T_t"]),
    ] {
        let file = dir.join(format!("{name}.csv"));
        let truth = write_poses(&file, setup, 30, 8);
        let report = dir.join(format!("report-{name}"));
        let f = file.to_str().unwrap();
        let out = nlls(&[
            "fit",
            "hand-eye-poses",
            f,
            "--setup",
            name,
            "--json",
            "--report",
            report.to_str().unwrap(),
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["setup"], name);
        for (k, key) in keys.iter().enumerate() {
            let t: Vec<f64> = serde_json::from_value(v["estimate"][key]["t"].clone()).unwrap();
            let se: Vec<f64> = serde_json::from_value(v["std_errors"][key]["t"].clone()).unwrap();
            let truth_t = truth[k].translation.vector;
            for c in 0..3 {
                assert!(
                    (t[c] - truth_t[c]).abs() < 5.0 * se[c],
                    "{name} {key}[{c}]: {} vs {} ± {}",
                    t[c],
                    truth_t[c],
                    se[c]
                );
            }
            assert_eq!(v["std_errors"][key]["rot_deg"].as_array().unwrap().len(), 3);
        }
        assert_eq!(v["covariance"]["matrix"].as_array().unwrap().len(), 12);
        assert_eq!(v["covariance"]["order"][6], format!("{}.t.x", keys[1]));
        assert_eq!(v["flagged_rows"], serde_json::json!([]));
        assert!(v["convention"][0].as_str().unwrap().contains("camera"));
        for file in ["residuals_by_row.svg", "cost.svg"] {
            let text = std::fs::read_to_string(report.join(file)).unwrap();
            roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{file}: {e}"));
        }
        let page = std::fs::read_to_string(report.join("report.html")).unwrap();
        assert!(page.contains("hand-eye-poses") && page.contains("residuals_by_row.svg"));
        // The estimate (it names its setup) as the next start: the same minimum.
        let init = dir.join(format!("init-{name}.json"));
        std::fs::write(&init, v["estimate"].to_string()).unwrap();
        let out = nlls(&[
            "fit",
            "hand-eye-poses",
            f,
            "--init",
            init.to_str().unwrap(),
            "--json",
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let w: Value = serde_json::from_slice(&out.stdout).unwrap();
        let (a, b) = (
            v["rms_translation_mm"].as_f64().unwrap(),
            w["rms_translation_mm"].as_f64().unwrap(),
        );
        // The weights converge to 1e-3 of the noise (NOISE_TOLERANCE) from either start:
        // the minimum moves by far less than its standard error, the RMS by ~1e-5 of itself.
        assert!((a - b).abs() < 1e-4 * a, "{a} vs {b}");
        // The human summary says the convention in words; the closed forms run on their own.
        let out = nlls(&[
            "fit",
            "hand-eye-poses",
            f,
            "--setup",
            name,
            "--method",
            "park",
        ]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(0));
        assert!(
            text.contains("park closed form")
                && (text.contains("in the robot base frame") || text.contains("in the hand")),
            "{text}"
        );
    }
}

#[test]
fn hand_eye_poses_bad_input_exits_2_with_the_reason() {
    let dir = temp_dir("poses-bad");
    let file = dir.join("bad.csv");
    std::fs::write(
        &file,
        "tx,ty,tz,qw,qx,qy,qz,ttx,tty,ttz,tqw,tqx,tqy,tqz\n0,0,0,1,0,0,0,0,0,1,1,0,0,0\n0,0,0,2,0,0,0,0,0,1,1,0,0,0\n",
    )
    .unwrap();
    let f = file.to_str().unwrap();
    let out = nlls(&["fit", "hand-eye-poses", f, "--setup", "eye-in-hand"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains(&format!("{f}:3:")) && err.contains("quaternion"),
        "{err}"
    );
    let good = dir.join("good.csv");
    write_poses(
        &good,
        nlls::problems::hand_eye_poses::Setup::EyeToHand,
        10,
        1,
    );
    let g = good.to_str().unwrap();
    for (args, expect) in [
        (vec![], "--setup"),
        (vec!["--setup", "eye-to-hand", "--noise", "0.001"], "T,R"),
        (
            vec!["--setup", "eye-to-hand", "--jacobian", "numeric"],
            "analytic",
        ),
    ] {
        let mut all = vec!["fit", "hand-eye-poses", g];
        all.extend(args);
        let out = nlls(&all);
        assert_eq!(out.status.code(), Some(2), "{all:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{all:?}: {err}");
    }
}

/// A plane file with a `sigma` column: the fit weights the rows (residuals reported in σ),
/// `--known-sigma` takes the σ as the true noise (standard errors scale by 1/σ̂), and the flag
/// is refused without the column and for the kinds that have none.
#[test]
fn the_sigma_column_weights_rows_and_known_sigma_takes_it_as_the_noise() {
    let dir = temp_dir("sigma");
    let s = Plane::synthetic(4, Spec::new(300).with_sigma(1e-3));
    // Stated σ twice the true noise: σ̂ (the scale of the relative σ) comes out near 0.5.
    let mut text = String::from("x,y,z,sigma\n");
    let mut plain = String::from("x,y,z\n");
    for p in s.data.points() {
        text += &format!("{:?},{:?},{:?},0.002\n", p[0], p[1], p[2]);
        plain += &format!("{:?},{:?},{:?}\n", p[0], p[1], p[2]);
    }
    let (weighted, unweighted) = (dir.join("w.csv"), dir.join("p.csv"));
    std::fs::write(&weighted, text).unwrap();
    std::fs::write(&unweighted, plain).unwrap();
    let w = json_of(&nlls(&[
        "fit",
        "plane",
        weighted.to_str().unwrap(),
        "--json",
    ]));
    let k = json_of(&nlls(&[
        "fit",
        "plane",
        weighted.to_str().unwrap(),
        "--json",
        "--known-sigma",
    ]));
    let p = json_of(&nlls(&[
        "fit",
        "plane",
        unweighted.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(w["residual_units"], "sigma");
    assert_eq!(p["residual_units"], "m");
    let rms = w["rms_residual"].as_f64().unwrap();
    assert!((rms - 0.5).abs() < 0.1, "RMS {rms} σ");
    // One σ for every row: the estimate and its (relative) errors are the unweighted ones.
    let se = |v: &Value| v["std_errors"]["offset_m"].as_f64().unwrap();
    assert!((se(&w) - se(&p)).abs() < 1e-9 * se(&p));
    let ratio = se(&k) / se(&w);
    assert!((ratio - 2.0).abs() < 0.3, "known / estimated σ: {ratio}");

    let out = nlls(&[
        "fit",
        "plane",
        unweighted.to_str().unwrap(),
        "--known-sigma",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--known-sigma needs a sigma column"), "{err}");
    let out = nlls(&[
        "fit",
        "camera",
        unweighted.to_str().unwrap(),
        "--known-sigma",
    ]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

/// sphere and pivot: the JSON `estimate` and `std_errors` carry the issue's keys in metres,
/// the estimate feeds back with `--init`, a report is written, degenerate data exit 1 with the
/// reason.
#[test]
fn sphere_and_pivot_json_has_the_truth_keys_and_feeds_back_as_init() {
    let dir = temp_dir("sphere-pivot");
    let s = Sphere::synthetic(2, Spec::new(300));
    let mut text = String::from("x,y,z\n");
    for p in s.data.points() {
        text += &format!("{:?},{:?},{:?}\n", p[0], p[1], p[2]);
    }
    let sphere = dir.join("sphere.csv");
    std::fs::write(&sphere, text).unwrap();
    let p = Pivot::synthetic(2, Spec::new(40).with_max_tilt_deg(30.0));
    let mut text = String::from("tx,ty,tz,qw,qx,qy,qz\n");
    for a in p.data.arm_poses() {
        let (t, q) = (a.translation.vector, a.rotation.quaternion());
        text += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k
        );
    }
    let pivot = dir.join("pivot.csv");
    std::fs::write(&pivot, text).unwrap();

    let v = json_of(&nlls(&[
        "fit",
        "sphere",
        sphere.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["problem"], "sphere");
    let c: Vec<f64> = serde_json::from_value(v["estimate"]["center"].clone()).unwrap();
    let se: Vec<f64> = serde_json::from_value(v["std_errors"]["center"].clone()).unwrap();
    for k in 0..3 {
        assert!((c[k] - s.truth.center[k]).abs() <= 4.0 * se[k], "{v}");
    }
    let r = v["estimate"]["radius"].as_f64().unwrap();
    assert!((r - 0.05).abs() <= 4.0 * v["std_errors"]["radius"].as_f64().unwrap());
    let init = dir.join("sphere.json");
    std::fs::write(&init, v["estimate"].to_string()).unwrap();
    let again = json_of(&nlls(&[
        "fit",
        "sphere",
        sphere.to_str().unwrap(),
        "--json",
        "--init",
        init.to_str().unwrap(),
    ]));
    // Started at its own answer, the fit stays there: within 1 % of the radius' standard
    // error (the solve stops at the function tolerance, just short of the minimum).
    let se_r = v["std_errors"]["radius"].as_f64().unwrap();
    assert!((again["estimate"]["radius"].as_f64().unwrap() - r).abs() < 0.01 * se_r);

    let report = dir.join("report");
    let v = json_of(&nlls(&[
        "fit",
        "pivot",
        pivot.to_str().unwrap(),
        "--json",
        "--report",
        report.to_str().unwrap(),
    ]));
    assert_eq!(v["problem"], "pivot");
    assert!(report.join("report.html").exists());
    for (key, truth) in [("h_p", p.truth.h_p), ("arm_p", p.truth.arm_p)] {
        let e: Vec<f64> = serde_json::from_value(v["estimate"][key].clone()).unwrap();
        let se: Vec<f64> = serde_json::from_value(v["std_errors"][key].clone()).unwrap();
        for k in 0..3 {
            assert!(
                (e[k] - truth[k]).abs() <= 4.0 * se[k] && se[k] < 2e-3,
                "{key}: {v}"
            );
        }
    }
    let init = dir.join("pivot.json");
    std::fs::write(&init, v["estimate"].to_string()).unwrap();
    let again = json_of(&nlls(&[
        "fit",
        "pivot",
        pivot.to_str().unwrap(),
        "--json",
        "--init",
        init.to_str().unwrap(),
    ]));
    assert_eq!(again["estimate"]["h_p"], v["estimate"]["h_p"]);

    // Points on a circle: exit 1, the plane named.
    let circle = dir.join("circle.csv");
    let mut text = String::from("x,y,z\n");
    for i in 0..20 {
        let a = i as f64 * 0.3;
        text += &format!("{},{},0.2\n", 0.05 * a.cos(), 0.05 * a.sin());
    }
    std::fs::write(&circle, text).unwrap();
    let out = nlls(&["fit", "sphere", circle.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("one plane"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `nlls bench jacobians`: every source timed and compared with autodiff, the unknowns named
/// by the module's coordinates; ver.1 with --marker; hand-eye-poses on the real MoveIt poses;
/// a wrong file kind and a missing --setup refused.
#[test]
fn bench_jacobians_compares_every_source_of_a_module() {
    let dir = temp_dir("bench-jacobians");
    let file = dir.join("hand_eye.csv");
    let s = write_hand_eye(&file, 4, 300);
    let v = json_of(&nlls(&[
        "bench",
        "jacobians",
        "hand-eye",
        file.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["problem"], "hand-eye-v2");
    assert_eq!(v["residual_blocks"], 300);
    assert_eq!(v["all_agree"], true, "{v}");
    let names: Vec<&str> = v["sources"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["source"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["autodiff", "analytic", "numeric"]);
    for src in v["sources"].as_array().unwrap() {
        assert!(src["ns_per_block"].as_f64().unwrap() > 0.0, "{v}");
        assert!(src["max_relative_error"].as_f64().unwrap() < 1e-6, "{v}");
    }
    let h_p = s.truth.h_p;
    let marker = format!("{},{},{}", h_p.x, h_p.y, h_p.z);
    let v = json_of(&nlls(&[
        "bench",
        "jacobians",
        "hand-eye",
        file.to_str().unwrap(),
        "--marker",
        &marker,
        "--json",
    ]));
    assert_eq!(v["problem"], "hand-eye-v1");
    let out = nlls(&["bench", "jacobians", "hand-eye", file.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("analytic: agrees with autodiff"), "{text}");
    // The real MoveIt poses: the 12 coordinates of both poses, analytic = autodiff.
    let real =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/real/moveit_eye_to_hand_poses.csv");
    let v = json_of(&nlls(&[
        "bench",
        "jacobians",
        "hand-eye-poses",
        real.to_str().unwrap(),
        "--setup",
        "eye-to-hand",
        "--json",
    ]));
    assert_eq!(v["problem"], "hand-eye-poses");
    assert_eq!(v["all_agree"], true, "{v}");
    // A hand-eye file is not a camera file: refused with its line, exit 2.
    let out = nlls(&["bench", "jacobians", "camera", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let out = nlls(&[
        "bench",
        "jacobians",
        "hand-eye-poses",
        real.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "no --setup");
    std::fs::remove_dir_all(&dir).ok();
}

/// The block modules compare all three sources too (central differences per parameter
/// block), and `nlls fit camera|bal --jacobian numeric` reaches the analytic minimum.
#[test]
fn block_modules_compare_and_fit_with_numeric_differences() {
    use nlls::problems::bundle_adjustment::BalProblem;
    let dir = temp_dir("bench-blocks");
    let camera = dir.join("camera.csv");
    write_camera(&camera, 6, 2);
    let bal = dir.join("scene.txt");
    BalProblem::synthetic(6, 200, 4, 0.5, 3)
        .1
        .write(&bal)
        .unwrap();
    for (kind, file, extra) in [
        ("camera", &camera, &["--image-size", "1280x1024"][..]),
        ("bal", &bal, &[][..]),
    ] {
        let mut args = vec!["bench", "jacobians", kind, file.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let v = json_of(&nlls(&args));
        assert_eq!(v["all_agree"], true, "{kind}: {v}");
        let names: Vec<&str> = v["sources"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["source"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["autodiff", "analytic", "numeric"], "{kind}");
        let costs: Vec<f64> = ["analytic", "numeric"]
            .iter()
            .map(|j| {
                let mut args = vec!["fit", kind, file.to_str().unwrap(), "--json"];
                args.extend_from_slice(&["--jacobian", j]);
                args.extend_from_slice(extra);
                json_of(&nlls(&args))["final_cost"].as_f64().unwrap()
            })
            .collect();
        assert!(
            (costs[1] / costs[0] - 1.0).abs() < 1e-8,
            "{kind}: final costs {costs:?}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Arm poses (the hand-eye format without `c_p`) as a candidate file.
fn write_pose_candidates(path: &Path, poses: &[nalgebra::Isometry3<f64>]) {
    let mut text = String::from("tx,ty,tz,qw,qx,qy,qz\n");
    for a in poses {
        let (q, t) = (a.rotation.quaternion(), a.translation.vector);
        text += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k
        );
    }
    std::fs::write(path, text).unwrap();
}

fn max_of(v: &Value) -> f64 {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .fold(0.0, f64::max)
}

#[test]
fn plan_chooses_candidates_and_predicts_from_the_fits_covariance() {
    let dir = temp_dir("plan");
    let csv = dir.join("he.csv");
    write_hand_eye(&csv, 7, 8);
    let cand = dir.join("cand.csv");
    write_pose_candidates(
        &cand,
        &HandEye::synthetic(8, Spec::new(200)).data.arm_poses(),
    );
    let (file, cands) = (csv.to_str().unwrap(), cand.to_str().unwrap());
    let fit = json_of(&nlls(&["fit", "hand-eye", file, "--json"]));
    let v = json_of(&nlls(&[
        "plan",
        "hand-eye",
        file,
        "--candidates",
        cands,
        "--add",
        "3",
        "--json",
    ]));
    assert_eq!(
        v["criterion"],
        "relative A-optimal on c_T_arm.t,c_T_arm.r,h_p"
    );
    let d = json_of(&nlls(&[
        "plan",
        "hand-eye",
        file,
        "--candidates",
        cands,
        "--add",
        "3",
        "--json",
        "--criterion",
        "d-optimal",
    ]));
    assert_eq!(d["criterion"], "D-optimal");
    let refused = nlls(&[
        "plan",
        "hand-eye",
        file,
        "--candidates",
        cands,
        "--criterion",
        "d-optimal",
        "--target",
        "h_p",
    ]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--target"));
    assert_eq!(v["candidates"], 200);
    // σ̂ from 8 poses: 24 residuals less 9 unknowns, and its 90 % interval around it.
    assert_eq!(v["sigma_dof"], 15);
    let (lo, hi, sigma) = (
        v["sigma_interval_90"][0].as_f64().unwrap(),
        v["sigma_interval_90"][1].as_f64().unwrap(),
        v["sigma"].as_f64().unwrap(),
    );
    assert!(
        lo < sigma && sigma < hi && hi < 2.0 * lo,
        "{lo} {sigma} {hi}"
    );
    let chosen: Vec<u64> = v["chosen"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .collect();
    assert_eq!(chosen.len(), 3);
    assert!(chosen.iter().all(|&c| c < 200));
    assert!(chosen[0] != chosen[1] && chosen[1] != chosen[2] && chosen[0] != chosen[2]);
    // The current prediction is the fit's own standard errors.
    for key in ["translation_m", "rotation_deg", "h_p_m"] {
        for (a, b) in v["current_std_errors"][key]
            .as_array()
            .unwrap()
            .iter()
            .zip(fit["std_errors"][key].as_array().unwrap())
        {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!((a - b).abs() < 1e-6 * b, "{key}: {a} vs {b}");
        }
    }
    // Information only grows: no standard error rises from one addition to the next.
    let steps = v["predicted_std_errors"].as_array().unwrap();
    assert_eq!(steps.len(), 3);
    let mut previous = v["current_std_errors"].clone();
    for s in steps {
        for key in ["translation_m", "rotation_deg", "h_p_m"] {
            for (a, b) in s[key]
                .as_array()
                .unwrap()
                .iter()
                .zip(previous[key].as_array().unwrap())
            {
                assert!(a.as_f64().unwrap() <= b.as_f64().unwrap() * (1.0 + 1e-12));
            }
        }
        previous = s.clone();
    }
    // --until stops at the first addition that reaches the target.
    let v = json_of(&nlls(&[
        "plan",
        "hand-eye",
        file,
        "--candidates",
        cands,
        "--until",
        "c_T_arm.t=0.8mm",
        "--json",
    ]));
    assert_eq!(v["until"]["reached"], true);
    let steps = v["predicted_std_errors"].as_array().unwrap();
    assert!(max_of(&steps.last().unwrap()["translation_m"]) <= 0.8e-3);
    let before = match steps.len() {
        1 => &v["current_std_errors"],
        k => &steps[k - 2],
    };
    assert!(max_of(&before["translation_m"]) > 0.8e-3);
    // --sample prints the chosen poses themselves, A-optimal on named unknowns.
    let v = json_of(&nlls(&[
        "plan", "hand-eye", file, "--sample", "100", "--seed", "3", "--target", "h_p", "--json",
    ]));
    assert_eq!(v["criterion"], "relative A-optimal on h_p");
    let chosen = v["chosen"].as_array().unwrap();
    assert_eq!(chosen.len(), 5);
    for c in chosen {
        let q: f64 = ["qw", "qx", "qy", "qz"]
            .iter()
            .map(|k| c[*k].as_f64().unwrap().powi(2))
            .sum();
        assert!((q - 1.0).abs() < 1e-9 && c["tx"].is_number());
    }
}

#[test]
fn plan_names_what_one_hand_orientation_leaves_undetermined_and_fixes_it() {
    let dir = temp_dir("plan-degenerate");
    let s = HandEye::synthetic(9, Spec::new(8));
    let r = s.data.arm_poses()[0].rotation;
    let mut text = String::from("tx,ty,tz,qw,qx,qy,qz,cx,cy,cz\n");
    let mut g = synth::Rng::new(2);
    for a in s.data.arm_poses() {
        let a = nalgebra::Isometry3::from_parts(a.translation, r);
        let c = s.truth.c_t_arm * a * nalgebra::Point3::from(s.truth.h_p) + g.gauss3(1e-3);
        let (q, t) = (a.rotation.quaternion(), a.translation.vector);
        text += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k, c.x, c.y, c.z
        );
    }
    let csv = dir.join("same.csv");
    std::fs::write(&csv, text).unwrap();
    let file = csv.to_str().unwrap();
    assert_eq!(nlls(&["fit", "hand-eye", file]).status.code(), Some(1));
    let v = json_of(&nlls(&[
        "plan", "hand-eye", file, "--sample", "50", "--json",
    ]));
    assert_eq!(v["undetermined"].as_array().unwrap().len(), 3);
    assert!(v["undetermined"][0].as_str().unwrap().contains("h_p"));
    assert!(v["fix"].as_str().unwrap().contains("rotated"));
    assert!(
        v["undetermined_because"]
            .as_str()
            .unwrap()
            .contains("same hand orientation")
    );
    assert!(v["current_std_errors"].is_null());
    let k = v["determined_after"].as_u64().unwrap() as usize;
    assert!((2..=5).contains(&k), "{k}");
    assert!(v["predicted_std_errors"][k - 2].is_null());
    assert!(v["predicted_std_errors"][k - 1]["h_p_m"].is_array());
}

#[test]
fn plan_names_the_rotation_points_on_a_line_leave_free_and_fixes_it() {
    let dir = temp_dir("plan-line");
    let mut g = synth::Rng::new(5);
    let mut text = String::from("ax,ay,az,bx,by,bz\n");
    for _ in 0..20 {
        let t = g.uniform(-0.5, 0.5);
        let b = [t, 2.0 * t, -t];
        let a = [b[1] + 0.1, -b[0] + 0.2, b[2] + 0.3].map(|v| v + 1e-3 * g.gauss());
        text += &format!("{},{},{},{},{},{}\n", a[0], a[1], a[2], b[0], b[1], b[2]);
    }
    let csv = dir.join("line.csv");
    std::fs::write(&csv, text).unwrap();
    let file = csv.to_str().unwrap();
    assert_eq!(nlls(&["fit", "registration", file]).status.code(), Some(1));
    let v = json_of(&nlls(&[
        "plan",
        "registration",
        file,
        "--sample",
        "50",
        "--json",
    ]));
    assert_eq!(v["undetermined"].as_array().unwrap().len(), 1);
    assert!(
        v["undetermined_because"]
            .as_str()
            .unwrap()
            .contains("one line")
    );
    assert!(v["fix"].as_str().unwrap().contains("off the line"));
    assert_eq!(v["determined_after"], 1);
    // σ̂ from the residuals at the start: 60 residuals less the 5 unknowns they determine.
    assert_eq!(v["sigma_dof"], 55);
    let sigma = v["sigma"].as_f64().unwrap();
    assert!((0.7e-3..1.4e-3).contains(&sigma), "{sigma}");
    assert!(v["predicted_std_errors"][0]["rotation_deg"].is_array());
}

#[test]
fn plan_names_what_points_on_a_circle_leave_free_in_a_sphere_and_fixes_it() {
    let dir = temp_dir("plan-circle");
    let mut g = synth::Rng::new(7);
    // A 50 mm sphere centred at (0.1, 0.2, 0.3) cut by the plane z = 0.32: a circle of radius
    // √(50² − 20²) mm, 0.1 mm of radial noise, no noise off the plane.
    let rc = (0.05f64.powi(2) - 0.02f64.powi(2)).sqrt();
    let mut text = String::from("x,y,z\n");
    for _ in 0..40 {
        let a = g.uniform(0.0, std::f64::consts::TAU);
        let r = rc + 1e-4 * g.gauss();
        text += &format!(
            "{:?},{:?},{:?}\n",
            0.1 + r * a.cos(),
            0.2 + r * a.sin(),
            0.32
        );
    }
    let csv = dir.join("circle.csv");
    std::fs::write(&csv, text).unwrap();
    let file = csv.to_str().unwrap();
    assert_eq!(nlls(&["fit", "sphere", file]).status.code(), Some(1));
    let v = json_of(&nlls(&[
        "plan", "sphere", file, "--sample", "200", "--json",
    ]));
    let free = v["undetermined"].as_array().unwrap();
    assert_eq!(free.len(), 1, "{free:?}");
    assert!(free[0].as_str().unwrap().contains("centre z"), "{free:?}");
    assert!(
        v["undetermined_because"]
            .as_str()
            .unwrap()
            .contains("one plane")
    );
    assert_eq!(v["determined_after"], 1);
    // σ̂ from the circle's residuals: 40 less the 3 unknowns they determine.
    assert_eq!(v["sigma_dof"], 37);
    let sigma = v["sigma"].as_f64().unwrap();
    assert!((0.7e-4..1.4e-4).contains(&sigma), "{sigma}");
    assert!(v["predicted_std_errors"][0]["center"].is_array());
}

#[test]
fn plan_names_what_rotations_about_one_axis_leave_free_in_a_pivot_and_fixes_it() {
    let dir = temp_dir("plan-one-axis");
    let mut g = synth::Rng::new(8);
    let (h_p, arm_p) = (
        nalgebra::Vector3::new(0.01, 0.02, 0.15),
        nalgebra::Vector3::new(0.5, 0.1, 0.3),
    );
    let mut text = String::from("tx,ty,tz,qw,qx,qy,qz\n");
    for _ in 0..15 {
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, g.uniform(-1.0, 1.0));
        let t = arm_p - q * h_p + g.gauss3(1e-4);
        let w = q.quaternion();
        text += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            t.x, t.y, t.z, w.w, w.i, w.j, w.k
        );
    }
    let csv = dir.join("one-axis.csv");
    std::fs::write(&csv, text).unwrap();
    let file = csv.to_str().unwrap();
    assert_eq!(nlls(&["fit", "pivot", file]).status.code(), Some(1));
    let v = json_of(&nlls(&["plan", "pivot", file, "--sample", "200", "--json"]));
    let free = v["undetermined"].as_array().unwrap();
    assert_eq!(free.len(), 1, "{free:?}");
    let d = free[0].as_str().unwrap();
    assert!(d.contains("h_p z") && d.contains("arm_p z"), "{d}");
    assert!(
        v["undetermined_because"]
            .as_str()
            .unwrap()
            .contains("one axis")
    );
    assert!(v["fix"].as_str().unwrap().contains("another axis"));
    assert_eq!(v["determined_after"], 1);
    // 45 residuals less the 5 unknowns they determine.
    assert_eq!(v["sigma_dof"], 40);
    let sigma = v["sigma"].as_f64().unwrap();
    assert!((0.7e-4..1.4e-4).contains(&sigma), "{sigma}");
    assert!(v["predicted_std_errors"][0]["h_p"].is_array());
}

#[test]
fn plan_refuses_bad_input_with_exit_2() {
    let dir = temp_dir("plan-bad");
    let csv = dir.join("he.csv");
    write_hand_eye(&csv, 7, 8);
    let file = csv.to_str().unwrap();
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "tx,ty,tz,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,0,2,0,0,0\n").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--candidates", bad.to_str().unwrap()], "bad.csv:3"),
        (vec![], "--candidates FILE or --sample N"),
        (
            vec!["--sample", "10", "--target", "foo"],
            "no unknown named",
        ),
        (vec!["--sample", "10", "--until", "h_p=1deg"], "a length"),
        (vec!["--sample", "10", "--until", "h_p"], "NAME=VALUE"),
        (
            vec!["--sample", "10", "--add", "11"],
            "more than the 10 candidates",
        ),
        (vec!["--sample", "10", "--margin", "-1"], "margin"),
    ];
    for (extra, expect) in cases {
        let mut args = vec!["plan", "hand-eye", file];
        args.extend(extra.iter());
        let out = nlls(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
    }
    let out = nlls(&["plan", "bal", file, "--sample", "3"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn plan_camera_predicts_the_fits_standard_errors_and_needs_the_image_size() {
    let dir = temp_dir("plan-camera");
    let file = dir.join("camera.csv");
    write_camera(&file, 8, 3);
    let f = file.to_str().unwrap();
    let fit = json_of(&nlls(&[
        "fit",
        "camera",
        f,
        "--image-size",
        "1280x1024",
        "--json",
    ]));
    let v = json_of(&nlls(&[
        "plan",
        "camera",
        f,
        "--image-size",
        "1280x1024",
        "--sample",
        "200",
        "--add",
        "2",
        "--target",
        "fx,fy",
        "--json",
    ]));
    assert_eq!(v["problem"], "camera");
    for name in ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"] {
        let a = v["current_std_errors"]["camera"][name].as_f64().unwrap();
        let b = fit["std_errors"]["camera"][name].as_f64().unwrap();
        assert!((a - b).abs() < 1e-6 * b, "{name}: {a} vs {b}");
        let after = v["predicted_std_errors"][1]["camera"][name]
            .as_f64()
            .unwrap();
        assert!(after <= a, "{name}: {after} > {a}");
    }
    assert_eq!(v["chosen"].as_array().unwrap().len(), 2);
    let fx = |s: &Value| s["camera"]["fx"].as_f64().unwrap();
    let v = json_of(&nlls(&[
        "plan",
        "camera",
        f,
        "--image-size",
        "1280x1024",
        "--sample",
        "200",
        "--until",
        "fx=1.5px",
        "--json",
    ]));
    let steps = v["predicted_std_errors"].as_array().unwrap();
    if v["until"]["reached"] == true {
        assert!(fx(steps.last().unwrap()) <= 1.5);
    } else {
        assert_eq!(steps.len(), 100);
    }
    let out = nlls(&["plan", "camera", f, "--sample", "5"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--image-size"));
    let out = nlls(&["plan", "plane", f, "--sample", "5", "--fix", "k3"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn plan_hand_eye_poses_predicts_the_fits_standard_errors_in_both_setups() {
    use nlls::problems::hand_eye_poses::Setup;
    let dir = temp_dir("plan-poses");
    for (setup, name, keys) in [
        (Setup::EyeToHand, "eye-to-hand", ["c_T_arm", "h_T_t"]),
        (Setup::EyeInHand, "eye-in-hand", ["h_T_c", "arm_T_t"]),
    ] {
        let file = dir.join(format!("{name}.csv"));
        write_poses(&file, setup, 12, 4);
        let f = file.to_str().unwrap();
        let fit = json_of(&nlls(&[
            "fit",
            "hand-eye-poses",
            f,
            "--setup",
            name,
            "--json",
        ]));
        let target = format!("{}.t", keys[0]);
        let v = json_of(&nlls(&[
            "plan",
            "hand-eye-poses",
            f,
            "--setup",
            name,
            "--sample",
            "100",
            "--add",
            "3",
            "--target",
            &target,
            "--json",
        ]));
        for key in keys {
            for part in ["t", "rot_deg"] {
                let now = v["current_std_errors"][key][part].as_array().unwrap();
                let after = v["predicted_std_errors"][2][key][part].as_array().unwrap();
                for ((a, b), c) in now
                    .iter()
                    .zip(fit["std_errors"][key][part].as_array().unwrap())
                    .zip(after)
                {
                    let (a, b, c) = (
                        a.as_f64().unwrap(),
                        b.as_f64().unwrap(),
                        c.as_f64().unwrap(),
                    );
                    assert!((a - b).abs() < 1e-6 * b, "{name} {key}.{part}: {a} vs {b}");
                    assert!(c <= a * (1.0 + 1e-12));
                }
            }
        }
        assert!(v["noise"]["t_m"].as_f64().unwrap() > 0.0);
        // The estimated noise's 90 % intervals: 12 poses, 36 residuals of each kind sharing the
        // 12 unknowns, the fit's σ inside.
        let i = &v["noise_interval_90"];
        let dof: Vec<u64> = i["dof"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_u64().unwrap())
            .collect();
        assert_eq!(dof.iter().sum::<u64>(), 60, "{dof:?}");
        for (key, s) in [("t_m", "t_m"), ("rot_deg", "rot_deg")] {
            let (lo, hi) = (i[key][0].as_f64().unwrap(), i[key][1].as_f64().unwrap());
            let sigma = v["noise"][s].as_f64().unwrap();
            assert!(lo < sigma && sigma < hi, "{key}: {lo} {sigma} {hi}");
        }
        let out = nlls(&["plan", "hand-eye-poses", f, "--sample", "5"]);
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains("--setup"));
    }
}

#[test]
fn plan_names_what_one_rotation_axis_leaves_free_in_hand_eye_poses_and_fixes_it() {
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};
    use nlls::problems::hand_eye_poses::{HandEyePoses, Setup};
    let dir = temp_dir("plan-poses-one-axis");
    let (data, truth) = HandEyePoses::synthetic(Setup::EyeToHand, 12, 0.0, 5);
    let base = data.poses().0[0];
    let mut g = synth::Rng::new(9);
    // A file of the arm poses `arm(g)` with `cTt = c_T_arm · armTh · h_T_t` measured with
    // 0.5 mm and 0.1° of noise.
    let file_of = |g: &mut synth::Rng, arm: &dyn Fn(&mut synth::Rng) -> Isometry3<f64>| {
        let pose_row = |p: &Isometry3<f64>| {
            let (v, q) = (p.translation.vector, p.rotation.quaternion());
            format!(
                "{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                v.x, v.y, v.z, q.w, q.i, q.j, q.k
            )
        };
        let mut text = String::from("tx,ty,tz,qw,qx,qy,qz,ttx,tty,ttz,tqw,tqx,tqy,tqz\n");
        for _ in 0..12 {
            let a = arm(g);
            let c = truth[0] * a * truth[1];
            let noisy = Isometry3::from_parts(
                (c.translation.vector + g.gauss3(5e-4)).into(),
                UnitQuaternion::from_scaled_axis(g.gauss3(0.1f64.to_radians())) * c.rotation,
            );
            text += &format!("{},{}\n", pose_row(&a), pose_row(&noisy));
        }
        text
    };
    // The hand turns about its own z axis only, and moves.
    let text = file_of(&mut g, &|g| {
        base * Isometry3::new(
            Vector3::new(
                0.03 * g.uniform(-1.0, 1.0),
                0.03 * g.uniform(-1.0, 1.0),
                0.0,
            ),
            Vector3::z() * g.uniform(-1.2, 1.2),
        )
    });
    let csv = dir.join("one-axis.csv");
    std::fs::write(&csv, text).unwrap();
    let file = csv.to_str().unwrap();
    let fit = nlls(&["fit", "hand-eye-poses", file, "--setup", "eye-to-hand"]);
    assert_eq!(fit.status.code(), Some(1));
    let v = json_of(&nlls(&[
        "plan",
        "hand-eye-poses",
        file,
        "--setup",
        "eye-to-hand",
        "--sample",
        "200",
        "--json",
    ]));
    // Rotations about one axis leave one direction free: the target's offset on the hand
    // against the camera's position, along the axis (the hand's z).
    let free = v["undetermined"].as_array().unwrap();
    assert_eq!(free.len(), 1, "{free:?}");
    let d = free[0].as_str().unwrap();
    assert!(d.contains("h_T_t t z") && d.contains("c_T_arm t"), "{d}");
    assert!(
        v["undetermined_because"]
            .as_str()
            .unwrap()
            .contains("one axis")
    );
    assert!(v["fix"].as_str().unwrap().contains("axis it has not yet"));
    assert_eq!(v["determined_after"], 1);
    assert!(v["current_std_errors"].is_null());
    assert!(v["predicted_std_errors"][0]["h_T_t"]["t"].is_array());
    // The noise from the residuals: 72 of them less the 11 unknowns they determine, each
    // kind's σ near the generator's (0.5 mm, 0.1°).
    let dof: Vec<u64> = v["noise_interval_90"]["dof"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_u64().unwrap())
        .collect();
    assert_eq!(dof.iter().sum::<u64>(), 61, "{dof:?}");
    let (t, r) = (
        v["noise"]["t_m"].as_f64().unwrap(),
        v["noise"]["rot_deg"].as_f64().unwrap(),
    );
    assert!((0.35e-3..0.7e-3).contains(&t), "{t}");
    assert!((0.07..0.14).contains(&r), "{r}");
    // Planned from pure translations too: three directions free, all fixed by rotations.
    let text = file_of(&mut g, &|g| {
        base * Isometry3::new(
            Vector3::new(
                g.uniform(-0.1, 0.1),
                g.uniform(-0.1, 0.1),
                g.uniform(-0.1, 0.1),
            ),
            Vector3::zeros(),
        )
    });
    std::fs::write(&csv, text).unwrap();
    let v = json_of(&nlls(&[
        "plan",
        "hand-eye-poses",
        file,
        "--setup",
        "eye-to-hand",
        "--sample",
        "200",
        "--json",
    ]));
    assert_eq!(v["undetermined"].as_array().unwrap().len(), 3, "{v}");
    assert!(
        v["undetermined_because"]
            .as_str()
            .unwrap()
            .contains("same hand orientation")
    );
    assert!(
        v["determined_after"].as_u64().is_some_and(|k| k <= 2),
        "{v}"
    );
}

#[test]
fn plan_starts_a_camera_from_fronto_parallel_views_and_asks_for_tilted_ones() {
    // Four fronto-parallel views of a 9 × 6 board (fx = fy = 1080 px, 0.2 px noise): the focal
    // length trades with the distance, the calibration cannot converge, and the plan starts
    // from square pixels at the image centre with the views at their distance.
    let dir = temp_dir("plan-camera-front");
    let mut g = synth::Rng::new(3);
    let mut text = String::from("view,x,y,z,u,v\n");
    for v in 0..4 {
        let t = [
            -0.1 + 0.03 * v as f64,
            -0.06 + 0.02 * v as f64,
            0.4 + 0.05 * v as f64,
        ];
        for j in 0..6 {
            for i in 0..9 {
                let p = [i as f64 * 0.025, j as f64 * 0.025];
                let (x, y, z) = (p[0] + t[0], p[1] + t[1], t[2]);
                let u = 1080.0 * x / z + 650.0 + 0.2 * g.gauss();
                let w = 1080.0 * y / z + 520.0 + 0.2 * g.gauss();
                text += &format!("{v},{:?},{:?},0.0,{u:?},{w:?}\n", p[0], p[1]);
            }
        }
    }
    let csv = dir.join("front.csv");
    std::fs::write(&csv, text).unwrap();
    let file = csv.to_str().unwrap();
    let size = ["--image-size", "1280x1024"];
    let fit = nlls(&["fit", "camera", file, size[0], size[1], "--quiet"]);
    assert_eq!(fit.status.code(), Some(1));
    let v = json_of(&nlls(&[
        "plan", "camera", file, size[0], size[1], "--sample", "200", "--add", "3", "--json",
    ]));
    // The fit's reason, and the measurement that helps.
    assert!(v["undetermined_because"].as_str().is_some(), "{v}");
    assert!(v["fix"].as_str().unwrap().contains("tilt"), "{v}");
    // Weakly determined now (σ(f) tens of times f), tilted views planned at the data's
    // distance, and after them f within a few pixels.
    let now = v["current_std_errors"]["camera"]["fx"].as_f64().unwrap();
    assert!(now > 1e4, "{now}");
    let chosen = v["chosen"].as_array().unwrap();
    for c in chosen {
        let tz = c["tz"].as_f64().unwrap();
        assert!((0.2..1.0).contains(&tz), "{c}");
        // Tilted: the board's normal (the rotation's third column) off the optical axis.
        let q = ["qw", "qx", "qy", "qz"].map(|k| c[k].as_f64().unwrap());
        let r33 = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]);
        assert!(r33 < 5f64.to_radians().cos(), "{c}");
    }
    let after = v["predicted_std_errors"][2]["camera"]["fx"]
        .as_f64()
        .unwrap();
    assert!(after < 30.0, "{after}");
}

/// The estimate of a fit's JSON, read as `--init` reads it.
fn estimate_of(j: &Value) -> nlls::cli::init::InitFile {
    nlls::cli::init::InitFile::from_json(&j["estimate"].to_string(), "estimate").unwrap()
}

/// A `static_transform_publisher` file: the pose (its quaternion checked to be unit with a
/// non-negative scalar part) and the two frames.
fn ros_transform(path: &Path) -> (nalgebra::Isometry3<f64>, Vec<String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let args: Vec<&str> = text
        .lines()
        .find(|l| !l.starts_with('#'))
        .unwrap()
        .split_whitespace()
        .collect();
    let v: Vec<f64> = args[..7].iter().map(|a| a.parse().unwrap()).collect();
    let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
    assert!((q.norm() - 1.0).abs() < 1e-12 && q.w >= 0.0, "{q:?}");
    let pose = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        nalgebra::UnitQuaternion::from_quaternion(q),
    );
    (pose, args[7..].iter().map(|s| s.to_string()).collect())
}

/// `a` and `b` within 1e-12 in rotation (rad) and translation.
fn assert_same_pose(a: &nalgebra::Isometry3<f64>, b: &nalgebra::Isometry3<f64>, what: &str) {
    assert!(a.rotation.angle_to(&b.rotation) < 1e-12, "{what}");
    assert!(
        (a.translation.vector - b.translation.vector).norm() < 1e-12,
        "{what}"
    );
}

#[test]
fn hand_eye_exports_compose_back_to_the_estimate_and_wrong_formats_are_refused() {
    use nlls::problems::hand_eye_poses::Setup;
    let dir = temp_dir("export");
    for (setup, name, parent) in [
        (Setup::EyeToHand, "eye-to-hand", "base_link"),
        (Setup::EyeInHand, "eye-in-hand", "tool0"),
    ] {
        let file = dir.join(format!("{name}.csv"));
        write_poses(&file, setup, 30, 9);
        let (f, urdf, ros) = (
            file.to_str().unwrap(),
            dir.join(format!("{name}.urdf")),
            dir.join(format!("{name}.txt")),
        );
        let run = |format: &str, out: &Path| {
            json_of(&nlls(&[
                "fit",
                "hand-eye-poses",
                f,
                "--setup",
                name,
                "--json",
                "--export",
                format,
                out.to_str().unwrap(),
            ]))
        };
        let j = run("urdf", &urdf);
        run("ros", &ros);
        // The camera in the frame it is fixed to, from the JSON estimate.
        let [first, _] = estimate_of(&j).poses_start(setup).unwrap();
        let want = match setup {
            Setup::EyeToHand => first.inverse(),
            Setup::EyeInHand => first,
        };
        // URDF: parse the joint, compose R = Rz(yaw) Ry(pitch) Rx(roll) by hand.
        let text = std::fs::read_to_string(&urdf).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        let joint = doc.root_element();
        assert_eq!(joint.attribute("type"), Some("fixed"));
        let link = |tag: &str| {
            joint
                .children()
                .find(|n| n.has_tag_name(tag))
                .unwrap()
                .attribute("link")
                .unwrap()
                .to_string()
        };
        assert_eq!(
            (link("parent").as_str(), link("child").as_str()),
            (parent, "camera_link")
        );
        let origin = joint.children().find(|n| n.has_tag_name("origin")).unwrap();
        let nums = |a: &str| -> Vec<f64> {
            origin
                .attribute(a)
                .unwrap()
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect()
        };
        let (xyz, rpy) = (nums("xyz"), nums("rpy"));
        let (r, p, y) = (rpy[0], rpy[1], rpy[2]);
        let rx =
            nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
        let ry =
            nalgebra::Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos());
        let rz =
            nalgebra::Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
        let rot = rz * ry * rx;
        let gap = (rot - want.rotation.to_rotation_matrix().into_inner())
            .abs()
            .max();
        assert!(gap < 1e-9, "{name}: rotation off by {gap:e}");
        for (got, t) in xyz.iter().zip(want.translation.vector.iter()) {
            assert!((got - t).abs() < 1e-12, "{name}");
        }
        // ROS: x y z qx qy qz qw frame_id child_frame_id.
        let (pose, frames) = ros_transform(&ros);
        assert_eq!(frames, [parent, "camera_link"]);
        assert_same_pose(&pose, &want, name);
        // A camera's format for a pose: refused.
        let bad = nlls(&[
            "fit",
            "hand-eye-poses",
            f,
            "--setup",
            name,
            "--export",
            "opencv",
            "x.yaml",
        ]);
        assert_eq!(bad.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&bad.stderr).contains("ros or urdf"));
    }
}

#[test]
fn a_hand_eye_fit_exports_the_camera_in_the_base_frame() {
    let dir = temp_dir("export-he");
    let file = dir.join("he.csv");
    write_hand_eye(&file, 4, 200);
    let ros = dir.join("he.txt");
    let out = nlls(&[
        "fit",
        "hand-eye",
        file.to_str().unwrap(),
        "--json",
        "--export",
        "ros",
        ros.to_str().unwrap(),
    ]);
    let c_t_arm = estimate_of(&json_of(&out))
        .c_t_arm
        .unwrap()
        .to_pose("c_T_arm")
        .unwrap();
    let (pose, frames) = ros_transform(&ros);
    assert_eq!(frames, ["base_link", "camera_link"]);
    assert_same_pose(&pose, &c_t_arm.inverse(), "hand-eye");
    // Not for the kinds without a camera pose, nor a camera's format.
    for (kind, format, reason) in [
        (
            "registration",
            "ros",
            "--export applies to camera, hand-eye and hand-eye-poses",
        ),
        ("hand-eye", "opencv", "ros or urdf"),
    ] {
        let bad = nlls(&["fit", kind, file.to_str().unwrap(), "--export", format, "x"]);
        assert_eq!(bad.status.code(), Some(2), "{kind} {format}");
        assert!(
            String::from_utf8_lossy(&bad.stderr).contains(reason),
            "{kind} {format}"
        );
    }
}

/// Writes `rows` under `header`, each value in full precision.
fn write_rows(path: &Path, header: &str, rows: impl Iterator<Item = Vec<f64>>) {
    let mut text = format!("{header}\n");
    for r in rows {
        let cells: Vec<String> = r.iter().map(|v| format!("{v:?}")).collect();
        text += &(cells.join(",") + "\n");
    }
    std::fs::write(path, text).unwrap();
}

fn pose_cells(p: &nalgebra::Isometry3<f64>) -> Vec<f64> {
    let (t, q) = (p.translation.vector, p.rotation.quaternion());
    vec![t.x, t.y, t.z, q.w, q.i, q.j, q.k]
}

/// The JSON of every `nlls fit` kind, of `nlls plan` and `nlls bench` follows
/// docs/result.schema.json, and the shared keys mean the same in each.
#[test]
fn every_json_result_follows_the_result_schema() {
    use nlls::problems::bundle_adjustment::BalProblem;
    use nlls::problems::hand_eye_poses::Setup;
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/result.schema.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let validator = jsonschema::validator_for(&schema).expect("the schema compiles");
    let dir = temp_dir("schema");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();

    let s = write_hand_eye(Path::new(&path("he.csv")), 3, 120);
    let marker = format!("{},{},{}", s.truth.h_p.x, s.truth.h_p.y, s.truth.h_p.z);
    let reg = Registration::synthetic(3, Spec::new(100).with_outliers(0.05));
    write_rows(
        Path::new(&path("reg.csv")),
        "ax,ay,az,bx,by,bz",
        reg.data
            .a()
            .iter()
            .zip(reg.data.b())
            .map(|(a, b)| vec![a[0], a[1], a[2], b[0], b[1], b[2]]),
    );
    let plane = Plane::synthetic(4, Spec::new(100).with_outliers(0.1));
    write_rows(
        Path::new(&path("plane.csv")),
        "x,y,z",
        plane.data.points().iter().map(|p| vec![p[0], p[1], p[2]]),
    );
    let sphere = Sphere::synthetic(2, Spec::new(100));
    write_rows(
        Path::new(&path("sphere.csv")),
        "x,y,z",
        sphere.data.points().iter().map(|p| vec![p[0], p[1], p[2]]),
    );
    let pivot = Pivot::synthetic(2, Spec::new(40).with_max_tilt_deg(30.0));
    write_rows(
        Path::new(&path("pivot.csv")),
        "tx,ty,tz,qw,qx,qy,qz",
        pivot.data.arm_poses().iter().map(pose_cells),
    );
    write_camera(Path::new(&path("camera.csv")), 6, 2);
    write_rig(Path::new(&path("rig.csv")), 8, 1);
    let (graph, _) = nlls::problems::pose_graph::PoseGraph::synthetic_3d(60, 0.02, 0.004, 1);
    graph
        .write_g2o(Path::new(&path("graph.g2o")), graph.vertices())
        .unwrap();
    write_hand_eye_corners(
        Path::new(&path("hec")),
        nlls::problems::hand_eye_poses::Setup::EyeToHand,
        1,
    );
    write_poses(Path::new(&path("poses.csv")), Setup::EyeToHand, 30, 5);
    BalProblem::synthetic(6, 200, 4, 0.5, 3)
        .1
        .write(Path::new(&path("scene.txt")))
        .unwrap();

    let size = ["--image-size", "1280x1024"];
    let fits: Vec<(&str, Vec<&str>)> = vec![
        ("hand-eye-v2", vec!["hand-eye", "he.csv"]),
        (
            "hand-eye-v1",
            vec!["hand-eye", "he.csv", "--marker", &marker],
        ),
        (
            "registration",
            vec!["registration", "reg.csv", "--loss", "huber:0.01"],
        ),
        ("plane", vec!["plane", "plane.csv"]),
        ("sphere", vec!["sphere", "sphere.csv"]),
        ("pivot", vec!["pivot", "pivot.csv"]),
        ("camera", vec!["camera", "camera.csv", size[0], size[1]]),
        ("rig", vec!["rig", "rig.csv"]),
        (
            "hand-eye-corners",
            vec![
                "hand-eye-corners",
                "hec.corners.csv",
                "--arm-poses",
                "hec.poses.csv",
                "--setup",
                "eye-to-hand",
                "--arm-noise",
                "0.0001,0.02",
            ],
        ),
        (
            "hand-eye-poses",
            vec!["hand-eye-poses", "poses.csv", "--setup", "eye-to-hand"],
        ),
        ("bal", vec!["bal", "scene.txt"]),
        (
            "pose-graph",
            vec!["pose-graph", "graph.g2o", "--write-g2o", "out.g2o"],
        ),
    ];
    // Run in the files' folder, so that the words name them.
    let run = |command: &str, words: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_nlls"))
            .current_dir(&dir)
            .arg(command)
            .args(words)
            .arg("--json")
            .output()
            .expect("the binary runs");
        json_of(&out)
    };
    let check = |what: &str, v: &Value| {
        if validator.is_valid(v) {
            return;
        }
        // Say why against the part of the schema the object's command names.
        let mut part = schema.clone();
        part.as_object_mut().unwrap().remove("oneOf");
        part["$ref"] = Value::from(format!(
            "#/$defs/{}",
            v["command"].as_str().unwrap_or("fit")
        ));
        let errors: Vec<String> = jsonschema::validator_for(&part)
            .unwrap()
            .iter_errors(v)
            .map(|e| format!("{e} at {}", e.instance_path()))
            .collect();
        panic!("{what}: {errors:#?}");
    };
    for (problem, words) in &fits {
        let v = run("fit", words);
        check(problem, &v);
        assert_eq!(v["problem"], *problem);
        assert_eq!(v["command"], "fit");
        // The shared keys hold what the deprecated ones held.
        let rms = v["rms"]["value"].as_f64().unwrap();
        assert!(rms.is_finite() && rms >= 0.0, "{problem}: rms {rms}");
        let outliers = &v["outliers"];
        let rows = outliers["rows"].as_array().unwrap();
        assert_eq!(rows.len(), outliers["sigmas"].as_array().unwrap().len());
        let threshold = outliers["threshold_sigmas"].as_f64().unwrap();
        for s in outliers["sigmas"].as_array().unwrap() {
            assert!(s.as_f64().unwrap() > threshold, "{problem}: {outliers}");
        }
        for old in [
            "outlier_rows",
            "flagged_rows",
            "flagged_corners",
            "outlier_observations",
        ] {
            if !v[old].is_null() {
                assert_eq!(&v[old], &outliers["rows"], "{problem}: {old}");
            }
        }
        assert_eq!(
            v["timings"]["solve_seconds"], v["solve_seconds"],
            "{problem}"
        );
        if let Some(c) = v["covariance"].as_object() {
            let n = c["order"].as_array().unwrap().len();
            let m = c["matrix"].as_array().unwrap();
            assert_eq!(m.len(), n, "{problem}");
            assert!(m.iter().all(|r| r.as_array().unwrap().len() == n));
            // The diagonal is the squares of the standard errors of the coordinates.
            for (i, r) in m.iter().enumerate() {
                assert!(r[i].as_f64().unwrap() >= 0.0, "{problem}: {c:?}");
            }
        } else {
            assert!(
                problem == &"bal" || problem == &"pose-graph",
                "{problem} has no covariance"
            );
        }
    }
    // The covariance's diagonal against the standard errors it gives (sphere: the centre's x).
    let v = run("fit", &["sphere", "sphere.csv"]);
    let var = v["covariance"]["matrix"][0][0].as_f64().unwrap();
    let se = v["std_errors"]["center"][0].as_f64().unwrap();
    assert!((var.sqrt() - se).abs() <= 1e-12 * se, "{var} vs {se}");
    assert_eq!(v["covariance"]["order"][0], "center.x");

    let plan = run("plan", &["plane", "plane.csv", "--sample", "40"]);
    check("plan", &plan);
    let bench = run("bench", &["jacobians", "sphere", "sphere.csv"]);
    check("bench", &bench);
    // The sample the README links to follows it too.
    let sample = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/cli-sample.md"),
    )
    .unwrap();
    let block = sample
        .split("```json\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("docs/cli-sample.md has a JSON sample");
    check("docs/cli-sample.md", &serde_json::from_str(block).unwrap());
    // A fit's object is not a plan's: the schema tells them apart.
    let mut wrong = run("fit", &["plane", "plane.csv"]);
    wrong["command"] = serde_json::json!("plan");
    assert!(!validator.is_valid(&wrong));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn pose_graph_takes_its_start_and_gauge_and_names_a_free_one() {
    let dir = temp_dir("pose-graph-init");
    let (graph, _) = nlls::problems::pose_graph::PoseGraph::synthetic_manhattan(600, 0.05, 0.02, 2);
    let file = dir.join("m.g2o");
    graph.write_g2o(&file, graph.vertices()).unwrap();
    let f = file.to_str().unwrap();
    let v = json_of(&nlls(&[
        "fit",
        "pose-graph",
        f,
        "--init",
        "chordal",
        "--gauge",
        "free",
        "--json",
    ]));
    assert_eq!(v["extras"]["init"], "chordal");
    assert_eq!(v["extras"]["gauge"], "free");
    assert_eq!(v["extras"]["free_directions"], 3);
    assert!(v["timings"]["start_seconds"].as_f64().unwrap() > 0.0);
    let warnings = v["warnings"].as_array().unwrap();
    assert!(
        warnings.iter().any(|w| w
            .as_str()
            .unwrap()
            .contains("3 direction(s) the edges do not determine")),
        "{warnings:?}"
    );
    let held = json_of(&nlls(&[
        "fit",
        "pose-graph",
        f,
        "--gauge",
        "prior:0.001,0.0001",
        "--json",
    ]));
    assert_eq!(held["extras"]["free_directions"], 0);
    let chi2 = |v: &Value| v["extras"]["chi2"].as_f64().unwrap();
    assert!((chi2(&held) / chi2(&v) - 1.0).abs() < 1e-6);
    // Refused: an unknown start, a prior without two positive σ, a gauge for another kind.
    for (words, says) in [
        (vec!["--init", "spanning"], "unknown pose-graph start"),
        (vec!["--gauge", "prior:0,1"], "two positive"),
        (vec!["--gauge", "held"], "unknown gauge"),
    ] {
        let mut all = vec!["fit", "pose-graph", f];
        all.extend(words);
        let out = nlls(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(says), "{err}");
    }
    let out = nlls(&["fit", "plane", f, "--gauge", "free"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("apply to pose-graph"));
}

/// A module's analytic Jacobian is optional: by default `nlls fit` takes it where the module
/// has one and dual numbers otherwise (`--jacobian analytic` insists on it).
#[test]
fn the_default_jacobian_falls_back_to_dual_numbers() {
    use nlls::cli::fit::{JacobianArg, parse_fit_args};
    use nlls::solvers::JacobianSource;
    let args = parse_fit_args(["sphere", "points.csv"]).unwrap();
    assert_eq!(args.jacobian, JacobianArg::Auto);
    assert_eq!(JacobianSource::from(args.jacobian), JacobianSource::Auto);
    let args = parse_fit_args(["sphere", "points.csv", "--jacobian", "analytic"]).unwrap();
    assert_eq!(
        JacobianSource::from(args.jacobian),
        JacobianSource::Analytic
    );
}
