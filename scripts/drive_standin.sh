#!/usr/bin/env bash
# `mpcrl drive` against the TurtleBot3 stand-in from the paper's four starts, beside `mpcrl
# episode` on the model plant with the same settings (the paper protocol's 1.2 s horizon, actuator
# lag 0.05 s, no noise; 30 s, where the protocol's 20 s leaves MPC short of the 2 s in tolerance
# that counts as stabilised), on loopback unicast only (ROS_LOCALHOST_ONLY=1, Cyclone DDS with
# multicast off). Writes OUT/standin.md (one row per controller and start, with `mpcrl report
# compare`'s verdict of the live run against the model plant's) and each run's report sets
# OUT/<run>/live (drive.json and bag.mcap in it) and OUT/<run>/model. About 30 s per run, 12 runs.
# Usage: scripts/drive_standin.sh [OUT]   (needs target/dds-venv with cyclonedds, or DDS_PYTHON;
# TABLE_ONLY=1 writes the table again from the runs in OUT)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/reports/drive-standin}"
py="${DDS_PYTHON:-$root/target/dds-venv/bin/python}"
"$py" -c "import cyclonedds" 2>/dev/null || {
    echo "no Python with cyclonedds at $py: python3 -m venv target/dds-venv && target/dds-venv/bin/pip install cyclonedds" >&2
    exit 1
}
cargo build --release --manifest-path "$root/Cargo.toml" -q
mpcrl="$root/target/release/mpcrl"
export ROS_LOCALHOST_ONLY=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=77
export CYCLONEDDS_URI="<CycloneDDS><Domain Id='any'><General><Interfaces><NetworkInterface address='127.0.0.1'/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex><Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
mkdir -p "$out"
standin=""
if [ "${TABLE_ONLY:-0}" != 1 ]; then
trap '[ -n "$standin" ] && kill "$standin" 2>/dev/null || true' EXIT
for controller in mpc rql sql; do
    for start in "-2,-2,0" "2,-2,1.5707963267948966" "-2,2,-1.5707963267948966" "2,2,3.141592653589793"; do
        name="${controller}_$(echo "$start" | tr ',.-' '__m')"
        flags=(--controller "$controller" --backend sqp --horizon 1.2 --dt 0.1 --duration 30
            --actuator-lag 0.05 "--start=$start")
        "$py" "$root/scripts/turtlebot3_standin.py" "--start=$start" --lag 0.05 --duration 60 &
        standin=$!
        "$mpcrl" drive "${flags[@]}" --out "$out/$name/live" > /dev/null
        kill "$standin" 2>/dev/null || true
        wait "$standin" 2>/dev/null || true
        standin=""
        "$mpcrl" episode "${flags[@]}" --json --out "$out/$name/model" > "$out/$name/model.json"
        "$mpcrl" report compare "$out/$name/model" "$out/$name/live" --cost-tolerance 0.01 \
            | grep '^| 1200 ms' | awk -F'|' '{print $11}' | sed 's/^ *//; s/ *$//' > "$out/$name/compare.txt"
        echo "$controller from $start: done" >&2
    done
done
fi
python3 - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
rows = []
def stab(r):
    t = r["stabilisation_time_s"]
    return "–" if t is None else f"{t:.1f}"
for name in sorted(os.listdir(out)):
    d = os.path.join(out, name)
    if not os.path.isfile(os.path.join(d, "live", "drive.json")):
        continue
    live = json.load(open(os.path.join(d, "live", "drive.json")))
    verdict = open(os.path.join(d, "compare.txt")).read().strip()
    model = json.load(open(os.path.join(d, "model.json")))
    e, r = live["episode"], live["drive"]
    c = e["config"]
    l = r["odom_to_command_s"]
    rows.append(
        f"| {c['controller']} | {c['start']} | {e['accumulated_cost']:.3f} | {model['accumulated_cost']:.3f} "
        f"| {e['accumulated_cost'] / model['accumulated_cost']:.3f} | {e['final_distance']:.3f} | {model['final_distance']:.3f} "
        f"| {stab(e)} | {stab(model)} "
        f"| {1e3 * l[0]:.1f} / {1e3 * l[2]:.1f} | {r['deadline_misses']} | {r['odometry_received']} | {verdict} |"
    )
with open(os.path.join(out, "standin.md"), "w") as f:
    f.write("`mpcrl drive` on the stand-in against `mpcrl episode` on the model plant (sqp, 1.2 s, N = 12, lag 0.05 s, 30 s, no noise); the last column is `mpcrl report compare MODEL LIVE --cost-tolerance 0.01`'s verdict (none: no new failure, cost and shares of stabilised episodes and verified solves within 1 %):\n\n")
    f.write("| controller | start | cost, live | cost, model | live / model | final dist live [m] | model | stab. time live [s] | model | odom→command p50 / p99 [ms] | deadline misses | odometry received | compare |\n")
    f.write("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    f.write("\n".join(rows) + "\n")
print(open(os.path.join(out, "standin.md")).read())
EOF
