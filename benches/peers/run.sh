#!/usr/bin/env bash
# The benchmark table in one command: IPOPT (CasADi from PyPI, in a virtual environment this
# script makes) and mpcrl's backends on the same oracle problems, measured in one run, then
# `mpcrl bench` with the ratios. The fine-step oracle (the 1.2 s horizon at N = 12 … 120, IPOPT's
# optima and cold times) is written by fine_cases.py into the bench output first; then peers.py
# times CasADi's solvers at their best (IPOPT single and multiple shooting, fatrop, sqpmethod with
# HPIPM and DAQP, alpaqa) on those cases, cold and in closed loop, at each tolerance of a grid, and
# `mpcrl bench --peers` verifies every answer and sets the backends against the best verified peer.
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
"$venv/bin/python" "$here/peers.py" "$root/reports/bench/fine_cases.json" "$root/target/peers/peers.json"
"$root/target/release/mpcrl" bench --cases "$cases" --repeat "$repeat" --ipopt "$root/reports/bench/ipopt.json" \
  --fine "$root/reports/bench/fine_cases.json" --peers "$root/target/peers/peers.json" --out "$root/reports/bench"
