#!/usr/bin/env python3
"""scripts/requote.py [ROOT]: re-quote the tables after `<!-- from PATH -->` markers from the kept outputs: a quoted line no
longer in PATH is replaced by PATH's line with the same key cells (the first `key` cells), and
reported; a line with no such match is reported as stale."""
import sys, glob, re, os
root = sys.argv[1] if len(sys.argv) > 1 else '.'
files = [os.path.join(root, 'README.md')] + sorted(glob.glob(os.path.join(root, 'docs', '*.md')))
def cells(l): return [c.strip() for c in l.strip().strip('|').split('|')]
stale = 0
for f in files:
    lines = open(f).read().split('\n')
    out = []; i = 0; changed = 0
    while i < len(lines):
        l = lines[i]; out.append(l); i += 1
        m = re.match(r'\s*<!-- from (.*?) -->', l)
        if not m: continue
        src = open(os.path.join(root, m.group(1))).read().split('\n')
        srcset = set(src)
        header = None
        while i < len(lines) and lines[i].startswith('|'):
            q = lines[i]; i += 1
            if q in srcset: out.append(q); continue
            best = None
            for key in range(len(cells(q)) - 1, 0, -1):
                cand = [s for s in src if s.startswith('|') and cells(s)[:key] == cells(q)[:key] and len(cells(s)) == len(cells(q))]
                if len(cand) == 1: best = cand[0]; break
                if len(cand) > 1: break
            if best: out.append(best); changed += 1
            else: out.append(q); stale += 1; print(f'{f}: stale, no match in {m.group(1)}:\n  {q}')
    if changed:
        open(f, 'w').write('\n'.join(out)); print(f'{f}: {changed} line(s) re-quoted')
sys.exit(1 if stale else 0)
