#!/usr/bin/env python3
"""Camera files of any lens model, projected by the reference that has the model.

    python make_camera.py --model opencv|fisheye|rational|double-sphere|eucm [--views 20]
                          [--max-angle 89] [--noise 0.3] [--seed 1] [--out DIR]

writes DIR/camera_MODEL_vV_aA_sS.csv (`view,x,y,z,u,v`, shared/bench/FORMAT.md's camera kind)
and .truth.json (`camera` with `model` and its parameters by name, as `nlls fit camera` writes
`estimate.camera`; `image_size`; `c_T_t` per view). A 9 x 6 board (25 mm squares) is placed
0.25-0.6 m from a 1280 x 1024 camera in a direction uniform over the cap within --max-angle of
the optical axis, facing the camera within 45 degrees and rolled up to 30; a view is drawn again
unless every corner lies within --max-angle of the axis and inside the image (less 5 px). The
pixels come from OpenCV's own functions where it has the model (`cv2.fisheye.projectPoints`,
`cv2.projectPoints` with the default model's 5 coefficients or the rational model's 8) and from
the model's published formula otherwise (double sphere: Usenko et al. 2018; EUCM: Khomutenko et al. 2016). Each seed
draws its own lens around a typical one. Needs numpy and opencv-python-headless.

OpenCV's fisheye projection mirrors points at 90 degrees or more from the axis (it takes atan(r/z)),
so --max-angle must stay below 90 for --model fisheye.
"""
import argparse
import json
import math
import os

import cv2
import numpy as np


def lens(model, rng):
    """A typical lens of the model, drawn around a nominal one."""
    u = rng.uniform
    if model == "fisheye":
        # 180 degrees across the width: 90 degrees from the axis at the left and right edges.
        f = u(395, 415)
        return {"fx": f, "fy": f * u(0.997, 1.003), "cx": 639.5 + u(-8, 8), "cy": 511.5 + u(-8, 8),
                "k1": u(0.02, 0.06), "k2": u(-0.012, -0.004), "k3": u(0.0, 0.003), "k4": u(-0.001, 0.0)}
    if model == "opencv":
        f = u(1080, 1120)
        return {"fx": f, "fy": f * u(0.997, 1.003), "cx": 639.5 + u(-15, 15), "cy": 511.5 + u(-15, 15),
                "k1": u(-0.25, -0.15), "k2": u(0.05, 0.1), "p1": u(-0.001, 0.001), "p2": u(-0.001, 0.001),
                "k3": u(-0.02, 0.0)}
    if model == "rational":
        f = u(850, 950)
        return {"fx": f, "fy": f * u(0.997, 1.003), "cx": 639.5 + u(-15, 15), "cy": 511.5 + u(-15, 15),
                "k1": u(0.2, 0.4), "k2": u(-0.08, -0.02), "p1": u(-0.001, 0.001), "p2": u(-0.001, 0.001),
                "k3": u(0.0, 0.02), "k4": u(0.45, 0.65), "k5": u(-0.04, 0.0), "k6": u(0.0, 0.008)}
    if model == "double-sphere":
        f = u(270, 290)
        return {"fx": f, "fy": f * u(0.997, 1.003), "cx": 639.5 + u(-8, 8), "cy": 511.5 + u(-8, 8),
                "xi": u(-0.2, -0.1), "alpha": u(0.55, 0.6)}
    if model == "eucm":
        f = u(370, 390)
        return {"fx": f, "fy": f * u(0.997, 1.003), "cx": 639.5 + u(-8, 8), "cy": 511.5 + u(-8, 8),
                "alpha": u(0.58, 0.66), "beta": u(0.95, 1.15)}
    raise SystemExit(f"unknown model {model}")


def project(model, cam, rvec, tvec, pts):
    """Pixels of target points `pts` (n, 3) seen with pose (rvec, tvec); NaN where not seen."""
    K = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
    if model == "fisheye":
        d = np.array([cam[k] for k in ("k1", "k2", "k3", "k4")])
        uv, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), rvec, tvec, K, d)
        return uv.reshape(-1, 2)
    if model in ("opencv", "rational"):
        names = ("k1", "k2", "p1", "p2", "k3") + (("k4", "k5", "k6") if model == "rational" else ())
        d = np.array([cam[k] for k in names])
        uv, _ = cv2.projectPoints(pts, rvec, tvec, K, d)
        return uv.reshape(-1, 2)
    R, _ = cv2.Rodrigues(rvec)
    c = pts @ R.T + tvec.reshape(1, 3)
    x, y, z = c[:, 0], c[:, 1], c[:, 2]
    if model == "double-sphere":
        xi, a = cam["xi"], cam["alpha"]
        d1 = np.sqrt(x * x + y * y + z * z)
        k = xi * d1 + z
        den = a * np.sqrt(x * x + y * y + k * k) + (1 - a) * k
    else:
        a, b = cam["alpha"], cam["beta"]
        den = a * np.sqrt(b * (x * x + y * y) + z * z) + (1 - a) * z
    return np.stack([cam["fx"] * x / den + cam["cx"], cam["fy"] * y / den + cam["cy"]], axis=1)


def rotation_between(a, b):
    """The rotation vector taking unit vector a to unit vector b."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        return np.zeros(3) if c > 0 else np.array([math.pi, 0.0, 0.0])
    return axis / s * math.atan2(s, c)


def quat_wxyz(R):
    """The unit quaternion (w, x, y, z), w >= 0, of rotation matrix R."""
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return [w, x, y, z]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, choices=["opencv", "fisheye", "rational", "double-sphere", "eucm"])
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--max-angle", type=float, default=89.0, help="degrees from the optical axis")
    ap.add_argument("--noise", type=float, default=0.3, help="pixel noise per axis (px)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    if args.model == "fisheye" and args.max_angle >= 90:
        raise SystemExit("--model fisheye: OpenCV's projection mirrors points at 90 degrees or more")
    rng = np.random.default_rng(args.seed)
    cam = lens(args.model, rng)
    w, h, margin, s = 1280, 1024, 5.0, 0.025
    board = np.array([[i * s, j * s, 0.0] for j in range(6) for i in range(9)])
    centre = np.array([4 * s, 2.5 * s, 0.0])
    limit = math.radians(args.max_angle)
    rows, poses, tries = [], [], 0
    while len(poses) < args.views:
        tries += 1
        if tries > 100000 * args.views:
            raise SystemExit("cannot place the board within the field of view")
        theta = math.acos(1 - rng.uniform() * (1 - math.cos(limit)))
        phi = rng.uniform(0, 2 * math.pi)
        direction = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
        face, _ = cv2.Rodrigues(rotation_between(np.array([0, 0, 1.0]), direction))
        psi = rng.uniform(0, 2 * math.pi)
        tilt, _ = cv2.Rodrigues(np.array([math.cos(psi), math.sin(psi), 0]) * math.radians(rng.uniform(0, 45)))
        roll, _ = cv2.Rodrigues(np.array([0, 0, 1.0]) * math.radians(rng.uniform(-30, 30)))
        R = face @ tilt @ roll
        t = direction * rng.uniform(0.25, 0.6) - R @ centre
        c = board @ R.T + t
        angle = np.arctan2(np.hypot(c[:, 0], c[:, 1]), c[:, 2])
        if angle.max() > limit:
            continue
        rvec, _ = cv2.Rodrigues(R)
        uv = project(args.model, cam, rvec, t, board)
        inside = (uv[:, 0] >= margin) & (uv[:, 0] <= w - 1 - margin) & (uv[:, 1] >= margin) & (uv[:, 1] <= h - 1 - margin)
        if not (np.all(np.isfinite(uv)) and inside.all()):
            continue
        view = len(poses)
        poses.append({"t": t.tolist(), "q_wxyz": quat_wxyz(R)})
        noisy = uv + rng.normal(0, args.noise, uv.shape)
        for p, px in zip(board, noisy):
            rows.append((view, *p, *px))
    stem = os.path.join(args.out, f"camera_{args.model}_v{args.views}_a{args.max_angle:g}_s{args.seed}")
    os.makedirs(args.out, exist_ok=True)
    with open(stem + ".csv", "w") as f:
        f.write("view,x,y,z,u,v\n")
        for r in rows:
            f.write(",".join(repr(float(v)) if i else str(v) for i, v in enumerate(r)) + "\n")
    truth = {"kind": "camera", "camera": {"model": args.model, **cam}, "image_size": [w, h],
             "c_T_t": poses, "noise_sigma": args.noise, "max_angle_deg": args.max_angle,
             "views_drawn": tries, "generator": "scripts/make_camera.py"}
    with open(stem + ".truth.json", "w") as f:
        json.dump(truth, f, indent=1)
    print(stem)


if __name__ == "__main__":
    main()
