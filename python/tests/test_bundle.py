"""bundle_adjust from NumPy: the CLI's answer on the same BAL file, the start's error brought
down to the noise, bad indices refused."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nlls

sys.path.insert(0, str(Path(__file__).parent))
from conftest import SHARED  # noqa: E402


@pytest.fixture(scope="module")
def bal_file(tmp_path_factory):
    script = SHARED / "bench" / "make_bal.py"
    if not script.exists():
        pytest.skip(f"{script} is absent (the generator lives in ../shared)")
    out = tmp_path_factory.mktemp("bal")
    subprocess.run([sys.executable, str(script), "--cameras", "49", "--points", "1000",
                    "--seed", "2", "--out", str(out)], check=True, capture_output=True)
    return out / "bal_c49_p1000_s2.txt", json.loads((out / "bal_c49_p1000_s2.json").read_text())


def test_same_as_the_cli(bal_file, cli):
    path, meta = bal_file
    arrays = nlls.read_bal(path)
    r = nlls.bundle_adjust(*arrays)
    assert r.cameras.shape == arrays[0].shape and r.points.shape == arrays[1].shape
    # From the start's 18 px to the noise (make_bal.py's 0.5 px).
    assert r.usable and r.rms_px < 1.0 < r.initial_rms_px
    cli_json = cli("bal", path)
    assert r.rms_px == pytest.approx(cli_json["rms_px"], rel=1e-9)
    assert r.iterations == cli_json["iterations"]
    assert "BundleResult(49 cameras, 1000 points" in repr(r)
    # The cameras moved from their start.
    assert not np.allclose(r.cameras, arrays[0])


def test_bad_bal_input(bal_file):
    path, _ = bal_file
    cams, pts, ci, pi, px = nlls.read_bal(path)
    bad = ci.copy()
    bad[3] = -1
    with pytest.raises(ValueError, match=r"camera_index\[3\] is -1"):
        nlls.bundle_adjust(cams, pts, bad, pi, px)
    bad = pi.copy()
    bad[5] = len(pts)
    with pytest.raises(ValueError, match="point 1000 of 1000"):
        nlls.bundle_adjust(cams, pts, ci, bad, px)
    with pytest.raises(ValueError, match=r"expected \(n_c, 9\)"):
        nlls.bundle_adjust(cams[:, :6], pts, ci, pi, px)
    with pytest.raises(ValueError, match="--jacobian must be analytic or autodiff"):
        nlls.bundle_adjust(cams, pts, ci, pi, px, jacobian="numeric")
