#!/usr/bin/env bash
# A real single-node Slurm in a private directory, for the cluster executor's tests and for
# trying `--executor slurm` on one machine (docs: README "On a cluster").
#
#   scripts/slurm-local.sh start DIR [CPUS]   munged, slurmctld, slurmd; writes DIR/env
#   scripts/slurm-local.sh status DIR         controller and node state
#   scripts/slurm-local.sh stop DIR           cancels jobs, stops the daemons by PID
#
# DIR must be short: Slurm's and munge's Unix sockets live in it and their paths must stay
# under 108 bytes. After `start`, `. DIR/env` sets SLURM_CONF for the clients. CPUS (default:
# this machine's) above the real count declares a bigger node (SlurmdParameters=config_overrides).
# Ports are picked free from SLURM_LOCAL_PORT (default 6817) up.
set -euo pipefail

usage() { echo "usage: $0 start|stop|status DIR [CPUS]" >&2; exit 2; }
[ $# -ge 2 ] || usage
action=$1
mkdir -p "$2"
dir=$(cd "$2" && pwd)
conf=$dir/slurm.conf
socket=$dir/munge/munge.socket

log() { printf 'slurm-local: %s\n' "$*" >&2; }
alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }
port_free() { [ -z "$(ss -ltnH "sport = :$1" 2>/dev/null)" ]; }

wait_for() { # wait_for SECONDS DESCRIPTION COMMAND...
    local limit=$1 what=$2
    shift 2
    local deadline=$((SECONDS + limit))
    until "$@" >/dev/null 2>&1; do
        if [ $SECONDS -ge $deadline ]; then
            log "timed out waiting for $what"
            return 1
        fi
        sleep 0.1
    done
}

node_idle() { [ "$(SLURM_CONF=$conf sinfo -h -N -o %T 2>/dev/null | head -1)" = idle ]; }
ctld_up() { SLURM_CONF=$conf scontrol ping 2>/dev/null | grep -q UP; }

start() {
    local cpus=${1:-$(nproc)}
    if [ ${#socket} -ge 100 ]; then
        log "state directory $dir is too long for Unix sockets (${#socket} bytes); use a short one such as /tmp/sl.XXXX"
        exit 1
    fi
    for tool in munged mungekey slurmctld slurmd sinfo scontrol sbatch; do
        command -v "$tool" >/dev/null || { log "$tool is missing: run scripts/setup.sh"; exit 1; }
    done
    if alive "$dir/slurmctld.pid" && alive "$dir/slurmd.pid" && alive "$dir/munge/munged.pid"; then
        log "already running in $dir"
        return 0
    fi
    mkdir -p "$dir/munge" "$dir/state" "$dir/spool"
    chmod 0755 "$dir" "$dir/munge"
    # Unix sockets need every parent directory searchable.
    local p=$dir
    while [ "$p" != / ]; do chmod o+x "$p" 2>/dev/null || true; p=$(dirname "$p"); done
    [ -f "$dir/munge/munge.key" ] || mungekey --create --keyfile "$dir/munge/munge.key" >/dev/null
    if ! alive "$dir/munge/munged.pid"; then
        munged --socket "$socket" --key-file "$dir/munge/munge.key" \
            --log-file "$dir/munge/munged.log" --pid-file "$dir/munge/munged.pid" \
            --seed-file "$dir/munge/munged.seed"
    fi
    wait_for 10 munged bash -c "munge -n -S '$socket' | unmunge -S '$socket'"

    local base=${SLURM_LOCAL_PORT:-6817} ctld="" slurmd=""
    for ((port = base; port < base + 200; port++)); do
        port_free $port || continue
        if [ -z "$ctld" ]; then ctld=$port; else slurmd=$port; break; fi
    done
    [ -n "$slurmd" ] || { log "no two free ports from $base"; exit 1; }
    local overrides=""
    [ "$cpus" -le "$(nproc)" ] || overrides="SlurmdParameters=config_overrides"
    cat > "$conf" <<EOF
ClusterName=local
SlurmctldHost=localhost(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.txt
SchedulerParameters=batch_sched_delay=0
MinJobAge=4
ReturnToService=2
SlurmctldPort=$ctld
SlurmdPort=$slurmd
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
$overrides
NodeName=localhost CPUs=$cpus RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
    slurmctld -f "$conf"
    wait_for 20 "slurmctld (see $dir/slurmctld.log)" ctld_up
    slurmd -f "$conf" -N localhost
    wait_for 20 "the node to be idle (see $dir/slurmd.log)" node_idle
    echo "export SLURM_CONF=$conf" > "$dir/env"
    log "up in $dir (ports $ctld, $slurmd; $cpus CPUs); . $dir/env"
}

status() {
    [ -f "$conf" ] || { echo "no cluster in $dir"; return 1; }
    SLURM_CONF=$conf scontrol ping
    SLURM_CONF=$conf sinfo -N
}

stop_pid() { # stop_pid PIDFILE NAME
    alive "$1" || return 0
    local pid
    pid=$(cat "$1")
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.1; done
    log "$2 ($pid) did not stop; killing it"
    kill -9 "$pid" 2>/dev/null || true
}

stop() {
    if [ -f "$conf" ] && alive "$dir/slurmctld.pid"; then
        SLURM_CONF=$conf scancel --user="$(id -un)" 2>/dev/null || true
        SLURM_CONF=$conf scontrol shutdown 2>/dev/null || true
    fi
    stop_pid "$dir/slurmd.pid" slurmd
    stop_pid "$dir/slurmctld.pid" slurmctld
    stop_pid "$dir/munge/munged.pid" munged
    rm -f "$dir/env"
}

case $action in
    start) start "${3:-}" ;;
    stop) stop ;;
    status) status ;;
    *) usage ;;
esac
