#!/usr/bin/env python3
"""nlls fit hand-eye-corners against OpenCV's pipeline on the same files, with the standard
errors checked by the spread over seeds.

Needs a release build of nlls and a Python with OpenCV (pass its interpreter with --python):

    python3 scripts/compare_hand_eye_corners.py [--seeds 20] [--instants 30]
                                                [--python PY] [--update BENCHMARKS.md]

generates `scripts/make_hand_eye_corners.py --setup S --instants 30 --seed K` (0.3 px; arm noise
0.1 mm, 0.02 degrees per component) for both setups and K = 1..--seeds, then runs on each
`nlls fit hand-eye-corners --arm-noise 0.0001,0.02` (the arm poses unknowns with that prior),
the same with the arm poses taken as exact, and `opencv_hand_eye_anchor.py` (calibrateCamera,
solvePnP, then calibrateHandEye's five methods and calibrateRobotWorldHandEye's two). Per setup:
the median over the seeds of the hand-eye pose's rotation error (degrees) and translation error
(mm) against the truth, for nlls and for each OpenCV method, and the ratio of nlls's to the best
method's (chosen per figure after the fact); and for each estimated pose the spread of the
errors over their reported standard errors (the RMS of error / σ over the seeds and the three
axes). `--update FILE` writes the `<!-- generated:hand-eye-corners -->` section. Targets (issue
43): median errors <= 0.7x the pipeline's; spreads within 0.8-1.25.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys

from compare_bal import stamp, write_section
from compare_camera import run_json

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
KEYS = {"eye-in-hand": ("h_T_c", "arm_T_t"), "eye-to-hand": ("c_T_arm", "h_T_t")}


def matrix(q):
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def rotation_vector(est, truth):
    """ω (rad) with R_est = exp(ω) R_truth: the left-applied error, in the output frame."""
    a, b = matrix(est["q_wxyz"]), matrix(truth["q_wxyz"])
    m = [[sum(a[i][k] * b[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    c = max(-1.0, min(1.0, (m[0][0] + m[1][1] + m[2][2] - 1) / 2))
    angle = math.acos(c)
    v = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]]
    s = math.sin(angle)
    k = angle / (2 * s) if s > 1e-12 else 0.5
    return [k * x for x in v]


def errors(est, truth):
    """(rotation error deg, translation error mm)."""
    w = rotation_vector(est, truth)
    return math.degrees(math.sqrt(sum(x * x for x in w))), 1e3 * math.dist(est["t"], truth["t"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--instants", type=int, default=30)
    ap.add_argument("--python", default=sys.executable, help="a Python with cv2 for the anchor")
    ap.add_argument("--data", default="/tmp/nlls-hec")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update", help="write the table into this file's generated section")
    args = ap.parse_args()
    arm_noise = "0.0001,0.02"
    rows = ["| setup | estimator | median rotation error (°) | median translation error (mm) | ratio to the best OpenCV (rotation, translation) |",
            "|---|---|---|---|---|"]
    spread_rows = ["| setup | pose | RMS of translation error / σ | RMS of rotation error / σ |", "|---|---|---|---|"]
    summary = []
    for setup in ("eye-in-hand", "eye-to-hand"):
        first, second = KEYS[setup]
        errs = {"nlls": [], "nlls, arm poses exact": []}
        z = {first: ([], []), second: ([], [])}
        for seed in range(1, args.seeds + 1):
            stem = subprocess.run(
                [args.python, os.path.join(HERE, "make_hand_eye_corners.py"), "--setup", setup,
                 "--instants", str(args.instants), "--seed", str(seed), "--arm-noise", arm_noise,
                 "--out", args.data], check=True, capture_output=True, text=True).stdout.strip()
            truth = json.load(open(stem + ".truth.json"))
            base = [args.nlls, "fit", "hand-eye-corners", stem + ".corners.csv", "--arm-poses",
                    stem + ".poses.csv", "--setup", setup, "--image-size", "1280x1024", "--json", "--quiet"]
            ours = run_json(base + ["--arm-noise", arm_noise])
            exact = run_json(base)
            errs["nlls"].append(errors(ours["estimate"][first], truth[first]))
            errs["nlls, arm poses exact"].append(errors(exact["estimate"][first], truth[first]))
            for key in (first, second):
                est, se = ours["estimate"][key], ours["std_errors"][key]
                for i in range(3):
                    z[key][0].append((est["t"][i] - truth[key]["t"][i]) / se["t"][i])
                w = rotation_vector(est, truth[key])
                for i in range(3):
                    z[key][1].append(w[i] / math.radians(se["rot_deg"][i]))
            cv = run_json([args.python, os.path.join(HERE, "opencv_hand_eye_anchor.py"), "--setup", setup, "--stem", stem])
            for name, m in cv["methods"].items():
                errs.setdefault(f"OpenCV {name}", []).append(errors(m["first"], truth[first]))
        med = {k: (statistics.median(e[0] for e in v), statistics.median(e[1] for e in v)) for k, v in errs.items()}
        cv_keys = [k for k in med if k.startswith("OpenCV")]
        best_r = min(cv_keys, key=lambda k: med[k][0])
        best_t = min(cv_keys, key=lambda k: med[k][1])
        for k, (r, t) in med.items():
            ratio = "" if k.startswith("OpenCV") else f"{r / med[best_r][0]:.2f}, {t / med[best_t][1]:.2f}"
            rows.append(f"| {setup} | {k} | {r:.4f} | {t:.3f} | {ratio} |")
        rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v))
        for key in (first, second):
            spread_rows.append(f"| {setup} | {key} | {rms(z[key][0]):.2f} | {rms(z[key][1]):.2f} |")
        summary.append(f"{setup}: nlls / best OpenCV {med['nlls'][0] / med[best_r][0]:.2f} in rotation "
                       f"({best_r.split()[1]}), {med['nlls'][1] / med[best_t][1]:.2f} in translation "
                       f"({best_t.split()[1]})")
        print(f"{setup} done", file=sys.stderr)
    when, commit, cmd = stamp("compare_hand_eye_corners.py")
    text = (f"{when}, commit {commit}, `{cmd}` ({args.seeds} seeds per setup, {args.instants} instants, "
            f"0.3 px, arm noise 0.1 mm and 0.02° per component). " + "; ".join(summary)
            + " (target <= 0.7). Spreads of error / σ (target 0.8-1.25):\n\n"
            + "\n".join(rows) + "\n\n" + "\n".join(spread_rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "hand-eye-corners", text.rstrip("\n"))


if __name__ == "__main__":
    main()
