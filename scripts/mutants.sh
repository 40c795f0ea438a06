#!/usr/bin/env bash
# Mutation testing of the core modules with cargo-mutants (kept out of CI: it takes hours on
# two cores). Usage: scripts/mutants.sh [OUT_DIR]   (default target/mutants)
# Installs cargo-mutants when missing, then runs, per crate, the mutants of
#   solvers: the SQP backend (solvers/src/sqp/) and the harness's verification (verify.rs),
#            each judged by the solvers crate's tests (unit tests and tests/conformance.rs);
#   mpcrl:   the model, costs, critic, the actor problem with its rollout/adjoint and the dual
#            numbers of its Hessian, judged by the unit tests and the tests that check them
#            against independent values (tests/gradient.rs: finite differences and closed forms;
#            tests/oracle.rs: the IPOPT optima; tests/alloc.rs; tests/episode.rs).
# Each mutant gets a test timeout of 120 s. The summaries (caught.txt, missed.txt, timeout.txt,
# unviable.txt, outcomes.json) land in OUT_DIR/<crate>/mutants.out; scripts/mutants-summary.py
# (or reading the counts in outcomes.json) gives the caught rate.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/target/mutants}"
command -v cargo-mutants >/dev/null || cargo install cargo-mutants --locked
mkdir -p "$out/solvers" "$out/mpcrl"
cd "$root"
cargo mutants --package mpcrl-solvers \
  --file 'solvers/src/sqp/*.rs' --file solvers/src/verify.rs \
  --timeout 120 --output "$out/solvers" || true
cargo mutants --package mpcrl \
  --file src/model.rs --file src/cost.rs --file src/critic.rs --file src/actor.rs --file src/dual.rs \
  --timeout 120 --output "$out/mpcrl" \
  -- --lib --test gradient --test oracle --test alloc --test episode || true
