//! Submitting a campaign: its row, then every job not stored yet, in the campaign's
//! order (job ids are that order, which is the order jobs are leased in).
//!
//! Jobs go to SQLite in chunks: one query reads the chunk's jobs already stored (its keys
//! as one JSON text through `json_each`, as the group-commit writer does), one multi-row
//! statement inserts the new ones. The paper's 134,601 jobs were two statements each
//! before, each a round trip to SQLite's thread. A job already stored with another spec
//! refuses the whole submission, and the transaction rolls back.

use std::collections::HashMap;
use std::hash::{DefaultHasher, Hash, Hasher};

use goodbody_common::campaign::{Campaign, JobDef};
use goodbody_common::job::JobLabels;
use sqlx::{Row, Sqlite, Transaction};

use crate::error::{CoordError, CoordResult};
use crate::millis::Millis;
use crate::records::{PhaseCount, SubmitSummary};

/// Jobs per statement (13 bound values each: well under SQLite's 32,766).
const CHUNK: usize = 2_000;

/// Stores the campaign `c` and its jobs not stored yet, each with its labels (`labels`).
pub(super) async fn submit(
    tx: &mut Transaction<'_, Sqlite>,
    c: &Campaign,
    source: &str,
    now: Millis,
) -> CoordResult<SubmitSummary> {
    let campaign_id = campaign_row(tx, c, source, now).await?;
    let mut tally = Tally::default();
    for chunk in c.jobs.chunks(CHUNK) {
        let mut rows = Vec::with_capacity(chunk.len());
        for job in chunk {
            let key = format!("{}:{}", c.name, job.identity);
            let spec = serde_json::to_string(&job.spec)
                .map_err(|e| CoordError::Internal(e.to_string()))?;
            let labels = job.spec.labels();
            rows.push(NewJob {
                key,
                job,
                spec,
                labels,
            });
        }
        let stored = stored_specs(tx, &rows).await?;
        let new = tally.take(rows, &stored)?;
        insert(tx, campaign_id, c, new, now).await?;
    }
    Ok(SubmitSummary {
        campaign_id: campaign_id as u64,
        name: c.name.clone(),
        phases: tally.phases,
    })
}

/// The campaign's row: the one stored under its name (refused if its seed differs), or a
/// new one.
async fn campaign_row(
    tx: &mut Transaction<'_, Sqlite>,
    c: &Campaign,
    source: &str,
    now: Millis,
) -> CoordResult<i64> {
    let existing = sqlx::query("SELECT id, seed FROM campaigns WHERE name = ?")
        .bind(&c.name)
        .fetch_optional(&mut **tx)
        .await?;
    Ok(match existing {
        Some(row) => {
            let seed: i64 = row.get("seed");
            if seed as u64 != c.seed {
                return Err(CoordError::FailedPrecondition(format!(
                    "campaign '{}' already exists with seed {seed}; a changed seed would change \
                     every result",
                    c.name
                )));
            }
            row.get("id")
        }
        None => sqlx::query(
            "INSERT INTO campaigns (name, seed, source, created_ms) VALUES (?, ?, ?, ?)",
        )
        .bind(&c.name)
        .bind(c.seed as i64)
        .bind(source)
        .bind(now)
        .execute(&mut **tx)
        .await?
        .last_insert_rowid(),
    })
}

/// A job of the campaign with its key, its spec's JSON and its labels.
struct NewJob<'a> {
    key: String,
    job: &'a JobDef,
    spec: String,
    labels: JobLabels,
}

/// The specs already stored under the keys of `rows`, by key (one query: the keys as one
/// JSON text through `json_each`).
async fn stored_specs(
    tx: &mut Transaction<'_, Sqlite>,
    rows: &[NewJob<'_>],
) -> CoordResult<HashMap<String, String>> {
    let keys = serde_json::to_string(&rows.iter().map(|r| r.key.as_str()).collect::<Vec<_>>())
        .map_err(|e| CoordError::Internal(e.to_string()))?;
    Ok(sqlx::query(
        "SELECT jobs.key, jobs.spec FROM json_each(?) AS e JOIN jobs ON jobs.key = e.value",
    )
    .bind(&keys)
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .map(|r| (r.get("key"), r.get("spec")))
    .collect())
}

/// The count per phase so far, and the jobs this submission adds, by key with their spec's
/// hash: a key listed twice counts once, as one already stored does (and two different
/// specs are refused). No SQL: what the store holds comes in as a map.
#[derive(Default)]
struct Tally {
    phases: Vec<PhaseCount>,
    seen: HashMap<String, u64>,
}

impl Tally {
    /// Counts `rows` and returns those to insert; refuses a key already stored, or listed
    /// before, with another spec.
    fn take<'a>(
        &mut self,
        rows: Vec<NewJob<'a>>,
        stored: &HashMap<String, String>,
    ) -> CoordResult<Vec<NewJob<'a>>> {
        let mut new = Vec::new();
        for row in rows {
            let same = match (stored.get(&row.key), self.seen.get(&row.key)) {
                (Some(p), _) => Some(*p == row.spec),
                (None, Some(h)) => Some(*h == digest(&row.spec)),
                (None, None) => None,
            };
            if same == Some(false) {
                return Err(CoordError::FailedPrecondition(format!(
                    "job {} already exists with different settings; give the changed campaign a \
                     new name",
                    row.key
                )));
            }
            let added = same.is_none();
            match self.phases.iter_mut().find(|p| p.phase == row.job.phase) {
                Some(p) => {
                    p.total += 1;
                    p.added += u64::from(added);
                }
                None => self.phases.push(PhaseCount {
                    phase: row.job.phase,
                    total: 1,
                    added: u64::from(added),
                }),
            }
            if added {
                self.seen.insert(row.key.clone(), digest(&row.spec));
                new.push(row);
            }
        }
        Ok(new)
    }
}

/// A spec's hash, to recognise a key listed twice in one submission.
fn digest(spec: &str) -> u64 {
    let mut h = DefaultHasher::new();
    spec.hash(&mut h);
    h.finish()
}

/// Inserts `new` as pending jobs of the campaign: one multi-row INSERT with bound values
/// (no JSON round trip for the specs); a full chunk's statement text is always the same,
/// so it is prepared once.
async fn insert(
    tx: &mut Transaction<'_, Sqlite>,
    campaign_id: i64,
    c: &Campaign,
    new: Vec<NewJob<'_>>,
    now: Millis,
) -> CoordResult<()> {
    if new.is_empty() {
        return Ok(());
    }
    let mut sql = String::from(
        "INSERT INTO jobs (campaign_id, key, identity, phase, spec, state, max_attempts, \
         backoff_ms, max_oom, max_timeout, max_lost, updated_ms, method, design) VALUES ",
    );
    for i in 0..new.len() {
        sql.push_str(if i == 0 {
            "(?, ?, ?, ?, ?, 'pending', ?, ?, ?, ?, ?, ?, ?, ?)"
        } else {
            ", (?, ?, ?, ?, ?, 'pending', ?, ?, ?, ?, ?, ?, ?, ?)"
        });
    }
    let mut insert = sqlx::query(&sql);
    for row in new {
        let design = super::labels::design_column(&row.labels);
        insert = insert
            .bind(campaign_id)
            .bind(row.key)
            .bind(&row.job.identity)
            .bind(row.job.phase.name())
            .bind(row.spec)
            .bind(c.retry.max_attempts as i64)
            .bind(c.retry.retry_backoff_ms as i64)
            .bind(c.retry.max_oom as i64)
            .bind(c.retry.max_timeout as i64)
            .bind(c.retry.max_lost as i64)
            .bind(now)
            .bind(row.labels.method)
            .bind(design);
    }
    insert.execute(&mut **tx).await?;
    Ok(())
}
