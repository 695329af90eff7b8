"""calibrate_rig: a stereo rig recovered within its standard errors from corners projected in
NumPy (pinhole cameras without distortion), and bad input refused."""

import numpy as np
import pytest

import nlls


def rotation(axis, angle):
    """The rotation matrix of `angle` radians about unit `axis` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def stereo(seed, instants=15, noise=0.2):
    """Two pinhole cameras 12 cm apart (the second turned by 3 degrees) seeing a 9 x 6 board;
    returns the corners' columns and the truth's rig_T_cam1."""
    rng = np.random.default_rng(seed)
    ks = [np.array([[1000.0, 0, 640], [0, 1001.0, 512], [0, 0, 1]]),
          np.array([[1100.0, 0, 630], [0, 1100.5, 505], [0, 0, 1]])]
    r1 = rotation(np.array([0.0, 1.0, 0.0]), np.radians(-3))
    rig = [(np.eye(3), np.zeros(3)), (r1, np.array([0.12, 0.0, 0.005]))]
    grid = np.array([[i * 0.025, j * 0.025, 0.0] for j in range(6) for i in range(9)])
    cols = {"instants": [], "cameras": [], "points": [], "pixels": []}
    kept = 0
    while kept < instants:
        axis = rng.normal(size=3)
        r = rotation(axis / np.linalg.norm(axis), np.radians(rng.uniform(0, 35)))
        t = np.array([rng.uniform(-0.1, 0.2), rng.uniform(-0.1, 0.1), rng.uniform(0.6, 1.0)])
        t = t - r @ np.array([0.1, 0.0625, 0.0])
        seen = []
        for k, (rc, tc) in zip(ks, rig):
            c = (grid @ r.T + t - tc) @ rc  # rig_T_cam^-1: R^T (x - t), row vectors
            uv = c[:, :2] / c[:, 2:3] @ np.diag([k[0, 0], k[1, 1]]) + k[:2, 2]
            seen.append((c[:, 2] > 0).all() and (uv > 5).all() and (uv[:, 0] < 1274).all() and (uv[:, 1] < 1018).all())
            seen[-1] = uv if seen[-1] else None
        if any(s is None for s in seen):
            continue
        for cam, uv in enumerate(seen):
            cols["instants"] += [kept] * len(grid)
            cols["cameras"] += [cam] * len(grid)
            cols["points"].append(grid)
            cols["pixels"].append(uv + rng.normal(0, noise, uv.shape))
        kept += 1
    return (np.array(cols["instants"]), np.array(cols["cameras"]), np.vstack(cols["points"]),
            np.vstack(cols["pixels"])), rig[1]


def test_a_stereo_rig_is_recovered_within_its_standard_errors():
    (instants, cameras, points, pixels), (r1, t1) = stereo(3)
    res = nlls.calibrate_rig(instants, cameras, points, pixels, image_size=(1280, 1024),
                             fix="k1,k2,p1,p2,k3")
    assert res.problem == "rig" and res.usable
    assert len(res.cameras) == 2 and res.cameras[0][0] == "opencv"
    se = np.array(res.std_errors["rig"][1]["translation_m"])
    assert np.all(se > 0) and np.all(se < 2e-3)
    # The translation's standard errors are along the rig's axes.
    assert np.all(np.abs(res.estimate["rig"][1].t - t1) < 4 * se), (res.estimate["rig"][1].t, t1, se)
    assert res.estimate["rig"][0].t.tolist() == [0.0, 0.0, 0.0]
    fx = res.estimate["cameras"][1]["fx"]
    assert abs(fx - 1100.0) < 4 * res.std_errors["cameras"][1]["fx"]
    assert res.covariance.shape == (len(res.covariance_order),) * 2
    assert res.covariance_order[0] == "camera0.fx" and "rig1.t.x" in res.covariance_order
    assert res.camera_rms_px.shape == (2,)
    assert "RigResult(2 cameras" in repr(res)


def test_per_camera_models_and_bad_input():
    (instants, cameras, points, pixels), _ = stereo(4, instants=8)
    res = nlls.calibrate_rig(instants, cameras, points, pixels, model=["opencv", "opencv"], fix="k3")
    assert [c[0] for c in res.cameras] == ["opencv", "opencv"]
    with pytest.raises(ValueError, match="cameras"):
        nlls.calibrate_rig(instants, -cameras, points, pixels)
    with pytest.raises(ValueError, match="camera 1 has no model"):
        nlls.calibrate_rig(instants, cameras, points, pixels, model={0: "opencv"})


def test_hand_eye_from_corners_eye_in_hand():
    """The camera on the hand sees a fixed board; the arm poses follow from the truth."""
    rng = np.random.default_rng(7)
    k = np.array([[1000.0, 0, 640], [0, 1001.0, 512], [0, 0, 1]])
    grid = np.array([[i * 0.025, j * 0.025, 0.0] for j in range(6) for i in range(9)])
    h_T_c = np.eye(4)
    h_T_c[:3, :3] = rotation(np.array([0.0, 0.0, 1.0]), 0.3)
    h_T_c[:3, 3] = [0.03, -0.01, 0.05]
    arm_T_t = np.eye(4)
    arm_T_t[:3, 3] = [0.6, 0.1, 0.0]
    cols = {"instants": [], "points": [], "pixels": []}
    arm = []
    while len(arm) < 15:
        axis = rng.normal(size=3)
        r = rotation(axis / np.linalg.norm(axis), np.radians(rng.uniform(5, 35)))
        t = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.5, 0.8)])
        c_T_t = np.eye(4)
        c_T_t[:3, :3], c_T_t[:3, 3] = r, t - r @ np.array([0.1, 0.0625, 0.0])
        c = grid @ c_T_t[:3, :3].T + c_T_t[:3, 3]
        uv = c[:, :2] / c[:, 2:3] @ np.diag([k[0, 0], k[1, 1]]) + k[:2, 2]
        if not ((uv > 5).all() and (uv[:, 0] < 1274).all() and (uv[:, 1] < 1018).all()):
            continue
        # armTh · h_T_c · c_T_t = arm_T_t.
        arm.append(arm_T_t @ np.linalg.inv(c_T_t) @ np.linalg.inv(h_T_c))
        cols["instants"] += [len(arm) - 1] * len(grid)
        cols["points"].append(grid)
        cols["pixels"].append(uv + rng.normal(0, 0.2, uv.shape))
    res = nlls.fit_hand_eye_corners(
        np.array(cols["instants"]), np.vstack(cols["points"]), np.vstack(cols["pixels"]),
        np.arange(len(arm)), np.array(arm), setup="eye-in-hand", arm_noise=(1e-4, 0.02),
        fix="k1,k2,p1,p2,k3")
    assert res.usable and res.setup == "eye-in-hand"
    se = np.array(res.std_errors["h_T_c"]["t"])
    assert np.all(np.abs(res.estimate["h_T_c"].t - h_T_c[:3, 3]) < 4 * se + 1e-9), (res.estimate["h_T_c"].t, se)
    assert "h_T_c" in res.convention[0]
    # The same corners as a rig of one camera: the same fit.
    one = nlls.fit_hand_eye_corners(
        np.array(cols["instants"]), np.vstack(cols["points"]), np.vstack(cols["pixels"]),
        np.arange(len(arm)), np.array(arm), setup="eye-in-hand", arm_noise=(1e-4, 0.02),
        fix="k1,k2,p1,p2,k3", cameras=np.zeros(len(cols["instants"]), dtype=int))
    assert np.allclose(one.estimate["h_T_c"].t, res.estimate["h_T_c"].t, atol=1e-12)
    with pytest.raises(ValueError, match="no arm pose"):
        nlls.fit_hand_eye_corners(
            np.array(cols["instants"]), np.vstack(cols["points"]), np.vstack(cols["pixels"]),
            np.arange(len(arm) - 1), np.array(arm[:-1]), setup="eye-in-hand")


def test_a_rig_exports_to_kalibr_and_opencv(tmp_path):
    yaml = pytest.importorskip("yaml")
    (instants, cameras, points, pixels), (r1, t1) = stereo(3)
    path = tmp_path / "camchain.yaml"
    res = nlls.calibrate_rig(instants, cameras, points, pixels, image_size=(1280, 1024), fix="k3",
                             export=("kalibr", str(path)))
    chain = yaml.safe_load(path.read_text())
    assert sorted(chain) == ["cam0", "cam1"]
    assert chain["cam1"]["distortion_model"] == "radtan"
    t = np.array(chain["cam1"]["T_cn_cnm1"])
    # x_cam1 = T_cn_cnm1 · x_cam0 = rig_T_cam1⁻¹ · x_rig.
    rig1 = res.estimate["rig"][1].matrix
    assert np.allclose(t @ rig1, np.eye(4), atol=1e-12)
    assert chain["cam0"]["intrinsics"][0] == res.estimate["cameras"][0]["fx"]
    cv2 = pytest.importorskip("cv2")
    path = tmp_path / "rig.yaml"
    res = nlls.calibrate_rig(instants, cameras, points, pixels, image_size=(1280, 1024),
                             export=("opencv", str(path)))
    rig1 = res.estimate["rig"][1].matrix
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    R, T = fs.getNode("R").mat(), fs.getNode("T").mat().ravel()
    assert np.allclose(R @ rig1[:3, :3], np.eye(3), atol=1e-12)
    assert np.allclose(R @ rig1[:3, 3] + T, 0, atol=1e-12)
    assert fs.getNode("camera_matrix_1").mat()[0, 0] == res.estimate["cameras"][1]["fx"]
    with pytest.raises(ValueError, match="one camera"):
        nlls.calibrate_rig(instants, cameras, points, pixels, image_size=(1280, 1024), export=("ros", str(path)))

