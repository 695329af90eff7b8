#!/usr/bin/env python3
"""How many files outside its own name each registered module of rows (issue 44's figure).

    python3 scripts/module_footprint.py [--max 4] [--verbose]

reads the registry (`problems/src/modules.rs`: `crate::MOD::Type`) and, for each module, lists
the files of the product's code (`src/`, `solvers/src/`, `problems/src/`, `python/src/`,
`python/nlls/`) and, separately, of `tests/`, `benches/` and `scripts/`, that name it: its type
(`Sphere`, `SphereEstimate`, `SphereProblem`), its Rust path (`sphere::`, `mod sphere`), its
command-line name in quotes (`"sphere"`, `"hand-eye-v2"`), its Python function (`fit_sphere`),
its constants (`SPHERE_NAMES`) or its generator (`synth::sphere`). Its own files are
`problems/src/MOD.rs` and the tests named after it (`tests/*MOD*.rs`). Exit 1 when a module is
named in more than --max files of the product's code outside its own.
"""
import argparse
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PRODUCT = ["src", "solvers/src", "problems/src", "python/src", "python/nlls"]
OTHER = ["tests", "benches", "scripts"]


def registry():
    text = open(os.path.join(ROOT, "problems/src/modules.rs")).read()
    body = text[text.index("registry!["):]
    body = body[:body.index("];")]
    return re.findall(r"crate::(\w+)::(\w+)", body)


def cli_name(text, ty):
    """The module's NAME, from its `impl Module for Type`."""
    m = re.search(r"impl Module for " + ty + r"\b.*?const NAME: &'static str = \"([^\"]+)\"", text,
                  re.S)
    return m.group(1) if m else None


def patterns(mod, ty, name):
    words = [rf"\b{ty}(Estimate|Problem|V2Problem)?\b", rf"\b{mod}::", rf"\bmod {mod}\b",
             rf"\bfit_{mod}\b", rf"\b{mod.upper()}_[A-Z]", rf"synth::{mod}\b"]
    if name:
        words.append('"' + re.escape(name) + r'(-v[12])?"')
    return re.compile("|".join(words))


def files(folders):
    for folder in folders:
        for dirpath, _, names in os.walk(os.path.join(ROOT, folder)):
            for n in names:
                if n.endswith((".rs", ".py")):
                    yield os.path.relpath(os.path.join(dirpath, n), ROOT)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max", type=int, default=4)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    worst = 0
    for mod, ty in registry():
        own_file = f"problems/src/{mod}.rs"
        name = cli_name(open(os.path.join(ROOT, own_file)).read(), ty)
        pat = patterns(mod, ty, name)
        own = lambda f: f == own_file or (f.startswith("tests/") and mod in os.path.basename(f))
        found = {}
        for group, folders in (("product", PRODUCT), ("other", OTHER)):
            hits = []
            for f in files(folders):
                if own(f):
                    continue
                lines = [i + 1 for i, l in enumerate(open(os.path.join(ROOT, f), errors="replace"))
                         if pat.search(l)]
                if lines:
                    hits.append((f, lines))
            found[group] = hits
        worst = max(worst, len(found["product"]))
        print(f"{name or mod}: {len(found['product'])} files of the product's code outside its own "
              f"({', '.join(f for f, _ in found['product'])}); tests, benches, scripts: "
              f"{len(found['other'])}")
        if args.verbose:
            for f, lines in found["product"] + found["other"]:
                print(f"    {f}: lines {', '.join(map(str, lines[:12]))}"
                      f"{' …' if len(lines) > 12 else ''}")
    if worst > args.max:
        sys.exit(f"a module is named in {worst} files of the product's code outside its own "
                 f"(at most {args.max})")


if __name__ == "__main__":
    main()
