"""fit_hand_eye_poses from NumPy, both setups: the truth within the reported σ and the CLI's
answer on the same file."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nlls

sys.path.insert(0, str(Path(__file__).parent))
from conftest import SHARED  # noqa: E402


def rotation_deg(a, b):
    c = (np.trace(a.rotation.T @ b.rotation) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


@pytest.mark.parametrize("setup", ["eye-to-hand", "eye-in-hand"])
def test_both_setups_truth_and_cli(setup, tmp_path, cli):
    script = SHARED / "bench" / "make_datasets.py"
    if not script.exists():
        pytest.skip(f"{script} is absent (the generator lives in ../shared)")
    subprocess.run([sys.executable, str(script), "--kind", "hand-eye-poses", "--setup", setup,
                    "--n", "40", "--seed", "5", "--out", str(tmp_path)], check=True,
                   capture_output=True)
    stem = f"hand_eye_poses_{setup.replace('-', '_')}_n40_s5"
    rows = np.loadtxt(tmp_path / f"{stem}.csv", delimiter=",", skiprows=1)
    truth = json.loads((tmp_path / f"{stem}.truth.json").read_text())
    r = nlls.fit_hand_eye_poses(rows[:, :7], rows[:, 7:14], setup=setup)
    assert r.setup == setup
    for key, pose in r.estimate.items():
        t = nlls.Pose(truth[key]["t"], truth[key]["q_wxyz"])
        se = r.std_errors[key]
        assert np.all(np.abs(pose.t - t.t) < 5 * np.asarray(se["t"]) + 1e-9), key
        assert rotation_deg(pose, t) < 5 * np.linalg.norm(se["rot_deg"]) + 1e-9, key
    assert r.covariance.shape == (12, 12)
    cli_json = cli("hand-eye-poses", tmp_path / f"{stem}.csv", "--setup", setup)
    py = json.loads(r.to_json())
    for key in r.estimate:
        np.testing.assert_allclose(py["estimate"][key]["t"], cli_json["estimate"][key]["t"], atol=1e-12)
    assert py["iterations"] == cli_json["iterations"]
    # 4 × 4 matrices give the same fit, and a result is a valid guess.
    mats = np.stack([nlls.Pose(p[:3], p[3:7]).matrix for p in rows[:, :7]])
    cams = np.stack([nlls.Pose(p[7:10], p[10:14]).matrix for p in rows])
    again = nlls.fit_hand_eye_poses(mats, cams, setup=setup, init=r.estimate)
    for key in r.estimate:
        # The same minimum, to the solve's tolerance (far below the standard errors).
        np.testing.assert_allclose(again.estimate[key].t, r.estimate[key].t, atol=1e-6)
    assert "PosesResult(" in repr(r)
    # The URDF joint of the camera composes back to the estimate (XML, rpy about fixed axes).
    import xml.etree.ElementTree as ET
    urdf = tmp_path / "camera.urdf"
    nlls.fit_hand_eye_poses(rows[:, :7], rows[:, 7:14], setup=setup, export=("urdf", urdf))
    joint = ET.parse(urdf).getroot()
    origin = joint.find("origin")
    xyz = np.array([float(v) for v in origin.get("xyz").split()])
    roll, pitch, yaw = (float(v) for v in origin.get("rpy").split())
    c, s_ = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(roll), -s_(roll)], [0, s_(roll), c(roll)]])
    ry = np.array([[c(pitch), 0, s_(pitch)], [0, 1, 0], [-s_(pitch), 0, c(pitch)]])
    rz = np.array([[c(yaw), -s_(yaw), 0], [s_(yaw), c(yaw), 0], [0, 0, 1]])
    camera = (r.estimate["c_T_arm"].matrix if setup == "eye-to-hand" else None)
    m = np.linalg.inv(camera) if camera is not None else r.estimate["h_T_c"].matrix
    np.testing.assert_allclose(rz @ ry @ rx, m[:3, :3], atol=1e-9)
    np.testing.assert_allclose(xyz, m[:3, 3], atol=1e-9)
    assert joint.find("parent").get("link") == ("base_link" if setup == "eye-to-hand" else "tool0")


def test_bad_poses_input():
    arm = np.tile([0, 0, 0, 1.0, 0, 0, 0], (5, 1))
    with pytest.raises(ValueError, match="setup must be one of"):
        nlls.fit_hand_eye_poses(arm, arm, setup="eye-on-hand")
    with pytest.raises(ValueError, match="5 arm poses but 4 target poses"):
        nlls.fit_hand_eye_poses(arm, arm[:4], setup="eye-in-hand")
    with pytest.raises(ValueError, match="--jacobian must be analytic"):
        nlls.fit_hand_eye_poses(arm, arm, setup="eye-in-hand", jacobian="autodiff")
