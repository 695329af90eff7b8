"""Type stubs of the compiled module ``nlls._nlls`` (the wrappers in ``nlls`` are typed in place)."""

from typing import Callable, Optional

import numpy as np
import numpy.typing as npt

class SolveError(Exception):
    """The input was fine but the solve could not give an answer."""

FitReturn = tuple[str, str, Optional[npt.NDArray[np.float64]]]

def fit_registration(
    a: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    sigma: Optional[npt.NDArray[np.float64]] = None,
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def fit_hand_eye(
    arm_t_h: npt.NDArray[np.float64],
    c_p: npt.NDArray[np.float64],
    sigma: Optional[npt.NDArray[np.float64]] = None,
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def fit_plane(
    points_: npt.NDArray[np.float64],
    sigma: Optional[npt.NDArray[np.float64]] = None,
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def fit_sphere(
    points_: npt.NDArray[np.float64],
    sigma: Optional[npt.NDArray[np.float64]] = None,
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def fit_pivot(
    arm_t_h: npt.NDArray[np.float64],
    sigma: Optional[npt.NDArray[np.float64]] = None,
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def least_squares(
    fun: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]],
    x0: list[float],
    f0: npt.NDArray[np.float64],
    jac: Optional[Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]]] = None,
    method: str = "lm",
    loss: str = "none",
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    gtol: Optional[float] = None,
    max_nfev: Optional[int] = None,
    max_iterations: Optional[int] = None,
    damping: str = "running-max",
    x_scale: Optional[list[float]] = None,
    diff_step: Optional[float] = None,
) -> dict: ...
def calibrate_camera(
    views: npt.NDArray[np.int64],
    target_points: npt.NDArray[np.float64],
    pixels: npt.NDArray[np.float64],
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def calibrate_rig(
    instants: npt.NDArray[np.int64],
    cameras: npt.NDArray[np.int64],
    target_points: npt.NDArray[np.float64],
    pixels: npt.NDArray[np.float64],
    words: list[str] = ...,
) -> FitReturn: ...
def fit_hand_eye_corners(
    instants: npt.NDArray[np.int64],
    target_points: npt.NDArray[np.float64],
    pixels: npt.NDArray[np.float64],
    arm_instants: npt.NDArray[np.int64],
    arm_t_h: npt.NDArray[np.float64],
    words: list[str] = ...,
    cameras: Optional[npt.NDArray[np.int64]] = None,
) -> FitReturn: ...
def fit_pose_graph(
    path: str, words: list[str] = ...
) -> tuple[str, str, npt.NDArray[np.float64]]: ...
def camera_project(
    model: str, params: list[float], c_p: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]: ...
def camera_unproject(
    model: str, params: list[float], uv: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]: ...
def camera_undistort_maps(
    model: str, params: list[float], size: tuple[int, int], new_k: tuple[float, float, float, float]
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]: ...
def fit_hand_eye_poses(
    arm_t_h: npt.NDArray[np.float64],
    c_t_t: npt.NDArray[np.float64],
    words: list[str] = ...,
    init: Optional[str] = None,
) -> FitReturn: ...
def bundle_adjust(
    cameras: npt.NDArray[np.float64],
    points_: npt.NDArray[np.float64],
    camera_index: npt.NDArray[np.int64],
    point_index: npt.NDArray[np.int64],
    pixels: npt.NDArray[np.float64],
    words: list[str] = ...,
) -> tuple[str, str, npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def plan(words: list[str]) -> tuple[str, str]: ...
