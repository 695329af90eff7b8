"""Rig calibration (``nlls fit rig``): cameras fixed to each other, each with its own lens
model, fitted jointly to the corners of a target seen at several instants."""

from __future__ import annotations

from typing import Optional

import numpy as np

from . import _nlls
from ._pose import Pose
from ._result import Result
from .camera import MODELS
from .fits import _words


class RigResult(Result):
    """The outcome of a rig calibration, as ``nlls fit rig --json`` prints it.

    Attributes:
        estimate: ``{"cameras": [{"model": …, fx, …} per camera], "rig": [Pose per camera],
            "rig_T_t": [Pose per instant], "image_size": …}``; ``rig[k]`` is camera k's pose
            in the rig (``x_rig = rig[k] · x_cam``; camera 0's is the identity).
        cameras: per camera ``(model, camera_matrix, dist_coeffs)`` (OpenCV's ``K`` and the
            model's distortion in its order, :data:`nlls.camera.MODELS`).
        std_errors: ``{"cameras": [{fx, …} per camera], "rig": [{"translation_m": [3],
            "rotation_deg": [3]} per camera]}`` (0 for held parameters and camera 0), or
            ``None``.
        covariance: over ``covariance_order`` (``camera1.fx`` …, ``rig1.t.x`` …), or ``None``.
        rms: ``{"value": px, "units": "px", "components": [per camera]}``; camera_rms_px,
            instant_rms_px, instant_ids: per camera and per instant.
        outliers: the corners the outlier test flags; flagged_instants: the instants (ids).
        warnings, iterations, termination, usable, report: as for :class:`nlls.FitResult`.
    """

    def __init__(self, json_text: str, summary: str):
        super().__init__(json_text, summary)
        d = self._fields
        e = d["estimate"]
        self.estimate = {
            "cameras": [dict(c) for c in e["cameras"]],
            "rig": [Pose(p["t"], p["q_wxyz"]) for p in e["rig"]],
            "rig_T_t": [Pose(p["t"], p["q_wxyz"]) for p in e["rig_T_t"]],
            "image_size": e["image_size"],
        }
        self.std_errors: Optional[dict] = d["std_errors"]
        self.cameras = []
        for c in e["cameras"]:
            k = np.array([[c["fx"], 0.0, c["cx"]], [0.0, c["fy"], c["cy"]], [0.0, 0.0, 1.0]])
            self.cameras.append((c["model"], k, np.array([c[n] for n in MODELS[c["model"]]])))
        x = d["extras"]
        self.camera_rms_px = np.asarray(x["camera_rms_px"], dtype=float)
        self.instant_rms_px = np.asarray(x["instant_rms_px"], dtype=float)
        self.instant_ids: list = x["instant_ids"]
        self.flagged_instants: list = x["flagged_instants"]

    def __repr__(self) -> str:
        models = ", ".join(c[0] for c in self.cameras)
        return (
            f"RigResult({len(self.cameras)} cameras ({models}), {len(self.instant_ids)} instants, "
            f"rms {self.rms['value']:.4g} px, termination={self.termination!r}, "
            f"warnings={len(self.warnings)})"
        )


def _integers(name: str, a) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 1 or not (np.issubdtype(a.dtype, np.integer) or np.all(np.mod(a, 1) == 0)):
        raise ValueError(f"{name} must be a 1-D array of non-negative integers")
    return np.ascontiguousarray(a, dtype=np.int64)


def calibrate_rig(
    instants,
    cameras,
    target_points,
    pixels,
    *,
    image_size=None,
    model=None,
    fix=None,
    export=None,
    **options,
) -> RigResult:
    """Calibrates a rig of cameras fixed to each other from the corners of a target.

    ``instants``: each corner's instant id, ``(n,)``; ``cameras``: the camera that saw it,
    ``(n,)`` indices from 0 (camera 0 is the rig's frame); ``target_points``: the corner in the
    target frame, ``(n, 3)`` metres; ``pixels``: where it was detected, ``(n, 2)``. A camera may
    miss the target at an instant. ``model``: one lens model for all (:data:`nlls.camera.MODELS`),
    or a list (or ``{camera: model}``) with one per camera; ``fix="k3,1:intrinsics,rig"`` holds
    parameters (for every camera whose model has them, or ``CAMERA:NAME``), a camera's intrinsics
    or the rig poses. ``export=("kalibr" | "opencv", path)`` also writes the rig where those
    read it (Kalibr's ``camchain.yaml`` with ``T_cn_cnm1``; ``cv::FileStorage`` YAML with each
    camera's matrix and distortion and ``R_k``, ``T_k``; needs ``image_size``). Other options as
    :func:`nlls.fit_registration`.
    """
    words = _words(**options)
    if image_size is not None:
        w, h = (int(v) for v in image_size)
        words += ["--image-size", f"{w}x{h}"]
    if model is not None:
        if isinstance(model, str):
            words += ["--model", model]
        else:
            items = model.items() if isinstance(model, dict) else enumerate(model)
            words += ["--model", ",".join(f"{int(k)}={m}" for k, m in items)]
    if fix:
        words += ["--fix", fix if isinstance(fix, str) else ",".join(fix)]
    if export is not None:
        fmt, path = export
        words += ["--export", str(fmt), str(path)]
    return RigResult(
        *_nlls.calibrate_rig(
            _integers("instants", instants),
            _integers("cameras", cameras),
            np.ascontiguousarray(target_points, dtype=float),
            np.ascontiguousarray(pixels, dtype=float),
            words,
        )
    )
