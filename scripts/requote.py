#!/usr/bin/env python3
"""scripts/requote.py [ROOT]: re-quote the tables that follow `<!-- from PATH -->` markers in
README.md and docs/*.md from the kept outputs they name (tests/docs.rs requires every quoted line
to be a line of PATH). A quoted table none of whose lines changed is left alone. Otherwise the
table of PATH it quotes is found (same first header cell; of those, one with the same header line first,
then the one whose matched rows share the most cells with the quoted ones), its header is taken,
and each quoted row is replaced by that table's row with the same leading cells (the first 4, 3, 2
or 1: the longest that matches exactly one row). Rows with no match are reported as stale and kept; the
exit status is 1 when there are any."""
import glob
import os
import re
import sys

root = sys.argv[1] if len(sys.argv) > 1 else "."
files = [os.path.join(root, "README.md")] + sorted(glob.glob(os.path.join(root, "docs", "*.md")))


def cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def tables(lines):
    out, cur = [], []
    for line in lines:
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def match(row, table):
    """The row of `table` (data rows) with the same leading cells as `row`, or None."""
    q = cells(row)
    for k in (4, 3, 2, 1):
        hits = [t for t in table if cells(t)[:k] == q[:k]]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            return None
    return None


stale = 0
for f in files:
    lines = open(f).read().split("\n")
    out, i, changed = [], 0, 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        i += 1
        m = re.match(r"\s*<!-- from (.*?) -->", line)
        if not m:
            continue
        src_lines = open(os.path.join(root, m.group(1))).read().split("\n")
        block = []
        while i < len(lines) and lines[i].startswith("|"):
            block.append(lines[i])
            i += 1
        srcset = set(src_lines)
        if all(b in srcset for b in block):
            out.extend(block)
            continue
        head = cells(block[0])[0] if block else None
        cands = [t for t in tables(src_lines) if cells(t[0])[0] == head]
        def score(t):
            # the table whose matched rows share the most cells with the quoted ones
            hits = [(r, match(r, t[2:])) for r in block[2:]]
            shared = sum(sum(a == b for a, b in zip(cells(r), cells(h))) for r, h in hits if h)
            return (t[0] == block[0], shared)

        best = max(cands, key=score, default=None)
        if best is None:
            out.extend(block)
            stale += len(block)
            print(f"{f}: no table of {m.group(1)} starts with `{head}`")
            continue
        new = best[:2]
        for r in block[2:]:
            if r in srcset:
                new.append(r)
                continue
            hit = match(r, best[2:])
            if hit is None:
                new.append(r)
                stale += 1
                print(f"{f}: stale, no match in {m.group(1)}:\n  {r}")
            else:
                new.append(hit)
        changed += sum(a != b for a, b in zip(new, block))
        out.extend(new)
    if changed:
        open(f, "w").write("\n".join(out))
        print(f"{f}: {changed} line(s) re-quoted")
sys.exit(1 if stale else 0)
