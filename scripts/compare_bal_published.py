#!/usr/bin/env python3
"""nlls against Ceres' bundle adjuster on BAL files with the published files' quirks.

`make_bal.py` never puts a point behind a camera; the published files do (the first Ladybug file
has 31 such observations at its start), and they have far points, two-view points, weakly seen
cameras and coordinates in the thousands. `examples/make_bal.rs` (`BalProblem::with_quirks`)
makes files with all of these. Needs the Ceres anchor (`shared/anchors/build.sh` builds
/tmp/nlls-anchors/cpp/bal_anchor). Then

    python3 scripts/compare_bal_published.py [--seeds 1,2,3,4,5] [--cameras 49] [--points 7776]
                                             [--data /tmp/nlls-bal-published] [--update BENCHMARKS.md]

builds nlls and the generator (`cargo build --release --bin nlls --example make_bal`), writes one
file per seed, and solves each from the same start with the same tolerances (Ceres' defaults,
which `nlls fit bal` takes): Ceres with DENSE_SCHUR, SPARSE_SCHUR and ITERATIVE_SCHUR, nlls with
its own choice and with iterative-schur, one thread, each in a fresh process. It prints one row
per seed: the observations behind a camera at the start and at nlls' solution, each solver's
final cost and termination, nlls' final cost against Ceres' lowest (relative), and the times.
`--update FILE` writes the table between the `<!-- generated:bal-published -->` markers.

Target (issue 41): nlls' final cost <= Ceres' lowest x (1 + 1e-6) on every seed; never a refusal
or a failed solve where Ceres converges.
"""
import argparse
import datetime
import json
import os
import subprocess
import sys

from compare_bal import write_section

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
CERES = ["DENSE_SCHUR", "SPARSE_SCHUR", "ITERATIVE_SCHUR"]


def run_json(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    lines = [l for l in p.stdout.splitlines() if l.strip().startswith("{")]
    if not lines:
        return {"error": (p.stderr.strip().splitlines() or ["no output"])[-1], "code": p.returncode}
    out = json.loads(lines[-1])
    out["code"] = p.returncode
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--cameras", type=int, default=49)
    ap.add_argument("--points", type=int, default=7776)
    ap.add_argument("--data", default="/tmp/nlls-bal-published")
    ap.add_argument("--ceres", default="/tmp/nlls-anchors/cpp/bal_anchor")
    ap.add_argument("--update", help="write the table into this file's generated:bal-published section")
    args = ap.parse_args()
    if not os.path.exists(args.ceres):
        sys.exit(f"{args.ceres} is missing (shared/anchors/build.sh)")
    subprocess.run(["cargo", "build", "--release", "--bin", "nlls", "--example", "make_bal"],
                   cwd=ROOT, check=True, capture_output=True)
    nlls = os.path.join(ROOT, "target", "release", "nlls")
    make = os.path.join(ROOT, "target", "release", "examples", "make_bal")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    rows = []
    for seed in [int(s) for s in args.seeds.split(",")]:
        path = subprocess.run([make, "--cameras", str(args.cameras), "--points", str(args.points),
                               "--seed", str(seed), "--out", args.data],
                              check=True, capture_output=True, text=True).stdout.strip()
        with open(path[:-4] + ".json") as f:
            meta = json.load(f)
        ceres = {ls: run_json([args.ceres, "--bal", path, "--linear_solver", ls, "--threads", "1"])
                 for ls in CERES}
        auto = run_json([nlls, "fit", "bal", path, "--json", "--threads", "1"])
        iterative = run_json([nlls, "fit", "bal", path, "--json", "--threads", "1",
                              "--linear-solver", "iterative-schur"])
        converged = {k: v for k, v in ceres.items() if v.get("termination") == "CONVERGENCE"}
        lowest = min(v["final_cost"] for v in (converged or ceres).values())
        fastest = min(ceres.values(), key=lambda v: v.get("solve_s", 1e9))
        row = {
            "seed": seed, "file": os.path.basename(path), "cameras": meta["cameras"],
            "points": meta["points"], "observations": meta["observations"],
            "behind_at_start": meta["behind_at_start"],
            "behind_at_solution": auto.get("behind_camera", {}).get("at_solution", {}).get("count"),
            "cost_at_truth": meta["cost_at_truth"],
            "ceres": {k: (v.get("final_cost"), v.get("termination"), v.get("solve_s")) for k, v in ceres.items()},
            "ceres_lowest": lowest,
            "nlls": (auto.get("final_cost"), auto.get("termination"), auto.get("solver_seconds"),
                     auto.get("linear_solver"), auto.get("error")),
            "nlls_iterative": (iterative.get("final_cost"), iterative.get("termination"),
                               iterative.get("solver_seconds"), iterative.get("error")),
            "nlls_rel": (auto["final_cost"] - lowest) / lowest if "final_cost" in auto else None,
            "iterative_rel": ((iterative["final_cost"] - ceres["ITERATIVE_SCHUR"]["final_cost"])
                              / ceres["ITERATIVE_SCHUR"]["final_cost"]) if "final_cost" in iterative else None,
            "time_ratio": auto["solver_seconds"] / fastest["solve_s"] if "solver_seconds" in auto else None,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    lines = [
        f"Measured {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC at commit {commit} "
        f"with `python3 scripts/compare_bal_published.py --seeds {args.seeds} --cameras {args.cameras} "
        f"--points {args.points}` (files of `examples/make_bal.rs`; one thread, one run each).",
        "",
        "| seed | cameras / points / obs | behind a camera: start / nlls' solution | Ceres DENSE / SPARSE / ITERATIVE final cost "
        "| nlls (its choice) final cost | nlls − Ceres' lowest (relative) | nlls iterative-schur − Ceres ITERATIVE (relative) "
        "| nlls / Ceres' fastest, time |",
        "|---:|---|---:|---|---|---:|---:|---:|",
    ]
    for r in rows:
        c = " / ".join(f"{v[0]:.6f}" if v[0] is not None else "failed" for v in r["ceres"].values())
        n = r["nlls"]
        fmt = lambda v: "—" if v is None else f"{v:.1e}"
        lines.append(
            f"| {r['seed']} | {r['cameras']} / {r['points']} / {r['observations']} | "
            f"{r['behind_at_start']} / {r['behind_at_solution']} | {c} | "
            f"{n[0]:.6f} ({n[3]}, {n[1]}) | {fmt(r['nlls_rel'])} | {fmt(r['iterative_rel'])} | "
            f"{fmt(r['time_ratio']) if r['time_ratio'] is None else format(r['time_ratio'], '.2f')} |")
    worst = max((r["nlls_rel"] for r in rows if r["nlls_rel"] is not None), default=None)
    failed = [r["seed"] for r in rows if r["nlls"][4] or r["nlls"][1] not in ("function_tolerance",
                                                                              "gradient_tolerance",
                                                                              "parameter_tolerance")]
    lines += ["", f"- worst nlls − Ceres' lowest: {worst:.1e} (target ≤ 1e-6); seeds where nlls "
                  f"failed or did not converge: {failed or 'none'}."]
    table = "\n".join(lines)
    print(table)
    if args.update:
        write_section(args.update, "bal-published", table)


if __name__ == "__main__":
    main()
