//! The replica against real files: many workers acquiring, checkpointing and completing
//! at once — the group writer's records read inside its transactions, the other writes'
//! records read by flushes, all appended in commit order — and a database rebuilt from
//! a copy of the folder taken once every answer is in holds exactly what the live one
//! holds, row for row, whether the journal is compacted after every record or never.

use std::path::{Path, PathBuf};
use std::time::Duration;

use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::store::replica::{rebuild, ReplicaConfig};

use crate::{noop, noop_campaign, worker, Grant, LeasePolicy, Provenance, Scratch, Store};

/// Every table's rows in rowid order, as text: what two databases must share.
fn dump(db: &Path) -> Vec<(String, Vec<String>)> {
    let conn = rusqlite::Connection::open(db).unwrap();
    let mut names: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    names.retain(|n| n != "sqlite_stat1");
    names
        .into_iter()
        .map(|name| {
            let mut stmt = conn
                .prepare(&format!("SELECT rowid, * FROM \"{name}\" ORDER BY rowid"))
                .unwrap();
            let width = stmt.column_count();
            let rows = stmt
                .query_map([], |r| {
                    let mut row = String::new();
                    for i in 0..width {
                        row.push_str(&format!("{:?}|", r.get_ref(i)?));
                    }
                    Ok(row)
                })
                .unwrap()
                .collect::<Result<Vec<_>, _>>()
                .unwrap();
            (name, rows)
        })
        .collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// A store on `live.db` in `scratch` with its replica in `replica/` (compacted past
/// `compact_bytes`, each snapshot held open `snapshot_pause`), `jobs` no-op jobs
/// submitted; the store, the database and the folder.
async fn replicated(
    scratch: &Scratch,
    compact_bytes: u64,
    snapshot_pause: Duration,
    jobs: u32,
) -> (Store, PathBuf, PathBuf) {
    let (db, dir) = (scratch.path("live.db"), scratch.path("replica"));
    let config = ReplicaConfig {
        dir: dir.clone(),
        restore: false,
        take_over: false,
        stale: Duration::from_secs(30),
        compact_bytes,
        snapshot_pause,
    };
    let (store, _) = Store::open_replicated(&db, &config, Millis::new(0))
        .await
        .unwrap();
    store
        .submit(&noop_campaign("r", jobs), "", Millis::new(0))
        .await
        .unwrap();
    (store, db, dir)
}

fn run_campaign_and_rebuild(compact_bytes: u64, tag: &str) {
    let rt = crate::rt2();
    rt.block_on(async {
        let scratch = Scratch::new(tag);
        let (store, db, dir) = replicated(&scratch, compact_bytes, Duration::ZERO, 300).await;
        let mut tasks = Vec::new();
        for w in 0..12u64 {
            let store = store.clone();
            tasks.push(tokio::spawn(async move {
                let policy = LeasePolicy::default();
                let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
                let id = worker(&store).await;
                let mut done = 0;
                loop {
                    let grants = store
                        .acquire(id, 1 + (w % 4) as u32, 0, &policy, Millis::new(1_000))
                        .await
                        .unwrap();
                    if grants.is_empty() {
                        return done;
                    }
                    // A checkpoint of the first lease: a write outside the group writer,
                    // made durable by a flush of its own among the groups' records.
                    let data = format!("worker {w} at {done}").into_bytes();
                    store
                        .put_checkpoint(id, grants[0].lease(), 1, &data, 0.5, Millis::new(1_500))
                        .await
                        .unwrap();
                    let items: Vec<_> = grants
                        .iter()
                        .map(|g| noop(g.lease(), &output, &Provenance::default()))
                        .collect();
                    done += items.len();
                    let answers = store
                        .complete_many(id, items, Millis::new(2_000))
                        .await
                        .unwrap();
                    assert!(
                        answers.iter().all(|a| matches!(a, Ok(false))),
                        "{answers:?}"
                    );
                }
            }));
        }
        let mut done = 0;
        for t in tasks {
            done += t.await.unwrap();
        }
        assert_eq!(done, 300);
        // Every answer is in: whatever compaction the last record began is finished
        // before this flush returns, so the folder is still while it is copied.
        store.durable().await.unwrap();
        let stats = store.replica_stats().unwrap();
        let copy = scratch.path("copy");
        copy_dir(&dir, &copy);
        let rebuilt = scratch.path("rebuilt.db");
        rebuild(&copy, &rebuilt).unwrap();
        let (live, again) = (dump(&db), dump(&rebuilt));
        assert_eq!(
            live.iter().map(|(n, _)| n).collect::<Vec<_>>(),
            again.iter().map(|(n, _)| n).collect::<Vec<_>>()
        );
        for ((name, a), (_, b)) in live.iter().zip(&again) {
            assert_eq!(a.len(), b.len(), "table {name}: row counts differ");
            for (x, y) in a.iter().zip(b) {
                assert_eq!(x, y, "table {name}");
            }
        }
        assert!(
            live.iter()
                .any(|(n, rows)| n == "results" && rows.len() == 300),
            "the comparison covered the results"
        );
        store.close().await;
        eprintln!("{tag}: {stats:?}");
        if compact_bytes == 0 {
            assert!(
                stats.snapshots > 10,
                "compaction after every record: {stats:?}"
            );
        } else {
            assert!(stats.records > 10 && stats.snapshots <= 2, "{stats:?}");
        }
    });
}

#[test]
fn a_database_rebuilt_from_the_journal_equals_the_live_one_row_for_row() {
    run_campaign_and_rebuild(256 << 20, "replica-journal");
}

#[test]
fn a_database_rebuilt_with_a_snapshot_after_every_record_equals_the_live_one() {
    run_campaign_and_rebuild(0, "replica-compacted");
}

/// The SQL a coordinator runs on its database: the migrations and the coordinator's
/// sources, comment lines left out. `replica/restore.rs` is not among them: it writes
/// only a database being rebuilt, whose connection has no update hook.
fn coordinator_sql() -> Vec<(String, String)> {
    fn walk(dir: &Path, out: &mut Vec<(String, String)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let path = e.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|x| x == "rs" || x == "sql")
                && !path.ends_with("replica/restore.rs")
            {
                let text = std::fs::read_to_string(&path).unwrap();
                let code: Vec<&str> = text
                    .lines()
                    .filter(|l| {
                        !l.trim_start().starts_with("//") && !l.trim_start().starts_with("--")
                    })
                    .collect();
                out.push((path.display().to_string(), code.join("\n")));
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    walk(&root.join("migrations"), &mut out);
    walk(&root.join("src"), &mut out);
    assert!(out.len() > 20, "the sources were found: {}", out.len());
    out
}

#[test]
fn the_update_hook_sees_every_change_the_coordinator_makes() {
    // SQLite's update hook, which notes the rows a record carries (`replica/notes.rs`), is
    // not called for rows of WITHOUT ROWID tables, for rows a REPLACE conflict resolution
    // deletes, or for a DELETE without WHERE (the truncation): none may appear.
    for (file, code) in coordinator_sql() {
        let upper = code.to_uppercase();
        assert!(
            !upper.contains("WITHOUT ROWID"),
            "{file}: a WITHOUT ROWID table"
        );
        for phrase in ["OR REPLACE", "REPLACE INTO", "CONFLICT REPLACE"] {
            assert!(!upper.contains(phrase), "{file}: {phrase}");
        }
        let mut rest = upper.as_str();
        while let Some(at) = rest.find("DELETE FROM") {
            let statement = &rest[at..];
            let end = statement[1..]
                .find(['"', ';'])
                .map_or(statement.len(), |e| e + 1);
            assert!(
                statement[..end].contains("WHERE"),
                "{file}: a DELETE without WHERE: {}",
                &statement[..end]
            );
            rest = &statement[end..];
        }
    }
}

/// Copies a folder that a live coordinator is writing, as a crash would leave it: files
/// removed while it is copied (superseded by a newer snapshot) make it start again.
fn copy_live(from: &Path, to: &Path) {
    'again: loop {
        let _ = std::fs::remove_dir_all(to);
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            match std::fs::copy(e.path(), to.join(e.file_name())) {
                Ok(_) => {}
                Err(err) if err.kind() == std::io::ErrorKind::NotFound => continue 'again,
                Err(err) => panic!("{}: {err}", e.path().display()),
            }
        }
        return;
    }
}

#[test]
fn a_result_acknowledged_during_a_compaction_is_in_the_folder() {
    // A snapshot after every record, each held open 300 ms after its VACUUM INTO. One
    // result's record starts a compaction; a second result, committed 100 ms later
    // while that compaction is under way (and so not in its snapshot), is acknowledged
    // once it ends. It must be in the folder then, not only in the next record: the
    // folder is copied right after the answer, as a crash would leave it, and rebuilt.
    let rt = crate::rt2();
    rt.block_on(async {
        let scratch = Scratch::new("replica-acknowledged");
        let (store, _, dir) = replicated(&scratch, 0, Duration::from_millis(300), 2).await;
        let id = worker(&store).await;
        let grants = store
            .acquire(id, 2, 0, &LeasePolicy::default(), Millis::new(1_000))
            .await
            .unwrap();
        assert_eq!(grants.len(), 2);
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let result = |k: usize| vec![noop(grants[k].lease(), &output, &Provenance::default())];
        let first = {
            let (store, items) = (store.clone(), result(0));
            tokio::spawn(async move { store.complete_many(id, items, Millis::new(2_000)).await })
        };
        tokio::time::sleep(Duration::from_millis(100)).await;
        store
            .complete_many(id, result(1), Millis::new(2_000))
            .await
            .unwrap();
        let (copy, rebuilt) = (scratch.path("copy"), scratch.path("rebuilt.db"));
        copy_live(&dir, &copy);
        rebuild(&copy, &rebuilt).unwrap();
        first.await.unwrap().unwrap();
        let conn = rusqlite::Connection::open(&rebuilt).unwrap();
        let kept: i64 = conn
            .query_row(
                "SELECT COUNT(*) FROM results WHERE lease_id = ?1",
                [grants[1].lease().get() as i64],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(
            kept, 1,
            "the second result was acknowledged, but is not in the folder"
        );
        store.close().await;
    });
}
