#!/usr/bin/env python3
"""OpenCV's calibration of the lens models it has, as the anchor of compare_camera.py --model:

    python opencv_models_anchor.py --model fisheye|rational --csv STEM.csv [--repeat K] [--warmup W]
                                   [--max-iterations N]

fisheye: cv2.fisheye.calibrate, flags CALIB_RECOMPUTE_EXTRINSIC | CALIB_FIX_SKEW, default
criteria; rational: cv2.calibrateCamera, flags CALIB_RATIONAL_MODEL, default criteria. Either with
`--max-iterations N` runs under criteria (COUNT | EPS, N, DBL_EPSILON): how far OpenCV gets in N
iterations. Image size 1280 x 1024 unless STEM.truth.json says otherwise. One JSON line: `rms_px` (OpenCV's return value), `final_cost` =
0.5 sum |e_i|^2 at its estimate (reprojected by OpenCV's own projectPoints), `estimate` by name,
`solve_s` (the median of the calibration call alone over K runs), or `error` with OpenCV's
message where it refuses the data (exit status 0: a refusal is a result).
"""
import argparse
import json
import os
import statistics
import time

import cv2
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, choices=["fisheye", "rational"])
    ap.add_argument("--csv", required=True)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=0)
    ap.add_argument("--max-iterations", type=int)
    args = ap.parse_args()
    data = np.loadtxt(args.csv, delimiter=",", skiprows=1)
    stem = args.csv[:-4]
    size = (1280, 1024)
    if os.path.exists(stem + ".truth.json"):
        size = tuple(json.load(open(stem + ".truth.json"))["image_size"])
    views = sorted(set(data[:, 0].astype(int)))
    obj = [data[data[:, 0] == v, 1:4].astype(np.float64) for v in views]
    img = [data[data[:, 0] == v, 4:6].astype(np.float64) for v in views]
    line = {"anchor": f"opencv-{args.model}", "version": cv2.__version__, "n": len(data), "views": len(views)}
    times = []
    criteria = {}
    if args.max_iterations:
        criteria["criteria"] = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, args.max_iterations,
                                np.finfo(float).eps)
    try:
        for rep in range(-args.warmup, args.repeat):
            t = time.perf_counter()
            if args.model == "fisheye":
                flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
                rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(
                    [o.reshape(-1, 1, 3) for o in obj], [i.reshape(-1, 1, 2) for i in img], size,
                    np.zeros((3, 3)), np.zeros((4, 1)), flags=flags, **criteria)
            else:
                rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None,
                                                              flags=cv2.CALIB_RATIONAL_MODEL, **criteria)
            if rep >= 0:
                times.append(time.perf_counter() - t)
    except cv2.error as e:
        line["error"] = str(e).strip().splitlines()[-1]
        print(json.dumps(line))
        return
    cost = 0.0
    for o, i, r, t in zip(obj, img, rvecs, tvecs):
        if args.model == "fisheye":
            p, _ = cv2.fisheye.projectPoints(o.reshape(-1, 1, 3), r, t, K, D)
        else:
            p, _ = cv2.projectPoints(o, r, t, K, D)
        cost += 0.5 * float(np.sum((p.reshape(-1, 2) - i) ** 2))
    d = np.asarray(D).ravel()
    names = ["k1", "k2", "k3", "k4"] if args.model == "fisheye" else ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"]
    est = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], **dict(zip(names, d[: len(names)]))}
    line.update({"rms_px": rms, "final_cost": cost, "estimate": {k: float(v) for k, v in est.items()},
                 "solve_s": statistics.median(times), "solve_s_all": times})
    print(json.dumps(line))


if __name__ == "__main__":
    main()
