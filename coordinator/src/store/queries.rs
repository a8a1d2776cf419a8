//! Read-side queries (status, export, workers) and the admin changes (resubmit, cancel).

use goodbody_common::attempt::Reason;
use goodbody_common::job::Phase;
use sqlx::sqlite::SqliteRow;
use sqlx::Row;

use super::{Reader, Store};
use crate::error::{CoordError, CoordResult};
use crate::ids::JobId;
use crate::millis::Millis;
use crate::records::{
    AttemptRecord, GroupBy, JobHistory, Provenance, ReasonCount, ResultRecord, Selector, SlurmIds,
    StateCounts, StatusSummary, WorkerRecord, WorkerRegistration,
};
use crate::states::JobStatus;

fn add(c: &mut StateCounts, state: JobStatus, n: u64) {
    match state {
        JobStatus::Pending => c.pending += n,
        JobStatus::Leased => c.leased += n,
        JobStatus::Done => c.done += n,
        JobStatus::Failed => c.failed += n,
        JobStatus::Cancelled => {}
    }
}

impl Reader {
    /// Job counts, workers, throughput, CPU time and ETA.
    pub async fn status(
        &self,
        by: GroupBy,
        alive_within_ms: Millis,
        now: Millis,
    ) -> CoordResult<StatusSummary> {
        // Per phase and per method: one walk of the `jobs(phase, method, state)` index in
        // its own order, counting as it goes (12 ms for the paper's 132,981 jobs, where
        // grouping by phase and state alone sorted every entry first: 45–60 ms).
        let by_index = |column: &str| {
            format!("SELECT {column} AS g, state, n FROM (SELECT phase, method, state, COUNT(*) AS n FROM jobs GROUP BY phase, method, state) ORDER BY g")
        };
        let sql = match by {
            GroupBy::Phase => by_index("phase"),
            GroupBy::Method => by_index("method"),
            // Designs in numeric order, then the jobs without one under their phase.
            GroupBy::Design => "SELECT COALESCE(CAST(design AS TEXT), phase) AS g, state, COUNT(*) AS n FROM jobs \
                                GROUP BY design, phase, state ORDER BY design IS NULL, design, phase"
                .to_string(),
            GroupBy::Reason => "SELECT COALESCE(last_reason, 'none') AS g, state, COUNT(*) AS n FROM jobs GROUP BY g, state ORDER BY g".to_string(),
        };
        let rows = sqlx::query(&sql).fetch_all(&self.pool).await?;
        let mut s = StatusSummary {
            jobs: StateCounts {
                group: "total".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        for r in rows {
            let g: String = r.try_get("g").unwrap_or_else(|_| "?".into());
            let state: JobStatus = r.try_get("state")?;
            let n = r.get::<i64, _>("n") as u64;
            add(&mut s.jobs, state, n);
            // Rows come ordered by group, so a group's rows follow one another: the last
            // group is the one to try first (6,561 designs made a search of all of them
            // for every row quadratic).
            let known = match s.groups.last() {
                Some(c) if c.group == g => s.groups.len().checked_sub(1),
                _ => s.groups.iter().position(|c| c.group == g),
            };
            match known.map(|i| &mut s.groups[i]) {
                Some(c) => add(c, state, n),
                None => {
                    let mut c = StateCounts {
                        group: g,
                        ..Default::default()
                    };
                    add(&mut c, state, n);
                    s.groups.push(c);
                }
            }
        }
        let t = sqlx::query(
            "SELECT COALESCE(SUM(preemptions), 0) AS p, COALESCE(SUM(expirations), 0) AS e, COALESCE(SUM(attempts), 0) AS a,
             COALESCE(SUM(wasted_seconds), 0.0) AS w FROM jobs INDEXED BY jobs_with_trouble_counts
             WHERE preemptions > 0 OR expirations > 0 OR attempts > 0 OR wasted_seconds > 0",
        )
        .fetch_one(&self.pool)
        .await?;
        s.preemptions = t.get::<i64, _>("p") as u64;
        s.expirations = t.get::<i64, _>("e") as u64;
        s.attempts = t.get::<i64, _>("a") as u64;
        s.wasted_cpu_seconds = t.get("w");
        let ended: Vec<(String, i64)> = sqlx::query_as(
            "SELECT reason, COUNT(*) FROM leases WHERE reason IS NOT NULL GROUP BY reason",
        )
        .fetch_all(&self.pool)
        .await?;
        s.reasons = Reason::ALL
            .into_iter()
            .map(|reason| ReasonCount {
                reason,
                attempts: ended
                    .iter()
                    .find(|(name, _)| name == reason.name())
                    .map_or(0, |(_, n)| *n as u64),
            })
            .collect();
        s.allocations =
            super::allocations::allocation_counts(&mut *self.pool.acquire().await?).await?;
        s.cpu_seconds = sqlx::query_scalar(
            "SELECT COALESCE(SUM(cpu_seconds), 0.0) FROM results INDEXED BY results_by_time",
        )
        .fetch_one(&self.pool)
        .await?;
        let last_minute: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM results WHERE created_ms > ?")
                .bind(now - Millis::from_secs(60))
                .fetch_one(&self.pool)
                .await?;
        s.completions_per_minute = last_minute as f64;
        let last5: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM results WHERE created_ms > ?")
            .bind(now - Millis::from_secs(300))
            .fetch_one(&self.pool)
            .await?;
        let remaining = s.jobs.pending + s.jobs.leased;
        s.eta_seconds = if remaining == 0 {
            Some(0.0)
        } else if last5 > 0 {
            let first: Millis =
                sqlx::query_scalar("SELECT MIN(created_ms) FROM results WHERE created_ms > ?")
                    .bind(now - Millis::from_secs(300))
                    .fetch_one(&self.pool)
                    .await?;
            let span = (now - first).max(Millis::from_secs(1)).as_secs_f64();
            Some(remaining as f64 / (last5 as f64 / span))
        } else {
            None
        };
        s.workers_alive =
            sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM workers WHERE last_seen_ms > ?")
                .bind(now - alive_within_ms)
                .fetch_one(&self.pool)
                .await? as u64;
        Ok(s)
    }

    /// Every stored result of `phase` (of every phase: `None`), in job order, read in
    /// one statement on a connection of its own (`bulk`), on a blocking thread.
    pub async fn export(&self, phase: Option<Phase>) -> CoordResult<Vec<ResultRecord>> {
        let path = self.path.clone();
        tokio::task::spawn_blocking(move || super::bulk::export(&path, phase))
            .await
            .map_err(|e| CoordError::Internal(format!("reading results: {e}")))?
    }

    /// Registered workers, most recent first.
    pub async fn workers(
        &self,
        alive_within_ms: Millis,
        now: Millis,
    ) -> CoordResult<Vec<WorkerRecord>> {
        let rows = sqlx::query(
            "SELECT w.*, (SELECT COUNT(*) FROM leases l WHERE l.worker_id = w.id AND l.state = 'live') AS live
             FROM workers w ORDER BY w.id DESC LIMIT 10000",
        )
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .iter()
            .map(|r| worker_of(r, r.get::<i64, _>("live") as u64, alive_within_ms, now))
            .collect())
    }

    pub(super) async fn select(&self, sel: &Selector) -> CoordResult<Vec<JobId>> {
        Ok(match sel {
            Selector::Failed => {
                sqlx::query_scalar("SELECT id FROM jobs WHERE state = 'failed' ORDER BY id")
                    .fetch_all(&self.pool)
                    .await?
            }
            Selector::Reason(r) => {
                sqlx::query_scalar(
                    "SELECT id FROM jobs WHERE state = 'failed' AND last_reason = ? ORDER BY id",
                )
                .bind(r.name())
                .fetch_all(&self.pool)
                .await?
            }
            Selector::Phase(p) => {
                sqlx::query_scalar("SELECT id FROM jobs WHERE phase = ? ORDER BY id")
                    .bind(p.name())
                    .fetch_all(&self.pool)
                    .await?
            }
            Selector::Jobs(ids) => {
                let mut out = Vec::new();
                for &id in ids {
                    let found: Option<JobId> =
                        sqlx::query_scalar("SELECT id FROM jobs WHERE id = ?")
                            .bind(id)
                            .fetch_optional(&self.pool)
                            .await?;
                    out.push(found.ok_or_else(|| CoordError::NotFound(format!("job {id}")))?);
                }
                out
            }
        })
    }
}

impl Store {
    /// Returns jobs to pending with fresh attempt counts, dropping their results and
    /// revoking their leases (the worker is told to stop at its next heartbeat).
    pub async fn resubmit(
        &self,
        sel: &Selector,
        dry_run: bool,
        now: Millis,
    ) -> CoordResult<Vec<JobId>> {
        let ids = self.select(sel).await?;
        if !dry_run {
            let mut tx = self.pool.begin().await?;
            for &id in &ids {
                sqlx::query(
                    "UPDATE leases SET state = 'revoked' WHERE job_id = ? AND state = 'live'",
                )
                .bind(id)
                .execute(&mut *tx)
                .await?;
                sqlx::query("DELETE FROM results WHERE job_id = ?")
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                sqlx::query(
                    "UPDATE jobs SET state = 'pending', attempts = 0, expirations = 0, ooms = 0, timeouts = 0, not_before_ms = 0,
                     current_lease = NULL, updated_ms = ? WHERE id = ?",
                )
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await?;
            self.durable().await?;
        }
        Ok(ids)
    }

    /// Cancels jobs that are not finished (their leases are revoked).
    pub async fn cancel(&self, sel: &Selector, now: Millis) -> CoordResult<Vec<JobId>> {
        let ids = self.select(sel).await?;
        let mut tx = self.pool.begin().await?;
        let mut done = Vec::new();
        for id in ids {
            let r = sqlx::query(
                "UPDATE jobs SET state = 'cancelled', current_lease = NULL, updated_ms = ? WHERE id = ? AND state IN ('pending', 'leased')",
            )
            .bind(now)
            .bind(id)
            .execute(&mut *tx)
            .await?;
            if r.rows_affected() > 0 {
                sqlx::query(
                    "UPDATE leases SET state = 'revoked' WHERE job_id = ? AND state = 'live'",
                )
                .bind(id)
                .execute(&mut *tx)
                .await?;
                done.push(id);
            }
        }
        tx.commit().await?;
        self.durable().await?;
        Ok(done)
    }
}

impl Reader {
    /// One job and every attempt at it, oldest first.
    pub async fn job_history(&self, job_id: JobId) -> CoordResult<JobHistory> {
        let j = sqlx::query(
            "SELECT id, key, phase, state, attempts, preemptions, expirations, last_reason, last_error FROM jobs WHERE id = ?",
        )
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| CoordError::NotFound(format!("job {job_id}")))?;
        let rows = sqlx::query(
            "SELECT l.id, l.attempt, l.worker_id, l.granted_ms, l.ended_ms, l.state, l.reason, l.message,
                    COALESCE(w.host, '') AS host, COALESCE(w.slurm_job_id, '') AS slurm_job_id,
                    COALESCE(w.slurm_array_job_id, '') AS slurm_array_job_id,
                    COALESCE(w.slurm_array_task_id, '') AS slurm_array_task_id,
                    COALESCE(w.slurm_restart_count, 0) AS slurm_restart_count
             FROM leases l LEFT JOIN workers w ON w.id = l.worker_id WHERE l.job_id = ? ORDER BY l.id",
        )
        .bind(job_id)
        .fetch_all(&self.pool)
        .await?;
        let history = rows
            .iter()
            .map(|r| {
                Ok(AttemptRecord {
                    lease_id: r.try_get("id")?,
                    attempt: r.get::<i64, _>("attempt") as u64,
                    worker_id: r.try_get("worker_id")?,
                    host: r.get("host"),
                    slurm: slurm_of(r),
                    granted_ms: r.get("granted_ms"),
                    ended_ms: r.get("ended_ms"),
                    state: r.try_get("state")?,
                    reason: reason_of(r.get("reason"))?,
                    message: r.get("message"),
                })
            })
            .collect::<CoordResult<Vec<_>>>()?;
        Ok(JobHistory {
            job_id,
            key: j.get("key"),
            phase: phase_of(&j)?,
            state: j.try_get("state")?,
            attempts: j.get::<i64, _>("attempts") as u64,
            preemptions: j.get::<i64, _>("preemptions") as u64,
            expirations: j.get::<i64, _>("expirations") as u64,
            last_reason: reason_of(j.get("last_reason"))?,
            last_error: j.get("last_error"),
            history,
        })
    }

    /// The state, attempts, preemptions and last error of one job (for tests and status).
    pub async fn job_summary(
        &self,
        job_id: JobId,
    ) -> CoordResult<(JobStatus, i64, i64, i64, Option<String>)> {
        let r = sqlx::query(
            "SELECT state, attempts, preemptions, expirations, last_error FROM jobs WHERE id = ?",
        )
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| CoordError::NotFound(format!("job {job_id}")))?;
        Ok((
            r.try_get("state")?,
            r.get("attempts"),
            r.get("preemptions"),
            r.get("expirations"),
            r.get("last_error"),
        ))
    }
}

/// The SLURM ids of a `results` or `workers` row.
pub(super) fn slurm_of(r: &SqliteRow) -> SlurmIds {
    SlurmIds {
        job_id: r.get("slurm_job_id"),
        array_job_id: r.get("slurm_array_job_id"),
        array_task_id: r.get("slurm_array_task_id"),
        restart_count: r.get::<i64, _>("slurm_restart_count") as u32,
    }
}

/// A reason the store itself wrote.
pub(super) fn reason_of(name: Option<String>) -> CoordResult<Option<Reason>> {
    name.map(|n| Reason::parse(&n).map_err(|e| CoordError::Internal(format!("stored row: {e}"))))
        .transpose()
}

/// The phase of a row, which the store itself wrote.
/// A row of `workers` as a record: alive when seen within `alive_within_ms` of `now`.
pub(super) fn worker_of(
    r: &SqliteRow,
    leases: u64,
    alive_within_ms: Millis,
    now: Millis,
) -> WorkerRecord {
    let last: i64 = r.get("last_seen_ms");
    WorkerRecord {
        worker_id: r.get("id"),
        registration: WorkerRegistration {
            host: r.get("host"),
            pid: r.get::<i64, _>("pid") as u32,
            threads: r.get::<i64, _>("threads") as u32,
            slurm: slurm_of(r),
            build: r.get("build"),
            secret_sha256: None,
        },
        last_seen_ms: last,
        alive: Millis::new(last) > now - alive_within_ms,
        leases,
    }
}

/// A stored result as export reads it: `j.id`, `j.key` and the result's columns.
pub(super) fn record_of(r: &SqliteRow) -> CoordResult<ResultRecord> {
    Ok(ResultRecord {
        job_id: r.try_get("id")?,
        job_key: r.get("key"),
        phase: phase_of(r)?,
        result_json: r.get("payload"),
        blob: r.get("blob"),
        attempt: r.get::<i64, _>("attempt") as u32,
        worker_id: r.try_get("worker_id")?,
        provenance: Provenance {
            host: r.get("host"),
            slurm: slurm_of(r),
            cpu_seconds: r.get("cpu_seconds"),
            wall_seconds: r.get("wall_seconds"),
            build: r.get("build"),
            cpu: r.get("cpu"),
            isa: r.get("isa"),
        },
        stored_ms: r.get("created_ms"),
        origin: r.get("origin"),
    })
}

fn phase_of(r: &SqliteRow) -> CoordResult<Phase> {
    let name: String = r.get("phase");
    Phase::parse(&name).map_err(|e| CoordError::Internal(format!("stored row: {e}")))
}
