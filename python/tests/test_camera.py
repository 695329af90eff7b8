"""calibrate_camera from NumPy: the truth within the reported σ, the CLI's answer on the same
file, OpenCV's K and distortion, and bad input refused."""

import json
import subprocess
import sys

import numpy as np
import pytest

import nlls
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from conftest import SHARED  # noqa: E402


@pytest.fixture(scope="module")
def camera_file(tmp_path_factory):
    script = SHARED / "bench" / "make_datasets.py"
    if not script.exists():
        pytest.skip(f"{script} is absent (the generator lives in ../shared)")
    out = tmp_path_factory.mktemp("camera")
    subprocess.run([sys.executable, str(script), "--kind", "camera", "--views", "20",
                    "--board", "9x6", "--seed", "3", "--out", str(out)], check=True,
                   capture_output=True)
    csv = out / "camera_9x6_v20_s3.csv"
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    truth = json.loads((out / "camera_9x6_v20_s3.truth.json").read_text())
    return csv, rows, truth


def test_truth_cli_and_opencv_layout(camera_file, cli):
    csv, rows, truth = camera_file
    r = nlls.calibrate_camera(rows[:, 0].astype(int), rows[:, 1:4], rows[:, 4:6],
                              image_size=truth["image_size"])
    se = r.std_errors["camera"]
    for k in ("fx", "fy", "cx", "cy", "k1", "k2"):
        assert abs(r.estimate["camera"][k] - truth["camera"][k]) < 5 * se[k], k
    # The RMS of each corner's 2-D error: √2 σ per coordinate, less the fit's share.
    assert r.rms_px == pytest.approx(np.sqrt(2) * truth["noise_sigma"], rel=0.1)
    assert r.camera_matrix[0, 0] == r.estimate["camera"]["fx"]
    assert r.camera_matrix[1, 2] == r.estimate["camera"]["cy"]
    np.testing.assert_array_equal(r.dist_coeffs, [r.estimate["camera"][k] for k in ("k1", "k2", "p1", "p2", "k3")])
    assert len(r.estimate["c_T_t"]) == 20 and len(r.view_rms_px) == 20
    # Each view's translation (camera frame) within 5σ of the truth's.
    assert len(r.std_errors["c_T_t"]) == 20
    for pose, se, t in zip(r.estimate["c_T_t"], r.std_errors["c_T_t"], truth["c_T_t"]):
        for i in range(3):
            assert abs(pose.t[i] - t["t"][i]) < 5 * se["translation_m"][i]
        assert all(0 < v < 1 for v in se["rotation_deg"])
    w, h = truth["image_size"]
    cli_json = cli("camera", csv, "--image-size", f"{w}x{h}")
    py = json.loads(r.to_json())
    for k in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"):
        assert py["estimate"]["camera"][k] == pytest.approx(cli_json["estimate"]["camera"][k], rel=1e-9, abs=1e-12)
    assert py["iterations"] == cli_json["iterations"]
    assert "CameraResult(20 views" in repr(r)


def test_fix_and_init(camera_file):
    csv, rows, truth = camera_file
    args = (rows[:, 0], rows[:, 1:4], rows[:, 4:6])
    r = nlls.calibrate_camera(*args, fix=["k3", "p1", "p2"])
    assert r.estimate["camera"]["k3"] == 0 and r.estimate["camera"]["p1"] == 0
    again = nlls.calibrate_camera(*args, fix="k3,p1,p2", init=r.estimate)
    assert again.estimate["camera"]["fx"] == pytest.approx(r.estimate["camera"]["fx"], rel=1e-8)
    # Central differences reach the same minimum.
    num = nlls.calibrate_camera(*args, fix="k3,p1,p2", jacobian="numeric")
    assert num.estimate["camera"]["fx"] == pytest.approx(r.estimate["camera"]["fx"], rel=1e-8)


def test_bad_camera_input():
    views = np.repeat(np.arange(3), 3)
    pts = np.random.default_rng(0).normal(size=(9, 3))
    px = np.random.default_rng(1).normal(size=(9, 2))
    with pytest.raises(ValueError, match="at least 4"):
        nlls.calibrate_camera(views, pts, px)
    with pytest.raises(ValueError, match="expected"):
        nlls.calibrate_camera(views, pts, px[:, :1])
    with pytest.raises(ValueError, match="non-negative"):
        nlls.calibrate_camera(views - 5, pts, px)
    with pytest.raises(ValueError, match="integer view ids"):
        nlls.calibrate_camera(views + 0.5, pts, px)


def test_exports_read_back_by_opencv_ros_and_kalibr_readers(camera_file, tmp_path):
    """--export: cv2.FileStorage reads K and D back to the last bit; the ROS camera_info YAML
    has every field with its shape; Kalibr's camchain refuses a k3 it cannot hold."""
    cv2 = pytest.importorskip("cv2")
    yaml = pytest.importorskip("yaml")
    csv, rows, truth = camera_file
    args = (rows[:, 0].astype(int), rows[:, 1:4], rows[:, 4:6])
    path = tmp_path / "camera.yaml"
    r = nlls.calibrate_camera(*args, image_size=truth["image_size"], export=("opencv", path))
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    k, d = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    assert (k == r.camera_matrix).all()
    assert d.shape == (1, 5) and (d.ravel() == r.dist_coeffs.ravel()).all()
    assert int(fs.getNode("image_width").real()) == truth["image_size"][0]
    fs.release()

    ros = tmp_path / "camera_info.yaml"
    nlls.calibrate_camera(*args, image_size=truth["image_size"], export=("ros", ros))
    info = yaml.safe_load(ros.read_text())
    shapes = {"camera_matrix": (3, 3), "distortion_coefficients": (1, 5),
              "rectification_matrix": (3, 3), "projection_matrix": (3, 4)}
    for key, (rows_, cols) in shapes.items():
        m = info[key]
        assert (m["rows"], m["cols"]) == (rows_, cols) and len(m["data"]) == rows_ * cols, key
    assert info["distortion_model"] == "plumb_bob"
    assert [info["image_width"], info["image_height"]] == list(truth["image_size"])
    assert np.array(info["camera_matrix"]["data"]).reshape(3, 3).tolist() == r.camera_matrix.tolist()
    assert info["projection_matrix"]["data"][0] == r.estimate["camera"]["fx"]

    kal = tmp_path / "camchain.yaml"
    with pytest.raises(ValueError, match="radtan"):
        nlls.calibrate_camera(*args, image_size=truth["image_size"], export=("kalibr", kal))
    held = nlls.calibrate_camera(*args, image_size=truth["image_size"], fix="k3",
                                 export=("kalibr", kal))
    cam0 = yaml.safe_load(kal.read_text())["cam0"]
    c = held.estimate["camera"]
    assert cam0["intrinsics"] == [c["fx"], c["fy"], c["cx"], c["cy"]]
    assert cam0["distortion_coeffs"] == [c["k1"], c["k2"], c["p1"], c["p2"]]
    assert cam0["camera_model"] == "pinhole" and cam0["distortion_model"] == "radtan"
    with pytest.raises(ValueError, match="image-size"):
        nlls.calibrate_camera(*args, export=("ros", ros))
