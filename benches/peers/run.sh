#!/usr/bin/env bash
# The benchmark table in one command: IPOPT (CasADi from PyPI, in a virtual environment this
# script makes) and mpcrl's backends on the same oracle problems, measured in one run, then
# `mpcrl bench` with the ratios. The fine-step oracle (the 1.2 s horizon at N = 12 … 120, IPOPT's
# optima and cold times) is written by fine_cases.py into the bench output first; then peers.py
# times CasADi's solvers at their best (IPOPT single and multiple shooting, fatrop, sqpmethod with
# HPIPM and DAQP, alpaqa) on those cases: cold at each tolerance of a grid, then in closed loop at
# the tolerance each is held at; `mpcrl bench --peers` verifies every answer and sets the backends
# against the best verified peer. Keep the machine otherwise quiet while it runs (about an hour).
# Usage: benches/peers/run.sh [CASES.json] [REPEAT]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
cases="${1:-$root/../shared/oracle/cases.json}"
repeat="${2:-20}"
venv="$root/target/peers-venv"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c "import casadi" 2>/dev/null || "$venv/bin/pip" install -q "casadi==3.8.2"
mkdir -p "$root/reports/bench"
cargo build --release --manifest-path "$root/Cargo.toml" -q
"$venv/bin/python" "$here/ipopt_cases.py" "$cases" "$repeat" > "$root/reports/bench/ipopt.json"
(cd "$here" && "$venv/bin/python" fine_cases.py "$root/reports/bench/fine_cases.json" 5)
mkdir -p "$root/target/peers"
fine="$root/reports/bench/fine_cases.json"
mpcrl="$root/target/release/mpcrl"
# two passes: the cold solves at every tolerance of the grid, then the closed loops at the one
# tolerance each peer is held at (the loosest whose cold answers the harness verifies)
"$venv/bin/python" "$here/peers.py" "$fine" "$root/target/peers/cold.json" --no-warm --repeat 3
held="$("$mpcrl" bench --fine "$fine" --peers "$root/target/peers/cold.json" --held-tolerances)"
echo "peers held at: $held" >&2
"$venv/bin/python" "$here/peers.py" "$fine" "$root/target/peers/warm.json" --warm-at "$held"
"$mpcrl" bench --cases "$cases" --repeat "$repeat" --ipopt "$root/reports/bench/ipopt.json" \
  --fine "$fine" --peers "$root/target/peers/cold.json,$root/target/peers/warm.json" --out "$root/reports/bench"
