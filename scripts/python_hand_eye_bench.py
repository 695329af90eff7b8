#!/usr/bin/env python3
"""fit_hand_eye from NumPy against `nlls fit hand-eye` on the same file, interleaved.

    python3 ../shared/bench/make_datasets.py --kind hand-eye --n 1000000 --out /tmp/big
    python3 scripts/python_hand_eye_bench.py /tmp/big/hand_eye_n1000000_s1.csv --repeat 5

Prints the median solve time of each (the JSON's `solve_seconds`: the start and the solve,
measured the same way in both), the Python call's whole time (with the arrays' conversion),
and a fit's peak memory beyond the arrays themselves. Needs the package installed
(`pip install ./python`) and the release binary (`cargo build --release`).
"""
import argparse
import json
import os
import statistics
import subprocess
import time

import numpy as np

import nlls

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def status_mb(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def reset_peak():
    """Linux: the peak resident size (VmHWM) starts again from the current one."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = np.loadtxt(args.file, delimiter=",", skiprows=1)
    arm, c_p = np.ascontiguousarray(rows[:, :7]), np.ascontiguousarray(rows[:, 7:10])
    del rows
    arrays_mb = (arm.nbytes + c_p.nbytes) / 2**20
    binary = os.path.join(ROOT, "target", "release", "nlls")
    py_solve, py_call, cli_solve = [], [], []
    nlls.fit_hand_eye(arm, c_p)  # warm-up
    resident = status_mb("VmRSS")
    reset_peak()
    nlls.fit_hand_eye(arm, c_p)
    fit_peak = status_mb("VmHWM") - resident
    for _ in range(args.repeat):
        out = subprocess.run([binary, "fit", "hand-eye", args.file, "--json"], check=True,
                             capture_output=True, text=True).stdout
        cli_solve.append(json.loads(out)["solve_seconds"])
        t = time.perf_counter()
        fit = nlls.fit_hand_eye(arm, c_p)
        py_call.append(time.perf_counter() - t)
        py_solve.append(fit.solve_seconds)
    med = statistics.median
    print(f"rows                    {len(arm)}")
    print(f"CLI solve (median)      {med(cli_solve):.3f} s")
    print(f"Python solve (median)   {med(py_solve):.3f} s   ratio {med(py_solve) / med(cli_solve):.2f}")
    print(f"Python call (median)    {med(py_call):.3f} s   (arrays to measurements included)")
    print(f"memory                  arrays {arrays_mb:.0f} MB; a fit's peak beyond them {fit_peak:.0f} MB "
          f"(the module's copy of the poses, 120 bytes each, and the solver's buffers)")


if __name__ == "__main__":
    main()
