"""The problem modules from NumPy arrays: the fits of ``nlls fit``, with its options."""

from __future__ import annotations

import json
from typing import Any, Optional

import numpy as np

from . import _nlls
from ._pose import Pose
from ._result import Result

__all__ = [
    "FitResult",
    "fit_module",
    "fit_registration",
    "fit_hand_eye",
    "fit_plane",
    "fit_sphere",
    "fit_pivot",
]

#: The keys of an estimate or a guess that hold a pose, over every module (the truth files').
POSE_KEYS = ("a_T_b", "c_T_arm", "h_T_t", "h_T_c", "arm_T_t")


class FitResult(Result):
    """The outcome of a fit, as ``nlls fit --json`` prints it, with NumPy arrays.

    Attributes:
        problem: ``"registration"``, ``"hand-eye-v1"``, ``"hand-eye-v2"``, ``"plane"``,
            ``"sphere"`` or ``"pivot"``.
        estimate: the unknowns under the format's keys: a :class:`Pose` for ``a_T_b`` and
            ``c_T_arm`` (``.matrix``, ``.t``, ``.q_wxyz``), arrays for ``h_p``, ``normal``,
            ``center``, ``arm_p``, floats for ``offset`` and ``radius``.
        std_errors: standard errors under the CLI's keys (a pose: ``translation_m`` in the
            target frame, ``rotation_deg`` about the frame's own axes; ``h_p_m``; a plane:
            ``normal_deg``, ``offset_m``; a sphere: ``center``, ``radius``; a pivot: ``h_p``,
            ``arm_p``), or ``None`` when the data do not determine them.
        covariance: the covariance of the solver's tangent coordinates (n × n) over
            ``covariance_order``, or ``None``.
        outliers: the rows the χ² test flags (``outliers["rows"]``, largest first).
        warnings: what the data determine weakly, in the problem's terms.
        rms: RMS of the row residuals (``rms["units"]``: metres, or σ with per-row sigma).
        outlier_rows, rms_residual, max_residual: deprecated, ``outliers["rows"]``,
            ``rms["value"]`` and ``extras["max_residual"]``.
        iterations, termination, usable: how the solve ended.
        report: the CLI's human summary.
    """

    def __init__(self, json_text: str, summary: str):
        super().__init__(json_text, summary)
        d = self._fields
        self.n: int = d["n"]
        self.estimate: dict = _estimate(d["estimate"])
        se = d["std_errors"]
        self.std_errors: Optional[dict] = (
            None if se is None else {k: _array(v) for k, v in se.items()}
        )
        self.outlier_rows: list = d["outlier_rows"]
        self.rms_residual: float = d["rms_residual"]
        self.max_residual: float = d["max_residual"]
        self.initial_cost: float = d["initial_cost"]
        self.final_cost: float = d["final_cost"]

    def __repr__(self) -> str:
        parts = []
        for k, v in self.estimate.items():
            if isinstance(v, Pose):
                parts.append(f"{k}={v!r}")
            elif isinstance(v, np.ndarray):
                parts.append(f"{k}=[{', '.join(f'{x:.6g}' for x in v)}]")
            else:
                parts.append(f"{k}={v:.6g}")
        return (
            f"FitResult({self.problem}, {self.n} rows, {', '.join(parts)}, "
            f"rms_residual={self.rms_residual:.4g}, outliers={len(self.outlier_rows)}, "
            f"termination={self.termination!r}, warnings={len(self.warnings)})"
        )


def _array(v: Any):
    return np.asarray(v, dtype=float) if isinstance(v, list) else v


def _estimate(e: dict) -> dict:
    return {
        k: Pose(v["t"], v["q_wxyz"]) if k in POSE_KEYS else _array(v) for k, v in e.items()
    }


def _loss_word(loss: Optional[str], f_scale: Optional[float]) -> str:
    """SciPy's ``loss="huber", f_scale=0.003`` or the CLI's ``"huber:0.003"``, as the CLI's."""
    if loss is None or loss in ("linear", "none"):
        if f_scale is not None:
            raise ValueError("f_scale needs a robust loss (huber, cauchy, soft_l1, tukey)")
        return "none"
    if ":" in loss:
        if f_scale is not None:
            raise ValueError(f"loss={loss!r} has its scale already; drop f_scale")
        return loss
    if f_scale is None:
        raise ValueError(
            f"loss={loss!r} needs its scale: f_scale=S or loss='{loss}:S' (S in the residuals' "
            "units, metres)"
        )
    return f"{loss.replace('_', '-')}:{float(f_scale)!r}"


def _words(
    solver="lm",
    jacobian="auto",
    linear_solver="auto",
    loss=None,
    f_scale=None,
    function_tolerance=None,
    gradient_tolerance=None,
    parameter_tolerance=None,
    max_iterations=None,
    threads=1,
    known_sigma=False,
    verbose=False,
    marker=None,
) -> list:
    """The keyword arguments as ``nlls fit``'s options (which the extension parses and checks)."""
    w = ["--solver", str(solver), "--jacobian", str(jacobian)]
    w += ["--linear-solver", str(linear_solver), "--loss", _loss_word(loss, f_scale)]
    w += ["--threads", str(threads)]
    for flag, v in (
        ("--function-tolerance", function_tolerance),
        ("--gradient-tolerance", gradient_tolerance),
        ("--parameter-tolerance", parameter_tolerance),
        ("--max-iterations", max_iterations),
    ):
        if v is not None:
            w += [flag, repr(v) if isinstance(v, float) else str(v)]
    if marker is not None:
        m = np.asarray(marker, dtype=float).reshape(-1)
        if m.shape != (3,):
            raise ValueError(f"marker must have 3 coordinates (metres), got {m.shape[0]}")
        w += ["--marker", ",".join(repr(float(x)) for x in m)]
    if known_sigma:
        w.append("--known-sigma")
    if not verbose:
        w.append("--quiet")
    return w


def _pose_json(v) -> dict:
    """A pose given as a :class:`Pose`, a ``{"t", "q_wxyz"}`` dict or a 4 × 4 matrix."""
    if isinstance(v, Pose):
        return v.to_json()
    if isinstance(v, dict):
        return {"t": [float(x) for x in v["t"]], "q_wxyz": [float(x) for x in v["q_wxyz"]]}
    return Pose.from_matrix(v).to_json()


def _init(init: Optional[dict]) -> Optional[str]:
    """A starting guess under the format's keys (a previous result's ``estimate`` will do) as
    the JSON of an ``--init`` file: poses as :class:`Pose`, t/q dicts or 4 × 4 matrices,
    ``c_T_t`` a list of them, arrays as lists."""
    if init is None:
        return None

    def value(key, v):
        if key in POSE_KEYS:
            return _pose_json(v)
        if key == "c_T_t":
            return [_pose_json(p) for p in v]
        if isinstance(v, dict):
            return {k: value(k, x) for k, x in v.items()}
        if isinstance(v, (np.ndarray, list, tuple)):
            return np.asarray(v).tolist()
        return v.item() if isinstance(v, np.generic) else v

    return json.dumps({k: value(k, v) for k, v in init.items()})


def _points(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    return a


def _sigma(sigma, known_sigma: bool) -> Optional[np.ndarray]:
    if sigma is None:
        if known_sigma:
            raise ValueError("known_sigma=True needs sigma (each row's noise σ)")
        return None
    return np.ascontiguousarray(np.asarray(sigma, dtype=float).reshape(-1))


def fit_module(module: str, *arrays, sigma=None, init=None, **options) -> FitResult:
    """Any registered module of rows (``nlls fit MODULE``'s names) from its arrays, in the order
    of its inputs: points ``(n, 3)``, poses ``(n, 4, 4)`` or ``(n, 7)`` rows ``t, q_wxyz``.

    The named functions below call it; a module added to the registry is reachable here with
    no Python of its own. Options as :func:`fit_registration`.
    """
    known = options.get("known_sigma", False)
    export = options.pop("export", None)
    words = _words(**options)
    if export is not None:
        fmt, path = export
        words += ["--export", str(fmt), str(path)]
    return FitResult(
        *_nlls.fit_module(
            module,
            [np.ascontiguousarray(a, dtype=float) for a in arrays],
            _sigma(sigma, known),
            words,
            _init(init),
        )
    )


def fit_registration(a, b, sigma=None, *, init=None, **options) -> FitResult:
    """Point registration ``a_i ≈ aTb · b_i``: ``a``, ``b`` of shape ``(n, 3)`` in metres.

    Options are ``nlls fit``'s: ``solver`` ("lm", "gn"), ``jacobian`` ("auto": analytic where
    the module has one; "analytic", "autodiff", "numeric"), ``linear_solver``, ``loss`` ("huber:0.003", or ``loss="huber", f_scale=0.003``),
    ``function_tolerance``, ``gradient_tolerance``, ``parameter_tolerance``,
    ``max_iterations``, ``threads``, ``known_sigma`` (``sigma`` is the true noise), ``verbose``
    (the iteration log on stderr). ``init`` is a guess, ``{"a_T_b": Pose or 4 × 4}``.
    """
    return fit_module("registration", _points("a", a), _points("b", b), sigma=sigma, init=init, **options)


def fit_hand_eye(
    arm_T_h, c_p, sigma=None, *, marker=None, init=None, export=None, **options
) -> FitResult:
    """Hand-eye calibration from the marker seen by the camera: ``c_p = cTarm · armTh · h_p``.

    ``arm_T_h``: the arm poses, ``(n, 4, 4)`` matrices or ``(n, 7)`` rows ``t, q_wxyz``;
    ``c_p``: the marker in the camera, ``(n, 3)``, metres. With ``marker`` (``h_p``, known) it
    is ver.1 (the camera pose only); without, ver.2 estimates ``h_p`` too. ``init``:
    ``{"c_T_arm": ..., "h_p": [...]}``. Options as :func:`fit_registration`.
    ``export=("ros" | "urdf", path)`` also writes the camera's pose in the robot base
    (``inv(c_T_arm)``) as ``static_transform_publisher`` arguments or a fixed URDF joint.
    """
    return fit_module(
        "hand-eye", arm_T_h, _points("c_p", c_p), sigma=sigma, init=init, marker=marker,
        export=export, **options,
    )


def fit_plane(points, sigma=None, *, init=None, **options) -> FitResult:
    """A plane ``n · p = d`` through points ``(n, 3)``; ``init``: ``{"normal", "offset"}``."""
    return fit_module("plane", _points("points", points), sigma=sigma, init=init, **options)


def fit_sphere(points, sigma=None, *, init=None, **options) -> FitResult:
    """A sphere ``‖p − c‖ = r`` through points ``(n, 3)``; ``init``: ``{"center", "radius"}``."""
    return fit_module("sphere", _points("points", points), sigma=sigma, init=init, **options)


def fit_pivot(arm_T_h, sigma=None, *, init=None, **options) -> FitResult:
    """Pivot (tool-centre-point) calibration ``armTh · h_p = arm_p`` from arm poses.

    ``arm_T_h``: ``(n, 4, 4)`` or ``(n, 7)``; the estimate holds the tip ``h_p`` (hand frame)
    and the pivot ``arm_p`` (arm base frame), metres. ``init``: ``{"h_p", "arm_p"}``.
    """
    return fit_module("pivot", arm_T_h, sigma=sigma, init=init, **options)
