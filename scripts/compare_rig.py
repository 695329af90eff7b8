#!/usr/bin/env python3
"""nlls fit rig against OpenCV's stereo calibration on the same two-camera files, interleaved.

Needs a release build of nlls (`cargo build --release`) and a Python with OpenCV
(`pip install numpy opencv-python-headless==5.1.0.95`; pass its interpreter with --python):

    python3 scripts/compare_rig.py [--model opencv|fisheye] [--seeds 1,2,3,4,5] [--rounds 3]
                                   [--python /path/to/python] [--update BENCHMARKS.md]

generates `scripts/make_rig.py --model M --cameras 2 --instants 20 --seed S` (0.3 px, OpenCV's
own projection), then per round runs, file by file, the anchor (`opencv_rig_anchor.py --repeat
3`: each camera calibrated alone, then `stereoCalibrateExtended` or `fisheye.stereoCalibrate`;
the median of the whole pipeline) and `nlls fit rig --model M --json --repeat 5` (the median of
each camera's start, the rig's start and the joint solve, reading excluded) back to back, in
alternating order. One row per file: the total cost 0.5 sum |e|^2 of each and nlls's relative
excess, the relative pose's rotation and translation errors against the truth, the median times
and the median of the rounds' ratios. `--update FILE` writes the `<!-- generated:rig-M -->`
section. Targets (issue 43): cost <= OpenCV's x (1 + 1e-6); median pose errors <= OpenCV's;
time <= 0.1x.

    python3 scripts/compare_rig.py --scale [--python PY] [--update BENCHMARKS.md]

times the joint solve per corner and iteration of a 4-camera rig over 200 instants (cameras
missing some) against the 2-camera rig over 20 (`nlls fit rig --json`'s `timings.joint_seconds`
over its iterations and corners, the median of 5 runs each); target within 1.5x. Writes the
`<!-- generated:rig-scale -->` section.

    python3 scripts/compare_rig.py --monte-carlo 100 [--python PY] [--update BENCHMARKS.md]

checks the reported standard errors: over N seeds of a 2-camera rig (each its own lenses and
rig), the RMS of error / σ of every intrinsic and of camera 1's rig pose, and how often the
truth lies within 3σ. Writes the `<!-- generated:rig-monte-carlo -->` section.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys

from compare_bal import stamp, write_section
from compare_camera import interleave, run_json

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def quat_to_matrix(q):
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def invert(p):
    """{t, q_wxyz} of the inverse pose."""
    w, x, y, z = p["q_wxyz"]
    R = quat_to_matrix([w, -x, -y, -z])
    t = [-sum(R[i][j] * p["t"][j] for j in range(3)) for i in range(3)]
    return {"t": t, "q_wxyz": [w, -x, -y, -z]}


def pose_errors(est, truth):
    """The rotation angle between two poses (degrees) and the distance of their translations (mm)."""
    a, b = est["q_wxyz"], truth["q_wxyz"]
    dot = min(1.0, abs(sum(u * v for u, v in zip(a, b))))
    rot = math.degrees(2 * math.acos(dot))
    trans = 1e3 * math.dist(est["t"], truth["t"])
    return rot, trans


def make(args, model, cameras, instants, seed, miss=False):
    cmd = [args.python, os.path.join(HERE, "make_rig.py"), "--model", model, "--cameras", str(cameras),
           "--instants", str(instants), "--seed", str(seed), "--out", args.data]
    if miss:
        cmd.append("--may-miss")
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip()


def compare(args):
    model = args.model
    files = [(0, int(s), make(args, model, 2, 20, int(s))) for s in args.seeds.split(",")]
    anchor = os.path.join(HERE, "opencv_rig_anchor.py")
    results = interleave(
        files, args.rounds,
        lambda stem: [args.python, anchor, "--model", model, "--csv", stem + ".csv",
                      "--repeat", "3", "--warmup", "1"],
        lambda stem: [args.nlls, "fit", "rig", stem + ".csv", "--model", model,
                      "--image-size", "1280x1024", "--json", "--repeat", "5"])
    rows = ["| seed | cost nlls | cost OpenCV | nlls / OpenCV − 1 | rotation error nlls / OpenCV (°) | "
            "translation error nlls / OpenCV (mm) | time nlls (ms) | time OpenCV (ms) | ratio |",
            "|" + "---|" * 9]
    worst_ratio, worst_excess = 0.0, -1.0
    errs = {"nlls": [], "cv": []}
    for _, s, stem in files:
        cv, ours = results[stem]["cv"], results[stem]["nlls"]
        truth = json.load(open(stem + ".truth.json"))["rig"][1]
        last = ours[-1]
        e_ours = pose_errors(last["estimate"]["rig"][1], truth)
        e_cv = pose_errors(invert(cv[-1]["cam1_T_cam0"]), truth)
        errs["nlls"].append(e_ours)
        errs["cv"].append(e_cv)
        t_ours = statistics.median(x["timings"]["solve_seconds"] for x in ours)
        t_cv = statistics.median(x["solve_s"] for x in cv)
        ratio = statistics.median(o["timings"]["solve_seconds"] / c["solve_s"] for o, c in zip(ours, cv))
        excess = last["final_cost"] / cv[-1]["final_cost"] - 1
        worst_ratio, worst_excess = max(worst_ratio, ratio), max(worst_excess, excess)
        rows.append(f"| {s} | {last['final_cost']:.8f} | {cv[-1]['final_cost']:.8f} | {excess:+.1e} | "
                    f"{e_ours[0]:.4f} / {e_cv[0]:.4f} | {e_ours[1]:.3f} / {e_cv[1]:.3f} | "
                    f"{1e3 * t_ours:.2f} | {1e3 * t_cv:.1f} | {ratio:.4f} |")
    med = {k: [statistics.median(e[i] for e in v) for i in (0, 1)] for k, v in errs.items()}
    when, commit, cmd = stamp("compare_rig.py")
    text = (f"{when}, commit {commit}, `{cmd}` ({args.rounds} interleaved rounds; times: medians; ratio: "
            f"the median of the rounds' ratios). Worst: cost excess {worst_excess:+.1e} (target <= 1e-6), "
            f"time ratio {worst_ratio:.4f} (target <= 0.1). Median relative-pose error over the seeds: "
            f"rotation {med['nlls'][0]:.4f}° (OpenCV {med['cv'][0]:.4f}°), translation "
            f"{med['nlls'][1]:.3f} mm (OpenCV {med['cv'][1]:.3f} mm); target <= OpenCV's.\n\n"
            + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, f"rig-{model}", text.rstrip("\n"))


def scale(args):
    cases = [("2 cameras × 20 instants", make(args, "opencv", 2, 20, 1)),
             ("4 cameras × 200 instants", make(args, "opencv", 4, 200, 1, miss=True))]
    rows = ["| rig | corners | iterations | joint solve (ms) | µs per corner per iteration | ratio |",
            "|---|---|---|---|---|---|"]
    base = None
    for name, stem in cases:
        runs = [run_json([args.nlls, "fit", "rig", stem + ".csv", "--json", "--quiet"]) for _ in range(5)]
        per = statistics.median(r["timings"]["joint_seconds"] / (max(1, r["iterations"]) * r["n"]) for r in runs)
        base = base or per
        r = runs[-1]
        rows.append(f"| {name} | {r['n']} | {r['iterations']} | "
                    f"{1e3 * statistics.median(x['timings']['joint_seconds'] for x in runs):.2f} | "
                    f"{1e6 * per:.3f} | {per / base:.2f} |")
    when, commit, cmd = stamp("compare_rig.py")
    text = (f"{when}, commit {commit}, `{cmd}` (medians of 5 runs). The joint solve's time per corner per "
            f"iteration, the 4-camera rig against the 2-camera one: target within 1.5x.\n\n"
            + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "rig-scale", text.rstrip("\n"))


def monte_carlo(args):
    """The reported standard errors against the spread of the errors over seeds."""
    names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    z = {f"camera{k}.{n}": [] for k in (0, 1) for n in names}
    z.update({f"rig1.t.{a}": [] for a in "xyz"})
    z.update({f"rig1.rot.{a}": [] for a in "xyz"})
    for seed in range(1, args.monte_carlo + 1):
        stem = make(args, "opencv", 2, 20, 1000 + seed)
        r = run_json([args.nlls, "fit", "rig", stem + ".csv", "--json", "--quiet"])
        truth = json.load(open(stem + ".truth.json"))
        for k in (0, 1):
            est, se = r["estimate"]["cameras"][k], r["std_errors"]["cameras"][k]
            for n in names:
                z[f"camera{k}.{n}"].append((est[n] - truth["cameras"][k][n]) / se[n])
        est, t_true = r["estimate"]["rig"][1], truth["rig"][1]
        se = r["std_errors"]["rig"][1]
        for i, a in enumerate("xyz"):
            z[f"rig1.t.{a}"].append((est["t"][i] - t_true["t"][i]) / se["translation_m"][i])
        # est = truth · exp(δ): δ about the camera's axes, as the standard errors are.
        a, b = quat_to_matrix(t_true["q_wxyz"]), quat_to_matrix(est["q_wxyz"])
        m = [[sum(a[k][i] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        delta = [(m[2][1] - m[1][2]) / 2, (m[0][2] - m[2][0]) / 2, (m[1][0] - m[0][1]) / 2]
        for i, ax in enumerate("xyz"):
            z[f"rig1.rot.{ax}"].append(delta[i] / math.radians(se["rotation_deg"][i]))
    rows = ["| coordinate | RMS of error / σ | within 3σ |", "|---|---|---|"]
    worst = (1.0, "")
    for name, v in z.items():
        rms = math.sqrt(sum(x * x for x in v) / len(v))
        within = sum(abs(x) <= 3 for x in v) / len(v)
        if abs(math.log(rms)) > abs(math.log(worst[0])):
            worst = (rms, name)
        rows.append(f"| {name} | {rms:.2f} | {100 * within:.0f} % |")
    when, commit, cmd = stamp("compare_rig.py")
    text = (f"{when}, commit {commit}, `{cmd}` ({args.monte_carlo} seeds of a 2-camera rig over 20 "
            f"instants, 0.3 px, each seed its own lenses and rig). The spread of the errors over the "
            f"reported standard errors; furthest from 1: {worst[1]} at {worst[0]:.2f}.\n\n"
            + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "rig-monte-carlo", text.rstrip("\n"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="opencv", choices=["opencv", "fisheye"])
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--python", default=sys.executable, help="a Python with cv2 for the anchor")
    ap.add_argument("--data", default="/tmp/nlls-rig")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update", help="write the table into this file's generated section")
    ap.add_argument("--scale", action="store_true", help="the 4 x 200 rig against the 2 x 20 one")
    ap.add_argument("--monte-carlo", type=int, default=0, help="N seeds: the standard errors' check")
    args = ap.parse_args()
    if args.monte_carlo:
        monte_carlo(args)
    elif args.scale:
        scale(args)
    else:
        compare(args)


if __name__ == "__main__":
    main()
