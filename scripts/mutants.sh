#!/usr/bin/env bash
# Mutation testing with cargo-mutants (kept out of CI: it takes hours on two cores).
# Usage: scripts/mutants.sh [OUT_DIR] [PART ...]   (default target/mutants, every part)
# Installs cargo-mutants when missing, then runs each PART into OUT_DIR/PART:
#   solvers   the SQP backend (solvers/src/sqp/) and the harness's verification (verify.rs);
#   wrappers  the wrapped libraries' backends (lbfgs/, nelder_mead.rs, panoc.rs), the shared
#             backend helpers (backend.rs) and the trace (trace.rs);
#             both judged by the solvers crate's tests (unit tests, tests/conformance.rs,
#             tests/wrappers.rs, tests/helpers.rs);
#   core      the model, costs, critic, the actor problem with its rollout/adjoint and the dual
#             numbers of its Hessian, and the harness's judgement of each solve (src/runner/:
#             the stepper, the outcomes) and its comparisons at equal accuracy (src/accuracy.rs),
#             judged by the unit tests and the tests that check them against independent values
#             (tests/gradient.rs: finite differences and closed forms; tests/oracle.rs: the IPOPT
#             optima; tests/alloc.rs; tests/episode.rs; tests/faults.rs: injected faults);
#   stats     src/stats.rs and its bootstrap, judged by the unit tests and tests/study.rs (an
#             independent two-level bootstrap);
#   plant     src/plant/, judged by the unit tests (an independent RK4 integration of the
#             delayed, lagged unicycle), tests/episode.rs and tests/faults.rs;
#   aggregate src/report/aggregate.rs, judged by the tests that recompute a report's groups from
#             its episode files (tests/experiment.rs, resume.rs, protocols.rs, faults.rs, study.rs);
#   replay    src/replay.rs, judged by the unit tests and tests/replay.rs (real recordings);
#   dataset   the dataset readers (src/dataset/, src/dataset/bag/), judged by the unit tests
#             alone (hand-built CDR messages, zips, SQLite and MCAP files, hand-placed faults;
#             the tests over real recordings and hostile inputs, tests/datasets.rs,
#             dataset_input.rs, sqlite_bags.rs, mcap.rs and hostile.rs, are not needed to
#             reach the rate and would triple the build of each mutant).
# The mpcrl parts build with the `mutants` cargo profile (Cargo.toml: the mutated crate at
# opt-level 1, incremental, its dependencies optimised once), about 15 s a mutant here, and their
# tests read ../shared through MPCRL_SHARED (cargo-mutants works in a copy of the tree, where
# ../shared does not resolve), required (MPCRL_REQUIRE_SHARED=1): a test that skipped would let
# every mutant it should catch survive. Each mutant gets a test timeout (120 s; 20 s for the
# solvers crate, whose tests take about a second). The summaries (caught.txt, missed.txt,
# timeout.txt, unviable.txt, outcomes.json) land in OUT_DIR/PART/mutants.out;
# scripts/mutants-summary.py gives the caught rate per file (`scripts/mutants-summary.py
# OUT_DIR/wrappers`, or several runs: see its usage).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/target/mutants}"
shift || true
parts=("$@")
[ ${#parts[@]} -gt 0 ] || parts=(solvers wrappers core stats plant aggregate replay dataset)
command -v cargo-mutants >/dev/null || cargo install cargo-mutants --locked
cd "$root"
shared="$(cd "$root/../shared" 2>/dev/null && pwd)" || {
  echo "mutants.sh: ../shared (the oracle cases and recordings) is missing beside $root" >&2
  exit 1
}
solvers() { cargo mutants --package mpcrl-solvers --timeout 20 --output "$out/$1" "${@:2}" || true; }
mpcrl() {
  MPCRL_SHARED="$shared" MPCRL_REQUIRE_SHARED=1 cargo mutants --package mpcrl --profile mutants \
    --timeout 120 --output "$out/$1" "${@:2}" || true
}
for part in "${parts[@]}"; do
  mkdir -p "$out/$part"
  case "$part" in
    solvers) solvers solvers --file 'solvers/src/sqp/*.rs' --file solvers/src/verify.rs ;;
    wrappers) solvers wrappers --file 'solvers/src/lbfgs/*.rs' --file solvers/src/nelder_mead.rs \
      --file solvers/src/panoc.rs --file solvers/src/backend.rs --file solvers/src/trace.rs ;;
    core) mpcrl core \
      --file src/model.rs --file src/cost.rs --file 'src/critic/*.rs' --file src/actor.rs --file src/dual.rs \
      --file src/runner/mod.rs --file src/runner/outcome.rs --file src/accuracy.rs \
      -- --lib --test gradient --test oracle --test alloc --test episode --test faults ;;
    stats) mpcrl stats --file src/stats.rs --file src/stats/bootstrap.rs -- --lib --test study ;;
    plant) mpcrl plant --file src/plant/mod.rs -- --lib --test episode --test faults ;;
    aggregate) mpcrl aggregate --file src/report/aggregate.rs \
      -- --lib --test experiment --test resume --test protocols --test faults --test study \
      -- a_run_writes the_report_counts a_small_study learning_chains merged_shards ;;
    replay) mpcrl replay --file src/replay.rs -- --lib --test replay ;;
    dataset) mpcrl dataset --file 'src/dataset/*.rs' --file 'src/dataset/bag/*.rs' -- --lib ;;
    *) echo "mutants.sh: unknown part $part" >&2; exit 1 ;;
  esac
done
for part in "${parts[@]}"; do "$root/scripts/mutants-summary.py" "$out/$part"; done
