"""nlls: nonlinear least squares for calibration, from NumPy.

- The modules of rows: :func:`fit_module` fits any registered one by name (``nlls fit``'s
  names) from its arrays; :func:`fit_registration`, :func:`fit_hand_eye` (ver.1 with a known
  marker, ver.2 without), :func:`fit_plane`, :func:`fit_sphere`, :func:`fit_pivot` name their
  arrays. Each takes ``nlls fit``'s options as keyword arguments and returns a
  :class:`FitResult`.
- Calibration from a target's corners: :func:`calibrate_camera` (one camera, any lens model) and
  :func:`calibrate_rig` (cameras fixed to each other, fitted jointly).
- :func:`least_squares`: ``scipy.optimize.least_squares``'s calling convention, solved by
  nlls' Levenberg–Marquardt, with standard errors and rank warnings.
- :func:`plan`: which measurements to make next (``nlls plan``), from arrays or files.

Bad input raises ``ValueError``; a solve that cannot answer raises :class:`SolveError`.
"""

from ._nlls import SolveError
from ._pose import Pose
from .bundle import BundleResult, bundle_adjust, read_bal
from .camera import CameraResult, calibrate_camera
from .hand_eye_corners import CornersResult, fit_hand_eye_corners
from .hand_eye_poses import PosesResult, fit_hand_eye_poses
from . import fits as _fits
from .fits import *  # noqa: F403 (FitResult, fit_module and each module's named function)
from .least_squares import OptimizeResult, least_squares
from .plan import PlanResult, plan
from .pose_graph import GraphResult, fit_pose_graph
from .rig import RigResult, calibrate_rig

__all__ = _fits.__all__ + [
    "BundleResult",
    "bundle_adjust",
    "read_bal",
    "CameraResult",
    "calibrate_camera",
    "RigResult",
    "calibrate_rig",
    "OptimizeResult",
    "Pose",
    "SolveError",
    "fit_hand_eye_poses",
    "CornersResult",
    "fit_hand_eye_corners",
    "PosesResult",
    "least_squares",
    "GraphResult",
    "fit_pose_graph",
    "plan",
    "PlanResult",
]
