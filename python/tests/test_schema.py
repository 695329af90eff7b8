"""Every result object follows the result schema (docs/result.schema.json): its ``to_json()``
validates, and its attributes carry the schema's names with the JSON's values."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nlls

jsonschema = pytest.importorskip("jsonschema", reason="pip install jsonschema to check the schema")

sys.path.insert(0, str(Path(__file__).parent))
from conftest import ROOT, SHARED  # noqa: E402

SCHEMA = json.loads((ROOT / "docs" / "result.schema.json").read_text())
POSE = ["tx", "ty", "tz", "qw", "qx", "qy", "qz"]


def follows_schema(result):
    d = json.loads(result.to_json())
    jsonschema.validate(d, SCHEMA)
    assert result.schema_version == d["schema_version"] == 1
    assert result.problem == d["problem"]
    assert result.warnings == d["warnings"]
    if d["command"] == "fit":
        assert result.rms == d["rms"]
        assert result.outliers == d["outliers"]
        assert result.timings == d["timings"]
        assert result.extras == d["extras"]
        cov = d["covariance"]
        if cov is None:
            assert result.covariance is None and result.covariance_order is None
        else:
            assert result.covariance_order == cov["order"]
            np.testing.assert_array_equal(result.covariance, np.asarray(cov["matrix"]))
    return d


def run_generator(script, *args):
    if not script.exists():
        pytest.skip(f"{script} is absent (the generator lives in ../shared)")
    subprocess.run([sys.executable, str(script), *args], check=True, capture_output=True)


def test_the_point_and_pose_modules(generated):
    _, cols, rows, truth = generated("registration", n=200, seed=2)
    follows_schema(nlls.fit_registration(rows[:, :3], rows[:, 3:6]))
    _, cols, rows, truth = generated("hand-eye", n=200, seed=4)
    arm = np.column_stack([cols[c] for c in POSE])
    d = follows_schema(nlls.fit_hand_eye(arm, rows[:, 7:10]))
    assert d["covariance"]["order"][:3] == ["c_T_arm.t.x", "c_T_arm.t.y", "c_T_arm.t.z"]
    follows_schema(nlls.fit_hand_eye(arm, rows[:, 7:10], marker=truth["h_p"]))
    _, cols, rows, truth = generated("plane", n=200, seed=6)
    follows_schema(nlls.fit_plane(rows, loss="huber", f_scale=0.002))
    _, cols, rows, truth = generated("sphere", n=200, seed=7)
    r = nlls.fit_sphere(rows)
    follows_schema(r)
    assert r.rms["value"] == r.rms_residual and r.outliers["rows"] == r.outlier_rows
    _, cols, rows, truth = generated("pivot", n=60, seed=8)
    follows_schema(nlls.fit_pivot(np.column_stack([cols[c] for c in POSE])))
    follows_schema(nlls.plan("sphere", generated("sphere", n=60, seed=3)[2], sample=50, add=2))


def test_camera_hand_eye_poses_and_bundle(tmp_path):
    bench = SHARED / "bench"
    run_generator(bench / "make_datasets.py", "--kind", "camera", "--views", "8", "--board",
                  "9x6", "--seed", "3", "--out", str(tmp_path))
    rows = np.loadtxt(tmp_path / "camera_9x6_v8_s3.csv", delimiter=",", skiprows=1)
    r = nlls.calibrate_camera(rows[:, 0], rows[:, 1:4], rows[:, 4:6], image_size=(1280, 1024))
    d = follows_schema(r)
    # The intrinsics' covariance gives their standard errors.
    se = np.sqrt(np.diag(r.covariance))
    for i, name in enumerate(r.covariance_order):
        assert se[i] == pytest.approx(d["std_errors"]["camera"][name.split(".")[1]], rel=1e-12)
    run_generator(bench / "make_datasets.py", "--kind", "hand-eye-poses", "--n", "30",
                  "--seed", "5", "--out", str(tmp_path))
    rows = np.loadtxt(tmp_path / "hand_eye_poses_eye_to_hand_n30_s5.csv", delimiter=",",
                      skiprows=1)
    r = nlls.fit_hand_eye_poses(rows[:, :7], rows[:, 7:14], setup="eye-to-hand")
    d = follows_schema(r)
    names = [c["name"] for c in r.rms["components"]]
    assert names == ["translation", "rotation"] and r.rms["units"] == "sigma"
    run_generator(bench / "make_bal.py", "--cameras", "49", "--points", "300", "--seed", "2",
                  "--out", str(tmp_path))
    follows_schema(nlls.bundle_adjust(*nlls.read_bal(tmp_path / "bal_c49_p300_s2.txt")))
