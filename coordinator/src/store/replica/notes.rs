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

/// A note's column bits for a row put whole (inserted, or moved to a new rowid).
pub(super) const ALL: i64 = -1;

/// Columns past which a table's updates are journalled as whole rows (a note's bits are
/// one per column, below the sign bit).
const MAX_BITS: usize = 62;

/// The SQL expression, over a trigger's `OLD` and `NEW`, of the bits of the columns an
/// update changed, given the table's columns and declared types in order. `IS NOT` is
/// exact for the integer and text affinities (binary collation: the schema declares no
/// other); a real column is always counted as changed, since `-0.0 IS NOT 0.0` is false,
/// and a column of no or numeric affinity whenever it holds a real or changes type.
fn changed_columns(columns: &[(String, String)]) -> String {
    if columns.len() > MAX_BITS {
        return ALL.to_string();
    }
    let terms: Vec<String> = columns
        .iter()
        .enumerate()
        .map(|(i, (name, declared))| {
            let c = format!("\"{}\"", name.replace('"', "\"\""));
            let t = declared.to_ascii_uppercase();
            let differs =
                if t.contains("INT") || ["CHAR", "CLOB", "TEXT"].iter().any(|k| t.contains(k)) {
                    format!("OLD.{c} IS NOT NEW.{c}")
                } else if ["REAL", "FLOA", "DOUB"].iter().any(|k| t.contains(k)) {
                    "1".to_string()
                } else {
                    format!(
                        "OLD.{c} IS NOT NEW.{c} OR typeof(OLD.{c}) IS NOT typeof(NEW.{c}) \
                     OR typeof(NEW.{c}) = 'real'"
                    )
                };
            format!("(({differs}) << {i})")
        })
        .collect();
    if terms.is_empty() {
        "0".to_string()
    } else {
        terms.join(" | ")
    }
}

/// The notes' table (temporary: per connection, outside the database file), and the
/// settings their triggers need (a `REPLACE`'s deletion fires the delete trigger).
pub(super) const SCHEMA: [&str; 3] = [
    "PRAGMA recursive_triggers = ON",
    "PRAGMA temp_store = MEMORY",
    "CREATE TEMP TABLE IF NOT EXISTS replica_changes (tbl TEXT NOT NULL, rid INTEGER NOT NULL, \
     cols INTEGER NOT NULL, PRIMARY KEY (tbl, rid)) WITHOUT ROWID",
];

/// The temporary triggers that note every insert, update and delete of `table` (whose
/// columns and declared types are given in order), with the bits of the columns each
/// update changed; the notes of one row accumulate until a record reads them.
pub(super) fn triggers(table: &str, columns: &[(String, String)]) -> Vec<String> {
    let q = table.replace('"', "\"\"");
    let lit = table.replace('\'', "''");
    let changed = changed_columns(columns);
    // An update in place notes its row once; one that moves a row to a new rowid (which
    // the schema's updates never do) notes the old rowid as gone and the new one whole.
    [
        ("i", "INSERT", "", format!("('{lit}', NEW.rowid, {ALL})")),
        (
            "u",
            "UPDATE",
            " WHEN OLD.rowid = NEW.rowid",
            format!("('{lit}', NEW.rowid, {changed})"),
        ),
        (
            "m",
            "UPDATE",
            " WHEN OLD.rowid IS NOT NEW.rowid",
            format!("('{lit}', OLD.rowid, 0), ('{lit}', NEW.rowid, {ALL})"),
        ),
        ("d", "DELETE", "", format!("('{lit}', OLD.rowid, 0)")),
    ]
    .into_iter()
    .map(|(tag, event, when, rows)| {
        format!(
            "CREATE TEMP TRIGGER IF NOT EXISTS \"replica_{tag}_{q}\" AFTER {event} ON main.\"{q}\"{when} \
             BEGIN INSERT INTO replica_changes VALUES {rows} \
             ON CONFLICT (tbl, rid) DO UPDATE SET cols = cols | excluded.cols; END"
        )
    })
    .collect()
}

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
        if name == "sqlite_sequence" {
            let mut stmt = conn.prepare("SELECT rowid, rowid, *, -1 FROM main.sqlite_sequence")?;
            tables.extend(noted_changes(&name, &mut stmt, [])?);
        } else {
            // Each noted row joined to what stands at its rowid: none there, it was deleted.
            let q = name.replace('"', "\"\"");
            let mut stmt = conn.prepare(&format!(
                "SELECT n.rid, t.rowid, t.*, n.cols FROM temp.replica_changes n \
                 LEFT JOIN main.\"{q}\" t ON t.rowid = n.rid WHERE n.tbl = ?1 ORDER BY n.rid"
            ))?;
            tables.extend(noted_changes(&name, &mut stmt, [&name])?);
        }
    }
    conn.execute("DELETE FROM temp.replica_changes", [])?;
    Ok(Notes::Rows(tables))
}

/// One table's noted changes from a query of `noted rowid, rowid standing (NULL:
/// deleted), the row's columns…, the note's column bits`: the rows put whole and the
/// deletions, then one partial table per set of changed columns (a row whose update
/// changed nothing is left out).
fn noted_changes(
    name: &str,
    stmt: &mut rusqlite::Statement<'_>,
    params: impl rusqlite::Params,
) -> rusqlite::Result<Vec<TableChanges>> {
    let columns: Vec<String> = stmt.column_names()[2..stmt.column_count() - 1]
        .iter()
        .map(|c| c.to_string())
        .collect();
    let width = columns.len();
    let every = if width > MAX_BITS {
        ALL
    } else {
        (1i64 << width) - 1
    };
    let mut whole = TableChanges {
        name: name.to_string(),
        columns: columns.clone(),
        ..TableChanges::default()
    };
    let mut partial: std::collections::BTreeMap<i64, TableChanges> = Default::default();
    let mut rows = stmt.query(params)?;
    while let Some(r) = rows.next()? {
        let rowid: i64 = r.get(0)?;
        if r.get_ref(1)? == rusqlite::types::ValueRef::Null {
            whole.deleted.push(rowid);
            continue;
        }
        let bits: i64 = r.get(2 + width)?;
        if bits & every == every {
            whole.rows.push((
                rowid,
                (0..width)
                    .map(|i| value(r, 2 + i))
                    .collect::<rusqlite::Result<_>>()?,
            ));
            continue;
        }
        let bits = bits & every;
        if bits == 0 {
            continue;
        }
        let changed: Vec<usize> = (0..width).filter(|i| bits >> i & 1 == 1).collect();
        let table = partial.entry(bits).or_insert_with(|| TableChanges {
            name: name.to_string(),
            columns: changed.iter().map(|&i| columns[i].clone()).collect(),
            partial: true,
            ..TableChanges::default()
        });
        table.rows.push((
            rowid,
            changed
                .iter()
                .map(|&i| value(r, 2 + i))
                .collect::<rusqlite::Result<_>>()?,
        ));
    }
    let mut out = Vec::with_capacity(1 + partial.len());
    if !whole.rows.is_empty() || !whole.deleted.is_empty() {
        out.push(whole);
    }
    out.extend(partial.into_values());
    Ok(out)
}

/// A row's value at column `i`, as the journal keeps it.
fn value(r: &rusqlite::Row<'_>, i: usize) -> rusqlite::Result<Value> {
    use rusqlite::types::ValueRef as V;
    Ok(match r.get_ref(i)? {
        V::Null => Value::Null,
        V::Integer(n) => Value::Integer(n),
        V::Real(x) => Value::Real(x),
        V::Text(t) => Value::Text(String::from_utf8_lossy(t).into_owned()),
        V::Blob(b) => Value::Blob(b.to_vec()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A database with one table of every affinity, its notes installed.
    fn noted() -> rusqlite::Connection {
        let conn = rusqlite::Connection::open_in_memory().unwrap();
        conn.execute_batch(
            "CREATE TABLE t (id INTEGER PRIMARY KEY AUTOINCREMENT, n INTEGER, s TEXT, \
             x REAL, b BLOB, u)",
        )
        .unwrap();
        for sql in SCHEMA {
            conn.execute_batch(sql).unwrap();
        }
        let columns: Vec<(String, String)> = conn
            .prepare("SELECT name, type FROM pragma_table_info('t') ORDER BY cid")
            .unwrap()
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap()
            .collect::<rusqlite::Result<_>>()
            .unwrap();
        for sql in triggers("t", &columns) {
            conn.execute_batch(&sql).unwrap();
        }
        conn
    }

    fn tables(conn: &rusqlite::Connection) -> Vec<TableChanges> {
        match collect_notes(conn).unwrap() {
            Notes::Rows(t) => t.into_iter().filter(|t| t.name == "t").collect(),
            Notes::Unchanged => Vec::new(),
            Notes::Many => panic!("a few rows are not many"),
        }
    }

    #[test]
    fn an_update_is_journalled_by_the_columns_it_changed_and_an_insert_whole() {
        let conn = noted();
        conn.execute_batch(
            "INSERT INTO t (n, s, x, b, u) VALUES (1, 'a', 0.5, x'00', 1), \
             (2, 'b', 0.0, x'01', 2); UPDATE t SET s = 'c' WHERE id = 1",
        )
        .unwrap();
        // Inserted and then updated before the record: whole rows.
        let t = tables(&conn);
        assert_eq!(t.len(), 1);
        assert!(!t[0].partial && t[0].rows.len() == 2 && t[0].columns.len() == 6);
        // The text alone changes (the real column is always counted: -0.0 IS NOT 0.0 is
        // false); the other row's blob-typed column moves from an integer to a real.
        conn.execute_batch(
            "UPDATE t SET s = 'd' WHERE id = 1; UPDATE t SET x = -0.0, u = 2.0 WHERE id = 2",
        )
        .unwrap();
        let t = tables(&conn);
        let cols: Vec<_> = t.iter().map(|t| (t.partial, t.columns.clone())).collect();
        assert_eq!(
            cols,
            vec![
                (true, vec!["s".to_string(), "x".to_string()]),
                (true, vec!["x".to_string(), "u".to_string()]),
            ]
        );
        assert_eq!(
            t[0].rows,
            vec![(1, vec![Value::Text("d".into()), Value::Real(0.5)])]
        );
        let stands: (f64, f64) = conn
            .query_row("SELECT x, u FROM t WHERE id = 2", [], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .unwrap();
        match &t[1].rows[0].1[..] {
            [Value::Real(x), Value::Real(u)] => {
                assert_eq!(
                    (x.to_bits(), u.to_bits()),
                    (stands.0.to_bits(), stands.1.to_bits())
                );
            }
            other => panic!("{other:?}"),
        }
        // A delete is a deletion whatever changed before it; an update that changes
        // nothing carries only the columns holding reals (the real one, and the untyped
        // one that now holds 2.0).
        conn.execute_batch(
            "UPDATE t SET n = 9 WHERE id = 1; DELETE FROM t WHERE id = 1; \
             UPDATE t SET n = n WHERE id = 2",
        )
        .unwrap();
        let t = tables(&conn);
        assert_eq!(t.len(), 2, "{t:?}");
        assert!(!t[0].partial && t[0].rows.is_empty() && t[0].deleted == vec![1]);
        assert!(t[1].partial && t[1].columns == vec!["x".to_string(), "u".to_string()]);
        // An outer statement's conflict policy does not override the notes' upsert: an
        // `UPDATE OR REPLACE` adds its columns to the row's earlier ones, and a row deleted
        // and put back by `INSERT OR IGNORE` is whole.
        conn.execute_batch(
            "UPDATE t SET s = 'f' WHERE id = 2; UPDATE OR REPLACE t SET b = x'02' WHERE id = 2; \
             INSERT INTO t (id, n) VALUES (3, 1)",
        )
        .unwrap();
        let t = tables(&conn);
        // (The untyped column holds a real, so it is carried too.)
        let changed: Vec<&str> = t[1].columns.iter().map(String::as_str).collect();
        assert_eq!(changed, ["s", "x", "b", "u"], "{t:?}");
        conn.execute_batch(
            "DELETE FROM t WHERE id = 3; INSERT OR IGNORE INTO t (id, n) VALUES (3, 2)",
        )
        .unwrap();
        let t = tables(&conn);
        assert_eq!(t.len(), 1, "{t:?}");
        assert!(!t[0].partial && t[0].deleted.is_empty() && t[0].rows[0].0 == 3);
        conn.execute_batch("DELETE FROM t WHERE id = 3").unwrap();
        tables(&conn);
        // A row moved to a new rowid: gone from the old, whole at the new.
        conn.execute_batch("UPDATE t SET id = 7 WHERE id = 2")
            .unwrap();
        let t = tables(&conn);
        assert_eq!(t.len(), 1, "{t:?}");
        assert!(!t[0].partial && t[0].deleted == vec![2]);
        assert_eq!((t[0].rows.len(), t[0].rows[0].0), (1, 7));
        assert_eq!(tables(&conn), Vec::new(), "the notes were cleared");
    }
}
