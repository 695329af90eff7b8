#!/usr/bin/env python3
"""How long reading a measurement file takes: nlls against the C++ anchors, on the same files.

    python3 scripts/compare_load.py --n 1000000 --repeat 3

For each module, runs (interleaved, `--repeat` times) `nlls fit KIND FILE --init INIT --json`,
which reports `load_seconds` (read, parse and check the file) and `solve_seconds`, and the
anchor of shared/anchors (Ceres for hand-eye ver.2, Eigen's closed forms for registration and
the plane) with `--repeat 1`. The anchors report their build and solve times, not their file
reading (getline + strtod into a table), so their reading time is taken as the process's wall
time minus build and solve. Prints medians and the ratio nlls / anchor for the reading and for
the whole process.

Build the anchors first (`shared/anchors/build.sh`); the data are made with
shared/bench/make_datasets.py (seed 1) when missing.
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


def timed(cmd):
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed: {p.stderr.strip()}")
    return wall, json.loads(p.stdout.strip().splitlines()[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--data", default="/tmp/nlls-compare")
    args = ap.parse_args()

    binary = os.path.join(ROOT, "target", "release", "nlls")
    if not os.path.exists(binary):
        subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    cpp = os.path.join(os.environ.get("ANCHORS_BUILD", "/tmp/nlls-anchors"), "cpp")
    os.makedirs(args.data, exist_ok=True)
    print(f"{'module':<13} {'MB':>5} | {'nlls load':>9} {'solve':>6} {'wall':>6} | "
          f"{'anchor read':>11} {'solve':>6} {'wall':>6} | {'read ratio':>10} {'wall ratio':>10}")
    for kind in ("hand-eye", "registration", "plane"):
        stem = os.path.join(args.data, f"{kind.replace('-', '_')}_n{args.n}_s1")
        if not os.path.exists(stem + ".csv"):
            subprocess.run([sys.executable, os.path.join(SHARED, "bench", "make_datasets.py"), "--kind", kind,
                            "--n", str(args.n), "--seed", "1", "--out", args.data], check=True, capture_output=True)
        csv, init = stem + ".csv", stem + ".init.json"
        if kind == "hand-eye":
            anchor = [os.path.join(cpp, "ceres_anchor"), "--problem", "hand_eye_v2", "--init", init,
                      "--linear_solver", "DENSE_NORMAL_CHOLESKY"]
        else:
            anchor = [os.path.join(cpp, "eigen_anchor"), "--problem", kind]
        ours, theirs = [], []
        for _ in range(args.repeat):
            wall, d = timed([binary, "fit", kind, csv, "--init", init, "--json"])
            ours.append((d["load_seconds"], d["solve_seconds"], wall))
            wall, a = timed(anchor + ["--csv", csv, "--repeat", "1"])
            build = a.get("build_s") or 0.0
            theirs.append((wall - build - a["solve_s"], a["solve_s"], wall))
        o = [statistics.median(v) for v in zip(*ours)]
        t = [statistics.median(v) for v in zip(*theirs)]
        mb = os.path.getsize(csv) / 1e6
        print(f"{kind:<13} {mb:5.0f} | {o[0]:9.3f} {o[1]:6.3f} {o[2]:6.3f} | {t[0]:11.3f} {t[1]:6.3f} {t[2]:6.3f} | "
              f"{o[0] / t[0]:10.3f} {o[2] / t[2]:10.3f}")


if __name__ == "__main__":
    main()
