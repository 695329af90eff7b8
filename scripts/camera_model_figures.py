#!/usr/bin/env python3
"""Monte-Carlo figures of the unified lens models (issue 42): are the estimates and their
standard errors honest, and do they describe a fisheye lens as well as the fisheye model?

    python3 scripts/camera_model_figures.py --python /path/to/python [--seeds 100]
                                            [--max-angle 95] [--update BENCHMARKS.md]

For each of double-sphere and eucm, `--seeds` files of that model (`scripts/make_camera.py
--model M --max-angle A --seed S`: 20 views of a 9 x 6 board, 0.3 px, the lens drawn anew per
seed) are fitted by `nlls fit camera --model M`. Per parameter: the share of seeds whose
estimate is within 3 reported standard errors of the truth (target >= 95 %), and the ratio of the
spread of the errors (their RMS over seeds) to the RMS of the reported standard errors (target
0.8-1.25); and how often the fit warned that the data leave two minima. Then on fisheye files
(Kannala-Brandt truth, OpenCV's projection, up to 89 degrees) each model's RMS against the
fisheye model's (target: within 5 %). Needs a release build and a Python with numpy and
OpenCV for the generator. `--update FILE` writes the `<!-- generated:camera-models -->` section.
"""
import argparse
import json
import math
import os
import subprocess
import sys

from compare_bal import stamp, write_section

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PARAMS = {"double-sphere": ["fx", "fy", "cx", "cy", "xi", "alpha"],
          "eucm": ["fx", "fy", "cx", "cy", "alpha", "beta"]}


def make(py, model, angle, seed, out):
    p = subprocess.run([py, os.path.join(HERE, "make_camera.py"), "--model", model, "--max-angle", str(angle),
                        "--seed", str(seed), "--out", out], check=True, capture_output=True, text=True)
    return p.stdout.strip()


def fit(nlls, stem, model, fix=None):
    """`nlls fit camera --json` of one file (`fix`: its --fix list), the JSON object."""
    cmd = [nlls, "fit", "camera", stem + ".csv", "--model", model, "--image-size", "1280x1024", "--json", "--quiet"]
    p = subprocess.run(cmd + (["--fix", fix] if fix else []), capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"nlls failed on {stem} ({model}): {p.stderr[-1000:]}")
    return json.loads(p.stdout.splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--max-angle", type=float, default=95.0)
    ap.add_argument("--fisheye-seeds", type=int, default=10)
    ap.add_argument("--data", default="/tmp/nlls-camera/figures")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update")
    args = ap.parse_args()
    rows = ["| model | parameter | within 3σ | spread / reported σ |", "|---|---|---|---|"]
    summary = []
    for model, names in PARAMS.items():
        within = {k: 0 for k in names}
        err2 = {k: 0.0 for k in names}
        se2 = {k: 0.0 for k in names}
        warned = 0
        for s in range(1, args.seeds + 1):
            stem = make(args.python, model, args.max_angle, s, args.data)
            truth = json.load(open(stem + ".truth.json"))["camera"]
            d = fit(args.nlls, stem, model)
            est, se = d["estimate"]["camera"], d["std_errors"]["camera"]
            warned += any("two minima" in w for w in d["warnings"])
            for k in names:
                e = est[k] - truth[k]
                within[k] += abs(e) <= 3 * se[k]
                err2[k] += e * e
                se2[k] += se[k] ** 2
        n = args.seeds
        for k in names:
            ratio = math.sqrt(err2[k] / se2[k])
            rows.append(f"| {model} | {k} | {100 * within[k] / n:.0f} % | {ratio:.3f} |")
        worst_within = min(within.values()) / n
        summary.append(f"{model}: worst parameter within 3σ on {100 * worst_within:.0f} % of {n} seeds, "
                       f"the two-minima warning on {warned}")
    # Fisheye data: each model's RMS against the fisheye model's.
    fish = ["", "| seed | RMS fisheye (px) | RMS double-sphere | RMS eucm |", "|---|---|---|---|"]
    worst = {m: 0.0 for m in PARAMS}
    for s in range(1, args.fisheye_seeds + 1):
        stem = make(args.python, "fisheye", 89, s, args.data)
        base = fit(args.nlls, stem, "fisheye")["rms_px"]
        cells = []
        for m in PARAMS:
            r = fit(args.nlls, stem, m)["rms_px"]
            worst[m] = max(worst[m], r / base - 1)
            cells.append(f"{r:.5f} ({100 * (r / base - 1):+.2f} %)")
        fish.append(f"| {s} | {base:.5f} | " + " | ".join(cells) + " |")
    summary.append("on fisheye files, the RMS above the fisheye model's by at most " +
                   ", ".join(f"{100 * v:.2f} % ({m})" for m, v in worst.items()) + " (target <= 5 %)")
    when, commit, cmd = stamp("camera_model_figures.py")
    text = (f"{when}, commit {commit}, `{cmd}` (boards up to {args.max_angle:g}° from the axis). "
            + "; ".join(summary) + ".\n\n" + "\n".join(rows + fish) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "camera-models", text.rstrip("\n"))


if __name__ == "__main__":
    main()
