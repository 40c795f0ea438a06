#!/usr/bin/env python3
"""Caught rate per file of cargo-mutants runs, as a Markdown table.

Usage: scripts/mutants-summary.py RUN [RUN ...]

Each RUN is a cargo-mutants output folder (the one holding mutants.out/, or mutants.out itself)
or its outcomes.json. Later runs override earlier ones mutant by mutant, so a rerun of the
survivors after new tests updates the first run's outcomes. Mutants are matched by file,
description ("replace * with + in fit_offline") and their order among the mutants of that
description in the file, not by line: new tests move lines. A rerun must therefore hold every
mutant of each description it reruns (cargo-mutants' -F with the description does that). "caught" counts failed tests and timeouts (the test run was stopped: the mutant
changed behaviour); the rate is caught / viable, viable leaving out the mutants that do not build.
"""

import json
import sys
from collections import OrderedDict
from pathlib import Path

KINDS = {
    "CaughtMutant": "caught",
    "Timeout": "timeout",
    "MissedMutant": "missed",
    "Unviable": "unviable",
}


def outcomes_file(arg):
    p = Path(arg)
    for cand in (p, p / "outcomes.json", p / "mutants.out" / "outcomes.json"):
        if cand.is_file():
            return cand
    sys.exit(f"mutants-summary: no outcomes.json at or under {arg}")


def read(arg, into):
    path = outcomes_file(arg)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        sys.exit(f"mutants-summary: {path}: {e}")
    found = []
    for i, o in enumerate(data.get("outcomes", [])):
        scenario = o.get("scenario")
        if not isinstance(scenario, dict) or "Mutant" not in scenario:
            continue  # the baseline
        m = scenario["Mutant"]
        kind = KINDS.get(o.get("summary"))
        if kind is None:
            sys.exit(f"mutants-summary: {path}: outcome {i}: unknown summary {o.get('summary')!r}")
        # "src/cost.rs:13:5: replace running_cost -> f64 with 1.0": the description follows the
        # position
        desc = m["name"].split(": ", 1)[1]
        start = m["span"]["start"]
        found.append(((m["file"], desc), (start["line"], start["column"]), kind))
    found.sort(key=lambda f: (f[0], f[1]))
    ordinal = {}
    for key, _, kind in found:
        k = ordinal.get(key, 0)
        ordinal[key] = k + 1
        into[key + (k,)] = (key[0], kind)


def main(args):
    if not args:
        sys.exit(__doc__)
    merged = OrderedDict()
    for a in args:
        read(a, merged)
    per_file = OrderedDict()
    for file, kind in merged.values():
        c = per_file.setdefault(file, dict.fromkeys(KINDS.values(), 0))
        c[kind] += 1
    print("| file | mutants | unviable | viable | caught | of them by timeout | missed | caught rate |")
    print("|---|---|---|---|---|---|---|---|")
    total = dict.fromkeys(KINDS.values(), 0)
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
