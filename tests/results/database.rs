//! Database files that are not a sound goodbody database are refused at start-up by name,
//! never silently initialised or migrated, and left byte for byte as they were: another
//! program's SQLite file, a newer goodbody's, a file that is not SQLite at all, a damaged
//! one. `coordctl doctor` says what a file is and finds counts that do not agree.

use std::path::Path;
use std::process::Command;

use goodbody_tests::*;
use sqlx::Connection;

fn sql(path: &Path, statements: &str) {
    rt().block_on(async {
        let opts = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true);
        let mut c = sqlx::sqlite::SqliteConnection::connect_with(&opts)
            .await
            .unwrap();
        sqlx::raw_sql(statements).execute(&mut c).await.unwrap();
        c.close().await.unwrap();
    });
}

/// Starts a coordinator on `db`, which must refuse it; its standard error.
fn coordinator_refuses(db: &Path) -> String {
    let out = Command::new(bin("coordinator"))
        .args(["--db", db.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success(),
        "the coordinator started on {}: {err}",
        db.display()
    );
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn coordctl_refuses(args: &[&str]) -> String {
    let out = coordctl(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success(),
        "coordctl {args:?} accepted it: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn another_programs_database_is_refused_by_every_command_and_left_unchanged() {
    let s = Scratch::new("db-foreign");
    let db = s.path("customers.db");
    sql(&db, "CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT); INSERT INTO customers (name) VALUES ('Ada');");
    let before = std::fs::read(&db).unwrap();
    let campaign = s.write("c.toml", "name = \"f\"\n[noop]\ncount = 2\nmillis = 1\n");
    let d = db.to_str().unwrap();
    for err in [
        coordinator_refuses(&db),
        coordctl_refuses(&[
            "run",
            campaign.to_str().unwrap(),
            "--db",
            d,
            "--workers",
            "1",
            "--quiet",
            "--out",
            s.path("o").to_str().unwrap(),
        ]),
        coordctl_refuses(&["submit", campaign.to_str().unwrap(), "--db", d]),
        coordctl_refuses(&["status", "--db", d]),
    ] {
        assert!(
            err.contains("another program") && err.contains("customers"),
            "{err}"
        );
    }
    assert_eq!(
        std::fs::read(&db).unwrap(),
        before,
        "the file is left byte for byte as it was"
    );
    assert!(
        !s.path("customers.db-wal").exists()
            || std::fs::metadata(s.path("customers.db-wal")).unwrap().len() == 0
    );
    let out = coordctl(&["doctor", "--db", d]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        !out.status.success()
            && text.contains("another program's SQLite database (tables: customers)"),
        "{text}"
    );
    assert_eq!(
        std::fs::read(&db).unwrap(),
        before,
        "doctor changes nothing"
    );
}

#[test]
fn a_newer_goodbody_a_non_sqlite_file_and_a_damaged_file_are_refused_and_an_empty_one_is_used() {
    let s = Scratch::new("db-kinds");
    // Not SQLite at all.
    let text = s.write(
        "notes.db",
        &"these are my notes, not a database\n".repeat(200),
    );
    let before = std::fs::read(&text).unwrap();
    assert!(coordinator_refuses(&text).contains("not an SQLite database"));
    assert_eq!(std::fs::read(&text).unwrap(), before);
    // A newer goodbody's file.
    let campaign = s.write("c.toml", "name = \"k\"\n[noop]\ncount = 300\nmillis = 1\n");
    let newer = s.path("newer.db");
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--db",
        newer.to_str().unwrap(),
    ]);
    sql(
        &newer,
        "INSERT INTO schema_migrations (version, applied_ms) VALUES (99, 0);",
    );
    let err = coordinator_refuses(&newer);
    assert!(
        err.contains("newer goodbody") && err.contains("schema version 99"),
        "{err}"
    );
    // A damaged file: pages in the middle overwritten (of a backup, which is one
    // self-contained file, no write-ahead log beside it).
    let damaged = s.path("damaged.db");
    coordctl_ok(&[
        "backup",
        "--db",
        campaign_db(&s, &campaign).to_str().unwrap(),
        "--out",
        damaged.to_str().unwrap(),
    ]);
    let mut bytes = std::fs::read(&damaged).unwrap();
    let page = 4096;
    assert!(bytes.len() > 6 * page, "{} bytes", bytes.len());
    for b in &mut bytes[3 * page..5 * page] {
        *b = 0xA5;
    }
    std::fs::write(&damaged, &bytes).unwrap();
    let err = coordinator_refuses(&damaged);
    assert!(
        err.contains("damaged") || err.contains("malformed"),
        "{err}"
    );
    let out = coordctl(&["doctor", "--db", damaged.to_str().unwrap()]);
    assert!(
        !out.status.success(),
        "doctor finds the damage: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    // An empty file becomes a campaign database.
    let empty = s.write("empty.db", "");
    let mut c = Coordinator::start(&empty, &[]);
    assert!(status(&c.url())["jobs"]["pending"] == 0);
    c.kill9();
}

#[test]
fn doctor_checks_that_the_counts_of_a_campaign_database_agree() {
    let s = Scratch::new("db-doctor");
    let campaign = s.write("c.toml", "name = \"d\"\n[noop]\ncount = 5\nmillis = 1\n");
    let out_dir = s.path("out");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--workers",
        "1",
        "--quiet",
    ]);
    let db = out_dir.join("campaign.db");
    let d: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (
            d["kind"].as_str(),
            d["integrity"].as_str(),
            d["healthy"].as_bool(),
            d["results"].as_u64()
        ),
        (Some("goodbody"), Some("ok"), Some(true), Some(5)),
        "{d}"
    );
    assert!(
        d["checks"].as_array().unwrap().len() >= 5
            && d["checks"]
                .as_array()
                .unwrap()
                .iter()
                .all(|c| c["violations"] == 0),
        "{d}"
    );
    // A result lost and a lease left live on a finished job: both found.
    sql(
        &db,
        "DELETE FROM results WHERE job_id = 2; UPDATE leases SET state = 'live' WHERE job_id = 3;",
    );
    let out = coordctl(&["doctor", "--db", db.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "{text}");
    assert!(
        text.contains("done jobs without a result")
            && text.contains("1 (WRONG)")
            && text.contains("NOT healthy"),
        "{text}"
    );
    assert!(
        text.lines().any(
            |l| l.starts_with("live leases that are not their job's current lease")
                && l.contains("1 (WRONG)")
        ),
        "{text}"
    );
}

/// A goodbody database with the campaign's jobs.
fn campaign_db(s: &Scratch, campaign: &Path) -> std::path::PathBuf {
    let db = s.path("source.db");
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    db
}

/// Issue 28, findings 11-14 as they were found: offline commands that only look
/// (`status`, `export`, `report`) turned a zero-byte file into a goodbody database and
/// would migrate an older schema silently; a `--db` with `?mode=memory` ran in memory
/// and lost everything; a campaign named `..` wrote into the current directory; a
/// directory as `--db` gave a vague SQLite error. Now each is refused by name and the
/// file stays byte for byte as it was.
#[test]
fn offline_commands_only_look_and_odd_paths_and_names_are_refused_by_name() {
    let s = Scratch::new("db-offline");
    let refused = |args: &[&str], words: &str| {
        let out = coordctl(args);
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(!out.status.success(), "{args:?} succeeded: {err}");
        assert!(err.contains(words), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    // A zero-byte file is not a campaign for a command that looks, and stays empty.
    let empty = s.write("empty.db", "");
    let e = empty.to_str().unwrap();
    refused(&["status", "--db", e], "is empty");
    let out = s.path("out.csv");
    let o = out.to_str().unwrap();
    refused(
        &["export", "--db", e, "--what", "sweep", "--out", o],
        "is empty",
    );
    refused(
        &["report", "--db", e, "--out", s.path("r").to_str().unwrap()],
        "is empty",
    );
    assert_eq!(std::fs::metadata(&empty).unwrap().len(), 0);
    // An older schema is refused, not migrated, by the commands that look.
    let campaign = s.write("c.toml", "name = \"old\"\n[noop]\ncount = 5\nmillis = 1\n");
    let old = s.path("old.db");
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--db",
        old.to_str().unwrap(),
    ]);
    sql(
        &old,
        "DELETE FROM schema_migrations WHERE version = (SELECT MAX(version) FROM schema_migrations); PRAGMA wal_checkpoint(TRUNCATE);",
    );
    let before = std::fs::read(&old).unwrap();
    refused(
        &["status", "--db", old.to_str().unwrap()],
        "older than this build",
    );
    refused(
        &[
            "export",
            "--db",
            old.to_str().unwrap(),
            "--what",
            "sweep",
            "--out",
            o,
        ],
        "older than this build",
    );
    assert_eq!(std::fs::read(&old).unwrap(), before, "nothing migrated it");
    // A directory is named as one.
    let dir = s.path("a-directory");
    std::fs::create_dir_all(&dir).unwrap();
    refused(&["status", "--db", dir.to_str().unwrap()], "is a directory");
    // `?mode=memory` is part of a file name, not an instruction: the jobs are on disk.
    let odd = s.path("x.db?mode=memory");
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--db",
        odd.to_str().unwrap(),
    ]);
    assert!(
        odd.is_file(),
        "the database is the file named {}",
        odd.display()
    );
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        odd.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(st["jobs"]["pending"], 5, "{st}");
    // A campaign named `..` is refused before anything is written.
    let dots = s.write(
        "dots.toml",
        "name = \"..\"\n[noop]\ncount = 1\nmillis = 1\n",
    );
    let work = s.path("cwd");
    std::fs::create_dir_all(&work).unwrap();
    let out = Command::new(bin("coordctl"))
        .current_dir(&work)
        .args(["run", dots.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("name"), "{err}");
    assert_eq!(
        std::fs::read_dir(&work).unwrap().count(),
        0,
        "nothing written"
    );
    assert!(!s.path("campaign.db").exists() && !s.path("report.md").exists());
}
