"""The problem modules from NumPy: truth recovered within the reported noise, the same answer
as ``nlls fit --json`` on the same file, and bad input refused with the CLI's messages."""

import json
import pickle

import numpy as np
import pytest

import nlls
from nlls import Pose

POSE = ["tx", "ty", "tz", "qw", "qx", "qy", "qz"]


def poses_t_q(cols):
    return np.column_stack([cols[c] for c in POSE])


def poses_4x4(cols):
    return np.stack([Pose(r[:3], r[3:]).matrix for r in poses_t_q(cols)])


def rotation_angle_deg(a: Pose, b: Pose) -> float:
    c = (np.trace(a.rotation.T @ b.rotation) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def same_as_cli(result, cli_json):
    """The Python fit and the CLI's on the same rows: the same estimate and statistics."""
    py = json.loads(result.to_json())
    assert py["problem"] == cli_json["problem"]
    assert py["iterations"] == cli_json["iterations"]
    assert py["outlier_rows"] == cli_json["outlier_rows"]
    for key in ("estimate", "std_errors"):
        flat_py = np.hstack([np.ravel(v) for v in _leaves(py[key])])
        flat_cli = np.hstack([np.ravel(v) for v in _leaves(cli_json[key])])
        np.testing.assert_allclose(flat_py, flat_cli, rtol=1e-9, atol=1e-12)


def _leaves(d):
    for k in sorted(d):
        v = d[k]
        if isinstance(v, dict):
            yield from _leaves(v)
        else:
            yield v


def test_registration_truth_and_cli(generated, cli):
    csv, cols, rows, truth = generated("registration", n=400, seed=2)
    a, b = rows[:, :3], rows[:, 3:6]
    r = nlls.fit_registration(a, b)
    t = Pose(truth["a_T_b"]["t"], truth["a_T_b"]["q_wxyz"])
    est = r.estimate["a_T_b"]
    se = r.std_errors["translation_m"]
    assert np.all(np.abs(est.t - t.t) < 5 * se)
    assert rotation_angle_deg(est, t) < 5 * np.linalg.norm(r.std_errors["rotation_deg"])
    assert est.matrix.shape == (4, 4)
    same_as_cli(r, cli("registration", csv))


@pytest.mark.parametrize("layout", ["t_q", "4x4"])
def test_hand_eye_v2_truth_and_cli(generated, cli, layout):
    csv, cols, rows, truth = generated("hand-eye", n=300, seed=4)
    arm = poses_t_q(cols) if layout == "t_q" else poses_4x4(cols)
    c_p = np.column_stack([cols["cx"], cols["cy"], cols["cz"]])
    r = nlls.fit_hand_eye(arm, c_p)
    assert r.problem == "hand-eye-v2"
    h_p = np.asarray(truth["h_p"])
    assert np.all(np.abs(r.estimate["h_p"] - h_p) < 5 * r.std_errors["h_p_m"])
    t = Pose(truth["c_T_arm"]["t"], truth["c_T_arm"]["q_wxyz"])
    assert np.all(np.abs(r.estimate["c_T_arm"].t - t.t) < 5 * r.std_errors["translation_m"])
    assert r.covariance.shape == (9, 9)
    cli_json = cli("hand-eye", csv)
    if layout == "t_q":
        same_as_cli(r, cli_json)
    else:
        # The matrices went through a rotation matrix and back: equal to rounding.
        np.testing.assert_allclose(r.estimate["h_p"], cli_json["estimate"]["h_p"], atol=1e-9)


def test_hand_eye_v1_with_marker_and_loss(generated, cli):
    csv, cols, rows, truth = generated("hand-eye", n=300, seed=5)
    arm, c_p = poses_t_q(cols), rows[:, 7:10]
    r = nlls.fit_hand_eye(arm, c_p, marker=truth["h_p"], loss="huber", f_scale=0.003)
    assert r.problem == "hand-eye-v1"
    marker = ",".join(repr(v) for v in truth["h_p"])
    same_as_cli(r, cli("hand-eye", csv, "--marker", marker, "--loss", "huber:0.003"))
    # The CLI's spelling of the loss gives the same fit.
    r2 = nlls.fit_hand_eye(arm, c_p, marker=truth["h_p"], loss="huber:0.003")
    same_as_cli(r2, json.loads(r.to_json()))


def test_plane_truth_and_cli(generated, cli):
    csv, cols, rows, truth = generated("plane", n=400, seed=6)
    r = nlls.fit_plane(rows)
    n = np.asarray(truth["normal"])
    assert abs(abs(r.estimate["normal"] @ n) - 1) < 1e-4
    assert abs(r.estimate["offset"] * np.sign(r.estimate["normal"] @ n) - truth["offset"]) < 5 * r.std_errors["offset_m"]
    same_as_cli(r, cli("plane", csv))


def test_sphere_truth_and_cli(generated, cli):
    csv, cols, rows, truth = generated("sphere", n=500, seed=7)
    r = nlls.fit_sphere(rows)
    assert np.all(np.abs(r.estimate["center"] - truth["center"]) < 4 * r.std_errors["center"])
    assert abs(r.estimate["radius"] - truth["radius"]) < 4 * r.std_errors["radius"]
    same_as_cli(r, cli("sphere", csv))


def test_fit_module_fits_a_module_by_its_name(generated):
    """``fit_module`` reaches every registered module with no Python of its own: the same
    result as the named function, and unknown names and wrong array counts refused."""
    csv, cols, rows, truth = generated("sphere", n=300, seed=9)
    by_name = nlls.fit_module("sphere", rows)
    named = nlls.fit_sphere(rows)
    a, b = json.loads(by_name.to_json()), json.loads(named.to_json())
    for key in ("estimate", "std_errors", "covariance", "outliers", "rms"):
        assert a[key] == b[key], key
    assert np.all(np.abs(by_name.estimate["center"] - truth["center"]) < 4 * by_name.std_errors["center"])
    with pytest.raises(ValueError, match='no module of rows named "circle"'):
        nlls.fit_module("circle", rows)
    with pytest.raises(ValueError, match=r"registration takes 2 arrays \(a, b\), got 1"):
        nlls.fit_module("registration", rows)


def test_pivot_truth_cli_and_init(generated, cli):
    csv, cols, rows, truth = generated("pivot", n=200, seed=8)
    r = nlls.fit_pivot(poses_t_q(cols))
    for k in ("h_p", "arm_p"):
        assert np.all(np.abs(r.estimate[k] - truth[k]) < 4 * r.std_errors[k])
    same_as_cli(r, cli("pivot", csv))
    # A result's estimate is a valid starting guess.
    again = nlls.fit_pivot(poses_t_q(cols), init=r.estimate)
    np.testing.assert_allclose(again.estimate["h_p"], r.estimate["h_p"], atol=1e-12)


def test_sigma_column_and_known_sigma(generated):
    csv, cols, rows, truth = generated("sphere", n=300, seed=9)
    sigma = np.full(len(rows), 1e-3)
    r = nlls.fit_sphere(rows, sigma, known_sigma=True)
    plain = nlls.fit_sphere(rows)
    # σ = 1 mm is the true noise: the known-σ errors match the estimated ones closely.
    assert 0.8 < r.std_errors["radius"] / plain.std_errors["radius"] < 1.25
    with pytest.raises(ValueError, match="known_sigma=True needs sigma"):
        nlls.fit_sphere(rows, known_sigma=True)


def test_result_repr_report_and_json(generated):
    csv, cols, rows, truth = generated("sphere", n=200, seed=10)
    r = nlls.fit_sphere(rows)
    assert "FitResult(sphere, 200 rows, center=" in repr(r)
    assert "standard errors" in r.report
    assert json.loads(r.to_json())["estimate"]["radius"] == r.estimate["radius"]


def test_results_pickle_as_their_json_and_build_on_first_use(generated):
    csv, cols, rows, truth = generated("sphere", n=200, seed=10)
    r = nlls.fit_sphere(rows)
    copy = pickle.loads(pickle.dumps(r))
    assert type(copy) is type(r) and list(vars(copy)) == ["_pending"]
    # Pickled again before use, it carries the same text.
    again = pickle.loads(pickle.dumps(copy))
    assert copy.to_json() == r.to_json() and again.report == r.report
    assert repr(again) == repr(r)
    for mine, theirs in [(copy.estimate, r.estimate), (copy.std_errors, r.std_errors)]:
        assert mine.keys() == theirs.keys()
        assert all(np.array_equal(mine[k], theirs[k]) for k in mine)
    assert np.array_equal(copy.covariance, r.covariance)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        copy.nothing


def test_bad_shapes_and_values():
    good = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(ValueError, match=r"points must have shape \(n, 3\)"):
        nlls.fit_plane(good[:, :2])
    bad = good.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        nlls.fit_sphere(bad)
    with pytest.raises(ValueError, match="arm poses but"):
        arm = np.tile([0, 0, 0, 1.0, 0, 0, 0], (5, 1))
        nlls.fit_hand_eye(arm, good[:4])
    q = np.tile([0, 0, 0, 1.0, 0, 0, 0], (5, 1))
    q[2, 3:] = [0.5, 0.5, 0.5, 0.2]
    with pytest.raises(ValueError, match=r"arm_T_h\[2\]: quaternion norm"):
        nlls.fit_pivot(q)
    m = np.tile(np.eye(4), (5, 1, 1))
    m[1, 0, 0] = 2.0
    with pytest.raises(ValueError, match=r"arm_T_h\[1\]: the upper-left 3 × 3 block is not a rotation"):
        nlls.fit_pivot(m)
    with pytest.raises(ValueError, match=r"shape \(n, 4, 4\)"):
        nlls.fit_pivot(np.zeros((5, 6)))


def test_bad_options_use_the_cli_messages():
    pts = np.random.default_rng(1).normal(size=(50, 3))
    with pytest.raises(ValueError, match="invalid value 'bfgs'"):
        nlls.fit_plane(pts, solver="bfgs")
    with pytest.raises(ValueError, match="needs its scale"):
        nlls.fit_plane(pts, loss="huber")
    with pytest.raises(ValueError, match="unknown loss"):
        nlls.fit_plane(pts, loss="wobbly:1")
    with pytest.raises(ValueError, match="--marker applies to hand-eye only"):
        nlls.fit_sphere(pts, marker=[0, 0, 0])


def test_degenerate_data_raise_solve_error():
    t = np.linspace(0, 1, 30)
    line = np.column_stack([t, 2 * t, 3 * t])
    with pytest.raises(nlls.SolveError, match="one line"):
        nlls.fit_sphere(line)
    # One orientation: the tip cannot be told from the pivot.
    same = np.tile([0.1, 0.2, 0.3, 1.0, 0, 0, 0], (10, 1))
    same[:, :3] += np.random.default_rng(2).normal(scale=1e-3, size=(10, 3))
    with pytest.raises(nlls.SolveError):
        nlls.fit_pivot(same)


def test_the_solve_releases_the_gil():
    """While a long fit runs in a thread, this thread keeps running: the longest pause it sees
    is far shorter than the solve (with the GIL held it would last the whole solve)."""
    import threading
    import time

    rng = np.random.default_rng(11)
    u = rng.normal(size=(200_000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    points = 0.05 * u + rng.normal(scale=1e-3, size=u.shape)
    out = {}
    # From far away: 16 iterations of numeric differences, long against the conversions that
    # hold the GIL.
    far = {"center": [0.3, -0.2, 0.4], "radius": 0.01}

    def fit():
        out["fit"] = nlls.fit_sphere(points, jacobian="numeric", init=far)

    worker = threading.Thread(target=fit)
    worker.start()
    longest, last = 0.0, time.perf_counter()
    while worker.is_alive():
        now = time.perf_counter()
        longest, last = max(longest, now - last), now
    worker.join()
    solve = out["fit"].solve_seconds
    assert solve > 0.05, solve
    assert out["fit"].iterations > 5
    assert longest < 0.5 * solve, (longest, solve)
