"""What every result has: the CLI's JSON and summary, and how the solve ended."""

from __future__ import annotations

import json
from typing import Optional

import numpy as np


class Result:
    """Base of the result classes: the keys every result has (``docs/result.schema.json``).

    Attributes:
        schema_version: the result schema's version (1).
        problem: the problem module (``"plane"``, ``"camera"``, ``"bal"``, …).
        estimate, std_errors: the unknowns and their standard errors under the truth files'
            keys (each subclass converts them: poses to :class:`nlls.Pose`, lists to arrays).
        covariance: the estimate's covariance as an ``n × n`` array over the tangent
            coordinates ``covariance_order`` (names such as ``"a_T_b.t.x"``, units in the
            JSON's ``covariance.units``), or ``None``.
        outliers: the outlier test's ``{unit, rows, sigmas, p_values, threshold_sigmas,
            test}`` (rows worst first), or ``None`` when it was not run.
        rms: the fit error ``{value, units, components}``.
        iterations, termination, usable: how the solve ended (``usable`` is False when it
            stopped unconverged; ``warnings`` then says so).
        warnings: what the data determine weakly, in the problem's terms.
        timings: ``{load_seconds, solve_seconds, total_seconds, …}``.
        extras: what only this kind has (the JSON's ``extras``).
        solve_seconds: deprecated, ``timings["solve_seconds"]``.
        report: the CLI's human summary.
    """

    def __init__(self, json_text: str, summary: str):
        self._json = json_text
        self._fields = json.loads(json_text)
        d = self._fields
        self.schema_version: int = d["schema_version"]
        self.problem: str = d["problem"]
        self.iterations: int = d["iterations"]
        self.termination: str = d["termination"]
        self.usable: bool = d["usable"]
        self.warnings: list = d["warnings"]
        self.rms: dict = d["rms"]
        self.outliers: Optional[dict] = d["outliers"]
        self.timings: dict = d["timings"]
        self.extras: dict = d["extras"]
        cov = d["covariance"]
        self.covariance_order: Optional[list] = None if cov is None else cov["order"]
        self.covariance: Optional[np.ndarray] = (
            None if cov is None else np.asarray(cov["matrix"], dtype=float)
        )
        self.solve_seconds: float = d["solve_seconds"]
        self.report: str = summary

    def to_json(self) -> str:
        """The CLI's ``--json`` object, as text."""
        return self._json

    def _init_args(self) -> tuple:
        """What the constructor rebuilds this result from."""
        return (self._json, self.report)

    def __reduce__(self):
        # Pickled as the JSON text and the summary it was built from, not as every parsed
        # field: a fleet's results cross process boundaries (Dask, multiprocessing) at a
        # fraction of the bytes, and come back equal. They are rebuilt on first use, so that
        # gathering a fleet's results does not parse them all, one after the other, in the
        # process that gathers them.
        pending = self.__dict__.get("_pending")
        return (_unpickled, (type(self), pending or self._init_args()))

    def __getattr__(self, name):
        # Reached only for an attribute not yet set: an unpickled result builds itself now.
        pending = self.__dict__.pop("_pending", None)
        if pending is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        type(self).__init__(self, *pending)
        return getattr(self, name)


def _unpickled(cls, args):
    """A result of class ``cls`` that its constructor builds from ``args`` on first use."""
    obj = cls.__new__(cls)
    obj.__dict__["_pending"] = args
    return obj
