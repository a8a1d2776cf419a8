//! The SQLite store: the only module that writes SQL.
//!
//! One file holds the whole campaign state (WAL journal, `synchronous = NORMAL`). All
//! access goes through a single connection, so there is exactly one writer and every
//! multi-statement change is one transaction: a crash (kill -9) loses at most the
//! requests in flight, never half of one. Acquire and complete requests are group
//! committed: one writer task runs all that are waiting in one transaction (`group`);
//! the WAL is checkpointed off the commit path (`wal`). `synchronous = NORMAL` in WAL mode survives
//! process crashes; on power loss or an OS crash the last transactions before it may
//! be rolled back (never corrupted), which workers then redo.

mod acquire;
mod allocations;
mod bulk;
mod campaigns;
mod reuse;
pub use reuse::JobContent;
mod complete;
pub mod doctor;
pub mod epochs;
mod group;
mod labels;
mod leases;
mod queries;
pub mod replica;
pub mod space;
mod submit;
pub mod views;
mod wal;

use std::path::Path;
use std::time::Duration;

use goodbody_common::campaign::Campaign;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};

use self::acquire::AcquireRequest;
use self::complete::CompleteItem;
pub use self::group::GroupStats;
use self::group::{Answer, GroupWriter, Request};
pub use self::views::MAX_PAGE;
use crate::error::{CoordError, CoordResult};
use crate::ids::WorkerId;
use crate::lease::LeasePolicy;
use crate::millis::Millis;
use crate::records::{Completion, Lease, SubmitSummary, WorkerRegistration};

/// Whether a connection handed back to the pool may be used again: only if no transaction
/// is left on it. When SQLite rolls a transaction back by itself — "database or disk is
/// full" — sqlx's own count of the connection's transactions stays one too high (its
/// ROLLBACK then fails, there being nothing to roll back). The next `begin` would become
/// a SAVEPOINT, the next rollback a `ROLLBACK TO` that leaves the transaction open, and
/// every later commit would only release a nested savepoint: acknowledged results that no
/// other connection saw and a restart lost (issue 18, `tests/cluster/disk_full.rs`). Such a
/// connection is closed instead — SQLite rolls back whatever it still held, which nobody
/// was told was stored — and the pool opens a fresh one. The ping first lets the rollback
/// of a dropped transaction, queued on the connection, run.
async fn released_idle(conn: &mut sqlx::SqliteConnection) -> sqlx::Result<bool> {
    use sqlx::Connection;
    conn.ping().await?;
    let idle = !conn.is_in_transaction();
    if !idle {
        tracing::warn!("a database connection came back inside a failed transaction; replacing it");
    }
    Ok(idle)
}

/// Numbered migrations, applied in order once each.
const MIGRATIONS: &[(i64, &str)] = &[
    (1, include_str!("../../migrations/0001_init.sql")),
    (2, include_str!("../../migrations/0002_pending_order.sql")),
    (
        3,
        include_str!("../../migrations/0003_drop_state_index.sql"),
    ),
    (4, include_str!("../../migrations/0004_worker_threads.sql")),
    (5, include_str!("../../migrations/0005_reasons.sql")),
    (6, include_str!("../../migrations/0006_allocations.sql")),
    (7, include_str!("../../migrations/0007_dashboard.sql")),
    (8, include_str!("../../migrations/0008_worker_secret.sql")),
    (9, include_str!("../../migrations/0009_result_machine.sql")),
    (10, include_str!("../../migrations/0010_result_origin.sql")),
    (11, include_str!("../../migrations/0011_result_order.sql")),
    (12, include_str!("../../migrations/0012_job_labels.sql")),
    (13, include_str!("../../migrations/0013_epochs.sql")),
];

/// The migration after whose SQL the jobs already stored are labelled from their specs
/// (`labels::backfill`): labels are common's, computed in Rust, not in SQL.
const LABELS_MIGRATION: i64 = 12;

/// How many migrations this build applies (a test checks every file is listed).
pub const MIGRATION_COUNT: usize = MIGRATIONS.len();

/// A campaign database opened to read: the only view that readers which must never hold
/// up the campaign (the dashboard, metrics, `ResultsSince`, offline `status`, `export`,
/// `report`) get. Its connections are opened read-only — SQLite refuses any write
/// through them — and it has no writer, no checkpointer and no migration, so it cannot
/// write by type as well: every method that writes is [`Store`]'s. In WAL mode its reads
/// neither wait for the campaign's writer nor make it wait.
///
/// A write through a reader does not compile:
///
/// ```compile_fail
/// async fn reap(reader: &goodbody_coordinator::store::Reader) {
///     let _ = reader.reap(goodbody_coordinator::millis::Millis::ZERO).await;
/// }
/// ```
///
/// while the same call on a [`Store`] does:
///
/// ```
/// async fn reap(store: &goodbody_coordinator::store::Store) {
///     let _ = store.reap(goodbody_coordinator::millis::Millis::ZERO).await;
/// }
/// ```
#[derive(Debug, Clone)]
pub struct Reader {
    pool: SqlitePool,
    path: std::sync::Arc<std::path::PathBuf>,
    /// The plain connection the follower's reads use ([`Reader::results_since`]).
    follow: bulk::FollowConnection,
}

impl Reader {
    /// Opens the goodbody database at `path` (of a known schema) to read.
    pub async fn open(path: &Path) -> CoordResult<Self> {
        if !path.exists() {
            return Err(CoordError::NotFound(format!("database {}", path.display())));
        }
        doctor::recognise(path).await?;
        let opts = SqliteConnectOptions::new()
            .filename(path)
            .read_only(true)
            .busy_timeout(Duration::from_secs(5));
        let pool = SqlitePoolOptions::new()
            .max_connections(2)
            .acquire_timeout(Duration::from_secs(10))
            .connect_with(opts)
            .await
            .map_err(|e| doctor::open_error(path, e))?;
        Ok(Self {
            pool,
            path: std::sync::Arc::new(path.to_path_buf()),
            follow: Default::default(),
        })
    }

    /// Opens an existing goodbody database of this build's schema read-only (offline
    /// `status`, `export`, `report`, `workers`, `jobs`): the file is never written.
    pub async fn open_offline(path: &Path) -> CoordResult<Self> {
        doctor::recognise_existing(path).await?;
        Self::open(path).await
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Closes its connections.
    pub async fn close(&self) {
        if let Ok(mut follow) = self.follow.lock() {
            follow.take();
        }
        self.pool.close().await;
    }
}

/// The campaign database opened to change it: everything a [`Reader`] reads (through
/// `Deref`, on the writer's one connection), and every write.
#[derive(Debug, Clone)]
pub struct Store {
    read: Reader,
    group: GroupWriter,
    space: std::sync::Arc<space::Space>,
    /// The WAL checkpointer, stopped before the last checkpoint.
    checkpointer: std::sync::Arc<wal::Checkpointer>,
    /// Counts the commits that stored results ([`Store::results_stored`]).
    stored: std::sync::Arc<tokio::sync::watch::Sender<u64>>,
    /// The replica on a shared filesystem, if the coordinator keeps one (`replica`).
    replica: Option<std::sync::Arc<replica::Replica>>,
}

impl std::ops::Deref for Store {
    type Target = Reader;

    fn deref(&self) -> &Reader {
        &self.read
    }
}

impl Store {
    /// Opens (creating if needed) the database at `path` and applies migrations. The
    /// group writer and the WAL checkpointer run as tasks of the calling Tokio runtime,
    /// so the store is used within the runtime that opened it.
    pub async fn open(path: &Path) -> CoordResult<Self> {
        Self::open_with(path, None).await
    }

    /// Opens the store, its connections noting changed rows for `replica` once it is
    /// active (a connection opened later than the first gets the update hook too, and
    /// makes the next flush a snapshot: what it wrote before that went unnoted).
    async fn open_with(
        path: &Path,
        replica: Option<std::sync::Arc<replica::Replica>>,
    ) -> CoordResult<Self> {
        // Another program's database, a newer goodbody's or a file that is not SQLite is
        // refused before anything writes to it (even switching it to WAL would).
        doctor::recognise(path).await?;
        let opts = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(30));
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .min_connections(1)
            .acquire_timeout(Duration::from_secs(60))
            .after_release(|conn, _| Box::pin(released_idle(conn)))
            .after_connect({
                let replica = replica.clone();
                move |_, _| {
                    if let Some(r) = &replica {
                        r.connected();
                    }
                    Box::pin(async { Ok(()) })
                }
            })
            .connect_with(opts.clone().pragma("wal_autocheckpoint", "0"))
            .await
            .map_err(|e| doctor::open_error(path, e))?;
        let space = std::sync::Arc::new(space::Space::new(path));
        let checkpointer = wal::spawn(opts, pool.clone(), space.clone()).await?;
        let stored = std::sync::Arc::new(tokio::sync::watch::Sender::new(0));
        let group = GroupWriter::spawn(pool.clone(), stored.clone(), replica.clone());
        let store = Self {
            read: Reader {
                pool,
                path: std::sync::Arc::new(path.to_path_buf()),
                follow: Default::default(),
            },
            group,
            space,
            checkpointer: std::sync::Arc::new(checkpointer),
            stored,
            replica,
        };
        store.migrate().await?;
        Ok(store)
    }

    /// Changes after every commit that stored a result (the group writer's, an
    /// adoption's): a follower of the results (`ResultsSince` with a wait) waits on it
    /// for the next commit instead of reading again and again. Its value counts those
    /// commits since the store was opened; only the change means anything. A result
    /// written by another process is not seen here.
    pub fn results_stored(&self) -> tokio::sync::watch::Receiver<u64> {
        self.stored.subscribe()
    }

    /// A reader of this store's database, with connections of its own ([`Reader::open`]).
    pub async fn reader(&self) -> CoordResult<Reader> {
        Reader::open(&self.path).await
    }

    /// Opens an existing goodbody database of this build's schema to read and change it
    /// offline (`resubmit --db`, `cancel --db`, `backup`): anything else is refused by
    /// name, and nothing migrates it.
    pub async fn open_existing(path: &Path) -> CoordResult<Self> {
        doctor::recognise_existing(path).await?;
        Self::open(path).await
    }

    async fn migrate(&self) -> CoordResult<()> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY, applied_ms INTEGER NOT NULL)")
            .execute(&mut *tx)
            .await?;
        for (version, sql) in MIGRATIONS {
            let done: Option<i64> =
                sqlx::query_scalar("SELECT version FROM schema_migrations WHERE version = ?")
                    .bind(version)
                    .fetch_optional(&mut *tx)
                    .await?;
            if done.is_none() {
                sqlx::raw_sql(sql).execute(&mut *tx).await?;
                if *version == LABELS_MIGRATION {
                    labels::backfill(&mut tx).await?;
                }
                sqlx::query("INSERT INTO schema_migrations (version, applied_ms) VALUES (?, 0)")
                    .bind(version)
                    .execute(&mut *tx)
                    .await?;
            }
        }
        tx.commit().await?;
        Ok(())
    }

    /// Stores a campaign and its jobs. Re-submitting the same campaign adds nothing;
    /// a different campaign under an existing name is refused.
    pub async fn submit(
        &self,
        c: &Campaign,
        source: &str,
        now: Millis,
    ) -> CoordResult<SubmitSummary> {
        self.space.check()?;
        let mut tx = self.pool.begin().await?;
        let summary = submit::submit(&mut tx, c, source, now).await?;
        tx.commit().await?;
        self.durable().await?;
        Ok(summary)
    }

    /// Grants up to `max` leases on pending jobs, oldest first. With `remaining_s > 0`,
    /// phases whose finished jobs took longer on average than that are skipped.
    /// Group committed with the other acquire and complete requests waiting.
    pub async fn acquire(
        &self,
        worker_id: WorkerId,
        max: u32,
        remaining_s: u64,
        policy: &LeasePolicy,
        now: Millis,
    ) -> CoordResult<Vec<Lease>> {
        self.space.check()?;
        let request = AcquireRequest {
            worker_id,
            max,
            remaining_s,
            now,
            expires_ms: policy.expiry(now),
        };
        match self.group.call(Request::Acquire(request)).await? {
            Answer::Acquire(grants) => grants,
            Answer::Complete(_) => Err(CoordError::Internal(
                "the writer answered an acquire with completions".into(),
            )),
        }
    }

    /// Stores results and marks their jobs done; each result is fenced on its own and
    /// gets its own answer: `Ok(true)` for a harmless duplicate (the same lease's result
    /// again), `Ok(false)` when newly stored. Group committed.
    pub async fn complete_many(
        &self,
        worker_id: WorkerId,
        items: Vec<Completion>,
        now: Millis,
    ) -> CoordResult<Vec<CoordResult<bool>>> {
        if items.is_empty() {
            return Ok(Vec::new());
        }
        self.space.check()?;
        let items = items
            .into_iter()
            .map(|completion| CompleteItem {
                worker_id,
                completion,
                now,
            })
            .collect();
        match self.group.call(Request::Complete(items)).await? {
            Answer::Complete(answers) => Ok(answers),
            Answer::Acquire(_) => Err(CoordError::Internal(
                "the writer answered completions with leases".into(),
            )),
        }
    }

    /// Stores one result (see [`Store::complete_many`]).
    pub async fn complete(
        &self,
        worker_id: WorkerId,
        c: Completion,
        now: Millis,
    ) -> CoordResult<bool> {
        self.complete_many(worker_id, vec![c], now)
            .await?
            .pop()
            .ok_or_else(|| CoordError::Internal("no answer".into()))?
    }

    /// Sets the free space below which writes that add data are refused (bytes; 0: never).
    pub fn set_min_free(&self, bytes: u64) {
        self.space.set_min_free(bytes);
    }

    /// What the group writer has done since the store was opened.
    pub fn group_stats(&self) -> GroupStats {
        self.group.stats()
    }

    /// Registers a worker and returns its id.
    pub async fn register_worker(
        &self,
        w: &WorkerRegistration,
        now: Millis,
    ) -> CoordResult<WorkerId> {
        let id = sqlx::query_scalar(
            "INSERT INTO workers (host, pid, threads, slurm_job_id, slurm_array_job_id, slurm_array_task_id,
             slurm_restart_count, build, registered_ms, last_seen_ms, secret_sha256)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(&w.host)
        .bind(w.pid as i64)
        .bind(w.threads as i64)
        .bind(&w.slurm.job_id)
        .bind(&w.slurm.array_job_id)
        .bind(&w.slurm.array_task_id)
        .bind(w.slurm.restart_count as i64)
        .bind(&w.build)
        .bind(now)
        .bind(now)
        .bind(w.secret_sha256.as_deref())
        .fetch_one(&self.pool)
        .await?;
        self.durable().await?;
        Ok(id)
    }
}

impl Reader {
    /// The SHA-256 (hex) of a registration's secret: `None` for an unknown worker,
    /// `Some(None)` for one registered before secrets existed.
    pub async fn worker_secret_sha256(
        &self,
        worker_id: WorkerId,
    ) -> CoordResult<Option<Option<String>>> {
        Ok(
            sqlx::query_scalar("SELECT secret_sha256 FROM workers WHERE id = ?")
                .bind(worker_id)
                .fetch_optional(&self.pool)
                .await?,
        )
    }
}

impl Store {
    /// Writes a consistent snapshot of the database to `path` (`VACUUM INTO`).
    pub async fn backup(&self, path: &Path) -> CoordResult<()> {
        if path.exists() {
            return Err(CoordError::FailedPrecondition(format!(
                "{} already exists",
                path.display()
            )));
        }
        sqlx::query("VACUUM INTO ?")
            .bind(path.display().to_string())
            .execute(&self.pool)
            .await?;
        Ok(())
    }
}

impl Reader {
    /// Runs SQLite's quick check (page structure, not index contents); "ok" when sound.
    /// The coordinator runs it at start-up and refuses a damaged file.
    pub async fn quick_check(&self) -> CoordResult<String> {
        let rows: Vec<String> = sqlx::query_scalar("PRAGMA quick_check")
            .fetch_all(&self.pool)
            .await?;
        Ok(rows.join("; "))
    }

    /// Runs SQLite's integrity check; returns its report ("ok" when sound).
    pub async fn integrity_check(&self) -> CoordResult<String> {
        let rows: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
            .fetch_all(&self.pool)
            .await?;
        Ok(rows.join("; "))
    }
}

impl Store {
    /// Closes the pool, checkpointing the WAL.
    pub async fn close(&self) {
        // The log folded into the file and truncated first: a log left behind (757 MB
        // after the paper's campaign in `coordctl bench`) is read whole by the next
        // process to open the file (0.6 s for a `coordctl status`). The checkpointer is
        // stopped first, since SQLite answers a checkpoint begun while another runs with
        // "busy" at once. A failure (a full disk) leaves the log as it is, still correct.
        self.close_replica().await;
        self.checkpointer.stop().await;
        if self.pool.is_closed() {
            self.pool.close().await;
            return;
        }
        // The pragma reports a checkpoint it could not finish (a reader of another
        // process inside a transaction beyond the busy timeout) in its first column.
        match sqlx::query_as::<_, (i64, i64, i64)>("PRAGMA wal_checkpoint(TRUNCATE)")
            .fetch_one(&self.pool)
            .await
        {
            Ok((0, _, _)) => {}
            Ok((_, log, done)) => tracing::warn!(
                "closing the database: the write-ahead log was folded in only in part \
                 ({done} of {log} pages; another process is reading it)"
            ),
            Err(e) => {
                tracing::warn!("closing the database: the write-ahead log was not folded in: {e}");
            }
        }
        self.pool.close().await;
    }
}
