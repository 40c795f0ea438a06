#!/usr/bin/env bash
# A single-node Slurm cluster on the loopback address, for tests and for trying the README's
# sweep: munge, slurmctld and slurmd, all state under one folder.
#
#   scripts/slurm-local.sh start   # installs slurm-wlm and munge when missing, starts the daemons,
#                                  # waits until the node is idle, prints `export SLURM_CONF=…`
#   scripts/slurm-local.sh stop    # stops exactly the daemons it started (by their pid files)
#   scripts/slurm-local.sh env     # prints `export SLURM_CONF=…`
#
# SLURM_LOCAL_DIR (default /tmp/mpcrl-slurm) holds the configuration, key, sockets, spool, logs
# and pid files. Ports: SLURM_LOCAL_PORT and the next one (default 16817, 16818), on 127.0.0.1.
set -euo pipefail
dir="${SLURM_LOCAL_DIR:-/tmp/mpcrl-slurm}"
port="${SLURM_LOCAL_PORT:-16817}"
conf="$dir/slurm.conf"

log() { echo "slurm-local: $*" >&2; }

install_missing() {
    if command -v slurmctld >/dev/null && command -v slurmd >/dev/null &&
        command -v sbatch >/dev/null && command -v munged >/dev/null; then
        return
    fi
    log "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq slurm-wlm munge >/dev/null
}

alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

start() {
    install_missing
    if alive "$dir/slurmctld.pid"; then
        log "already running ($dir)"
        echo "export SLURM_CONF=$conf"
        return
    fi
    rm -rf "$dir/ctld" "$dir/spool" # no jobs of an earlier cluster
    mkdir -p "$dir"/{ctld,spool,log}
    chmod 700 "$dir"
    [ -f "$dir/munge.key" ] || dd if=/dev/urandom of="$dir/munge.key" bs=1024 count=1 status=none
    chmod 400 "$dir/munge.key"
    munged --force --key-file="$dir/munge.key" --socket="$dir/munge.socket" \
        --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" \
        --seed-file="$dir/munged.seed"
    local cpus mem
    cpus="$(nproc)"
    mem="$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)"
    cat >"$conf" <<CONF
ClusterName=mpcrl-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
AuthInfo=socket=$dir/munge.socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$dir/ctld
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MpiDefault=none
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=5
NodeName=localhost NodeAddr=127.0.0.1 NodeHostname=localhost CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
    export SLURM_CONF="$conf"
    slurmctld -f "$conf"
    slurmd -f "$conf" -N localhost
    # bounded wait until the node takes jobs
    local i
    for i in $(seq 1 60); do
        if sinfo -h -N -o %T 2>/dev/null | grep -qx idle; then
            log "up: 1 node, $cpus CPUs ($dir)"
            echo "export SLURM_CONF=$conf"
            return
        fi
        sleep 0.5
    done
    log "the node did not become idle within 30 s; logs in $dir/log"
    sinfo -N -l >&2 || true
    tail -n 20 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
    stop
    return 1
}

stop() {
    local name f pid i
    # cancel what is still queued or running, so that no job step outlives the cluster
    if alive "$dir/slurmctld.pid" && [ -f "$conf" ]; then
        SLURM_CONF="$conf" scancel --full --user="$(id -un)" 2>/dev/null || true
        for i in $(seq 1 50); do
            [ -z "$(SLURM_CONF="$conf" squeue -h 2>/dev/null)" ] && break
            sleep 0.1
        done
    fi
    for name in slurmd slurmctld munged; do
        f="$dir/$name.pid"
        # only a live process that is still that daemon (pids are reused)
        if alive "$f" && [ "$(cat "/proc/$(cat "$f")/comm" 2>/dev/null)" = "$name" ]; then
            pid="$(cat "$f")"
            kill "$pid" 2>/dev/null || true
            for i in $(seq 1 50); do
                kill -0 "$pid" 2>/dev/null || break
                sleep 0.1
            done
            kill -9 "$pid" 2>/dev/null || true
            log "stopped $name ($pid)"
        fi
        rm -f "$f"
    done
}

case "${1:-}" in
start) start ;;
stop) stop ;;
env) echo "export SLURM_CONF=$conf" ;;
*)
    echo "usage: $0 start|stop|env" >&2
    exit 2
    ;;
esac
