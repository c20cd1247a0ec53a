#!/usr/bin/env bash
# Checks `bait sweep slurm` on a real single-node Slurm cluster (Debian's slurm-wlm), then
# compares the merged result byte for byte with the same grid run by one `bait sweep`.
#
#   sudo scripts/slurm-local-check.sh [BAIT] [GRID.toml]
#
# BAIT defaults to target/release/bait (else target/debug/bait), GRID to a 2 x 2 grid of
# small episodes. Needs root: it installs slurm-wlm and munge when missing, and runs
# slurmctld and slurmd inside a network namespace of its own (only loopback and a veth pair
# that exists inside it, so nothing listens on the host's interfaces) with cgroups mounted in
# that namespace's private mount table. Everything it starts is stopped on exit.
set -euo pipefail
cd "$(cd "$(dirname "$0")/.." && pwd -P)"
bait="${1:-}"
if [ -z "$bait" ]; then
    if [ -x target/release/bait ]; then bait=$PWD/target/release/bait; else bait=$PWD/target/debug/bait; fi
fi
bait="$(cd "$(dirname "$bait")" && pwd -P)/$(basename "$bait")"
work="$(mktemp -d /tmp/bait-slurm-XXXXXX)"
grid="${2:-$work/grid.toml}"
if [ -z "${2:-}" ]; then
    cat >"$grid" <<'EOF'
[experiment]
trials = 2
episodes = 2
steps = 20
[grid]
"planner.samples" = [50, 100]
"human.alpha_phi" = [0.2, 0.25]
EOF
fi
ns="bait-slurm-$$"
pids=()

cleanup() {
    for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    sleep 1
    ip netns del "$ns" 2>/dev/null || true
}
trap cleanup EXIT

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi
if ! pgrep -x munged >/dev/null; then
    mkdir -p /run/munge
    chown munge:munge /run/munge 2>/dev/null || true
    munged --force
    pids+=("$(pgrep -nx munged)")
fi

conf="$work/slurm"
mkdir -p "$conf/state" "$conf/spool" "$conf/log"
cat >"$conf/slurm.conf" <<EOF
ClusterName=baitcheck
SlurmctldHost=localhost(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$conf/state
SlurmdSpoolDir=$conf/spool
SlurmctldPidFile=$conf/slurmctld.pid
SlurmdPidFile=$conf/slurmd.pid
SlurmctldLogFile=$conf/log/slurmctld.log
SlurmdLogFile=$conf/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
echo "CgroupPlugin=cgroup/v1" >"$conf/cgroup.conf"
# slurmd needs cgroups: a v1 hierarchy of its own, mounted in its private mount namespace.
cat >"$conf/slurmd.sh" <<'EOF'
set -e
mount -t tmpfs none /sys/fs/cgroup
for c in freezer cpuset memory devices; do
    mkdir -p /sys/fs/cgroup/$c
    mount -t cgroup -o $c none /sys/fs/cgroup/$c
done
exec slurmd -D -N localhost
EOF

# A network namespace with loopback and a veth pair (getaddrinfo wants a non-loopback
# address configured); nothing is reachable from outside it.
ip netns add "$ns"
in_ns() { ip netns exec "$ns" env SLURM_CONF="$conf/slurm.conf" "$@"; }
in_ns ip link set lo up
in_ns ip link add veth0 type veth peer name veth1
in_ns ip addr add 10.203.0.1/24 dev veth0
in_ns ip link set veth0 up
in_ns ip link set veth1 up

# Started without a function or subshell in between, so that $! is the daemon itself (ip
# and env exec into it).
ip netns exec "$ns" env SLURM_CONF="$conf/slurm.conf" slurmctld -D -i >"$conf/log/slurmctld.out" 2>&1 &
pids+=($!)
sleep 2
ip netns exec "$ns" env SLURM_CONF="$conf/slurm.conf" sh -c ". '$conf/slurmd.sh'" >"$conf/log/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 30); do
    if in_ns sinfo -h -o %T 2>/dev/null | grep -q idle; then break; fi
    sleep 1
done
in_ns sinfo

echo "== the whole grid on this machine"
"$bait" sweep "$grid" --out "$work/single"
"$bait" sweep merge "$work/single" >/dev/null

echo "== the same grid as a Slurm array of 4 tasks and a dependent merge job"
# An output folder with a space and a % in its name: the #SBATCH lines must quote it.
out="$work/slurm out 50%"
"$bait" sweep slurm "$grid" --out "$out" --array-size 4
in_ns bash "$out/slurm/submit.sh"
for _ in $(seq 600); do
    if [ -z "$(in_ns squeue -h 2>/dev/null)" ]; then break; fi
    sleep 1
done
logs=("$out"/slurm/logs/shard-{0,1,2,3}.out)
cat "${logs[@]}"
tail -n 1 "$out/slurm/logs/merge.out"

same=0
differ=0
cd "$work/single"
for f in sweep.csv grid.toml $(find points -name '*.csv' ! -name timing.csv -o -name config.toml -o -name stats.json -o -name summary.json | sort); do
    if cmp -s "$f" "$out/$f"; then same=$((same + 1)); else differ=$((differ + 1)); echo "DIFFERS: $f"; fi
done
echo "identical files: $same, different: $differ (work folder: $work)"
[ "$differ" -eq 0 ] && [ "$same" -gt 2 ]
