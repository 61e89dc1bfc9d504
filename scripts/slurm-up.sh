#!/usr/bin/env bash
# Starts a single-node Slurm cluster on this machine, for trying a sweep
# (`stackplay sweep slurm DIR --submit`) and for the tests. Needs root, and Debian's
# packages `slurmctld slurmd slurm-client munge` (`--install` installs them). No systemd:
# munged, slurmctld and slurmd run as daemons; their pids go to $STACKPLAY_SLURM_STATE
# (default /run/stackplay-slurm), from which scripts/slurm-down.sh stops them.
# The node gets this machine's cores and half its memory; no accounting database.
set -euo pipefail
state=${STACKPLAY_SLURM_STATE:-/run/stackplay-slurm}

if [[ ${1:-} == --install ]]; then
  created_policy=
  if [[ ! -e /usr/sbin/policy-rc.d ]]; then
    # keep the packages from starting services at install
    printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d && chmod +x /usr/sbin/policy-rc.d
    created_policy=1
  fi
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurmctld slurmd slurm-client munge
  [[ -n $created_policy ]] && rm -f /usr/sbin/policy-rc.d
fi
for cmd in munged slurmctld slurmd sinfo; do
  command -v "$cmd" >/dev/null || {
    echo "slurm-up: $cmd not found: install slurmctld slurmd slurm-client munge (or pass --install)" >&2
    exit 1
  }
done

# daemons this script started before are stopped first
bash "$(dirname "$0")/slurm-down.sh" >/dev/null

node=$(hostname -s)
cpus=$(nproc)
mem_mb=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 2048))
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm "$state"
chown slurm:slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat >/etc/slurm/slurm.conf <<CONF
ClusterName=stackplay
SlurmctldHost=${node}(127.0.0.1)
SlurmUser=slurm
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0
ReturnToService=2
MailProg=/bin/true
NodeName=${node} NodeAddr=127.0.0.1 CPUs=${cpus} RealMemory=${mem_mb} State=UNKNOWN
PartitionName=debug Nodes=${node} Default=YES MaxTime=INFINITE State=UP
CONF

# munge: its run folder and key
mkdir -p /run/munge && chown munge:munge /run/munge && chmod 755 /run/munge
if [[ ! -s /etc/munge/munge.key ]]; then
  mungekey -c -f -k /etc/munge/munge.key
  chown munge:munge /etc/munge/munge.key && chmod 0400 /etc/munge/munge.key
fi
rm -f /run/slurmctld.pid /run/slurmd.pid
runuser -u munge -- munged
sleep 0.5
pgrep -u munge -n munged >"$state/munged.pid"
slurmctld
for _ in $(seq 50); do [[ -s /run/slurmctld.pid ]] && break; sleep 0.1; done
cp /run/slurmctld.pid "$state/slurmctld.pid"
slurmd -N "$node"
for _ in $(seq 50); do [[ -s /run/slurmd.pid ]] && break; sleep 0.1; done
cp /run/slurmd.pid "$state/slurmd.pid"

# wait for the node to be idle (a node drained by an earlier run is resumed)
for i in $(seq 100); do
  st=$(sinfo -h -N -o %T 2>/dev/null | head -1 || true)
  case $st in
  idle) echo "slurm-up: node $node idle with $cpus cores, ${mem_mb} MB (pids in $state)"; exit 0 ;;
  drain* | down*) scontrol update NodeName="$node" State=RESUME || true ;;
  esac
  sleep 0.2
done
echo "slurm-up: node $node not idle after 20 s (state: ${st:-none}); see /var/log/slurm/" >&2
exit 1
