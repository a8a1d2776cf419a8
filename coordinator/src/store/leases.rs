//! Lease operations: heartbeat, checkpoint, fail, release, reap. Granting and completing
//! go through the group writer (`group`, `acquire`, `complete`).
//! Every check of a lease (fencing) happens in the transaction that writes.

use sqlx::{Row, Sqlite, Transaction};

use super::{Reader, Store};
use crate::error::{CoordError, CoordResult};
use crate::ids::{JobId, LeaseId, WorkerId};
use crate::lease::{self, AfterError, LeasePolicy, LeaseView};
use crate::millis::Millis;
use crate::records::LeaseCheck;
use crate::states::{JobStatus, LeaseStatus};
use goodbody_common::attempt::Reason;

async fn lease_view(
    tx: &mut Transaction<'_, Sqlite>,
    lease_id: LeaseId,
) -> CoordResult<Option<LeaseView>> {
    let row = sqlx::query(
        "SELECT l.id, l.worker_id, l.expires_ms, l.state AS lstate, j.current_lease, j.state AS jstate
         FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.id = ?",
    )
    .bind(lease_id)
    .fetch_optional(&mut **tx)
    .await?;
    row.as_ref().map(view_of).transpose()
}

/// The fencing view of a row with columns id, worker_id, expires_ms, lstate, current_lease, jstate.
pub(super) fn view_of(r: &sqlx::sqlite::SqliteRow) -> CoordResult<LeaseView> {
    Ok(LeaseView {
        lease_id: r.try_get("id")?,
        worker_id: r.try_get("worker_id")?,
        expires_ms: r.try_get("expires_ms")?,
        lease_state: r.try_get("lstate")?,
        job_current_lease: r.try_get("current_lease")?,
        job_state: r.try_get("jstate")?,
    })
}

async fn fenced(
    tx: &mut Transaction<'_, Sqlite>,
    lease_id: LeaseId,
    worker_id: WorkerId,
    now: Millis,
) -> CoordResult<()> {
    let view = lease_view(tx, lease_id).await?;
    lease::fence(view.as_ref(), worker_id, now).map_err(|reason| CoordError::Fenced {
        lease: lease_id,
        reason,
    })?;
    super::epochs::adopt(tx, &[lease_id]).await
}

async fn job_of(tx: &mut Transaction<'_, Sqlite>, lease_id: LeaseId) -> CoordResult<JobId> {
    Ok(sqlx::query_scalar("SELECT job_id FROM leases WHERE id = ?")
        .bind(lease_id)
        .fetch_one(&mut **tx)
        .await?)
}

/// Ends a lease without a result: its final state, why, and the message if any.
async fn end_lease(
    tx: &mut Transaction<'_, Sqlite>,
    lease_id: LeaseId,
    state: LeaseStatus,
    reason: Reason,
    message: Option<&str>,
    now: Millis,
) -> CoordResult<()> {
    sqlx::query("UPDATE leases SET state = ?, reason = ?, message = ?, ended_ms = ? WHERE id = ?")
        .bind(state)
        .bind(reason.name())
        .bind(message)
        .bind(now)
        .bind(lease_id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

async fn touch_worker(
    tx: &mut Transaction<'_, Sqlite>,
    worker_id: WorkerId,
    now: Millis,
) -> CoordResult<()> {
    sqlx::query("UPDATE workers SET last_seen_ms = ? WHERE id = ?")
        .bind(now)
        .bind(worker_id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

impl Reader {
    /// Jobs still pending or leased, over all campaigns.
    pub async fn remaining_jobs(&self) -> CoordResult<u64> {
        let n: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE state IN ('pending', 'leased')")
                .fetch_one(&self.pool)
                .await?;
        Ok(n as u64)
    }
}

impl Store {
    /// Extends every listed lease that is still valid; reports the others.
    pub async fn heartbeat(
        &self,
        worker_id: WorkerId,
        lease_ids: &[LeaseId],
        policy: &LeasePolicy,
        now: Millis,
    ) -> CoordResult<Vec<LeaseCheck>> {
        let mut tx = self.pool.begin().await?;
        touch_worker(&mut tx, worker_id, now).await?;
        let mut out = Vec::with_capacity(lease_ids.len());
        for &id in lease_ids {
            match fenced(&mut tx, id, worker_id, now).await {
                Ok(()) => {
                    let expires = policy.expiry(now);
                    sqlx::query(
                        "UPDATE leases SET expires_ms = ?, last_heartbeat_ms = ? WHERE id = ?",
                    )
                    .bind(expires)
                    .bind(now)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                    out.push(LeaseCheck {
                        lease_id: id,
                        valid: true,
                        reason: String::new(),
                        expires_ms: expires,
                    });
                }
                Err(CoordError::Fenced { reason, .. }) => out.push(LeaseCheck {
                    lease_id: id,
                    valid: false,
                    reason: reason.to_string(),
                    expires_ms: Millis::ZERO,
                }),
                Err(e) => return Err(e),
            }
        }
        tx.commit().await?;
        Ok(out)
    }

    /// Stores the latest checkpoint of a leased job.
    pub async fn put_checkpoint(
        &self,
        worker_id: WorkerId,
        lease_id: LeaseId,
        version: u32,
        data: &[u8],
        cpu_seconds: f64,
        now: Millis,
    ) -> CoordResult<()> {
        self.space.check()?;
        let mut tx = self.pool.begin().await?;
        fenced(&mut tx, lease_id, worker_id, now).await?;
        let job_id = job_of(&mut tx, lease_id).await?;
        let hash = goodbody_common::checkpoint::digest(data);
        // CPU time of earlier attempts carries over: when a new lease first checkpoints,
        // the previous lease's total becomes the base.
        let prior = sqlx::query(
            "SELECT lease_id, cpu_seconds, base_cpu_seconds FROM checkpoints WHERE job_id = ?",
        )
        .bind(job_id)
        .fetch_optional(&mut *tx)
        .await?;
        let base: f64 = match prior {
            Some(r) if r.try_get::<LeaseId, _>("lease_id")? != lease_id => {
                r.get::<f64, _>("base_cpu_seconds") + r.get::<f64, _>("cpu_seconds")
            }
            Some(r) => r.get("base_cpu_seconds"),
            None => 0.0,
        };
        sqlx::query(
            "INSERT INTO checkpoints (job_id, lease_id, version, data, hash, cpu_seconds, base_cpu_seconds, created_ms)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?)
             ON CONFLICT(job_id) DO UPDATE SET lease_id = excluded.lease_id, version = excluded.version, data = excluded.data,
             hash = excluded.hash, cpu_seconds = excluded.cpu_seconds, base_cpu_seconds = excluded.base_cpu_seconds,
             created_ms = excluded.created_ms",
        )
        .bind(job_id)
        .bind(lease_id)
        .bind(version)
        .bind(data)
        .bind(&hash)
        .bind(cpu_seconds)
        .bind(base)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE leases SET last_checkpoint_ms = ? WHERE id = ?")
            .bind(now)
            .bind(lease_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        self.durable().await?;
        Ok(())
    }

    /// Records a job error (`reason`: `app_error` or `panic`, with its message): charges an
    /// attempt, then retries after backoff or fails.
    pub async fn fail(
        &self,
        worker_id: WorkerId,
        lease_id: LeaseId,
        reason: Reason,
        error: &str,
        now: Millis,
    ) -> CoordResult<()> {
        let mut tx = self.pool.begin().await?;
        fenced(&mut tx, lease_id, worker_id, now).await?;
        let job_id = job_of(&mut tx, lease_id).await?;
        let r = sqlx::query("SELECT attempts, max_attempts, backoff_ms FROM jobs WHERE id = ?")
            .bind(job_id)
            .fetch_one(&mut *tx)
            .await?;
        let attempts = r.get::<i64, _>("attempts") + 1;
        let (state, not_before) =
            match lease::after_error(attempts, r.get("max_attempts"), r.get("backoff_ms"), now) {
                AfterError::Fail => (JobStatus::Failed, Millis::ZERO),
                AfterError::Retry { not_before_ms } => (JobStatus::Pending, not_before_ms),
            };
        let error: String = error.chars().take(4000).collect();
        sqlx::query(
            "UPDATE jobs SET state = ?, attempts = ?, last_error = ?, last_reason = ?, not_before_ms = ?, current_lease = NULL,
             updated_ms = ? WHERE id = ?",
        )
        .bind(state)
        .bind(attempts)
        .bind(&error)
        .bind(reason.name())
        .bind(not_before)
        .bind(now)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
        end_lease(
            &mut tx,
            lease_id,
            LeaseStatus::Failed,
            reason,
            Some(&error),
            now,
        )
        .await?;
        tx.commit().await?;
        self.durable().await?;
        Ok(())
    }

    /// Gives leases back without charging an attempt (`preempted`: a drain on SIGTERM;
    /// `timeout`: the worker's own time limit). Leases that are no longer valid are
    /// skipped: there is nothing left to release.
    pub async fn release(
        &self,
        worker_id: WorkerId,
        lease_ids: &[LeaseId],
        reason: Reason,
        now: Millis,
    ) -> CoordResult<u64> {
        let mut tx = self.pool.begin().await?;
        let mut released = 0;
        for &id in lease_ids {
            if fenced(&mut tx, id, worker_id, now).await.is_err() {
                continue;
            }
            let job_id = job_of(&mut tx, id).await?;
            // A time limit counts against max_timeout; at the cap the job is quarantined.
            let r = sqlx::query("SELECT timeouts, max_timeout FROM jobs WHERE id = ?")
                .bind(job_id)
                .fetch_one(&mut *tx)
                .await?;
            let timeouts = r.get::<i64, _>("timeouts") + i64::from(reason == Reason::Timeout);
            let (state, error) =
                if reason == Reason::Timeout && timeouts >= r.get::<i64, _>("max_timeout") {
                    (
                        JobStatus::Failed,
                        Some(format!(
                            "reached a time limit {timeouts} times (max_timeout)"
                        )),
                    )
                } else {
                    (JobStatus::Pending, None)
                };
            sqlx::query(
                "UPDATE jobs SET state = ?, preemptions = preemptions + 1, timeouts = ?, current_lease = NULL, not_before_ms = 0,
                 last_reason = ?, last_error = COALESCE(?, last_error), updated_ms = ? WHERE id = ?",
            )
            .bind(state)
            .bind(timeouts)
            .bind(reason.name())
            .bind(error)
            .bind(now)
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
            end_lease(&mut tx, id, LeaseStatus::Released, reason, None, now).await?;
            released += 1;
        }
        tx.commit().await?;
        self.durable().await?;
        Ok(released)
    }

    /// Returns the jobs of expired leases to pending (failing those that lost more than
    /// their `max_lost`); each such attempt ends `lost`.
    pub async fn reap(&self, now: Millis) -> CoordResult<u64> {
        let mut tx = self.pool.begin().await?;
        let rows = sqlx::query(
            "SELECT l.id, l.job_id, l.granted_ms, l.last_checkpoint_ms, l.last_heartbeat_ms, j.expirations, j.max_lost
             FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.state = 'live' AND l.expires_ms <= ?",
        )
        .bind(now)
        .fetch_all(&mut *tx)
        .await?;
        for r in &rows {
            let lease_id: LeaseId = r.try_get("id")?;
            let job_id: JobId = r.try_get("job_id")?;
            let wasted = lease::wasted_seconds(
                r.get("granted_ms"),
                r.get("last_checkpoint_ms"),
                r.get("last_heartbeat_ms"),
            );
            let expirations = r.get::<i64, _>("expirations") + 1;
            let (state, error) = if expirations >= r.get::<i64, _>("max_lost") {
                (
                    JobStatus::Failed,
                    Some(format!(
                        "lost its lease {expirations} times (max_lost: workers crashed or hung)"
                    )),
                )
            } else {
                (JobStatus::Pending, None)
            };
            sqlx::query(
                "UPDATE jobs SET state = ?, expirations = ?, wasted_seconds = wasted_seconds + ?, current_lease = NULL,
                 last_error = COALESCE(?, last_error), last_reason = 'lost', updated_ms = ? WHERE id = ? AND current_lease = ?",
            )
            .bind(state)
            .bind(expirations)
            .bind(wasted)
            .bind(error)
            .bind(now)
            .bind(job_id)
            .bind(lease_id)
            .execute(&mut *tx)
            .await?;
            end_lease(
                &mut tx,
                lease_id,
                LeaseStatus::Expired,
                Reason::Lost,
                None,
                now,
            )
            .await?;
        }
        tx.commit().await?;
        Ok(rows.len() as u64)
    }

    /// Refines the reason of a `lost` attempt from what SLURM says of the worker's job
    /// ([`Reason::from_slurm_state`]): `oom`, `timeout`, `node_fail` or `preempted`. An
    /// OOM or a time limit counts against the job's `max_oom` or `max_timeout`; a job that
    /// reaches its cap and is waiting to be retried is quarantined (a job already running
    /// again or done keeps its state; the count stays for its next attempt). Returns false
    /// when the lease did not end `lost` (nothing to refine).
    pub async fn refine_lost(
        &self,
        lease_id: LeaseId,
        reason: Reason,
        now: Millis,
    ) -> CoordResult<bool> {
        let mut tx = self.pool.begin().await?;
        let r = sqlx::query(
            "UPDATE leases SET reason = ? WHERE id = ? AND reason = 'lost' RETURNING job_id",
        )
        .bind(reason.name())
        .bind(lease_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(r) = r else { return Ok(false) };
        let job_id: JobId = r.try_get("job_id")?;
        let (ooms, timeouts) = (
            i64::from(reason == Reason::Oom),
            i64::from(reason == Reason::Timeout),
        );
        sqlx::query(
            "UPDATE jobs SET ooms = ooms + ?, timeouts = timeouts + ?, updated_ms = ?,
             last_reason = CASE WHEN last_reason = 'lost' THEN ? ELSE last_reason END WHERE id = ?",
        )
        .bind(ooms)
        .bind(timeouts)
        .bind(now)
        .bind(reason.name())
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "UPDATE jobs SET state = 'failed',
             last_error = CASE WHEN ooms >= max_oom THEN 'ran out of memory ' || ooms || ' times (max_oom)'
                          ELSE 'reached a time limit ' || timeouts || ' times (max_timeout)' END
             WHERE id = ? AND state = 'pending' AND (ooms >= max_oom OR timeouts >= max_timeout)",
        )
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(true)
    }
}

impl Reader {
    /// Lost attempts of SLURM workers that SLURM has not been asked about yet, oldest
    /// first, at most `limit`: (lease id, the worker's SLURM job id).
    pub async fn lost_slurm_attempts(&self, limit: u32) -> CoordResult<Vec<(LeaseId, String)>> {
        Ok(sqlx::query_as(
            "SELECT l.id, w.slurm_job_id FROM leases l JOIN workers w ON w.id = l.worker_id
             WHERE l.reason = 'lost' AND l.slurm_checked = 0 AND w.slurm_job_id != '' ORDER BY l.id LIMIT ?",
        )
        .bind(limit)
        .fetch_all(&self.pool)
        .await?)
    }
}

impl Store {
    /// Records that SLURM was asked about these lost attempts (refined or not).
    pub async fn mark_slurm_checked(&self, lease_ids: &[LeaseId]) -> CoordResult<()> {
        let ids =
            serde_json::to_string(lease_ids).map_err(|e| CoordError::Internal(e.to_string()))?;
        sqlx::query(
            "UPDATE leases SET slurm_checked = 1 WHERE id IN (SELECT value FROM json_each(?))",
        )
        .bind(ids)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// On coordinator start: gives every live lease a grace window so that connected
    /// workers re-attach instead of losing their work.
    pub async fn grant_restart_grace(&self, policy: &LeasePolicy, now: Millis) -> CoordResult<u64> {
        let r =
            sqlx::query("UPDATE leases SET expires_ms = MAX(expires_ms, ?) WHERE state = 'live'")
                .bind(policy.after_restart(Millis::ZERO, now))
                .execute(&self.pool)
                .await?;
        Ok(r.rows_affected())
    }
}
