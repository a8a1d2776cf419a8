//! The worker arrays `coordctl alloc` submits, and the one allocator allowed to submit.
//!
//! Why here: an allocator is a process on a login node that may die or be restarted at
//! any moment, and so may the coordinator. Its arrays live in the campaign database, so
//! whichever allocator runs next adopts them instead of submitting them again. Only one
//! allocator submits at a time: [`Store::claim_allocator`] hands out an epoch, and every
//! later write of an allocator ([`Store::allocator_view`], [`Store::put_allocation`])
//! is fenced on it inside its transaction, as a lease fences a worker's result.

use sqlx::Row;

use super::{Reader, Store};
use crate::error::{CoordError, CoordResult};
use crate::millis::Millis;
use crate::records::{Allocation, AllocationCount, AllocationState, AllocatorView};

fn superseded(epoch: u64, current: i64) -> CoordError {
    CoordError::FailedPrecondition(format!(
        "this allocator (epoch {epoch}) was superseded by another coordctl alloc (epoch {current})"
    ))
}

fn allocation_of(r: &sqlx::sqlite::SqliteRow) -> CoordResult<Allocation> {
    let state: String = r.get("state");
    Ok(Allocation {
        id: r.get::<i64, _>("id") as u64,
        name: r.get("name"),
        slurm_job_id: r.get("slurm_job_id"),
        tasks: r.get::<i64, _>("tasks") as u32,
        cpus_per_task: r.get::<i64, _>("cpus_per_task") as u32,
        state: AllocationState::parse(&state)
            .ok_or_else(|| CoordError::Internal(format!("allocation state {state:?}")))?,
        submitted_ms: r.get("submitted_ms"),
        ended_ms: r.get("ended_ms"),
        message: r.get("message"),
        workers: r.get::<i64, _>("workers") as u64,
        leases: r.get::<i64, _>("leases") as u64,
    })
}

/// Allocations per state, in the order of the lifecycle.
pub(super) async fn allocation_counts(
    conn: &mut sqlx::SqliteConnection,
) -> CoordResult<Vec<AllocationCount>> {
    let rows: Vec<(String, i64)> =
        sqlx::query_as("SELECT state, COUNT(*) FROM allocations GROUP BY state")
            .fetch_all(&mut *conn)
            .await?;
    Ok(AllocationState::ALL
        .into_iter()
        .filter_map(|state| {
            let count = rows.iter().find(|(s, _)| s == state.name())?.1 as u64;
            Some(AllocationCount { state, count })
        })
        .collect())
}

/// The columns of an allocation with its workers and their live leases.
const ALLOCATION: &str = "SELECT a.*,
        (SELECT COUNT(*) FROM workers w WHERE a.slurm_job_id <> '' AND w.slurm_array_job_id = a.slurm_job_id) AS workers,
        (SELECT COUNT(*) FROM workers w JOIN leases l ON l.worker_id = w.id
          WHERE a.slurm_job_id <> '' AND w.slurm_array_job_id = a.slurm_job_id AND l.state = 'live') AS leases
     FROM allocations a";

impl Store {
    /// Makes `holder` the allocator and returns its epoch. Refused while another
    /// allocator was seen within its own staleness window (`stale_ms`, which it named
    /// when it claimed), unless `take_over`.
    pub async fn claim_allocator(
        &self,
        holder: &str,
        stale_ms: Millis,
        take_over: bool,
        now: Millis,
    ) -> CoordResult<u64> {
        let mut tx = self.pool.begin().await?;
        let r = sqlx::query("SELECT epoch, holder, seen_ms, stale_ms FROM allocator WHERE id = 1")
            .fetch_one(&mut *tx)
            .await?;
        let (epoch, old, seen, old_stale): (i64, String, Millis, Millis) =
            (r.get(0), r.get(1), r.get(2), r.get(3));
        let ago = now - seen;
        if epoch > 0 && !old.is_empty() && ago < old_stale && !take_over {
            return Err(CoordError::FailedPrecondition(format!(
                "another coordctl alloc ({old}) is running: it was seen {:.0} s ago; stop it, wait {:.0} s, or pass --take-over",
                ago.as_secs_f64(),
                (old_stale - ago).as_secs_f64()
            )));
        }
        let next = epoch + 1;
        sqlx::query(
            "UPDATE allocator SET epoch = ?, holder = ?, seen_ms = ?, stale_ms = ? WHERE id = 1",
        )
        .bind(next)
        .bind(holder)
        .bind(now)
        .bind(stale_ms)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        self.durable().await?;
        Ok(next as u64)
    }

    /// The allocator's view (its open arrays, recent failures, the backlog), recording
    /// that it was seen; refused to a superseded allocator.
    pub async fn allocator_view(&self, epoch: u64, now: Millis) -> CoordResult<AllocatorView> {
        let mut tx = self.pool.begin().await?;
        let r = sqlx::query("SELECT epoch, tag FROM allocator WHERE id = 1")
            .fetch_one(&mut *tx)
            .await?;
        let (current, tag): (i64, String) = (r.get(0), r.get(1));
        if current != epoch as i64 {
            return Err(superseded(epoch, current));
        }
        sqlx::query("UPDATE allocator SET seen_ms = ? WHERE id = 1")
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let open = sqlx::query(&format!(
            "{ALLOCATION} WHERE a.state IN ('submitting', 'queued', 'running') ORDER BY a.id"
        ))
        .fetch_all(&mut *tx)
        .await?
        .iter()
        .map(allocation_of)
        .collect::<CoordResult<Vec<_>>>()?;
        // Failures since the last allocation from which a worker registered (every ended
        // one; an open one once its first worker registered). A task that runs but whose
        // worker never reaches the coordinator does not count as a start.
        let f = sqlx::query(
            "SELECT COUNT(*), COALESCE(MAX(submitted_ms), 0) FROM allocations
             WHERE state IN ('failed_to_start', 'submit_failed')
               AND id > COALESCE((SELECT MAX(a.id) FROM allocations a WHERE a.state = 'ended'
                     OR (a.state IN ('queued', 'running') AND a.slurm_job_id <> ''
                         AND EXISTS (SELECT 1 FROM workers w WHERE w.slurm_array_job_id = a.slurm_job_id))), 0)",
        )
        .fetch_one(&mut *tx)
        .await?;
        let by_state = allocation_counts(&mut tx).await?;
        let jobs = sqlx::query(
            "SELECT COALESCE(SUM(state = 'pending'), 0), COALESCE(SUM(state = 'leased'), 0),
                    EXISTS (SELECT 1 FROM jobs WHERE state IN ('done', 'failed', 'cancelled'))
             FROM jobs WHERE state IN ('pending', 'leased')",
        )
        .fetch_one(&mut *tx)
        .await?;
        tx.commit().await?;
        self.durable().await?;
        Ok(AllocatorView {
            epoch,
            tag,
            open,
            failures_in_a_row: f.get::<i64, _>(0) as u32,
            last_failure_ms: f.get(1),
            by_state,
            pending: jobs.get::<i64, _>(0) as u64,
            leased: jobs.get::<i64, _>(1) as u64,
            any_finished: jobs.get::<i64, _>(2) != 0,
        })
    }

    /// Records a new allocation (`a.id == 0`: its name is assigned here, from the
    /// database's tag and its id) or a change to one; returns it as stored. Fenced on the
    /// allocator's epoch in the same transaction.
    pub async fn put_allocation(
        &self,
        epoch: u64,
        a: &Allocation,
        now: Millis,
    ) -> CoordResult<Allocation> {
        if a.tasks == 0 || a.cpus_per_task == 0 {
            return Err(CoordError::InvalidArgument(
                "an allocation has at least one task and one CPU per task".into(),
            ));
        }
        let mut tx = self.pool.begin().await?;
        let r = sqlx::query("SELECT epoch, tag FROM allocator WHERE id = 1")
            .fetch_one(&mut *tx)
            .await?;
        let (current, tag): (i64, String) = (r.get(0), r.get(1));
        if current != epoch as i64 {
            return Err(superseded(epoch, current));
        }
        let id = if a.id == 0 {
            let id = sqlx::query(
                "INSERT INTO allocations (name, slurm_job_id, tasks, cpus_per_task, state, submitted_ms, ended_ms, message)
                 VALUES ('', ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(&a.slurm_job_id)
            .bind(a.tasks as i64)
            .bind(a.cpus_per_task as i64)
            .bind(a.state.name())
            .bind(now)
            .bind(a.ended_ms)
            .bind(&a.message)
            .execute(&mut *tx)
            .await?
            .last_insert_rowid();
            sqlx::query("UPDATE allocations SET name = ? WHERE id = ?")
                .bind(format!("goodbody-{tag}-{id}"))
                .bind(id)
                .execute(&mut *tx)
                .await?;
            id
        } else {
            let changed = sqlx::query("UPDATE allocations SET slurm_job_id = ?, tasks = ?, state = ?, ended_ms = ?, message = ? WHERE id = ?")
                .bind(&a.slurm_job_id)
                .bind(a.tasks as i64)
                .bind(a.state.name())
                .bind(a.ended_ms)
                .bind(&a.message)
                .bind(a.id as i64)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            if changed == 0 {
                return Err(CoordError::NotFound(format!("allocation {}", a.id)));
            }
            a.id as i64
        };
        sqlx::query("UPDATE allocator SET seen_ms = ? WHERE id = 1")
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let stored = allocation_of(
            &sqlx::query(&format!("{ALLOCATION} WHERE a.id = ?"))
                .bind(id)
                .fetch_one(&mut *tx)
                .await?,
        )?;
        tx.commit().await?;
        self.durable().await?;
        Ok(stored)
    }

    /// The allocator of `epoch` leaves (the next one may claim at once); a superseded
    /// allocator's leaving changes nothing.
    pub async fn release_allocator(&self, epoch: u64) -> CoordResult<()> {
        sqlx::query("UPDATE allocator SET holder = '', seen_ms = 0 WHERE id = 1 AND epoch = ?")
            .bind(epoch as i64)
            .execute(&self.pool)
            .await?;
        Ok(())
    }
}

impl Reader {
    /// Every allocation, newest first (at most `limit`).
    pub async fn allocations(&self, limit: u32) -> CoordResult<Vec<Allocation>> {
        sqlx::query(&format!("{ALLOCATION} ORDER BY a.id DESC LIMIT ?"))
            .bind(limit as i64)
            .fetch_all(&self.pool)
            .await?
            .iter()
            .map(allocation_of)
            .collect()
    }
}
