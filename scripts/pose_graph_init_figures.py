#!/usr/bin/env python3
"""Where a pose graph's fit starts: M3500-like 2-D graphs fitted from the file's odometry, the
spanning-tree odometry and the chordal relaxation, against the fit started at the truth.

    python3 scripts/pose_graph_init_figures.py [--seeds 5] [--sigma-r 0.06,0.1]
                                               [--update BENCHMARKS.md]

For each heading noise and seed, `scripts/make_pose_graph.py --shape manhattan --poses 3500
--sigma-t 0.05 --sigma-r S --truth` writes the graph (3 500 poses, about 5 450 edges, starting
from the composed odometry) and its true poses; `nlls fit pose-graph` fits it from the truth and
with `--init file|odometry|chordal` (Ceres' tolerances). A start reaches the minimum when its χ²
is within 1e-6 of the truth-started fit's. One row per noise level: how many seeds each start
reaches, the worst χ² excess over the truth's, the median iterations and solve seconds, and
how many of the fits that missed carry the warning that suggests `--init chordal`.
`--update FILE` writes the `<!-- generated:pose-graph-init -->` section.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

from compare_bal import stamp, write_section

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TOL = ["--function-tolerance", "1e-10", "--gradient-tolerance", "1e-12", "--parameter-tolerance", "1e-10"]
STARTS = ["file", "odometry", "chordal"]


def run_json(cmd):
    """The JSON of a fit, usable or not (exit 0 or 1)."""
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode not in (0, 1):
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    return json.loads([l for l in p.stdout.splitlines() if l.strip().startswith("{")][-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sigma-r", default="0.06,0.1")
    ap.add_argument("--data", default="/tmp/nlls-pg-init")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update")
    args = ap.parse_args()
    rows = ["| heading σ (rad) | start | reaches the minimum | worst χ² / χ²(truth start) − 1 | iterations (median) | "
            "solve s (median) | misses warned |", "|" + "---|" * 7]
    for sr in args.sigma_r.split(","):
        out = {s: [] for s in STARTS}
        for seed in range(1, args.seeds + 1):
            f = subprocess.run([sys.executable, os.path.join(HERE, "make_pose_graph.py"), "--shape", "manhattan",
                                "--poses", "3500", "--sigma-t", "0.05", "--sigma-r", sr, "--seed", str(seed),
                                "--truth", "--out", args.data], check=True, capture_output=True, text=True).stdout.strip()
            best = run_json([args.nlls, "fit", "pose-graph", f[:-4] + ".truth.g2o", "--json", "--quiet"] + TOL)
            for s in STARTS:
                v = run_json([args.nlls, "fit", "pose-graph", f, "--init", s, "--json", "--quiet"] + TOL)
                excess = v["extras"]["chi2"] / best["extras"]["chi2"] - 1
                warned = any("--init chordal" in w for w in v["warnings"])
                out[s].append((excess, v["iterations"], v["timings"]["solve_seconds"], warned, v["usable"]))
            print(f"σ_r {sr} seed {seed} done", file=sys.stderr)
        for s in STARTS:
            r = out[s]
            reached = sum(1 for e in r if abs(e[0]) < 1e-6)
            misses = [e for e in r if abs(e[0]) >= 1e-6]
            warned = f"{sum(1 for e in misses if e[3])} of {len(misses)}" if misses else "–"
            rows.append(f"| {sr} | {s} | {reached} of {len(r)} | {max(e[0] for e in r):.2e} | "
                        f"{statistics.median(e[1] for e in r):g} | {statistics.median(e[2] for e in r):.3f} | {warned} |")
    when, commit, cmd = stamp("pose_graph_init_figures.py")
    text = (f"{when}, commit {commit}, `{cmd}` (3 500 poses, translation σ 0.05 m, {args.seeds} seeds per heading "
            "noise; the minimum: the fit started at the true poses).\n\n" + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "pose-graph-init", text.rstrip("\n"))


if __name__ == "__main__":
    main()
