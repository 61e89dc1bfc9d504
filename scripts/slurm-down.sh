#!/usr/bin/env bash
# Stops the daemons scripts/slurm-up.sh started, by the pids it recorded (never by name).
set -uo pipefail
state=${STACKPLAY_SLURM_STATE:-/run/stackplay-slurm}
for d in slurmd slurmctld munged; do
  f="$state/$d.pid"
  [[ -s $f ]] || continue
  pid=$(cat "$f")
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2>/dev/null && kill -KILL "$pid"
  fi
  rm -f "$f"
done
echo "slurm-down: stopped"
