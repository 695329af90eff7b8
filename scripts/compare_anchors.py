#!/usr/bin/env python3
"""nlls against the reference solvers of shared/anchors, on the same generated files.

Builds nothing of the anchors: run `shared/anchors/build.sh` (and, for the Rust crates,
`cargo build --release` in shared/anchors/rust) first. Then

    python3 scripts/compare_anchors.py --sizes 1000,10000,100000 --repeat 5

generates the data with shared/bench/make_datasets.py (seed 1), runs `shared/anchors/run.sh`
(Ceres DENSE_QR / DENSE_NORMAL_CHOLESKY / tight, Eigen closed forms; SciPy with --scipy) and the
Rust anchors if built, runs `nlls fit ... --json --repeat K` on the same files with the same
start, and prints one table row per problem and size: median solve times, nlls / reference
ratios and the final-cost difference against the best reference cost.

Targets (issue 6): hand-eye ver.2 from the shared start <= 0.1 x Ceres' fastest (<= 0.5 x with the
dual-number Jacobian, the row "hand_eye_v2 autodiff"); registration
and ver.1 without a guess <= 2 x Eigen::umeyama; plane <= 2 x the eigenvector closed form.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))


def run(cmd, env=None):
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    return p.returncode, p.stdout, p.stderr


def json_lines(text):
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return out


def nlls_fit(binary, kind, csv, extra, repeat):
    code, out, err = run([binary, "fit", kind, csv, "--json", "--repeat", str(repeat)] + extra)
    if code != 0:
        return {"error": err.strip()}
    return json.loads(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", default="/tmp/nlls-compare")
    ap.add_argument("--scipy", action="store_true", help="also run the SciPy anchors")
    ap.add_argument("--json", help="write every result line to this file")
    ap.add_argument("--no-rust", action="store_true", help="skip the Rust-crate anchors (slow at 10^6)")
    args = ap.parse_args()

    binary = os.path.join(ROOT, "target", "release", "nlls")
    if not os.path.exists(binary):
        subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    run_sh = os.path.join(SHARED, "anchors", "run.sh")
    make = os.path.join(SHARED, "bench", "make_datasets.py")
    build = os.environ.get("ANCHORS_BUILD", "/tmp/nlls-anchors")
    rust_anchor = os.path.join(build, "rust-target", "release", "rust-anchors")
    os.makedirs(args.data, exist_ok=True)

    rows, records = [], []
    for n in [int(s) for s in args.sizes.split(",")]:
        for kind in ("registration", "hand-eye", "plane"):
            stem = os.path.join(args.data, f"{kind.replace('-', '_')}_n{n}_s{args.seed}")
            if not os.path.exists(stem + ".csv"):
                subprocess.run([sys.executable, make, "--kind", kind, "--n", str(n), "--seed", str(args.seed),
                                "--out", args.data], check=True, capture_output=True)
            csv = stem + ".csv"
            env = dict(os.environ, REPEAT=str(args.repeat), WARMUP="1",
                       ONLY="ceres eigen scipy" if args.scipy else "ceres eigen")
            _, out, _ = run(["bash", run_sh, csv], env=env)
            anchors = json_lines(out)
            if os.path.exists(rust_anchor) and not args.no_rust:
                problems = {"registration": ["registration"], "hand-eye": ["hand-eye-v1", "hand-eye-v2"],
                            "plane": ["plane"]}[kind]
                for crate in ("levenberg-marquardt", "tiny-solver", "factrs", "apex-solver"):
                    for prob in problems:
                        _, o, _ = run([rust_anchor, "--crate", crate, "--problem", prob, "--repeat",
                                       str(args.repeat), csv])
                        anchors += json_lines(o)
            truth = json.load(open(stem + ".truth.json"))
            if kind == "hand-eye":
                problems = [("hand_eye_v1", ["--marker", ",".join(repr(v) for v in truth["h_p"])]),
                            ("hand_eye_v2", ["--init", stem + ".init.json"]),
                            # Ceres differentiates with jets: dual numbers against dual numbers.
                            ("hand_eye_v2", ["--init", stem + ".init.json", "--jacobian", "autodiff"])]
            else:
                problems = [(kind, [])]
            for problem, extra in problems:
                label = problem + (" autodiff" if "autodiff" in extra else "")
                res = nlls_fit(binary, kind, csv, extra, args.repeat)
                same = [a for a in anchors if a.get("problem", "").replace("-", "_") == problem and "solve_s" in a]
                ceres = [a for a in same if a["anchor"].startswith("ceres")]
                closed = [a for a in same if a["anchor"].startswith("eigen")]
                rust = [a for a in same if not a["anchor"].startswith(("ceres", "eigen", "scipy"))]
                costs = [a["final_cost"] for a in same if "final_cost" in a]
                best_cost = min(costs) if costs else float("nan")
                fastest = min(ceres, key=lambda a: a["solve_s"]) if ceres else None
                fastest_rust = min(rust, key=lambda a: a["solve_s"]) if rust else None
                t = res.get("solve_seconds", float("nan"))
                row = {
                    "problem": label, "n": n, "nlls_ms": t * 1e3,
                    "ceres_ms": fastest["solve_s"] * 1e3 if fastest else None,
                    "ceres_config": f"{fastest.get('linear_solver', '')}" if fastest else "",
                    "closed_ms": closed[0]["solve_s"] * 1e3 if closed else None,
                    "rust_ms": fastest_rust["solve_s"] * 1e3 if fastest_rust else None,
                    "rust_crate": fastest_rust["anchor"] if fastest_rust else "",
                    "nlls_cost": res.get("final_cost"), "best_reference_cost": best_cost,
                    "error": res.get("error"),
                }
                rows.append(row)
                records.append({"row": row, "anchors": same, "nlls": res})

    print(f"# nlls vs shared/anchors, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"{os.cpu_count()} cores, medians of {args.repeat} (one warm-up), one thread")
    print("| problem | n | nlls ms | Ceres fastest ms | nlls/Ceres | closed form ms | nlls/closed | fastest Rust crate ms | nlls/Rust | cost − best ref (rel) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        def ratio(x):
            return f"{r['nlls_ms'] / x:.3f}" if x else "–"
        def ms(x):
            return f"{x:.3f}" if x is not None else "–"
        c = r["nlls_cost"]
        rel = (c - r["best_reference_cost"]) / r["best_reference_cost"] if c is not None else float("nan")
        print(f"| {r['problem']} | {r['n']} | {ms(r['nlls_ms'])} | {ms(r['ceres_ms'])} {r['ceres_config']} | "
              f"{ratio(r['ceres_ms'])} | {ms(r['closed_ms'])} | {ratio(r['closed_ms'])} | "
              f"{ms(r['rust_ms'])} {r['rust_crate']} | {ratio(r['rust_ms'])} | {rel:+.1e} |"
              + (f" error: {r['error']}" if r["error"] else ""))
    if args.json:
        with open(args.json, "w") as f:
            for rec in records:
                f.write(json.dumps(rec) + "\n")


if __name__ == "__main__":
    main()
