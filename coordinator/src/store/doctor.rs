//! Whose file is this, and is it sound? Recognising a campaign database before anything
//! writes to it, and `coordctl doctor`'s read-only diagnosis.
//!
//! Why: `Store::open` creates its tables in whatever SQLite file it is given. Handed
//! another program's database (a typo in `--db`), it would add goodbody's tables to it
//! and carry on, and a file of a newer goodbody would be half-understood. So before any
//! migration the file is recognised: empty (a new campaign database), goodbody's (a
//! `schema_migrations` table of a version this build knows), or refused by name. The
//! diagnosis opens the file read-only and never migrates it.

use std::path::Path;

use serde::Serialize;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool, SqlitePoolOptions};
use sqlx::Row;

use super::MIGRATION_COUNT;
use crate::error::{CoordError, CoordResult};

/// A SQLite error about the file itself, made readable (not a database at all, damaged).
pub(super) fn open_error(path: &Path, e: sqlx::Error) -> CoordError {
    let msg = e.to_string();
    if msg.contains("not a database") {
        CoordError::FailedPrecondition(format!(
            "{} is not an SQLite database ({msg}); goodbody leaves it alone",
            path.display()
        ))
    } else if msg.contains("malformed") || msg.contains("corrupt") {
        CoordError::FailedPrecondition(format!(
            "{} is damaged ({msg}); restore it from a backup (coordctl backup), and see coordctl doctor --db FILE",
            path.display()
        ))
    } else {
        e.into()
    }
}

async fn tables(pool: &SqlitePool) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name").fetch_all(pool).await
}

async fn schema_version(pool: &SqlitePool) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("SELECT COALESCE(MAX(version), 0) FROM schema_migrations")
        .fetch_one(pool)
        .await
}

/// What a database file is, from its tables and schema version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// No tables: a new campaign database.
    Empty,
    /// Tables, none of them goodbody's `schema_migrations`.
    Foreign,
    /// goodbody's, of a schema version this build knows.
    Goodbody(i64),
    /// goodbody's, of a later schema version.
    Newer(i64),
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Empty => "empty",
            Kind::Foreign => "foreign",
            Kind::Goodbody(_) => "goodbody",
            Kind::Newer(_) => "newer",
        }
    }
}

async fn kind(pool: &SqlitePool, tables: &[String]) -> Result<Kind, sqlx::Error> {
    if tables.is_empty() {
        return Ok(Kind::Empty);
    }
    if !tables.iter().any(|t| t == "schema_migrations") {
        return Ok(Kind::Foreign);
    }
    let version = schema_version(pool).await?;
    Ok(if version > MIGRATION_COUNT as i64 {
        Kind::Newer(version)
    } else {
        Kind::Goodbody(version)
    })
}

/// A read-only connection to an existing file: whatever is refused stays as it was.
async fn read_only(path: &Path) -> CoordResult<SqlitePool> {
    let opts = SqliteConnectOptions::new()
        .filename(path)
        .read_only(true)
        .create_if_missing(false);
    SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(opts)
        .await
        .map_err(|e| open_error(path, e))
}

/// Refuses a file that is not an empty or a goodbody database this build can use. A
/// missing or empty file is a new database. The file is looked at through a read-only
/// connection, so a refused file stays byte for byte as it was.
pub(super) async fn recognise(path: &Path) -> CoordResult<()> {
    if std::fs::metadata(path)
        .map(|m| m.len() == 0)
        .unwrap_or(true)
    {
        return Ok(());
    }
    let pool = read_only(path).await?;
    let found = async {
        let tables = tables(&pool).await?;
        Ok::<_, sqlx::Error>((kind(&pool, &tables).await?, tables))
    }
    .await;
    pool.close().await;
    match found.map_err(|e| open_error(path, e))? {
        (Kind::Empty | Kind::Goodbody(_), _) => Ok(()),
        (Kind::Foreign, tables) => {
            let shown: Vec<&str> = tables.iter().take(8).map(String::as_str).collect();
            Err(CoordError::FailedPrecondition(format!(
                "{} is an SQLite database of another program (tables: {}{}); goodbody leaves it alone: name a new file or a goodbody database",
                path.display(),
                shown.join(", "),
                if tables.len() > shown.len() { ", ..." } else { "" }
            )))
        }
        (Kind::Newer(version), _) => Err(CoordError::FailedPrecondition(format!(
            "{} was written by a newer goodbody (schema version {version}; this build knows up to {MIGRATION_COUNT}): use that build",
            path.display()
        ))),
    }
}

/// Refuses, for commands that read or change an existing campaign (offline `status`,
/// `export`, `report`, `resubmit`), anything but a goodbody database of this build's
/// schema: a missing file, a directory, an empty file or one without goodbody's
/// tables, another program's database, and an older schema, which only the
/// coordinator (or `coordctl run`) migrates — never a command meant to look.
pub(super) async fn recognise_existing(path: &Path) -> CoordResult<()> {
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => {
            CoordError::NotFound(format!("database {}", path.display()))
        }
        _ => CoordError::FailedPrecondition(format!("{} cannot be read: {e}", path.display())),
    })?;
    if meta.is_dir() {
        return Err(CoordError::InvalidArgument(format!(
            "{} is a directory, not a database file",
            path.display()
        )));
    }
    if let Err(e) = std::fs::File::open(path) {
        return Err(CoordError::FailedPrecondition(format!(
            "{} cannot be read: {e}",
            path.display()
        )));
    }
    if meta.len() == 0 {
        return Err(CoordError::FailedPrecondition(format!(
            "{} is empty: it holds no campaign (a campaign database is made by `coordctl submit`, `coordctl run` or the coordinator)",
            path.display()
        )));
    }
    recognise(path).await?;
    let pool = read_only(path).await?;
    let found = async {
        let tables = tables(&pool).await?;
        kind(&pool, &tables).await
    }
    .await;
    pool.close().await;
    match found.map_err(|e| open_error(path, e))? {
        Kind::Goodbody(v) if v == MIGRATION_COUNT as i64 => Ok(()),
        Kind::Goodbody(v) => Err(CoordError::FailedPrecondition(format!(
            "{} has goodbody's schema version {v}, older than this build's {MIGRATION_COUNT}: open it once with the coordinator (`coordinator --db FILE`) or `coordctl run`, which migrate it, after a backup (`coordctl backup`)",
            path.display()
        ))),
        Kind::Empty => Err(CoordError::FailedPrecondition(format!(
            "{} holds no goodbody tables: it is not a campaign database",
            path.display()
        ))),
        // Refused by `recognise` above.
        Kind::Foreign | Kind::Newer(_) => unreachable!("refused by recognise"),
    }
}

/// One finding of the diagnosis: a count that must agree with another, and whether it does.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Check {
    /// What is checked.
    pub what: String,
    /// Rows that break it (0 when sound).
    pub violations: u64,
}

/// What `coordctl doctor` finds in a database file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Diagnosis {
    /// The file.
    pub path: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// `goodbody`, `empty`, `foreign` (another program's) or `newer` (a later goodbody).
    pub kind: String,
    /// Its schema version (0 when none).
    pub schema_version: i64,
    /// The newest this build knows.
    pub known_version: i64,
    /// Its tables.
    pub tables: Vec<String>,
    /// SQLite's `PRAGMA integrity_check` ("ok" when sound).
    pub integrity: String,
    /// Jobs per state.
    pub jobs: Vec<(String, u64)>,
    /// Stored results.
    pub results: u64,
    /// Counts that must agree.
    pub checks: Vec<Check>,
    /// Whether everything is sound.
    pub healthy: bool,
}

const CHECKS: &[(&str, &str)] = &[
    ("done jobs without a result", "SELECT COUNT(*) FROM jobs j WHERE j.state = 'done' AND NOT EXISTS (SELECT 1 FROM results r WHERE r.job_id = j.id)"),
    ("results of jobs not done", "SELECT COUNT(*) FROM results r JOIN jobs j ON j.id = r.job_id WHERE j.state <> 'done'"),
    ("results of no job", "SELECT COUNT(*) FROM results r WHERE NOT EXISTS (SELECT 1 FROM jobs j WHERE j.id = r.job_id)"),
    (
        "leased jobs without their live lease",
        "SELECT COUNT(*) FROM jobs j WHERE j.state = 'leased'
           AND NOT EXISTS (SELECT 1 FROM leases l WHERE l.id = j.current_lease AND l.job_id = j.id AND l.state = 'live')",
    ),
    (
        "live leases that are not their job's current lease",
        "SELECT COUNT(*) FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.state = 'live' AND (j.state <> 'leased' OR j.current_lease IS NOT l.id)",
    ),
    ("checkpoints of finished jobs", "SELECT COUNT(*) FROM checkpoints c JOIN jobs j ON j.id = c.job_id WHERE j.state = 'done'"),
];

/// Diagnoses the database at `path` without changing it.
pub async fn diagnose(path: &Path) -> CoordResult<Diagnosis> {
    let meta = std::fs::metadata(path)
        .map_err(|e| CoordError::NotFound(format!("{}: {e}", path.display())))?;
    let pool = read_only(path).await?;
    let mut d = Diagnosis {
        path: path.display().to_string(),
        bytes: meta.len(),
        kind: String::new(),
        schema_version: 0,
        known_version: MIGRATION_COUNT as i64,
        tables: tables(&pool).await.map_err(|e| open_error(path, e))?,
        integrity: String::new(),
        jobs: Vec::new(),
        results: 0,
        checks: Vec::new(),
        healthy: false,
    };
    let rows: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_all(&pool)
        .await
        .map_err(|e| open_error(path, e))?;
    d.integrity = rows.join("; ");
    let kind = kind(&pool, &d.tables)
        .await
        .map_err(|e| open_error(path, e))?;
    if let Kind::Goodbody(v) | Kind::Newer(v) = kind {
        d.schema_version = v;
    }
    d.kind = kind.name().into();
    if d.kind == "goodbody" && d.integrity == "ok" {
        for r in sqlx::query("SELECT state, COUNT(*) FROM jobs GROUP BY state ORDER BY state")
            .fetch_all(&pool)
            .await?
        {
            d.jobs.push((r.get(0), r.get::<i64, _>(1) as u64));
        }
        d.results = sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM results")
            .fetch_one(&pool)
            .await? as u64;
        for (what, sql) in CHECKS {
            let n: i64 = sqlx::query_scalar(sql).fetch_one(&pool).await?;
            d.checks.push(Check {
                what: (*what).into(),
                violations: n as u64,
            });
        }
    }
    d.healthy = matches!(d.kind.as_str(), "goodbody" | "empty")
        && d.integrity == "ok"
        && d.checks.iter().all(|c| c.violations == 0);
    pool.close().await;
    Ok(d)
}
