#!/usr/bin/env python3
"""Hand-eye calibration of a fleet on a Dask cluster: one fit per file, one table of results.

A plant that calibrates hundreds of robots runs many independent fits. Dask's distributed
scheduler (``pip install "dask[distributed]"``) spreads them over worker processes, here or on
a cluster; nlls adds nothing of its own: each task reads files and returns their fits'
result objects, and since every result follows one schema (docs/result.schema.json), their
rows make one table.

    python3 python/examples/fleet_dask.py DIR [--workers 2] [--scheduler ADDRESS]
                                          [--batch K] [--compare] [--csv OUT]

fits every ``*.csv`` of DIR (``nlls fit hand-eye``'s columns, ver.2: h_p estimated) on a
``LocalCluster`` of ``--workers`` processes, or on the running scheduler at ``--scheduler``,
and prints one row per file. Small files are sent ``--batch`` to a task (by default enough
per task for about two tasks per worker), so that the scheduler's overhead per task does
not outweigh the fits, while a worker's second task evens out a slow first one.
``--compare`` also runs the plain loop in this process, checks that both give the same results
bit for bit (the timings aside) and prints both wall times.
"""

import argparse
import glob
import json
import math
import os
import pickle
import sys
import time

import numpy as np

import nlls


def fit_file(path, **options):
    """The ver.2 hand-eye fit of one file (columns tx..qz, cx, cy, cz, optionally sigma)."""
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    sigma = rows[:, 10] if rows.shape[1] > 10 else None
    return nlls.fit_hand_eye(rows[:, :7], rows[:, 7:10], sigma, **options)


def fit_batch(paths, options):
    """The fits of several files, in order, pickled: one task's work.

    A task returns its fits as one ``bytes`` object rather than a list: Dask's messages pack
    a returned list item by item, which for a hundred small fits costs more wall time than
    the pickling (the last task's results then arrive about 15 ms later on 125 files of 100
    poses). The results are rebuilt lazily on first use (``nlls._result``), so unpickling a
    fleet's worth in the gathering process is quick.
    """
    return pickle.dumps([fit_file(p, **options) for p in paths], protocol=pickle.HIGHEST_PROTOCOL)


def batches(paths, size):
    return [paths[i:i + size] for i in range(0, len(paths), size)]


def fit_fleet(client, paths, batch=None, **options):
    """Fits every file on the cluster of ``client``; the results in the order of ``paths``."""
    if batch is None:
        workers = max(1, len(client.scheduler_info()["workers"]))
        batch = max(1, math.ceil(len(paths) / (2 * workers)))
    futures = client.map(fit_batch, batches(list(paths), batch), options=options, pure=False)
    return [r for part in client.gather(futures) for r in pickle.loads(part)]


def comparable(result):
    """The result's JSON without its timings: what must not depend on where it ran."""
    d = json.loads(result.to_json())
    for k in ("timings", "solve_seconds", "load_seconds", "total_seconds"):
        d.pop(k, None)
    return d


def row(path, result):
    """One row of the table: the same keys for every file (the result schema's)."""
    d = json.loads(result.to_json())
    e, se = d["estimate"], d["std_errors"] or {}
    return {
        "file": os.path.basename(path),
        "usable": d["usable"],
        "n": d["n"],
        "rms": d["rms"]["value"],
        "rms_units": d["rms"]["units"],
        "camera_t": e["c_T_arm"]["t"],
        "camera_q_wxyz": e["c_T_arm"]["q_wxyz"],
        "h_p": e["h_p"],
        "se_translation_m": se.get("translation_m"),
        "se_h_p_m": se.get("h_p_m"),
        "outliers": len(d["outliers"]["rows"]),
        "warnings": len(d["warnings"]),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--batch", type=int, help="files per task [default: about 2 tasks per worker]")
    ap.add_argument("--compare", action="store_true", help="also the plain loop: same bits, wall times")
    ap.add_argument("--csv", help="write the table here")
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    paths = sorted(glob.glob(os.path.join(args.dir, "*.csv")))
    if not paths:
        sys.exit(f"{args.dir}: no .csv files")
    if args.scheduler:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True)
        client = Client(cluster)
    # The workers import nlls and NumPy once, before the clock starts.
    client.run(lambda: __import__("nlls") and None)
    start = time.perf_counter()
    results = fit_fleet(client, paths, args.batch)
    cluster_s = time.perf_counter() - start
    table = [row(p, r) for p, r in zip(paths, results)]
    for r in table:
        print(json.dumps(r))
    print(f"{len(paths)} files on {len(client.scheduler_info()['workers'])} workers: {cluster_s:.3f} s",
          file=sys.stderr)
    if args.compare:
        start = time.perf_counter()
        loop = [fit_file(p) for p in paths]
        loop_s = time.perf_counter() - start
        same = all(comparable(a) == comparable(b) for a, b in zip(results, loop))
        print(f"plain loop: {loop_s:.3f} s; cluster / loop {cluster_s / loop_s:.2f}; "
              f"same results: {same}", file=sys.stderr)
        if not same:
            sys.exit("the cluster's results differ from the loop's")
    if args.csv:
        import csv

        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(table[0]))
            w.writeheader()
            w.writerows(table)
    client.close()


if __name__ == "__main__":
    main()
