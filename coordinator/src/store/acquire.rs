//! Granting leases for a whole group of acquire requests at once: one walk of the pending
//! jobs in id order, one INSERT of every lease, one UPDATE of every job, one SELECT of
//! their checkpoints. The jobs are dealt to the requests in arrival order, exactly as if
//! the requests had run one after the other.

use std::collections::{HashMap, HashSet};

use sqlx::sqlite::SqliteRow;
use sqlx::{Row, Sqlite, Transaction};

use crate::error::{CoordError, CoordResult};
use crate::ids::{JobId, LeaseId, WorkerId};
use crate::millis::Millis;
use crate::records::Lease;

/// The most bytes of specs and checkpoints one acquire reply carries, a quarter of what a
/// worker accepts in one message (64 MiB). A checkpoint may be up to 32 MiB (the
/// coordinator's request limit), so a few resumed jobs dealt to one reply could have
/// made it undecodable and lost every lease in it until they expired (issue 28, finding
/// 14); a request gets jobs until the next would pass this budget, and always one.
pub const REPLY_BYTES_BUDGET: i64 = 16 << 20;

/// One acquire request as the group writer holds it.
#[derive(Debug, Clone)]
pub(super) struct AcquireRequest {
    /// The asking worker.
    pub worker_id: WorkerId,
    /// Most leases wanted.
    pub max: u32,
    /// Seconds the worker has left (0: no limit).
    pub remaining_s: u64,
    /// When the request arrived.
    pub now: Millis,
    /// Expiry of the leases it is granted.
    pub expires_ms: Millis,
}

/// A JSON array of `values`. Id lists and per-row values travel to SQLite as one JSON text
/// read with `json_each`, so every statement's text is fixed and prepared once, whatever
/// the size of the group.
pub(super) fn json<T: serde::Serialize + ?Sized>(values: &T) -> String {
    serde_json::to_string(values).unwrap_or_else(|_| "[]".into())
}

/// Phases whose finished jobs took longer on average than `remaining_s` seconds.
async fn too_long_phases(
    tx: &mut Transaction<'_, Sqlite>,
    limits: &[u64],
) -> CoordResult<Vec<(String, f64)>> {
    if limits.iter().all(|&s| s == 0) {
        return Ok(Vec::new());
    }
    let rows = sqlx::query("SELECT phase, AVG(wall_seconds) AS w FROM results GROUP BY phase")
        .fetch_all(&mut **tx)
        .await?;
    Ok(rows.iter().map(|r| (r.get("phase"), r.get("w"))).collect())
}

/// A pending job as the dealing sees it: its phase and its size in a reply.
#[derive(Debug, Clone)]
struct Candidate<'a> {
    phase: &'a str,
    bytes: i64,
}

/// One acquire request as the dealing sees it.
#[derive(Debug, Clone, Copy)]
struct Ask {
    /// Its worker is registered (an unknown worker is dealt nothing).
    known: bool,
    /// Most leases wanted.
    max: usize,
    /// Seconds its worker has left (0: no limit).
    remaining_s: u64,
}

/// Deals the pending jobs (`pending`, oldest first) to the requests in their arrival
/// order: each takes, from the oldest job still free, up to its `max`, skipping jobs of
/// phases whose finished jobs took longer on average (`averages`) than its worker has
/// left, and stops before a job that would pass [`REPLY_BYTES_BUDGET`] (it always gets
/// one). Returns the rows dealt to each request, in order; no row is dealt twice. Pure:
/// the transaction around it reads the rows and writes the leases.
fn deal(pending: &[Candidate], asks: &[Ask], averages: &[(String, f64)]) -> Vec<Vec<usize>> {
    let mut taken = vec![false; pending.len()];
    let mut first_free = 0; // every row before it is taken
    let mut dealt: Vec<Vec<usize>> = Vec::with_capacity(asks.len());
    for r in asks {
        let mut mine = Vec::new();
        let mut bytes = 0i64;
        if r.known {
            let skip: Vec<&str> = averages
                .iter()
                .filter(|(_, w)| r.remaining_s > 0 && *w > r.remaining_s as f64)
                .map(|(p, _)| p.as_str())
                .collect();
            while first_free < taken.len() && taken[first_free] {
                first_free += 1;
            }
            for (i, job) in pending.iter().enumerate().skip(first_free) {
                if mine.len() == r.max {
                    break;
                }
                if !taken[i] && !skip.contains(&job.phase) {
                    if !mine.is_empty() && bytes + job.bytes > REPLY_BYTES_BUDGET {
                        break;
                    }
                    bytes += job.bytes;
                    taken[i] = true;
                    mine.push(i);
                }
            }
        }
        dealt.push(mine);
    }
    dealt
}

/// The registered workers among the requests', each marked seen at its latest request.
async fn known_workers(
    tx: &mut Transaction<'_, Sqlite>,
    reqs: &[AcquireRequest],
) -> CoordResult<HashSet<WorkerId>> {
    let worker_ids: Vec<WorkerId> = reqs.iter().map(|r| r.worker_id).collect();
    let known: HashSet<WorkerId> = sqlx::query_scalar::<_, WorkerId>(
        "SELECT id FROM workers WHERE id IN (SELECT value FROM json_each(?))",
    )
    .bind(json(&worker_ids))
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .collect();
    let mut last_seen: HashMap<WorkerId, Millis> = HashMap::new();
    for r in reqs.iter().filter(|r| known.contains(&r.worker_id)) {
        let t = last_seen.entry(r.worker_id).or_insert(r.now);
        *t = (*t).max(r.now);
    }
    if !last_seen.is_empty() {
        sqlx::query("UPDATE workers SET last_seen_ms = v.value->>1 FROM json_each(?) v WHERE workers.id = v.value->>0")
            .bind(json(&last_seen.into_iter().collect::<Vec<_>>()))
            .execute(&mut **tx)
            .await?;
    }
    Ok(known)
}

/// Grants leases to every request of `reqs`; each gets its own answer.
pub(super) async fn acquire_group(
    tx: &mut Transaction<'_, Sqlite>,
    reqs: &[AcquireRequest],
) -> CoordResult<Vec<CoordResult<Vec<Lease>>>> {
    let known = known_workers(tx, reqs).await?;
    let averages =
        too_long_phases(tx, &reqs.iter().map(|r| r.remaining_s).collect::<Vec<_>>()).await?;
    let pending = pending_jobs(tx, reqs, &known, averages.len()).await?;
    let candidates: Vec<Candidate> = pending
        .iter()
        .map(|row| {
            Ok(Candidate {
                phase: row.try_get("phase")?,
                bytes: row.try_get("bytes")?,
            })
        })
        .collect::<CoordResult<_>>()?;
    let asks: Vec<Ask> = reqs
        .iter()
        .map(|r| Ask {
            known: known.contains(&r.worker_id),
            max: r.max as usize,
            remaining_s: r.remaining_s,
        })
        .collect();
    let dealt = deal(&candidates, &asks, &averages);
    let granted = grant(tx, reqs, &pending, &dealt).await?;
    reqs.iter()
        .zip(dealt)
        .map(|(r, rows)| {
            if !known.contains(&r.worker_id) {
                return Ok(Err(CoordError::NotFound(format!(
                    "worker {} (register first)",
                    r.worker_id
                ))));
            }
            let leases = rows.into_iter().map(|i| granted.lease(r, &pending[i]));
            Ok(Ok(leases.collect::<CoordResult<_>>()?))
        })
        .collect()
}

/// The pending jobs the group may be dealt, oldest first, with their size in a reply
/// (spec, identity and checkpoint): as many as the known workers want, and a margin for
/// requests that skip the phases of `skipped_phases` (they may pass over some rows).
async fn pending_jobs(
    tx: &mut Transaction<'_, Sqlite>,
    reqs: &[AcquireRequest],
    known: &HashSet<WorkerId>,
    skipped_phases: usize,
) -> CoordResult<Vec<SqliteRow>> {
    let wanted: i64 = reqs
        .iter()
        .filter(|r| known.contains(&r.worker_id))
        .map(|r| i64::from(r.max))
        .sum();
    if wanted == 0 {
        return Ok(Vec::new());
    }
    let margin = 64 * skipped_phases as i64 * reqs.len() as i64;
    let since = reqs.iter().map(|r| r.now).min().unwrap_or(Millis::ZERO);
    Ok(sqlx::query(
        "SELECT j.id, j.identity, j.phase, j.spec, j.leases, c.seed,
                length(j.spec) + length(j.identity) + COALESCE((SELECT length(k.data) FROM \
         checkpoints k WHERE k.job_id = j.id), 0) AS bytes
         FROM jobs j JOIN campaigns c ON c.id = j.campaign_id
         WHERE j.state = 'pending' AND j.not_before_ms <= ? ORDER BY j.id LIMIT ?",
    )
    .bind(since)
    .bind((wanted + margin).min(200_000))
    .fetch_all(&mut **tx)
    .await?)
}

/// The leases granted to a group: each dealt job's lease and its checkpoint, if any.
struct Granted {
    lease_of: HashMap<JobId, LeaseId>,
    checkpoints: HashMap<JobId, Vec<u8>>,
}

impl Granted {
    /// The lease of the pending job `row` as its request `r` is answered.
    fn lease(&self, r: &AcquireRequest, row: &SqliteRow) -> CoordResult<Lease> {
        let job_id: JobId = row.try_get("id")?;
        let lease_id = self.lease_of.get(&job_id).ok_or_else(|| {
            CoordError::Internal(format!("job {job_id} was dealt but granted no lease"))
        })?;
        Ok(Lease {
            lease_id: lease_id.get(),
            job_id: job_id.get(),
            identity: row.try_get("identity")?,
            attempt: (row.try_get::<i64, _>("leases")? + 1) as u32,
            spec_json: row.try_get("spec")?,
            checkpoint: self.checkpoints.get(&job_id).cloned().unwrap_or_default(),
            expires_ms: r.expires_ms.get(),
            campaign_seed: row.try_get::<i64, _>("seed")? as u64,
        })
    }
}

/// Writes the leases of `dealt` (the rows of `pending` each request was dealt): one
/// INSERT of every lease, one UPDATE of every job, one SELECT of their checkpoints.
async fn grant(
    tx: &mut Transaction<'_, Sqlite>,
    reqs: &[AcquireRequest],
    pending: &[SqliteRow],
    dealt: &[Vec<usize>],
) -> CoordResult<Granted> {
    let mut granted = Granted {
        lease_of: HashMap::new(),
        checkpoints: HashMap::new(),
    };
    // (request, row) per lease, in dealing order.
    let chosen: Vec<(&AcquireRequest, &SqliteRow)> = dealt
        .iter()
        .enumerate()
        .flat_map(|(q, rows)| rows.iter().map(move |&i| (&reqs[q], &pending[i])))
        .collect();
    if chosen.is_empty() {
        return Ok(granted);
    }
    // (job, attempt, worker, granted, expires) per lease.
    let rows: Vec<(JobId, i64, WorkerId, Millis, Millis)> = chosen
        .iter()
        .map(|&(r, row)| {
            Ok((
                row.try_get("id")?,
                row.try_get::<i64, _>("leases")? + 1,
                r.worker_id,
                r.now,
                r.expires_ms,
            ))
        })
        .collect::<CoordResult<_>>()?;
    let inserted = sqlx::query(
        "INSERT INTO leases (job_id, attempt, worker_id, granted_ms, expires_ms, \
         last_heartbeat_ms, state, granted_epoch, epoch)
         SELECT value->>0, value->>1, value->>2, value->>3, value->>4, value->>3, 'live', e.n, e.n \
         FROM json_each(?), (SELECT COALESCE(MAX(epoch), 0) AS n FROM epochs) e
         RETURNING id, job_id",
    )
    .bind(json(&rows))
    .fetch_all(&mut **tx)
    .await?;
    for row in inserted {
        granted
            .lease_of
            .insert(row.try_get("job_id")?, row.try_get("id")?);
    }
    if granted.lease_of.len() != chosen.len() {
        return Err(CoordError::Internal(format!(
            "{} leases inserted for {} jobs",
            granted.lease_of.len(),
            chosen.len()
        )));
    }
    let leased: Vec<(JobId, Option<LeaseId>, Millis)> = rows
        .iter()
        .map(|&(job, _, _, now, _)| (job, granted.lease_of.get(&job).copied(), now))
        .collect();
    sqlx::query(
        "UPDATE jobs SET state = 'leased', leases = leases + 1, current_lease = v.value->>1, \
         updated_ms = v.value->>2
         FROM json_each(?) v WHERE jobs.id = v.value->>0",
    )
    .bind(json(&leased))
    .execute(&mut **tx)
    .await?;
    let jobs: Vec<JobId> = granted.lease_of.keys().copied().collect();
    for r in sqlx::query(
        "SELECT job_id, data FROM checkpoints WHERE job_id IN (SELECT value FROM json_each(?))",
    )
    .bind(json(&jobs))
    .fetch_all(&mut **tx)
    .await?
    {
        granted
            .checkpoints
            .insert(r.try_get("job_id")?, r.try_get("data")?);
    }
    Ok(granted)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs(phases: &[&'static str], bytes: i64) -> Vec<Candidate<'static>> {
        phases
            .iter()
            .map(|&phase| Candidate { phase, bytes })
            .collect()
    }

    fn ask(max: usize, remaining_s: u64) -> Ask {
        Ask {
            known: true,
            max,
            remaining_s,
        }
    }

    #[test]
    fn jobs_are_dealt_oldest_first_in_arrival_order_and_never_twice() {
        let pending = jobs(&["sweep"; 6], 10);
        let unknown = Ask {
            known: false,
            ..ask(5, 0)
        };
        let dealt = deal(&pending, &[ask(2, 0), unknown, ask(3, 0), ask(4, 0)], &[]);
        assert_eq!(dealt, vec![vec![0, 1], vec![], vec![2, 3, 4], vec![5]]);
    }

    #[test]
    fn a_worker_short_of_time_skips_the_long_phases_and_the_rest_take_them() {
        let pending = jobs(&["training", "sweep", "training", "sweep"], 10);
        let averages = vec![("sweep".to_string(), 100.0)];
        // 50 s left: no sweep (100 s on average); no limit: the oldest left.
        let dealt = deal(&pending, &[ask(4, 50), ask(1, 0), ask(1, 500)], &averages);
        assert_eq!(dealt, vec![vec![0, 2], vec![1], vec![3]]);
    }

    #[test]
    fn a_reply_stops_before_the_byte_budget_but_always_carries_one_job() {
        let big = REPLY_BYTES_BUDGET / 2 + 1;
        let pending = jobs(&["training"; 3], big);
        let dealt = deal(&pending, &[ask(3, 0), ask(3, 0)], &[]);
        assert_eq!(dealt, vec![vec![0], vec![1]]);
        let huge = jobs(&["training"; 2], REPLY_BYTES_BUDGET * 2);
        assert_eq!(deal(&huge, &[ask(2, 0)], &[]), vec![vec![0]]);
    }
}
