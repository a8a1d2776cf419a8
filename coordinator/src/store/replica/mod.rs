//! The replica (issue 30): everything needed to rebuild the campaign database, kept in a
//! folder on a shared filesystem, so that a coordinator can lose its node and its disk
//! and a new one carry on from the folder on another node (`coordinator --replica DIR`,
//! `--restore`).
//!
//! The database itself stays on node-local disk (SQLite's locking and WAL are unsafe on
//! NFS and Lustre). The folder gets a **snapshot** (`snapshot-SEQ.db`, the database as
//! `VACUUM INTO` writes it, copied in whole and renamed) and a **journal** after it
//! (`journal.rs`: segments of records, each every row the commits since the one before
//! changed, as the rows then stood). SQLite's update hook on the one writing connection
//! notes which rows each commit touches (`notes.rs`, in the coordinator's memory).
//! The group writer reads those rows inside the transaction it is about to commit, and
//! any other write's flush reads them after it (`notes.rs`); either way the record takes
//! a ticket while the connection is held, and records are appended in ticket order —
//! commit order — however their readers reach the folder (`order.rs`). The records that
//! are ready when a flush comes to the tail go out in one write and one fsync, while the
//! writer runs its next group: group commit of the journal. A result, a lease, a
//! checkpoint or any state change a worker or `coordctl` is told of is told only once
//! its record is appended or covered by a snapshot (`Store::durable`, and the group
//! writer before it answers); heartbeats and the reaper's changes are flushed within a
//! second by a background task, since losing them costs only a lease's grace.
//!
//! The journal is bounded: once its segment outgrows both `compact_bytes` and the last
//! snapshot a new snapshot is taken, and older snapshots and segments are removed. A
//! write that fails (the folder unreachable, a full disk) fails every record not yet
//! durable and leaves the replica behind the database, so the next flush takes a whole
//! snapshot instead; until one succeeds nothing is acknowledged (workers are answered
//! UNAVAILABLE and keep their results).
//!
//! **Invariant:** a commit is acknowledged only once a record holding its rows is
//! appended, or a snapshot whose `VACUUM INTO` ran after it is in. "The replica is
//! behind" is set and acted on under the tail lock wherever acknowledgements depend on
//! it: a snapshot under way (a compaction's) may have begun before a commit that waits
//! for it, so a flush that finds the replica no longer behind once it holds the tail
//! sends its commits as a record, and a record that needs a snapshot is queued only after
//! marking the replica behind under the tail. (Before session 28 such a flush returned
//! on the finished snapshot: a result acknowledged during a compaction could be lost if
//! the coordinator died before the next record, as `tests/cluster/failover.rs` caught
//! in 3 of 14 runs.) `owner.rs` keeps two coordinators
//! off one folder; `restore.rs` rebuilds a database from it. Every coordinator over a
//! replica begins an epoch (`epochs.rs`), recorded in the folder's manifest.

mod files;
pub mod journal;
mod notes;
mod order;
pub mod owner;
mod restore;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use sqlx::SqlitePool;

pub use self::files::write_whole;
use self::journal::{Record, Segment};
pub(super) use self::notes::Notes;
use self::notes::{changed_rows, collect_notes, with_raw, Noted};
use self::order::Order;
use self::owner::Owner;
pub use self::restore::{rebuild, Restored};
use super::Store;
use crate::error::{CoordError, CoordResult};
use crate::millis::Millis;

/// The manifest's file name in the replica folder.
pub const MANIFEST: &str = "replica";
/// A snapshot's file name prefix and suffix.
const SNAPSHOT: (&str, &str) = ("snapshot-", ".db");
/// A journal segment's.
const SEGMENT: (&str, &str) = ("journal-", ".log");

/// How a coordinator keeps its replica (the `coordinator` flags of the same names).
#[derive(Debug, Clone)]
pub struct ReplicaConfig {
    /// The folder (`--replica`).
    pub dir: PathBuf,
    /// Rebuild a missing database from the folder (`--restore`).
    pub restore: bool,
    /// Take the folder over from an owner whose heartbeat is stale (`--take-over`).
    pub take_over: bool,
    /// How old an owner's heartbeat must be to count as gone (`--replica-stale`).
    pub stale: Duration,
    /// The journal size past which (and past the last snapshot's size) a new snapshot is
    /// taken (`--replica-compact-mb`); 0 takes one after every record (for tests).
    pub compact_bytes: u64,
    /// How long a snapshot waits between its `VACUUM INTO` and copying it in: zero but in
    /// tests, which hold compactions open with it so that commits land inside them.
    pub snapshot_pause: Duration,
}

/// Which replica a folder holds and the newest epoch begun on it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct Manifest {
    /// The replica's random id, given when the folder was first used.
    pub id: String,
    /// The newest epoch a coordinator began on it.
    pub epoch: i64,
}

/// Reads a folder's manifest, if it has one.
pub fn read_manifest(dir: &Path) -> CoordResult<Option<Manifest>> {
    let path = dir.join(MANIFEST);
    match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes).map(Some).map_err(|e| {
            CoordError::Replica(format!("{} is not a replica manifest: {e}", path.display()))
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(CoordError::Replica(format!(
            "cannot read {}: {e}",
            path.display()
        ))),
    }
}

/// Files of a folder by the sequence number their names carry, ascending.
type Numbered = Vec<(u64, PathBuf)>;

/// The snapshots and segments in a folder.
fn listing(dir: &Path) -> CoordResult<(Numbered, Numbered)> {
    let mut snapshots = Vec::new();
    let mut segments = Vec::new();
    let entries = std::fs::read_dir(dir)
        .map_err(|e| CoordError::Replica(format!("cannot list {}: {e}", dir.display())))?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(seq) = journal::seq_of(&name, SNAPSHOT.0, SNAPSHOT.1) {
            snapshots.push((seq, entry.path()));
        } else if let Some(seq) = journal::seq_of(&name, SEGMENT.0, SEGMENT.1) {
            segments.push((seq, entry.path()));
        }
    }
    snapshots.sort();
    segments.sort();
    Ok((snapshots, segments))
}

/// The highest sequence number among a folder's snapshots and journal records.
fn high_seq(snapshots: &[(u64, PathBuf)], segments: &[(u64, PathBuf)]) -> CoordResult<u64> {
    let mut high = snapshots.last().map_or(0, |(s, _)| *s);
    if let Some((first, path)) = segments.last() {
        let read = journal::read_segment(path)
            .map_err(|e| replica_error(&format!("cannot read {}", path.display()), e))?;
        let last = read
            .records
            .last()
            .map_or(first.saturating_sub(1), |r| r.seq);
        high = high.max(last);
    }
    Ok(high)
}

/// What the replica has written since the coordinator started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ReplicaStats {
    /// Journal records appended.
    pub records: u64,
    /// Bytes of them.
    pub journal_bytes: u64,
    /// Snapshots written (the first at start included).
    pub snapshots: u64,
    /// Bytes of the newest.
    pub snapshot_bytes: u64,
}

#[derive(Debug, Default)]
struct Counters {
    records: AtomicU64,
    journal_bytes: AtomicU64,
    snapshots: AtomicU64,
    snapshot_bytes: AtomicU64,
}

/// The flush lock's state: the last sequence number written and the open segment.
#[derive(Debug, Default)]
struct Tail {
    seq: u64,
    segment: Option<Segment>,
}

/// A store's replica (see the module's doc).
#[derive(Debug)]
pub(crate) struct Replica {
    dir: PathBuf,
    /// Where `VACUUM INTO` writes a snapshot before it is copied in: beside the database.
    scratch: PathBuf,
    owner: Arc<Owner>,
    compact_bytes: u64,
    snapshot_pause: Duration,
    /// Set once the update hook is set and the first snapshot taken.
    active: AtomicBool,
    /// Set when the replica fell behind the database: the next flush takes a snapshot.
    behind: AtomicBool,
    tail: tokio::sync::Mutex<Tail>,
    /// The records' tickets, and the records waiting for their turn (`order.rs`).
    order: Order,
    /// The rows changed since the last record, noted by the writing connection's update
    /// hook (`notes.rs`).
    noted: Arc<Noted>,
    counters: Counters,
    closing: tokio::sync::watch::Sender<bool>,
    lost: tokio::sync::watch::Sender<bool>,
}

/// The fault tests' hook: `GOODBODY_REPLICA_STALL=journal:N` (or `snapshot:N`) makes
/// the Nth journal append (or snapshot copy) of this process write half its bytes, then
/// stop for ever, so that a test can SIGKILL the coordinator inside a replica write and
/// prove the restore copes. Unset, it costs one load per write.
fn stalls_here(kind: &str) -> bool {
    static PLAN: std::sync::OnceLock<Option<(String, u64)>> = std::sync::OnceLock::new();
    static SEEN: AtomicU64 = AtomicU64::new(0);
    let plan = PLAN.get_or_init(|| {
        let v = std::env::var("GOODBODY_REPLICA_STALL").ok()?;
        let (k, n) = v.split_once(':')?;
        Some((k.to_string(), n.parse().ok()?))
    });
    match plan {
        Some((k, n)) if k == kind => SEEN.fetch_add(1, Ordering::SeqCst) + 1 == *n,
        _ => false,
    }
}

/// Where [`stalls_here`] stops: logged, then never returns.
fn stall(kind: &str) -> ! {
    tracing::warn!("GOODBODY_REPLICA_STALL: stalled inside a {kind} write");
    loop {
        std::thread::sleep(Duration::from_secs(3600));
    }
}

fn replica_error(what: &str, e: impl std::fmt::Display) -> CoordError {
    CoordError::Replica(format!("{what}: {e}"))
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> CoordResult<T> + Send + 'static,
) -> CoordResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| CoordError::Internal(format!("replica task: {e}")))?
}

impl Replica {
    /// Sets the connection's update hook, which notes every row of the main database a
    /// statement changes (replacing any hook set before).
    pub(super) async fn install(&self, conn: &mut sqlx::SqliteConnection) -> sqlx::Result<()> {
        let noted = self.noted.clone();
        conn.lock_handle().await?.set_update_hook(move |change| {
            if change.database == "main" {
                noted.note(change.table, change.rowid);
            }
        });
        Ok(())
    }

    /// A new connection of the store's pool: once the replica is active it has no update
    /// hook yet, so what it writes goes unnoted and the replica is marked behind. The
    /// next flush takes a snapshot, which covers what was written meanwhile and sets the
    /// hook on the connection first.
    pub(super) fn connected(&self) {
        if self.active.load(Ordering::SeqCst) {
            self.behind.store(true, Ordering::SeqCst);
        }
    }

    /// Makes every change committed so far durable in the folder (see the module's doc).
    /// Boxed, so that callers' futures are checked `Send` against a named type (rustc
    /// cannot prove sqlx's executors general enough through the nested futures).
    pub(super) fn flush<'a>(
        &'a self,
        pool: &'a SqlitePool,
    ) -> std::pin::Pin<Box<dyn std::future::Future<Output = CoordResult<()>> + Send + 'a>> {
        Box::pin(self.flush_now(pool))
    }

    async fn flush_now(&self, pool: &SqlitePool) -> CoordResult<()> {
        if !self.active.load(Ordering::SeqCst) {
            return Ok(());
        }
        if self.behind.load(Ordering::SeqCst) {
            // Only a snapshot catches up; it holds every commit made before it. But one
            // that ends while this waits for the tail may have begun before this flush's
            // commits (a compaction's does), so once behind is cleared under the tail the
            // commits go as a record, like any other flush's.
            let mut tail = self.tail.lock().await;
            if self.behind.load(Ordering::SeqCst) {
                return self.drain(&mut tail, pool).await;
            }
        }
        // A read that fails puts the notes back and takes no ticket: nothing is lost.
        let (ticket, notes) = changed_rows(pool, &self.order, &self.noted).await?;
        self.settle(ticket, notes, pool).await
    }

    /// Whether the group writer reads its own commits' rows inside its transaction
    /// ([`Replica::read_in`]); otherwise it flushes after committing.
    pub(super) fn reads_inline(&self) -> bool {
        self.active.load(Ordering::SeqCst) && !self.behind.load(Ordering::SeqCst)
    }

    /// Reads and clears the notes on the writer's open transaction, just before it
    /// commits, and takes the record's ticket: the rows are the group's commit as it will
    /// stand. The writer hands both to [`Replica::settle`] once it has committed (or,
    /// should the commit fail, the ticket alone: see [`Replica::abandon`]).
    pub(super) async fn read_in(
        &self,
        conn: &mut sqlx::SqliteConnection,
    ) -> CoordResult<(u64, Notes)> {
        let notes = with_raw(conn, |raw| collect_notes(raw, &self.noted)).await?;
        Ok((self.order.ticket(), notes))
    }

    /// Lets a ticket go by with no record (its commit failed and rolled back); the
    /// records queued after it would otherwise wait for it. The notes it took held
    /// earlier commits' rows too, so a snapshot must come before any later ticket is
    /// acknowledged: the replica is marked behind under the tail and drained.
    pub(super) async fn abandon(&self, ticket: u64, pool: &SqlitePool) {
        drop(self.queue_behind(ticket, pool).await);
    }

    /// Queues a ticket's record, appends what is ready, and returns once the record is
    /// durable in the folder (appended, or covered by a snapshot).
    pub(super) async fn settle(
        &self,
        ticket: u64,
        notes: Notes,
        pool: &SqlitePool,
    ) -> CoordResult<()> {
        let receiver = match notes {
            Notes::Many => self.queue_behind(ticket, pool).await,
            // Queued before the tail is taken, so that whoever holds it appends this
            // record with its own.
            Notes::Unchanged => self.queue_and_drain(ticket, None, pool).await,
            Notes::Rows(tables) => self.queue_and_drain(ticket, Some(tables), pool).await,
        };
        order::outcome(receiver).await
    }

    /// Queues a ticket whose commits only a snapshot can carry (too many rows, or notes
    /// lost with a failed commit) and drains. It is queued only once behind is set under
    /// the tail, so that the snapshot covering it is taken after its ticket (one already
    /// under way may not hold its rows).
    async fn queue_behind(
        &self,
        ticket: u64,
        pool: &SqlitePool,
    ) -> tokio::sync::oneshot::Receiver<order::Outcome> {
        let mut tail = self.tail.lock().await;
        self.behind.store(true, Ordering::SeqCst);
        let receiver = self.order.queue(ticket, None);
        self.drain_logged(&mut tail, pool).await;
        receiver
    }

    /// Queues a record and appends what is ready.
    async fn queue_and_drain(
        &self,
        ticket: u64,
        tables: Option<Vec<journal::TableChanges>>,
        pool: &SqlitePool,
    ) -> tokio::sync::oneshot::Receiver<order::Outcome> {
        let receiver = self.order.queue(ticket, tables);
        self.drain_logged(&mut *self.tail.lock().await, pool).await;
        receiver
    }

    /// [`Replica::drain`], for callers whose own outcome comes from their ticket.
    async fn drain_logged(&self, tail: &mut Tail, pool: &SqlitePool) {
        if let Err(e) = self.drain(tail, pool).await {
            tracing::debug!(error = %e, "the replica's flush failed");
        }
    }

    /// Appends every record next in order, in one write and one fsync (a snapshot first
    /// if the replica is behind, and after, if the journal outgrew its bound).
    async fn drain(&self, tail: &mut Tail, pool: &SqlitePool) -> CoordResult<()> {
        loop {
            if self.behind.load(Ordering::SeqCst) {
                if let Err(e) = self.snapshot_locked(tail, pool).await {
                    self.order.fail_all(&e.to_string());
                    return Err(e);
                }
            }
            let ready = self.order.take_ready();
            if ready.is_empty() {
                return Ok(());
            }
            if let Err(e) = self.append(tail, &ready).await {
                // The notes are gone and the records not whole: only a snapshot catches up.
                self.behind.store(true, Ordering::SeqCst);
                let why = e.to_string();
                for entry in ready {
                    entry.finish(Err(why.clone()));
                }
                self.order.fail_all(&why);
                return Err(e);
            }
            for entry in ready {
                entry.finish(Ok(()));
            }
            // Compacted once the journal outgrows both the floor and the last snapshot: a
            // snapshot costs about the database's size, so taking one per database-size
            // of journal keeps its cost under the journal's own and the folder under
            // about twice the database.
            let limit = match self.compact_bytes {
                0 => 0,
                floor => floor.max(self.counters.snapshot_bytes.load(Ordering::Relaxed)),
            };
            if tail.segment.as_ref().is_some_and(|s| s.bytes() > limit) {
                // A failed compaction leaves the replica whole (the records are in), just
                // long, and marked behind: the next flush retries.
                if let Err(e) = self.snapshot_locked(tail, pool).await {
                    tracing::warn!(error = %e, "the replica's compaction failed; will retry");
                }
            }
        }
    }

    /// Writes the ready records (those with rows) to the open segment, fsynced.
    async fn append(&self, tail: &mut Tail, ready: &[order::Entry]) -> CoordResult<()> {
        if !self.owner.fresh()? {
            let owner = self.owner.clone();
            blocking(move || owner.renew()).await?;
        }
        let mut encoded = Vec::new();
        let mut seq = tail.seq;
        for tables in ready.iter().filter_map(|e| e.tables.as_ref()) {
            seq += 1;
            Record::encode_into(seq, tables, &mut encoded);
        }
        if seq == tail.seq {
            return Ok(());
        }
        let Some(mut segment) = tail.segment.take() else {
            return Err(CoordError::Replica("no journal segment is open".into()));
        };
        let n = encoded.len() as u64;
        let (segment, appended) = tokio::task::spawn_blocking(move || {
            if stalls_here("journal") {
                let _ = segment.append(&encoded[..encoded.len() / 2]);
                stall("journal");
            }
            let r = segment.append(&encoded);
            (segment, r)
        })
        .await
        .map_err(|e| CoordError::Internal(format!("replica task: {e}")))?;
        if let Err(e) = appended {
            let path = segment.path().display().to_string();
            tail.segment = Some(segment);
            return Err(replica_error(&format!("cannot append to {path}"), e));
        }
        tail.segment = Some(segment);
        self.counters
            .records
            .fetch_add(seq - tail.seq, Ordering::Relaxed);
        self.counters.journal_bytes.fetch_add(n, Ordering::Relaxed);
        tail.seq = seq;
        Ok(())
    }

    /// Takes a snapshot now (the first at start, compaction, catching up).
    pub(super) async fn snapshot(&self, pool: &SqlitePool) -> CoordResult<()> {
        let mut tail = self.tail.lock().await;
        self.snapshot_locked(&mut tail, pool).await
    }

    async fn snapshot_locked(&self, tail: &mut Tail, pool: &SqlitePool) -> CoordResult<()> {
        self.behind.store(true, Ordering::SeqCst);
        let seq = tail.seq + 1;
        let ticket;
        let scratch = self.scratch.clone();
        let _ = std::fs::remove_file(&scratch);
        {
            // The notes cleared and the copy written on one held connection: nothing
            // commits between them, so the snapshot is exactly the state they covered.
            let mut conn = pool.acquire().await?;
            self.install(&mut conn).await?;
            self.noted.clear();
            ticket = self.order.ticket();
            sqlx::query("VACUUM INTO ?")
                .bind(scratch.display().to_string())
                .execute(&mut *conn)
                .await?;
        }
        tail.segment = None;
        let dir = self.dir.clone();
        let pause = self.snapshot_pause;
        let (bytes, segment) = blocking(move || {
            std::thread::sleep(pause);
            let name = format!("{}{seq:020}{}", SNAPSHOT.0, SNAPSHOT.1);
            if stalls_here("snapshot") {
                let whole = std::fs::read(&scratch).unwrap_or_default();
                let _ = files::write_atomic_unfinished(&dir, &name, &whole[..whole.len() / 2]);
                stall("snapshot");
            }
            let bytes = files::copy_atomic(&scratch, &dir, &name).map_err(|e| {
                replica_error(&format!("cannot write {}", dir.join(&name).display()), e)
            })?;
            let _ = std::fs::remove_file(&scratch);
            // Everything older is superseded: removed before the new segment begins, so
            // that no segment ever holds records after a newer one's.
            let (snapshots, segments) = listing(&dir)?;
            for (_, path) in snapshots.iter().filter(|(s, _)| *s < seq).chain(&segments) {
                std::fs::remove_file(path)
                    .map_err(|e| replica_error(&format!("cannot remove {}", path.display()), e))?;
            }
            files::sync_dir(&dir).map_err(|e| replica_error("cannot sync the replica", e))?;
            let segment = Segment::create(&dir, seq + 1)
                .map_err(|e| replica_error("cannot start a journal segment", e))?;
            Ok((bytes, segment))
        })
        .await?;
        tail.seq = seq;
        tail.segment = Some(segment);
        self.behind.store(false, Ordering::SeqCst);
        self.order.covered(ticket);
        self.counters.snapshots.fetch_add(1, Ordering::Relaxed);
        self.counters.snapshot_bytes.store(bytes, Ordering::Relaxed);
        tracing::info!(replica = %self.dir.display(), seq, bytes, "replica snapshot written");
        Ok(())
    }

    fn stats(&self) -> ReplicaStats {
        ReplicaStats {
            records: self.counters.records.load(Ordering::Relaxed),
            journal_bytes: self.counters.journal_bytes.load(Ordering::Relaxed),
            snapshots: self.counters.snapshots.load(Ordering::Relaxed),
            snapshot_bytes: self.counters.snapshot_bytes.load(Ordering::Relaxed),
        }
    }
}

/// What a coordinator found and did when it opened its replica.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplicaStart {
    /// The epoch it began.
    pub epoch: i64,
    /// Whether the database was rebuilt from the folder (`--restore`), and from what.
    pub restored: Option<Restored>,
}

impl Store {
    /// Opens the database at `path` with a replica in `config.dir` (see the module's doc):
    /// takes the folder (`owner.rs`), rebuilds a missing database from it when asked,
    /// refuses a database that is not the one the folder replicates, begins an epoch, and
    /// writes a first snapshot before anything is served.
    pub async fn open_replicated(
        path: &Path,
        config: &ReplicaConfig,
        now: Millis,
    ) -> CoordResult<(Self, ReplicaStart)> {
        let dir = config.dir.clone();
        std::fs::create_dir_all(&dir).map_err(|e| {
            replica_error(&format!("--replica {}: cannot create it", dir.display()), e)
        })?;
        let (take_over, stale) = (config.take_over, config.stale);
        let owner = {
            let dir = dir.clone();
            Arc::new(blocking(move || Owner::acquire(&dir, take_over, stale)).await?)
        };
        // Files a killed owner left half-written beside their names (never renamed in).
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with('.') && name.ends_with(".tmp") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let manifest = read_manifest(&dir)?;
        let (snapshots, segments) = listing(&dir)?;
        let exists = path.exists();
        let restored = match (exists, &manifest, config.restore) {
            (true, _, true) => {
                owner.release();
                return Err(CoordError::FailedPrecondition(format!(
                    "--restore rebuilds --db from the replica, but {} exists: move it away first, \
                     or drop --restore to go on with it",
                    path.display()
                )));
            }
            (false, None, true) => {
                owner.release();
                return Err(CoordError::FailedPrecondition(format!(
                    "--restore: the replica {} holds no campaign to restore",
                    dir.display()
                )));
            }
            (false, Some(m), false) => {
                owner.release();
                return Err(CoordError::FailedPrecondition(format!(
                    "--db {} does not exist, but the replica {} holds a campaign (epoch {}): pass \
                     --restore to rebuild the database from it, or name the database it replicates",
                    path.display(),
                    dir.display(),
                    m.epoch
                )));
            }
            (_, None, false) if !(snapshots.is_empty() && segments.is_empty()) => {
                owner.release();
                return Err(CoordError::FailedPrecondition(format!(
                    "--replica {} holds snapshots or journal segments but no manifest: it is not a \
                     replica this build wrote whole; use an empty folder",
                    dir.display()
                )));
            }
            (false, Some(_), true) => {
                let (dir, path) = (dir.clone(), path.to_path_buf());
                Some(blocking(move || rebuild(&dir, &path)).await?)
            }
            _ => None,
        };
        // Sequence numbers go on from the highest the folder holds, so that the first
        // snapshot supersedes everything in it (a restart's and a restore's alike).
        let high = high_seq(&snapshots, &segments)?;
        let replica = Arc::new(Replica {
            scratch: scratch_path(path),
            dir: dir.clone(),
            owner,
            compact_bytes: config.compact_bytes,
            snapshot_pause: config.snapshot_pause,
            active: AtomicBool::new(false),
            behind: AtomicBool::new(false),
            tail: tokio::sync::Mutex::new(Tail {
                seq: high,
                ..Tail::default()
            }),
            order: Order::default(),
            noted: Arc::default(),
            counters: Counters::default(),
            closing: tokio::sync::watch::Sender::new(false),
            lost: tokio::sync::watch::Sender::new(false),
        });
        let store = match Self::open_with(path, Some(replica.clone())).await {
            Ok(s) => s,
            Err(e) => {
                replica.owner.release();
                return Err(e);
            }
        };
        let started = store.start_replica(&replica, manifest, restored, now).await;
        match started {
            Ok(start) => Ok((store, start)),
            Err(e) => {
                store.close().await;
                Err(e)
            }
        }
    }

    async fn start_replica(
        &self,
        replica: &Arc<Replica>,
        manifest: Option<Manifest>,
        restored: Option<Restored>,
        now: Millis,
    ) -> CoordResult<ReplicaStart> {
        let newest = self.newest_epoch().await?;
        if let (Some(m), None) = (&manifest, &restored) {
            let matches = newest
                .as_ref()
                .is_some_and(|e| e.replica_id == m.id && e.epoch == m.epoch);
            if !matches {
                let found = newest.map_or("no epoch".to_string(), |e| {
                    format!("epoch {} of replica {}", e.epoch, e.replica_id)
                });
                return Err(CoordError::FailedPrecondition(format!(
                    "--db {} is not the database the replica {} was last written from (it holds {found}; \
                     the replica is at epoch {} of replica {}): it is an older or another copy. Move \
                     it away and start with --restore",
                    self.path().display(),
                    replica.dir.display(),
                    m.epoch,
                    m.id
                )));
            }
        }
        let id = match &manifest {
            Some(m) => m.id.clone(),
            None => owner::random_id()?,
        };
        let floor = manifest.as_ref().map_or(0, |m| m.epoch);
        let epoch = self
            .begin_epoch(&id, restored.is_some(), floor, now)
            .await?;
        {
            let dir = replica.dir.clone();
            let bytes = serde_json::to_vec(&Manifest { id, epoch })
                .map_err(|e| CoordError::Internal(format!("manifest: {e}")))?;
            blocking(move || {
                files::write_atomic(&dir, MANIFEST, &bytes)
                    .map_err(|e| replica_error("cannot write the replica's manifest", e))
            })
            .await?;
        }
        replica.active.store(true, Ordering::SeqCst);
        replica.snapshot(&self.pool).await?;
        spawn_tasks(replica.clone(), self.pool.clone());
        Ok(ReplicaStart { epoch, restored })
    }

    /// Returns once every change committed so far is durable in the replica (at once
    /// without one); what is acknowledged to a worker is acknowledged only after this.
    pub async fn durable(&self) -> CoordResult<()> {
        match &self.replica {
            Some(r) => r.flush(&self.pool).await,
            None => Ok(()),
        }
    }

    /// What the replica has written since the store was opened (`None` without one).
    pub fn replica_stats(&self) -> Option<ReplicaStats> {
        self.replica.as_ref().map(|r| r.stats())
    }

    /// Resolves if another coordinator takes the replica over (never without one): the
    /// coordinator then stops, acknowledging nothing more.
    pub async fn replica_lost(&self) {
        match &self.replica {
            Some(r) => {
                let mut rx = r.lost.subscribe();
                let _ = rx.wait_for(|lost| *lost).await;
            }
            None => std::future::pending().await,
        }
    }

    /// On close: the last changes flushed and the folder released.
    pub(super) async fn close_replica(&self) {
        let Some(r) = &self.replica else { return };
        if let Err(e) = r.flush(&self.pool).await {
            tracing::warn!(error = %e, "closing: the replica's last changes were not written");
        }
        r.closing.send_replace(true);
        r.active.store(false, Ordering::SeqCst);
        r.owner.release();
    }
}

/// Where `VACUUM INTO` writes a snapshot before it is copied in.
fn scratch_path(db: &Path) -> PathBuf {
    let mut name = db.file_name().unwrap_or_default().to_os_string();
    name.push(".replica-snapshot");
    db.with_file_name(name)
}

/// The owner's heartbeat and the background flush of what no request waits for.
fn spawn_tasks(replica: Arc<Replica>, pool: SqlitePool) {
    let mut closing = replica.closing.subscribe();
    let r = replica.clone();
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = tokio::time::sleep(r.owner.interval()) => {}
                _ = closing.wait_for(|c| *c) => return,
            }
            let owner = r.owner.clone();
            if let Err(e) = blocking(move || owner.renew()).await {
                if r.owner.is_lost() {
                    r.lost.send_replace(true);
                    return;
                }
                tracing::warn!(error = %e, "the replica's owner file could not be renewed");
            }
        }
    });
    let mut closing = replica.closing.subscribe();
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                _ = closing.wait_for(|c| *c) => return,
            }
            if let Err(e) = replica.flush(&pool).await {
                tracing::warn!(error = %e, "the replica's background flush failed; will retry");
            }
        }
    });
}
