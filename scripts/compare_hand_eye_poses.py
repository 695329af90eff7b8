#!/usr/bin/env python3
"""nlls against OpenCV's seven hand-eye methods on the same hand-eye-poses files, with ratios.

Needs a release build of nlls (`cargo build --release`) and a Python with OpenCV for the anchor
(`pip install numpy opencv-python-headless==5.1.0.95`; pass its interpreter with --python). Then

    python3 scripts/compare_hand_eye_poses.py [--n 30] [--seeds 1-20] [--rounds 3]
                                              [--python /path/to/python] [--update BENCHMARKS.md]

generates `make_datasets.py --kind hand-eye-poses --setup S --n N --seed K` (shared/bench) for
both setups where missing, then for each round runs, file by file, OpenCV's anchor
(`opencv_anchor.py`, every method; `solve_s` is the OpenCV call alone) and
`nlls fit hand-eye-poses --json --repeat 5` (the median of the closed-form start plus the
weighted fit, reading excluded). For each setup and each unknown pose it prints the median over
the seeds of the rotation error (degrees) and the translation error (mm) of nlls and of every
OpenCV method, nlls' median over the best method's, the share of nlls' coordinates within 3
reported standard errors of the truth, and the median times. `--update FILE` writes the table
between the `<!-- generated:hand-eye-poses -->` markers.

Targets (issue 14): each median error <= 0.95x the best OpenCV method's for that figure; time
<= OpenCV's fastest method.
"""
import argparse
import datetime
import json
import math
import os
import re
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
KEYS = {"eye-to-hand": ["c_T_arm", "h_T_t"], "eye-in-hand": ["h_T_c", "arm_T_t"]}


def run_lines(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    return [json.loads(l) for l in p.stdout.splitlines() if l.strip().startswith("{")]


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def rot_err_deg(qa, qb):
    """Angle of qa * conj(qb), degrees."""
    d = qmul(qa, (qb[0], -qb[1], -qb[2], -qb[3]))
    n = math.sqrt(sum(c * c for c in d))
    return math.degrees(2 * math.atan2(math.sqrt(d[1] ** 2 + d[2] ** 2 + d[3] ** 2) / n, abs(d[0]) / n))


def left_rotvec(qa, qb):
    """Rotation vector of qa * conj(qb) (radians)."""
    d = qmul(qa, (qb[0], -qb[1], -qb[2], -qb[3]))
    if d[0] < 0:
        d = tuple(-c for c in d)
    s = math.sqrt(d[1] ** 2 + d[2] ** 2 + d[3] ** 2)
    if s < 1e-300:
        return (0.0, 0.0, 0.0)
    ang = 2 * math.atan2(s, d[0])
    return tuple(c / s * ang for c in d[1:])


def parse_seeds(s):
    out = []
    for part in s.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seeds", default="1-20")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--python", default=sys.executable, help="a Python with cv2 for the anchor")
    ap.add_argument("--data", default="/tmp/nlls-hand-eye-poses")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update", help="write the table into this file's generated:hand-eye-poses section")
    args = ap.parse_args()
    os.makedirs(args.data, exist_ok=True)
    anchor = os.path.join(SHARED, "anchors", "opencv", "opencv_anchor.py")
    files = []
    for setup in KEYS:
        for s in parse_seeds(args.seeds):
            stem = os.path.join(args.data, f"hand_eye_poses_{setup.replace('-', '_')}_n{args.n}_s{s}")
            if not os.path.exists(stem + ".csv"):
                subprocess.run([sys.executable, os.path.join(SHARED, "bench", "make_datasets.py"),
                                "--kind", "hand-eye-poses", "--setup", setup, "--n", str(args.n),
                                "--seed", str(s), "--out", args.data], check=True, capture_output=True)
            files.append((setup, s, stem))
    # errors[setup][method][key] = {"rot": [...], "trans": [...]}; times[setup][method] = [...]
    errors, times, coverage = {}, {}, {}
    for r in range(args.rounds):
        for setup, s, stem in files:
            truth = json.load(open(stem + ".truth.json"))
            cv = run_lines([args.python, anchor, "--problem", "hand-eye-poses", "--csv", stem + ".csv",
                            "--repeat", "5"])
            ours = run_lines([args.nlls, "fit", "hand-eye-poses", stem + ".csv", "--setup", setup,
                              "--json", "--repeat", "5"])[-1]
            results = [(c["anchor"].split("-")[-1], c["estimate"], c["solve_s"]) for c in cv]
            results.append(("nlls", ours["estimate"], ours["solve_seconds"]))
            for method, est, secs in results:
                times.setdefault(setup, {}).setdefault(method, []).append(secs)
                if r > 0:
                    continue
                for key in KEYS[setup]:
                    e = errors.setdefault(setup, {}).setdefault(method, {}).setdefault(key, {"rot": [], "trans": []})
                    e["rot"].append(rot_err_deg(est[key]["q_wxyz"], truth[key]["q_wxyz"]))
                    e["trans"].append(1e3 * math.dist(est[key]["t"], truth[key]["t"]))
            if r == 0:
                cov = coverage.setdefault(setup, [0, 0])
                for key in KEYS[setup]:
                    est, se = ours["estimate"][key], ours["std_errors"][key]
                    dt = [a - b for a, b in zip(est["t"], truth[key]["t"])]
                    dw = left_rotvec(est["q_wxyz"], truth[key]["q_wxyz"])
                    for d, sd in zip(dt, se["t"]):
                        cov[0] += abs(d) <= 3 * sd
                        cov[1] += 1
                    for d, sd in zip(dw, se["rot_deg"]):
                        cov[0] += abs(math.degrees(d)) <= 3 * sd
                        cov[1] += 1
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    rows = ["| setup | pose | figure | nlls | best OpenCV (method) | nlls / best | all OpenCV methods |",
            "|---|---|---|---|---|---|---|"]
    worst = 0.0
    for setup in KEYS:
        for key in KEYS[setup]:
            for fig, unit in (("rot", "°"), ("trans", " mm")):
                med = {m: statistics.median(errors[setup][m][key][fig]) for m in errors[setup]}
                ours = med.pop("nlls")
                best = min(med, key=med.get)
                worst = max(worst, ours / med[best])
                others = ", ".join(f"{m} {v:.4f}" for m, v in med.items())
                name = "rotation" if fig == "rot" else "translation"
                rows.append(f"| {setup} | {key} | median {name} error{'' if fig == 'rot' else ''} ({unit.strip()}) | "
                            f"{ours:.4f} | {med[best]:.4f} ({best}) | {ours / med[best]:.3f} | {others} |")
    trows = ["| setup | nlls fit (ms) | fastest OpenCV (ms, method) | ratio | within 3σ |", "|---|---|---|---|---|"]
    worst_t = 0.0
    for setup in KEYS:
        med = {m: statistics.median(v) for m, v in times[setup].items()}
        ours = med.pop("nlls")
        fast = min(med, key=med.get)
        worst_t = max(worst_t, ours / med[fast])
        c = coverage[setup]
        trows.append(f"| {setup} | {1e3 * ours:.3f} | {1e3 * med[fast]:.3f} ({fast}) | {ours / med[fast]:.3f} | "
                     f"{c[0]}/{c[1]} ({100 * c[0] / c[1]:.1f} %) |")
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "python3 scripts/compare_hand_eye_poses.py " + " ".join(sys.argv[1:])
    seeds = len(parse_seeds(args.seeds))
    text = (f"{when}, commit {commit}, `{cmd}` ({args.n} poses, {seeds} seeds per setup, generator defaults; "
            f"errors from the first round, times the medians over {args.rounds} interleaved rounds). "
            f"Worst: error ratio {worst:.3f} (target <= 0.95), time ratio {worst_t:.3f} (target <= 1).\n\n"
            + "\n".join(rows) + "\n\n" + "\n".join(trows) + "\n")
    print(text)
    if args.update:
        doc = open(args.update).read()
        pattern = re.compile(r"(<!-- generated:hand-eye-poses -->\n).*?(<!-- end:hand-eye-poses -->)", re.S)
        if not pattern.search(doc):
            sys.exit(f"{args.update} has no generated:hand-eye-poses section")
        open(args.update, "w").write(pattern.sub(lambda m: m.group(1) + text + m.group(2), doc))


if __name__ == "__main__":
    main()
