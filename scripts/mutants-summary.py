#!/usr/bin/env python3
"""Caught rate per file of cargo-mutants runs, as a Markdown table.

Usage: scripts/mutants-summary.py [--whole] RUN [[--whole] RUN ...]

Each RUN is a cargo-mutants output folder (the one holding mutants.out/, or mutants.out itself,
or a copy of its caught.txt, timeout.txt, missed.txt and unviable.txt). Later runs override
earlier ones mutant by mutant, so a rerun of the survivors after new tests updates the first
run's outcomes. Mutants are matched by file, description ("replace * with + in fit_offline")
and their order among the mutants of that description in the file, not by line: new tests move
lines. A rerun must therefore hold every mutant of each description it reruns (cargo-mutants'
-F with the function does that), and replaces all earlier outcomes of those descriptions. A
RUN after --whole reran whole files (after a change to
the code, whose mutants differ): it replaces every earlier outcome of the files it holds.
"caught" counts failed tests and timeouts (the test run was stopped: the mutant changed
behaviour); the rate is caught / viable, viable leaving out the mutants that do not build.
"""

import sys
from pathlib import Path

LISTS = {"caught.txt": "caught", "timeout.txt": "timeout", "missed.txt": "missed", "unviable.txt": "unviable"}


def lists_folder(arg):
    p = Path(arg)
    for cand in (p / "mutants.out", p):
        if all((cand / name).is_file() for name in LISTS):
            return cand
    sys.exit(f"mutants-summary: no {', '.join(LISTS)} in {arg} or {arg}/mutants.out")


def read(arg, into, whole=False):
    folder = lists_folder(arg)
    found = []
    for name, kind in LISTS.items():
        path = folder / name
        try:
            text = path.read_text()
        except OSError as e:
            sys.exit(f"mutants-summary: {path}: {e}")
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            # "src/cost.rs:13:5: replace running_cost -> f64 with 1.0"
            try:
                where, desc = line.split(": ", 1)
                file, row, col = where.rsplit(":", 2)
                pos = (int(row), int(col))
            except ValueError:
                sys.exit(f"mutants-summary: {path}:{n}: not a mutant name: {line!r}")
            found.append(((file, desc), pos, kind))
    found.sort(key=lambda f: (f[0], f[1]))
    if whole:
        files = {key[0] for key, _, _ in found}
        for k in [k for k, v in into.items() if v[0] in files]:
            del into[k]
    # a rerun holds every mutant of each description it reruns: it replaces all their earlier
    # outcomes (a function that lost an expression has fewer mutants of a description)
    held = {key for key, _, _ in found}
    for k in [k for k in into if k[:2] in held]:
        del into[k]
    ordinal = {}
    for key, _, kind in found:
        k = ordinal.get(key, 0)
        ordinal[key] = k + 1
        into[key + (k,)] = (key[0], kind)


def main(args):
    if not args:
        sys.exit(__doc__)
    merged = {}
    whole = False
    for a in args:
        if a == "--whole":
            whole = True
            continue
        read(a, merged, whole)
        whole = False
    if whole:
        sys.exit("mutants-summary: --whole must come before a RUN")
    per_file = {}
    for file, kind in merged.values():
        c = per_file.setdefault(file, dict.fromkeys(LISTS.values(), 0))
        c[kind] += 1
    print("| file | mutants | unviable | viable | caught | of them by timeout | missed | caught rate |")
    print("|---|---|---|---|---|---|---|---|")
    total = dict.fromkeys(LISTS.values(), 0)
    rows = sorted(per_file.items())
    for file, c in rows + [("**all**", None)]:
        if c is None:
            c = total
        else:
            for k in total:
                total[k] += c[k]
        viable = c["caught"] + c["timeout"] + c["missed"]
        caught = c["caught"] + c["timeout"]
        rate = f"{100.0 * caught / viable:.1f} %" if viable else "–"
        name = file if file.startswith("**") else f"`{file}`"
        print(
            f"| {name} | {viable + c['unviable']} | {c['unviable']} | {viable} | {caught} "
            f"| {c['timeout']} | {c['missed']} | {rate} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
