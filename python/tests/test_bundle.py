"""bundle_adjust from NumPy: the CLI's answer on the same BAL file, the start's error brought
down to the noise, the true scene and focal lengths recovered, bad indices refused."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nlls

sys.path.insert(0, str(Path(__file__).parent))
from conftest import SHARED  # noqa: E402


@pytest.fixture(scope="module")
def bal_file(tmp_path_factory):
    script = SHARED / "bench" / "make_bal.py"
    if not script.exists():
        pytest.skip(f"{script} is absent (the generator lives in ../shared)")
    out = tmp_path_factory.mktemp("bal")
    subprocess.run([sys.executable, str(script), "--cameras", "49", "--points", "1000",
                    "--seed", "2", "--out", str(out)], check=True, capture_output=True)
    return out / "bal_c49_p1000_s2.txt", json.loads((out / "bal_c49_p1000_s2.json").read_text())


def test_same_as_the_cli(bal_file, cli):
    path, meta = bal_file
    arrays = nlls.read_bal(path)
    r = nlls.bundle_adjust(*arrays)
    assert r.cameras.shape == arrays[0].shape and r.points.shape == arrays[1].shape
    # From the start's 18 px to the noise (make_bal.py's 0.5 px).
    assert r.usable and r.rms_px < 1.0 < r.initial_rms_px
    cli_json = cli("bal", path)
    assert r.rms_px == pytest.approx(cli_json["rms_px"], rel=1e-9)
    assert r.iterations == cli_json["iterations"]
    assert "BundleResult(49 cameras, 1000 points" in repr(r)
    # The cameras moved from their start.
    assert not np.allclose(r.cameras, arrays[0])


def test_a_point_behind_its_camera_is_solved_and_counted(bal_file):
    path, _ = bal_file
    cams, pts, ci, pi, px = nlls.read_bal(path)
    # Observation 0's point moved through its camera, along its ray: P -> -P projects to the
    # same pixel, so the observation still fits; the point is behind the camera (P_z > 0).
    c, j = ci[0], pi[0]
    w, t = cams[c, :3], cams[c, 3:6]
    theta = np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / theta
    rot = np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k
    p_cam = rot @ pts[j] + t
    pts = pts.copy()
    pts[j] = rot.T @ (-p_cam - t)
    r = nlls.bundle_adjust(cams, pts, ci, pi, px, linear_solver="iterative-schur")
    start = r.behind_camera["at_start"]
    assert start["count"] >= 1
    assert any(w["observation"] == 0 and w["point"] == j for w in start["worst"])
    assert all(w["depth"] > 0 for w in start["worst"])
    assert r.usable, r.termination
    assert r.json["linear_solver"] == "iterative-schur" and r.json["linear_solver_iterations"] > 0
    # At the solution the listing agrees with the count (up to the 10 worst).
    end = r.behind_camera["at_solution"]
    assert len(end["worst"]) == min(end["count"], 10)
    assert all(w["depth"] > 0 for w in end["worst"])


def test_bad_bal_input(bal_file):
    path, _ = bal_file
    cams, pts, ci, pi, px = nlls.read_bal(path)
    bad = ci.copy()
    bad[3] = -1
    with pytest.raises(ValueError, match=r"camera_index\[3\] is -1"):
        nlls.bundle_adjust(cams, pts, bad, pi, px)
    bad = pi.copy()
    bad[5] = len(pts)
    with pytest.raises(ValueError, match="point 1000 of 1000"):
        nlls.bundle_adjust(cams, pts, ci, bad, px)
    with pytest.raises(ValueError, match=r"expected \(n_c, 9\)"):
        nlls.bundle_adjust(cams[:, :6], pts, ci, pi, px)
    with pytest.raises(ValueError, match="finite"):
        nlls.bundle_adjust(cams, pts, ci, pi, px, jacobian="finite")


def _aligned_rms(a, b):
    """RMS distance of points ``a`` from ``b`` after the similarity that maps ``a`` onto ``b``
    best (Umeyama): bundle adjustment fixes the scene only up to that gauge."""
    ma, mb = a.mean(0), b.mean(0)
    u, s, vt = np.linalg.svd((b - mb).T @ (a - ma))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    r = u @ d @ vt
    scale = np.trace(np.diag(s) @ d) / ((a - ma) ** 2).sum()
    return float(np.sqrt((((b - mb) - scale * (a - ma) @ r.T) ** 2).sum(1).mean()))


def test_the_truth_is_recovered(bal_file):
    path, meta = bal_file
    truth = nlls.read_bal(path.with_name(meta["files"]["truth"]))
    start = nlls.read_bal(path)
    r = nlls.bundle_adjust(*start)
    # The minimum is below the truth's cost, near its expectation ½σ²(2m − 9C − 3P + 7).
    assert r.json["final_cost"] <= meta["cost_at_truth"]
    assert r.json["final_cost"] == pytest.approx(meta["expected_min_cost"], rel=0.15)
    # The scene, up to its similarity gauge: within 1 % of its depth and 10× closer than the
    # start; the focal lengths (gauge-free) within 10 px and 4× closer than the start's.
    depth = meta["scene"]["depth"]
    solved, started = _aligned_rms(r.points, truth[1]), _aligned_rms(start[1], truth[1])
    assert solved < 0.01 * depth and solved < 0.1 * started, (solved, started)
    f_err = np.abs(r.cameras[:, 6] - truth[0][:, 6]).max()
    f_start = np.abs(start[0][:, 6] - truth[0][:, 6]).max()
    assert f_err < 10.0 and f_err < 0.25 * f_start, (f_err, f_start)
