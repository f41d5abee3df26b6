#!/usr/bin/env bash
# A single-node Slurm cluster of its own on this machine: munged with its own key and socket,
# slurmctld and slurmd on free loopback ports, no accounting storage, no systemd, no cgroups.
# For rehearsing `armada sweep --slurm` (docs/sweeps.md), for its tests and for the benchmark's
# Slurm row. Everything lives in DIR; nothing listens beyond 127.0.0.1.
#
#   slurm-local.sh up DIR [--cpus N]
#   slurm-local.sh down DIR
#
# `up` writes DIR/slurm.conf, DIR/env (source it: SLURM_CONF for sbatch, squeue, scancel), the
# daemons' logs and pid files, and waits until the node takes jobs. Exit 77 (skip) when Slurm or
# munge is not installed or slurmd cannot start here, 2 on bad arguments, 1 when the cluster did
# not come up (whatever started is stopped again). `down` stops the daemons by their pid files.
set -euo pipefail

fixture_name=slurm-local
fixture_help='2,13p'
# shellcheck source=deploy/fixture-cli.sh
source "$(dirname "${BASH_SOURCE[0]}")/fixture-cli.sh"
fixture_command "$@"
set -- "${fixture_args[@]}"
cpus=$(nproc)
while [ $# -gt 0 ]; do
  case "$1" in
    --cpus) [ $# -ge 2 ] || die $EXIT_USAGE "--cpus needs a value"; cpus=$2; shift 2 ;;
    *) die $EXIT_USAGE "unknown option '$1' (--help)" ;;
  esac
done
[[ "$cpus" =~ ^[1-9][0-9]{0,3}$ ]] || die $EXIT_USAGE "--cpus must be a positive integer, not '$cpus'"

stop_by_pidfile() {
  local file=$1 pid
  [ -s "$file" ] || return 0
  pid=$(cat "$file")
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then kill -KILL "$pid" 2>/dev/null || true; fi
  fi
  rm -f "$file"
}
down() {
  # slurmd first: it ends the job steps it started; then the controller, then munge.
  stop_by_pidfile "$dir/slurmd.pid"
  stop_by_pidfile "$dir/slurmctld.pid"
  stop_by_pidfile "$dir/munged.pid"
}
if [ "$cmd" = down ]; then
  [ -d "$dir" ] || die $EXIT_USAGE "no directory $dir"
  down
  exit 0
fi

for tool in munged slurmctld slurmd sbatch squeue scontrol sinfo; do
  command -v "$tool" >/dev/null || { echo "slurm-local: skipped: $tool is not installed (apt-get install slurm-wlm munge)" >&2; exit $EXIT_UNSUPPORTED; }
done
mkdir -p "$dir/state" "$dir/spool"
dir=$(cd "$dir" && pwd -P)

# A free TCP port on the loopback interface, from the kernel (bind to port 0).
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
ctld_port=$(free_port)
d_port=$(free_port)
while [ "$d_port" = "$ctld_port" ]; do d_port=$(free_port); done
node=$(hostname -s)

# munge: a key of this cluster only (1024 random bytes, owner-read-only, as munged demands).
head -c 1024 /dev/urandom >"$dir/munge.key"
chmod 0400 "$dir/munge.key"
munged --key-file="$dir/munge.key" --socket="$dir/munge.sock" --pid-file="$dir/munged.pid" \
  --log-file="$dir/munged.log" --seed-file="$dir/munged.seed" --force 2>"$dir/munged.err" ||
  { down; die $EXIT_FAIL "munged did not start: $(tail -n 1 "$dir/munged.err")"; }

# The node's memory as slurmd measures it, so the node is not drained for claiming more.
memory=$(slurmd -C 2>/dev/null | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p')
memory=${memory:-1000}
cat >"$dir/slurm.conf" <<EOF
# Written by deploy/slurm-local.sh: a single-node cluster in $dir.
ClusterName=armada-local
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge.sock
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
# Tasks' states stay known to squeue this long after they end (armada sweep reads them there).
MinJobAge=600
# A cancelled or timed-out task gets SIGTERM, then SIGKILL this many seconds later.
KillWait=5
SchedulerParameters=sched_interval=1
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
echo "export SLURM_CONF=$dir/slurm.conf" >"$dir/env"
export SLURM_CONF="$dir/slurm.conf"

slurmctld -i 2>"$dir/slurmctld.err" || { down; die $EXIT_FAIL "slurmctld did not start: see $dir/slurmctld.log"; }
if ! slurmd 2>"$dir/slurmd.err"; then
  down
  echo "slurm-local: skipped: slurmd cannot start here: $(tail -n 1 "$dir/slurmd.err")" >&2
  exit $EXIT_UNSUPPORTED
fi
for _ in $(seq 150); do
  state=$(sinfo -h -n "$node" -o '%T' 2>/dev/null || true)
  case "$state" in
    idle*|mixed*|allocated*) echo "slurm-local: node $node up ($cpus CPUs); source $dir/env"; exit 0 ;;
  esac
  sleep 0.1
done
tail -n 5 "$dir/slurmd.log" >&2 || true
down
die $EXIT_FAIL "the node did not come up within 15 s (state '${state:-unknown}'); see $dir/slurmd.log"
