#!/usr/bin/env python3
"""nlls.least_squares against scipy.optimize.least_squares(method="lm"), side by side.

    python3 scripts/compare_scipy.py            # prints the table
    python3 scripts/compare_scipy.py --write    # also writes it into BENCHMARKS.md

Runs in an environment with the package installed (`pip install ./python`) and SciPy. Every
Moré–Garbow–Hillstrom problem (python/tests/mgh.py, the set of tests/mgh.rs) from x0 and
10·x0, both with forward differences (SciPy "lm"'s default, MINPACK's lmdif) and both with
their default tolerances; wall time is the best of --repeat interleaved runs of each.
"""
import argparse
import os
import re
import subprocess
import sys
import time
import warnings

import numpy as np
import scipy.optimize

import nlls

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "python", "tests"))
from mgh import CASES, at_a_minimum  # noqa: E402


def timed(run, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - t)
    return out, best


def compare(repeat, damping):
    rows = []
    for name, fun, x0, minima in CASES:
        for scale in (1, 10):
            start = np.asarray(x0, dtype=float) * scale
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    ours, t_ours = timed(lambda: nlls.least_squares(fun, start, damping=damping), repeat)
                    f_ours, nfev_ours = 2 * ours.cost, ours.nfev
                except Exception as e:  # a failed solve is a row of the table
                    f_ours, nfev_ours, t_ours = float("nan"), 0, float("nan")
                    print(f"nlls {name} {scale}x0: {e}", file=sys.stderr)
                try:
                    ref, t_ref = timed(lambda: scipy.optimize.least_squares(fun, start, method="lm"), repeat)
                    f_ref, nfev_ref = 2 * ref.cost, ref.nfev
                except Exception as e:
                    f_ref, nfev_ref, t_ref = float("nan"), 0, float("nan")
                    print(f"scipy {name} {scale}x0: {e}", file=sys.stderr)
            rows.append(dict(name=name, start=f"{scale}·x0", f_ours=f_ours, f_ref=f_ref,
                             ok_ours=at_a_minimum(f_ours, minima), ok_ref=at_a_minimum(f_ref, minima),
                             nfev_ours=nfev_ours, nfev_ref=nfev_ref, t_ours=t_ours, t_ref=t_ref))
    return rows


def table(rows, repeat):
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    both = [r for r in rows if r["ok_ref"]]
    same = sum(r["ok_ours"] for r in both)
    fewer = sum(r["ok_ours"] and r["nfev_ours"] <= r["nfev_ref"] for r in both)
    ratios = [r["t_ours"] / r["t_ref"] for r in both if r["ok_ours"]]
    out = [
        f"Measured {when} at commit {commit} with `python3 scripts/compare_scipy.py --repeat {repeat}` "
        f"(SciPy {scipy.__version__}, NumPy {np.__version__}).",
        "",
        f"- SciPy's \"lm\" reaches a known minimum on {len(both)} of {len(rows)} runs; nlls reaches "
        f"one on {same} of those ({sum(r['ok_ours'] for r in rows)} of {len(rows)} in all).",
        f"- Function evaluations no more than SciPy's on {fewer} of the {len(both)} "
        f"({100 * fewer / max(len(both), 1):.0f} %).",
        f"- Wall time nlls / SciPy: median {np.median(ratios):.2f}, "
        f"geometric mean {np.exp(np.mean(np.log(ratios))):.2f} over the {len(ratios)} runs both solve.",
        "",
        "| problem | start | f nlls | f SciPy | nfev nlls | nfev SciPy | time nlls / SciPy |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    mark = lambda ok: "" if ok else " ✗"
    for r in rows:
        out.append(
            f"| {r['name']} | {r['start']} | {r['f_ours']:.6g}{mark(r['ok_ours'])} | "
            f"{r['f_ref']:.6g}{mark(r['ok_ref'])} | {r['nfev_ours']} | {r['nfev_ref']} | "
            f"{r['t_ours'] / r['t_ref']:.2f} |"
        )
    out.append("")
    out.append("✗: not at a known minimum of the problem.")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--write", action="store_true", help="write the table into BENCHMARKS.md")
    ap.add_argument("--damping", default="running-max", choices=["running-max", "jacobian"],
                    help="nlls' LM damping scaling (MINPACK's, the default, or Ceres')")
    args = ap.parse_args()
    body = table(compare(args.repeat, args.damping), args.repeat)
    print(body)
    if args.write:
        path = os.path.join(ROOT, "BENCHMARKS.md")
        text = open(path).read()
        name = "python-scipy"
        if f"<!-- generated:{name} -->" not in text:
            text += (f"\n## Python: nlls.least_squares against SciPy\n\n"
                     f"<!-- generated:{name} -->\n<!-- end:{name} -->\n")
        pattern = re.compile(rf"(<!-- generated:{name} -->\n).*?(<!-- end:{name} -->)", re.S)
        text = pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)
        open(path, "w").write(text)


if __name__ == "__main__":
    main()
