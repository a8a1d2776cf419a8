//! Every stored result of a phase read at once (`export`: the tables, the report,
//! Python's frames) on a connection of its own, through rusqlite on a blocking thread;
//! and the results stored after a position (`since`: a follower's reads, `ResultsSince`,
//! the dashboard's feed) on one plain connection a reader keeps.
//!
//! Why not sqlx: it hands every row over from its connection's worker thread to the
//! reading task with a wake-up, and for the paper's 262,440 training results that
//! hand-off was most of the 3.3 s its query took, where the same query on one plain
//! connection takes about 1 s (BENCHMARKS.md, "Loading a table"). Reading the two halves
//! of the job ids on two sqlx connections at once gained 7 %.
//! Here each half is one statement on its own plain connection, on its own thread. This
//! module only reads; every write stays with sqlx and the group writer.

use std::path::Path;
use std::time::Duration;

use goodbody_common::job::Phase;
use rusqlite::{Connection, OpenFlags, Row};

use crate::error::{CoordError, CoordResult};
use crate::records::{Provenance, ResultRecord, SlurmIds};

/// The results of `phase` (of every phase: `None`) in the database at `path`, in job
/// order: the two halves of the job ids read at once, on two connections and two
/// threads. Each half is one snapshot, and the second is taken as the first begins, so
/// every result stored before the read began is in it, and one stored while it ran may
/// be (a finished campaign's export is exact). Blocks: run it on a blocking thread.
pub(super) fn export(path: &Path, phase: Option<Phase>) -> CoordResult<Vec<ResultRecord>> {
    // The ends of the rowid tree: no scan.
    let (first, last): (Option<i64>, Option<i64>) = open(path)?
        .query_row("SELECT MIN(job_id), MAX(job_id) FROM results", [], |r| {
            Ok((r.get(0)?, r.get(1)?))
        })
        .map_err(failed)?;
    let (Some(first), Some(last)) = (first, last) else {
        return Ok(Vec::new());
    };
    let middle = first + (last - first) / 2;
    let (records, rest) = std::thread::scope(|s| {
        let second = s.spawn(|| range(path, phase, middle + 1, last));
        let first = range(path, phase, first, middle);
        let second = second
            .join()
            .map_err(|_| CoordError::Internal("the second reader stopped".into()));
        (first, second)
    });
    let (mut records, rest) = (records?, rest??);
    records.extend(rest);
    Ok(records)
}

/// A reader's plain connection for [`since`], opened at its first use and kept (a
/// follower reads many times a second; opening a connection parses the schema).
pub(super) type FollowConnection = std::sync::Arc<std::sync::Mutex<Option<Connection>>>;

/// Up to `limit` results stored after the one numbered `after` in the storing order,
/// each with its number, read on `slot`'s connection (opened on the file at `path` when
/// there is none). The follower's reads went through sqlx before: at 22,000 results a
/// second its per-row hand-off cost the campaign about 10 % (BENCHMARKS.md,
/// "Streaming"). Blocks: run it on a blocking thread.
pub(super) fn since(
    slot: &FollowConnection,
    path: &Path,
    after: u64,
    limit: u32,
) -> CoordResult<Vec<(u64, ResultRecord)>> {
    let mut guard = slot
        .lock()
        .map_err(|_| CoordError::Internal("a follower's read panicked".into()))?;
    let conn = match guard.as_mut() {
        Some(conn) => conn,
        None => guard.insert(open(path)?),
    };
    let mut statement = conn
        .prepare_cached(
            "SELECT j.id, j.key, r.phase, r.payload, r.blob, r.attempt, r.worker_id, r.host,
                    r.slurm_job_id, r.slurm_array_job_id, r.slurm_array_task_id,
                    r.slurm_restart_count, r.cpu_seconds, r.wall_seconds, r.build, r.cpu, r.isa,
                    r.created_ms, r.origin, r.stored_order
             FROM results r INDEXED BY results_in_order JOIN jobs j ON j.id = r.job_id
             WHERE r.stored_order > ?1 ORDER BY r.stored_order LIMIT ?2",
        )
        .map_err(failed)?;
    let mut rows = statement
        .query(rusqlite::params![
            i64::try_from(after).unwrap_or(i64::MAX),
            i64::from(limit)
        ])
        .map_err(failed)?;
    let mut records = Vec::new();
    while let Some(row) = rows.next().map_err(failed)? {
        let order: i64 = row.get(19).map_err(failed)?;
        records.push((order as u64, record(row).map_err(failed)??));
    }
    Ok(records)
}

/// A read-only connection to the database at `path`.
fn open(path: &Path) -> CoordResult<Connection> {
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let conn = Connection::open_with_flags(path, flags).map_err(failed)?;
    conn.busy_timeout(Duration::from_secs(5)).map_err(failed)?;
    Ok(conn)
}

/// The results of `phase` whose job ids are in `first..=last`, in job order.
fn range(
    path: &Path,
    phase: Option<Phase>,
    first: i64,
    last: i64,
) -> CoordResult<Vec<ResultRecord>> {
    let conn = open(path)?;
    let mut statement = conn
        .prepare(
            "SELECT j.id, j.key, r.phase, r.payload, r.blob, r.attempt, r.worker_id, r.host,
                    r.slurm_job_id, r.slurm_array_job_id, r.slurm_array_task_id,
                    r.slurm_restart_count, r.cpu_seconds, r.wall_seconds, r.build, r.cpu, r.isa,
                    r.created_ms, r.origin
             FROM results r JOIN jobs j ON j.id = r.job_id
             WHERE r.job_id BETWEEN ?1 AND ?2 AND (?3 IS NULL OR r.phase = ?3)
             ORDER BY r.job_id",
        )
        .map_err(failed)?;
    let mut rows = statement
        .query(rusqlite::params![first, last, phase.map(Phase::name)])
        .map_err(failed)?;
    let mut records = Vec::new();
    while let Some(row) = rows.next().map_err(failed)? {
        records.push(record(row).map_err(failed)??);
    }
    Ok(records)
}

/// One row as a record (its phase checked: the store wrote it).
fn record(r: &Row<'_>) -> rusqlite::Result<CoordResult<ResultRecord>> {
    let phase: String = r.get(2)?;
    let phase = match Phase::parse(&phase) {
        Ok(p) => p,
        Err(e) => return Ok(Err(CoordError::Internal(format!("stored row: {e}")))),
    };
    Ok(Ok(ResultRecord {
        job_id: r.get(0)?,
        job_key: r.get(1)?,
        phase,
        result_json: r.get(3)?,
        blob: r.get(4)?,
        attempt: r.get::<_, i64>(5)? as u32,
        worker_id: r.get(6)?,
        provenance: Provenance {
            host: r.get(7)?,
            slurm: SlurmIds {
                job_id: r.get(8)?,
                array_job_id: r.get(9)?,
                array_task_id: r.get(10)?,
                restart_count: r.get::<_, i64>(11)? as u32,
            },
            cpu_seconds: r.get(12)?,
            wall_seconds: r.get(13)?,
            build: r.get(14)?,
            cpu: r.get(15)?,
            isa: r.get(16)?,
        },
        stored_ms: r.get(17)?,
        origin: r.get(18)?,
    }))
}

/// A failure of the read, as the store's other reads report theirs.
fn failed(e: rusqlite::Error) -> CoordError {
    CoordError::Internal(format!("store error (reading results): {e}"))
}
