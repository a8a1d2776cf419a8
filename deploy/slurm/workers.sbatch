#!/bin/bash
# goodbody workers as a SLURM array. Each array task is one worker process that pulls
# leases from the coordinator until no work is left or its allocation ends.
#
# Submit (the environment is passed through to the tasks):
#   export GOODBODY_COORDINATOR_FILE=$HOME/.goodbody/coordinator.url  # followed as it changes
#   (or GOODBODY_COORDINATOR=http://service-node:50051, a URL that never moves)
#   export GOODBODY_TOKEN_FILE=$HOME/.goodbody/token      # optional: the shared token
#   export GOODBODY_WORKER=$HOME/goodbody/target/release/worker   # optional: the binary
#   export GOODBODY_COHORT=10       # optional: jobs per thread whose training runs share lane groups (worker --cohort)
#   sbatch deploy/slurm/workers.sbatch                    # or --array=0-199%50 etc.
# or let `coordctl alloc` submit and size the arrays (deploy/slurm/README.md).
#
# The worker's own time budget (time left − GOODBODY_RUNTIME_MARGIN, 150 s) ends before
# SLURM's warning below, which SLURM may send up to 60 s early: 120 s before the end.
# Preemption, scancel, the time limit and requeue all send SIGTERM first; the worker is
# exec'd so it receives it directly, checkpoints its jobs, releases their leases (no
# attempt is charged) and exits 0 within seconds. A requeued task starts a new worker
# (same array index, SLURM_RESTART_COUNT + 1) that resumes from the checkpoints.
#SBATCH --job-name=goodbody-workers
#SBATCH --array=0-15%8
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --signal=B:TERM@60
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=goodbody-worker-%A_%a.out
set -euo pipefail

if [ -z "${GOODBODY_COORDINATOR:-}" ] && [ -z "${GOODBODY_COORDINATOR_FILE:-}" ]; then
  echo "set GOODBODY_COORDINATOR_FILE to the file coordinator.sbatch publishes the URL in" \
    "(e.g. \$HOME/.goodbody/coordinator.url), or GOODBODY_COORDINATOR to the URL" >&2
  exit 2
fi
WORKER=${GOODBODY_WORKER:-worker}
THREADS=${SLURM_CPUS_PER_TASK:-1}
MARGIN=${GOODBODY_RUNTIME_MARGIN:-150}

# Seconds left in this allocation, from squeue's %L (days-hh:mm:ss, hh:mm:ss or mm:ss).
seconds_left() {
  local left d=0 h=0 m=0 s=0
  left=$(squeue -h -j "${SLURM_JOB_ID:-0}" -o %L 2>/dev/null | head -n1 || true)
  case "$left" in
    ""|UNLIMITED|NOT_SET|INVALID) echo 0; return ;;
  esac
  if [[ $left == *-* ]]; then d=${left%%-*}; left=${left#*-}; fi
  IFS=: read -r -a p <<<"$left"
  case ${#p[@]} in
    3) h=${p[0]}; m=${p[1]}; s=${p[2]} ;;
    2) m=${p[0]}; s=${p[1]} ;;
    1) s=${p[0]} ;;
  esac
  echo $(( 10#$d * 86400 + 10#$h * 3600 + 10#$m * 60 + 10#$s ))
}

# The file first: a worker following it finds the coordinator wherever it restarts.
if [ -n "${GOODBODY_COORDINATOR_FILE:-}" ]; then
  args=(--coordinator-file "$GOODBODY_COORDINATOR_FILE")
else
  args=(--coordinator "$GOODBODY_COORDINATOR")
fi
args+=(--threads "$THREADS" --exit-when-idle)
if [ -n "${GOODBODY_TOKEN_FILE:-}" ]; then
  args+=(--token-file "$GOODBODY_TOKEN_FILE")
fi
if [ -n "${GOODBODY_TLS_CA:-}" ]; then
  args+=(--tls-ca "$GOODBODY_TLS_CA")
fi
if [ -n "${GOODBODY_COHORT:-}" ]; then
  args+=(--cohort "$GOODBODY_COHORT")
fi
left=$(seconds_left)
if [ "$left" -gt 0 ]; then
  budget=$(( left - MARGIN ))
  [ "$budget" -ge 30 ] || budget=30
  args+=(--max-runtime "${budget}s")
fi
echo "goodbody worker: job ${SLURM_JOB_ID:-?} task ${SLURM_ARRAY_TASK_ID:-?} restart ${SLURM_RESTART_COUNT:-0} on $(hostname), ${left}s left"
exec "$WORKER" "${args[@]}"
