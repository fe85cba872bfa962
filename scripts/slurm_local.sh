#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, for `closecap run --executor slurm` and its tests (docs/slurm.md).
#
#   scripts/slurm_local.sh start    installs Debian's slurm-wlm and munge if missing, writes
#                                   /etc/slurm/slurm.conf (once), starts munged, slurmctld and slurmd
#   scripts/slurm_local.sh stop     stops the daemons this script started
#   scripts/slurm_local.sh status   prints the cluster state; exit 0 when it takes jobs
#
# Idempotent: `start` on a running cluster only checks it. No systemd is needed: the daemons are started directly
# (munged as user munge), with their pid files, logs and state under /run, /var/log and /var/lib closecap-slurm/.
# SelectType=select/cons_tres with CR_CPU, so jobs share the node one CPU each (select/linear would give every job
# the whole node). Needs root. A slurm.conf this script did not write is never replaced.
set -euo pipefail

CONF=/etc/slurm/slurm.conf
MARK="# written by closecap scripts/slurm_local.sh"
RUN=/run/closecap-slurm
STATE=/var/lib/closecap-slurm
LOGS=/var/log/closecap-slurm
NODE=localhost
PARTITION=debug

die() { echo "slurm_local: $*" >&2; exit 1; }
say() { echo "slurm_local: $*" >&2; }

[ "$(id -u)" = 0 ] || die "needs root (it installs packages and starts daemons)"

# Only one start/stop at a time (tests call `start` concurrently). fd 9 holds the lock; the daemons must not
# inherit it (9>&- below), or they would hold it for ever.
if [ "${1:-}" = start ] || [ "${1:-}" = stop ]; then
  mkdir -p "$RUN"
  exec 9>"$RUN/lock"
  flock 9
fi

alive() {  # alive PIDFILE NAME: the pid file names a running process called NAME
  local pid
  [ -s "$1" ] || return 1
  pid=$(cat "$1" 2>/dev/null) || return 1
  [ -n "$pid" ] && [ -r "/proc/$pid/comm" ] && [ "$(cat "/proc/$pid/comm")" = "$2" ]
}

install_packages() {
  local missing=()
  for p in slurm-wlm munge; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  say "installing ${missing[*]}"
  # The packages' maintainer scripts must not try to start services (no systemd here): a policy-rc.d that says
  # no, only for the time of the install and only if there is none.
  local policy=""
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
    chmod 755 /usr/sbin/policy-rc.d
    policy=/usr/sbin/policy-rc.d
  fi
  local rc=0
  if ! DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}" >/tmp/slurm_local_apt.log 2>&1; then
    apt-get update >>/tmp/slurm_local_apt.log 2>&1 || true
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}" >>/tmp/slurm_local_apt.log 2>&1 || rc=$?
  fi
  [ -n "$policy" ] && rm -f "$policy"
  [ $rc -eq 0 ] || { tail -20 /tmp/slurm_local_apt.log >&2; die "apt-get install ${missing[*]} failed (log: /tmp/slurm_local_apt.log)"; }
}

write_conf() {
  if [ -e "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script: not replacing it"
  fi
  local cpus mem
  cpus=$(nproc)
  # slurmd drains a node that has less memory than RealMemory: announce 90 % of what the kernel reports.
  mem=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)
  mkdir -p /etc/slurm
  local new
  new=$(cat <<EOF
$MARK: a single-node cluster for tests
ClusterName=closecap
SlurmctldHost=$NODE
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$RUN/slurmctld.pid
SlurmdPidFile=$RUN/slurmd.pid
SlurmctldLogFile=$LOGS/slurmctld.log
SlurmdLogFile=$LOGS/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
# Schedule a job when it is submitted or a CPU frees, not on the default 3 s cadence of batch_sched_delay: a job
# starts ~0.7 s after sbatch instead of ~2.7 s (docs/slurm.md).
SchedulerParameters=batch_sched_delay=0,sched_min_interval=100000
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
# scancel: SIGTERM first, SIGKILL 5 s later (a stage that checks for cancellation stops on SIGTERM).
KillWait=5
# Finished jobs stay visible to squeue/scontrol for 5 min (the executor reads their state there).
MinJobAge=300
SlurmctldTimeout=30
SlurmdTimeout=60
NodeName=$NODE CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
)
  if [ ! -e "$CONF" ] || [ "$(cat "$CONF")" != "$new" ]; then
    printf '%s\n' "$new" >"$CONF"
    # A running cluster reads a changed file only on restart.
    if alive "$RUN/slurmctld.pid" slurmctld; then stop_daemons; fi
  fi
}

start_munge() {
  if [ ! -s /etc/munge/munge.key ]; then
    if command -v mungekey >/dev/null; then mungekey --create --keyfile=/etc/munge/munge.key
    else dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none; fi
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
  fi
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  chmod 755 /run/munge
  if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then return 0; fi
  say "starting munged"
  runuser -u munge -- /usr/sbin/munged --force 9>&-
  for _ in $(seq 50); do
    munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && { touch "$RUN/munged.ours"; return 0; }
    sleep 0.1
  done
  die "munged did not come up (see /var/log/munge/munged.log)"
}

node_state() { sinfo -h -n "$NODE" -o %T 2>/dev/null | head -1; }

STARTED=0
start_daemons() {
  mkdir -p "$STATE/ctld" "$STATE/d" "$LOGS"
  if ! alive "$RUN/slurmctld.pid" slurmctld || ! alive "$RUN/slurmd.pid" slurmd; then STARTED=1; fi
  if ! alive "$RUN/slurmctld.pid" slurmctld; then
    say "starting slurmctld"
    /usr/sbin/slurmctld 9>&-
  fi
  if ! alive "$RUN/slurmd.pid" slurmd; then
    say "starting slurmd"
    /usr/sbin/slurmd -N "$NODE" 9>&-
  fi
  local st=""
  for _ in $(seq 150); do
    st=$(node_state || true)
    case "$st" in
      idle*|mixed*|allocated*|completing*) break ;;
      down*|drain*|drained*|fail*)
        scontrol update nodename="$NODE" state=resume >/dev/null 2>&1 || true ;;
    esac
    sleep 0.2
  done
  case "$st" in
    idle*|mixed*|allocated*|completing*) ;;
    *) die "node $NODE is '${st:-unknown}' (logs: $LOGS/slurmctld.log, $LOGS/slurmd.log)" ;;
  esac
}

stop_daemons() {
  local name pid
  for name in slurmd slurmctld; do
    if alive "$RUN/$name.pid" "$name"; then
      pid=$(cat "$RUN/$name.pid")
      say "stopping $name ($pid)"
      kill "$pid"
      for _ in $(seq 100); do [ -d "/proc/$pid" ] || break; sleep 0.1; done
      [ -d "/proc/$pid" ] && kill -9 "$pid"
    fi
    rm -f "$RUN/$name.pid"
  done
}

case "${1:-}" in
  start)
    install_packages
    write_conf
    start_munge
    start_daemons
    # Just started: a job goes through, the cluster works end to end. (A running cluster may be busy with jobs:
    # its node state is the check.)
    if [ "$STARTED" = 1 ]; then
      timeout 120 srun -N1 -n1 --quiet true || die "srun -N1 true failed (logs: $LOGS/)"
    fi
    say "up: $(sinfo -h -o '%P %D nodes, %c CPUs, %T' | head -1)"
    ;;
  stop)
    stop_daemons
    if [ -e "$RUN/munged.ours" ] && [ -s /run/munge/munged.pid ] && alive /run/munge/munged.pid munged; then
      say "stopping munged"
      kill "$(cat /run/munge/munged.pid)" || true
      rm -f "$RUN/munged.ours"
    fi
    ;;
  status)
    if command -v sinfo >/dev/null && alive "$RUN/slurmctld.pid" slurmctld && alive "$RUN/slurmd.pid" slurmd; then
      sinfo
      st=$(node_state || true)
      case "$st" in idle*|mixed*|allocated*|completing*) exit 0 ;; esac
      exit 1
    fi
    echo "slurm_local: not running" >&2
    exit 1
    ;;
  *)
    echo "usage: $0 start|stop|status" >&2
    exit 2
    ;;
esac
