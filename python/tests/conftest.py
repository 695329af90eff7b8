"""Shared fixtures: generated measurement files and the CLI to compare against."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"


def _binary() -> Path:
    b = Path(os.environ.get("NLLS_BIN", ROOT / "target" / "release" / "nlls"))
    if not b.exists():
        subprocess.run(
            ["cargo", "build", "--release", "--bin", "nlls"], cwd=ROOT, check=True
        )
    return b


@pytest.fixture(scope="session")
def cli():
    """``cli(kind, file, *flags)``: ``nlls fit KIND FILE --json FLAGS`` as a dict."""
    binary = _binary()

    def run(kind, file, *flags):
        out = subprocess.run(
            [str(binary), "fit", kind, str(file), "--json", *flags],
            check=True,
            capture_output=True,
            text=True,
        )
        return json.loads(out.stdout)

    return run


@pytest.fixture(scope="session")
def generated(tmp_path_factory):
    """``generated(kind, n, seed)``: (csv rows as an array with its header, truth dict).

    registration, hand-eye and plane come from ../shared/bench/make_datasets.py (skipped
    when ../shared is absent); sphere and pivot from scripts/make_sphere_pivot.py.
    """
    out = tmp_path_factory.mktemp("data")

    def make(kind, n=500, seed=1, **extra):
        if kind in ("sphere", "pivot"):
            script = ROOT / "scripts" / "make_sphere_pivot.py"
        else:
            script = SHARED / "bench" / "make_datasets.py"
            if not script.exists():
                pytest.skip(f"{script} is absent (the generator lives in ../shared)")
        args = [sys.executable, str(script), "--kind", kind, "--n", str(n), "--seed", str(seed)]
        for k, v in extra.items():
            args += [f"--{k.replace('_', '-')}", str(v)]
        subprocess.run(args + ["--out", str(out)], check=True, capture_output=True)
        stem = f"{kind.replace('-', '_')}_n{n}_s{seed}"
        csv = out / f"{stem}.csv"
        header = csv.read_text().splitlines()[0].split(",")
        rows = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
        truth = json.loads((out / f"{stem}.truth.json").read_text())
        return csv, dict(zip(header, rows.T)), rows, truth

    return make
