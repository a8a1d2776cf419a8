//! Rebuilding a database from a replica folder (`coordinator --restore`): the newest
//! snapshot copied beside the database's path, every journal record after it replayed in
//! order (deletions, then each row's image put in place by rowid), checked, and renamed
//! to the database's path only when whole. A record torn by a crash can only be the last
//! of the last segment (one writer, fsync after each): replay stops before it, and since
//! its flush never finished, nothing in it was acknowledged. A gap in the sequence, or
//! damage anywhere else, refuses the restore by name.

use std::path::Path;

use rusqlite::types::Value as SqlValue;
use serde::Serialize;

use super::journal::{self, Record, Value};
use super::{listing, replica_error};
use crate::error::{CoordError, CoordResult};

/// What a restore found and replayed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Restored {
    /// The snapshot's sequence number.
    pub snapshot_seq: u64,
    /// Journal records replayed after it.
    pub records: u64,
    /// The last sequence number restored.
    pub last_seq: u64,
    /// Whether a torn last record was left out.
    pub torn_tail: bool,
}

fn sql_value(v: &Value) -> SqlValue {
    match v {
        Value::Null => SqlValue::Null,
        Value::Integer(i) => SqlValue::Integer(*i),
        Value::Real(r) => SqlValue::Real(*r),
        Value::Text(s) => SqlValue::Text(s.clone()),
        Value::Blob(b) => SqlValue::Blob(b.clone()),
    }
}

fn quoted(name: &str) -> String {
    format!("\"{}\"", name.replace('"', "\"\""))
}

fn apply(conn: &rusqlite::Connection, record: &Record) -> rusqlite::Result<()> {
    for t in &record.tables {
        let table = quoted(&t.name);
        if !t.deleted.is_empty() {
            let mut del = conn.prepare_cached(&format!("DELETE FROM {table} WHERE rowid = ?1"))?;
            for rowid in &t.deleted {
                del.execute([rowid])?;
            }
        }
        if t.rows.is_empty() {
            continue;
        }
        let cols: Vec<String> = t.columns.iter().map(|c| quoted(c)).collect();
        let marks: Vec<String> = (0..=cols.len()).map(|i| format!("?{}", i + 1)).collect();
        let mut put = conn.prepare_cached(&format!(
            "INSERT OR REPLACE INTO {table} (rowid, {}) VALUES ({})",
            cols.join(", "),
            marks.join(", ")
        ))?;
        for (rowid, values) in &t.rows {
            let mut params = Vec::with_capacity(values.len() + 1);
            params.push(SqlValue::Integer(*rowid));
            params.extend(values.iter().map(sql_value));
            put.execute(rusqlite::params_from_iter(params))?;
        }
    }
    Ok(())
}

/// Rebuilds the database at `db` (which must not exist) from the replica in `dir`.
pub fn rebuild(dir: &Path, db: &Path) -> CoordResult<Restored> {
    if db.exists() {
        return Err(CoordError::FailedPrecondition(format!(
            "{} exists; a restore never writes over a database",
            db.display()
        )));
    }
    let (snapshots, segments) = listing(dir)?;
    let Some((snapshot_seq, snapshot)) = snapshots.last().cloned() else {
        return Err(CoordError::Replica(format!(
            "the replica {} has no snapshot to restore from",
            dir.display()
        )));
    };
    let mut building = db.as_os_str().to_os_string();
    building.push(".restoring");
    let building = std::path::PathBuf::from(building);
    let _ = std::fs::remove_file(&building);
    if let Some(parent) = db.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| replica_error(&format!("cannot create {}", parent.display()), e))?;
    }
    std::fs::copy(&snapshot, &building)
        .map_err(|e| replica_error(&format!("cannot copy {}", snapshot.display()), e))?;
    let sql = |e: rusqlite::Error| replica_error("replaying the journal", e);
    let conn = rusqlite::Connection::open(&building).map_err(sql)?;
    conn.execute_batch("PRAGMA foreign_keys = OFF; BEGIN;")
        .map_err(sql)?;
    let mut expected = snapshot_seq + 1;
    let mut records = 0;
    let mut torn_tail = false;
    let last_segment = segments.last().map(|(s, _)| *s);
    for (first, path) in &segments {
        let read = journal::read_segment(path)
            .map_err(|e| replica_error(&format!("cannot read {}", path.display()), e))?;
        for record in &read.records {
            if record.seq < expected {
                continue;
            }
            if record.seq != expected {
                return Err(CoordError::Replica(format!(
                    "the replica's journal skips from record {} to {} in {}: it is incomplete",
                    expected - 1,
                    record.seq,
                    path.display()
                )));
            }
            apply(&conn, record).map_err(sql)?;
            expected += 1;
            records += 1;
        }
        if let Some(at) = read.torn_at {
            if Some(*first) != last_segment {
                return Err(CoordError::Replica(format!(
                    "the replica's journal segment {} is damaged at byte {at}, and later segments follow it",
                    path.display()
                )));
            }
            tracing::warn!(segment = %path.display(), at, "the journal's last record is torn (a crash inside a flush); it was never acknowledged and is left out");
            torn_tail = true;
        }
    }
    conn.execute_batch("COMMIT;").map_err(sql)?;
    let check: String = conn
        .query_row("PRAGMA quick_check", [], |r| r.get(0))
        .map_err(sql)?;
    let dangling: i64 = conn
        .query_row("SELECT COUNT(*) FROM pragma_foreign_key_check", [], |r| {
            r.get(0)
        })
        .map_err(sql)?;
    drop(conn);
    if check != "ok" || dangling != 0 {
        return Err(CoordError::Replica(format!(
            "the database rebuilt from {} fails its checks (quick check: {check}; {dangling} rows \
             referring to missing ones); it is left at {}",
            dir.display(),
            building.display()
        )));
    }
    std::fs::rename(&building, db)
        .map_err(|e| replica_error(&format!("cannot rename into {}", db.display()), e))?;
    tracing::info!(replica = %dir.display(), snapshot_seq, records, torn_tail, "database restored from the replica");
    Ok(Restored {
        snapshot_seq,
        records,
        last_seq: expected - 1,
        torn_tail,
    })
}
