//! The dashboard's views of a campaign, each bounded so that a page costs the same at a
//! hundred jobs and at the paper's 134,601: lists are pages of at most [`MAX_PAGE`] rows
//! walked along an index, aggregates are counts over an index (results by time, jobs by
//! state, the partial index of jobs with an error of migration 0007).

use sqlx::Row;

use super::queries::{reason_of, worker_of};
use super::Reader;
use crate::error::{CoordError, CoordResult};
use crate::ids::{JobId, WorkerId};
use crate::millis::Millis;
use crate::records::{ErrorGroup, JobLine, MinuteCount, ResultRecord, WorkerView};

/// The most rows one page may ask for.
pub const MAX_PAGE: u32 = 500;
/// The most results one call of [`Store::results_since`] reads.
pub const MAX_RESULTS: u32 = 5_000;
/// The most distinct error messages shown.
const MAX_ERROR_GROUPS: i64 = 50;
/// The most jobs listed per worker.
const MAX_JOBS_PER_WORKER: usize = 20;

impl Reader {
    /// Up to `limit` results in the order they were stored, after the one numbered
    /// `after` in that order (0 from the start), each with its number: one range of the
    /// `results_in_order` index per call (migration 0011: the order of the writer's
    /// commits, so a reader that has passed a number never misses a result stored
    /// later). A job whose result is stored again (after a resubmission) comes again,
    /// later.
    pub async fn results_since(
        &self,
        after: u64,
        limit: u32,
    ) -> CoordResult<Vec<(u64, ResultRecord)>> {
        let (slot, path) = (self.follow.clone(), self.path.clone());
        let limit = limit.min(MAX_RESULTS);
        tokio::task::spawn_blocking(move || super::bulk::since(&slot, &path, after, limit))
            .await
            .map_err(|e| CoordError::Internal(format!("reading results: {e}")))?
    }

    /// Results stored per minute over the `minutes` minutes before `now`, oldest first;
    /// minutes without results are left out.
    pub async fn results_per_minute(
        &self,
        minutes: u32,
        now: Millis,
    ) -> CoordResult<Vec<MinuteCount>> {
        let since = now - Millis::from_secs(60) * i64::from(minutes.min(24 * 60));
        let rows: Vec<(i64, i64)> = sqlx::query_as(
            "SELECT created_ms / 60000 AS m, COUNT(*) FROM results WHERE created_ms > ? GROUP BY m ORDER BY m",
        )
        .bind(since)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|(m, n)| MinuteCount {
                minute_ms: m * 60_000,
                results: n as u64,
            })
            .collect())
    }

    /// One page of workers, newest first, with the jobs each holds now; and how many
    /// workers there are.
    pub async fn workers_page(
        &self,
        offset: u32,
        limit: u32,
        alive_within_ms: Millis,
        now: Millis,
    ) -> CoordResult<(Vec<WorkerView>, u64)> {
        let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM workers")
            .fetch_one(&self.pool)
            .await?;
        let rows = sqlx::query("SELECT * FROM workers ORDER BY id DESC LIMIT ? OFFSET ?")
            .bind(i64::from(limit.min(MAX_PAGE)))
            .bind(i64::from(offset))
            .fetch_all(&self.pool)
            .await?;
        let mut page: Vec<WorkerView> = rows
            .into_iter()
            .map(|r| WorkerView {
                worker: worker_of(&r, 0, alive_within_ms, now),
                jobs: Vec::new(),
            })
            .collect();
        if let (Some(hi), Some(lo)) = (
            page.first().map(|w| w.worker.worker_id),
            page.last().map(|w| w.worker.worker_id),
        ) {
            // The live leases of the page's workers: one walk of the live-lease index.
            let held: Vec<(WorkerId, JobId)> = sqlx::query_as(
                "SELECT worker_id, job_id FROM leases WHERE state = 'live' AND worker_id BETWEEN ? AND ? ORDER BY job_id",
            )
            .bind(lo)
            .bind(hi)
            .fetch_all(&self.pool)
            .await?;
            for (worker, job) in held {
                if let Some(w) = page.iter_mut().find(|w| w.worker.worker_id == worker) {
                    w.worker.leases += 1;
                    if w.jobs.len() < MAX_JOBS_PER_WORKER {
                        w.jobs.push(job);
                    }
                }
            }
        }
        Ok((page, total as u64))
    }

    /// Jobs grouped by their latest error message, most jobs first (at most fifty groups).
    pub async fn error_groups(&self) -> CoordResult<Vec<ErrorGroup>> {
        let rows: Vec<(String, i64, JobId)> = sqlx::query_as(
            "SELECT last_error, COUNT(*) AS n, MIN(id) FROM jobs WHERE last_error IS NOT NULL
             GROUP BY last_error ORDER BY n DESC, MIN(id) LIMIT ?",
        )
        .bind(MAX_ERROR_GROUPS)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|(error, n, first)| ErrorGroup {
                error,
                jobs: n as u64,
                first_job: first,
            })
            .collect())
    }

    /// One page of the jobs that have an error or ended without a result at least once,
    /// by id; and how many there are.
    pub async fn troubled_jobs(&self, offset: u32, limit: u32) -> CoordResult<(Vec<JobLine>, u64)> {
        let total: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE last_error IS NOT NULL OR last_reason IS NOT NULL",
        )
        .fetch_one(&self.pool)
        .await?;
        let rows = sqlx::query(
            "SELECT id, key, state, attempts, last_reason, last_error FROM jobs
             WHERE last_error IS NOT NULL OR last_reason IS NOT NULL ORDER BY id LIMIT ? OFFSET ?",
        )
        .bind(i64::from(limit.min(MAX_PAGE)))
        .bind(i64::from(offset))
        .fetch_all(&self.pool)
        .await?;
        let lines = rows
            .into_iter()
            .map(|r| {
                Ok(JobLine {
                    job_id: r.try_get("id")?,
                    key: r.get("key"),
                    state: r.try_get("state")?,
                    attempts: r.get::<i64, _>("attempts") as u64,
                    last_reason: reason_of(r.get("last_reason"))?,
                    last_error: r.get("last_error"),
                })
            })
            .collect::<CoordResult<Vec<_>>>()?;
        Ok((lines, total as u64))
    }
}
