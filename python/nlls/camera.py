"""Camera calibration from a known target (``nlls fit camera``): a lens model (OpenCV's pinhole
model with its distortion fx, fy, cx, cy, k1, k2, p1, p2, k3 by default; ``model=`` one of
:data:`MODELS`), a closed-form start, refinement."""

from __future__ import annotations

from typing import Optional

import numpy as np

from . import _nlls
from ._pose import Pose
from ._result import Result
from .fits import _init, _words

#: The intrinsics of the default (``opencv``) model in the CLI's order.
INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")

#: Each model's distortion parameters after fx, fy, cx, cy, in the CLI's (and OpenCV's) order.
MODELS = {
    "opencv": ("k1", "k2", "p1", "p2", "k3"),
    "rational": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
    "rational-thin-prism": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4"),
    "fisheye": ("k1", "k2", "k3", "k4"),
    "double-sphere": ("xi", "alpha"),
    "eucm": ("alpha", "beta"),
}


class CameraResult(Result):
    """The outcome of a calibration, as ``nlls fit camera --json`` prints it.

    Attributes:
        estimate: ``{"camera": {"model": …, fx, …}, "c_T_t": [Pose per view], "image_size": …}``.
        model: the lens model's name (:data:`MODELS`).
        camera_matrix: OpenCV's 3 × 3 ``K``; ``dist_coeffs``: the model's distortion in its
            order (``(k1, k2, p1, p2, k3)`` for ``opencv``, as ``cv2.calibrateCamera``; ``(k1, …,
            k4)`` for ``fisheye``, as ``cv2.fisheye``).
        std_errors: ``{"camera": {fx, …}, "c_T_t": [{"translation_m": [3], "rotation_deg":
            [3]} per view]}`` (held intrinsics have 0; the translation's along the camera's
            axes, the rotation's about the target's; no ``c_T_t`` under a robust loss), or
            ``None``.
        covariance: the intrinsics' 9 × 9 covariance over ``covariance_order``
            (``camera.fx`` … ``camera.k3``; zero for held ones), or ``None``.
        rms: ``{"value": px, "units": "px", …}``; view_rms_px, view_ids: per view (pixels).
        outliers: the corners the outlier test flags; flagged_views: the views (ids).
        rms_px, flagged_corners: deprecated, ``rms["value"]`` and ``outliers["rows"]``.
        warnings, iterations, termination, usable, report: as for :class:`nlls.FitResult`.
    """

    def __init__(self, json_text: str, summary: str):
        super().__init__(json_text, summary)
        d = self._fields
        e = d["estimate"]
        self.estimate = {
            "camera": dict(e["camera"]),
            "c_T_t": [Pose(p["t"], p["q_wxyz"]) for p in e["c_T_t"]],
            "image_size": e["image_size"],
        }
        self.std_errors: Optional[dict] = d["std_errors"]
        c = e["camera"]
        self.camera_matrix = np.array([[c["fx"], 0.0, c["cx"]], [0.0, c["fy"], c["cy"]], [0.0, 0.0, 1.0]])
        self.model: str = c.get("model", "opencv")
        self.dist_coeffs = np.array([c[k] for k in MODELS[self.model]])
        self.rms_px: float = d["rms_px"]
        self.view_rms_px = np.asarray(d["view_rms_px"], dtype=float)
        self.view_ids: list = d["view_ids"]
        self.flagged_corners: list = d["flagged_corners"]
        self.flagged_views: list = d["flagged_views"]

    def _params(self):
        c = self.estimate["camera"]
        return [float(c[k]) for k in ("fx", "fy", "cx", "cy") + MODELS[self.model]]

    def project(self, points):
        """Pixels ``(n, 2)`` of camera-frame points ``(n, 3)`` under the calibrated lens (NaN
        outside its field of view)."""
        p = np.ascontiguousarray(np.atleast_2d(points), dtype=float)
        return _nlls.camera_project(self.model, self._params(), p)

    def unproject(self, pixels):
        """Unit rays ``(n, 3)`` in the camera frame of pixels ``(n, 2)`` (NaN where no ray of
        the model maps there); ``project(unproject(uv)) == uv``."""
        uv = np.ascontiguousarray(np.atleast_2d(pixels), dtype=float)
        return _nlls.camera_unproject(self.model, self._params(), uv)

    def undistort_maps(self, size=None, camera_matrix=None):
        """``(map_x, map_y)`` for ``cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR)``: the
        undistorted pinhole image of ``size=(w, h)`` (the calibration's image size by default)
        through ``camera_matrix`` (3 × 3; the calibrated fx, fy, cx, cy by default — a fisheye
        wants a smaller focal length to keep its rim). NaN where the ray is outside the lens'
        field of view (``remap`` leaves the border there)."""
        if size is None:
            size = self.estimate["image_size"]
            if size is None:
                raise ValueError("undistort_maps: pass size=(w, h) (the calibration had no image_size)")
        k = self.camera_matrix if camera_matrix is None else np.asarray(camera_matrix, dtype=float)
        w, h = (int(v) for v in size)
        return _nlls.camera_undistort_maps(self.model, self._params(), (w, h),
                                           (float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])))

    def __repr__(self) -> str:
        c = self.estimate["camera"]
        names = ("fx", "fy", "cx", "cy") + MODELS[self.model]
        intr = ", ".join(f"{k}={c[k]:.6g}" for k in names)
        return (
            f"CameraResult({len(self.view_ids)} views, {self.model}, {intr}, rms_px={self.rms_px:.4g}, "
            f"termination={self.termination!r}, warnings={len(self.warnings)})"
        )


def calibrate_camera(
    views,
    target_points,
    pixels,
    *,
    image_size=None,
    model: Optional[str] = None,
    fix=None,
    fix_aspect_ratio: bool = False,
    init: Optional[dict] = None,
    export=None,
    **options,
) -> CameraResult:
    """Calibrates a camera from the corners of a known target seen in several views.

    ``views``: each corner's view id, ``(n,)`` non-negative integers; ``target_points``: the
    corner in the target frame, ``(n, 3)`` metres (planar targets have z = 0);
    ``pixels``: where it was detected, ``(n, 2)`` (OpenCV's pixel convention).
    ``image_size=(w, h)`` centres the start's principal point and enables the coverage
    warnings; ``model`` is the lens model (:data:`MODELS`; ``"opencv"`` by default, or the
    guess's); ``fix="k3,p1,p2"`` (or a list) holds that model's parameters, as OpenCV's flags
    do;
    ``fix_aspect_ratio`` holds fx/fy. ``init``: ``{"camera": {...}, "c_T_t": [...]}``.
    ``export=("opencv" | "ros" | "kalibr", path)`` also writes the calibration where those
    read it (``cv2.FileStorage`` YAML, ROS ``camera_info`` YAML, Kalibr ``camchain.yaml``;
    needs ``image_size``).
    Other options as :func:`nlls.fit_registration` (``loss``, ``jacobian`` "analytic",
    "autodiff" or "numeric", tolerances, ``threads``).
    """
    views = np.asarray(views)
    if views.ndim != 1 or not np.issubdtype(views.dtype, np.integer):
        if views.ndim == 1 and np.all(np.mod(views, 1) == 0):
            views = views.astype(np.int64)
        else:
            raise ValueError("views must be a 1-D array of integer view ids")
    words = _words(**options)
    if image_size is not None:
        w, h = (int(v) for v in image_size)
        words += ["--image-size", f"{w}x{h}"]
    if model is not None:
        words += ["--model", str(model)]
    if fix:
        words += ["--fix", fix if isinstance(fix, str) else ",".join(fix)]
    if fix_aspect_ratio:
        words.append("--fix-aspect-ratio")
    if export is not None:
        fmt, path = export
        words += ["--export", str(fmt), str(path)]
    return CameraResult(
        *_nlls.calibrate_camera(
            np.ascontiguousarray(views, dtype=np.int64),
            np.ascontiguousarray(target_points, dtype=float),
            np.ascontiguousarray(pixels, dtype=float),
            words,
            _init(init),
        )
    )
