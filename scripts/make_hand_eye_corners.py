#!/usr/bin/env python3
"""Hand-eye files from corners: a camera on the hand (or fixed, the board on the hand) sees a
board at several arm poses, projected by OpenCV's own projectPoints; the arm poses measured with
noise.

    python make_hand_eye_corners.py --setup eye-in-hand|eye-to-hand [--instants 30] [--noise 0.3]
                                    [--arm-noise 0.0001,0.02] [--seed 1] [--out DIR]

writes DIR/hec_SETUP_iI_sS.corners.csv (`view,x,y,z,u,v`, the views being instants: the camera
kind's format), .poses.csv (`instant,tx,ty,tz,qw,qx,qy,qz`, the measured armTh) and .truth.json
(`camera` by name as `nlls fit camera` writes it; the two poses under hand-eye-poses' keys:
`h_T_c`, `arm_T_t` eye-in-hand or `c_T_arm`, `h_T_t` eye-to-hand; `arm_T_h` true per instant).
The camera is a 1280 x 1024 lens drawn around fx 1100 with OpenCV's five distortion terms; it
views a 9 x 6 board (25 mm squares) from 0.35-0.7 m in a direction up to 40 degrees off the
board's normal, aimed so that the board lands anywhere in the image, rolled freely, every corner
inside the image (less 5 px). Arm noise per
component: translation in metres, a rotation vector (degrees) applied on the right. Needs numpy
and opencv-python-headless.
"""
import argparse
import json
import math
import os

import cv2
import numpy as np

from make_camera import quat_wxyz


def looking(direction, roll):
    """Rotation whose z axis is `direction`, rolled by `roll` about it."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r, _ = cv2.Rodrigues(np.array([0, 0, roll]))
    return np.column_stack([x, y, z]) @ r


def pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def small(rng, t, r):
    axis = rng.normal(size=3)
    R, _ = cv2.Rodrigues(axis / np.linalg.norm(axis) * rng.uniform(0, r))
    return pose(R, rng.uniform(-t, t, 3))


def as_json(T):
    return {"t": T[:3, 3].tolist(), "q_wxyz": quat_wxyz(T[:3, :3])}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--setup", required=True, choices=["eye-in-hand", "eye-to-hand"])
    ap.add_argument("--instants", type=int, default=30)
    ap.add_argument("--noise", type=float, default=0.3, help="pixel noise per axis (px)")
    ap.add_argument("--arm-noise", default="0.0001,0.02", help="T,R: metres, degrees per component")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    sig_t, sig_r = (float(v) for v in args.arm_noise.split(","))
    rng = np.random.default_rng(args.seed)
    u = rng.uniform
    f = u(1000, 1200)
    cam = {"fx": f, "fy": f * u(0.995, 1.005), "cx": 639.5 + u(-20, 20), "cy": 511.5 + u(-20, 20),
           "k1": u(-0.25, -0.15), "k2": u(0.05, 0.15), "p1": u(-0.001, 0.001), "p2": u(-0.001, 0.001),
           "k3": u(-0.02, 0.02)}
    K = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
    D = np.array([cam[k] for k in ("k1", "k2", "p1", "p2", "k3")])
    on_hand = pose(np.eye(3), [0, 0, 0.05]) @ small(rng, 0.04, 0.5)
    if args.setup == "eye-in-hand":
        in_base = pose(np.eye(3), [0.6, 0.1, 0.0]) @ small(rng, 0.05, 0.3)
    else:
        in_base = pose(looking(np.array([0, 1.0, -0.6]), u(-0.3, 0.3)), [0.6, -0.8, 0.6])
    w, h, margin, s = 1280, 1024, 5.0, 0.025
    board = np.array([[i * s, j * s, 0.0] for j in range(6) for i in range(9)])
    centre = np.array([4 * s, 2.5 * s, 0.0])
    rows, arm, tries = [], [], 0
    while len(arm) < args.instants:
        tries += 1
        theta, phi = u(0, math.radians(40)), u(0, 2 * math.pi)
        d = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
        dist = u(0.35, 0.7)
        at = centre + d * dist
        # Aimed off the board's centre, so that the board lands anywhere in the image (as a
        # calibration places it), not only at its centre.
        aim = centre + np.array([u(-0.35, 0.35), u(-0.28, 0.28), 0]) * dist
        t_T_c = pose(looking(aim - at, u(-math.pi, math.pi)), at)
        c_T_t = np.linalg.inv(t_T_c)
        c = board @ c_T_t[:3, :3].T + c_T_t[:3, 3]
        if np.any(c[:, 2] <= 0) or np.any(np.hypot(c[:, 0] / c[:, 2], c[:, 1] / c[:, 2]) > 1.0):
            continue
        rvec, _ = cv2.Rodrigues(c_T_t[:3, :3])
        uv, _ = cv2.projectPoints(board, rvec, c_T_t[:3, 3], K, D)
        uv = uv.reshape(-1, 2)
        if not np.all((uv[:, 0] >= margin) & (uv[:, 0] <= w - 1 - margin) & (uv[:, 1] >= margin) & (uv[:, 1] <= h - 1 - margin)):
            continue
        if args.setup == "eye-in-hand":
            arm_T_h = in_base @ t_T_c @ np.linalg.inv(on_hand)
        else:
            arm_T_h = in_base @ c_T_t @ np.linalg.inv(on_hand)
        instant = len(arm)
        arm.append(arm_T_h)
        for p, px in zip(board, uv + rng.normal(0, args.noise, uv.shape)):
            rows.append((instant, *p, *px))
    stem = os.path.join(args.out, f"hec_{args.setup}_i{args.instants}_s{args.seed}")
    os.makedirs(args.out, exist_ok=True)
    with open(stem + ".corners.csv", "w") as f:
        f.write("view,x,y,z,u,v\n")
        for r in rows:
            f.write(",".join(str(v) if i == 0 else repr(float(v)) for i, v in enumerate(r)) + "\n")
    with open(stem + ".poses.csv", "w") as f:
        f.write("instant,tx,ty,tz,qw,qx,qy,qz\n")
        for i, T in enumerate(arm):
            dR, _ = cv2.Rodrigues(rng.normal(0, math.radians(sig_r), 3))
            R = T[:3, :3] @ dR
            t = T[:3, 3] + rng.normal(0, sig_t, 3)
            f.write(f"{i}," + ",".join(repr(float(v)) for v in [*t, *quat_wxyz(R)]) + "\n")
    keys = (["h_T_c", on_hand], ["arm_T_t", in_base]) if args.setup == "eye-in-hand" else \
        (["c_T_arm", np.linalg.inv(in_base)], ["h_T_t", on_hand])
    truth = {"kind": "hand-eye-corners", "setup": args.setup, "camera": {"model": "opencv", **cam},
             keys[0][0]: as_json(keys[0][1]), keys[1][0]: as_json(keys[1][1]),
             "arm_T_h": [as_json(T) for T in arm], "image_size": [w, h], "noise_sigma": args.noise,
             "arm_noise": {"t": sig_t, "rot_deg": sig_r}, "generator": "scripts/make_hand_eye_corners.py"}
    with open(stem + ".truth.json", "w") as f:
        json.dump(truth, f, indent=1)
    print(stem)


if __name__ == "__main__":
    main()
