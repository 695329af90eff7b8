#!/usr/bin/env python3
"""Pose-graph files in g2o form, shaped as the standard sets, with their quirks.

    python3 make_pose_graph.py [--shape sphere|garage|manhattan] [--rings 50] [--per-ring 50]
                               [--poses 3500] [--laps 8] [--sigma-t 0.02] [--sigma-r 0.004]
                               [--outliers 0.0] [--seed 1] [--truth] [--out DIR]

Shapes:
- sphere (3-D, g2o's create_sphere): R rings of P poses on a sphere of radius 50 m (the robot
  drives each ring, then steps to the next), an odometry edge between consecutive poses and a
  loop closure from each pose to the one below it on the previous ring;
- garage (3-D, the parking-garage set's shape): R floors 3 m apart, each a 40 x 20 m lap of P
  poses driven --laps times (8), the last lap a ramp up to the next floor; loop closures from
  each pose to the same spot on every earlier lap of its floor (2.6 per pose with 8 laps, as
  dense as the published file's 2.8);
- manhattan (2-D, Olson's M3500): --poses steps of 1 m on the streets of a 21 x 21 m block,
  turning left or right at random corners, a loop closure (probability 0.64) whenever the robot
  is back on a corner an earlier pose stood on: 3 500 poses give about 5 450 edges.

Every edge is measured with Gaussian noise (translation sigma-t m, rotation sigma-r rad applied
on the right), its information the matching diagonal. --outliers F replaces that fraction of
the loop closures by wrong ones (a closure to a random pose, as a front end's false match).
The vertices start from the composed odometry, as the published files do; --truth also writes
the true poses to NAME.truth.g2o. Plain Python (no numpy): the file is the product; the name is
printed.
"""
import argparse
import math
import os
import random


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def qrot(q, v):
    w, x, y, z = qmul(qmul(q, (0.0, *v)), qconj(q))
    return (x, y, z)


def qexp(v):
    a = math.sqrt(sum(x * x for x in v))
    if a < 1e-15:
        return (1.0, *(x / 2 for x in v))
    s = math.sin(a / 2) / a
    return (math.cos(a / 2), v[0] * s, v[1] * s, v[2] * s)


def compose(p, d):
    """p * d for poses (t, q)."""
    t = qrot(p[1], d[0])
    return (tuple(a + b for a, b in zip(p[0], t)), qmul(p[1], d[1]))


def relative(a, b):
    """a^-1 * b."""
    qi = qconj(a[1])
    return (qrot(qi, tuple(y - x for x, y in zip(a[0], b[0]))), qmul(qi, b[1]))


def sphere(args):
    truth = []
    for r in range(args.rings):
        lat = -math.pi / 2 + math.pi * (r + 1) / (args.rings + 1)
        for k in range(args.per_ring):
            lon = 2 * math.pi * k / args.per_ring
            t = (50 * math.cos(lat) * math.cos(lon), 50 * math.cos(lat) * math.sin(lon), 50 * math.sin(lat))
            # Heading along the ring (east), up the sphere's normal.
            q = qmul(qexp((0.0, 0.0, lon + math.pi / 2)), qexp((lat, 0.0, 0.0)))
            truth.append((t, q))
    closures = [(i - args.per_ring, i) for i in range(args.per_ring, len(truth))]
    return truth, closures, f"sphere_{args.rings}x{args.per_ring}"


def garage(args):
    """Laps of a 40 x 20 m rectangle, --laps per floor, the last climbing to the next floor."""
    laps, p = args.laps, args.per_ring
    perimeter = 120.0

    def on_lap(s):
        s %= perimeter
        for (x0, y0, dx, dy, length, yaw) in ((0, 0, 1, 0, 40, 0.0), (40, 0, 0, 1, 20, math.pi / 2),
                                              (40, 20, -1, 0, 40, math.pi), (0, 20, 0, -1, 20, -math.pi / 2)):
            if s < length:
                return x0 + dx * s, y0 + dy * s, yaw
            s -= length
        return 0.0, 0.0, 0.0

    truth, spot = [], []
    for floor in range(args.rings):
        for lap in range(laps):
            for k in range(p):
                x, y, yaw = on_lap(perimeter * k / p)
                # The last lap of a floor climbs to the next one.
                z = 3.0 * floor + (3.0 * k / p if lap == laps - 1 and floor + 1 < args.rings else 0.0)
                truth.append(((x, y, z), qexp((0.0, 0.0, yaw))))
                spot.append((floor, lap, k))
    index = {s: i for i, s in enumerate(spot)}
    closures = []
    for i, (floor, lap, k) in enumerate(spot):
        if lap == laps - 1 and floor + 1 < args.rings:
            continue  # on the ramp
        for earlier in range(lap):
            closures.append((index[(floor, earlier, k)], i))
    return truth, closures, f"garage_{args.rings}x{args.per_ring}"


def manhattan(args, rng):
    half, x, y, heading = 10, 0, 0, 0
    steps = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    cells = []
    for i in range(args.poses):
        if i > 0:
            u = rng.random()
            heading += 1 if u < 0.15 else (-1 if u < 0.3 else 0)
            for _ in range(4):
                dx, dy = steps[heading % 4]
                if abs(x + dx) <= half and abs(y + dy) <= half:
                    break
                heading += 1
            dx, dy = steps[heading % 4]
            x, y = x + dx, y + dy
        cells.append((x, y, heading))
    truth = [((float(cx), float(cy), 0.0), qexp((0.0, 0.0, h * math.pi / 2))) for cx, cy, h in cells]
    closures, last = [], {}
    for i, (cx, cy, _) in enumerate(cells):
        j = last.get((cx, cy))
        if j is not None and j + 1 < i and rng.random() < 0.64:
            closures.append((j, i))
        last[(cx, cy)] = i
    return truth, closures, f"manhattan_{args.poses}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shape", choices=["sphere", "garage", "manhattan"], default="sphere")
    ap.add_argument("--rings", type=int, default=50, help="sphere: rings; garage: floors")
    ap.add_argument("--per-ring", type=int, default=50, help="poses per ring (per lap)")
    ap.add_argument("--poses", type=int, default=3500, help="manhattan: poses")
    ap.add_argument("--laps", type=int, default=8, help="garage: laps per floor")
    ap.add_argument("--sigma-t", type=float, default=0.02)
    ap.add_argument("--sigma-r", type=float, default=0.004)
    ap.add_argument("--outliers", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--truth", action="store_true")
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    if args.shape == "sphere":
        truth, closures, name = sphere(args)
    elif args.shape == "garage":
        truth, closures, name = garage(args)
    else:
        truth, closures, name = manhattan(args, rng)
    planar = args.shape == "manhattan"
    n = len(truth)
    st, sr = args.sigma_t, args.sigma_r

    def measure(a, b):
        d = relative(truth[a], truth[b])
        if planar:
            noise = ((rng.gauss(0, st), rng.gauss(0, st), 0.0), qexp((0.0, 0.0, rng.gauss(0, sr))))
        else:
            noise = ((rng.gauss(0, st), rng.gauss(0, st), rng.gauss(0, st)),
                     qexp((rng.gauss(0, sr), rng.gauss(0, sr), rng.gauss(0, sr))))
        return compose(d, noise)

    # Odometry and closures in the order a robot records them (each closure at its later pose).
    by_pose = {}
    for a, b in closures:
        by_pose.setdefault(b, []).append(a)
    edges = []
    for i in range(1, n):
        edges.append((i - 1, i, measure(i - 1, i)))
        for a in by_pose.get(i, []):
            if args.outliers and rng.random() < args.outliers:
                # A false match: the closure names a random pose, measured as if it were right.
                wrong = rng.randrange(n)
                while wrong in (a, i):
                    wrong = rng.randrange(n)
                edges.append((wrong, i, measure(a, i)))
            else:
                edges.append((a, i, measure(a, i)))
    start = [truth[0]] * n
    for a, b, m in edges:
        if b == a + 1:
            start[b] = compose(start[a], m)
    stem = os.path.join(args.out, f"{name}_s{args.seed}" + (f"_o{args.outliers:g}" if args.outliers else "") + ".g2o")
    os.makedirs(args.out, exist_ok=True)
    write(stem, start, edges, planar, st, sr)
    if args.truth:
        write(stem[:-4] + ".truth.g2o", truth, edges, planar, st, sr)
    print(stem)


def yaw(q):
    return 2 * math.atan2(q[3], q[0])


def write(path, poses, edges, planar, st, sr):
    if planar:
        info = [1 / st ** 2, 0.0, 0.0, 1 / st ** 2, 0.0, 1 / sr ** 2]
    else:
        info = [0.0 if i != j else (1 / st ** 2 if i < 3 else 1 / sr ** 2) for i in range(6) for j in range(i, 6)]
    with open(path, "w") as f:
        for i, (t, q) in enumerate(poses):
            if planar:
                f.write(f"VERTEX_SE2 {i} {t[0]!r} {t[1]!r} {yaw(q)!r}\n")
            else:
                f.write(f"VERTEX_SE3:QUAT {i} {t[0]!r} {t[1]!r} {t[2]!r} {q[1]!r} {q[2]!r} {q[3]!r} {q[0]!r}\n")
        for a, b, (t, q) in edges:
            if planar:
                f.write(f"EDGE_SE2 {a} {b} {t[0]!r} {t[1]!r} {yaw(q)!r} " + " ".join(repr(v) for v in info) + "\n")
            else:
                f.write(f"EDGE_SE3:QUAT {a} {b} {t[0]!r} {t[1]!r} {t[2]!r} {q[1]!r} {q[2]!r} {q[3]!r} {q[0]!r} "
                        + " ".join(repr(v) for v in info) + "\n")


if __name__ == "__main__":
    main()
