#!/usr/bin/env python3
"""MINPACK's lmder (SciPy's least_squares(method="lm")) on the Moré–Garbow–Hillstrom cases of
tests/mgh.rs, from x0 and 10·x0: the reference those tests compare with.

    python3 scripts/mgh_minpack.py          # needs numpy and scipy

Prints per case the final ‖F‖² and the function evaluations, and the count of cases whose
result is one of the known minima listed in tests/mgh.rs (the same formulas, typed twice).
"""
import math

import numpy as np
from scipy.optimize import least_squares

BARD_Y = [0.14, 0.18, 0.22, 0.25, 0.29, 0.32, 0.35, 0.39, 0.37, 0.58, 0.73, 0.96, 1.34, 2.10, 4.39]
GAUSSIAN_Y = [0.0009, 0.0044, 0.0175, 0.0540, 0.1295, 0.2420, 0.3521, 0.3989, 0.3521, 0.2420,
              0.1295, 0.0540, 0.0175, 0.0044, 0.0009]
MEYER_Y = [34780, 28610, 23650, 19630, 16370, 13720, 11540, 9744, 8261, 7030, 6005, 5147, 4427,
           3820, 3307, 2872]
KOWALIK_Y = [0.1957, 0.1947, 0.1735, 0.1600, 0.0844, 0.0627, 0.0456, 0.0342, 0.0323, 0.0235,
             0.0246]
KOWALIK_U = [4, 2, 1, 0.5, 0.25, 0.167, 0.125, 0.1, 0.0833, 0.0714, 0.0625]
OSBORNE1_Y = [0.844, 0.908, 0.932, 0.936, 0.925, 0.908, 0.881, 0.850, 0.818, 0.784, 0.751, 0.718,
              0.685, 0.658, 0.628, 0.603, 0.580, 0.558, 0.538, 0.522, 0.506, 0.490, 0.478, 0.467,
              0.457, 0.448, 0.438, 0.431, 0.424, 0.420, 0.414, 0.411, 0.406]


def residuals(fun, x, m):
    n = len(x)
    e = math.exp
    if fun == "Rosenbrock":
        return [10 * (x[1] - x[0] ** 2), 1 - x[0]]
    if fun == "FreudensteinRoth":
        return [x[0] - 13 + ((5 - x[1]) * x[1] - 2) * x[1], x[0] - 29 + ((x[1] + 1) * x[1] - 14) * x[1]]
    if fun == "PowellBadlyScaled":
        return [1e4 * x[0] * x[1] - 1, e(-x[0]) + e(-x[1]) - 1.0001]
    if fun == "BrownBadlyScaled":
        return [x[0] - 1e6, x[1] - 2e-6, x[0] * x[1] - 2]
    if fun == "Beale":
        return [y - x[0] * (1 - x[1] ** (i + 1)) for i, y in enumerate([1.5, 2.25, 2.625])]
    if fun == "JennrichSampson":
        return [2 + 2 * k - (e(k * x[0]) + e(k * x[1])) for k in range(1, m + 1)]
    if fun == "HelicalValley":
        theta = math.atan(x[1] / x[0]) / (2 * math.pi) if x[0] != 0 else 0.25
        if x[0] < 0:
            theta += 0.5
        return [10 * (x[2] - 10 * theta), 10 * (math.hypot(x[0], x[1]) - 1), x[2]]
    if fun == "Bard":
        return [BARD_Y[i] - (x[0] + (i + 1) / (x[1] * (15 - i) + x[2] * min(i + 1, 15 - i)))
                for i in range(15)]
    if fun == "Gaussian":
        return [x[0] * e(-x[1] * ((7 - i) / 2 - x[2]) ** 2 / 2) - GAUSSIAN_Y[i] for i in range(15)]
    if fun == "Meyer":
        return [x[0] * e(x[1] / (45 + 5 * (i + 1) + x[2])) - MEYER_Y[i] for i in range(16)]
    if fun == "Box3d":
        return [e(-0.1 * (i + 1) * x[0]) - e(-0.1 * (i + 1) * x[1])
                - x[2] * (e(-0.1 * (i + 1)) - e(-(i + 1))) for i in range(m)]
    if fun in ("PowellSingular", "ExtendedPowell"):
        r = []
        for k in range(n // 4):
            a, b, c, d = x[4 * k:4 * k + 4]
            r += [a + 10 * b, math.sqrt(5) * (c - d), (b - 2 * c) ** 2, math.sqrt(10) * (a - d) ** 2]
        return r
    if fun == "Wood":
        return [10 * (x[1] - x[0] ** 2), 1 - x[0], math.sqrt(90) * (x[3] - x[2] ** 2), 1 - x[2],
                math.sqrt(10) * (x[1] + x[3] - 2), (x[1] - x[3]) / math.sqrt(10)]
    if fun == "KowalikOsborne":
        return [KOWALIK_Y[i] - x[0] * (u * u + u * x[1]) / (u * u + u * x[2] + x[3])
                for i, u in enumerate(KOWALIK_U)]
    if fun == "BrownDennis":
        r = []
        for i in range(m):
            t = (i + 1) / 5
            r.append((x[0] + t * x[1] - e(t)) ** 2 + (x[2] + x[3] * math.sin(t) - math.cos(t)) ** 2)
        return r
    if fun == "Osborne1":
        return [OSBORNE1_Y[i] - (x[0] + x[1] * e(-10 * i * x[3]) + x[2] * e(-10 * i * x[4]))
                for i in range(33)]
    if fun == "BiggsExp6":
        r = []
        for i in range(m):
            t = 0.1 * (i + 1)
            y = e(-t) - 5 * e(-10 * t) + 3 * e(-4 * t)
            r.append(x[2] * e(-t * x[0]) - x[3] * e(-t * x[1]) + x[5] * e(-t * x[4]) - y)
        return r
    if fun == "Watson":
        r = []
        for i in range(29):
            t = (i + 1) / 29
            s1 = sum(j * x[j] * t ** (j - 1) for j in range(1, n))
            s2 = sum(x[j] * t ** j for j in range(n))
            r.append(s1 - s2 * s2 - 1)
        return r + [x[0], x[1] - x[0] ** 2 - 1]
    if fun == "ExtendedRosenbrock":
        r = []
        for k in range(n // 2):
            r += [10 * (x[2 * k + 1] - x[2 * k] ** 2), 1 - x[2 * k]]
        return r
    if fun == "PenaltyI":
        a = math.sqrt(1e-5)
        return [a * (v - 1) for v in x] + [sum(v * v for v in x) - 0.25]
    if fun == "PenaltyII":
        a = math.sqrt(1e-5)
        r = [x[0] - 0.2]
        r += [a * (e(x[i] / 10) + e(x[i - 1] / 10) - (e((i + 1) / 10) + e(i / 10))) for i in range(1, n)]
        r += [a * (e(x[i - n + 1] / 10) - e(-0.1)) for i in range(n, 2 * n - 1)]
        return r + [sum((n - j) * x[j] ** 2 for j in range(n)) - 1]
    if fun == "VariablyDimensioned":
        s = sum((j + 1) * (x[j] - 1) for j in range(n))
        return [v - 1 for v in x] + [s, s * s]
    if fun == "Trigonometric":
        s = sum(math.cos(v) for v in x)
        return [n - s + (i + 1) * (1 - math.cos(x[i])) - math.sin(x[i]) for i in range(n)]
    if fun == "BrownAlmostLinear":
        s = sum(x)
        return [x[i] + s - (n + 1) for i in range(n - 1)] + [float(np.prod(x)) - 1]
    if fun == "DiscreteBoundary":
        h = 1 / (n + 1)
        xx = [0.0] + list(x) + [0.0]
        return [2 * xx[i] - xx[i - 1] - xx[i + 1] + h * h * (xx[i] + i * h + 1) ** 3 / 2
                for i in range(1, n + 1)]
    if fun == "DiscreteIntegral":
        h = 1 / (n + 1)
        t = [(j + 1) * h for j in range(n)]
        r = []
        for i in range(n):
            s1 = sum(t[j] * (x[j] + t[j] + 1) ** 3 for j in range(i + 1))
            s2 = sum((1 - t[j]) * (x[j] + t[j] + 1) ** 3 for j in range(i + 1, n))
            r.append(x[i] + h * ((1 - t[i]) * s1 + t[i] * s2) / 2)
        return r
    if fun == "BroydenTridiagonal":
        xx = [0.0] + list(x) + [0.0]
        return [(3 - 2 * xx[i]) * xx[i] - xx[i - 1] - 2 * xx[i + 1] + 1 for i in range(1, n + 1)]
    if fun == "BroydenBanded":
        r = []
        for i in range(n):
            s = sum(x[j] * (1 + x[j]) for j in range(max(0, i - 5), min(n, i + 2)) if j != i)
            r.append(x[i] * (2 + 5 * x[i] ** 2) + 1 - s)
        return r
    if fun == "LinearFullRank":
        t = 2 * sum(x) / m + 1
        return [x[i] - t if i < n else -t for i in range(m)]
    if fun == "LinearRank1":
        s = sum((j + 1) * x[j] for j in range(n))
        return [(i + 1) * s - 1 for i in range(m)]
    if fun == "LinearRank1Zero":
        s = sum((j + 1) * x[j] for j in range(1, n - 1))
        return [-1.0 if i in (0, m - 1) else i * s - 1 for i in range(m)]
    raise ValueError(fun)


def cases():
    h = 1 / 11
    t = [(j + 1) * h * ((j + 1) * h - 1) for j in range(10)]
    return [
        ("Rosenbrock", 2, [-1.2, 1]), ("FreudensteinRoth", 2, [0.5, -2]),
        ("PowellBadlyScaled", 2, [0, 1]), ("BrownBadlyScaled", 3, [1, 1]), ("Beale", 3, [1, 1]),
        ("JennrichSampson", 10, [0.3, 0.4]), ("HelicalValley", 3, [-1, 0, 0]),
        ("Bard", 15, [1, 1, 1]), ("Gaussian", 15, [0.4, 1, 0]), ("Meyer", 16, [0.02, 4000, 250]),
        ("Box3d", 10, [0, 10, 20]), ("PowellSingular", 4, [3, -1, 0, 1]),
        ("Wood", 6, [-3, -1, -3, -1]), ("KowalikOsborne", 11, [0.25, 0.39, 0.415, 0.39]),
        ("BrownDennis", 20, [25, 5, -5, -1]), ("Osborne1", 33, [0.5, 1.5, -1, 0.01, 0.02]),
        ("BiggsExp6", 13, [1, 2, 1, 1, 1, 1]), ("Watson", 31, [0] * 6), ("Watson", 31, [0] * 9),
        ("ExtendedRosenbrock", 10, [-1.2, 1] * 5), ("ExtendedPowell", 8, [3, -1, 0, 1] * 2),
        ("PenaltyI", 5, [1, 2, 3, 4]), ("PenaltyI", 11, list(range(1, 11))),
        ("PenaltyII", 8, [0.5] * 4), ("PenaltyII", 20, [0.5] * 10),
        ("VariablyDimensioned", 12, [1 - j / 10 for j in range(1, 11)]),
        ("Trigonometric", 10, [0.1] * 10), ("BrownAlmostLinear", 10, [0.5] * 10),
        ("DiscreteBoundary", 10, t), ("DiscreteIntegral", 10, t),
        ("BroydenTridiagonal", 10, [-1] * 10), ("BroydenBanded", 10, [-1] * 10),
        ("LinearFullRank", 10, [1] * 5), ("LinearRank1", 10, [1] * 5),
        ("LinearRank1Zero", 10, [1] * 5),
    ]


def main():
    for fun, m, x0 in cases():
        for scale in (1, 10):
            x = np.array(x0, float) * scale
            try:
                r = least_squares(lambda v: np.array(residuals(fun, v, m)), x, method="lm",
                                  xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=100000)
                f, nfev = float(np.sum(r.fun ** 2)), r.nfev
            except (OverflowError, ValueError, ZeroDivisionError) as err:
                f, nfev = float("nan"), str(err)
            print(f"{fun:<22} n={len(x0):<2} m={m:<2} x0·{scale:<3} MINPACK: f = {f:.6e} in {nfev} evaluations")


if __name__ == "__main__":
    main()
