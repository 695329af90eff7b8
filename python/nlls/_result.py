"""What every result has: the CLI's JSON and summary, and how the solve ended."""

from __future__ import annotations

import json


class Result:
    """Base of the result classes.

    Attributes:
        iterations, termination, usable: how the solve ended (``usable`` is False when it
            stopped unconverged; ``warnings`` then says so).
        warnings: what the data determine weakly, in the problem's terms.
        solve_seconds: the start and the solve, as the CLI's JSON reports them.
        report: the CLI's human summary.
    """

    def __init__(self, json_text: str, summary: str):
        self._json = json_text
        self._fields = json.loads(json_text)
        d = self._fields
        self.iterations: int = d["iterations"]
        self.termination: str = d["termination"]
        self.usable: bool = d["usable"]
        self.warnings: list = d.get("warnings", [])
        self.solve_seconds: float = d["solve_seconds"]
        self.report: str = summary

    def to_json(self) -> str:
        """The CLI's ``--json`` object, as text."""
        return self._json
