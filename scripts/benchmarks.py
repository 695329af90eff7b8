#!/usr/bin/env python3
"""Regenerates the generated sections of BENCHMARKS.md.

    python3 scripts/benchmarks.py            # runs `cargo bench --bench blocks`,
                                             # `--bench bundle_adjustment`,
                                             # `--bench hand_eye_poses`, the fit group of
                                             # `--bench modules` and, per module, the
                                             # Jacobian group interleaved with
                                             # `nlls bench jacobians` on the same kind of
                                             # file (3 rounds, medians), then writes
    python3 scripts/benchmarks.py --no-run   # writes from the last criterion results
                                             # (all but the Jacobian section)

Each generated section is replaced between its `<!-- generated:NAME -->` and
`<!-- end:NAME -->` markers and carries the date, the commit and the command.
"""
import argparse
import json
import os
import re
import subprocess
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
POINTS, ITERATIONS = 100, 10  # as in benches/blocks.rs


def median_ns(name, group="multiview"):
    path = os.path.join(ROOT, "target", "criterion", group, name, "new", "estimates.json")
    with open(path) as f:
        return json.load(f)["median"]["point_estimate"]


def blocks_section():
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    views = [10, 20, 100, 1000]
    out = [
        f"Measured {when} at commit {commit} with `cargo bench --bench blocks` (criterion medians).",
        "",
        "4 intrinsics + one pose per view, 100 points a view, each 2-residual block touching 10",
        "unknowns; whole Levenberg-Marquardt solves of 10 iterations (problem built outside the",
        "timed closure), one thread unless said. Per block: the solve's time / (blocks × 10).",
        "",
        "| views | unknowns | analytic ms | ns per block | autodiff ms | ns per block | autodiff / analytic |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    per = {}
    for v in views:
        a, d = median_ns(f"blocks_analytic_{v}"), median_ns(f"blocks_autodiff_{v}")
        blocks = v * POINTS * ITERATIONS
        per[v] = (a / blocks, d / blocks)
        out.append(f"| {v} | {4 + 6 * v} | {a / 1e6:.2f} | {a / blocks:.0f} | {d / 1e6:.2f} | "
                   f"{d / blocks:.0f} | {d / a:.2f} |")
    spread_a = max(p[0] for p in per.values()) / min(p[0] for p in per.values())
    spread_d = max(p[1] for p in per.values()) / min(p[1] for p in per.values())
    dense = median_ns("dense-trait_autodiff_20")
    two = median_ns("blocks_autodiff-2-threads_1000")
    one = median_ns("blocks_autodiff_1000")
    unanalysed_d = median_ns("blocks_autodiff-without-analysis_20")
    unanalysed_a = median_ns("blocks_analytic-without-analysis_20")
    out += [
        "",
        f"- Cost per block, largest / smallest over 10–1000 views: {spread_a:.2f} analytic, "
        f"{spread_d:.2f} autodiff.",
        f"- The same model on the one-block `Problem` trait at 20 views (n = 124, dual numbers "
        f"column by column): {dense / 1e6:.1f} ms, {dense / median_ns('blocks_autodiff_20'):.1f}× "
        f"the block problem's autodiff solve. Both end with the dense analysis (rank, "
        f"conditioning, covariance: an eigendecomposition of the 124 × 124 `JᵀJ`); without it "
        f"(`BlockProblem::set_dense_analysis(false)`) the block problem's solve takes "
        f"{unanalysed_d / 1e6:.2f} ms ({unanalysed_a / 1e6:.2f} ms analytic).",
        f"- 1000 views with dual numbers on 2 threads: {two / 1e6:.0f} ms against "
        f"{one / 1e6:.0f} ms on one, {one / two:.2f}×.",
    ]
    return "\n".join(out)


def bundle_section():
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    out = [
        f"Measured {when} at commit {commit} with `cargo bench --bench bundle_adjustment` "
        "(criterion medians).",
        "",
        "Seeded scenes of `BalProblem::synthetic` (4 observations per point), whole Levenberg-Marquardt",
        "solves of 5 iterations, one thread, the problem built outside the timed closure.",
        "",
        "| cameras / points / observations | analytic, sparse Schur ms | ns per obs per iteration "
        "| autodiff, sparse Schur ms | autodiff / analytic | analytic, dense Schur ms |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for cams, pts in [(49, 7776), (200, 30000)]:
        a = median_ns(f"analytic_sparse-schur_{cams}", "bundle_adjustment")
        d = median_ns(f"autodiff_sparse-schur_{cams}", "bundle_adjustment")
        dense = median_ns(f"analytic_dense-schur_{cams}", "bundle_adjustment")
        obs = 4 * pts
        out.append(f"| {cams} / {pts} / {obs} | {a / 1e6:.1f} | {a / (obs * 5):.0f} | {d / 1e6:.1f} "
                   f"| {d / a:.2f} | {dense / 1e6:.1f} |")
    return "\n".join(out)


def poses_section():
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    out = [
        f"Measured {when} at commit {commit} with `cargo bench --bench hand_eye_poses` "
        "(criterion medians).",
        "",
        "Seeded sets of `HandEyePoses::synthetic` (the generator's default noise), one thread; the",
        "whole fit as `nlls fit hand-eye-poses` runs it (closed-form start, reweighting solves,",
        "covariance), and the closed forms alone.",
        "",
        "| setup | poses | nonlinear fit | Kronecker (shah) alone | Park–Martin alone |",
        "|---|---:|---:|---:|---:|",
    ]
    fmt = lambda ns: f"{ns / 1e3:.1f} µs" if ns < 1e6 else f"{ns / 1e6:.1f} ms"
    for setup in ["eye-to-hand", "eye-in-hand"]:
        for n in [30, 100000]:
            fit = median_ns(f"nonlinear_{setup}_{n}", "hand_eye_poses")
            rest = ["–", "–"]
            if n == 30:
                rest = [fmt(median_ns(f"{m}_{setup}_{n}", "hand_eye_poses")) for m in ("shah", "park")]
            out.append(f"| {setup} | {n} | {fmt(fit)} | {rest[0]} | {rest[1]} |")
    return "\n".join(out)


JACOBIAN_MODULES = ["registration", "hand-eye", "plane", "sphere", "pivot", "hand-eye-poses",
                    "camera", "bal"]
# Per module: the criterion id's module and size, the generator command (after the script),
# and the file it writes. The block problems' benches use seeded scenes of the same size.
SHARED = os.path.join(ROOT, "..", "shared", "bench")
N = 100000
JACOBIAN_FILES = {
    "registration": ("registration", N, [os.path.join(SHARED, "make_datasets.py"), "--kind",
                     "registration", "--n", str(N)], f"registration_n{N}_s1.csv"),
    "hand-eye": ("hand_eye_v2", N, [os.path.join(SHARED, "make_datasets.py"), "--kind",
                 "hand-eye", "--n", str(N)], f"hand_eye_n{N}_s1.csv"),
    "plane": ("plane", N, [os.path.join(SHARED, "make_datasets.py"), "--kind", "plane", "--n",
              str(N)], f"plane_n{N}_s1.csv"),
    "sphere": ("sphere", N, [os.path.join(HERE, "make_sphere_pivot.py"), "--kind", "sphere",
               "--n", str(N)], f"sphere_n{N}_s1.csv"),
    "pivot": ("pivot", N, [os.path.join(HERE, "make_sphere_pivot.py"), "--kind", "pivot", "--n",
              str(N)], f"pivot_n{N}_s1.csv"),
    # The bundled MoveIt poses (no generator): the file itself, and the tool's extra arguments.
    "hand-eye-poses": ("hand_eye_poses", 50, None,
                       os.path.join(ROOT, "data", "real", "moveit_eye_to_hand_poses.csv")),
    "camera": ("camera", 1080, [os.path.join(SHARED, "make_datasets.py"), "--kind", "camera",
               "--views", "20", "--board", "9x6"], "camera_9x6_v20_s1.csv"),
    "bal": ("bal", 31104, [os.path.join(SHARED, "make_bal.py"), "--cameras", "49", "--points",
            "7776"], "bal_c49_p7776_s1.txt"),
}


def median_of(name):
    """A criterion median by the bench_function id (slashes become underscores)."""
    return median_ns(name.replace("/", "_"), "")


# The criterion bench holding each module's `jacobian/` group (the rest are in `modules`).
JACOBIAN_BENCH = {"camera": "camera", "bal": "bundle_adjustment"}
SOURCES = ("analytic", "autodiff", "numeric")


def interleaved_jacobians(rounds):
    """Per module, `rounds` rounds of its criterion `jacobian/` bench and then `nlls bench
    jacobians --json` on a generated file of the same kind and size, back to back, so that the
    shared machine's drift between the two stays out of their ratio. Returns the medians per
    module and source: (criterion ns per block, the tool's ns per block or None, the median of
    the rounds' tool / criterion ratios or None). The ratio pairs each round's two runs, so that
    a slow spell of the machine during one round moves that round's pair together."""
    import statistics
    import tempfile
    binary = os.path.join(ROOT, "target", "release", "nlls")
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for kind in JACOBIAN_MODULES:
            mod, n, cmd, name = JACOBIAN_FILES[kind]
            extra, path = [], None
            if cmd is None:
                path, extra = name, ["--setup", "eye-to-hand"]
            elif os.path.exists(cmd[0]):
                subprocess.run(["python3"] + cmd + ["--seed", "1", "--out", d], check=True,
                               capture_output=True)
                path = os.path.join(d, name)
            crit = {s: [] for s in SOURCES}
            tool = {s: [] for s in SOURCES}
            for _ in range(rounds):
                subprocess.run(["cargo", "bench", "--bench", JACOBIAN_BENCH.get(mod, "modules"),
                                "--", f"^jacobian/{mod}/.*/{n}$"], cwd=ROOT, check=True,
                               capture_output=True)
                for src in SOURCES:
                    crit[src].append(median_of(f"jacobian/{mod}/{src}/{n}") / n)
                if path is None:
                    continue
                r = subprocess.run([binary, "bench", "jacobians", kind, path, "--json"] + extra,
                                   check=True, capture_output=True, text=True)
                for row in json.loads(r.stdout)["sources"]:
                    tool[row["source"]].append(row["ns_per_block"])
            out[kind] = {src: (statistics.median(crit[src]),
                               statistics.median(tool[src]) if tool[src] else None,
                               statistics.median(t / c for t, c in zip(tool[src], crit[src]))
                               if tool[src] else None)
                         for src in SOURCES}
    return out


def jacobians_section(rounds=3):
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows = interleaved_jacobians(rounds)
    out = [
        f"Measured {when} at commit {commit} with `python3 scripts/benchmarks.py --only "
        f"jacobians`: per module, {rounds} rounds of its criterion group (`cargo bench --bench "
        "modules|camera|bundle_adjustment -- jacobian/<module>/`) each followed by `nlls bench "
        "jacobians KIND FILE --json` on a generated file of the same size "
        "(`scripts/make_sphere_pivot.py`, `shared/bench/make_datasets.py`, `make_bal.py`); "
        "medians; the tool / criterion ratio is the median of the rounds' ratios (each round's "
        "two runs back to back). The fits: `cargo bench --bench modules -- fit/`.",
        "",
        "Evaluation only: one residual block's residual and Jacobian, the evaluator built outside",
        "the timed loop. hand-eye is ver.2; hand-eye-poses the bundled MoveIt poses",
        "(`data/real/moveit_eye_to_hand_poses.csv`, eye-to-hand) at Park–Martin's start; camera",
        "is 20 views of a 9 × 6 board at Zhang's start; bal is 49 cameras, 7 776 points.",
        "",
        "| module | blocks | analytic ns/block | autodiff ns/block | numeric ns/block | "
        "autodiff / analytic | `nlls bench jacobians` / criterion (analytic, autodiff, numeric) |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for kind in JACOBIAN_MODULES:
        mod, n, _, _ = JACOBIAN_FILES[kind]
        ns = {src: rows[kind][src][0] for src in SOURCES}
        paired = {src: rows[kind][src][2] for src in SOURCES}
        ratios = "–"
        if all(paired[src] is not None for src in SOURCES):
            ratios = ", ".join(f"{paired[src]:.2f}" for src in SOURCES)
        out.append(f"| {mod} | {n} | {ns['analytic']:.1f} | {ns['autodiff']:.1f} | "
                   f"{ns['numeric']:.1f} | {ns['autodiff'] / ns['analytic']:.2f} | {ratios} |")
    out += [
        "",
        "The sphere and pivot fits (Levenberg-Marquardt from the closed form, with the",
        "covariance and the outlier test) against their closed forms alone:",
        "",
        "| module | rows | closed form | fit | fit / closed form |",
        "|---|---:|---:|---:|---:|",
    ]
    fmt = lambda ns: f"{ns / 1e3:.1f} µs" if ns < 1e6 else f"{ns / 1e6:.2f} ms"
    for kind in ("sphere", "pivot"):
        for n in (1000, 100000):
            c, f = median_of(f"fit/{kind}/closed-form/{n}"), median_of(f"fit/{kind}/lm/{n}")
            out.append(f"| {kind} | {n} | {fmt(c)} | {fmt(f)} | {f / c:.1f} |")
    return "\n".join(out)


def replace(text, name, body):
    pattern = re.compile(rf"(<!-- generated:{name} -->\n).*?(<!-- end:{name} -->)", re.S)
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-run", action="store_true", help="use the last criterion results")
    ap.add_argument("--only", choices=["blocks", "bal-bench", "hand-eye-poses-bench", "jacobians"],
                    help="one section (and its bench)")
    args = ap.parse_args()
    if not args.no_run:
        if args.only in (None, "blocks"):
            subprocess.run(["cargo", "bench", "--bench", "blocks"], cwd=ROOT, check=True)
        if args.only in (None, "bal-bench"):
            subprocess.run(["cargo", "bench", "--bench", "bundle_adjustment"], cwd=ROOT, check=True)
        if args.only in (None, "hand-eye-poses-bench"):
            subprocess.run(["cargo", "bench", "--bench", "hand_eye_poses"], cwd=ROOT, check=True)
        if args.only in (None, "jacobians"):
            # The fits here; the Jacobian groups run interleaved with the tool in the section.
            subprocess.run(["cargo", "bench", "--bench", "modules", "--", "fit/"], cwd=ROOT,
                           check=True)
    path = os.path.join(ROOT, "BENCHMARKS.md")
    with open(path) as f:
        text = f.read()
    if args.only in (None, "blocks"):
        text = replace(text, "blocks", blocks_section())
    if args.only in (None, "bal-bench"):
        text = replace(text, "bal-bench", bundle_section())
    if args.only in (None, "hand-eye-poses-bench"):
        text = replace(text, "hand-eye-poses-bench", poses_section())
    if args.only in (None, "jacobians"):
        if args.no_run:
            print("the jacobians section is measured as it is written: left as it was")
        else:
            text = replace(text, "jacobians", jacobians_section())
    with open(path, "w") as f:
        f.write(text)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
