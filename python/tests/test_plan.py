"""``nlls.plan``: the command's plan from arrays or files, the same either way and as the CLI's,
degenerate data named, bad input refused with the CLI's messages."""

import json
import subprocess

import numpy as np
import pytest

import nlls
from conftest import _binary


def test_the_plan_from_arrays_is_the_plan_from_files_and_the_clis(generated, tmp_path):
    csv, cols, rows, truth = generated("sphere", n=60, seed=3)
    candidates = np.random.default_rng(4).normal(size=(300, 3)) * 0.05 + truth["center"]
    path = tmp_path / "candidates.csv"
    np.savetxt(path, candidates, delimiter=",", header="x,y,z", comments="", fmt="%.17g")
    from_arrays = nlls.plan("sphere", rows, candidates=candidates, add=3)
    from_files = nlls.plan("sphere", csv, candidates=path, add=3)
    assert from_arrays.chosen == from_files.chosen
    assert len(from_arrays.chosen) == 3 and all(0 <= c < 300 for c in from_arrays.chosen)
    cli = subprocess.run(
        [str(_binary()), "plan", "sphere", str(csv), "--candidates", str(path),
         "--add", "3", "--json"],
        check=True, capture_output=True, text=True,
    )
    assert json.loads(cli.stdout)["chosen"] == from_arrays.chosen
    # Each addition can only shrink the predicted standard errors.
    before = from_arrays.current_std_errors["radius"]
    after = [p["radius"] for p in from_arrays.predicted_std_errors]
    assert after[0] <= before and all(b <= a for a, b in zip(after, after[1:]))
    assert from_arrays.criterion == "relative A-optimal on center,radius"
    assert "sphere" in from_arrays.report and "PlanResult(chosen=" in repr(from_arrays)
    assert json.loads(from_arrays.to_json())["chosen"] == from_arrays.chosen


def test_a_target_and_until(generated):
    csv, cols, rows, truth = generated("pivot", n=20, seed=5)
    p = nlls.plan("pivot", rows, sample=400, target="h_p", add=2)
    assert p.criterion == "relative A-optimal on h_p" and len(p.chosen) == 2
    assert isinstance(p.chosen[0], dict) and "qw" in p.chosen[0]
    goal = 0.5 * max(p.current_std_errors["h_p"])
    u = nlls.plan("pivot", rows, sample=400, until=f"h_p={goal * 1e3}mm")
    assert max(u.predicted_std_errors[-1]["h_p"]) <= goal


def test_rotations_about_one_axis_are_named_and_fixed():
    rng = np.random.default_rng(6)
    h_p, arm_p = np.array([0.01, 0.02, 0.15]), np.array([0.5, 0.1, 0.3])
    rows = []
    for angle in rng.uniform(-1, 1, 15):
        c, s = np.cos(angle), np.sin(angle)
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        t = arm_p - rz @ h_p + rng.normal(scale=1e-4, size=3)
        rows.append([*t, np.cos(angle / 2), 0, 0, np.sin(angle / 2)])
    with pytest.raises(nlls.SolveError, match="one axis"):
        nlls.fit_pivot(np.array(rows))
    p = nlls.plan("pivot", np.array(rows), sample=200)
    assert len(p.undetermined) == 1 and "h_p z" in p.undetermined[0]
    assert p.current_std_errors is None and p.determined_after == 1
    assert "another axis" in p.fix


def test_bad_input_is_a_value_error_with_the_clis_message(generated):
    csv, cols, rows, truth = generated("sphere", n=60, seed=3)
    with pytest.raises(ValueError, match="unknown kind"):
        nlls.plan("circle", rows, sample=10)
    with pytest.raises(ValueError, match=r"expected shape \(n, 3\)"):
        nlls.plan("sphere", rows[:, :2], sample=10)
    with pytest.raises(ValueError, match="NaN"):
        nlls.plan("sphere", np.full((5, 3), np.nan), sample=10)
    with pytest.raises(ValueError, match="--candidates FILE or --sample N"):
        nlls.plan("sphere", rows)
    with pytest.raises(ValueError, match="unknown|valid"):
        nlls.plan("sphere", rows, sample=10, target="h_p")
