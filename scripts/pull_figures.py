#!/usr/bin/env python3
"""The pull warning by Monte Carlo: how often `nlls fit` warns that flagged rows pull its
estimate, and how well the pull it reports predicts the estimate's real shift.

Needs a release build (`cargo build --release`). Then

    python3 scripts/pull_figures.py [--seeds 120] [--n 250,1000] [--update BENCHMARKS.md]

generates plane files with `../shared/bench/make_datasets.py --kind plane` (σ = 1 mm; its
outliers are one-sided: pushed 5–30 cm along the normal) and fits each with
`nlls fit plane FILE --json`:
- `--loss huber:0.002` with 10 % outliers: the share of fits that warn, and the offset's
  predicted shift (`outliers.pull`, in σ of the fit) against its realized error
  `(estimate − truth)/σ`, both averaged over the seeds;
- the same under `--loss soft-l1:0.002`;
- `--loss huber:0.002` on clean files, and `--loss cauchy:0.002` with 10 % outliers: the share
  of fits that warn (should be small: no bias to warn about).
`--update FILE` writes the table between the `<!-- generated:pull -->` and `<!-- end:pull -->` markers.

Targets (issue 45): the warning on ≥ 90 % of the Huber fits with outliers, its predicted shift
within 0.5 σ of the realized one on average; on ≤ 2 % of the clean and the Cauchy fits.
"""
import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile

from compare_bal import write_section

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
BIN = os.path.join(ROOT, "target", "release", "nlls")


def plane_file(out, n, seed, outliers):
    args = ["--kind", "plane", "--n", str(n), "--seed", str(seed)]
    if outliers:
        args += ["--outliers", str(outliers)]
    subprocess.run([sys.executable, os.path.join(SHARED, "bench", "make_datasets.py"), *args,
                    "--out", out], check=True, capture_output=True)
    stem = f"plane_n{n}_s{seed}" + (f"_o{outliers:g}" if outliers else "")
    truth = json.load(open(os.path.join(out, stem + ".truth.json")))
    return os.path.join(out, stem + ".csv"), truth


def fit(path, loss):
    out = subprocess.run([BIN, "fit", "plane", path, "--json", "--loss", loss],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def warns(d):
    return d["outliers"]["pull"] is not None and d["outliers"]["pull"]["max_sigmas"] > d[
        "outliers"]["pull"]["warning_sigmas"] and any("pull the estimate" in w for w in d["warnings"])


def offset_terms(d, truth):
    """The offset's predicted shift and realized error, both in σ of the fit, with the
    estimate's normal turned to the truth's."""
    n = d["estimate"]["normal"]
    sign = 1.0 if sum(a * b for a, b in zip(n, truth["normal"])) > 0 else -1.0
    se = d["std_errors"]["offset_m"]
    realized = (sign * d["estimate"]["offset"] - truth["offset"]) / se
    pull = d["outliers"]["pull"]
    predicted = 0.0 if pull is None else sign * pull["shift_sigmas"][pull["order"].index("offset")]
    return predicted, realized


def run(args, n):
    rows = {}
    with tempfile.TemporaryDirectory() as out:
        cases = [("huber:0.002, 10 % one-sided outliers", "huber:0.002", 0.1),
                 ("soft-l1:0.002, 10 % one-sided outliers", "soft-l1:0.002", 0.1),
                 ("huber:0.002, clean", "huber:0.002", 0.0),
                 ("cauchy:0.002, 10 % one-sided outliers", "cauchy:0.002", 0.1)]
        for name, loss, outliers in cases:
            warned, predicted, realized, gaps = 0, [], [], []
            for seed in range(1, args.seeds + 1):
                path, truth = plane_file(out, n, seed, outliers)
                d = fit(path, loss)
                warned += warns(d)
                p, r = offset_terms(d, truth)
                predicted.append(p)
                realized.append(r)
                gaps.append(abs(p - r))
            k = len(predicted)
            rows[name] = {
                "warned": warned / k,
                "predicted": sum(predicted) / k,
                "realized": sum(realized) / k,
                "gap": abs(sum(predicted) / k - sum(realized) / k),
                "mean_abs_gap": sum(gaps) / k,
            }
            print(f"n = {n}, {name}: warned on {warned}/{k}; offset shift predicted {rows[name]['predicted']:+.3f} σ, "
                  f"realized {rows[name]['realized']:+.3f} σ on average (mean |difference| "
                  f"{rows[name]['mean_abs_gap']:.3f} σ)", flush=True)
    return rows


def table(by_n, args):
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    lines = [f"Measured {datetime.date.today()} at {commit} with `python3 scripts/pull_figures.py "
             f"--seeds {args.seeds} --n {args.n}`: plane files (σ = 1 mm), {args.seeds} seeds "
             "each. The realized error is the estimate's, in its reported σ; the predicted shift "
             "is the pull the fit reports (0 where it reports none); the pull is warned about "
             "beyond 0.5 σ.", "",
             "| rows | case | fits warned | offset shift predicted (mean) | offset error realized (mean) | mean \\|predicted − realized\\| |",
             "|---:|---|---:|---:|---:|---:|"]
    for n, rows in by_n.items():
        for name, r in rows.items():
            lines.append(f"| {n} | {name} | {100 * r['warned']:.1f} % | {r['predicted']:+.3f} σ | "
                         f"{r['realized']:+.3f} σ | {r['mean_abs_gap']:.3f} σ |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=120)
    ap.add_argument("--n", default="250,1000", help="rows per file, comma-separated")
    ap.add_argument("--update", help="write the table into this Markdown file")
    args = ap.parse_args()
    if not os.path.exists(os.path.join(SHARED, "bench", "make_datasets.py")):
        sys.exit(f"{SHARED}/bench/make_datasets.py is absent")
    by_n = {int(n): run(args, int(n)) for n in args.n.split(",")}
    if args.update:
        write_section(args.update, "pull", table(by_n, args).rstrip("\n"))


if __name__ == "__main__":
    main()
