#!/usr/bin/env bash
# Regenerates reports/reference/ (the main job's top-level files and every sub-folder but
# bench/, mutants/ and python/) with the commands the docs give (README.md, docs/*.md,
# reports/README.md, experiments/*.toml). Each command runs into target/refs/<name> (removed first:
# a run reuses any episode files it finds there), and only the files the kept folder holds now are
# copied in (never episodes/, steps.csv, manifest.json, locks, setting/point/baseline folders).
# Nothing in reports/reference is touched until every selected run has succeeded.
#
#   scripts/references.sh                    # everything, in order (about 32 min on 2 cores)
#   scripts/references.sh paper calibrated   # a subset (always run in the order below)
#
# names, in run order: predict identify paper calibrated learning rcognita study study-full tune tune-fine
# env: REPO (default: this script's repository), MPCRL (binary, default target/release/mpcrl), JOBS (passes
#      --jobs N to run/study/tune; the docs pass none, so the default = number of cores; the kept
#      runs had jobs = 2 on 2 cores; tune-fine always gets --jobs 1 as documented),
#      CAL_OUT (the calibrated run's --out; the kept summary.md/report.json name
#      target/ref-calibrated/baseline/report.json: set CAL_OUT=target/ref-calibrated to reproduce
#      that text), COPY=0 (run and check only, copy nothing).
# Needs ../shared/datasets/turtlebot3 for predict and identify (passed as that relative path from
# the repository root: the kept predict.csv/identify.csv/plant toml name the recordings so).
# Not regenerated: reports/reference/report.png (a screenshot tests/report_page.rs takes:
#   MPCRL_WRITE_SCREENSHOT=$PWD/reports/reference/report.png cargo test --release --test report_page
# — a cargo command, so left to the caller; after a new main job it is stale).
set -euo pipefail

REPO=${REPO:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$REPO"
MPCRL=${MPCRL:-target/release/mpcrl}
DATA=../shared/datasets/turtlebot3
REFS=target/refs
REF=reports/reference
CAL_OUT=${CAL_OUT:-$REFS/calibrated}
COPY=${COPY:-1}
J=()
[[ -n ${JOBS:-} ]] && J=(--jobs "$JOBS")

ALL=(predict identify paper calibrated learning rcognita study study-full tune tune-fine)
if (($#)); then
    for n in "$@"; do
        [[ " ${ALL[*]} " == *" $n "* ]] || { echo "unknown name: $n (one of: ${ALL[*]})" >&2; exit 2; }
    done
    SEL=()
    for n in "${ALL[@]}"; do [[ " $* " == *" $n "* ]] && SEL+=("$n"); done
else
    SEL=("${ALL[@]}")
fi
selected() { [[ " ${SEL[*]} " == *" $1 "* ]]; }

[[ -x $MPCRL ]] || { echo "no binary at $MPCRL (build it first; this script does not run cargo)" >&2; exit 1; }
if selected predict || selected identify; then
    [[ -d $DATA ]] || { echo "missing $DATA (predict and identify read it)" >&2; exit 1; }
fi
mkdir -p "$REFS/logs"

# step NAME CMD...: runs CMD with its output in target/refs/logs/NAME.log, and times it
step() {
    local name=$1; shift
    echo "== $name: ${*/#$MPCRL/mpcrl}"
    local t0=$SECONDS
    if ! "$@" >"$REFS/logs/$name.log" 2>&1; then
        echo "   FAILED ($((SECONDS - t0)) s); the end of $REFS/logs/$name.log:" >&2
        tail -n 20 "$REFS/logs/$name.log" >&2
        exit 1
    fi
    echo "   $((SECONDS - t0)) s"
}
fresh() { rm -rf -- "$1"; }

# ---------------------------------------------------------------- the runs, in dependency order

if selected predict; then   # docs/datasets.md: 2.5–2.9 s (README: under 3 s)
    fresh "$REFS/predict"
    step predict "$MPCRL" dataset predict "$DATA" --out "$REFS/predict"
fi

if selected identify; then  # README, docs/datasets.md: 15 s; the two --span runs: no time quoted
    fresh "$REFS/identify"
    step identify "$MPCRL" dataset identify "$DATA" --out "$REFS/identify"
    step identify-span-0.1 "$MPCRL" dataset identify "$DATA" --span 0.1 --out "$REFS/identify/span-0.1"
    step identify-span-0.5 "$MPCRL" dataset identify "$DATA" --span 0.5 --out "$REFS/identify/span-0.5"
    # the fragment records the command line it was written by; the kept one (and the source line
    # copied into experiments/calibrated.toml) names --out reports/reference/identify
    sed -i "s#--out $REFS/identify#--out $REF/identify#g" "$REFS"/identify/plant-*.toml
fi

# experiments/calibrated.toml holds the identified plant by hand (tests/identify.rs asserts the two
# agree): a new identification that moved must be pasted into it before the calibrated run.
check_fragment() {
    local frag=$1
    python3 - "$frag" experiments/calibrated.toml <<'EOF'
import sys, tomllib
frag, exp = (tomllib.load(open(p, "rb")) for p in sys.argv[1:3])
bad = [k for k in ("delay_s", "lag_s", "gain") if frag["plant"][k] != exp["plant"][k]]
if frag["noise_std"] != exp["noise_std"]:
    bad.append("noise_std")
if bad:
    sys.exit(f"{sys.argv[1]} and {sys.argv[2]} differ in {', '.join(bad)}: paste the new "
             "fragment into experiments/calibrated.toml first (tests/identify.rs checks them)")
EOF
}
if selected identify; then
    check_fragment "$REFS/identify/plant-turtlebot3-waffle-real.toml"
fi

if selected paper; then     # README: `time mpcrl run --out DIR` 91 s on 2 cores (696 episodes)
    fresh "$REFS/paper"
    step paper "$MPCRL" run "${J[@]}" --out "$REFS/paper"
fi

if selected calibrated; then  # README: 2¼ min (its baseline, the paper protocol, runs inside it)
    if selected identify; then frag="$REFS/identify"; else frag="$REF/identify"; fi
    check_fragment "$frag/plant-turtlebot3-waffle-real.toml"
    fresh "$CAL_OUT"
    # baseline = "paper.toml" (an experiment file, relative to experiments/): run into $CAL_OUT/baseline
    step calibrated "$MPCRL" run --config experiments/calibrated.toml "${J[@]}" --out "$CAL_OUT"
    # tests/identify.rs: the kept calibrated run's baseline claims equal the kept main job's, test
    # for test; so both must come from the same build and paper.toml
    if selected paper; then main="$REFS/paper"; else main="$REF"; fi
    python3 - "$CAL_OUT/report.json" "$main/report.json" <<'EOF'
import json, sys
cal, main = (json.load(open(p)) for p in sys.argv[1:3])
b = cal["baseline"]
assert b["baseline"] == "paper" and b["differs"] == ["actuator_lag", "noise_std", "plant"], b["differs"]
key = lambda r: (r["hypothesis"], r["cell"], tuple(r["horizons_s"]))
rows = {key(r): r["baseline"] for r in b["rows"]}
m = main["claims"]["rows"]
bad = [key(r) for r in m if key(r) not in rows
       or (rows[key(r)]["interval"], rows[key(r)]["corrected"]) != (r["interval"], r["corrected"])]
if len(rows) != len(m) or bad:
    sys.exit(f"the calibrated run's baseline differs from {sys.argv[2]} in {len(bad)} claims "
             f"({len(rows)} vs {len(m)} rows), e.g. {bad[:3]}: rerun the main job with the same build")
EOF
fi

if selected learning; then  # docs/claims.md: 2880 episodes in 35 s
    fresh "$REFS/learning"
    step learning "$MPCRL" run --config experiments/learning.toml "${J[@]}" --out "$REFS/learning"
fi

if selected rcognita; then  # docs/protocol.md: 42 s (30 episodes of 10 000 steps)
    fresh "$REFS/rcognita"
    step rcognita "$MPCRL" run --config experiments/rcognita.toml "${J[@]}" --out "$REFS/rcognita"
fi

if selected study; then     # docs/claims.md, README: 3228 episodes in 52 s
    fresh "$REFS/study"
    step study "$MPCRL" study "${J[@]}" --out "$REFS/study"
fi

if selected study-full; then  # docs/claims.md: 1266 s, 16 080 episodes
    fresh "$REFS/study-full"
    step study-full "$MPCRL" study --full --runs 2 "${J[@]}" --out "$REFS/study-full"
fi

if selected tune; then      # docs/performance.md: 1056 episodes in 122 s
    fresh "$REFS/tune"
    step tune "$MPCRL" tune "${J[@]}" --out "$REFS/tune"
fi

if selected tune-fine; then # no time quoted; the documented command has no --out (it would
    fresh "$REFS/tune-fine" # write reports/tune, the default sweep's folder)
    step tune-fine "$MPCRL" tune --config experiments/fine.toml --horizons 1.2 --pred-steps 0.02,0.01 \
        --jobs 1 --out "$REFS/tune-fine"
fi

[[ $COPY == 1 ]] || { echo "COPY=0: nothing copied; the runs are in $REFS"; exit 0; }

# ---------------------------------------------------------------- the copies

# put SRC DST FILE...: DST gets exactly these files of SRC; prints what SRC holds beside them that
# is not kept. clean DST: a sub-folder is replaced whole (it holds only what the commands write).
# The section runs twice: MODE=check (every file present, nothing touched), then MODE=copy.
put() {
    local src=$1 dst=$2; shift 2
    local f
    if [[ $MODE == check ]]; then
        for f in "$@"; do
            [[ -e $src/$f ]] || { echo "$src/$f missing: nothing in $REF replaced" >&2; exit 1; }
        done
        return
    fi
    mkdir -p "$dst"
    for f in "$@"; do
        if [[ -d $src/$f ]]; then
            rm -rf -- "${dst:?}/$f"
            cp -r -- "$src/$f" "$dst/$f"
        else
            mkdir -p "$(dirname "$dst/$f")"
            cp -- "$src/$f" "$dst/$f"
        fi
    done
    local left
    left=$(cd "$src" && find . -mindepth 1 -maxdepth 1 ! -name episodes ! -name steps.csv \
        ! -name manifest.json ! -name '.mpcrl*.lock' -printf '%P\n' | sort |
        grep -vxF -f <(printf '%s\n' "$@" | cut -d/ -f1) | tr '\n' ' ' || true)
    echo "-> $dst: $*${left:+   (not kept: $left)}"
}
clean() { [[ $MODE == check ]] || rm -rf -- "${1:?}"; }

RUN_KEPT=(report.json summary.md episodes.csv groups.csv report.html)

copies() {
    if selected predict; then
        clean "$REF/predict"
        put "$REFS/predict" "$REF/predict" predict.json predict.csv predict.md predict.svg
    fi
    if selected identify; then
        clean "$REF/identify"
        put "$REFS/identify" "$REF/identify" identify.json identify.csv identify.md identify.svg \
            plant-turtlebot3-waffle-real.toml span-0.1/identify.md span-0.5/identify.md
    fi
    if selected paper; then
        # the top level: only the main job's files; the sub-folders and report.png stay
        put "$REFS/paper" "$REF" "${RUN_KEPT[@]}" figures
    fi
    if selected calibrated; then  # no figures/, report.html, baseline/ (.gitignore leaves them out)
        clean "$REF/calibrated"
        put "$CAL_OUT" "$REF/calibrated" report.json summary.md episodes.csv groups.csv
    fi
    if selected learning; then
        clean "$REF/learning"
        put "$REFS/learning" "$REF/learning" "${RUN_KEPT[@]}" figures
    fi
    if selected rcognita; then    # no figures/: they are inline in report.html
        clean "$REF/rcognita"
        put "$REFS/rcognita" "$REF/rcognita" "${RUN_KEPT[@]}"
    fi
    local s
    for s in study study-full; do  # not the setting folders (<id>/episodes)
        if selected $s; then
            clean "$REF/$s"
            put "$REFS/$s" "$REF/$s" study.json study.md episodes.csv forest.svg report.html
        fi
    done
    for s in tune tune-fine; do    # not the point folders
        if selected $s; then
            clean "$REF/$s"
            put "$REFS/$s" "$REF/$s" tune.json tune.md tune.svg report.html
        fi
    done
}
MODE=check copies
MODE=copy copies
if selected paper; then
    echo "reports/reference/report.png was left as it was: remake it with tests/report_page.rs (see the head)"
fi

echo
git status --short -- "$REF" 2>/dev/null | grep -v -E "^.. $REF/(bench|mutants|python)/" || true
# the quoted tables of README.md and docs/*.md follow (scripts/requote.py); the numbers in their
# prose are the caller's to update
python3 scripts/requote.py . || echo "some quoted lines have no match: update them by hand" >&2
