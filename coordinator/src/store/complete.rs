//! Storing the results of a whole group of completion requests at once. Every result is
//! fenced on its own (its worker, its lease, its time) and gets its own answer; the
//! accepted ones are written with one multi-row INSERT of results per chunk and one
//! UPDATE each of jobs and leases.

use std::collections::{HashMap, HashSet};

use sqlx::sqlite::SqliteRow;
use sqlx::{QueryBuilder, Row, Sqlite, Transaction};

use super::acquire::json;
use super::leases::view_of;
use crate::error::{CoordError, CoordResult};
use crate::ids::{JobId, LeaseId, WorkerId};
use crate::lease;
use crate::millis::Millis;
use crate::records::Completion;

/// Results per multi-row INSERT (16 bound values each, far below SQLite's limit).
const CHUNK: usize = 500;

/// One result as the group writer holds it.
#[derive(Debug, Clone)]
pub(super) struct CompleteItem {
    /// The sending worker.
    pub worker_id: WorkerId,
    /// The result.
    pub completion: Completion,
    /// When the request arrived.
    pub now: Millis,
}

/// A result that passed fencing: the item, its job and the lease's attempt number.
struct Accepted<'a> {
    item: &'a CompleteItem,
    job: JobId,
    attempt: i64,
}

/// Stores every result of `items`; answers `Ok(true)` for a harmless duplicate (the same
/// lease's result again), `Ok(false)` for a newly stored result, or why it was refused.
pub(super) async fn complete_group(
    tx: &mut Transaction<'_, Sqlite>,
    items: &[&CompleteItem],
) -> CoordResult<Vec<CoordResult<bool>>> {
    let leases: Vec<LeaseId> = items.iter().map(|i| i.completion.lease_id).collect();
    let rows: HashMap<LeaseId, SqliteRow> = sqlx::query(
        "SELECT l.id, l.worker_id, l.expires_ms, l.state AS lstate, l.attempt, l.job_id, j.current_lease, j.state AS jstate,
         j.phase FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.id IN (SELECT value FROM json_each(?))",
    )
    .bind(json(&leases))
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .map(|r| Ok((r.try_get("id")?, r)))
    .collect::<CoordResult<_>>()?;
    let mut answers: Vec<Option<CoordResult<bool>>> = Vec::with_capacity(items.len());
    let mut accepted: Vec<Accepted> = Vec::new();
    let mut seen = HashSet::new();
    for &item in items {
        let c = &item.completion;
        let row = rows.get(&c.lease_id);
        let view = row.map(view_of).transpose()?;
        match lease::fence(view.as_ref(), item.worker_id, item.now) {
            Ok(()) if !seen.insert(c.lease_id) => answers.push(Some(Ok(true))),
            Ok(()) => {
                let r = row.expect("fenced-in lease");
                let phase: String = r.get("phase");
                if phase != c.phase.name() {
                    answers.push(Some(Err(CoordError::InvalidArgument(format!(
                        "a {} result for a {phase} job",
                        c.phase
                    )))));
                    continue;
                }
                accepted.push(Accepted {
                    item,
                    job: r.try_get("job_id")?,
                    attempt: r.try_get("attempt")?,
                });
                answers.push(None);
            }
            Err(reason) => {
                let same: Option<JobId> =
                    sqlx::query_scalar("SELECT job_id FROM results WHERE lease_id = ?")
                        .bind(c.lease_id)
                        .fetch_optional(&mut **tx)
                        .await?;
                answers.push(Some(if same.is_some() {
                    Ok(true)
                } else {
                    Err(CoordError::Fenced {
                        lease: c.lease_id,
                        reason,
                    })
                }));
            }
        }
    }
    for chunk in accepted.chunks(CHUNK) {
        store_chunk(tx, chunk).await?;
    }
    Ok(answers
        .into_iter()
        .map(|a| a.unwrap_or(Ok(false)))
        .collect())
}

/// The number the next stored result takes (migration 0011): one more than the largest
/// stored, read inside the writer's transaction, so numbers follow the commits.
pub(super) async fn next_stored_order(tx: &mut Transaction<'_, Sqlite>) -> CoordResult<i64> {
    let last: i64 = sqlx::query_scalar("SELECT COALESCE(MAX(stored_order), 0) FROM results")
        .fetch_one(&mut **tx)
        .await?;
    Ok(last + 1)
}

/// Writes accepted results: CPU time of earlier attempts carried over from the job's
/// checkpoint, the result rows, the jobs done, the leases done, the checkpoints gone.
async fn store_chunk(tx: &mut Transaction<'_, Sqlite>, chunk: &[Accepted<'_>]) -> CoordResult<()> {
    let lease_of: HashMap<JobId, LeaseId> = chunk
        .iter()
        .map(|a| (a.job, a.item.completion.lease_id))
        .collect();
    let jobs: Vec<JobId> = chunk.iter().map(|a| a.job).collect();
    let mut prior: HashMap<JobId, f64> = HashMap::new();
    for r in sqlx::query(
        "SELECT job_id, lease_id, cpu_seconds, base_cpu_seconds FROM checkpoints WHERE job_id IN (SELECT value FROM json_each(?))",
    )
    .bind(json(&jobs))
    .fetch_all(&mut **tx)
    .await?
    {
        let job: JobId = r.try_get("job_id")?;
        let base: f64 = r.try_get("base_cpu_seconds")?;
        // A checkpoint of this very lease holds only the earlier attempts' time as its base.
        let carried = if Some(&r.try_get::<LeaseId, _>("lease_id")?) == lease_of.get(&job) { base } else { base + r.get::<f64, _>("cpu_seconds") };
        prior.insert(job, carried);
    }
    let first = next_stored_order(tx).await?;
    let mut insert = QueryBuilder::<Sqlite>::new(
        "INSERT INTO results (job_id, lease_id, phase, payload, blob, worker_id, host, slurm_job_id, slurm_array_job_id,
         slurm_array_task_id, slurm_restart_count, attempt, cpu_seconds, wall_seconds, build, cpu, isa, created_ms, stored_order) ",
    );
    let numbered = chunk.iter().zip(first..);
    insert.push_values(numbered, |mut b, (a, order)| {
        let item: &CompleteItem = a.item;
        let c = &item.completion;
        let p = &c.provenance;
        b.push_bind(a.job)
            .push_bind(c.lease_id)
            .push_bind(c.phase.name())
            .push_bind(&c.payload)
            .push_bind(&c.blob)
            .push_bind(a.item.worker_id)
            .push_bind(&p.host)
            .push_bind(&p.slurm.job_id)
            .push_bind(&p.slurm.array_job_id)
            .push_bind(&p.slurm.array_task_id)
            .push_bind(p.slurm.restart_count as i64)
            .push_bind(a.attempt)
            .push_bind(p.cpu_seconds + prior.get(&a.job).copied().unwrap_or(0.0))
            .push_bind(p.wall_seconds)
            .push_bind(&p.build)
            .push_bind(&p.cpu)
            .push_bind(&p.isa)
            .push_bind(a.item.now)
            .push_bind(order);
    });
    insert.build().persistent(false).execute(&mut **tx).await?;
    let done: Vec<(JobId, Millis)> = chunk.iter().map(|a| (a.job, a.item.now)).collect();
    sqlx::query(
        "UPDATE jobs SET state = 'done', current_lease = NULL, updated_ms = v.value->>1 FROM json_each(?) v WHERE jobs.id = v.value->>0",
    )
    .bind(json(&done))
    .execute(&mut **tx)
    .await?;
    let leases: Vec<LeaseId> = chunk.iter().map(|a| a.item.completion.lease_id).collect();
    sqlx::query("UPDATE leases SET state = 'done' WHERE id IN (SELECT value FROM json_each(?))")
        .bind(json(&leases))
        .execute(&mut **tx)
        .await?;
    super::epochs::adopt(tx, &leases).await?;
    sqlx::query(
        "UPDATE results SET epoch = (SELECT COALESCE(MAX(epoch), 0) FROM epochs) \
         WHERE job_id IN (SELECT value FROM json_each(?))",
    )
    .bind(json(&jobs))
    .execute(&mut **tx)
    .await?;
    if !prior.is_empty() {
        let gone: Vec<JobId> = prior.keys().copied().collect();
        sqlx::query("DELETE FROM checkpoints WHERE job_id IN (SELECT value FROM json_each(?))")
            .bind(json(&gone))
            .execute(&mut **tx)
            .await?;
    }
    Ok(())
}
