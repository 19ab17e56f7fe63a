#!/usr/bin/env bash
# Proves the sharded grid search on a real single-node Slurm: installs and starts munge,
# slurmctld and slurmd on this machine (root needed), runs a small grid search as an
# `sbatch --array` of N shards, merges the shards, and checks that the merge holds exactly
# the results of an unsharded run (every number but the wall time).
#   scripts/slurm-demo.sh [PATH/TO/gpomcp] [N]
set -euo pipefail
cd "$(dirname "$0")/.."
gpomcp=$(realpath "${1:-target/release/gpomcp}")
shards=${2:-4}
work=$(mktemp -d /tmp/gpomcp-slurm.XXXXXX)
chmod 755 "$work"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi

# munge: a key, then the daemon as its own user.
if [ ! -s /etc/munge/munge.key ]; then
  mungekey --create --keyfile=/etc/munge/munge.key
  chown munge:munge /etc/munge/munge.key
  chmod 400 /etc/munge/munge.key
fi
mkdir -p /run/munge && chown munge:munge /run/munge
pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged

host=$(hostname)
mkdir -p /var/spool/slurmd /var/spool/slurmctld /etc/slurm
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=gpomcp
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmdSpoolDir=/var/spool/slurmd
StateSaveLocation=/var/spool/slurmctld
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SlurmctldLogFile=/var/log/slurmctld.log
SlurmdLogFile=/var/log/slurmd.log
NodeName=$host CPUs=$(nproc) RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
  sleep 1
done
sinfo

# A small search: 2 x 2 curves x 2 seeds of the test config's 25-step episodes
# (configs/test-small.toml, the same small config the test suite uses).
cp configs/test-small.toml "$work/base.toml"
cat > "$work/grid.toml" <<'TOML'
[grid_search]
base = "base.toml"
alpha = [1.0, 6.0]
beta = [1.0, 6.0]
seeds = [0, 1]
TOML

started=$(date +%s)
job=$(cd "$work" && sbatch --parsable --array=0-$((shards - 1)) \
  "$OLDPWD/scripts/grid-shard.sbatch" "$work/grid.toml" "$work" "$gpomcp")
echo "submitted array job $job ($shards shards)"
waited=0
while squeue -h -j "$job" 2>/dev/null | grep -q .; do
  sleep 1
  waited=$((waited + 1))
  if [ "$waited" -gt 300 ]; then
    echo "slurm demo: job $job still queued after 300 s" >&2
    squeue; tail -20 /var/log/slurmctld.log /var/log/slurmd.log >&2 || true
    exit 1
  fi
done
"$gpomcp" merge --out "$work/merged" "$work"/shard-*
"$gpomcp" grid-search --config "$work/grid.toml" --out "$work/unsharded" --backend cpu >/dev/null

python3 - "$work/merged/results.jsonl" "$work/unsharded/results.jsonl" <<'PY'
import json, sys
def numbers(path):
    lines = open(path).read().splitlines()[1:]
    out = {}
    for l in lines:
        e = json.loads(l)
        e.pop("wall_seconds")
        out[e["key"]] = e
    return out
a, b = numbers(sys.argv[1]), numbers(sys.argv[2])
assert a.keys() == b.keys(), f"episode sets differ: {sorted(a.keys() ^ b.keys())}"
assert a == b, "numbers differ between the merged shards and the unsharded run"
print(f"slurm demo: {len(a)} episodes from the merged shards equal the unsharded run")
PY
echo "slurm demo took $(( $(date +%s) - started )) s (after the cluster was up); files in $work"
