#!/usr/bin/env bash
# Brings up a single-node Slurm on this machine for lierl's Slurm tests (issue 8), if one is not
# already answering and the machine allows it.
#
#   tests/slurm/up.sh DIR     writes DIR/slurm.conf and starts what is missing: munged (as the
#                             munge user), slurmctld and slurmd (as root), each with its PID file
#                             in DIR; installs Debian's slurmctld, slurmd, slurm-client and munge
#                             with apt first if they are missing (root only).
#   tests/slurm/down.sh DIR   stops only the daemons this script started, by the PIDs in DIR.
#
# It ends by writing DIR/status: "ready" (export SLURM_CONF=DIR/slurm.conf to use this Slurm),
# or "unavailable: <why>" where the machine does not allow it (not root, no apt): the Slurm tests
# then say they are skipped and why. Where it could start Slurm but the start fails, it exits
# non-zero, so `make test` fails instead of skipping.
#
# The cluster is one node with the machine's CPUs, select/cons_tres with CR_Core (cores are
# allocated per job), task/affinity (each job is pinned to its cores), no accounting, and ports
# 16817/16818 so it cannot collide with a real Slurm's 6817/6818.
set -euo pipefail

dir=${1:?usage: tests/slurm/up.sh DIR}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
status="$dir/status"

unavailable() {
    echo "unavailable: $*" > "$status"
    echo "slurm: unavailable: $*" >&2
    exit 0
}

export SLURM_CONF="$dir/slurm.conf"
if [[ -f "$SLURM_CONF" ]] && timeout 10 sinfo --noheader >/dev/null 2>&1 && grep -q '^PartitionName=scale' "$SLURM_CONF"; then
    echo ready > "$status"
    echo "slurm: already running ($SLURM_CONF)" >&2
    exit 0
fi

missing=()
for tool in slurmctld slurmd sbatch munged; do
    command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
done
if (( ${#missing[@]} )); then
    [[ $(id -u) -eq 0 ]] || unavailable "Slurm is not installed (${missing[*]} missing) and installing it needs root"
    command -v apt-get >/dev/null 2>&1 || unavailable "Slurm is not installed (${missing[*]} missing) and there is no apt-get"
    echo "slurm: installing slurmctld slurmd slurm-client munge with apt" >&2
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurmctld slurmd slurm-client munge > "$dir/apt.log" 2>&1; then
        # A stale package index: refresh it once and try again.
        DEBIAN_FRONTEND=noninteractive apt-get update -q >> "$dir/apt.log" 2>&1 || true
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurmctld slurmd slurm-client munge >> "$dir/apt.log" 2>&1 \
            || { echo "slurm: apt-get install failed; see $dir/apt.log" >&2; exit 1; }
    fi
fi
[[ $(id -u) -eq 0 ]] || unavailable "starting slurmd needs root (it runs jobs as their users)"

# munge: use a running munged, else start one as the munge user.
if ! (munge -n | unmunge) >/dev/null 2>&1; then
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge
    chmod 0755 /run/munge
    [[ -f /etc/munge/munge.key ]] || { mungekey --create >/dev/null 2>&1 || /usr/sbin/create-munge-key -f; }
    chown munge:munge /etc/munge/munge.key
    rm -f /run/munge/munged.pid
    runuser -u munge -- /usr/sbin/munged
    # munged writes its PID file as the munge user under /run/munge; keep a copy where down.sh looks.
    for _ in $(seq 50); do [[ -s /run/munge/munged.pid ]] && break; sleep 0.1; done
    cp /run/munge/munged.pid "$dir/munged.pid"
    (munge -n | unmunge) >/dev/null 2>&1 || { echo "slurm: munged did not start" >&2; exit 1; }
fi

host=$(hostname -s)
node=$(slurmd -C | head -1)  # "NodeName=vm CPUs=2 Boards=1 ... RealMemory=24105"
mkdir -p "$dir/state" "$dir/spool"
cat > "$SLURM_CONF" <<EOF
# Written by lierl's tests/slurm/up.sh: a single-node test cluster.
ClusterName=lierl-test
SlurmctldHost=$host
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/affinity
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=2
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
KillWait=10
MinJobAge=300
$node State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
# For the test at the paper's scale: thousands of fake jobs of a fraction of a second, up to 16
# tasks sharing each core, so that the controller, not the two cores, sets the pace.
PartitionName=scale Nodes=$host Default=NO MaxTime=INFINITE State=UP OverSubscribe=FORCE:16
EOF
# `slurmd -C` prints an UpTime line too; the node line is its first.

/usr/sbin/slurmctld -c -f "$SLURM_CONF"  # -c: no jobs left over from an earlier run
/usr/sbin/slurmd -f "$SLURM_CONF"
for _ in $(seq 120); do
    if sinfo --noheader --responding -o '%T' 2>/dev/null | grep -qx idle; then
        echo ready > "$status"
        echo "slurm: ready ($SLURM_CONF)" >&2
        exit 0
    fi
    sleep 0.5
done
echo "slurm: the node did not become idle in 60 s; see $dir/slurmctld.log and $dir/slurmd.log" >&2
sinfo >&2 || true
exit 1
