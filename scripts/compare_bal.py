#!/usr/bin/env python3
"""nlls against Ceres' bundle adjuster on the same BAL files, interleaved, with ratios.

Needs the Ceres anchor (`shared/anchors/build.sh` builds /tmp/nlls-anchors/cpp/bal_anchor) and a
release build of nlls (`cargo build --release`). Then

    python3 scripts/compare_bal.py [--sizes small,medium,large,plaza,ring4000] [--rounds 3]
                                   [--threads 1,2] [--iterative small,medium,plaza] [--data /tmp/nlls-bal]
                                   [--update BENCHMARKS.md]

generates the sizes of shared/bench/BAL.md with make_bal.py (seed 1) where they are missing
(`plaza`: `--graph plaza --cameras 1000 --points 20000`, the dense camera graph; `ring4000`:
`--cameras 4000 --points 400000`), then for each size runs `--rounds` rounds, each round every
thread count in turn: Ceres with its Schur solvers (CERES_SOLVERS below: the ones that finish in
minutes there; on plaza its direct solvers take 68 and 119 s, on ring4000 ITERATIVE_SCHUR takes
833 s, so they are left out) and `nlls fit bal --json` (its own choice of linear solver), each in
a fresh process under /usr/bin/time for the peak memory. `--iterative SIZES` adds `nlls fit
bal --linear-solver iterative-schur` and Ceres' ITERATIVE_SCHUR on those sizes, one thread, as
rows of their own. It prints one row per size and thread count: median solve times (the solver call:
`solve_s` of Ceres, `solver_seconds` of nlls; building the problem is reported apart), the ratio
to Ceres' fastest (the median over the rounds of each round's ratio, its runs back to back; the
thread speed-ups likewise), iterations, final costs and their relative difference, peak memory, and nlls'
time per observation per iteration. `--update FILE` writes the table into the file between the
`<!-- generated:bal -->` markers.

Targets (issues 12 and 41): final cost <= Ceres' (+1e-6 relative) everywhere; solve time <= 0.5x
Ceres' fastest on small, medium, plaza and ring4000, <= 0.7x on large; 2 threads >= 1.6x one thread
on large; peak memory <= Ceres' on large, plaza and ring4000; time per observation per iteration
flat within 1.5x across sizes.
"""
import argparse
import datetime
import json
import os
import re
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
SIZES = {
    "small": (49, 7776, 4),
    "medium": (250, 50000, 5),
    "large": (1000, 150000, 4.67),
    "plaza": (1000, 20000, None),
    "ring4000": (4000, 400000, 4),
}
CERES_SOLVERS = {
    "small": ["DENSE_SCHUR", "SPARSE_SCHUR"],
    "medium": ["DENSE_SCHUR", "SPARSE_SCHUR"],
    "large": ["SPARSE_SCHUR"],
    "plaza": ["ITERATIVE_SCHUR"],
    "ring4000": ["SPARSE_SCHUR"],
}


def timed(cmd):
    """Runs cmd under /usr/bin/time; returns (stdout, peak resident MB)."""
    p = subprocess.run(["/usr/bin/time", "-f", "%M"] + cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    peak_kb = int(p.stderr.strip().splitlines()[-1])
    return p.stdout, peak_kb / 1024.0


def last_json(text):
    lines = [l for l in text.splitlines() if l.strip().startswith("{")]
    return json.loads(lines[-1])


def stamp(script):
    """(when, commit, command) of a figure: the UTC minute, this tree's short commit and the
    command line that made it, `--python`'s interpreter (the machine's path) named PY."""
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    argv = sys.argv[1:]
    cmd = f"python3 scripts/{script} " + " ".join(
        "PY" if i > 0 and argv[i - 1] == "--python" else a for i, a in enumerate(argv))
    return when, commit, cmd


def write_section(path, section, table):
    """Replaces the text between `<!-- generated:SECTION -->` and `<!-- end:SECTION -->` in
    `path` with `table`."""
    with open(path) as f:
        text = f.read()
    pattern = re.compile(rf"(<!-- generated:{section} -->\n).*?(<!-- end:{section} -->)", re.S)
    if not pattern.search(text):
        sys.exit(f"{path} has no generated:{section} section")
    text = pattern.sub(lambda m: m.group(1) + table + "\n" + m.group(2), text)
    with open(path, "w") as f:
        f.write(text)
    print(f"wrote {path}")


def apex_run(binary, path):
    """apex-solver's own log: (seconds, iterations, initial cost, final cost)."""
    p = subprocess.run([binary, path, "--solver", "explicit"], capture_output=True, text=True)
    text = p.stdout + p.stderr
    grab = lambda key: float(re.search(key + r"\s*([0-9.eE+-]+)", text).group(1))
    return grab("Time:"), int(grab("Iterations:")), grab("Initial cost:"), grab("Final cost:")


def ensure(size, data):
    cams, pts, obs = SIZES[size]
    plaza = obs is None
    path = os.path.join(data, f"bal_{'plaza_' if plaza else ''}c{cams}_p{pts}_s1.txt")
    if not os.path.exists(path):
        os.makedirs(data, exist_ok=True)
        shape = ["--graph", "plaza"] if plaza else ["--obs-per-point", str(obs)]
        subprocess.run(
            [sys.executable, os.path.join(SHARED, "bench", "make_bal.py"), "--cameras", str(cams),
             "--points", str(pts), "--seed", "1", "--out", data] + shape,
            check=True, capture_output=True)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="small,medium,large")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--data", default="/tmp/nlls-bal")
    ap.add_argument("--ceres", default="/tmp/nlls-anchors/cpp/bal_anchor")
    ap.add_argument("--nlls", default=os.path.join(ROOT, "target", "release", "nlls"))
    ap.add_argument("--apex", help="apex-solver's bundle_adjustment binary (cargo install apex-solver "
                    "--version 1.5.0 --bin bundle_adjustment): timed beside on the sizes up to 250 cameras, one thread, --solver explicit")
    ap.add_argument("--iterative", default="",
                    help="sizes on which to add nlls' iterative-schur and Ceres' ITERATIVE_SCHUR, one thread "
                         "(on the rings beyond 250 cameras Ceres' takes many minutes)")
    ap.add_argument("--update", help="write the table into this file's generated:SECTION section")
    ap.add_argument("--section", default="bal", help="the section --update writes (default bal)")
    args = ap.parse_args()
    for tool in (args.ceres, args.nlls):
        if not os.path.exists(tool):
            sys.exit(f"{tool} is missing (shared/anchors/build.sh; cargo build --release)")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    rows = []
    iterative_rows = []
    per_obs_iter = {}
    for size in args.sizes.split(","):
        path = ensure(size, args.data)
        cams = SIZES[size][0]
        ceres_solvers = CERES_SOLVERS[size]
        thread_counts = [int(t) for t in args.threads.split(",")]
        all_runs = {t: {name: [] for name in ceres_solvers + ["nlls"]} for t in thread_counts}
        iterative = {"ITERATIVE_SCHUR": [], "nlls": []}
        # Rounds outermost, thread counts and solvers inside: every ratio compares runs made
        # minutes apart at most, whatever the machine's load does over the sweep.
        for _ in range(args.rounds):
            for threads in thread_counts:
                runs = all_runs[threads]
                for ls in ceres_solvers:
                    out, mb = timed([args.ceres, "--bal", path, "--linear_solver", ls,
                                     "--threads", str(threads)])
                    j = last_json(out)
                    runs[ls].append((j["solve_s"], j["iterations"], j["final_cost"], mb, j))
                out, mb = timed([args.nlls, "fit", "bal", path, "--json", "--threads", str(threads)])
                j = json.loads(out)
                runs["nlls"].append((j["solver_seconds"], j["iterations"], j["final_cost"], mb, j))
            if size in args.iterative.split(","):
                out, mb = timed([args.ceres, "--bal", path, "--linear_solver", "ITERATIVE_SCHUR",
                                 "--threads", "1"])
                j = last_json(out)
                iterative["ITERATIVE_SCHUR"].append((j["solve_s"], j["iterations"], j["final_cost"], mb, j))
                out, mb = timed([args.nlls, "fit", "bal", path, "--json", "--threads", "1",
                                 "--linear-solver", "iterative-schur"])
                j = json.loads(out)
                iterative["nlls"].append((j["solver_seconds"], j["iterations"], j["final_cost"], mb, j))
        if size in args.iterative.split(","):
            c, n = iterative["ITERATIVE_SCHUR"], iterative["nlls"]
            irow = {
                "size": size, "cameras": cams, "observations": n[0][4]["observations"],
                "ceres_s": statistics.median(r[0] for r in c), "nlls_s": statistics.median(r[0] for r in n),
                "ratio": statistics.median(a[0] / b[0] for a, b in zip(n, c)),
                "ceres_iterations": c[0][1], "nlls_iterations": n[0][1],
                "ceres_inner": c[0][4].get("linear_solver_iterations"),
                "nlls_inner": n[0][4].get("linear_solver_iterations"),
                "ceres_cost": c[0][2], "nlls_cost": n[0][2], "cost_rel": (n[0][2] - c[0][2]) / c[0][2],
                "ceres_mb": statistics.median(r[3] for r in c), "nlls_mb": statistics.median(r[3] for r in n),
            }
            iterative_rows.append(irow)
            print(json.dumps(irow), flush=True)
        for threads in thread_counts:
            runs = all_runs[threads]
            if args.apex and threads == 1 and cams <= 250:
                runs["apex"] = [apex_run(args.apex, path) + (0.0, None) for _ in range(args.rounds)]
            med = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
            fastest = min(ceres_solvers, key=lambda k: med[k])
            c = runs[fastest][0]
            n = runs["nlls"][0]
            observations = n[4]["observations"]
            poi = med["nlls"] / (n[1] * observations) * 1e9
            if threads == 1:
                per_obs_iter[size] = poi
            rows.append({
                "size": size, "threads": threads, "cameras": cams, "observations": observations,
                "ceres": fastest, "ceres_s": med[fastest],
                "ceres_all": {k: med[k] for k in ceres_solvers},
                # Each round's nlls run over its Ceres run (made back to back), then their
                # median: a slow spell of the shared machine that spans a pair cancels.
                "nlls_s": med["nlls"],
                "ratio": statistics.median(a[0] / b[0] for a, b in zip(runs["nlls"], runs[fastest])),
                "nlls_round_s": [r[0] for r in runs["nlls"]],
                "nlls_linear_solver": n[4]["linear_solver"],
                "ceres_iterations": c[1], "nlls_iterations": n[1],
                "ceres_cost": c[2], "nlls_cost": n[2], "nlls_initial_cost": n[4]["initial_cost"], "cost_rel": (n[2] - c[2]) / c[2],
                "ceres_mb": statistics.median(r[3] for r in runs[fastest]),
                "nlls_mb": statistics.median(r[3] for r in runs["nlls"]),
                "nlls_build_s": statistics.median(r[4]["timings"]["build_s"] for r in runs["nlls"]),
                "nlls_ns_per_obs_iter": poi,
                "nlls_timings": n[4]["timings"],
                "apex": None if "apex" not in runs else {
                    "solve_s": med["apex"], "iterations": runs["apex"][0][1],
                    "initial_cost": runs["apex"][0][2], "final_cost": runs["apex"][0][3]},
            })
            print(json.dumps(rows[-1]), flush=True)
    lines = [
        f"Measured {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC at commit "
        f"{commit} with `python3 scripts/compare_bal.py --sizes {args.sizes} --rounds {args.rounds} "
        f"--threads {args.threads}{' --iterative ' + args.iterative if args.iterative else ''}` (medians of {args.rounds} interleaved runs, each a fresh process; ratios and speed-ups: medians of the rounds' own).",
        "",
        "| size | threads | Ceres fastest | Ceres s | nlls s | nlls / Ceres | iterations Ceres / nlls "
        "| final cost Ceres | nlls − Ceres (relative) | peak MB Ceres / nlls | nlls ns per obs per iteration |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['size']} ({r['cameras']} cameras, {r['observations']} obs) | {r['threads']} | "
            f"{r['ceres']} | {r['ceres_s']:.3f} | {r['nlls_s']:.3f} | {r['ratio']:.2f} | "
            f"{r['ceres_iterations']} / {r['nlls_iterations']} | {r['ceres_cost']:.6f} | "
            f"{r['cost_rel']:.1e} | {r['ceres_mb']:.0f} / {r['nlls_mb']:.0f} | "
            f"{r['nlls_ns_per_obs_iter']:.0f} |")
    by = {}
    for r in rows:
        by.setdefault(r["size"], []).append(r["nlls_round_s"])
    notes = []
    for size, times in by.items():
        if len(times) == 2:
            # Per round, one thread over two threads (the same round's runs), then the median.
            speedup = statistics.median(a / b for a, b in zip(times[0], times[1]))
            notes.append(f"{size}: 2 threads {speedup:.2f}× one thread")
    if per_obs_iter:
        spread = max(per_obs_iter.values()) / min(per_obs_iter.values())
        notes.append(f"time per observation per iteration, largest / smallest over the sizes: {spread:.2f}")
    lines += ["", "- " + "; ".join(notes) + "." if notes else ""]
    if iterative_rows:
        lines += [
            "",
            "Conjugate gradients on the Schur complement, one thread: `nlls fit bal --linear-solver "
            "iterative-schur` against Ceres' ITERATIVE_SCHUR (SCHUR_JACOBI), the same rounds.",
            "",
            "| size | Ceres s | nlls s | nlls / Ceres | iterations Ceres / nlls | CG steps Ceres / nlls "
            "| final cost Ceres | nlls − Ceres (relative) | peak MB Ceres / nlls |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in iterative_rows:
            lines.append(
                f"| {r['size']} ({r['cameras']} cameras, {r['observations']} obs) | {r['ceres_s']:.3f} | "
                f"{r['nlls_s']:.3f} | {r['ratio']:.2f} | {r['ceres_iterations']} / {r['nlls_iterations']} | "
                f"{r['ceres_inner']} / {r['nlls_inner']} | {r['ceres_cost']:.6f} | {r['cost_rel']:.1e} | "
                f"{r['ceres_mb']:.0f} / {r['nlls_mb']:.0f} |")
    for r in rows:
        if r.get("apex"):
            a = r["apex"]
            lines.append(
                f"- apex-solver 1.5.0 (`bundle_adjustment --solver explicit`, its own reading of the "
                f"file: initial cost {a['initial_cost']:.4g} against {r['nlls_initial_cost']:.4g} in the BAL "
                f"model, so its costs are not comparable) on {r['size']}: {a['solve_s']:.3f} s, "
                f"{a['iterations']} iterations, {a['solve_s'] / r['nlls_s']:.1f}× nlls' time.")
    table = "\n".join(lines)
    print(table)
    if args.update:
        write_section(args.update, args.section, table)


if __name__ == "__main__":
    main()
