#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for the scale-out tests and for trying the docs'
# recipes before a real cluster: munge, slurmctld and slurmd with their config, state, spool,
# logs and pid files in one folder of their own.
#
#   scripts/slurm-local.sh start    install (as root, from Debian's packages) and start; prints
#                                   the line that points sbatch/srun/squeue at it:
#                                   export SLURM_CONF=DIR/slurm.conf
#   scripts/slurm-local.sh stop     stop exactly the daemons that start started
#   scripts/slurm-local.sh status   0 when the node is up (sinfo answers), else 1
#
# The folder is $SIMGEN_SLURM_DIR (default: ${TMPDIR:-/tmp}/simgen-slurm). slurmd runs jobs as
# the user that submits them; SlurmUser is root, so start needs root (apt-get, the daemons).
set -euo pipefail
DIR=${SIMGEN_SLURM_DIR:-${TMPDIR:-/tmp}/simgen-slurm}
CONF=$DIR/slurm.conf
PACKAGES="slurmctld slurmd slurm-client munge"
DAEMONS="slurmd slurmctld munged"  # stopped in this order

say() { echo "slurm-local: $*" >&2; }

install() {
  if command -v slurmctld >/dev/null && command -v slurmd >/dev/null \
      && command -v sbatch >/dev/null && command -v munged >/dev/null; then
    return
  fi
  if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    say "needs $PACKAGES: run as root on Debian/Ubuntu, or install them (apt-get install $PACKAGES)"
    exit 2
  fi
  say "installing $PACKAGES"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -qq --no-install-recommends $PACKAGES >/dev/null 2>&1 \
    || { apt-get update -qq && apt-get install -y -qq --no-install-recommends $PACKAGES >/dev/null; }
}

write_conf() {
  local host cpus mem
  host=$(hostname -s)
  cpus=$(nproc)
  mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
  mkdir -p "$DIR/state" "$DIR/spool" "$DIR/munge"
  cat > "$CONF" <<EOF
# Written by scripts/slurm-local.sh: one node, everything under $DIR.
ClusterName=simgen-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$DIR/munge/munge.socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/slurmctld.log
SlurmdLogFile=$DIR/slurmd.log
SlurmctldPort=${SIMGEN_SLURMCTLD_PORT:-6817}
SlurmdPort=${SIMGEN_SLURMD_PORT:-6818}
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
JobAcctGatherType=jobacct_gather/none
MinJobAge=600
KillWait=5
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
  # Plugins read cgroup.conf only with cgroup plugins; none are configured.
}

up() { SLURM_CONF=$CONF sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; }

start() {
  install
  if [ -f "$CONF" ] && up; then
    say "already running ($DIR)"
    echo "export SLURM_CONF=$CONF"
    return
  fi
  stop_daemons quiet
  write_conf
  munged --force --socket="$DIR/munge/munge.socket" --pid-file="$DIR/munged.pid" \
    --log-file="$DIR/munged.log" --seed-file="$DIR/munge/munged.seed"
  SLURM_CONF=$CONF slurmctld -i -f "$CONF"
  SLURM_CONF=$CONF slurmd -f "$CONF"
  for _ in $(seq 1 60); do
    if up; then
      say "node up: $(SLURM_CONF=$CONF sinfo -h -o '%N %c CPUs %T')"
      echo "export SLURM_CONF=$CONF"
      return
    fi
    sleep 0.5
  done
  say "the node did not come up within 30 s; see $DIR/slurmctld.log and $DIR/slurmd.log"
  stop_daemons quiet
  exit 1
}

stop_daemons() {
  local pidfile pid
  for d in $DAEMONS; do
    pidfile=$DIR/$d.pid
    [ -f "$pidfile" ] || continue
    pid=$(cat "$pidfile" 2>/dev/null || true)
    if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
      kill -9 "$pid" 2>/dev/null || true
    fi
    rm -f "$pidfile"
  done
  [ "${1:-}" = quiet ] || say "stopped ($DIR)"
}

case "${1:-}" in
  start) start ;;
  stop) stop_daemons ;;
  status) up ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
