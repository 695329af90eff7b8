#!/usr/bin/env python3
"""Moves every line link of docs/adding-a-module.md to the line that now holds its snippet.

A link is [`PATH:N`](../PATH#LN) followed by a `snippet`; tests/guide.rs fails when line N
of PATH no longer contains the snippet. This rewrites N to the snippet's first line in PATH
(run it after moving code, then read the guide's step again: the code may have changed too).
A snippet found on more than one line is refused: the link would land on the first of them.
"""
import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GUIDE = os.path.join(ROOT, "docs", "adding-a-module.md")
LINK = re.compile(r"\[`([^`:]+):(\d+)`\]\(\.\./([^#)]+)#L(\d+)\)(\s*)`([^`]+)`")


def fix(m):
    path, snippet = m.group(3), m.group(6)
    with open(os.path.join(ROOT, path)) as f:
        lines = f.read().splitlines()
    n = int(m.group(4))
    holding = sum(snippet in line for line in lines)
    if holding > 1:
        raise SystemExit(f"{path}: `{snippet}` is on {holding} lines; name the line by a longer "
                         "snippet in the guide")
    if n - 1 < len(lines) and snippet in lines[n - 1]:
        return m.group(0)
    found = next((i + 1 for i, l in enumerate(lines) if snippet in l), None)
    if found is None:
        raise SystemExit(f"{path}: `{snippet}` is gone; rewrite that step of the guide")
    print(f"{path}: `{snippet}` {n} -> {found}")
    return f"[`{path}:{found}`](../{path}#L{found}){m.group(5)}`{snippet}`"


with open(GUIDE) as f:
    text = f.read()
text = LINK.sub(fix, text)
with open(GUIDE, "w") as f:
    f.write(text)
