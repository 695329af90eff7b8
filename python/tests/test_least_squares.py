"""``nlls.least_squares`` against ``scipy.optimize.least_squares(method="lm")``: the same
minima, SciPy's result fields, statistics, and callbacks that misbehave."""

import sys
from pathlib import Path

import numpy as np
import pytest

import nlls

sys.path.insert(0, str(Path(__file__).parent))

scipy_optimize = pytest.importorskip("scipy.optimize", reason="SciPy is the reference here")

# Moré, Garbow & Hillstrom (1981): (name, residuals, Jacobian, standard start).
PROBLEMS = [
    (
        "rosenbrock",
        lambda x: np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]]),
        lambda x: np.array([[-20 * x[0], 10.0], [-1.0, 0.0]]),
        [-1.2, 1.0],
    ),
    (
        "freudenstein-roth",
        lambda x: np.array(
            [
                -13 + x[0] + ((5 - x[1]) * x[1] - 2) * x[1],
                -29 + x[0] + ((x[1] + 1) * x[1] - 14) * x[1],
            ]
        ),
        lambda x: np.array(
            [[1.0, 10 * x[1] - 3 * x[1] ** 2 - 2], [1.0, 3 * x[1] ** 2 + 2 * x[1] - 14]]
        ),
        [0.5, -2.0],
    ),
    (
        "beale",
        lambda x: np.array([c - x[0] * (1 - x[1] ** k) for k, c in ((1, 1.5), (2, 2.25), (3, 2.625))]),
        lambda x: np.array([[-(1 - x[1] ** k), k * x[0] * x[1] ** (k - 1)] for k in (1, 2, 3)]),
        [1.0, 1.0],
    ),
    (
        "helical-valley",
        lambda x: np.array(
            [
                10 * (x[2] - 10 * np.arctan2(x[1], x[0]) / (2 * np.pi)),
                10 * (np.hypot(x[0], x[1]) - 1),
                x[2],
            ]
        ),
        None,
        [-1.0, 0.0, 0.0],
    ),
    (
        "powell-singular",
        lambda x: np.array(
            [
                x[0] + 10 * x[1],
                np.sqrt(5) * (x[2] - x[3]),
                (x[1] - 2 * x[2]) ** 2,
                np.sqrt(10) * (x[0] - x[3]) ** 2,
            ]
        ),
        None,
        [3.0, -1.0, 0.0, 1.0],
    ),
]


@pytest.mark.parametrize("name, fun, jac, x0", PROBLEMS, ids=[p[0] for p in PROBLEMS])
@pytest.mark.parametrize("with_jac", [True, False])
def test_same_minimum_as_scipy(name, fun, jac, x0, with_jac):
    if with_jac and jac is None:
        pytest.skip("no Jacobian written for this problem")
    j = jac if with_jac else None
    ours = nlls.least_squares(fun, x0, jac=j)
    ref = scipy_optimize.least_squares(fun, x0, jac=j if j is not None else "2-point", method="lm")
    assert ours.success, ours.message
    # The same minimum: the costs agree to rounding of the smaller one (both near zero or at
    # the same local minimum, Freudenstein–Roth's 24.49).
    assert ours.cost <= ref.cost + 1e-10 * max(1.0, ref.cost)
    assert ref.cost <= ours.cost + 1e-8 * max(1.0, ours.cost)
    for key in ("x", "cost", "fun", "jac", "grad", "optimality", "nfev", "njev", "status", "message", "success", "active_mask"):
        assert key in ours, key
    assert ours.fun.shape == ref.fun.shape
    assert ours.jac.shape == (len(ours.fun), len(x0))
    assert ours.njev is None if j is None else ours.njev >= 1


def test_fields_agree_with_the_solution():
    t = np.linspace(0, 2, 40)
    rng = np.random.default_rng(3)
    y = 3.0 * np.exp(-1.3 * t) + rng.normal(scale=0.01, size=t.size)

    def fun(x, t, y):
        return x[0] * np.exp(x[1] * t) - y

    res = nlls.least_squares(fun, [1.0, 0.0], args=(t, y))
    ref = scipy_optimize.least_squares(fun, [1.0, 0.0], args=(t, y), method="lm")
    np.testing.assert_allclose(res.x, ref.x, rtol=1e-7)
    np.testing.assert_allclose(res.fun, fun(res.x, t, y), rtol=0, atol=1e-14)
    assert res.cost == pytest.approx(0.5 * np.sum(res.fun**2), rel=1e-12)
    np.testing.assert_allclose(res.grad, res.jac.T @ res.fun, atol=1e-12)
    # The covariance SciPy users compute by hand: σ̂² (JᵀJ)⁻¹ with σ̂² = 2 cost / (m − n).
    cov = 2 * ref.cost / (t.size - 2) * np.linalg.inv(ref.jac.T @ ref.jac)
    np.testing.assert_allclose(res.covariance, cov, rtol=1e-5)
    np.testing.assert_allclose(res.std_errors, np.sqrt(np.diag(cov)), rtol=1e-5)
    assert res.warnings == []
    assert "x" in repr(res) and res["x"] is res.x


def test_kwargs_and_robust_loss():
    t = np.linspace(0, 1, 50)
    y = 2 * t + 1
    y[[5, 20]] += 5.0

    def fun(x, scale=1.0):
        return scale * (x[0] * t + x[1] - y)

    res = nlls.least_squares(fun, [0.0, 0.0], kwargs={"scale": 1.0}, loss="huber", f_scale=0.1)
    ref = scipy_optimize.least_squares(fun, [0.0, 0.0], loss="huber", f_scale=0.1, method="trf")
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6)
    # Far closer to the line than plain least squares (slope 1.44 with the two outliers).
    assert abs(res.x[0] - 2) < 0.02


def test_rank_deficiency_is_a_warning():
    # Only x0 + x1 is determined.
    res = nlls.least_squares(lambda x: np.array([x[0] + x[1] - 1, 2 * (x[0] + x[1]) - 2, 3.0 * (x[0] + x[1] - 1)]), [0.3, 0.1])
    assert res.warnings and "x[0]" in res.warnings[0] and "x[1]" in res.warnings[0]


def test_callback_that_raises_propagates():
    class Boom(RuntimeError):
        pass

    calls = []

    def fun(x):
        calls.append(1)
        if len(calls) > 3:
            raise Boom("from the model")
        return np.array([x[0] - 1, x[1] - 2, x[0] * x[1]])

    with pytest.raises(Boom, match="from the model"):
        nlls.least_squares(fun, [0.0, 0.0])
    # It stopped at the exception: no further calls.
    assert len(calls) == 4


def test_jacobian_that_raises_propagates():
    def jac(x):
        raise KeyError("no Jacobian today")

    with pytest.raises(KeyError):
        nlls.least_squares(lambda x: np.array([x[0] - 1, x[0] + 1]), [0.0], jac=jac)


def test_bad_returns_and_inputs():
    with pytest.raises(ValueError, match="not finite in the initial point"):
        nlls.least_squares(lambda x: np.array([np.nan, 1.0]), [0.0])
    with pytest.raises(ValueError, match="less than"):
        nlls.least_squares(lambda x: np.array([x[0]]), [0.0, 1.0])
    with pytest.raises(ValueError, match="jac returned shape"):
        nlls.least_squares(lambda x: np.array([x[0] - 1, x[0]]), [0.0], jac=lambda x: np.ones((3, 1)))
    n = [0]

    def changes_length(x):
        n[0] += 1
        return np.zeros(2 if n[0] == 1 else 3) + x[0]

    with pytest.raises(ValueError, match="returned 3 residuals"):
        nlls.least_squares(changes_length, [1.0])
    with pytest.raises(ValueError, match="bounds"):
        nlls.least_squares(lambda x: x, [1.0], bounds=(0, 2))
    with pytest.raises(ValueError, match="loss"):
        nlls.least_squares(lambda x: x, [1.0], loss="arctan")
    with pytest.raises(ValueError, match="running-max"):
        nlls.least_squares(lambda x: x, [1.0], damping="minpack")


def test_every_damping_reaches_rosenbrock():
    def rosenbrock(x):
        return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])

    for damping in ["auto", "running-max", "jacobian"]:
        res = nlls.least_squares(rosenbrock, [-1.2, 1.0], method="lm-damped", damping=damping)
        assert res.success, damping
        assert np.allclose(res.x, [1.0, 1.0], atol=1e-6), (damping, res.x)


def test_max_nfev_stops_the_solve():
    fun, x0 = PROBLEMS[0][1], PROBLEMS[0][3]
    res = nlls.least_squares(fun, x0, max_nfev=5)
    assert res.status == 0 and not res.success
    # The budget is checked after each iteration; one Jacobian by differences is n calls.
    assert res.nfev <= 5 + len(x0) + 1


def counted(fun):
    """`fun` and a list whose only item counts its calls."""
    calls = [0]

    def f(x):
        calls[0] += 1
        return fun(x)

    return f, calls


def test_mgh_minima_and_calls_against_scipy():
    """Every Moré–Garbow–Hillstrom problem from x0 and 10·x0 (python/tests/mgh.py), both with
    forward differences: nlls' "lm" (MINPACK's algorithm) reaches a known minimum on every
    run where SciPy's "lm" does, with no more calls of the residual function on at least 80 %
    of them (every call counted, the differences' and those after the solve too; 64 of 64 runs
    and 90 % when this was written; the table: scripts/compare_scipy.py)."""
    from mgh import CASES, at_a_minimum

    both = ours = no_more = 0
    for name, fun, x0, minima in CASES:
        for scale in (1, 10):
            start = np.asarray(x0, dtype=float) * scale
            with np.errstate(all="ignore"):
                f, ref_calls = counted(fun)
                ref = scipy_optimize.least_squares(f, start, method="lm")
                if not at_a_minimum(2 * ref.cost, minima):
                    continue
                both += 1
                f, our_calls = counted(fun)
                try:
                    hit = at_a_minimum(2 * nlls.least_squares(f, start).cost, minima)
                except nlls.SolveError:
                    hit = False
                ours += hit
                no_more += hit and our_calls[0] <= ref_calls[0]
    assert both >= 60
    assert ours == both, (ours, both)
    assert no_more >= 0.8 * both, (no_more, both)


def test_nist_certified_values():
    """The NIST StRD problems from both starts through Python callbacks: the certified
    residual sum of squares to 6 digits on every run where SciPy's "lm" reaches it (47 of 54;
    nlls 48 when this was written), with no more calls on at least 80 % of those."""
    from conftest import SHARED
    from nist import MODELS, load, lre

    folder = SHARED / "data" / "nist"
    if not folder.exists():
        pytest.skip(f"{folder} is absent (the NIST data live in ../shared)")
    runs = ok = both = both_ok = no_more = 0
    for path in sorted(folder.glob("*.dat")):
        name, x, y, starts, certified, rss = load(path)
        model = MODELS[name]
        for start in starts:
            runs += 1
            with np.errstate(all="ignore"):
                f, ref_calls = counted(lambda b: y - model(b, x))
                ref_ok = lre(2 * scipy_optimize.least_squares(f, start, method="lm").cost, rss) >= 6
                f, our_calls = counted(lambda b: y - model(b, x))
                try:
                    hit = lre(2 * nlls.least_squares(f, start).cost, rss) >= 6
                except nlls.SolveError:
                    hit = False
            ok += hit
            if ref_ok:
                both += 1
                both_ok += hit
                no_more += hit and our_calls[0] <= ref_calls[0]
    assert runs == 54
    assert ok >= 48, ok
    assert both_ok == both, (both_ok, both)
    assert no_more >= 0.8 * both, (no_more, both)


def test_x_scale_and_diff_step_as_scipy():
    """A fixed scale of the unknowns (MINPACK's diag = 1/x_scale) and a relative difference
    step mean what they mean in SciPy: the same minimum, and the same steps (the calls agree
    to a couple, rounding apart)."""
    t = np.linspace(0, 3, 30)
    y = 2.5 * np.exp(-0.7 * t) + 0.3

    def fun(x):
        return x[0] * np.exp(-x[1] * t) + x[2] - y

    x0 = [1.0, 0.1, 0.0]
    for kw in ({"x_scale": [10.0, 0.1, 1.0]}, {"x_scale": 2.0}, {"diff_step": 1e-6},
               {"x_scale": [1.0, 1.0, 1.0], "diff_step": 1e-4}):
        ours = nlls.least_squares(fun, x0, **kw)
        ref = scipy_optimize.least_squares(fun, x0, method="lm", **kw)
        np.testing.assert_allclose(ours.x, ref.x, rtol=1e-6, atol=1e-9)
        assert abs(ours.nfev - ref.nfev) <= 2, (kw, ours.nfev, ref.nfev)
    # A scale changes the path: not the same calls as the Jacobian's scaling.
    a = nlls.least_squares(fun, x0, x_scale=[1e3, 1e-3, 1.0])
    b = nlls.least_squares(fun, x0)
    assert a.nfev != b.nfev
    for bad in ("col", [1.0, 0.0, 1.0], [1.0, 2.0], [np.inf, 1.0, 1.0]):
        with pytest.raises(ValueError, match="x_scale"):
            nlls.least_squares(fun, x0, x_scale=bad)
    with pytest.raises(ValueError, match="x_scale"):
        nlls.least_squares(fun, x0, method="gn", x_scale=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="diff_step"):
        nlls.least_squares(fun, x0, diff_step=-1.0)
    with pytest.raises(ValueError, match="trf"):
        nlls.least_squares(fun, x0, method="trf")
