"""fit_pose_graph: a ring of 2-D poses from a g2o file, fitted and written back; bad files
refused; the start and the gauge chosen."""

import numpy as np
import pytest

import nlls


def test_a_pose_graph_from_a_g2o_file(tmp_path):
    """A ring of 2-D poses with one loop closure, written as g2o and fitted."""
    rng = np.random.default_rng(2)
    n, radius = 30, 5.0
    truth = [(radius * np.cos(2 * np.pi * i / n), radius * np.sin(2 * np.pi * i / n), 2 * np.pi * i / n + np.pi / 2)
             for i in range(n)]

    def relative(a, b):
        c, s = np.cos(a[2]), np.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        return (c * dx + s * dy, c * dy - s * dx, b[2] - a[2])

    lines = [f"VERTEX_SE2 {i} {float(x + rng.normal(0, 0.3))!r} {float(y + rng.normal(0, 0.3))!r} {float(t)!r}"
             for i, (x, y, t) in enumerate(truth)]
    pairs = [(i, i + 1) for i in range(n - 1)] + [(n - 1, 0)]
    for a, b in pairs:
        d = relative(truth[a], truth[b])
        m = [float(v) for v in (d[0] + rng.normal(0, 0.01), d[1] + rng.normal(0, 0.01), d[2] + rng.normal(0, 0.002))]
        lines.append(f"EDGE_SE2 {a} {b} {m[0]!r} {m[1]!r} {m[2]!r} 10000 0 0 10000 0 250000")
    path = tmp_path / "ring.g2o"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.g2o"
    res = nlls.fit_pose_graph(path, write_g2o=out)
    assert res.problem == "pose-graph" and res.usable
    assert res.poses.shape == (n, 3)
    assert abs(res.poses[n // 2, 0] - truth[n // 2][0]) < 0.1
    assert res.dof == 3 * (len(pairs) - (n - 1))
    assert len(res.edge_sigmas) == len(pairs)
    assert out.read_text().startswith("VERTEX_SE2 0 ")
    with pytest.raises(ValueError, match="not a pose-graph record"):
        bad = tmp_path / "bad.g2o"
        bad.write_text("VERTEX_XY 0 1 2\n")
        nlls.fit_pose_graph(bad)


def test_the_start_and_the_gauge_are_chosen_and_a_free_one_is_named(tmp_path):
    """A chain of 2-D poses with closures: every start reaches one minimum; no pose held leaves
    3 free directions, a prior on the first none."""
    rng = np.random.default_rng(5)
    n = 60
    truth = [(0.5 * i, np.sin(0.2 * i), 0.1 * i) for i in range(n)]

    def relative(a, b):
        c, s = np.cos(a[2]), np.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        return (c * dx + s * dy, c * dy - s * dx, b[2] - a[2])

    pairs = [(i, i + 1) for i in range(n - 1)] + [(i, i + 7) for i in range(0, n - 7, 5)]
    lines = [f"VERTEX_SE2 {i} 0 0 0" for i in range(n)]
    for a, b in pairs:
        d = relative(truth[a], truth[b])
        m = [float(v) for v in (d[0] + rng.normal(0, 0.01), d[1] + rng.normal(0, 0.01), d[2] + rng.normal(0, 0.002))]
        lines.append(f"EDGE_SE2 {a} {b} {m[0]!r} {m[1]!r} {m[2]!r} 10000 0 0 10000 0 250000")
    path = tmp_path / "chain.g2o"
    path.write_text("\n".join(lines) + "\n")
    chi2 = {}
    for init in ("odometry", "chordal"):
        res = nlls.fit_pose_graph(path, init=init)
        assert res.init == init and res.usable and res.free_directions == 0
        chi2[init] = res.chi2
    assert abs(chi2["odometry"] / chi2["chordal"] - 1) < 1e-6
    free = nlls.fit_pose_graph(path, init="chordal", gauge="free")
    assert free.gauge == "free" and free.free_directions == 3
    assert any("3 direction(s)" in w for w in free.warnings)
    prior = nlls.fit_pose_graph(path, init="chordal", gauge=("prior", 0.001, 0.0001))
    assert prior.gauge.startswith("prior:") and prior.free_directions == 0
    with pytest.raises(ValueError, match="unknown pose-graph start"):
        nlls.fit_pose_graph(path, init="spanning")
    with pytest.raises(ValueError, match="gauge"):
        nlls.fit_pose_graph(path, gauge=("prior", 1.0))

