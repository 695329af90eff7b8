"""Pose graphs (``nlls fit pose-graph``): a g2o file's poses fitted to its relative-pose edges,
each weighted by its information matrix, from the file's poses, a spanning tree's odometry or
the chordal relaxation, the first pose held or given a prior."""

from __future__ import annotations

import os
from typing import Optional

import numpy as np

from . import _nlls
from ._result import Result
from .fits import _words


class GraphResult(Result):
    """The outcome of a pose-graph fit, as ``nlls fit pose-graph --json`` prints it.

    Attributes:
        poses: the solved poses in vertex order, ``(n, 7)`` (x, y, z, qw, qx, qy, qz) or
            ``(n, 3)`` in 2-D (x, y, θ).
        chi2, dof: ``Σ rᵀ Ω r`` at the estimate and its degrees of freedom (near each other
            when the information matrices are right).
        edge_sigmas: each edge's ``√(rᵀ Ω r)``, in edge order.
        init: where the fit started ("file", "odometry" or "chordal").
        gauge: what fixed the graph ("first", "free" or "prior:T,R").
        free_directions: directions the edges leave undetermined (0; 6, or 3 in 2-D, for a
            free gauge; as many more for every part of the graph joined to nothing).
        outliers: the edges the outlier test flags (``unit`` "edge").
        rms, warnings, iterations, termination, usable, report: as for :class:`nlls.FitResult`.
    """

    def __init__(self, json_text: str, summary: str, poses):
        super().__init__(json_text, summary)
        x = self._fields["extras"]
        self.poses = np.asarray(poses)
        self.chi2: float = x["chi2"]
        self.dof: int = x["dof"]
        self.edge_sigmas = np.asarray(x["edge_sigmas"], dtype=float)
        self.init: str = x["init"]
        self.gauge: str = x["gauge"]
        self.free_directions: int = x["free_directions"]

    def __repr__(self) -> str:
        return (
            f"GraphResult({len(self.poses)} poses, {len(self.edge_sigmas)} edges, chi2={self.chi2:.6g} "
            f"on {self.dof}, termination={self.termination!r}, warnings={len(self.warnings)})"
        )


def fit_pose_graph(
    path,
    *,
    init: str = "file",
    gauge="first",
    write_g2o: Optional[str] = None,
    **options,
) -> GraphResult:
    """Fits the pose graph of the g2o file ``path`` (``VERTEX_SE2``/``EDGE_SE2`` or
    ``VERTEX_SE3:QUAT``/``EDGE_SE3:QUAT``).

    ``init``: "file" (its vertices), "odometry" (the edges composed along a breadth-first
    spanning tree from the first pose) or "chordal" (the chordal relaxation: for files whose
    odometry has drifted far). ``gauge``: "first" (the first pose held), "free" (nothing; the
    result names the free directions) or a prior on the first pose, ``("prior", sigma_t,
    sigma_r)`` or "prior:T,R". ``write_g2o`` also writes the solved graph there. Options as
    :func:`nlls.fit_registration` (``loss`` "cauchy:S" for loop closures that may be wrong,
    tolerances, ``threads``)."""
    words = _words(**options)
    if isinstance(gauge, (tuple, list)):
        if len(gauge) != 3 or gauge[0] != "prior":
            raise ValueError(f"gauge: ('prior', sigma_t, sigma_r), 'first' or 'free', got {gauge!r}")
        gauge = f"prior:{float(gauge[1])!r},{float(gauge[2])!r}"
    words += ["--init", str(init), "--gauge", str(gauge)]
    if write_g2o is not None:
        words += ["--write-g2o", os.fspath(write_g2o)]
    return GraphResult(*_nlls.fit_pose_graph(os.fspath(path), words))
