#!/bin/bash
# The goodbody coordinator as a SLURM job that may run on any node and move between them.
# Its database lives on node-local disk, in a folder of this job's own; a replica of it
# lives in a shared folder (NFS, Lustre, GPFS), written only in ways those handle safely
# (coordinator --replica; deploy/slurm/README.md, "Where the database lives"). Workers and
# coordctl find it through the URL it publishes there:
#   $GOODBODY_SHARED/coordinator.url   e.g. http://node17:50051 (rewritten at every start)
#   $GOODBODY_SHARED/token             the shared token (mode 600)
#   $GOODBODY_SHARED/replica/          snapshot, journal, manifest, owner file
#
#   export GOODBODY_SHARED=$HOME/.goodbody
#   export GOODBODY_LOCAL=/local/$USER           # node-local disk, never NFS/Lustre
#   sbatch deploy/slurm/coordinator.sbatch
# (GOODBODY_PUBLISH_HOST names the host in the published URL when `hostname` is not the
# name workers reach this node by.)
#
# At its time limit (SLURM's warning, --signal below), on preemption or on a plain
# scancel, the coordinator gets SIGTERM: it answers what is in flight, flushes the
# replica, releases it and exits; this script then requeues the job, and the next run
# restores the database from the replica on whatever node it gets (a new epoch), while
# the workers keep computing and follow the new URL. To stop for good:
#   touch $GOODBODY_SHARED/coordinator.stop; scancel JOBID
# A node lost outright (no SIGTERM) leaves the job to SLURM's own requeue (--requeue),
# and the next run takes the replica over once its owner's heartbeat is stale.
#SBATCH --job-name=goodbody-coordinator
#SBATCH --cpus-per-task=2
#SBATCH --time=7-00:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:TERM@60
#SBATCH --output=goodbody-coordinator-%j.out
set -euo pipefail

SHARED=${GOODBODY_SHARED:-$HOME/.goodbody}
LOCAL=${GOODBODY_LOCAL:?set GOODBODY_LOCAL to a folder on node-local disk}
REPLICA=${GOODBODY_REPLICA:-$SHARED/replica}
PORT=${GOODBODY_PORT:-50051}
COORDINATOR=${GOODBODY_COORDINATOR_BIN:-coordinator}
# A folder of this run's own: a requeued run, on this node or another, never finds an
# older run's database (the replica is the only state that moves).
RUN="$LOCAL/goodbody-${SLURM_JOB_ID:-$$}-${SLURM_RESTART_COUNT:-0}"
DB="$RUN/campaign.db"
mkdir -p "$SHARED" "$RUN" "$REPLICA"
chmod 700 "$SHARED"
if [ ! -s "$SHARED/token" ]; then
  (umask 077; head -c 32 /dev/urandom | base64 | tr -d '/+=\n' > "$SHARED/token")
fi
# One open file per connected worker: raise the soft limit to the hard one (a default of
# 1,024 stops at about a thousand workers; see BENCHMARKS.md, "A cluster far bigger").
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
RESTORE=()
if [ -s "$REPLICA/replica" ]; then
  RESTORE=(--restore --take-over)
fi
echo "goodbody coordinator on $(hostname):$PORT, database $DB, replica $REPLICA ${RESTORE[*]}"
"$COORDINATOR" --db "$DB" --replica "$REPLICA" "${RESTORE[@]}" --listen "0.0.0.0:$PORT" \
  --token-file "$SHARED/token" --publish-url "$SHARED/coordinator.url" --publish-host "${GOODBODY_PUBLISH_HOST:-$(hostname)}" \
  --addr-file "$SHARED/coordinator.addr" &
child=$!
stopping=0
trap 'stopping=1; kill -TERM "$child" 2>/dev/null || true' TERM INT
status=0
wait "$child" || status=$?
# `wait` returns early when the trap fires; wait again for the handover to finish.
while kill -0 "$child" 2>/dev/null; do wait "$child" || status=$?; done
rm -rf "$RUN"
if [ "$stopping" = 1 ] && [ ! -e "$SHARED/coordinator.stop" ] && [ -n "${SLURM_JOB_ID:-}" ]; then
  echo "handed over (exit $status); requeueing: the next run restores from $REPLICA"
  scontrol requeue "$SLURM_JOB_ID"
fi
exit "$status"
