"""Bundle adjustment in the BAL layout (``nlls fit bal``): Snavely's camera model (angle-axis
R, t, f, k1, k2 per camera), a 3-D point per track, reprojection residuals in pixels."""

from __future__ import annotations

import numpy as np

from . import _nlls
from ._result import Result
from .fits import _words


class BundleResult(Result):
    """The outcome, as ``nlls fit bal --json`` prints it, with the solved parameters.

    Attributes:
        cameras: ``(n_c, 9)`` solved cameras; ``points``: ``(n_p, 3)`` solved points.
        rms: the reprojection RMS at the end (``units`` px); ``extras["initial_rms_px"]`` at
            the start. initial_rms_px, rms_px: deprecated names of both.
        behind_camera: the observations whose point is behind its camera (``P_z > 0``), at the
            start and at the solution: ``{"at_start": {"count", "worst"}, "at_solution": …}``,
            each ``worst`` entry ``{observation, camera, point, depth}``. They are solved as
            Ceres solves them, not refused.
        iterations, termination, usable, warnings, report, and ``json`` (the whole object,
        with the timings split into Jacobian, linear solver and other).
    """

    def __init__(self, json_text: str, summary: str, cameras: np.ndarray, points: np.ndarray):
        super().__init__(json_text, summary)
        d = self._fields
        self.json: dict = d
        self.cameras = cameras
        self.points = points
        self.initial_rms_px: float = d["initial_rms_px"]
        self.rms_px: float = d["rms_px"]
        self.behind_camera: dict = d["behind_camera"]

    def _init_args(self) -> tuple:
        return (self._json, self.report, self.cameras, self.points)

    def __repr__(self) -> str:
        return (
            f"BundleResult({len(self.cameras)} cameras, {len(self.points)} points, "
            f"rms_px {self.initial_rms_px:.4g} -> {self.rms_px:.4g}, "
            f"termination={self.termination!r})"
        )


def bundle_adjust(cameras, points, camera_index, point_index, pixels, **options) -> BundleResult:
    """Bundle-adjusts cameras ``(n_c, 9)`` and points ``(n_p, 3)`` from their observations:
    per observation the camera and point index (0-based) and the pixel ``(n_o, 2)``, in the
    BAL convention (``../shared/bench/BAL.md``). Options as ``nlls fit bal``: ``solver``,
    ``jacobian`` ("analytic", "autodiff", "numeric"), ``linear_solver`` ("auto", "dense-schur",
    "sparse-schur", "sparse-cholesky", "iterative-schur"), ``loss``, tolerances, ``max_iterations``, ``threads``.
    """
    return BundleResult(
        *_nlls.bundle_adjust(
            np.ascontiguousarray(cameras, dtype=float),
            np.ascontiguousarray(points, dtype=float),
            np.ascontiguousarray(camera_index, dtype=np.int64),
            np.ascontiguousarray(point_index, dtype=np.int64),
            np.ascontiguousarray(pixels, dtype=float),
            _words(**options),
        )
    )


def read_bal(path) -> tuple:
    """A BAL text file as ``(cameras, points, camera_index, point_index, pixels)`` arrays."""
    with open(path) as f:
        tokens = f.read().split()
    nc, npt, no = (int(v) for v in tokens[:3])
    obs = np.asarray(tokens[3 : 3 + 4 * no], dtype=float).reshape(no, 4)
    rest = np.asarray(tokens[3 + 4 * no : 3 + 4 * no + 9 * nc + 3 * npt], dtype=float)
    if rest.size != 9 * nc + 3 * npt:
        raise ValueError(f"{path}: truncated (expected {9 * nc + 3 * npt} parameters)")
    return (rest[: 9 * nc].reshape(nc, 9), rest[9 * nc :].reshape(npt, 3),
            obs[:, 0].astype(np.int64), obs[:, 1].astype(np.int64), obs[:, 2:4])
