#!/usr/bin/env python3
"""Criterion benches of this tree against another checkout of the project, run alternately.

    python3 scripts/bench_against.py OLD_TREE [--old-target DIR] [--bench modules ...]
                                     [--rounds 3] [--filter REGEX]

For a change that must not slow anything (a refactor): check the old commit out on its own
(`git worktree add /tmp/old REV`), then run. Each round runs every named bench in the old tree
and then in this one (`cargo bench --bench NAME -- FILTER`, each tree in its own target
directory), so that both see the same state of a shared machine; each benchmark's figure is the
median over the rounds of criterion's median. Prints, per benchmark present in both trees, the
two figures and new / old, and per bench the geometric mean of the ratios.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def medians(target):
    """{criterion id: (median ns, when written)} of the last run of each benchmark under
    `target`."""
    out = {}
    base = os.path.join(target, "criterion")
    for folder, _, files in os.walk(base):
        if os.path.basename(folder) != "new" or "estimates.json" not in files:
            continue
        with open(os.path.join(folder, "benchmark.json")) as f:
            name = json.load(f)["full_id"]
        path = os.path.join(folder, "estimates.json")
        with open(path) as f:
            out[name] = (json.load(f)["median"]["point_estimate"], os.stat(path).st_mtime_ns)
    return out


def run(tree, target, bench, filt):
    """Runs one bench in `tree`; returns {id: median ns} of the benchmarks it ran."""
    before = medians(target)
    words = ["cargo", "bench", "--bench", bench, "--"]
    if filt:
        words.append(filt)
    env = dict(os.environ, CARGO_TARGET_DIR=target)
    p = subprocess.run(words, cwd=tree, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(words)} in {tree} failed:\n{p.stderr[-2000:]}")
    return {k: ns for k, (ns, when) in medians(target).items()
            if k not in before or before[k][1] != when}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("old_tree")
    ap.add_argument("--old-target", default=None,
                    help="target directory of the old tree (default OLD_TREE/target)")
    ap.add_argument("--bench", action="append", default=None,
                    help="a criterion bench of both trees (repeatable; default modules)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--filter", default="", help="criterion's benchmark filter (a regex)")
    args = ap.parse_args()
    benches = args.bench or ["modules"]
    trees = {"old": (args.old_tree, args.old_target or os.path.join(args.old_tree, "target")),
             "new": (ROOT, os.path.join(ROOT, "target"))}
    for tree, target in trees.values():
        for bench in benches:
            subprocess.run(["cargo", "bench", "--no-run", "--bench", bench], cwd=tree,
                           env=dict(os.environ, CARGO_TARGET_DIR=target), check=True,
                           capture_output=True)
    figures = {(b, w): {} for b in benches for w in trees}
    for r in range(args.rounds):
        for bench in benches:
            for which, (tree, target) in trees.items():
                for name, ns in run(tree, target, bench, args.filter).items():
                    figures[(bench, which)].setdefault(name, []).append(ns)
        print(f"round {r + 1} of {args.rounds} done", file=sys.stderr)
    for bench in benches:
        old, new = figures[(bench, "old")], figures[(bench, "new")]
        common = sorted(set(old) & set(new))
        print(f"\n## {bench}: medians of {args.rounds} rounds (criterion medians)\n")
        print("| benchmark | old | new | new / old |")
        print("|---|---:|---:|---:|")
        ratios = []
        for name in common:
            o, n = statistics.median(old[name]), statistics.median(new[name])
            ratios.append(n / o)
            print(f"| {name} | {o / 1e3:.1f} µs | {n / 1e3:.1f} µs | {n / o:.3f} |")
        if ratios:
            gm = math.exp(sum(map(math.log, ratios)) / len(ratios))
            print(f"\n{len(ratios)} benchmarks, geometric mean of new / old {gm:.3f}, "
                  f"range {min(ratios):.3f}–{max(ratios):.3f}")
        for name in sorted(set(old) ^ set(new)):
            print(f"only in {'old' if name in old else 'new'}: {name}")


if __name__ == "__main__":
    main()
