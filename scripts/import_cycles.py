#!/usr/bin/env python3
"""Import cycles between the files of each crate: which files reach each other through `use`.

    python3 scripts/import_cycles.py            # every cycle, with the lines that close it
    python3 scripts/import_cycles.py --check    # CI: the same, and exit 1 if there is one

A file depends on another when it names an item defined there: a `use` line, or a path in
the code (`crate::blocks::Linearization`, `super::fit::Outcome`). Paths through re-exports
(`pub use error::EvalError` in lib.rs) are followed to the file that defines the item, so
that `use crate::EvalError` depends on error.rs, not on lib.rs. Test modules (from a
`#[cfg(test)]` line on) are left out: they are not part of the layering. Cross-crate paths
are not edges (Cargo forbids cycles between crates).

The crates: solvers/src, problems/src, src (the `nlls` library and binary; `nlls::` is the
crate itself there) and python/src.

`solvers/src` is also cut into layers, one folder each (LAYERS, bottom to top): a file may
use only files of its own layer or of those below it. A use that points up is reported with
its line, as a cycle is, and fails `--check`. lib.rs, the crate's face, is in no layer.
"""
import argparse
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
CRATES = [("solvers/src", "lib.rs", ()), ("problems/src", "lib.rs", ()),
          ("src", "lib.rs", ("nlls",)), ("python/src", "lib.rs", ())]


def strip(text):
    """The code without comments and string literals (keeping line breaks), cut at the
    first `#[cfg(test)]`."""
    cut = re.search(r"^\s*#\[cfg\(test\)\]", text, re.M)
    if cut:
        text = text[:cut.start()]
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == '"' or (c == "r" and re.match(r'r#*"', text[i:i + 10]) and not text[i - 1].isalnum()):
            m = re.match(r'r(#*)"', text[i:]) if c == "r" else None
            if m:
                end = '"' + m.group(1)
                j = text.find(end, i + len(m.group(0)))
                j = n if j < 0 else j + len(end)
            else:
                j = i + 1
                while j < n and text[j] != '"':
                    j += 2 if text[j] == "\\" else 1
                j += 1
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4]):
            j = i + len(re.match(r"'(\\.|[^\\'])'", text[i:i + 4]).group(0))
            out.append("' '")
            i = j
        else:
            out.append(c)
            i += 1
    return "".join(out)


class Crate:
    def __init__(self, src, root_file, self_names):
        self.src = os.path.join(ROOT, src)
        self.self_names = self_names
        self.files = {}  # module path (tuple) -> file (relative to ROOT)
        for dirpath, _, names in os.walk(self.src):
            for name in names:
                if not name.endswith(".rs"):
                    continue
                rel = os.path.relpath(os.path.join(dirpath, name), self.src)
                parts = rel[:-3].split(os.sep)
                if parts[-1] == "mod" or rel == root_file:
                    parts = parts[:-1]
                if rel == "main.rs":
                    continue
                self.files[tuple(p for p in parts if p)] = os.path.join(src, rel)
        self.code = {m: strip(open(os.path.join(ROOT, f)).read()) for m, f in self.files.items()}
        self.reexports = {m: self.parse_reexports(m) for m in self.files}

    def children(self, module):
        return {m[-1] for m in self.files if len(m) == len(module) + 1 and m[:-1] == module}

    def parse_reexports(self, module):
        """name -> path (absolute segments) of each `pub use` of the module; '*' -> globs."""
        out = {"*": []}
        for m in re.finditer(r"\bpub(?:\([^)]*\))?\s+use\s+([^;]+);", self.code[module]):
            for path in expand(m.group(1)):
                absolute = self.absolute(module, path)
                if absolute is None:
                    continue
                if absolute[-1] == "*":
                    out["*"].append(absolute[:-1])
                else:
                    out[path[-1]] = absolute
        return out

    def absolute(self, module, path):
        """`path` (segments, as written in `module`) from the crate root; None if external."""
        head = path[0]
        if head == "crate" or head in self.self_names:
            return tuple(path[1:])
        if head == "self":
            return module + tuple(path[1:])
        if head == "super":
            m = module
            while path and path[0] == "super":
                m, path = m[:-1], path[1:]
            return m + tuple(path)
        if head in self.children(module):
            return module + tuple(path)
        return None

    def resolve(self, path, depth=0):
        """The module that defines the item at absolute `path`, or None."""
        if depth > 20:
            return None
        k = 0
        while k < len(path) and path[:k + 1] in self.files:
            k += 1
        module = path[:k]
        if module not in self.files:
            return None
        rest = path[k:]
        if not rest:
            return module
        name = rest[0]
        target = self.reexports[module].get(name)
        if target is not None and target != path[:k + 1]:
            r = self.resolve(tuple(target) + tuple(rest[1:]), depth + 1)
            if r is not None:
                return r
        for glob in self.reexports[module]["*"]:
            r = self.resolve(tuple(glob) + tuple(rest), depth + 1)
            if r is not None and r != module:
                return r
        return module

    def edges(self):
        """(from module, to module) -> [(line number, line text)]."""
        out = {}
        for module, code in self.code.items():
            lines = code.split("\n")
            raw = open(os.path.join(ROOT, self.files[module])).read().split("\n")
            for m in re.finditer(r"(\bpub(?:\([^)]*\))?\s+)?\buse\s+([^;]+);", code):
                line = code.count("\n", 0, m.start())
                if m.group(1):
                    # A re-export is the module's face, not its dependency: a path through
                    # it is followed to the file that defines the item.
                    continue
                for path in expand(m.group(2)):
                    self.add(out, module, path, line, raw)
            for m in re.finditer(r"(?<![\w:])((?:crate|super|self|nlls)(?:::\w+)+)", code):
                line = code.count("\n", 0, m.start())
                if re.match(r"\s*(pub(\([^)]*\))?\s+)?use\b", lines[line]):
                    continue
                self.add(out, module, m.group(1).split("::"), line, raw)
        return out

    def add(self, out, module, path, line, raw):
        if path[0] == "nlls" and "nlls" not in self.self_names:
            return
        absolute = self.absolute(module, path)
        if absolute is None:
            return
        target = self.resolve(tuple(p for p in absolute if p != "*"))
        if target is None or target == module:
            return
        lines = out.setdefault((module, target), [])
        if (line + 1, raw[line].strip()) not in lines:
            lines.append((line + 1, raw[line].strip()))


def expand(tree):
    """The paths of a `use` tree: `crate::{a::B, c as d}` -> [[crate, a, B], [crate, c]]
    (a rename names the same item)."""
    tree = re.sub(r"\s+as\s+\w+", "", tree)
    tree = re.sub(r"\s+", "", tree)
    tree = re.sub(r"^::", "", tree)

    def walk(prefix, t):
        if "{" not in t:
            segs = t.split("::") if t else []
            if segs and segs[-1] == "self":
                segs = segs[:-1]
            return [prefix + segs] if prefix + segs else []
        i = t.index("{")
        head = [s for s in t[:i].split("::") if s]
        inner = t[i + 1:t.rindex("}")]
        parts, depth, cur = [], 0, ""
        for ch in inner:
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
                continue
            depth += ch == "{"
            depth -= ch == "}"
            cur += ch
        parts.append(cur)
        out = []
        for p in parts:
            if p == "self":
                out.append(prefix + head)
            elif p:
                out.extend(walk(prefix + head, p))
        return out

    return walk([], tree)


def cycles(crate):
    """Strongly connected components of more than one file, with their internal edges."""
    edges = crate.edges()
    graph = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    sys.setrecursionlimit(10000)
    for v in list(crate.files):
        if v not in index:
            strong(v)
    result = []
    for comp in out:
        files = sorted(crate.files[m] for m in comp)
        inside = {(a, b): lines for (a, b), lines in edges.items() if a in comp and b in comp}
        result.append((files, inside))
    return result


# The folders of solvers/src, bottom to top (docs/architecture.md says what each holds).
LAYERS = {"solvers/src": ["core", "blocks", "eval", "linalg", "analysis", "check", "solve"]}


def upward_uses(crate, src):
    """Uses from a file of one layer to a file of a layer above it, [(from, to, lines)], and
    the files in no layer (lib.rs aside)."""
    order = {name: k for k, name in enumerate(LAYERS.get(src, []))}
    if not order:
        return [], []
    outside = sorted(crate.files[m] for m in crate.files if m and m[0] not in order)
    up = [(a, b, lines) for (a, b), lines in sorted(crate.edges().items())
          if a and b and a[0] in order and b[0] in order and order[b[0]] > order[a[0]]]
    return up, outside


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    found = 0
    for src, root, names in CRATES:
        if not os.path.isdir(os.path.join(ROOT, src)):
            continue
        crate = Crate(src, root, names)
        for files, inside in cycles(crate):
            found += 1
            print(f"import cycle of {len(files)} files: {' '.join(files)}")
            for (a, b), lines in sorted(inside.items()):
                for n, text in lines[:3]:
                    print(f"    {crate.files[a]}:{n} -> {crate.files[b]}: {text}")
        up, outside = upward_uses(crate, src)
        for f in outside:
            found += 1
            print(f"a file in no layer of {src} ({', '.join(LAYERS[src])}): {f}")
        for a, b, lines in up:
            found += 1
            print(f"use against the layers: {crate.files[a]} ({a[0]}) -> {crate.files[b]} ({b[0]})")
            for n, text in lines[:3]:
                print(f"    {crate.files[a]}:{n}: {text}")
    if not found:
        print("no import cycles, no use against the layers")
    elif args.check:
        sys.exit(1)


if __name__ == "__main__":
    main()
