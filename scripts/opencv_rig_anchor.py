#!/usr/bin/env python3
"""OpenCV's stereo calibration as users run it, the anchor of compare_rig.py:

    python opencv_rig_anchor.py --model opencv|fisheye --csv STEM.csv [--repeat K] [--warmup W]

reads a two-camera rig file (`instant,camera,x,y,z,u,v`, scripts/make_rig.py), keeps the instants
both cameras saw, and times the pipeline: each camera calibrated alone, then the stereo fit from
those intrinsics (opencv: `cv2.calibrateCamera` flags 0, then `cv2.stereoCalibrateExtended` with
CALIB_USE_INTRINSIC_GUESS, every intrinsic refined; fisheye: `cv2.fisheye.calibrate`
CALIB_RECOMPUTE_EXTRINSIC | CALIB_FIX_SKEW, then `cv2.fisheye.stereoCalibrate` with
CALIB_USE_INTRINSIC_GUESS | CALIB_FIX_SKEW). Default criteria. One JSON line: `final_cost` =
0.5 sum |e|^2 over both cameras' corners at its estimate (reprojected by OpenCV's own
projection), `cam1_T_cam0` (its R, T: x_1 = R x_0 + T) as `{t, q_wxyz}`, each camera's estimate
by name, `solve_s` (the median over K runs of the whole pipeline) with `calibrate_s` and
`stereo_s` its parts, or `error` with OpenCV's message where it refuses the data.
"""
import argparse
import json
import os
import statistics
import sys
import time

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_camera import quat_wxyz  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="opencv", choices=["opencv", "fisheye"])
    ap.add_argument("--csv", required=True)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=0)
    args = ap.parse_args()
    data = np.loadtxt(args.csv, delimiter=",", skiprows=1)
    stem = args.csv[:-4]
    size = (1280, 1024)
    if os.path.exists(stem + ".truth.json"):
        size = tuple(json.load(open(stem + ".truth.json"))["image_size"])
    inst = data[:, 0].astype(int)
    cam = data[:, 1].astype(int)
    both = sorted(set(inst[cam == 0]) & set(inst[cam == 1]))
    pick = lambda i, k: data[(inst == i) & (cam == k)]
    obj = [pick(i, 0)[:, 2:5].astype(np.float64) for i in both]
    img = [[pick(i, k)[:, 5:7].astype(np.float64) for i in both] for k in (0, 1)]
    fisheye = args.model == "fisheye"
    line = {"anchor": f"opencv-stereo-{args.model}", "version": cv2.__version__,
            "instants": len(both), "n": int(sum(len(o) for o in obj)) * 2}
    times, calib_times, stereo_times = [], [], []
    try:
        for rep in range(-args.warmup, args.repeat):
            t0 = time.perf_counter()
            if fisheye:
                o3 = [o.reshape(-1, 1, 3) for o in obj]
                i2 = [[i.reshape(-1, 1, 2) for i in img[k]] for k in (0, 1)]
                flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
                alone = [cv2.fisheye.calibrate(o3, i2[k], size, np.zeros((3, 3)), np.zeros((4, 1)),
                                               flags=flags) for k in (0, 1)]
                t1 = time.perf_counter()
                out = cv2.fisheye.stereoCalibrate(
                    o3, i2[0], i2[1], alone[0][1], alone[0][2], alone[1][1], alone[1][2], size,
                    flags=cv2.fisheye.CALIB_USE_INTRINSIC_GUESS | cv2.fisheye.CALIB_FIX_SKEW)
                _, K0, D0, K1, D1, R, T, rvecs, tvecs = out
            else:
                alone = [cv2.calibrateCamera(obj, img[k], size, None, None, flags=0) for k in (0, 1)]
                t1 = time.perf_counter()
                out = cv2.stereoCalibrateExtended(
                    obj, img[0], img[1], alone[0][1], alone[0][2], alone[1][1], alone[1][2], size,
                    None, None, flags=cv2.CALIB_USE_INTRINSIC_GUESS)
                _, K0, D0, K1, D1, R, T, _, _, rvecs, tvecs, _ = out
            t2 = time.perf_counter()
            if rep >= 0:
                times.append(t2 - t0)
                calib_times.append(t1 - t0)
                stereo_times.append(t2 - t1)
    except cv2.error as e:
        line["error"] = str(e).strip().splitlines()[-1]
        print(json.dumps(line))
        return
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    T = np.asarray(T, dtype=np.float64).reshape(3)
    cost = 0.0
    for o, i0, i1, r, t in zip(obj, img[0], img[1], rvecs, tvecs):
        R0, _ = cv2.Rodrigues(np.asarray(r, dtype=np.float64).reshape(3))
        t0v = np.asarray(t, dtype=np.float64).reshape(3)
        poses = [(R0, t0v, K0, D0, i0), (R @ R0, R @ t0v + T, K1, D1, i1)]
        for Rc, tc, K, D, seen in poses:
            rv, _ = cv2.Rodrigues(Rc)
            if fisheye:
                p, _ = cv2.fisheye.projectPoints(o.reshape(-1, 1, 3), rv, tc.reshape(3, 1), K, D)
            else:
                p, _ = cv2.projectPoints(o, rv, tc, K, D)
            cost += 0.5 * float(np.sum((p.reshape(-1, 2) - seen) ** 2))
    names = ["k1", "k2", "k3", "k4"] if fisheye else ["k1", "k2", "p1", "p2", "k3"]

    def camera(K, D):
        d = np.asarray(D).ravel()
        return {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], **dict(zip(names, d))}

    line.update({
        "final_cost": cost,
        "cam1_T_cam0": {"t": T.tolist(), "q_wxyz": quat_wxyz(R)},
        "cameras": [{k: float(v) for k, v in camera(K, D).items()} for K, D in ((K0, D0), (K1, D1))],
        "solve_s": statistics.median(times), "calibrate_s": statistics.median(calib_times),
        "stereo_s": statistics.median(stereo_times), "solve_s_all": times,
    })
    print(json.dumps(line))


if __name__ == "__main__":
    main()
