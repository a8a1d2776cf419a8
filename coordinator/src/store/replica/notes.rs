//! The notes of changed rows and the rows they name. SQLite's update hook on the one
//! writing connection notes every row a statement inserts, updates or deletes in the main
//! database ([`Noted`], filled by the hook `Replica::install` sets); the rows are read on
//! that connection by a flush while it holds it, or by the group writer inside the
//! transaction it is about to commit, so that it never queues behind itself for the
//! connection. A read that fails puts its notes back.
//!
//! The hook sees every change the store makes because of what its SQL does not do: every
//! table has a rowid (no `WITHOUT ROWID`), no statement resolves a conflict by `REPLACE`
//! (whose deletions the hook is not told of), and every `DELETE` has a `WHERE` (a bare
//! one is SQLite's truncation, which skips the hook). `tests/store/replicating.rs`
//! checks the migrations and the store's SQL for all three. Noting in Rust instead of by
//! temporary triggers into a temporary table costs a few tens of nanoseconds a row
//! instead of about a microsecond and a half (measured in BENCHMARKS.md); notes of a
//! change that is then rolled back are harmless, since a record carries the row as it
//! stands.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;
use std::sync::Mutex;

use sqlx::SqlitePool;

use super::journal::{TableChanges, Value};
use super::order::Order;
use super::replica_error;
use crate::error::CoordResult;

/// Changed rows past which a snapshot is cheaper than a record: a submission of the paper
/// campaign (264,201 new jobs) is one `VACUUM INTO` in SQLite's C instead of a record of
/// every row through Rust (which took the debug build past the RPC's 30 s deadline).
const SNAPSHOT_OVER_ROWS: usize = 50_000;

/// What a flush finds in the notes of changed rows.
pub(in crate::store) enum Notes {
    /// Nothing changed since the last record.
    Unchanged,
    /// More than [`SNAPSHOT_OVER_ROWS`] rows changed: a snapshot replaces the record (the
    /// notes are left for it).
    Many,
    /// The changed rows as they now stand, the notes cleared.
    Rows(Vec<TableChanges>),
}

/// The rowids the update hook noted since the last record, by table.
#[derive(Debug, Default)]
pub(in crate::store) struct Noted(Mutex<NotedRows>);

#[derive(Debug, Default)]
struct NotedRows {
    tables: BTreeMap<String, BTreeSet<i64>>,
    count: usize,
}

/// What [`Noted::take`] found.
enum Taken {
    Nothing,
    Over,
    Rows(BTreeMap<String, BTreeSet<i64>>),
}

impl NotedRows {
    fn note(&mut self, table: &str, rowid: i64) {
        let fresh = match self.tables.get_mut(table) {
            Some(set) => set.insert(rowid),
            None => {
                self.tables
                    .insert(table.to_string(), BTreeSet::from([rowid]));
                true
            }
        };
        self.count += usize::from(fresh);
    }
}

impl Noted {
    fn rows(&self) -> std::sync::MutexGuard<'_, NotedRows> {
        // A panic elsewhere while holding it leaves plain data behind: still usable.
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Notes a changed row (the update hook's callback: it runs inside SQLite's step).
    pub(super) fn note(&self, table: &str, rowid: i64) {
        self.rows().note(table, rowid);
    }

    /// Forgets every note (a snapshot covers them).
    pub(super) fn clear(&self) {
        *self.rows() = NotedRows::default();
    }

    /// Takes the notes, unless there are none or more than `limit` (left for a snapshot).
    fn take(&self, limit: usize) -> Taken {
        let mut rows = self.rows();
        match rows.count {
            0 => Taken::Nothing,
            n if n > limit => Taken::Over,
            _ => Taken::Rows(std::mem::take(&mut *rows).tables),
        }
    }

    /// Puts back notes taken by a read that failed.
    fn put_back(&self, taken: BTreeMap<String, BTreeSet<i64>>) {
        let mut rows = self.rows();
        for (table, rowids) in taken {
            for rowid in rowids {
                rows.note(&table, rowid);
            }
        }
    }
}

/// Takes the notes of changed rows on the writing connection, with the rows as they now
/// stand, and the record's ticket. No transaction is needed: nothing else writes while
/// the one writing connection is held.
pub(super) async fn changed_rows(
    pool: &SqlitePool,
    order: &Order,
    noted: &Noted,
) -> CoordResult<(u64, Notes)> {
    let mut conn = pool.acquire().await?;
    let notes = with_raw(&mut conn, |raw| collect_notes(raw, noted)).await?;
    Ok((order.ticket(), notes))
}

/// Runs `f` on the connection's raw handle through rusqlite (the same SQLite library sqlx
/// links): the rows are read on the one writing connection that changed them, at about a
/// microsecond a row where sqlx's per-row hand-off took
/// some 30 (measured in `coordctl bench --replica`: 2.9 s of a 3.7 s run went to reading
/// rows). It runs on the calling task's thread, for the rows of a few commits: a
/// millisecond or so.
pub(super) async fn with_raw<T>(
    conn: &mut sqlx::SqliteConnection,
    f: impl FnOnce(&rusqlite::Connection) -> rusqlite::Result<T>,
) -> CoordResult<T> {
    let mut handle = conn.lock_handle().await?;
    // SAFETY: the handle is sqlx's open connection, locked for this scope (its worker
    // thread runs nothing meanwhile); the rusqlite wrapper borrows it without closing it
    // on drop and is dropped before the lock is released. Both crates link the one
    // libsqlite3-sys build, so the handle's type is rusqlite's own.
    let raw = unsafe { rusqlite::Connection::from_handle(handle.as_raw_handle().as_ptr()) };
    let raw = raw.map_err(|e| replica_error("reading changed rows", e))?;
    let read = f(&raw).map_err(|e| replica_error("reading changed rows", e));
    drop(raw);
    drop(handle);
    read
}

/// Takes the notes and reads their rows (inside the group writer's transaction, or on
/// the connection a flush holds). `sqlite_sequence`
/// (AUTOINCREMENT's counters) rides along whole. Should the read fail, the notes are put
/// back for the next one.
pub(super) fn collect_notes(conn: &rusqlite::Connection, noted: &Noted) -> rusqlite::Result<Notes> {
    let taken = match noted.take(SNAPSHOT_OVER_ROWS) {
        Taken::Nothing => return Ok(Notes::Unchanged),
        Taken::Over => return Ok(Notes::Many),
        Taken::Rows(taken) => taken,
    };
    match read_rows(conn, &taken) {
        Ok(tables) => Ok(Notes::Rows(tables)),
        Err(e) => {
            noted.put_back(taken);
            Err(e)
        }
    }
}

/// The noted rows of each table as they now stand, and `sqlite_sequence` whole.
fn read_rows(
    conn: &rusqlite::Connection,
    taken: &BTreeMap<String, BTreeSet<i64>>,
) -> rusqlite::Result<Vec<TableChanges>> {
    let mut tables = Vec::with_capacity(taken.len() + 1);
    let mut rowids = String::new();
    for (name, noted) in taken {
        if name == "sqlite_sequence" {
            continue;
        }
        rowids.clear();
        rowids.push('[');
        for (k, rowid) in noted.iter().enumerate() {
            let sep = if k > 0 { "," } else { "" };
            let _ = write!(rowids, "{sep}{rowid}");
        }
        rowids.push(']');
        // Each noted row joined to what stands at its rowid: none there, it was deleted.
        let q = name.replace('"', "\"\"");
        let mut stmt = conn.prepare(&format!(
            "SELECT n.value, t.rowid, t.* FROM json_each(?1) n \
             LEFT JOIN main.\"{q}\" t ON t.rowid = n.value ORDER BY n.key"
        ))?;
        tables.push(table_changes(name, &mut stmt, [&rowids])?);
    }
    let mut stmt = conn.prepare("SELECT rowid, rowid, * FROM main.sqlite_sequence")?;
    tables.push(table_changes("sqlite_sequence", &mut stmt, [])?);
    Ok(tables)
}

/// One table's changes from a query of `noted rowid, rowid standing (NULL: deleted),
/// the row's columns…`.
fn table_changes(
    name: &str,
    stmt: &mut rusqlite::Statement<'_>,
    params: impl rusqlite::Params,
) -> rusqlite::Result<TableChanges> {
    use rusqlite::types::ValueRef as V;
    let columns: Vec<String> = stmt.column_names()[2..]
        .iter()
        .map(|c| c.to_string())
        .collect();
    let width = columns.len();
    let mut changes = TableChanges {
        name: name.to_string(),
        columns,
        ..TableChanges::default()
    };
    let mut rows = stmt.query(params)?;
    while let Some(r) = rows.next()? {
        let rowid: i64 = r.get(0)?;
        if r.get_ref(1)? == V::Null {
            changes.deleted.push(rowid);
            continue;
        }
        let mut values = Vec::with_capacity(width);
        for i in 2..2 + width {
            values.push(match r.get_ref(i)? {
                V::Null => Value::Null,
                V::Integer(n) => Value::Integer(n),
                V::Real(x) => Value::Real(x),
                V::Text(t) => Value::Text(String::from_utf8_lossy(t).into_owned()),
                V::Blob(b) => Value::Blob(b.to_vec()),
            });
        }
        changes.rows.push((rowid, values));
    }
    Ok(changes)
}
