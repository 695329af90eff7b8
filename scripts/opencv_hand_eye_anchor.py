#!/usr/bin/env python3
"""OpenCV's hand-eye pipeline on a corners file, the anchor of compare_hand_eye_corners.py:

    python opencv_hand_eye_anchor.py --setup eye-in-hand|eye-to-hand --stem STEM

reads STEM.corners.csv (`view,x,y,z,u,v`) and STEM.poses.csv (`instant,tx,ty,tz,qw,qx,qy,qz`,
armTh), then runs the pipeline users run: `cv2.calibrateCamera` (flags 0), `cv2.solvePnP` per
view with those intrinsics, then `cv2.calibrateHandEye` with each of its five methods and
`cv2.calibrateRobotWorldHandEye` with each of its two. One JSON line: per method the two poses
under hand-eye-poses' keys (`h_T_c`, `arm_T_t` eye-in-hand; `c_T_arm`, `h_T_t` eye-to-hand) as
`{t, q_wxyz}` (calibrateHandEye gives the first only), and `seconds` of the whole pipeline per
method (the calibration and PnP shared).
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_camera import quat_wxyz  # noqa: E402


def quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.asarray(t).reshape(3)
    return T


def as_json(T):
    return {"t": T[:3, 3].tolist(), "q_wxyz": quat_wxyz(T[:3, :3])}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--setup", required=True, choices=["eye-in-hand", "eye-to-hand"])
    ap.add_argument("--stem", required=True)
    args = ap.parse_args()
    data = np.loadtxt(args.stem + ".corners.csv", delimiter=",", skiprows=1)
    poses = np.loadtxt(args.stem + ".poses.csv", delimiter=",", skiprows=1, ndmin=2)
    views = sorted(set(data[:, 0].astype(int)))
    obj = [data[data[:, 0] == v, 1:4].astype(np.float64) for v in views]
    img = [data[data[:, 0] == v, 4:6].astype(np.float64) for v in views]
    arm = {int(r[0]): pose(quat_matrix(r[4:8] / np.linalg.norm(r[4:8])), r[1:4]) for r in poses}
    arm_T_h = [arm[v] for v in views]
    t0 = time.perf_counter()
    _, K, D, _, _ = cv2.calibrateCamera(obj, img, (1280, 1024), None, None, flags=0)
    c_T_t = []
    for o, i in zip(obj, img):
        ok, rvec, tvec = cv2.solvePnP(o, i, K, D)
        R, _ = cv2.Rodrigues(rvec)
        c_T_t.append(pose(R, tvec))
    shared = time.perf_counter() - t0
    out = {"anchor": "opencv-hand-eye-pipeline", "version": cv2.__version__, "methods": {}}
    eye_in_hand = args.setup == "eye-in-hand"
    # calibrateHandEye: gripper2base and target2cam (eye-in-hand) give cam2gripper = h_T_c;
    # eye-to-hand passes base2gripper and gets cam2base = arm_T_c = c_T_arm⁻¹.
    g = arm_T_h if eye_in_hand else [np.linalg.inv(T) for T in arm_T_h]
    for name in ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS"):
        t = time.perf_counter()
        R, tv = cv2.calibrateHandEye([T[:3, :3] for T in g], [T[:3, 3:4] for T in g],
                                     [T[:3, :3] for T in c_T_t], [T[:3, 3:4] for T in c_T_t],
                                     method=getattr(cv2, f"CALIB_HAND_EYE_{name}"))
        X = pose(R, tv)
        first = X if eye_in_hand else np.linalg.inv(X)
        out["methods"][name.lower()] = {"first": as_json(first), "seconds": shared + time.perf_counter() - t}
    # calibrateRobotWorldHandEye: world2cam c_T_t and base2gripper; eye-in-hand: base2gripper =
    # armTh⁻¹, out base2world = t_T_arm and gripper2cam = c_T_h. Eye-to-hand: the target is the
    # "world" on the gripper, "base2gripper" = armTh, out "base2world" = t_T_h and "gripper2cam"
    # = c_T_arm.
    b = [np.linalg.inv(T) for T in arm_T_h] if eye_in_hand else arm_T_h
    w2c = c_T_t
    for name in ("SHAH", "LI"):
        t = time.perf_counter()
        Rx, tx, Rz, tz = cv2.calibrateRobotWorldHandEye(
            [T[:3, :3] for T in w2c], [T[:3, 3:4] for T in w2c], [T[:3, :3] for T in b], [T[:3, 3:4] for T in b],
            method=getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{name}"))
        X, Z = pose(Rx, tx), pose(Rz, tz)
        if eye_in_hand:
            first, second = np.linalg.inv(Z), np.linalg.inv(X)
        else:
            first, second = Z, np.linalg.inv(X)
        out["methods"][name.lower()] = {"first": as_json(first), "second": as_json(second),
                                        "seconds": shared + time.perf_counter() - t}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
