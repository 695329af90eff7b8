#!/usr/bin/env python3
"""nlls against OpenCV's calibrateCamera on the same camera files, interleaved, with ratios.

Needs a release build of nlls (`cargo build --release`) and a Python with OpenCV for the anchor
(`pip install numpy opencv-python-headless==5.1.0.95`; pass its interpreter with --python). Then

    python3 scripts/compare_camera.py [--views 10,20,50,100,200] [--seeds 1,2,3] [--rounds 3]
                                      [--python /path/to/python] [--update BENCHMARKS.md]

generates `make_datasets.py --kind camera --views V --seed S` (shared/bench) where missing,
then for each round runs, file by file, OpenCV's anchor (`opencv_anchor.py --repeat 5`, the
median of the calibrateCamera call) and `nlls fit camera --json --repeat 5` (the median of the
closed-form start plus the solve, reading excluded) back to back, in alternating order. It prints
one row per file: the RMS reprojection error of each and their difference, the median times over
the rounds, the median over the rounds of each round's ratio (a slow spell of a shared machine
that spans a pair cancels in it), the worst closed-form start error on fx, fy, and how many intrinsics lie within 3 reported
standard errors of the truth. `--update FILE` writes the table between the
`<!-- generated:camera -->` markers.

Targets (issue 13): RMS <= OpenCV's + 1e-4 px; time <= 0.1x OpenCV's from 10 to 200 views;
the start within 2 % on fx, fy.

    python3 scripts/compare_camera.py --model fisheye|rational --python /path/to/python
                                      [--seeds 1,2,3,4,5] [--angles 60,75,89] [--rounds 3]
                                      [--update BENCHMARKS.md]

compares another lens model with the OpenCV function that has it, on files OpenCV's own
projection made (`scripts/make_camera.py --model M --views 20 --max-angle A --seed S`, 0.3 px):
`cv2.fisheye.calibrate` (CALIB_RECOMPUTE_EXTRINSIC | CALIB_FIX_SKEW) or `cv2.calibrateCamera`
(CALIB_RATIONAL_MODEL), through `scripts/opencv_models_anchor.py`, against `nlls fit camera
--model M`. One row per file: the final cost ½Σ|e|² of each (OpenCV's reprojected by its own
projectPoints) and nlls's relative excess, the median times and the median of the rounds'
ratios, the start's focal length error against nlls's final one, and OpenCV's refusal where it
refuses. `--update FILE` writes the `<!-- generated:camera-M -->` section. Targets (issue 42):
cost <= OpenCV's x (1 + 1e-6), time <= 0.1x, the fisheye's start within 5 %.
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
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]


def run_json(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    lines = [l for l in p.stdout.splitlines() if l.strip().startswith("{")]
    return json.loads(lines[-1])


def interleave(files, rounds, anchor_cmd, nlls_cmd):
    """Each file's anchor and nlls run back to back, in alternating order from round to round
    (a slow spell of a shared machine that spans a pair cancels in its ratio): per stem, the
    JSON of each round, `{"cv": [...], "nlls": [...]}`."""
    results = {f[2]: {"cv": [], "nlls": []} for f in files}
    for r in range(rounds):
        for _, _, stem in files:
            run_cv = lambda: run_json(anchor_cmd(stem))
            run_ours = lambda: run_json(nlls_cmd(stem))
            if r % 2 == 0:
                cv, ours = run_cv(), run_ours()
            else:
                ours, cv = run_ours(), run_cv()
            results[stem]["cv"].append(cv)
            results[stem]["nlls"].append(ours)
        print(f"round {r + 1}/{rounds} done", file=sys.stderr)
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--views", default="10,20,50,100,200")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--python", default=sys.executable, help="a Python with cv2 for the anchor")
    ap.add_argument("--data", default="/tmp/nlls-camera")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update", help="write the table into this file's generated:camera section")
    ap.add_argument("--model", default="opencv", choices=["opencv", "fisheye", "rational"])
    ap.add_argument("--angles", default=None, help="--model: the largest angles from the axis (deg)")
    args = ap.parse_args()
    if args.model != "opencv":
        return compare_model(args)
    os.makedirs(args.data, exist_ok=True)
    files = []
    for v in args.views.split(","):
        for s in args.seeds.split(","):
            stem = os.path.join(args.data, f"camera_9x6_v{v}_s{s}")
            if not os.path.exists(stem + ".csv"):
                subprocess.run([sys.executable, os.path.join(SHARED, "bench", "make_datasets.py"),
                                "--kind", "camera", "--views", v, "--seed", s, "--out", args.data],
                               check=True, capture_output=True)
            files.append((int(v), int(s), stem))
    anchor = os.path.join(SHARED, "anchors", "opencv", "opencv_anchor.py")
    results = interleave(
        files, args.rounds,
        lambda stem: [args.python, anchor, "--problem", "camera", "--csv", stem + ".csv",
                      "--repeat", "5", "--warmup", "1"],
        lambda stem: [args.nlls, "fit", "camera", stem + ".csv", "--image-size", "1280x1024",
                      "--json", "--repeat", "5"])
    rows = []
    header = ("| views | seed | RMS nlls (px) | RMS OpenCV (px) | nlls − OpenCV (px) | time nlls (ms) "
              "| time OpenCV (ms) | ratio | start fx, fy error | within 3σ |")
    rows.append(header)
    rows.append("|" + "---|" * 10)
    worst_ratio, worst_start, worst_diff = 0.0, 0.0, -1.0
    for v, s, stem in files:
        cv, ours = results[stem]["cv"], results[stem]["nlls"]
        t_cv = statistics.median(x["solve_s"] for x in cv)
        t_ours = statistics.median(x["solve_seconds"] for x in ours)
        # The ratio of each round's pair, run back to back, then their median: a slow spell
        # of the shared machine that spans a pair cancels in its ratio.
        ratio = statistics.median(o["solve_seconds"] / c["solve_s"] for o, c in zip(ours, cv))
        rms_cv, rms_ours = cv[-1]["rms_px"], ours[-1]["rms_px"]
        truth = json.load(open(stem + ".truth.json"))["camera"]
        est, se = ours[-1]["estimate"]["camera"], ours[-1]["std_errors"]["camera"]
        start = ours[-1]["start"]["camera"]
        start_err = max(abs(start[k] / truth[k] - 1) for k in ("fx", "fy"))
        within = sum(abs(est[k] - truth[k]) <= 3 * se[k] for k in NAMES)
        worst_ratio = max(worst_ratio, ratio)
        worst_start = max(worst_start, start_err)
        worst_diff = max(worst_diff, rms_ours - rms_cv)
        rows.append(f"| {v} | {s} | {rms_ours:.8f} | {rms_cv:.8f} | {rms_ours - rms_cv:+.1e} | "
                    f"{1e3 * t_ours:.2f} | {1e3 * t_cv:.2f} | {ratio:.3f} | "
                    f"{100 * start_err:.2f} % | {within}/9 |")
    table = "\n".join(rows)
    when, commit, cmd = stamp("compare_camera.py")
    text = (f"{when}, commit {commit}, `{cmd}` ({args.rounds} interleaved rounds; times: medians; ratio: the median of the rounds' ratios, each of two runs back to back). "
            f"Worst: time ratio {worst_ratio:.3f} (target <= 0.1), RMS difference "
            f"{worst_diff:+.1e} px (target <= 1e-4), start {100 * worst_start:.2f} % (target <= 2 %).\n\n"
            + table + "\n")
    print(text)
    if args.update:
        write_section(args.update, "camera", text.rstrip("\n"))


def compare_model(args):
    """`--model fisheye|rational`: OpenCV's function for the model against nlls's, per file."""
    model = args.model
    angles = (args.angles or ("60,75,89" if model == "fisheye" else "45")).split(",")
    seeds = args.seeds if args.seeds != "1" else "1,2,3,4,5"
    data = os.path.join(args.data, "models")
    files = []
    for a in angles:
        for s in seeds.split(","):
            out = subprocess.run([args.python, os.path.join(HERE, "make_camera.py"), "--model", model,
                                  "--views", "20", "--max-angle", a, "--seed", s, "--out", data],
                                 check=True, capture_output=True, text=True)
            files.append((float(a), int(s), out.stdout.strip()))
    anchor = os.path.join(HERE, "opencv_models_anchor.py")
    results = interleave(
        files, args.rounds,
        lambda stem: [args.python, anchor, "--model", model, "--csv", stem + ".csv",
                      "--repeat", "3" if model == "fisheye" else "5", "--warmup", "1"],
        lambda stem: [args.nlls, "fit", "camera", stem + ".csv", "--model", model,
                      "--image-size", "1280x1024", "--json", "--repeat", "5"])
    rows = ["| max angle | seed | cost nlls | cost OpenCV | nlls / OpenCV − 1 | time nlls (ms) | "
            "time OpenCV (ms) | ratio | start fx error | OpenCV |", "|" + "---|" * 10]
    worst_ratio, worst_excess, worst_start, refused = 0.0, -1.0, 0.0, 0
    for a, s, stem in files:
        cv, ours = results[stem]["cv"], results[stem]["nlls"]
        last = ours[-1]
        t_ours = statistics.median(x["solve_seconds"] for x in ours)
        start = last["start"]["camera"]["fx"] / last["estimate"]["camera"]["fx"] - 1
        worst_start = max(worst_start, abs(start))
        if "error" in cv[-1]:
            refused += 1
            rows.append(f"| {a:g}° | {s} | {last['final_cost']:.8f} | — | — | {1e3 * t_ours:.2f} | — | — | "
                        f"{100 * start:+.2f} % | refused: {cv[-1]['error'].strip('> ')} |")
            continue
        t_cv = statistics.median(x["solve_s"] for x in cv)
        ratio = statistics.median(o["solve_seconds"] / c["solve_s"] for o, c in zip(ours, cv))
        excess = last["final_cost"] / cv[-1]["final_cost"] - 1
        worst_ratio, worst_excess = max(worst_ratio, ratio), max(worst_excess, excess)
        rows.append(f"| {a:g}° | {s} | {last['final_cost']:.8f} | {cv[-1]['final_cost']:.8f} | {excess:+.1e} | "
                    f"{1e3 * t_ours:.2f} | {1e3 * t_cv:.1f} | {ratio:.4f} | {100 * start:+.2f} % | solved |")
    when, commit, cmd = stamp("compare_camera.py")
    text = (f"{when}, commit {commit}, `{cmd}` ({args.rounds} interleaved rounds). Worst: cost excess "
            f"{worst_excess:+.1e} (target <= 1e-6), time ratio {worst_ratio:.4f} (target <= 0.1), start "
            f"{100 * worst_start:.2f} % (target <= 5 %); OpenCV refused {refused} of {len(files)} files, "
            f"nlls none.\n\n" + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, f"camera-{model}", text.rstrip("\n"))


if __name__ == "__main__":
    main()
