#!/usr/bin/env python3
"""nlls.least_squares against scipy.optimize.least_squares(method="lm"), side by side.

    python3 scripts/compare_scipy.py            # prints the table
    python3 scripts/compare_scipy.py --write    # also writes it into BENCHMARKS.md

Runs in an environment with the package installed (`pip install ./python`) and SciPy. Every
Moré–Garbow–Hillstrom problem (python/tests/mgh.py, the set of tests/mgh.rs) from x0 and
10·x0, and every NIST StRD problem (python/tests/nist.py on ../shared/data/nist, when it is
there) from both starts; both solvers with forward differences (SciPy "lm"'s default,
MINPACK's lmdif) and their default tolerances. Evaluations are the calls of the residual
function, counted by a wrapper (SciPy's `nfev` for "lm" leaves out the calls of its
differences); wall time is the best of --repeat interleaved runs of each. A NIST run is at
the minimum when its residual sum of squares agrees with the certified one to 6 digits.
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
from nist import MODELS, load, lre  # noqa: E402

NIST = os.path.join(ROOT, os.pardir, "shared", "data", "nist")


def problems():
    """(name, start label, fun, start, is_minimum) for every run."""
    for name, fun, x0, minima in CASES:
        for scale in (1, 10):
            yield (name, f"{scale}·x0", fun, np.asarray(x0, dtype=float) * scale,
                   lambda f, minima=minima: at_a_minimum(f, minima))
    if os.path.isdir(NIST):
        for path in sorted(os.listdir(NIST)):
            if not path.endswith(".dat"):
                continue
            name, x, y, starts, _, rss = load(os.path.join(NIST, path))
            model = MODELS[name]
            fun = lambda b, x=x, y=y, model=model: y - model(b, x)
            for k, start in enumerate(starts):
                yield (f"NIST {name}", f"start {k + 1}", fun, start,
                       lambda f, rss=rss: lre(f, rss) >= 6)


def counted(fun):
    calls = [0]

    def f(x):
        calls[0] += 1
        return fun(x)

    return f, calls


def timed(run, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - t)
    return out, best


def compare(repeat, damping):
    rows = []
    for name, label, fun, start, is_minimum in problems():
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            f, calls = counted(fun)
            try:
                kw = {} if damping is None else {"damping": damping}
                ours, t_ours = timed(lambda: nlls.least_squares(f, start, **kw), repeat)
                f_ours, nfev_ours = 2 * ours.cost, calls[0] // repeat
            except Exception as e:  # a failed solve is a row of the table
                f_ours, nfev_ours, t_ours = float("nan"), 0, float("nan")
                print(f"nlls {name} {label}: {e}", file=sys.stderr)
            f, calls = counted(fun)
            try:
                ref, t_ref = timed(lambda: scipy.optimize.least_squares(f, start, method="lm"), repeat)
                f_ref, nfev_ref = 2 * ref.cost, calls[0] // repeat
            except Exception as e:
                f_ref, nfev_ref, t_ref = float("nan"), 0, float("nan")
                print(f"scipy {name} {label}: {e}", file=sys.stderr)
        rows.append(dict(name=name, start=label, f_ours=f_ours, f_ref=f_ref,
                         ok_ours=is_minimum(f_ours), ok_ref=is_minimum(f_ref),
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
        f"- SciPy's \"lm\" reaches a known minimum (MGH; the certified one for NIST) on {len(both)} of {len(rows)} runs; nlls reaches "
        f"one on {same} of those ({sum(r['ok_ours'] for r in rows)} of {len(rows)} in all).",
        f"- Calls of the residual function no more than SciPy's on {fewer} of the {len(both)} "
        f"({100 * fewer / max(len(both), 1):.0f} %).",
        f"- Wall time nlls / SciPy: median {np.median(ratios):.2f}, "
        f"geometric mean {np.exp(np.mean(np.log(ratios))):.2f} over the {len(ratios)} runs both solve.",
    ]
    for suite, of_suite in (("MGH", lambda r: not r["name"].startswith("NIST")),
                            ("NIST", lambda r: r["name"].startswith("NIST"))):
        part = [r for r in rows if of_suite(r)]
        if part:
            out.append(f"- {suite}: at the minimum nlls {sum(r['ok_ours'] for r in part)}, SciPy "
                       f"{sum(r['ok_ref'] for r in part)} of {len(part)} runs.")
    out += [
        "",
        "| problem | start | f nlls | f SciPy | calls nlls | calls SciPy | time nlls / SciPy |",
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
    ap.add_argument("--damping", default=None, choices=["auto", "running-max", "jacobian"],
                    help="nlls' LM damping scaling (default: least_squares' own default)")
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
