//! Opening and closing a database file: every migration applied, the write-ahead log
//! folded in at close.

use super::*;

use goodbody_coordinator::millis::Millis;

#[test]
fn every_migration_file_is_applied() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("migrations");
    let files = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "sql")
        })
        .count();
    assert_eq!(
        files,
        goodbody_coordinator::store::MIGRATION_COUNT,
        "a migration file in {} is not listed in the store",
        dir.display()
    );
}

/// A close folds the log in and removes it, however it falls against the checkpointer's
/// ticks: the checkpointer's own connection is closed first, so the store's is the last
/// one and SQLite deletes the log. (A passive checkpoint still running at close made the
/// final one "busy", and a process that exited before the checkpointer's connection
/// closed left that log behind, seen once in CI.)
#[test]
fn closing_folds_in_and_removes_the_write_ahead_log_whenever_it_comes() {
    rt().block_on(async {
        let scratch = Scratch::new("store-close-wal");
        for round in 0..5u64 {
            let path = scratch.path(&format!("c{round}.db"));
            let store = Store::open(&path).await.unwrap();
            store
                .submit(
                    &noop_campaign(&format!("r{round}"), 5_000),
                    "",
                    Millis::new(0),
                )
                .await
                .unwrap();
            // Across one 250 ms tick of the checkpointer.
            tokio::time::sleep(std::time::Duration::from_millis(60 * round)).await;
            store.close().await;
            let wal = scratch.path(&format!("c{round}.db-wal"));
            assert!(
                !wal.exists(),
                "round {round}: {:?} bytes of log left at close",
                std::fs::metadata(&wal).map(|m| m.len())
            );
            // And everything written is in the file itself.
            let again = goodbody_coordinator::store::Reader::open_offline(&path)
                .await
                .unwrap();
            let status = again
                .status(
                    goodbody_coordinator::records::GroupBy::Phase,
                    Millis::new(60_000),
                    Millis::new(0),
                )
                .await
                .unwrap();
            assert_eq!(status.jobs.pending, 5_000, "round {round}");
            again.close().await;
        }
    });
}
