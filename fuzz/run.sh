#!/usr/bin/env bash
# Runs every fuzz target for SECONDS (default 600) each, two at a time, from the committed seeds.
# experiment_plan holds each input to a 1 s budget itself (a plan-size bomb is a crash); libFuzzer's
# -timeout and -rss_limit_mb catch hangs and memory bombs in every target.
# Needs cargo-fuzz (`cargo install cargo-fuzz`); RUSTC_BOOTSTRAP lets the stable toolchain take
# the sanitizer flags cargo-fuzz passes. Crashes land in fuzz/artifacts/<target>/.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-600}
export RUSTC_BOOTSTRAP=1
cargo fuzz build -O
run() {
  mkdir -p "corpus/$1"
  cargo fuzz run -O "$1" "corpus/$1" "seeds/$1" -- -max_total_time="$secs" -rss_limit_mb=4096 -timeout=20 \
    > "fuzz-$1.log" 2>&1 && echo "$1: no crash in ${secs} s ($(grep -Eo '#[0-9]+' "fuzz-$1.log" | tail -1) runs)" \
    || { echo "$1: FAILED, see fuzz/fuzz-$1.log"; return 1; }
}
status=0
run problem_file & a=$!; run config_toml & b=$!; wait $a || status=1; wait $b || status=1
run dataset_text & a=$!; run dataset_bag & b=$!; wait $a || status=1; wait $b || status=1
run experiment_plan || status=1
exit $status
