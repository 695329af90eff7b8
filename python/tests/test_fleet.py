"""The fleet example (python/examples/fleet_dask.py) on a LocalCluster of 2 worker processes:
every file's result object comes back, equal bit for bit (the timings aside) to a plain loop's,
and each table row holds its result's values."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

distributed = pytest.importorskip("dask.distributed", reason='pip install "dask[distributed]"')

sys.path.insert(0, str(Path(__file__).parent))
from conftest import ROOT, SHARED  # noqa: E402

spec = importlib.util.spec_from_file_location("fleet_dask", ROOT / "python" / "examples" / "fleet_dask.py")
fleet = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fleet)


@pytest.fixture(scope="module")
def fleet_files(tmp_path_factory):
    script = SHARED / "bench" / "make_datasets.py"
    if not script.exists():
        pytest.skip(f"{script} is absent (the generator lives in ../shared)")
    out = tmp_path_factory.mktemp("fleet")
    for seed in range(1, 9):
        subprocess.run([sys.executable, str(script), "--kind", "hand-eye", "--n", "300",
                        "--seed", str(seed), "--out", str(out)], check=True, capture_output=True)
    return sorted(str(p) for p in out.glob("*.csv"))


def test_the_cluster_returns_the_loops_results(fleet_files):
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        for batch in (None, 1, 3):
            results = fleet.fit_fleet(client, fleet_files, batch)
            assert len(results) == len(fleet_files)
            loop = [fleet.fit_file(p) for p in fleet_files]
            for a, b in zip(results, loop):
                assert isinstance(a, type(b))
                assert fleet.comparable(a) == fleet.comparable(b)
        # Options reach the workers: a robust loss gives the robust fit.
        robust = fleet.fit_fleet(client, fleet_files[:2], loss="huber", f_scale=0.003)
        assert [json.loads(r.to_json())["loss"] for r in robust] == ["huber:0.003"] * 2
    # One table: each row read from its file's result through the shared schema's keys.
    rows = [fleet.row(p, r) for p, r in zip(fleet_files, results)]
    for p, row, r in zip(fleet_files, rows, results):
        assert row["file"] == Path(p).name and row["n"] == 300
        assert row["rms"] == r.rms["value"] and row["outliers"] == len(r.outliers["rows"])
        assert row["h_p"] == json.loads(r.to_json())["estimate"]["h_p"]
    assert all(r["usable"] and r["rms_units"] == "m" for r in rows)
