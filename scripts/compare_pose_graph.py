#!/usr/bin/env python3
"""nlls fit pose-graph against Ceres' pose_graph_3d anchor on the same g2o files, interleaved.

Needs a release build of nlls and the anchors built (`shared/anchors/build.sh`; the binary's
path with --ceres):

    python3 scripts/compare_pose_graph.py [--files F.g2o,...]
                                          [--shapes sphere:20x20,sphere:50x50,garage:4x50,...]
                                          [--rounds 3] [--ceres PATH] [--update BENCHMARKS.md]

generates `scripts/make_pose_graph.py --shape S --rings R --per-ring P` where no --files are
given, then
per round runs, file by file, the anchor (`--threads 1`, LM + SPARSE_NORMAL_CHOLESKY with
SuiteSparse, tolerances 1e-10/1e-12/1e-10) and `nlls fit pose-graph --threads 1` with the same
tolerances, back to back in alternating order. One row per file: both final costs and nlls's
relative excess, the iterations, the median solve times and the median of the rounds' ratios;
then the linear solver's share: nlls' factorizations with their solves against Ceres'
`linear_solver_time_in_seconds` (CHOLMOD's factorizations, its solves and the forming of JᵀJ,
which nlls does in its linearization pass, given beside), per linear solve; and the orderings'
study: nlls' factorizations with --ordering amd and nesdis (the ones `auto` chooses between),
run in the same rounds.
`--update FILE` writes the `<!-- generated:pose-graph -->` section.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

from compare_bal import stamp, write_section
from compare_camera import run_json

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TOL = ["--function-tolerance", "1e-10", "--gradient-tolerance", "1e-12", "--parameter-tolerance", "1e-10"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", default="")
    ap.add_argument("--shapes", default="sphere:20x20,sphere:50x50,sphere:100x100,garage:4x50,garage:5x250")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ceres", default="/tmp/nlls-anchors/cpp/pose_graph_anchor")
    ap.add_argument("--data", default="/tmp/nlls-pg")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update")
    args = ap.parse_args()
    files = [f for f in args.files.split(",") if f]
    if not files:
        for shape in args.shapes.split(","):
            kind, size = shape.split(":")
            r, p = size.split("x")
            files.append(subprocess.run([sys.executable, os.path.join(HERE, "make_pose_graph.py"), "--shape", kind,
                                         "--rings", r, "--per-ring", p, "--out", args.data],
                                        check=True, capture_output=True, text=True).stdout.strip())
    orderings = ["amd", "nesdis"]
    res = {f: {"ceres": [], "nlls": [], **{o: [] for o in orderings}} for f in files}
    for k in range(args.rounds):
        for f in files:
            runs = [("ceres", [args.ceres, "--g2o", f, "--threads", "1"]),
                    ("nlls", [args.nlls, "fit", "pose-graph", f, "--json", "--quiet", "--threads", "1"] + TOL)]
            if k % 2:
                runs.reverse()
            runs += [(o, [args.nlls, "fit", "pose-graph", f, "--json", "--quiet", "--threads", "1", "--ordering", o] + TOL)
                     for o in orderings]
            for name, cmd in runs:
                res[f][name].append(run_json(cmd))
        print(f"round {k + 1}/{args.rounds} done", file=sys.stderr)
    rows = ["| file | poses / edges | cost nlls | cost Ceres | nlls / Ceres − 1 | iterations nlls / Ceres | "
            "time nlls (s) | time Ceres (s) | ratio |", "|" + "---|" * 9]
    worst = 0.0
    for f in files:
        c, o = res[f]["ceres"], res[f]["nlls"]
        ratio = statistics.median(x["timings"]["solve_seconds"] / y["solve_s"] for x, y in zip(o, c))
        worst = max(worst, ratio)
        excess = o[-1]["final_cost"] / c[-1]["final_cost"] - 1
        rows.append(f"| {os.path.basename(f)} | {c[-1]['vertices']} / {c[-1]['edges']} | {o[-1]['final_cost']:.10g} | "
                    f"{c[-1]['final_cost']:.10g} | {excess:+.1e} | {o[-1]['iterations']} / {c[-1]['iterations']} | "
                    f"{statistics.median(x['timings']['solve_seconds'] for x in o):.3f} | "
                    f"{statistics.median(x['solve_s'] for x in c):.3f} | {ratio:.3f} |")
    split = ["| file | nlls factor + solve (s) | nlls linearization (s) | Ceres linear solver (s) | per solve, "
             "nlls / Ceres | with nlls' linearization |", "|" + "---|" * 6]
    worst_linear = 0.0
    for f in files:
        c, o = res[f]["ceres"], res[f]["nlls"]

        def per_solve(x, y, with_jacobian=False):
            ours = x["timings"]["linear_solver_seconds"] + (x["timings"]["jacobian_seconds"] if with_jacobian else 0.0)
            return (ours / x["iterations"]) / (y["linear_solver_s"] / y["iterations"])

        lin = statistics.median(per_solve(x, y) for x, y in zip(o, c))
        both = statistics.median(per_solve(x, y, True) for x, y in zip(o, c))
        worst_linear = max(worst_linear, lin)
        split.append(f"| {os.path.basename(f)} | {statistics.median(x['timings']['linear_solver_seconds'] for x in o):.3f} | "
                     f"{statistics.median(x['timings']['jacobian_seconds'] for x in o):.3f} | "
                     f"{statistics.median(x['linear_solver_s'] for x in c):.3f} | {lin:.3f} | {both:.3f} |")
    study = ["| file | factor + solve per solve, amd (ms) | nesdis (ms) | auto's choice (ms) | total solve amd / nesdis / auto (s) |",
             "|" + "---|" * 5]
    for f in files:
        def ms(name):
            return statistics.median(1e3 * x["timings"]["linear_solver_seconds"] / x["iterations"] for x in res[f][name])

        def total(name):
            return statistics.median(x["timings"]["solve_seconds"] for x in res[f][name])

        study.append(f"| {os.path.basename(f)} | {ms('amd'):.1f} | {ms('nesdis'):.1f} | {ms('nlls'):.1f} | "
                     f"{total('amd'):.3f} / {total('nesdis'):.3f} / {total('nlls'):.3f} |")
    when, commit, cmd = stamp("compare_pose_graph.py")
    text = (f"{when}, commit {commit}, `{cmd}` ({args.rounds} interleaved rounds, one thread each; ratio: the median "
            f"of the rounds' ratios). Worst ratio {worst:.3f}.\n\n" + "\n".join(rows) + "\n\n"
            f"The linear solver per linear solve (one per iteration, accepted or not); worst {worst_linear:.3f}. "
            "Ceres' time also forms JᵀJ, which nlls does in its linearization pass: the last column adds that whole "
            "pass (residuals and Jacobians too) to nlls' side.\n\n" + "\n".join(split) + "\n\n"
            "The orderings (the supernodal factorization in each):\n\n" + "\n".join(study) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "pose-graph", text.rstrip("\n"))


if __name__ == "__main__":
    main()
