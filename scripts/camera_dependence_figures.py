#!/usr/bin/env python3
"""How often `nlls fit camera` says that parameters are nearly dependent, per lens model, and
whether it says so where the standard errors cannot be trusted (issue 42):

    python3 scripts/camera_dependence_figures.py --python /path/to/python [--seeds 100]
                                                 [--update BENCHMARKS.md]

For each case, `--seeds` files of the model's own lens (`scripts/make_camera.py --model M
--max-angle A --seed S`: 20 views of a 9 x 6 board, 0.3 px, the lens drawn anew per seed) are
fitted by `nlls fit camera --model M` (the rational model also with k3, k5, k6 held). Per case:
how often the warning "... are nearly dependent" is given (and how often the fit has no
standard errors at all: the trade exact to working precision, said by another warning); the smallest eigenvalue of the
free camera parameters' correlation matrix (from the JSON covariance) over the seeds, which the
warning compares with 1e-7; and the share of seeds whose every distortion parameter lies within
3 reported standard errors of the truth, apart for the fits with and without the warning. Needs
a release build and a Python with numpy and OpenCV for the generator. `--update FILE` writes the
`<!-- generated:camera-dependence -->` section.
"""
import argparse
import json
import math
import os
import sys

from camera_model_figures import fit, make
from compare_bal import stamp, write_section

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
# (generator model, max angle, fitted model, --fix)
CASES = [("opencv", 35, "opencv", None), ("rational", 45, "rational", None),
         ("rational", 45, "rational", "k3,k5,k6"), ("fisheye", 89, "fisheye", None),
         ("double-sphere", 95, "double-sphere", None), ("eucm", 95, "eucm", None)]
DISTORTION = {"opencv": ["k1", "k2", "p1", "p2", "k3"],
              "rational": ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"],
              "fisheye": ["k1", "k2", "k3", "k4"], "double-sphere": ["xi", "alpha"], "eucm": ["alpha", "beta"]}


def smallest_eigenvalue(a):
    """The smallest eigenvalue of the symmetric matrix `a` (list of rows), by cyclic Jacobi."""
    n = len(a)
    a = [row[:] for row in a]
    for _ in range(100):
        off = sum(a[i][j] ** 2 for i in range(n) for j in range(n) if i != j)
        if off < 1e-30:
            break
        for p in range(n):
            for q in range(p + 1, n):
                if abs(a[p][q]) < 1e-300:
                    continue
                theta = (a[q][q] - a[p][p]) / (2 * a[p][q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1))
                c = 1 / math.sqrt(t * t + 1)
                s = t * c
                for k in range(n):
                    akp, akq = a[k][p], a[k][q]
                    a[k][p], a[k][q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p][k], a[q][k]
                    a[p][k], a[q][k] = c * apk - s * aqk, s * apk + c * aqk
    return min(a[i][i] for i in range(n))


def correlation_floor(d):
    """The smallest eigenvalue of the free camera parameters' correlation matrix, or None."""
    cov = d.get("covariance")
    if not cov:
        return None
    order, m = cov["order"], cov["matrix"]
    free = [i for i, name in enumerate(order) if name.startswith("camera.") and m[i][i] > 0]
    if d.get("fix_aspect_ratio"):
        free = [i for i in free if order[i] != "camera.fx"]
    corr = [[m[i][j] / math.sqrt(m[i][i] * m[j][j]) for j in free] for i in free]
    return smallest_eigenvalue(corr)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--data", default="/tmp/nlls-camera/dependence")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--update")
    args = ap.parse_args()
    rows = ["| lens | fitted | max angle | warned | smallest eigenvalue (min – max) "
            "| distortion within 3σ: warned | not warned |", "|---|---|---|---|---|---|---|"]
    for gen, angle, model, fix in CASES:
        warned, singular, floors = 0, 0, []
        within = {True: [0, 0], False: [0, 0]}
        for s in range(1, args.seeds + 1):
            stem = make(args.python, gen, angle, s, args.data)
            truth = json.load(open(stem + ".truth.json"))["camera"]
            d = fit(args.nlls, stem, model, fix)
            w = any("nearly dependent" in x for x in d["warnings"])
            warned += w
            singular += any("no standard errors" in x for x in d["warnings"])
            floor = correlation_floor(d)
            if floor is not None:
                floors.append(floor)
            se = (d.get("std_errors") or {}).get("camera")
            if se:
                est = d["estimate"]["camera"]
                ok = all(abs(est[k] - truth[k]) <= 3 * se[k] for k in DISTORTION[model] if se[k] > 0)
                within[w][0] += ok
                within[w][1] += 1

        def share(c):
            return f"{100 * c[0] / c[1]:.0f} % of {c[1]}" if c[1] else "—"
        fitted = model + (f" --fix {fix}" if fix else "")
        span = f"{min(floors):.1e} – {max(floors):.1e}" if floors else "—"
        exact = f" (and {singular} without σ)" if singular else ""
        rows.append(f"| {gen} | {fitted} | {angle}° | {warned} of {args.seeds}{exact} | {span} | "
                    f"{share(within[True])} | {share(within[False])} |")
        print(rows[-1], flush=True)
    when, commit, cmd = stamp("camera_dependence_figures.py")
    text = (f"{when}, commit {commit}, `{cmd}`: the warning fires below a smallest eigenvalue of 1e-7.\n\n"
            + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "camera-dependence", text.rstrip("\n"))


if __name__ == "__main__":
    main()
