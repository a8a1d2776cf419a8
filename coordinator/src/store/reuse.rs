//! Exact reuse: the results of a database by their jobs' content keys, the pending jobs
//! of this one by theirs, and the adoption of a found result as a pending job's own,
//! marked with its origin. A content key (`digest::content_key`) names what a job
//! computes, so an adopted result is the result this job would have computed.

use sqlx::sqlite::SqliteRow;
use sqlx::Row;

use super::queries::record_of;
use super::{Reader, Store};
use crate::digest::content_key;
use crate::error::{CoordError, CoordResult};
use crate::ids::JobId;
use crate::millis::Millis;
use crate::records::ResultRecord;
use goodbody_common::job::JobSpec;

/// A job with what its content key is made of.
#[derive(Debug, Clone)]
pub struct JobContent {
    /// Its id.
    pub id: JobId,
    /// Its key (`campaign:identity`).
    pub key: String,
    /// Its identity.
    pub identity: String,
    /// Its spec.
    pub spec: JobSpec,
    /// Its campaign's seed.
    pub seed: u64,
    /// Its content key.
    pub content_key: String,
}

/// A row's job (`id`, `key`, `identity`, `spec`, and its campaign's `seed`) with its
/// content key: the one reading both queries share.
fn job_content(r: &SqliteRow) -> CoordResult<JobContent> {
    let key: String = r.get("key");
    let spec = spec_of(r.get("spec"), &key)?;
    let seed = r.get::<i64, _>("seed") as u64;
    let identity: String = r.get("identity");
    Ok(JobContent {
        id: r.try_get("id")?,
        content_key: content_key(&spec, seed, &identity),
        key,
        identity,
        spec,
        seed,
    })
}

fn spec_of(text: &str, key: &str) -> CoordResult<JobSpec> {
    serde_json::from_str(text)
        .map_err(|e| CoordError::Internal(format!("stored spec of job {key} is unreadable: {e}")))
}

impl Reader {
    /// Every stored result with its job's content key, in job order.
    pub async fn results_by_content(&self) -> CoordResult<Vec<(String, ResultRecord)>> {
        let rows = sqlx::query(
            "SELECT j.id, j.key, j.identity, j.spec, c.seed, r.phase, r.payload, r.blob, r.attempt, r.worker_id, r.host,
             r.slurm_job_id, r.slurm_array_job_id, r.slurm_array_task_id, r.slurm_restart_count, r.cpu_seconds,
             r.wall_seconds, r.build, r.cpu, r.isa, r.created_ms, r.origin
             FROM results r JOIN jobs j ON j.id = r.job_id JOIN campaigns c ON c.id = j.campaign_id ORDER BY j.id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok((job_content(r)?.content_key, record_of(r)?)))
            .collect()
    }

    /// This database's jobs (its pending ones only, with `pending_only`) with their
    /// specs and content keys, in job order.
    pub async fn job_contents(&self, pending_only: bool) -> CoordResult<Vec<JobContent>> {
        let rows = sqlx::query(
            "SELECT j.id, j.key, j.identity, j.spec, c.seed FROM jobs j JOIN campaigns c ON c.id = j.campaign_id
             WHERE (? = 0 OR j.state = 'pending') ORDER BY j.id",
        )
        .bind(i64::from(pending_only))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(job_content).collect()
    }
}

impl Store {
    /// Stores each `(job id, result)` as that pending job's result, taken from `origin`,
    /// in one transaction; a job no longer pending is left alone. Returns how many were
    /// adopted.
    pub async fn adopt(
        &self,
        found: &[(JobId, &ResultRecord)],
        origin: &str,
        now: Millis,
    ) -> CoordResult<u64> {
        self.space.check()?;
        let mut tx = self.pool.begin().await?;
        let mut adopted = 0;
        let mut order = super::complete::next_stored_order(&mut tx).await?;
        for (job, r) in found {
            let p = &r.provenance;
            let changed = sqlx::query(
                "UPDATE jobs SET state = 'done', current_lease = NULL, updated_ms = ? WHERE id = ? AND state = 'pending'",
            )
            .bind(now)
            .bind(*job)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            if changed == 0 {
                continue;
            }
            sqlx::query(
                "INSERT INTO results (job_id, lease_id, phase, payload, blob, worker_id, host, slurm_job_id, slurm_array_job_id,
                 slurm_array_task_id, slurm_restart_count, attempt, cpu_seconds, wall_seconds, build, cpu, isa, created_ms, origin, stored_order)
                 VALUES (?, 0, ?, ?, ?, 0, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(*job)
            .bind(r.phase.name())
            .bind(&r.result_json)
            .bind(&r.blob)
            .bind(&p.host)
            .bind(&p.slurm.job_id)
            .bind(&p.slurm.array_job_id)
            .bind(&p.slurm.array_task_id)
            .bind(i64::from(p.slurm.restart_count))
            .bind(i64::from(r.attempt))
            .bind(p.cpu_seconds)
            .bind(p.wall_seconds)
            .bind(&p.build)
            .bind(&p.cpu)
            .bind(&p.isa)
            .bind(now)
            .bind(origin)
            .bind(order)
            .execute(&mut *tx)
            .await?;
            order += 1;
            adopted += 1;
        }
        tx.commit().await?;
        self.durable().await?;
        if adopted > 0 {
            self.stored.send_modify(|n| *n += 1);
        }
        Ok(adopted)
    }
}
