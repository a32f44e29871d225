#!/usr/bin/env bash
# Stops the daemons tests/slurm/up.sh started, by the PID files it left in DIR (and nothing else:
# a Slurm or munged that was already running is left alone).
set -uo pipefail
dir=${1:?usage: tests/slurm/down.sh DIR}
for daemon in slurmd slurmctld munged; do
    pidfile="$dir/$daemon.pid"
    [[ -s "$pidfile" ]] || continue
    pid=$(cat "$pidfile")
    if kill -0 "$pid" 2>/dev/null && grep -q "$daemon" "/proc/$pid/comm" 2>/dev/null; then
        kill -TERM "$pid"
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -0 "$pid" 2>/dev/null && kill -KILL "$pid"
    fi
    rm -f "$pidfile"
done
rm -f "$dir/status"
