//! The notes of changed rows and the rows they name, read on the one writing connection
//! (its temporary schema holds the notes, which the triggers of `Replica::install` fill):
//! by a flush in a transaction of its own, or by the group writer inside the transaction
//! it is about to commit, so that it never queues behind itself for the connection.

use sqlx::SqlitePool;

use super::journal::{TableChanges, Value};
use super::order::Order;
use super::replica_error;
use crate::error::CoordResult;

/// Changed rows past which a snapshot is cheaper than a record: a submission of the paper
/// campaign (264,201 new jobs) is one `VACUUM INTO` in SQLite's C instead of a record of
/// every row through Rust (which took the debug build past the RPC's 30 s deadline).
const SNAPSHOT_OVER_ROWS: i64 = 50_000;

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

/// Reads and clears the notes of changed rows on the writing connection, with the rows
/// as they now stand, in a transaction of its own, and takes the record's ticket.
pub(super) async fn changed_rows(pool: &SqlitePool, order: &Order) -> CoordResult<(u64, Notes)> {
    let mut conn = pool.acquire().await?;
    let notes = with_raw(&mut conn, |raw| {
        raw.execute_batch("BEGIN")?;
        let read = collect_notes(raw);
        match &read {
            Ok(_) => raw.execute_batch("COMMIT")?,
            Err(_) => {
                let _ = raw.execute_batch("ROLLBACK");
            }
        }
        read
    })
    .await?;
    Ok((order.ticket(), notes))
}

/// Runs `f` on the connection's raw handle through rusqlite (the same SQLite library sqlx
/// links): the notes live in the writing connection's temporary schema, so they are read
/// on that connection, at about a microsecond a row where sqlx's per-row hand-off took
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

/// The notes' rows and their deletion, in the caller's transaction. `sqlite_sequence`
/// (AUTOINCREMENT's counters) rides along whole.
pub(super) fn collect_notes(conn: &rusqlite::Connection) -> rusqlite::Result<Notes> {
    let noted: i64 = conn.query_row(
        "SELECT COUNT(*) FROM (SELECT 1 FROM temp.replica_changes LIMIT ?1)",
        [SNAPSHOT_OVER_ROWS + 1],
        |r| r.get(0),
    )?;
    if noted > SNAPSHOT_OVER_ROWS {
        return Ok(Notes::Many);
    }
    if noted == 0 {
        return Ok(Notes::Unchanged);
    }
    let mut names: Vec<String> = {
        let mut stmt =
            conn.prepare("SELECT DISTINCT tbl FROM temp.replica_changes ORDER BY tbl")?;
        let names = stmt.query_map([], |r| r.get(0))?;
        names.collect::<rusqlite::Result<_>>()?
    };
    names.push("sqlite_sequence".into());
    let mut tables = Vec::with_capacity(names.len());
    for name in names {
        tables.push(if name == "sqlite_sequence" {
            let mut stmt = conn.prepare("SELECT rowid, rowid, * FROM main.sqlite_sequence")?;
            table_changes(&name, &mut stmt, [])?
        } else {
            // Each noted row joined to what stands at its rowid: none there, it was deleted.
            let q = name.replace('"', "\"\"");
            let mut stmt = conn.prepare(&format!(
                "SELECT n.rid, t.rowid, t.* FROM temp.replica_changes n \
                 LEFT JOIN main.\"{q}\" t ON t.rowid = n.rid WHERE n.tbl = ?1 ORDER BY n.rid"
            ))?;
            table_changes(&name, &mut stmt, [&name])?
        });
    }
    conn.execute("DELETE FROM temp.replica_changes", [])?;
    Ok(Notes::Rows(tables))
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
