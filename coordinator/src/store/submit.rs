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

use goodbody_common::campaign::Campaign;
use sqlx::{Row, Sqlite, Transaction};

use crate::error::{CoordError, CoordResult};
use crate::records::{PhaseCount, SubmitSummary};

/// Jobs per statement (13 bound values each: well under SQLite's 32,766).
const CHUNK: usize = 2_000;

/// Stores the campaign `c` and its jobs not stored yet, each with its labels (`labels`).
pub(super) async fn submit(
    tx: &mut Transaction<'_, Sqlite>,
    c: &Campaign,
    source: &str,
    now: i64,
) -> CoordResult<SubmitSummary> {
    let existing = sqlx::query("SELECT id, seed FROM campaigns WHERE name = ?")
        .bind(&c.name)
        .fetch_optional(&mut **tx)
        .await?;
    let campaign_id: i64 = match existing {
        Some(row) => {
            let seed: i64 = row.get("seed");
            if seed as u64 != c.seed {
                return Err(CoordError::FailedPrecondition(format!(
                    "campaign '{}' already exists with seed {seed}; a changed seed would change every result",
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
    };
    let mut phases: Vec<PhaseCount> = Vec::new();
    // The jobs this submission adds, by key with their spec's hash: a key listed twice
    // counts once, as one already stored does (and two different specs are refused).
    let mut seen: HashMap<String, u64> = HashMap::new();
    let digest = |spec: &str| {
        let mut h = DefaultHasher::new();
        spec.hash(&mut h);
        h.finish()
    };
    for chunk in c.jobs.chunks(CHUNK) {
        let mut rows = Vec::with_capacity(chunk.len());
        for job in chunk {
            let key = format!("{}:{}", c.name, job.identity);
            let spec = serde_json::to_string(&job.spec)
                .map_err(|e| CoordError::Internal(e.to_string()))?;
            let labels = job.spec.labels();
            rows.push((key, job, spec, labels));
        }
        let keys = serde_json::to_string(&rows.iter().map(|r| r.0.as_str()).collect::<Vec<_>>())
            .map_err(|e| CoordError::Internal(e.to_string()))?;
        let stored: HashMap<String, String> = sqlx::query(
            "SELECT jobs.key, jobs.spec FROM json_each(?) AS e JOIN jobs ON jobs.key = e.value",
        )
        .bind(&keys)
        .fetch_all(&mut **tx)
        .await?
        .into_iter()
        .map(|r| (r.get("key"), r.get("spec")))
        .collect();
        let mut new = Vec::new();
        for (key, job, spec, labels) in rows {
            let same = match (stored.get(&key), seen.get(&key)) {
                (Some(p), _) => Some(*p == spec),
                (None, Some(h)) => Some(*h == digest(&spec)),
                (None, None) => None,
            };
            let added = match same {
                Some(true) => false,
                Some(false) => {
                    return Err(CoordError::FailedPrecondition(format!(
                        "job {key} already exists with different settings; give the changed campaign a new name"
                    )))
                }
                None => true,
            };
            match phases.iter_mut().find(|p| p.phase == job.phase) {
                Some(p) => {
                    p.total += 1;
                    p.added += added as u64;
                }
                None => phases.push(PhaseCount {
                    phase: job.phase,
                    total: 1,
                    added: added as u64,
                }),
            }
            if added {
                seen.insert(key.clone(), digest(&spec));
                new.push((key, job, spec, labels));
            }
        }
        if new.is_empty() {
            continue;
        }
        // One multi-row INSERT with bound values (no JSON round trip for the specs); a full
        // chunk's statement text is always the same, so it is prepared once.
        let mut sql = String::from(
            "INSERT INTO jobs (campaign_id, key, identity, phase, spec, state, max_attempts, backoff_ms, max_oom, max_timeout, max_lost,
             updated_ms, method, design) VALUES ",
        );
        for i in 0..new.len() {
            sql.push_str(if i == 0 {
                "(?, ?, ?, ?, ?, 'pending', ?, ?, ?, ?, ?, ?, ?, ?)"
            } else {
                ", (?, ?, ?, ?, ?, 'pending', ?, ?, ?, ?, ?, ?, ?, ?)"
            });
        }
        let mut insert = sqlx::query(&sql);
        for (key, job, spec, labels) in new {
            insert = insert
                .bind(campaign_id)
                .bind(key)
                .bind(&job.identity)
                .bind(job.phase.name())
                .bind(spec)
                .bind(c.retry.max_attempts as i64)
                .bind(c.retry.retry_backoff_ms as i64)
                .bind(c.retry.max_oom as i64)
                .bind(c.retry.max_timeout as i64)
                .bind(c.retry.max_lost as i64)
                .bind(now)
                .bind(labels.method)
                .bind(super::labels::design_column(&labels));
        }
        insert.execute(&mut **tx).await?;
    }
    Ok(SubmitSummary {
        campaign_id: campaign_id as u64,
        name: c.name.clone(),
        phases,
    })
}
