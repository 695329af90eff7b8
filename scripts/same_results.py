#!/usr/bin/env python3
"""Two `nlls` binaries give the same results bit for bit: every fit kind, one and two threads,
the three Jacobian sources, `nlls nist` with each solver, and for the modules of rows a fit
from a guess, hand-eye ver.1 and `nlls plan`, with the timings left out.

    python3 scripts/same_results.py OLD_BINARY [NEW_BINARY] [--data /tmp/nlls-same]

For a change that must not move a result (a refactor): build the old commit into its own target
(`git worktree add /tmp/old REV && CARGO_TARGET_DIR=/tmp/old-target cargo build --release`;
for a REV before serde_json's `float_roundtrip` was a dependency's feature of its own, add
`--features serde_json/float_roundtrip`, or a guess read from `--init` can be 1 ulp off), then
compare. Files come from `../shared/bench/make_datasets.py` (every calibration kind, with
outliers, fitted plain and under huber) and `make_bal.py`; NEW_BINARY defaults to this tree's
`target/release/nlls`. Exit 1 on the first difference, naming the command and the key.

For a change that may move results by rounding only (sums taken in another order, fused
multiply-adds), `--relative TOL` accepts numbers within `|a − b| ≤ TOL·max(|a|, |b|, FLOOR)`
(`--floor`, default 1e-12, for values that are zero up to rounding) and reports each command's
largest relative difference and where it is; anything else (a key, a string, a flag, a count)
must still be equal.
"""
import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
TIMING = {"timings", "solve_seconds", "load_seconds", "total_seconds", "solver_seconds"}


def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in TIMING and not k.endswith("_seconds")}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


def first_difference(a, b, path="$"):
    if type(a) is not type(b):
        return path
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}"
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path} (length)"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b or (a != a and b != b) else path


def largest_difference(a, b, floor, path="$"):
    """(relative difference, path) of the numbers furthest apart, or (None, path) where the
    two differ in anything but a number's value."""
    if isinstance(a, bool) or isinstance(b, bool) or not (
            isinstance(a, (int, float)) and isinstance(b, (int, float))):
        if type(a) is not type(b):
            return None, path
    if isinstance(a, dict):
        worst = (0.0, path)
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return None, f"{path}.{k}"
            d = largest_difference(a[k], b[k], floor, f"{path}.{k}")
            if d[0] is None:
                return d
            worst = max(worst, d, key=lambda t: t[0])
        return worst
    if isinstance(a, list):
        if len(a) != len(b):
            return None, f"{path} (length)"
        worst = (0.0, path)
        for i, (x, y) in enumerate(zip(a, b)):
            d = largest_difference(x, y, floor, f"{path}[{i}]")
            if d[0] is None:
                return d
            worst = max(worst, d, key=lambda t: t[0])
        return worst
    if isinstance(a, float) or isinstance(b, float):
        if a == b or (a != a and b != b):
            return 0.0, path
        if a != a or b != b:
            return None, path
        return abs(a - b) / max(abs(a), abs(b), floor), path
    return (0.0, path) if a == b else (None, path)


def make(script, args, out):
    subprocess.run([sys.executable, os.path.join(SHARED, "bench", script), *args, "--out", out],
                   check=True, capture_output=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("old")
    ap.add_argument("new", nargs="?", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--data", default="/tmp/nlls-same")
    ap.add_argument("--relative", type=float, default=None,
                    help="accept numbers this close (relative), reporting the largest gap")
    ap.add_argument("--floor", type=float, default=1e-12)
    args = ap.parse_args()
    d = args.data
    os.makedirs(d, exist_ok=True)
    for kind in ("hand-eye", "registration", "plane"):
        make("make_datasets.py", ["--kind", kind, "--n", "500", "--seed", "3", "--outliers", "0.05"], d)
    make("make_datasets.py", ["--kind", "camera", "--views", "12", "--seed", "3"], d)
    make("make_datasets.py", ["--kind", "hand-eye-poses", "--n", "60", "--seed", "3"], d)
    make("make_bal.py", ["--cameras", "49", "--points", "2000", "--seed", "3"], d)
    subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "make_sphere_pivot.py"), "--kind",
                    "sphere", "--n", "500", "--seed", "3", "--out", d], check=True, capture_output=True)
    subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "make_sphere_pivot.py"), "--kind",
                    "pivot", "--n", "200", "--seed", "3", "--out", d], check=True, capture_output=True)
    f = lambda name: os.path.join(d, name)
    runs = []
    for threads in ("1", "2"):
        t = ["--threads", threads]
        runs += [
            ["fit", "hand-eye", f("hand_eye_n500_s3_o0.05.csv")] + t,
            ["fit", "hand-eye", f("hand_eye_n500_s3_o0.05.csv"), "--loss", "huber:0.003"] + t,
            ["fit", "registration", f("registration_n500_s3_o0.05.csv")] + t,
            ["fit", "plane", f("plane_n500_s3_o0.05.csv"), "--loss", "huber:0.002"] + t,
            ["fit", "sphere", f("sphere_n500_s3.csv")] + t,
            ["fit", "pivot", f("pivot_n200_s3.csv")] + t,
            ["fit", "camera", f("camera_9x6_v12_s3.csv"), "--image-size", "1280x1024"] + t,
            ["fit", "hand-eye-poses", f("hand_eye_poses_eye_to_hand_n60_s3.csv"), "--setup",
             "eye-to-hand"] + t,
            ["fit", "bal", f("bal_c49_p2000_s3.txt")] + t,
            ["fit", "bal", f("bal_c49_p2000_s3.txt"), "--linear-solver", "iterative-schur"] + t,
            ["fit", "bal", f("bal_c49_p2000_s3.txt"), "--linear-solver", "sparse-cholesky"] + t,
            # The other Jacobian sources, dense and parameter-block.
            ["fit", "hand-eye", f("hand_eye_n500_s3_o0.05.csv"), "--jacobian", "numeric"] + t,
            ["fit", "hand-eye", f("hand_eye_n500_s3_o0.05.csv"), "--jacobian", "autodiff"] + t,
            ["fit", "bal", f("bal_c49_p2000_s3.txt"), "--jacobian", "numeric"] + t,
            ["fit", "bal", f("bal_c49_p2000_s3.txt"), "--jacobian", "autodiff"] + t,
        ]
    for solver in ("lm", "gn", "tr"):
        runs.append(["nist", os.path.join(ROOT, "data", "nist"), "--solver", solver])
    # The modules of rows from a guess, hand-eye ver.1, and their plans.
    rows = {"hand-eye": "hand_eye_n500_s3_o0.05", "registration": "registration_n500_s3_o0.05",
            "plane": "plane_n500_s3_o0.05", "sphere": "sphere_n500_s3", "pivot": "pivot_n200_s3"}
    with open(f(rows["hand-eye"] + ".truth.json")) as truth:
        marker = ",".join(repr(x) for x in json.load(truth)["h_p"])
    runs.append(["fit", "hand-eye", f(rows["hand-eye"] + ".csv"), f"--marker={marker}"])
    runs.append(["plan", "hand-eye", f(rows["hand-eye"] + ".csv"), f"--marker={marker}",
                 "--sample", "40"])
    for kind, stem in rows.items():
        runs.append(["fit", kind, f(stem + ".csv"), "--init", f(stem + ".init.json")])
        runs.append(["plan", kind, f(stem + ".csv"), "--sample", "40"])
        runs.append(["plan", kind, f(stem + ".csv"), "--sample", "40", "--criterion",
                     "d-optimal"])
    worst, exact = (0.0, ""), 0
    for words in runs:
        out = []
        for binary in (args.old, args.new):
            p = subprocess.run([binary, *words, "--json"], capture_output=True, text=True)
            if p.returncode != 0:
                sys.exit(f"{binary} {' '.join(words)} failed: {p.stderr[-500:]}")
            out.append(strip(json.loads(p.stdout)))
        shown = " ".join(os.path.basename(w) for w in words)
        if args.relative is None:
            diff = first_difference(*out)
            if diff:
                sys.exit(f"differ at {diff}: nlls {' '.join(words)}")
            print(f"same: nlls {shown}")
            continue
        gap, where = largest_difference(*out, args.floor)
        if gap is None or gap > args.relative:
            what = "not a rounding difference" if gap is None else f"{gap:.1e} apart"
            sys.exit(f"differ at {where} ({what}): nlls {' '.join(words)}")
        worst = max(worst, (gap, f"{where} of nlls {shown}"), key=lambda t: t[0])
        exact += gap == 0.0
        print(f"{'same' if gap == 0.0 else f'{gap:.1e}'}: nlls {shown}" +
              (f" (at {where})" if gap else ""))
    if args.relative is None:
        print(f"{len(runs)} commands, the same results")
    else:
        print(f"{len(runs)} commands: {exact} the same bit for bit, the others within "
              f"{worst[0]:.1e} relative (largest at {worst[1]})")


if __name__ == "__main__":
    main()
