"""Hand-eye calibration from the corners themselves (``nlls fit hand-eye-corners``): the
camera's intrinsics, both hand-eye poses and (with ``arm_noise``) each arm pose fitted to the
pixels in one maximum-likelihood fit, instead of calibrateCamera → solvePnP → calibrateHandEye."""

from __future__ import annotations

from typing import Optional

import numpy as np

from . import _nlls
from ._pose import Pose
from ._result import Result
from .camera import MODELS
from .fits import _words
from .rig import _integers


class CornersResult(Result):
    """The outcome of a hand-eye fit from corners, as ``nlls fit hand-eye-corners --json``
    prints it.

    Attributes:
        estimate: ``{"camera": {"model": …, fx, …}, KEY: Pose, KEY: Pose, "setup": …,
            "image_size": …}`` with hand-eye-poses' keys: ``h_T_c``, ``arm_T_t`` (eye-in-hand)
            or ``c_T_arm``, ``h_T_t`` (eye-to-hand); for a rig ``cameras`` and ``rig`` (each
            camera's pose in the rig) instead of ``camera``, ``c`` the rig's frame.
        camera_matrix, dist_coeffs: of the camera (camera 0's, for a rig).
        setup, convention: the setup and what each key means, in words.
        std_errors: ``{"camera": {fx, …}, KEY: {"t": [3], "rot_deg": [3]}, …}`` (the
            translation along the pose's output frame, the rotation applied on the left about
            the same axes, as :func:`nlls.fit_hand_eye_poses`), or ``None``.
        covariance: over ``covariance_order`` (``camera.fx`` …, ``KEY.t.x`` …), or ``None``.
        rms, outliers, warnings, iterations, termination, usable, report: as for
            :class:`nlls.FitResult`; instant_rms_px, instant_ids: per instant.
    """

    def __init__(self, json_text: str, summary: str):
        super().__init__(json_text, summary)
        d = self._fields
        e = d["estimate"]
        x = d["extras"]
        self.setup: str = e["setup"]
        self.convention: list = x["convention"]
        keys = [k for k in e if k not in ("camera", "setup", "image_size")]
        keys = [k for k in keys if k not in ("cameras", "rig")]
        self.estimate = {"setup": e["setup"], "image_size": e["image_size"]}
        if "camera" in e:
            self.estimate["camera"] = dict(e["camera"])
        else:
            self.estimate["cameras"] = [dict(c) for c in e["cameras"]]
            self.estimate["rig"] = [Pose(p["t"], p["q_wxyz"]) for p in e["rig"]]
        for k in keys:
            self.estimate[k] = Pose(e[k]["t"], e[k]["q_wxyz"])
        self.std_errors: Optional[dict] = d["std_errors"]
        c = e["camera"] if "camera" in e else e["cameras"][0]
        self.camera_matrix = np.array([[c["fx"], 0.0, c["cx"]], [0.0, c["fy"], c["cy"]], [0.0, 0.0, 1.0]])
        self.dist_coeffs = np.array([c[k] for k in MODELS[c["model"]]])
        self.instant_rms_px = np.asarray(x["instant_rms_px"], dtype=float)
        self.instant_ids: list = x["instant_ids"]

    def __repr__(self) -> str:
        return (
            f"CornersResult({self.setup}, {len(self.instant_ids)} instants, rms {self.rms['value']:.4g} px, "
            f"termination={self.termination!r}, warnings={len(self.warnings)})"
        )


def fit_hand_eye_corners(
    instants,
    target_points,
    pixels,
    arm_instants,
    arm_T_h,
    *,
    setup: str,
    arm_noise=None,
    image_size=None,
    model=None,
    fix=None,
    cameras=None,
    **options,
) -> CornersResult:
    """Hand-eye calibration fitted to the corners of a target.

    ``instants``: each corner's instant id, ``(n,)``; ``target_points``: the corner in the
    target frame, ``(n, 3)`` metres; ``pixels``: where it was detected, ``(n, 2)``;
    ``arm_instants`` ``(m,)`` and ``arm_T_h`` ``(m, 4, 4)`` or ``(m, 7)`` (t, then q_wxyz): the
    arm's measured pose at each instant (every instant of the corners needs one).
    ``setup``: ``"eye-in-hand"`` (camera on the hand) or ``"eye-to-hand"`` (camera fixed).
    ``arm_noise=(metres, degrees)`` per component makes each arm pose an unknown with that
    prior (without it they are exact; the fit warns where the corners deny that).
    ``cameras``: each corner's camera ``(n,)`` for a rig on the hand (or fixed): the cameras'
    intrinsics and their poses in the rig are fitted too (camera 0 is the rig's frame).
    ``model``, ``fix``: the lens model(s) and what is held, as :func:`nlls.calibrate_rig`.
    Other options as :func:`nlls.fit_registration`.
    """
    words = _words(**options) + ["--setup", str(setup)]
    if arm_noise is not None:
        t, r = arm_noise
        words += ["--arm-noise", f"{float(t)!r},{float(r)!r}"]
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
    return CornersResult(
        *_nlls.fit_hand_eye_corners(
            _integers("instants", instants),
            np.ascontiguousarray(target_points, dtype=float),
            np.ascontiguousarray(pixels, dtype=float),
            _integers("arm_instants", arm_instants),
            np.ascontiguousarray(arm_T_h, dtype=float),
            words,
            None if cameras is None else _integers("cameras", cameras),
        )
    )
