"""The Moré–Garbow–Hillstrom least-squares test problems (ACM TOMS 7, 1981), as MINPACK's
test driver runs them (the same set as tests/mgh.rs): ``CASES`` lists
``(name, fun, x0, minima)`` with the known minima of f = ‖F‖²."""

import numpy as np

BARD_Y = [0.14, 0.18, 0.22, 0.25, 0.29, 0.32, 0.35, 0.39, 0.37, 0.58, 0.73, 0.96, 1.34, 2.10, 4.39]
GAUSSIAN_Y = [0.0009, 0.0044, 0.0175, 0.0540, 0.1295, 0.2420, 0.3521, 0.3989, 0.3521, 0.2420,
              0.1295, 0.0540, 0.0175, 0.0044, 0.0009]
MEYER_Y = [34780.0, 28610.0, 23650.0, 19630.0, 16370.0, 13720.0, 11540.0, 9744.0, 8261.0, 7030.0,
           6005.0, 5147.0, 4427.0, 3820.0, 3307.0, 2872.0]
KOWALIK_Y = [0.1957, 0.1947, 0.1735, 0.1600, 0.0844, 0.0627, 0.0456, 0.0342, 0.0323, 0.0235, 0.0246]
KOWALIK_U = [4.0, 2.0, 1.0, 0.5, 0.25, 0.167, 0.125, 0.1, 0.0833, 0.0714, 0.0625]
OSBORNE1_Y = [0.844, 0.908, 0.932, 0.936, 0.925, 0.908, 0.881, 0.850, 0.818, 0.784, 0.751, 0.718,
              0.685, 0.658, 0.628, 0.603, 0.580, 0.558, 0.538, 0.522, 0.506, 0.490, 0.478, 0.467,
              0.457, 0.448, 0.438, 0.431, 0.424, 0.420, 0.414, 0.411, 0.406]


def rosenbrock(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])


def freudenstein_roth(x):
    return np.array([x[0] - 13 + ((5 - x[1]) * x[1] - 2) * x[1],
                     x[0] - 29 + ((x[1] + 1) * x[1] - 14) * x[1]])


def powell_badly_scaled(x):
    return np.array([1e4 * x[0] * x[1] - 1, np.exp(-x[0]) + np.exp(-x[1]) - 1.0001])


def brown_badly_scaled(x):
    return np.array([x[0] - 1e6, x[1] - 2e-6, x[0] * x[1] - 2])


def beale(x):
    return np.array([y - x[0] * (1 - x[1] ** (i + 1)) for i, y in enumerate([1.5, 2.25, 2.625])])


def jennrich_sampson(x):
    k = np.arange(1, 11)
    return 2 + 2 * k - (np.exp(k * x[0]) + np.exp(k * x[1]))


def helical_valley(x):
    theta = np.arctan(x[1] / x[0]) / (2 * np.pi) if x[0] != 0 else 0.25 * np.sign(x[1])
    if x[0] < 0:
        theta += 0.5
    return np.array([10 * (x[2] - 10 * theta), 10 * (np.hypot(x[0], x[1]) - 1), x[2]])


def bard(x):
    u = np.arange(1, 16.0)
    v = 16 - u
    w = np.minimum(u, v)
    return np.asarray(BARD_Y) - (x[0] + u / (x[1] * v + x[2] * w))


def gaussian(x):
    t = (7 - np.arange(15.0)) / 2
    return x[0] * np.exp(-x[1] * (t - x[2]) ** 2 / 2) - np.asarray(GAUSSIAN_Y)


def meyer(x):
    t = 45 + 5 * np.arange(1, 17.0)
    return x[0] * np.exp(x[1] / (t + x[2])) - np.asarray(MEYER_Y)


def box3d(x):
    t = 0.1 * np.arange(1, 11.0)
    return np.exp(-t * x[0]) - np.exp(-t * x[1]) - x[2] * (np.exp(-t) - np.exp(-10 * t))


def powell_singular(x):
    return np.array([x[0] + 10 * x[1], np.sqrt(5) * (x[2] - x[3]), (x[1] - 2 * x[2]) ** 2,
                     np.sqrt(10) * (x[0] - x[3]) ** 2])


def wood(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0], np.sqrt(90) * (x[3] - x[2] ** 2), 1 - x[2],
                     np.sqrt(10) * (x[1] + x[3] - 2), (x[1] - x[3]) / np.sqrt(10)])


def kowalik_osborne(x):
    u = np.asarray(KOWALIK_U)
    return np.asarray(KOWALIK_Y) - x[0] * (u * u + x[1] * u) / (u * u + x[2] * u + x[3])


def brown_dennis(x):
    t = np.arange(1, 21.0) / 5
    return (x[0] + t * x[1] - np.exp(t)) ** 2 + (x[2] + x[3] * np.sin(t) - np.cos(t)) ** 2


def osborne1(x):
    t = 10 * np.arange(33.0)
    return np.asarray(OSBORNE1_Y) - (x[0] + x[1] * np.exp(-t * x[3]) + x[2] * np.exp(-t * x[4]))


def biggs_exp6(x):
    t = 0.1 * np.arange(1, 14.0)
    y = np.exp(-t) - 5 * np.exp(-10 * t) + 3 * np.exp(-4 * t)
    return x[2] * np.exp(-t * x[0]) - x[3] * np.exp(-t * x[1]) + x[5] * np.exp(-t * x[4]) - y


def watson(x):
    n = len(x)
    t = np.arange(1, 30.0) / 29
    j = np.arange(n)
    s1 = (x[1:] * j[1:] * t[:, None] ** (j[1:] - 1)).sum(axis=1)
    s2 = (x * t[:, None] ** j).sum(axis=1)
    return np.concatenate([s1 - s2 ** 2 - 1, [x[0], x[1] - x[0] ** 2 - 1]])


def extended_rosenbrock(x):
    r = np.empty_like(x)
    r[0::2] = 10 * (x[1::2] - x[0::2] ** 2)
    r[1::2] = 1 - x[0::2]
    return r


def extended_powell(x):
    a, b, c, d = x[0::4], x[1::4], x[2::4], x[3::4]
    r = np.empty_like(x)
    r[0::4] = a + 10 * b
    r[1::4] = np.sqrt(5) * (c - d)
    r[2::4] = (b - 2 * c) ** 2
    r[3::4] = np.sqrt(10) * (a - d) ** 2
    return r


def penalty1(x):
    return np.concatenate([np.sqrt(1e-5) * (x - 1), [np.sum(x * x) - 0.25]])


def penalty2(x):
    n = len(x)
    a = np.sqrt(1e-5)
    i = np.arange(1, n)
    y = np.exp((i + 1) / 10) + np.exp(i / 10)
    mid = a * (np.exp(x[1:] / 10) + np.exp(x[:-1] / 10) - y)
    tail = a * (np.exp(x[1:] / 10) - np.exp(-0.1))
    last = np.sum((n - np.arange(n)) * x * x) - 1
    return np.concatenate([[x[0] - 0.2], mid, tail, [last]])


def variably_dimensioned(x):
    j = np.arange(1, len(x) + 1)
    s = np.sum(j * (x - 1))
    return np.concatenate([x - 1, [s, s * s]])


def trigonometric(x):
    n = len(x)
    i = np.arange(1, n + 1)
    return n - np.sum(np.cos(x)) + i * (1 - np.cos(x)) - np.sin(x)


def brown_almost_linear(x):
    n = len(x)
    return np.concatenate([x[:-1] + np.sum(x) - (n + 1), [np.prod(x) - 1]])


def discrete_boundary(x):
    n = len(x)
    h = 1 / (n + 1)
    t = np.arange(1, n + 1) * h
    prev = np.concatenate([[0.0], x[:-1]])
    nxt = np.concatenate([x[1:], [0.0]])
    return 2 * x - prev - nxt + h * h * (x + t + 1) ** 3 / 2


def discrete_integral(x):
    n = len(x)
    h = 1 / (n + 1)
    t = np.arange(1, n + 1) * h
    g = (x + t + 1) ** 3
    r = np.empty(n)
    for i in range(n):
        s1 = np.sum(t[: i + 1] * g[: i + 1])
        s2 = np.sum((1 - t[i + 1:]) * g[i + 1:])
        r[i] = x[i] + h * ((1 - t[i]) * s1 + t[i] * s2) / 2
    return r


def broyden_tridiagonal(x):
    prev = np.concatenate([[0.0], x[:-1]])
    nxt = np.concatenate([x[1:], [0.0]])
    return (3 - 2 * x) * x - prev - 2 * nxt + 1


def broyden_banded(x):
    n = len(x)
    r = np.empty(n)
    for i in range(n):
        js = [j for j in range(max(0, i - 5), min(n, i + 2)) if j != i]
        r[i] = x[i] * (2 + 5 * x[i] ** 2) + 1 - sum(x[j] * (1 + x[j]) for j in js)
    return r


def linear_full_rank(m):
    def f(x):
        t = 2 * np.sum(x) / m + 1
        return np.concatenate([x - t, np.full(m - len(x), -t)])

    return f


def linear_rank1(m):
    def f(x):
        s = np.sum(np.arange(1, len(x) + 1) * x)
        return np.arange(1, m + 1) * s - 1

    return f


def linear_rank1_zero(m):
    def f(x):
        n = len(x)
        s = np.sum(np.arange(2, n) * x[1:-1])
        r = np.arange(m) * s - 1
        r[0] = r[-1] = -1
        return r

    return f


_h10 = 1 / 11
_t10 = np.arange(1, 11) * _h10
CASES = [
    ("rosenbrock", rosenbrock, [-1.2, 1.0], [0.0]),
    ("freudenstein-roth", freudenstein_roth, [0.5, -2.0], [0.0, 48.98425367924]),
    ("powell-badly-scaled", powell_badly_scaled, [0.0, 1.0], [0.0]),
    ("brown-badly-scaled", brown_badly_scaled, [1.0, 1.0], [0.0]),
    ("beale", beale, [1.0, 1.0], [0.0]),
    ("jennrich-sampson", jennrich_sampson, [0.3, 0.4], [124.3621823556]),
    ("helical-valley", helical_valley, [-1.0, 0.0, 0.0], [0.0]),
    ("bard", bard, [1.0, 1.0, 1.0], [8.214877306579e-3, 17.42869333333]),
    ("gaussian", gaussian, [0.4, 1.0, 0.0], [1.127932769619e-8]),
    ("meyer", meyer, [0.02, 4000.0, 250.0], [87.94585517018]),
    ("box3d", box3d, [0.0, 10.0, 20.0], [0.0]),
    ("powell-singular", powell_singular, [3.0, -1.0, 0.0, 1.0], [0.0]),
    ("wood", wood, [-3.0, -1.0, -3.0, -1.0], [0.0]),
    ("kowalik-osborne", kowalik_osborne, [0.25, 0.39, 0.415, 0.39], [3.075056038492e-4, 1.027534597971e-3]),
    ("brown-dennis", brown_dennis, [25.0, 5.0, -5.0, -1.0], [85822.20162636]),
    ("osborne1", osborne1, [0.5, 1.5, -1.0, 0.01, 0.02], [5.464894697483e-5]),
    ("biggs-exp6", biggs_exp6, [1.0, 2.0, 1.0, 1.0, 1.0, 1.0], [0.0, 5.655649925499e-3, 0.3064673386]),
    ("watson-6", watson, [0.0] * 6, [2.287670053552e-3]),
    ("watson-9", watson, [0.0] * 9, [1.399760138097e-6]),
    ("extended-rosenbrock", extended_rosenbrock, [-1.2, 1.0] * 5, [0.0]),
    ("extended-powell", extended_powell, [3.0, -1.0, 0.0, 1.0] * 2, [0.0]),
    ("penalty1-4", penalty1, [1.0, 2.0, 3.0, 4.0], [2.249978227447e-5]),
    ("penalty1-10", penalty1, list(np.arange(1, 11.0)), [7.087651467091e-5]),
    ("penalty2-4", penalty2, [0.5] * 4, [9.376293007170e-6]),
    ("penalty2-10", penalty2, [0.5] * 10, [2.936605374107e-4]),
    ("variably-dimensioned", variably_dimensioned, list(1 - np.arange(1, 11) / 10), [0.0]),
    ("trigonometric", trigonometric, [0.1] * 10, [0.0, 2.795056121876e-5]),
    ("brown-almost-linear", brown_almost_linear, [0.5] * 10, [0.0, 1.0]),
    ("discrete-boundary", discrete_boundary, list(_t10 * (_t10 - 1)), [0.0]),
    ("discrete-integral", discrete_integral, list(_t10 * (_t10 - 1)), [0.0]),
    ("broyden-tridiagonal", broyden_tridiagonal, [-1.0] * 10, [0.0]),
    ("broyden-banded", broyden_banded, [-1.0] * 10, [0.0]),
    ("linear-full-rank", linear_full_rank(10), [1.0] * 5, [5.0]),
    ("linear-rank1", linear_rank1(10), [1.0] * 5, [10 * 9 / (2 * 21)]),
    ("linear-rank1-zero", linear_rank1_zero(10), [1.0] * 5, [(100 + 30 - 6) / (2 * 17)]),
]


def at_a_minimum(f, minima):
    """f within 1e-6 relative (or 1e-10 absolute) of one of the known minima."""
    return any(abs(f - m) <= 1e-6 * max(m, 0.0) + 1e-10 for m in minima)
