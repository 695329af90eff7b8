#!/usr/bin/env python3
"""Fleets on Dask: python/examples/fleet_dask.py's cluster against a plain loop, by wall time.

Needs the Python package installed (`pip install ./python`) and `dask[distributed]`. Then

    python3 scripts/fleet_figures.py [--rounds 5] [--workers 2] [--data /tmp/nlls-fleet]
                                     [--tasks-per-worker K] [--update BENCHMARKS.md]

generates with `../shared/bench/make_datasets.py --kind hand-eye` 100 files of 5 000 poses
and 500 files of 100 poses (seeds 1…; kept in --data), starts a LocalCluster of --workers
processes (one thread each), and times, alternately for --rounds rounds, `fit_fleet` (the
example's batching: about two tasks per worker, or K with --tasks-per-worker), the loop
`for p in files: fit_file(p)` in a plain Python process (as a script without Dask runs it),
each reading its files and building the result objects, and the host's ceiling (the files
split between --workers plain processes run at once). It checks that the cluster and a loop
give the same results bit for bit (the timings aside) and prints the medians and their ratio.
`--update FILE` writes the table between the `<!-- generated:fleet -->` and
`<!-- end:fleet -->` markers.

Target (issue 45): 100 files of 5 000 poses on 2 workers in ≤ 0.6× the loop's wall time.
"""
import argparse
import datetime
import glob
import importlib.util
import os
import statistics
import subprocess
import sys
import time

from compare_bal import write_section

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))

spec = importlib.util.spec_from_file_location(
    "fleet_dask", os.path.join(ROOT, "python", "examples", "fleet_dask.py"))
fleet = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fleet)


def files(data, count, n):
    folder = os.path.join(data, f"n{n}")
    os.makedirs(folder, exist_ok=True)
    for seed in range(1, count + 1):
        if not os.path.exists(os.path.join(folder, f"hand_eye_n{n}_s{seed}.csv")):
            subprocess.run([sys.executable, os.path.join(SHARED, "bench", "make_datasets.py"),
                            "--kind", "hand-eye", "--n", str(n), "--seed", str(seed), "--out",
                            folder], check=True, capture_output=True)
    return sorted(glob.glob(os.path.join(folder, "hand_eye_*.csv")))[:count]


def at_once(shares):
    """Plain processes, one per share of the files, run at once: the slowest one's time
    (measured inside it: the interpreter's start and imports aside)."""
    procs = [subprocess.Popen([sys.executable, __file__, "--share", *share], stdout=subprocess.PIPE,
                              text=True) for share in shares]
    return max(float(p.communicate()[0]) for p in procs)


def measure(client, paths, rounds, workers, batch=None):
    """Medians over alternating rounds: the cluster, the loop (a plain process fitting every
    file in turn, as a script without Dask would) and the host's ceiling (`workers` plain
    processes each fitting its share at once)."""
    cluster_s, loop_s, ceiling_s = [], [], []
    fleet.fit_fleet(client, paths[:4])  # the workers' first fits, outside the clock
    loop = [fleet.fit_file(p) for p in paths]
    for _ in range(rounds):
        t = time.perf_counter()
        on_cluster = fleet.fit_fleet(client, paths, batch)
        cluster_s.append(time.perf_counter() - t)
        if any(fleet.comparable(a) != fleet.comparable(b) for a, b in zip(on_cluster, loop)):
            sys.exit("the cluster's results differ from the loop's")
        del on_cluster
        loop_s.append(at_once([paths]))
        ceiling_s.append(at_once([paths[k::workers] for k in range(workers)]))
    return [statistics.median(v) for v in (cluster_s, loop_s, ceiling_s)]


def share(paths):
    fleet.fit_file(paths[0])
    t = time.perf_counter()
    for p in paths:
        fleet.fit_file(p)
    print(time.perf_counter() - t)


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--share":
        return share(sys.argv[2:])
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--data", default="/tmp/nlls-fleet")
    ap.add_argument("--tasks-per-worker", type=int, help="batch the files into this many tasks per worker")
    ap.add_argument("--update", help="write the table into this Markdown file")
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    sets = [(100, 5000), (500, 100)]
    paths = {s: files(args.data, *s) for s in sets}
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    client = Client(cluster)
    rows = []
    for (count, n), p in paths.items():
        batch = (None if args.tasks_per_worker is None
                 else max(1, -(-len(p) // (args.tasks_per_worker * args.workers))))
        c, loop, top = measure(client, p, args.rounds, args.workers, batch)
        rows.append(f"| {count} | {n} | {loop:.3f} | {c:.3f} | {c / loop:.2f} | {top / loop:.2f} |")
        print(rows[-1], flush=True)
    client.close()
    cluster.close()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    batching = ("the example's batching" if args.tasks_per_worker is None
                else f"{args.tasks_per_worker} tasks per worker")
    flags = "" if args.tasks_per_worker is None else f" --tasks-per-worker {args.tasks_per_worker}"
    text = (f"Measured {datetime.date.today()} at {commit} with `python3 scripts/fleet_figures.py "
            f"--rounds {args.rounds} --workers {args.workers}{flags}`: a LocalCluster of {args.workers} "
            f"worker processes on this 2-core machine, {batching}, medians of the "
            "alternating rounds; every round's results equal the loop's bit for bit (timings "
            "aside). The last column is the host's own ceiling: the same files split between "
            f"{args.workers} plain processes run at once (the slowest one's time over the loop's); "
            "a cluster cannot beat it, and on a shared host it moves with the neighbours' load."
            "\n\n| files | poses each | loop (s) | cluster (s) | cluster / loop | "
            "processes at once / loop |\n|---:|---:|---:|---:|---:|---:|\n" + "\n".join(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, "fleet", text.rstrip("\n"))

if __name__ == "__main__":
    main()
