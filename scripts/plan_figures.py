#!/usr/bin/env python3
"""`nlls plan` by Monte Carlo on the shared generator's files: planned poses against random ones.

Needs a release build (`cargo build --release`) and numpy. Then

    python3 scripts/plan_figures.py [--seeds 1,...,10] [--draws 200] [--update BENCHMARKS.md]

for each seed, and for `nlls plan`'s default criterion (relative A-optimal on every unknown the
fit reports) and D-optimal (`--criterion d-optimal`), generates `make_datasets.py --kind
hand-eye --n 8 --seed S` (the data so far) and `--n 500 --seed 1000+S` (its arm poses are the
candidates, the measured columns dropped), runs `nlls plan hand-eye DATA --candidates
CANDIDATES --add 5 --json`, and then, over `--draws` noise draws of the truth file's cTarm and
h_p (σ = 1 mm, as the files), fits 8 + the 5 planned poses and 8 + 10 random candidates (a new
random 10 each draw) with `nlls fit hand-eye - --json`. It prints per seed the mean squared
error of the camera translation, its rotation and h_p for both, and the realized spread of each
coordinate against the plan's prediction: as printed (σ̂ from the 8 poses, itself uncertain by
~18 % at 15 degrees of freedom) and rescaled to the true σ. Last, the time of `nlls plan` with
10⁴ candidates (median of 5, including reading and the fit). `--update FILE` writes the table
between the `<!-- generated:plan -->` markers.

Targets (issues 17 and 45): the default's 5 no worse than the random 10 on each group's MSE on
every seed; predicted standard errors within 20 % of the realized spread; 10⁴ candidates
planned in under a second. The same for camera calibration (`--kind camera --views 10` plus 5
planned of 500 board poses against plus 10 random, on fx, fy and on cx, cy; `--camera-seeds`,
`--camera-draws`).
"""
import argparse
import datetime
import json
import os
import re
import statistics
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
SIGMA = 1e-3


def make(kind_args, out):
    subprocess.run([sys.executable, os.path.join(SHARED, "bench", "make_datasets.py")] + kind_args
                   + ["--out", out], check=True, capture_output=True)


def ensure(args, name, make_args):
    """The path of generated file `name` in the data folder, made by make_datasets.py if missing."""
    path = os.path.join(args.data, name)
    if not os.path.exists(path):
        make(make_args, args.data)
    return path


def rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def read_poses(path):
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return rows[:, :7]


def run_json(cmd, stdin=None):
    p = subprocess.run(cmd, input=stdin, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    return json.loads(p.stdout)


def log_so3(r):
    """The rotation vector ω of `r` (exp([ω]×) = r), radians."""
    c = np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(c)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2
    return w if angle < 1e-12 else w * angle / np.sin(angle)


def fit_errors(nlls, poses, truth, rng):
    """Measures `poses` (n × 7: t, q_wxyz) with fresh noise, fits, returns (Δt m, Δrotation
    deg about c_T_arm's own axes, Δh_p m) as one 9-vector."""
    c_r, c_t = rot(np.array(truth["c_T_arm"]["q_wxyz"])), np.array(truth["c_T_arm"]["t"])
    h_p = np.array(truth["h_p"])
    lines = ["tx,ty,tz,qw,qx,qy,qz,cx,cy,cz"]
    for p in poses:
        arm_p = rot(p[3:7]) @ h_p + p[:3]
        c_p = c_r @ arm_p + c_t + rng.normal(0.0, SIGMA, 3)
        lines.append(",".join(repr(float(v)) for v in list(p) + list(c_p)))
    out = run_json([nlls, "fit", "hand-eye", "-", "--json"], "\n".join(lines) + "\n")
    est = out["estimate"]
    d_rot = np.degrees(log_so3(c_r.T @ rot(np.array(est["c_T_arm"]["q_wxyz"]))))
    return np.concatenate([np.array(est["c_T_arm"]["t"]) - c_t, d_rot, np.array(est["h_p"]) - h_p])


def project(k, pose, points):
    """OpenCV's model: pixels of target `points` (n × 3) seen by intrinsics `k` at pose cTt."""
    c = points @ rot(np.array(pose["q_wxyz"])).T + np.array(pose["t"])
    x, y = c[:, 0] / c[:, 2], c[:, 1] / c[:, 2]
    r2 = x * x + y * y
    radial = 1 + r2 * (k["k1"] + r2 * (k["k2"] + r2 * k["k3"]))
    xd = x * radial + 2 * k["p1"] * x * y + k["p2"] * (r2 + 2 * x * x)
    yd = y * radial + k["p1"] * (r2 + 2 * y * y) + 2 * k["p2"] * x * y
    return np.column_stack([k["fx"] * xd + k["cx"], k["fy"] * yd + k["cy"]]), c[:, 2] > 0


def calibrate_errors(nlls, poses, board, truth, noise, rng):
    """Views of the board at `poses` with fresh pixel noise, calibrated; (Δf, Δc) squared."""
    k = truth["camera"]
    w, h = truth["image_size"]
    lines = ["view,x,y,z,u,v"]
    for v, pose in enumerate(poses):
        uv, front = project(k, pose, board)
        inside = front & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
        uv = uv + rng.normal(0.0, noise, uv.shape)
        for p, q in zip(board[inside], uv[inside]):
            lines.append(f"{v}," + ",".join(repr(float(x)) for x in list(p) + list(q)))
    out = run_json([nlls, "fit", "camera", "-", "--image-size", f"{w}x{h}", "--json"], "\n".join(lines) + "\n")
    e = out["estimate"]["camera"]
    return np.array([(e[n] - k[n]) ** 2 for n in ("fx", "fy", "cx", "cy")])


def camera_rows(args):
    """10 views + 5 planned board poses of 500 candidates against + 10 random, per seed, for
    D-optimal and relative A-optimal on fx, fy, cx, cy."""
    rows = ["| seed | criterion | MSE f planned 5 (px²) | random 10 | MSE c planned 5 (px²) | random 10 "
            "| realized / predicted σ (fx fy cx cy) at the true noise |", "|" + "---|" * 7]
    criteria = CRITERIA
    wins, worst = {c: [0, 0] for c in criteria}, [1.0, 1.0]
    seeds = [int(x) for x in args.camera_seeds.split(",")]
    for s in seeds:
        data = ensure(args, f"camera_9x6_v10_s{s}.csv", ["--kind", "camera", "--views", "10", "--seed", str(s)])
        pool = ensure(args, f"camera_9x6_v500_s{1000 + s}.csv",
                      ["--kind", "camera", "--views", "500", "--seed", str(1000 + s)])
        truth = json.load(open(data.replace(".csv", ".truth.json")))
        cands = json.load(open(pool.replace(".csv", ".truth.json")))["c_T_t"]
        cand = os.path.join(args.data, f"camera_candidates_s{s}.csv")
        with open(cand, "w") as f:
            f.write("tx,ty,tz,qw,qx,qy,qz\n")
            for p in cands:
                f.write(",".join(repr(v) for v in p["t"] + p["q_wxyz"]) + "\n")
        w, h = truth["image_size"]
        rows_data = np.loadtxt(data, delimiter=",", skiprows=1, ndmin=2)
        board = rows_data[rows_data[:, 0] == rows_data[0, 0]][:, 1:4]
        noise = truth["noise_sigma"]
        rng = np.random.default_rng(s)
        sq_r = np.zeros(4)
        for _ in range(args.camera_draws):
            pick = rng.choice(len(cands), 10, replace=False)
            sq_r += calibrate_errors(args.nlls, truth["c_T_t"] + [cands[c] for c in pick], board, truth,
                                     noise, rng)
        mse_r = sq_r / args.camera_draws
        for c in criteria:
            plan = run_json([args.nlls, "plan", "camera", data, "--image-size", f"{w}x{h}", "--candidates",
                             cand, "--add", "5", "--json"] + flags(c))
            planned = truth["c_T_t"] + [cands[k] for k in plan["chosen"]]
            sq_p = np.zeros(4)
            for _ in range(args.camera_draws):
                sq_p += calibrate_errors(args.nlls, planned, board, truth, noise, rng)
            mse_p = sq_p / args.camera_draws
            pred = np.array([plan["predicted_std_errors"][4]["camera"][n] for n in ("fx", "fy", "cx", "cy")])
            ratio = np.sqrt(mse_p) / (pred * noise / plan["sigma"])
            worst = [min(worst[0], ratio.min()), max(worst[1], ratio.max())]
            m = [mse_p[:2].sum(), mse_r[:2].sum(), mse_p[2:].sum(), mse_r[2:].sum()]
            wins[c][0] += m[0] <= m[1]
            wins[c][1] += m[2] <= m[3]
            rows.append(f"| {s} | {label(c)} | {m[0]:.2f} | {m[1]:.2f} | {m[2]:.2f} | {m[3]:.2f} | "
                        + " ".join(f"{r:.2f}" for r in ratio) + " |")
            print(rows[-1], file=sys.stderr)
    summary = (f"Camera (`make_datasets.py --kind camera --views 10`, {args.camera_draws} draws): "
               + "; ".join(f"{label(c, True)}: planned ≤ random on the focal lengths in {wins[c][0]} of "
                           f"{len(seeds)} seeds, on the principal point in {wins[c][1]}" for c in criteria)
               + f"; realized / predicted σ at the true noise {worst[0]:.2f} to {worst[1]:.2f}.")
    return summary, rows


#: The criteria compared: `nlls plan`'s default (relative A-optimal on every unknown the fit
#: reports) and D-optimal.
CRITERIA = ["default", "d-optimal"]


def flags(c):
    return [] if c == "default" else ["--criterion", c]


def label(c, long=False):
    """The criterion's name in the tables (`long`: in the summary)."""
    if c == "default":
        return ("the default (relative A-optimal on the unknowns the fit reports; camera: fx, fy, "
                "cx, cy)") if long else "default"
    return "D-optimal" if long else "D"


def predicted(step):
    return np.array(step["translation_m"] + step["rotation_deg"] + step["h_p_m"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1,2,3,4,5,6,7,8,9,10")
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--camera-seeds", default="1,2,3,4,5")
    ap.add_argument("--camera-draws", type=int, default=100)
    ap.add_argument("--data", default="/tmp/nlls-plan")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update", help="write the table into this file's generated:plan section")
    args = ap.parse_args()
    os.makedirs(args.data, exist_ok=True)
    criteria = CRITERIA
    rows = ["| seed | criterion | MSE t planned 5 (mm²) | random 10 | MSE rotation planned 5 (mdeg²) "
            "| random 10 | MSE h_p planned 5 (mm²) | random 10 "
            "| realized / predicted σ, as printed | rescaled to the true σ |",
            "|" + "---|" * 10]
    sums = {c: np.zeros(6) for c in criteria}
    wins = {c: [0, 0, 0] for c in criteria}
    worst_ratio = [1.0, 1.0]
    seeds = [int(x) for x in args.seeds.split(",")]
    for s in seeds:
        data = ensure(args, f"hand_eye_n8_s{s}.csv", ["--kind", "hand-eye", "--n", "8", "--seed", str(s)])
        pool = ensure(args, f"hand_eye_n500_s{1000 + s}.csv",
                      ["--kind", "hand-eye", "--n", "500", "--seed", str(1000 + s)])
        cand_poses = read_poses(pool)
        cand = os.path.join(args.data, f"candidates_s{s}.csv")
        np.savetxt(cand, cand_poses, delimiter=",", header="tx,ty,tz,qw,qx,qy,qz", comments="")
        truth = json.load(open(data.replace(".csv", ".truth.json")))
        base = read_poses(data)
        rng = np.random.default_rng(s)
        # A new random 10 every draw: the expectation over the choice as well as the noise.
        sq_random = np.zeros(9)
        for _ in range(args.draws):
            pick = rng.choice(len(cand_poses), 10, replace=False)
            sq_random += fit_errors(args.nlls, np.vstack([base, cand_poses[pick]]), truth, rng) ** 2
        mse_random = sq_random / args.draws
        for c in criteria:
            plan = run_json([args.nlls, "plan", "hand-eye", data, "--candidates", cand, "--add", "5",
                             "--json"] + flags(c))
            planned = np.vstack([base, cand_poses[plan["chosen"]]])
            sq = np.zeros(9)
            for _ in range(args.draws):
                sq += fit_errors(args.nlls, planned, truth, rng) ** 2
            mse = sq / args.draws
            realized = np.sqrt(mse)
            pred = predicted(plan["predicted_std_errors"][4])
            as_printed = realized / pred
            rescaled = realized / (pred * SIGMA / plan["sigma"])
            worst_ratio = [min(worst_ratio[0], rescaled.min()), max(worst_ratio[1], rescaled.max())]
            # Per group: planned, random (translation and h_p in mm², rotation in mdeg²).
            m = np.array([1e6 * mse[:3].sum(), 1e6 * mse_random[:3].sum(),
                          1e6 * mse[3:6].sum(), 1e6 * mse_random[3:6].sum(),
                          1e6 * mse[6:].sum(), 1e6 * mse_random[6:].sum()])
            sums[c] += m
            for g in range(3):
                wins[c][g] += m[2 * g] <= m[2 * g + 1]
            fmt = lambda v: " ".join(f"{x:.2f}" for x in v)
            name = label(c)
            rows.append(f"| {s} | {name} | " + " | ".join(f"{v:.3f}" for v in m)
                        + f" | {fmt(as_printed)} | {fmt(rescaled)} |")
            print(rows[-1], file=sys.stderr)
    k = len(seeds)
    for c in criteria:
        name = label(c)
        m = sums[c] / k
        rows.append(f"| mean | {name} | " + " | ".join(f"{v:.3f}" for v in m) + " | | |")
    summary = "; ".join(
        f"{label(c, True)}: planned ≤ random on the translation in "
        f"{wins[c][0]} of {k} seeds, on the rotation in {wins[c][1]}, on h_p in {wins[c][2]}, "
        f"mean MSE ratios {sums[c][0] / sums[c][1]:.2f}, {sums[c][2] / sums[c][3]:.2f} and "
        f"{sums[c][4] / sums[c][5]:.2f}" for c in criteria)
    camera_summary, camera_table = camera_rows(args)
    # Planning 10⁴ candidates.
    big = ensure(args, "hand_eye_n10000_s2000.csv", ["--kind", "hand-eye", "--n", "10000", "--seed", "2000"])
    big_cand = os.path.join(args.data, "candidates_10k.csv")
    np.savetxt(big_cand, read_poses(big), delimiter=",", header="tx,ty,tz,qw,qx,qy,qz", comments="")
    data = os.path.join(args.data, "hand_eye_n8_s1.csv")
    times = []
    for _ in range(5):
        t = time.perf_counter()
        run_json([args.nlls, "plan", "hand-eye", data, "--candidates", big_cand, "--add", "5", "--json"])
        times.append(time.perf_counter() - t)
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "python3 scripts/plan_figures.py " + " ".join(sys.argv[1:])
    text = (f"{when}, commit {commit}, `{cmd}` ({args.draws} noise draws per seed; hand-eye ver.2, "
            f"8 poses + 5 planned of 500 candidates against + 10 random). {summary}. Realized / predicted σ "
            f"at the true σ: {worst_ratio[0]:.2f} to {worst_ratio[1]:.2f} (target 0.8 to 1.2). "
            f"`nlls plan` with 10⁴ candidates (reading, fit and plan): median "
            f"{1e3 * statistics.median(times):.0f} ms of 5 (target < 1 s).\n\n" + "\n".join(rows) + "\n\n"
            + camera_summary + "\n\n" + "\n".join(camera_table) + "\n")
    print(text)
    if args.update:
        doc = open(args.update).read()
        pattern = re.compile(r"(<!-- generated:plan -->\n).*?(<!-- end:plan -->)", re.S)
        if not pattern.search(doc):
            sys.exit(f"{args.update} has no generated:plan section")
        open(args.update, "w").write(pattern.sub(lambda m: m.group(1) + text + m.group(2), doc))


if __name__ == "__main__":
    main()
