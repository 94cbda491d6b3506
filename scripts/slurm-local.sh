#!/usr/bin/env bash
# A real Slurm on this machine in a private directory, for the cluster executor's tests and for
# trying `--executor slurm` on one machine (docs: README "On a cluster").
#
#   scripts/slurm-local.sh start DIR [CPUS] [NODES]   munged, slurmctld, one slurmd per node
#   scripts/slurm-local.sh status DIR                  controller and node states
#   scripts/slurm-local.sh stop DIR                    cancels jobs, stops the daemons by PID
#
# DIR must be short: Slurm's and munge's Unix sockets live in it and their paths must stay
# under 108 bytes. After `start`, `. DIR/env` sets SLURM_CONF for the clients. CPUS (default:
# this machine's) is per node. NODES > 1 (default 1) starts nodes n1..nN, each its own slurmd
# on its own port (Debian's Slurm is built with multiple-slurmd support); more CPUs in all than
# the machine has needs SlurmdParameters=config_overrides, which is then set. Ports are picked
# free from SLURM_LOCAL_PORT (default 6817) up.
set -euo pipefail

usage() { echo "usage: $0 start|stop|status DIR [CPUS] [NODES]" >&2; exit 2; }
[ $# -ge 2 ] || usage
action=$1
mkdir -p "$2"
dir=$(cd "$2" && pwd)
conf=$dir/slurm.conf
socket=$dir/munge/munge.socket

log() { printf 'slurm-local: %s\n' "$*" >&2; }
alive() { [ -f "$1" ] && kill -0 "$(cat "$1" 2>/dev/null)" 2>/dev/null; }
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

# Every node idle.
nodes_idle() {
    local states
    states=$(SLURM_CONF=$conf sinfo -h -N -o %T 2>/dev/null | sort -u)
    [ "$states" = idle ]
}
ctld_up() { SLURM_CONF=$conf scontrol ping 2>/dev/null | grep -q UP; }
node_names() { if [ "$1" -eq 1 ]; then echo localhost; else seq -f "n%g" 1 "$1"; fi; }

start() {
    local cpus=${1:-$(nproc)} nodes=${2:-1}
    if [ ${#socket} -ge 100 ]; then
        log "state directory $dir is too long for Unix sockets (${#socket} bytes); use a short one such as /tmp/sl.XXXX"
        exit 1
    fi
    for tool in munged mungekey slurmctld slurmd sinfo scontrol sbatch; do
        command -v "$tool" >/dev/null || { log "$tool is missing: run scripts/setup.sh"; exit 1; }
    done
    if alive "$dir/slurmctld.pid" && alive "$dir/munge/munged.pid" && ctld_up; then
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

    # One port for slurmctld, then a run of NODES free ports for the slurmds.
    local base=${SLURM_LOCAL_PORT:-6817} ctld="" slurmd="" port k ok
    for ((port = base; port < base + 400; port++)); do
        port_free $port || continue
        if [ -z "$ctld" ]; then ctld=$port; continue; fi
        ok=1
        for ((k = 0; k < nodes; k++)); do port_free $((port + k)) || { ok=""; break; }; done
        if [ -n "$ok" ]; then slurmd=$port; break; fi
    done
    [ -n "$slurmd" ] || { log "no $((nodes + 1)) free ports from $base"; exit 1; }
    local overrides="" names node_line
    if [ $((cpus * nodes)) -gt "$(nproc)" ]; then overrides="SlurmdParameters=config_overrides"; fi
    if [ "$nodes" -eq 1 ]; then
        names=localhost
        node_line="NodeName=localhost CPUs=$cpus RealMemory=1000 Port=$slurmd State=UNKNOWN"
    else
        names="n[1-$nodes]"
        node_line="NodeName=$names NodeHostname=localhost NodeAddr=127.0.0.1 Port=$slurmd-$((slurmd + nodes - 1)) CPUs=$cpus RealMemory=1000 State=UNKNOWN"
    fi
    cat > "$conf" <<CONF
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
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/%n
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd-%n.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd-%n.log
$overrides
$node_line
PartitionName=debug Nodes=$names Default=YES MaxTime=INFINITE State=UP
CONF
    slurmctld -f "$conf"
    wait_for 20 "slurmctld (see $dir/slurmctld.log)" ctld_up
    local node
    for node in $(node_names "$nodes"); do
        mkdir -p "$dir/spool/$node"
        slurmd -f "$conf" -N "$node"
    done
    wait_for 30 "every node to be idle (see $dir/slurmd-*.log)" nodes_idle
    echo "export SLURM_CONF=$conf" > "$dir/env"
    log "up in $dir (ports $ctld, $slurmd..; $nodes node(s) of $cpus CPUs); . $dir/env"
}

status() {
    [ -f "$conf" ] || { echo "no cluster in $dir"; return 1; }
    SLURM_CONF=$conf scontrol ping
    SLURM_CONF=$conf sinfo -N
}

stop_pid() { # stop_pid PIDFILE NAME
    alive "$1" || return 0
    local pid
    pid=$(cat "$1" 2>/dev/null) || return 0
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
    local pidfile
    for pidfile in "$dir"/slurmd-*.pid; do
        [ -e "$pidfile" ] && stop_pid "$pidfile" slurmd
    done
    stop_pid "$dir/slurmctld.pid" slurmctld
    stop_pid "$dir/munge/munged.pid" munged
    rm -f "$dir/env"
}

case $action in
    start) start "${3:-}" "${4:-1}" ;;
    stop) stop ;;
    status) status ;;
    *) usage ;;
esac
