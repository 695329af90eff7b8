#!/usr/bin/env python3
"""How closely each unified lens model can follow a Kannala-Brandt (fisheye) lens at all,
whatever the solver: the best radial curve of the family against the fisheye's.

    python3 scripts/lens_family_fit.py TRUTH.json [TRUTH.json ...] [--max-angle 89]
                                       [--starts --nlls target/release/nlls]

For each `.truth.json` of a fisheye file (`scripts/make_camera.py --model fisheye`), the
fisheye's radius `f θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)` over θ up to --max-angle is fitted by
each family's radius `f' g(θ)`, `f'` solved in closed form at every point of a fine grid of the
family's two parameters over its published domain (double sphere: ξ in [−1, 3], α in [0, 1];
EUCM: α in [0, 1], β in (0, 2]). It prints the best RMS (px, θ uniform) of each family and where
it lies. A family whose best curve is far from the lens cannot reach the fisheye's RMS on that
lens's corners, which is what `scripts/camera_model_figures.py` measures with the whole fit.
`--starts` also fits each truth file's camera file (`.csv` beside it) with `nlls fit camera
--model double-sphere` from a grid of starts (`--init`: ξ −0.3 … 0.8, α 0.5 and 0.6, fx = fy
400 at the image centre) and prints where each ends: do the starts share one minimum?
Needs numpy.
"""
import argparse
import json
import math
import os
import subprocess
import tempfile

import numpy as np


def radius_kb(cam, th):
    k = [cam[f"k{i}"] for i in range(1, 5)]
    t2 = th * th
    return cam["fx"] * th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))


def best(target, shape, grid_a, grid_b):
    """The least RMS of `f' shape(a, b) − target` over the grid, f' in closed form."""
    out = (math.inf, None, None, None)
    for a in grid_a:
        for b in grid_b:
            g = shape(a, b)
            if g is None:
                continue
            f = g @ target / (g @ g)
            rms = float(np.sqrt(np.mean((f * g - target) ** 2)))
            if rms < out[0]:
                out = (rms, float(a), float(b), float(f))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("truth", nargs="+")
    ap.add_argument("--max-angle", type=float, default=89.0)
    ap.add_argument("--starts", action="store_true", help="also fit double-sphere from a grid of starts")
    ap.add_argument("--nlls", default=os.path.join(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__))), "target", "release", "nlls"))
    args = ap.parse_args()
    th = np.linspace(1e-3, math.radians(args.max_angle), 400)
    s, c = np.sin(th), np.cos(th)

    def double_sphere(xi, alpha):
        k = xi + c
        den = alpha * np.sqrt(s * s + k * k) + (1 - alpha) * k
        return None if np.any(den <= 0) else s / den

    def eucm(alpha, beta):
        den = alpha * np.sqrt(beta * s * s + c * c) + (1 - alpha) * c
        return None if np.any(den <= 0) else s / den

    print("| file | double sphere: best RMS (px) at (ξ, α) | EUCM: best RMS (px) at (α, β) |")
    print("|---|---|---|")
    for path in args.truth:
        cam = json.load(open(path))["camera"]
        target = radius_kb(cam, th)
        ds = best(target, double_sphere, np.linspace(-1, 3, 401), np.linspace(0, 1, 201))
        eu = best(target, eucm, np.linspace(0, 1, 201), np.linspace(0.01, 2, 200))
        print(f"| {path.rsplit('/', 1)[-1]} | {ds[0]:.3f} at ({ds[1]:.2f}, {ds[2]:.3f}) "
              f"| {eu[0]:.3f} at ({eu[1]:.3f}, {eu[2]:.2f}) |")

    if args.starts:
        print("\n| file | start (ξ, α) | RMS (px) | ξ | α | fx |\n|---|---|---|---|---|---|")
        for path in args.truth:
            for xi, alpha in [(x, a) for x in (-0.3, -0.1, 0.0, 0.2, 0.5, 0.8) for a in (0.5, 0.6)]:
                print(fit_from(args.nlls, path, xi, alpha))


def fit_from(nlls, truth, xi, alpha):
    """One row: the double-sphere fit of `truth`'s camera file from the start (ξ, α)."""
    start = {"camera": {"model": "double-sphere", "fx": 400, "fy": 400, "cx": 639.5,
                        "cy": 511.5, "xi": xi, "alpha": alpha}}
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(start, f)
    csv = truth.replace(".truth.json", ".csv")
    p = subprocess.run([nlls, "fit", "camera", csv, "--model", "double-sphere", "--image-size",
                        "1280x1024", "--init", f.name, "--json"], capture_output=True, text=True)
    os.unlink(f.name)
    name = os.path.basename(csv)
    if p.returncode != 0:
        return f"| {name} | ({xi}, {alpha}) | refused: {p.stderr.strip()[:80]} | | | |"
    d = json.loads(p.stdout.strip().splitlines()[-1])
    c = d["estimate"]["camera"]
    return (f"| {name} | ({xi}, {alpha}) | {d['rms']['value']:.5f} | {c['xi']:.4f} | "
            f"{c['alpha']:.4f} | {c['fx']:.2f} |")


if __name__ == "__main__":
    main()
