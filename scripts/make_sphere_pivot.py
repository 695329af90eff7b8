#!/usr/bin/env python3
"""Deterministic synthetic sphere and pivot datasets, in the layout of
shared/bench/make_datasets.py (a CSV, its .truth.json and an .init.json):

    python3 scripts/make_sphere_pivot.py --kind sphere --n 1000 --seed 1 --out /tmp/bench
    python3 scripts/make_sphere_pivot.py --kind pivot --n 30 --seed 1 --out /tmp/bench

sphere: `x,y,z` (metres), points on a cap of aperture --cap-deg (default 60) of a sphere of
radius --radius (default 0.05 m) about a random axis, noise --sigma (default 1 mm) per axis;
truth {"center": [..], "radius": r}.

pivot: `tx,ty,tz,qw,qx,qy,qz` (the arm pose armTh, quaternion scalar first), a tool pointing
down, tilted up to --max-tilt-deg (default 30) about a random horizontal axis and turned up
to +-90 degrees about its own axis, its tip h_p resting on the pivot arm_p; noise --sigma on
the tip position; truth {"h_p": [..], "arm_p": [..]}.

--outliers F makes a fraction F of the rows gross (sphere: 5-20 mm out along the normal;
pivot: the tip 5-30 mm off). Pure standard library; the same arguments give the same bytes.
"""
import argparse
import json
import math
import os
import random


def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quat_axis_angle(axis, angle):
    n = math.sqrt(sum(c * c for c in axis))
    s = math.sin(angle / 2) / n
    return (math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s)


def quat_rotate(q, v):
    w, x, y, z = q
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    dx, dy, dz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (v[0] + 2 * (w * cx + dx), v[1] + 2 * (w * cy + dy), v[2] + 2 * (w * cz + dz))


def quat_random(rng):
    u1, u2, u3 = rng.random(), rng.random(), rng.random()
    a, b = math.sqrt(1 - u1), math.sqrt(u1)
    q = (b * math.cos(2 * math.pi * u3), a * math.sin(2 * math.pi * u2),
         a * math.cos(2 * math.pi * u2), b * math.sin(2 * math.pi * u3))
    return q if q[0] >= 0 else tuple(-c for c in q)


def unit_random(rng):
    v = [rng.gauss(0, 1) for _ in range(3)]
    n = math.sqrt(sum(c * c for c in v))
    return [c / n for c in v]


def make_sphere(rng, args):
    center = [rng.uniform(-0.5, 0.5) for _ in range(3)]
    frame = quat_random(rng)
    min_cos = math.cos(math.radians(min(max(args.cap_deg, 0.0), 360.0) / 2))
    rows = []
    for _ in range(args.n):
        c = rng.uniform(min_cos, 1.0)
        s = math.sqrt(max(0.0, 1 - c * c))
        phi = rng.uniform(0, 2 * math.pi)
        u = quat_rotate(frame, (s * math.cos(phi), s * math.sin(phi), c))
        p = [center[k] + args.radius * u[k] + rng.gauss(0, args.sigma) for k in range(3)]
        if rng.random() < args.outliers:
            off = rng.uniform(0.005, 0.02)
            p = [p[k] + off * u[k] for k in range(3)]
        rows.append(p)
    truth = {"kind": "sphere", "center": center, "radius": args.radius, "noise_sigma": args.sigma,
             "cap_deg": args.cap_deg, "outlier_fraction": args.outliers}
    init = {"center": [c + 0.01 for c in center], "radius": args.radius * 1.2}
    return "x,y,z", rows, truth, init


def make_pivot(rng, args):
    h_p = [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.uniform(0.1, 0.25)]
    arm_p = [rng.uniform(0.3, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.2)]
    down = quat_axis_angle((1.0, 0.0, 0.0), math.pi)
    rows = []
    for _ in range(args.n):
        phi = rng.uniform(0, 2 * math.pi)
        tilt = quat_axis_angle((math.cos(phi), math.sin(phi), 0.0),
                               rng.uniform(0, math.radians(args.max_tilt_deg)))
        spin = quat_axis_angle((0.0, 0.0, 1.0), rng.uniform(-1, 1) * math.pi / 2)
        q = quat_mul(quat_mul(tilt, down), spin)
        if q[0] < 0:
            q = tuple(-c for c in q)
        tip = [arm_p[k] + rng.gauss(0, args.sigma) for k in range(3)]
        if rng.random() < args.outliers:
            d, off = unit_random(rng), rng.uniform(0.005, 0.03)
            tip = [tip[k] + off * d[k] for k in range(3)]
        r_h = quat_rotate(q, h_p)
        rows.append([tip[k] - r_h[k] for k in range(3)] + list(q))
    truth = {"kind": "pivot", "h_p": h_p, "arm_p": arm_p, "noise_sigma": args.sigma,
             "max_tilt_deg": args.max_tilt_deg, "outlier_fraction": args.outliers}
    init = {"h_p": [0.0, 0.0, 0.1], "arm_p": [a + 0.02 for a in arm_p]}
    return "tx,ty,tz,qw,qx,qy,qz", rows, truth, init


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kind", choices=["sphere", "pivot"], required=True)
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sigma", type=float, default=1e-3)
    ap.add_argument("--outliers", type=float, default=0.0)
    ap.add_argument("--cap-deg", type=float, default=60.0)
    ap.add_argument("--radius", type=float, default=0.05)
    ap.add_argument("--max-tilt-deg", type=float, default=30.0)
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    rng = random.Random(f"{args.kind}-{args.seed}")
    header, rows, truth, init = (make_sphere if args.kind == "sphere" else make_pivot)(rng, args)
    os.makedirs(args.out, exist_ok=True)
    stem = os.path.join(args.out, f"{args.kind}_n{args.n}_s{args.seed}")
    with open(stem + ".csv", "w") as f:
        f.write(header + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")
    for suffix, doc in ((".truth.json", truth), (".init.json", init)):
        with open(stem + suffix, "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
    print(stem + ".csv")


if __name__ == "__main__":
    main()
