#!/usr/bin/env python3
"""Monte-Carlo check of `nlls fit plane`'s standard errors under robust losses (issue 15).

    python3 scripts/plane_coverage.py [--seeds 120] [--n 200]

generates `make_datasets.py --kind plane --n N --seed S` (1 mm noise), clean and with
`--outliers 0.1`, into /tmp/nlls-plane-coverage, fits each with `nlls fit plane --json` under
`cauchy:0.0005` (clean) and `huber:0.002` (outliers), and prints for the normal
sqrt(mean angle² / mean(se₁² + se₂²)) and for the offset the RMS, mean and spread of
(error / reported standard error): 1.0 when the standard errors are right. A mean far from 0
with a spread near 1 is the estimator's bias (one-sided outliers pull a Huber fit), not the
covariance's fault.
"""
import argparse
import json
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=120)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--data", default="/tmp/nlls-plane-coverage")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    args = ap.parse_args()
    gen = os.path.join(SHARED, "bench", "make_datasets.py")
    for outliers, loss in ((0.0, "cauchy:0.0005"), (0.1, "huber:0.002")):
        out = os.path.join(args.data, f"o{outliers}")
        os.makedirs(out, exist_ok=True)
        a2 = s2 = 0.0
        zs = []
        for seed in range(1, args.seeds + 1):
            suffix = f"_o{outliers}" if outliers else ""
            stem = os.path.join(out, f"plane_n{args.n}_s{seed}{suffix}")
            if not os.path.exists(stem + ".csv"):
                cmd = [sys.executable, gen, "--kind", "plane", "--n", str(args.n), "--seed", str(seed), "--out", out]
                if outliers:
                    cmd += ["--outliers", str(outliers)]
                subprocess.run(cmd, check=True, capture_output=True)
            p = subprocess.run([args.nlls, "fit", "plane", stem + ".csv", "--loss", loss, "--json"],
                               capture_output=True, text=True)
            d, t = json.loads(p.stdout), json.load(open(stem + ".truth.json"))
            dot = sum(a * b for a, b in zip(d["estimate"]["normal"], t["normal"]))
            sign = 1.0 if dot > 0 else -1.0
            se = d["std_errors"]
            a2 += math.acos(min(1.0, abs(dot))) ** 2
            s2 += sum(math.radians(v) ** 2 for v in se["normal_deg"])
            zs.append((d["estimate"]["offset"] * sign - t["offset"]) / se["offset_m"])
        mean = sum(zs) / len(zs)
        sd = math.sqrt(sum((z - mean) ** 2 for z in zs) / (len(zs) - 1))
        rms = math.sqrt(sum(z * z for z in zs) / len(zs))
        print(f"{loss}, outliers {outliers}: normal spread / reported {math.sqrt(a2 / s2):.2f}; "
              f"offset error / reported: RMS {rms:.2f}, mean {mean:+.2f}, spread {sd:.2f} ({args.seeds} seeds)")


if __name__ == "__main__":
    main()
