"""Hand-eye calibration from full poses (``nlls fit hand-eye-poses``): the arm poses and the
target poses a camera measured, eye-to-hand or eye-in-hand, as OpenCV's
``calibrateHandEye``/``calibrateRobotWorldHandEye`` take them."""

from __future__ import annotations

from typing import Optional

import numpy as np

from . import _nlls
from ._pose import Pose
from ._result import Result
from .fits import _init, _words

#: The estimate's pose keys per setup (the truth files' keys).
SETUP_KEYS = {"eye-to-hand": ("c_T_arm", "h_T_t"), "eye-in-hand": ("h_T_c", "arm_T_t")}


class PosesResult(Result):
    """The outcome, as ``nlls fit hand-eye-poses --json`` prints it.

    Attributes:
        setup: ``"eye-to-hand"`` or ``"eye-in-hand"``; ``method``: the estimator.
        estimate: the two unknown poses under the setup's keys (:class:`Pose`): eye-to-hand
            ``c_T_arm`` and ``h_T_t``, eye-in-hand ``h_T_c`` and ``arm_T_t``.
        std_errors: per key ``{"t": m, "rot_deg": degrees}``, or ``None``.
        covariance: 12 × 12 over ``covariance_order`` (the first key's t, rotation, then the
            second's), or ``None``.
        noise: the measurement noise used (``t`` m, ``rot_deg``) and whether it was estimated.
        rms: the rows' residuals whitened by the noise (σ), with the translation (m) and the
            rotation (deg) as its ``components``.
        outliers, excluded_rows, warnings, iterations, termination, usable, report.
        rms_translation_mm, rms_rotation_deg, flagged_rows: deprecated, ``rms`` and
            ``outliers``.
    """

    def __init__(self, json_text: str, summary: str):
        super().__init__(json_text, summary)
        d = self._fields
        self.setup: str = d["setup"]
        self.method: str = d["method"]
        self.n: int = d["n"]
        self.estimate = {
            k: Pose(v["t"], v["q_wxyz"]) for k, v in d["estimate"].items() if isinstance(v, dict)
        }
        self.std_errors: Optional[dict] = d["std_errors"]
        self.noise: dict = d["noise"]
        self.rms_translation_mm: float = d["rms_translation_mm"]
        self.rms_rotation_deg: float = d["rms_rotation_deg"]
        self.flagged_rows: list = d["flagged_rows"]
        self.excluded_rows: list = d["excluded_rows"]

    def __repr__(self) -> str:
        poses = ", ".join(f"{k}={v!r}" for k, v in self.estimate.items())
        return (
            f"PosesResult({self.setup}, {self.n} rows, {poses}, "
            f"rms={self.rms_translation_mm:.3g} mm / {self.rms_rotation_deg:.3g} deg, "
            f"termination={self.termination!r}, warnings={len(self.warnings)})"
        )


def fit_hand_eye_poses(
    arm_T_h,
    c_T_t,
    *,
    setup: str,
    method: Optional[str] = None,
    noise=None,
    init: Optional[dict] = None,
    export=None,
    **options,
) -> PosesResult:
    """Hand-eye calibration from the arm poses ``arm_T_h`` and the camera's target poses
    ``c_T_t`` (each ``(n, 4, 4)`` or ``(n, 7)`` t + q_wxyz).

    ``setup``: ``"eye-to-hand"`` (camera fixed, target on the hand; unknowns ``c_T_arm``,
    ``h_T_t``) or ``"eye-in-hand"`` (camera on the hand, target fixed; ``h_T_c``,
    ``arm_T_t``). ``method``: ``"nonlinear"`` (default), ``"shah"``, ``"park"`` or ``"point"``.
    ``noise=(t_m, rot_deg)`` takes the measurement noise as known. ``loss`` is in σ of the
    row's whitened 6-vector (``loss="cauchy:3"``). ``init``: the two poses under the setup's
    keys (a previous result's ``estimate`` works). ``export=("ros" | "urdf", path)`` also
    writes the camera's pose in the base (eye-to-hand) or hand (eye-in-hand) frame as
    ``static_transform_publisher`` arguments or a fixed URDF joint.
    """
    if setup not in SETUP_KEYS:
        raise ValueError(f"setup must be one of {sorted(SETUP_KEYS)}, got {setup!r}")
    words = _words(**options) + ["--setup", setup]
    if method is not None:
        words += ["--method", str(method)]
    if noise is not None:
        t, r = noise
        words += ["--noise", f"{float(t)!r},{float(r)!r}"]
    if export is not None:
        fmt, path = export
        words += ["--export", str(fmt), str(path)]
    return PosesResult(
        *_nlls.fit_hand_eye_poses(
            np.ascontiguousarray(arm_T_h, dtype=float),
            np.ascontiguousarray(c_T_t, dtype=float),
            words,
            None if init is None else _init({"setup": setup, **init}),
        )
    )
