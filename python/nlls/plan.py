"""Which measurements to make next: ``nlls plan`` from Python."""

from __future__ import annotations

import json
import os
import tempfile
from typing import Optional, Union

import numpy as np

from . import _nlls

# The columns of the data file and of the candidates file of the kinds that are not modules of
# rows (FORMAT.md); the registered modules give their own (`_nlls.module_columns`).
_POSE = "tx,ty,tz,qw,qx,qy,qz"
_BLOCK_COLUMNS = {
    "camera": ("view,x,y,z,u,v", _POSE),
    "hand-eye-poses": (_POSE + ",ttx,tty,ttz,tqw,tqx,tqy,tqz", _POSE),
}


def _columns(kind: str):
    """The data and candidates columns of a kind that can be planned, or ValueError."""
    columns = _nlls.module_columns(kind) or _BLOCK_COLUMNS.get(kind)
    if columns is None or columns[1] is None:
        raise ValueError(f"unknown kind {kind!r}: not a planned module")
    return columns


PathOrArray = Union[str, os.PathLike, np.ndarray]


class PlanResult:
    """A plan: the chosen candidates and the standard errors predicted after each.

    Attributes:
        chosen: the chosen candidates' 0-based rows of the candidate array or file, in the
            order chosen; with ``sample``, the chosen measurements themselves (dicts in the
            file's columns).
        current_std_errors: the standard errors of the data so far (``None`` where they leave
            an unknown undetermined), keyed as the fit's ``std_errors``.
        predicted_std_errors: the same after each addition.
        criterion: ``"relative A-optimal on …"`` (the unknowns it weighs) or ``"D-optimal"``.
        undetermined: what the data so far leave free, in the problem's terms (empty when
            they determine everything); ``fix`` says which measurement fixes it and
            ``determined_after`` after how many of the chosen ones it is fixed.
        sigma: the noise σ̂ every prediction scales with, ``sigma_interval_90`` its 90 %
            interval.
        report: the command's human summary.
    """

    def __init__(self, json_text: str, summary: str):
        self._json = json_text
        d = json.loads(json_text)
        self.schema_version: int = d["schema_version"]
        self.problem: str = d["problem"]
        self.warnings: list = d["warnings"]
        self.chosen = d["chosen"]
        self.current_std_errors = d["current_std_errors"]
        self.predicted_std_errors = d["predicted_std_errors"]
        self.criterion: str = d["criterion"]
        self.undetermined: list = d.get("undetermined", [])
        self.fix = d.get("fix")
        self.determined_after = d.get("determined_after")
        self.sigma: float = d["sigma"]
        self.sigma_interval_90 = d.get("sigma_interval_90")
        self.report: str = summary

    def to_json(self) -> str:
        """``nlls plan --json``'s object, as text."""
        return self._json

    def __repr__(self) -> str:
        free = f", undetermined={self.undetermined}" if self.undetermined else ""
        return f"PlanResult(chosen={self.chosen}, criterion={self.criterion!r}{free})"


def _as_file(value: PathOrArray, columns: str, name: str, folder: str) -> str:
    """A path as given, or an array written as a CSV file with the kind's header."""
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value)
    a = np.asarray(value, dtype=np.float64)
    width = len(columns.split(","))
    if a.ndim != 2 or a.shape[1] not in (width, width + 1):
        raise ValueError(
            f"{name}: expected shape (n, {width}) with the columns {columns} "
            f"(or (n, {width + 1}) with a last sigma column), got {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: the array holds NaN or infinity")
    header = columns + (",sigma" if a.shape[1] == width + 1 else "")
    path = os.path.join(folder, name + ".csv")
    np.savetxt(path, a, delimiter=",", header=header, comments="", fmt="%.17g")
    return path


def plan(
    kind: str,
    data: PathOrArray,
    candidates: Optional[PathOrArray] = None,
    sample: Optional[int] = None,
    add: Optional[int] = None,
    target: Optional[str] = None,
    criterion: Optional[str] = None,
    until: Optional[str] = None,
    margin: float = 0.2,
    seed: int = 1,
    marker=None,
    setup: Optional[str] = None,
    image_size=None,
    fix: Optional[str] = None,
    fix_aspect_ratio: bool = False,
    known_sigma: bool = False,
) -> PlanResult:
    """Which measurements to make next (``nlls plan``): fits ``data`` and chooses ``add`` of
    the ``candidates`` (or of ``sample`` drawn around the data) that shrink the covariance
    most — relative A-optimal (the summed variances, each relative to its value now) on every
    unknown the fit reports (camera: fx, fy, cx, cy), or on ``target`` only (e.g.
    ``"c_T_arm.t,h_p"``), or D-optimal with ``criterion="d-optimal"`` — or as many as
    ``until`` needs (e.g. ``"c_T_arm.t=0.5mm"``).

    ``kind`` is one of registration, hand-eye, plane, sphere, pivot, camera, hand-eye-poses.
    ``data`` and ``candidates`` are CSV paths in ``nlls fit``'s format, or arrays of its columns
    in order (poses as ``t`` then ``q_wxyz``; a last column is the sigma when one more is
    given): hand-eye ``(n, 10)`` arm pose and ``c_p``; registration ``(n, 6)``; plane, sphere
    ``(n, 3)``; pivot ``(n, 7)``; camera ``(n, 6)`` view, target point, pixel;
    hand-eye-poses ``(n, 14)``. Candidates are the same without the measured columns: poses
    ``(k, 7)`` (camera: board poses ``cTt``), points ``(k, 3)``.

    >>> import numpy as np, nlls                                         # doctest: +SKIP
    >>> p = nlls.plan("sphere", points, sample=500, add=3)               # doctest: +SKIP
    >>> p.chosen, p.predicted_std_errors[-1]["radius"]                   # doctest: +SKIP

    Bad input raises ``ValueError``; data that cannot be planned from raise ``SolveError``.
    """
    data_columns, candidate_columns = _columns(kind)
    with tempfile.TemporaryDirectory(prefix="nlls-plan-") as folder:
        words = [kind, _as_file(data, data_columns, "data", folder)]
        if candidates is not None:
            words += [
                "--candidates",
                _as_file(candidates, candidate_columns, "candidates", folder),
            ]
        if sample is not None:
            words += ["--sample", str(int(sample))]
        if add is not None:
            words += ["--add", str(int(add))]
        if target is not None:
            words += ["--target", target]
        if criterion is not None:
            words += ["--criterion", criterion]
        if until is not None:
            words += ["--until", until]
        words += ["--margin", repr(float(margin)), "--seed", str(int(seed))]
        if marker is not None:
            words += ["--marker", ",".join(repr(float(v)) for v in np.ravel(marker))]
        if setup is not None:
            words += ["--setup", setup]
        if image_size is not None:
            w, h = image_size
            words += ["--image-size", f"{int(w)}x{int(h)}"]
        if fix is not None:
            words += ["--fix", fix]
        if fix_aspect_ratio:
            words.append("--fix-aspect-ratio")
        if known_sigma:
            words.append("--known-sigma")
        words.append("--json")
        return PlanResult(*_nlls.plan(words))
