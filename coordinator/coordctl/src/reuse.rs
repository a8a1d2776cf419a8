//! Exact reuse (`run`/`submit --reuse DB`, `[reuse] databases`): every pending job of a
//! campaign whose content key (`job::content`) matches a stored result of another
//! database takes that result instead of being computed, stored with its origin. A key
//! names the job's kind and science version, its spec and, for kinds that draw random
//! numbers, the campaign seed and identity, so a reused result is the bits this job would
//! compute (tests/results/reuse.rs recomputes them).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use goodbody_coordinator::ids::JobId;
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::records::ResultRecord;
use goodbody_coordinator::store::{Reader, Store};
use serde::Serialize;

/// What was taken from one database.
#[derive(Debug, Clone, Serialize)]
pub struct Reused {
    /// The database, as named.
    pub origin: String,
    /// Jobs whose result it gave.
    pub jobs: u64,
    /// The CPU seconds those results cost when they were computed.
    pub cpu_seconds: f64,
}

/// The databases to reuse: the flags', then the campaign file's `[reuse] databases`
/// (relative to its folder).
pub fn databases(flags: &[PathBuf], campaign: &Path, listed: &[String]) -> Vec<PathBuf> {
    let folder = campaign.parent().unwrap_or(Path::new(""));
    let mut all: Vec<PathBuf> = flags.to_vec();
    for l in listed {
        let p = Path::new(l);
        all.push(if p.is_absolute() {
            p.to_path_buf()
        } else {
            folder.join(p)
        });
    }
    all
}

/// Takes, for every pending job of `store`, the result of the first of `databases`
/// holding its content key.
pub async fn reuse(
    store: &Store,
    databases: &[PathBuf],
    now: Millis,
) -> anyhow::Result<Vec<Reused>> {
    let mut pending: HashMap<String, JobId> = store
        .job_contents(true)
        .await?
        .into_iter()
        .map(|j| (j.content_key, j.id))
        .collect();
    let mut out = Vec::new();
    for db in databases {
        let named = |e: &dyn std::fmt::Display| anyhow::anyhow!("--reuse {}: {e}", db.display());
        anyhow::ensure!(db.exists(), "--reuse {}: no such database", db.display());
        if std::fs::canonicalize(db).ok() == std::fs::canonicalize(store.path()).ok() {
            anyhow::bail!(
                "--reuse {}: that is this campaign's own database",
                db.display()
            );
        }
        let other = Reader::open_offline(db).await.map_err(|e| named(&e))?;
        let found: Vec<(String, ResultRecord)> =
            other.results_by_content().await.map_err(|e| named(&e))?;
        other.close().await;
        let take: Vec<(JobId, &ResultRecord)> = found
            .iter()
            .filter_map(|(key, r)| pending.remove(key).map(|job| (job, r)))
            .collect();
        let origin = db.display().to_string();
        let jobs = store.adopt(&take, &origin, now).await?;
        out.push(Reused {
            origin,
            jobs,
            cpu_seconds: take.iter().map(|(_, r)| r.provenance.cpu_seconds).sum(),
        });
    }
    Ok(out)
}
