"""calibrate_camera(model=…) on data OpenCV's own projections made (cv2.fisheye, cv2.projectPoints)."""

import numpy as np
import pytest

import nlls


def board_views(cv2, seed, project, cap_deg, max_deg, views=20, noise=0.3):
    """A 9 × 6 board (25 mm) in `views` poses, each placed in a direction within `cap_deg` of
    the axis, kept when every corner is within `max_deg` of it and `project(grid, rvec, t)`
    puts them inside a 1280 × 1024 image (less 5 px); noisy pixels, per corner."""
    rng = np.random.default_rng(seed)
    grid = np.array([[i * 0.025, j * 0.025, 0.0] for j in range(6) for i in range(9)])
    ids, pts, pix = [], [], []
    while len(set(ids)) < views:
        theta = np.arccos(1 - rng.uniform() * (1 - np.cos(np.radians(cap_deg))))
        phi = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        rvec = rng.normal(0, 0.4, 3)
        r, _ = cv2.Rodrigues(rvec)
        t = direction * rng.uniform(0.25, 0.6) - r @ np.array([0.1, 0.0625, 0.0])
        c = grid @ r.T + t
        angles = np.degrees(np.arctan2(np.hypot(c[:, 0], c[:, 1]), c[:, 2]))
        if angles.max() > max_deg:
            continue
        uv = project(grid, rvec, t).reshape(-1, 2)
        if not ((uv > 5).all() and (uv[:, 0] < 1274).all() and (uv[:, 1] < 1018).all()):
            continue
        v = len(set(ids))
        ids += [v] * len(grid)
        pts.append(grid)
        pix.append(uv + rng.normal(0, noise, uv.shape))
    return np.array(ids), np.vstack(pts), np.vstack(pix)


def fisheye_views(cv2, seed):
    """Boards through cv2.fisheye.projectPoints, every corner within 80° of the axis."""
    k = np.array([[330.0, 0.0, 642.0], [0.0, 331.0, 509.0], [0.0, 0.0, 1.0]])
    d = np.array([0.04, -0.008, 0.002, -0.0005])

    def project(grid, rvec, t):
        return cv2.fisheye.projectPoints(grid.reshape(-1, 1, 3), rvec, t, k, d)[0]

    return (*board_views(cv2, seed, project, 70, 80), k, d)


def test_fisheye_recovers_opencv_s_own_projection():
    cv2 = pytest.importorskip("cv2")
    ids, pts, pix, k, d = fisheye_views(cv2, seed=4)
    fit = nlls.calibrate_camera(ids, pts, pix, image_size=(1280, 1024), model="fisheye")
    assert fit.usable and fit.model == "fisheye"
    c, se = fit.estimate["camera"], fit.std_errors["camera"]
    truth = dict(fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2], k1=d[0], k2=d[1], k3=d[2], k4=d[3])
    for name, value in truth.items():
        assert abs(c[name] - value) < 5 * se[name], (name, c[name], value, se[name])
    assert np.allclose(fit.dist_coeffs, [c[n] for n in ("k1", "k2", "k3", "k4")])
    with pytest.raises(Exception, match="fisheye"):
        nlls.calibrate_camera(ids, pts, pix, model="fisheye", fix="p1")


def test_project_unproject_and_remap_maps_agree_with_opencv():
    cv2 = pytest.importorskip("cv2")
    ids, pts, pix, k, d = fisheye_views(cv2, seed=5)
    fit = nlls.calibrate_camera(ids, pts, pix, image_size=(1280, 1024), model="fisheye")
    # Round trip over the whole field of view, past 90° from the axis too.
    theta = np.radians(np.linspace(0, 100, 41))
    phi = np.linspace(0, 2 * np.pi, 41)
    rays = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    back = fit.unproject(fit.project(rays))
    assert np.max(np.abs(back - rays)) < 1e-9
    # Below 90° the projection is OpenCV's own, at the same parameters.
    c = fit.estimate["camera"]
    K = np.array([[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1.0]])
    front = rays[theta < np.radians(85)]
    cv_uv, _ = cv2.fisheye.projectPoints(front.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, fit.dist_coeffs)
    assert np.max(np.abs(fit.project(front) - cv_uv.reshape(-1, 2))) < 1e-6
    # The remap tables agree with OpenCV's own for the fisheye (cv2.fisheye.initUndistortRectifyMap).
    new_k = K.copy()
    new_k[0, 0] = new_k[1, 1] = 0.5 * c["fx"]
    mx, my = fit.undistort_maps(camera_matrix=new_k)
    cx_, cy_ = cv2.fisheye.initUndistortRectifyMap(K, fit.dist_coeffs, np.eye(3), new_k, (1280, 1024), cv2.CV_32FC1)
    assert mx.shape == (1024, 1280) and mx.dtype == np.float32
    inside = np.isfinite(mx) & (cx_ > 0) & (cx_ < 1279) & (cy_ > 0) & (cy_ < 1023)
    assert inside.mean() > 0.5
    assert np.max(np.abs(mx[inside] - cx_[inside])) < 1e-2 and np.max(np.abs(my[inside] - cy_[inside])) < 1e-2


def rational_views(cv2, seed):
    """Boards through cv2.projectPoints with OpenCV's rational model (8 terms), every corner
    within 45° of the axis."""
    k = np.array([[900.0, 0.0, 645.0], [0.0, 901.0, 515.0], [0.0, 0.0, 1.0]])
    d = np.array([0.3, -0.05, 0.0008, -0.0005, 0.01, 0.55, -0.02, 0.004])

    def project(grid, rvec, t):
        return cv2.projectPoints(grid, rvec, t, k, d)[0]

    return board_views(cv2, seed, project, 35, 45)


def test_the_rational_models_trade_is_warned_of_and_holding_its_highest_terms_ends_it():
    cv2 = pytest.importorskip("cv2")
    ids, pts, pix = rational_views(cv2, seed=2)
    fit = nlls.calibrate_camera(ids, pts, pix, image_size=(1280, 1024), model="rational")
    said = [w for w in fit.warnings if "dependent" in w]
    assert said and "k1" in said[0] and "k4" in said[0] and "--fix k3,k5,k6" in said[0], fit.warnings
    held = nlls.calibrate_camera(ids, pts, pix, image_size=(1280, 1024), model="rational", fix="k3,k5,k6")
    assert not any("dependent" in w for w in held.warnings), held.warnings
    # Holding three terms costs little: the RMS within 1 % of the free fit's.
    assert held.rms["value"] < 1.01 * fit.rms["value"]
