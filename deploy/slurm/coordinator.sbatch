#!/bin/bash
# The goodbody coordinator as a long-running SLURM job. It keeps the campaign database
# on node-local disk, makes a token if there is none, and publishes its URL and token
# file in a shared folder so that workers and coordctl can find it:
#   $GOODBODY_SHARED/coordinator.url   e.g. http://node17:50051
#   $GOODBODY_SHARED/token             the shared token (mode 600)
#
#   export GOODBODY_SHARED=$HOME/.goodbody
#   export GOODBODY_DB=/local/$USER/goodbody/paper.db    # node-local, never NFS/Lustre
#   sbatch --nodelist=service-node deploy/slurm/coordinator.sbatch
#
# The database must stay on the same node across restarts: pin the job to a node with
# --nodelist, or run the coordinator on a login/service node instead.
#SBATCH --job-name=goodbody-coordinator
#SBATCH --cpus-per-task=2
#SBATCH --time=7-00:00:00
#SBATCH --no-requeue
#SBATCH --signal=B:TERM@60
#SBATCH --output=goodbody-coordinator-%j.out
set -euo pipefail

SHARED=${GOODBODY_SHARED:-$HOME/.goodbody}
DB=${GOODBODY_DB:?set GOODBODY_DB to a path on node-local disk}
PORT=${GOODBODY_PORT:-50051}
COORDINATOR=${GOODBODY_COORDINATOR_BIN:-coordinator}
mkdir -p "$SHARED" "$(dirname "$DB")"
chmod 700 "$SHARED"
if [ ! -s "$SHARED/token" ]; then
  (umask 077; head -c 32 /dev/urandom | base64 | tr -d '/+=\n' > "$SHARED/token")
fi
# One open file per connected worker: raise the soft limit to the hard one (a default of
# 1,024 stops at about a thousand workers; see BENCHMARKS.md, "A cluster far bigger").
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
echo "http://$(hostname):$PORT" > "$SHARED/coordinator.url"
echo "goodbody coordinator on $(hostname):$PORT, database $DB"
exec "$COORDINATOR" --db "$DB" --listen "0.0.0.0:$PORT" --token-file "$SHARED/token" --addr-file "$SHARED/coordinator.addr"
