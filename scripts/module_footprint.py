#!/usr/bin/env python3
"""How many files outside its own name each registered module of rows (issue 44's figure).

    python3 scripts/module_footprint.py [--max 4] [--verbose]

reads the registry (`problems/src/modules.rs`: `crate::MOD::Type`) and, for each module, lists
the files of the product's code (`src/`, `solvers/src/`, `problems/src/`, `python/src/`,
`python/nlls/`) and, separately, of `tests/`, `benches/` and `scripts/`, that name it: its type
(`Sphere`, `SphereEstimate`, `SphereProblem`), its Rust path (`sphere::`, `mod sphere`), its
command-line name in quotes (`"sphere"`, `"hand-eye-v2"`), its Python function (`fit_sphere`),
its constants (`SPHERE_NAMES`) or its generator (`synth::sphere`). Its own files are
`problems/src/MOD.rs` and the tests named after it (`tests/*MOD*.rs`).

Code is what counts: comments, doc comments and Python docstrings are left out (a sentence that
cites a module is not a place that must change with it), and a Rust file's test module (from
`#[cfg(test)]` on) counts with the tests. Aliases kept for one release (the lines from a comment
`// Aliases kept for one release` to the next blank line) are listed apart: they go with the
next release. Exit 1 when a module is named in more than --max files of the product's code
outside its own.
"""
import argparse
import ast
import io
import os
import re
import sys
import tokenize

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


ALIASES = "// Aliases kept for one release"


def rust_code(text):
    """(code, tests, aliases): the lines of a Rust file without comments, split into the code,
    its test module and its one-release aliases (line numbers kept: other lines blanked)."""
    lines = text.split("\n")
    kinds, kind = [], "code"
    for line in lines:
        if kind != "tests" and re.match(r"\s*#\[cfg\(test\)\]", line):
            kind = "tests"
        elif kind == "code" and line.strip().startswith(ALIASES):
            kind = "aliases"
        elif kind == "aliases" and not line.strip():
            kind = "code"
        kinds.append(kind)
    out = {"code": [], "tests": [], "aliases": []}
    in_block = False
    for line, kind in zip(lines, kinds):
        code = ""
        i = 0
        while i < len(line):
            if in_block:
                end = line.find("*/", i)
                if end < 0:
                    i = len(line)
                    break
                in_block, i = False, end + 2
            elif line.startswith("//", i):
                break
            elif line.startswith("/*", i):
                in_block, i = True, i + 2
            elif line[i] == '"':
                j = i + 1
                while j < len(line) and line[j] != '"':
                    j += 2 if line[j] == "\\" else 1
                code += line[i:j + 1]
                i = j + 1
            else:
                code += line[i]
                i += 1
        for k in out:
            out[k].append(code if k == kind else "")
    return out


def python_code(text):
    """The lines of a Python file without comments and docstrings (line numbers kept)."""
    lines = text.split("\n")
    # Docstrings and other bare strings: statements that are a string constant.
    drop = set()
    for node in ast.walk(ast.parse(text)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            drop.update(range(node.lineno, node.end_lineno + 1))
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            r, c = tok.start
            lines[r - 1] = lines[r - 1][:c]
    return {"code": ["" if i + 1 in drop else l for i, l in enumerate(lines)], "tests": [],
            "aliases": []}


def split(path):
    text = open(os.path.join(ROOT, path), errors="replace").read()
    return rust_code(text) if path.endswith(".rs") else python_code(text)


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
        found = {"product": [], "aliases": [], "other": []}
        for group, folders in (("product", PRODUCT), ("other", OTHER)):
            for f in files(folders):
                if own(f):
                    continue
                parts = split(f)
                for kind, lines in parts.items():
                    hit = [i + 1 for i, l in enumerate(lines) if pat.search(l)]
                    if not hit:
                        continue
                    where = group if kind == "code" else ("other" if kind == "tests" else
                                                          "aliases" if group == "product" else
                                                          "other")
                    found[where].append((f, hit))
        worst = max(worst, len(found["product"]))
        print(f"{name or mod}: {len(found['product'])} files of the product's code outside its own "
              f"({', '.join(f for f, _ in found['product'])}); one-release aliases: "
              f"{', '.join(f for f, _ in found['aliases']) or 'none'}; tests, benches, scripts: "
              f"{len({f for f, _ in found['other']})}")
        if args.verbose:
            for f, lines in found["product"] + found["aliases"] + found["other"]:
                print(f"    {f}: lines {', '.join(map(str, lines[:12]))}"
                      f"{' …' if len(lines) > 12 else ''}")
    if worst > args.max:
        sys.exit(f"a module is named in {worst} files of the product's code outside its own "
                 f"(at most {args.max})")


if __name__ == "__main__":
    main()
