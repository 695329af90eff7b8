#!/usr/bin/env python3
"""3-D pose-graph files in g2o form, shaped as the standard sphere set: a robot on a sphere.

    python3 make_pose_graph.py [--rings 50] [--per-ring 50] [--sigma-t 0.02] [--sigma-r 0.004]
                               [--seed 1] [--out DIR]

writes DIR/sphere_RxP_sS.g2o: R rings of P poses on a sphere of radius 50 m (the robot drives
each ring, then steps to the next), an odometry edge between consecutive poses and a loop
closure from each pose to the one below it on the previous ring; every edge measured with
Gaussian noise (translation sigma-t m, rotation sigma-r rad applied on the right) and its
information the matching diagonal; the vertices start from the composed odometry, as the
published files do. Plain Python (no numpy): the file is the product.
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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rings", type=int, default=50)
    ap.add_argument("--per-ring", type=int, default=50)
    ap.add_argument("--sigma-t", type=float, default=0.02)
    ap.add_argument("--sigma-r", type=float, default=0.004)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    truth = []
    for r in range(args.rings):
        lat = -math.pi / 2 + math.pi * (r + 1) / (args.rings + 1)
        for k in range(args.per_ring):
            lon = 2 * math.pi * k / args.per_ring
            t = (50 * math.cos(lat) * math.cos(lon), 50 * math.cos(lat) * math.sin(lon), 50 * math.sin(lat))
            # Heading along the ring (east), up the sphere's normal.
            q = qmul(qexp((0.0, 0.0, lon + math.pi / 2)), qexp((lat, 0.0, 0.0)))
            truth.append((t, q))
    n = len(truth)
    st, sr = args.sigma_t, args.sigma_r

    def measure(a, b):
        d = relative(truth[a], truth[b])
        noise = ((rng.gauss(0, st), rng.gauss(0, st), rng.gauss(0, st)),
                 qexp((rng.gauss(0, sr), rng.gauss(0, sr), rng.gauss(0, sr))))
        return compose(d, noise)

    edges = []
    for i in range(1, n):
        edges.append((i - 1, i, measure(i - 1, i)))
        if i >= args.per_ring:
            edges.append((i - args.per_ring, i, measure(i - args.per_ring, i)))
    start = [truth[0]] * n
    for a, b, m in edges:
        if b == a + 1:
            start[b] = compose(start[a], m)
    info = []
    for i in range(6):
        for j in range(i, 6):
            info.append(0.0 if i != j else (1 / st ** 2 if i < 3 else 1 / sr ** 2))
    stem = os.path.join(args.out, f"sphere_{args.rings}x{args.per_ring}_s{args.seed}.g2o")
    os.makedirs(args.out, exist_ok=True)
    with open(stem, "w") as f:
        for i, (t, q) in enumerate(start):
            f.write(f"VERTEX_SE3:QUAT {i} {t[0]!r} {t[1]!r} {t[2]!r} {q[1]!r} {q[2]!r} {q[3]!r} {q[0]!r}\n")
        for a, b, (t, q) in edges:
            f.write(f"EDGE_SE3:QUAT {a} {b} {t[0]!r} {t[1]!r} {t[2]!r} {q[1]!r} {q[2]!r} {q[3]!r} {q[0]!r} "
                    + " ".join(repr(v) for v in info) + "\n")
    print(stem)


if __name__ == "__main__":
    main()
