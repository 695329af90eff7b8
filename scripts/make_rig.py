#!/usr/bin/env python3
"""Rig files: several cameras fixed to each other see one board, projected by OpenCV's own
functions.

    python make_rig.py [--model opencv|fisheye] [--cameras 2] [--instants 20] [--noise 0.3]
                       [--seed 1] [--may-miss] [--out DIR]

writes DIR/rig_MODEL_cC_iI_sS.csv (`instant,camera,x,y,z,u,v`, one row per corner, the input of
`nlls fit rig`) and .truth.json (`cameras`, each with `model` and its parameters by name as
`nlls fit rig` writes `estimate.cameras`; `rig`, each camera's pose in the rig `rig_T_cam` as
`{t, q_wxyz}`, camera 0's the identity; `rig_T_t` per instant; `image_size`). Each camera is a
1280 x 1024 lens drawn around a typical one (opencv: fx 1000-1200 with OpenCV's five distortion
terms, projected by `cv2.projectPoints`; fisheye: fx 395-415 with Kannala-Brandt's k1..k4,
`cv2.fisheye.projectPoints`), camera k placed 0.12 k m along the rig's x axis (and up to 1 cm
off it), turned up to 5 degrees. A 9 x 6 board (25 mm squares) is placed in the rig frame in a
direction within 25 degrees (fisheye: 50) of its z axis, 0.5-1.2 m away (fisheye: 0.3-0.7),
tilted up to 45 degrees and rolled up to 30; a camera sees it when every corner is in front of
it and inside its image (less 5 px). An instant is kept when every camera sees the board, or
with --may-miss when one does (cameras then miss some). Needs numpy and opencv-python-headless.
"""
import argparse
import json
import math
import os

import cv2
import numpy as np

from make_camera import quat_wxyz


def lens(model, rng):
    """A typical lens of the model, drawn around a nominal one."""
    u = rng.uniform
    if model == "fisheye":
        f = u(395, 415)
        return {"fx": f, "fy": f * u(0.997, 1.003), "cx": 639.5 + u(-8, 8), "cy": 511.5 + u(-8, 8),
                "k1": u(0.02, 0.06), "k2": u(-0.012, -0.004), "k3": u(0.0, 0.003), "k4": u(-0.001, 0.0)}
    f = u(1000, 1200)
    return {"fx": f, "fy": f * u(0.995, 1.005), "cx": 639.5 + u(-20, 20), "cy": 511.5 + u(-20, 20),
            "k1": u(-0.25, -0.15), "k2": u(0.05, 0.15), "p1": u(-0.001, 0.001), "p2": u(-0.001, 0.001),
            "k3": u(-0.02, 0.02)}


def project(model, cam, R, t, pts):
    """Pixels of target points `pts` (n, 3) at camera-frame pose (R, t); None if any is behind."""
    c = pts @ R.T + t
    if np.any(c[:, 2] <= 1e-6):
        return None
    K = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
    rvec, _ = cv2.Rodrigues(R)
    if model == "fisheye":
        # OpenCV's fisheye projection mirrors points at 90 degrees or more from the axis.
        if np.any(np.arctan2(np.hypot(c[:, 0], c[:, 1]), c[:, 2]) >= math.radians(89)):
            return None
        d = np.array([cam[k] for k in ("k1", "k2", "k3", "k4")])
        uv, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), rvec, t.reshape(3, 1), K, d)
    else:
        d = np.array([cam[k] for k in ("k1", "k2", "p1", "p2", "k3")])
        # Within the undistorted radius 1 (45 degrees), where the polynomial is monotonic.
        if np.any(np.hypot(c[:, 0] / c[:, 2], c[:, 1] / c[:, 2]) > 1.0):
            return None
        uv, _ = cv2.projectPoints(pts, rvec, t, K, d)
    return uv.reshape(-1, 2)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="opencv", choices=["opencv", "fisheye"])
    ap.add_argument("--cameras", type=int, default=2)
    ap.add_argument("--instants", type=int, default=20)
    ap.add_argument("--noise", type=float, default=0.3, help="pixel noise per axis (px)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--may-miss", action="store_true", help="keep instants some camera misses")
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    cams = [lens(args.model, rng) for _ in range(args.cameras)]
    rig = [(np.eye(3), np.zeros(3))]
    for k in range(1, args.cameras):
        axis = rng.normal(size=3)
        R, _ = cv2.Rodrigues(axis / np.linalg.norm(axis) * math.radians(rng.uniform(0, 5)))
        rig.append((R, np.array([0.12 * k, rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)])))
    w, h, margin, s = 1280, 1024, 5.0, 0.025
    board = np.array([[i * s, j * s, 0.0] for j in range(6) for i in range(9)])
    centre = np.array([4 * s, 2.5 * s, 0.0])
    wide = args.model == "fisheye"
    limit = math.radians(50 if wide else 25)
    near, far = (0.3, 0.7) if wide else (0.5, 1.2)
    middle = np.mean([t for _, t in rig], axis=0)
    rows, targets, tries = [], [], 0
    while len(targets) < args.instants:
        tries += 1
        if tries > 100000 * args.instants:
            raise SystemExit("cannot place the board where the cameras see it")
        theta = math.acos(1 - rng.uniform() * (1 - math.cos(limit)))
        phi = rng.uniform(0, 2 * math.pi)
        direction = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
        psi = rng.uniform(0, 2 * math.pi)
        tilt, _ = cv2.Rodrigues(np.array([math.cos(psi), math.sin(psi), 0]) * math.radians(rng.uniform(0, 45)))
        roll, _ = cv2.Rodrigues(np.array([0, 0, 1.0]) * math.radians(rng.uniform(-30, 30)))
        R = tilt @ roll
        t = middle + direction * rng.uniform(near, far) - R @ centre
        seen = {}
        for k, (cam, (Rk, tk)) in enumerate(zip(cams, rig)):
            # cam_T_t = rig_T_cam^-1 rig_T_t.
            uv = project(args.model, cam, Rk.T @ R, Rk.T @ (t - tk), board)
            if uv is None or not np.all(np.isfinite(uv)):
                continue
            if np.all((uv[:, 0] >= margin) & (uv[:, 0] <= w - 1 - margin)
                      & (uv[:, 1] >= margin) & (uv[:, 1] <= h - 1 - margin)):
                seen[k] = uv
        if not seen or (not args.may_miss and len(seen) < args.cameras):
            continue
        instant = len(targets)
        targets.append({"t": t.tolist(), "q_wxyz": quat_wxyz(R)})
        for k, uv in sorted(seen.items()):
            noisy = uv + rng.normal(0, args.noise, uv.shape)
            for p, px in zip(board, noisy):
                rows.append((instant, k, *p, *px))
    tag = "_miss" if args.may_miss else ""
    stem = os.path.join(args.out, f"rig_{args.model}_c{args.cameras}_i{args.instants}_s{args.seed}{tag}")
    os.makedirs(args.out, exist_ok=True)
    with open(stem + ".csv", "w") as f:
        f.write("instant,camera,x,y,z,u,v\n")
        for r in rows:
            f.write(",".join(str(v) if i < 2 else repr(float(v)) for i, v in enumerate(r)) + "\n")
    truth = {"kind": "rig", "cameras": [{"model": args.model, **c} for c in cams],
             "rig": [{"t": t.tolist(), "q_wxyz": quat_wxyz(R)} for R, t in rig],
             "rig_T_t": targets, "image_size": [w, h], "noise_sigma": args.noise,
             "instants_drawn": tries, "generator": "scripts/make_rig.py"}
    with open(stem + ".truth.json", "w") as f:
        json.dump(truth, f, indent=1)
    print(stem)


if __name__ == "__main__":
    main()
