//! A coordinator that loses its node and its disk (issue 30): it keeps a replica in a
//! folder other nodes see (`--replica`), and a coordinator started elsewhere rebuilds the
//! database from it (`--restore`), begins a new epoch and carries on, the workers
//! following the URL it publishes (`--publish-url`, `worker --coordinator-file`). Real
//! processes killed with SIGKILL, their database folders deleted; the history checker
//! proves nothing acknowledged was lost, and the exports equal an undisturbed run's.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use goodbody_tests::hosts::{coordctl_in, Hosts};
use goodbody_tests::*;

/// The small campaign with long no-op jobs at its end, so that a kill late in the run
/// finds leases live that the next epoch must adopt.
fn campaign(noops: u32, millis: u32) -> String {
    SMALL_CAMPAIGN.replace(
        "[noop]\ncount = 6\nmillis = 100",
        &format!("[noop]\ncount = {noops}\nmillis = {millis}"),
    )
}

/// All jobs of a `status --json`.
fn jobs_total(st: &serde_json::Value) -> u64 {
    ["pending", "leased", "done", "failed"]
        .iter()
        .map(|k| st["jobs"][k].as_u64().unwrap())
        .sum()
}

/// The flags of every coordinator over the shared folder.
fn replica_flags<'a>(shared: &'a Path, url_file: &'a Path) -> Vec<&'a str> {
    vec![
        "--replica",
        shared.to_str().unwrap(),
        "--publish-url",
        url_file.to_str().unwrap(),
        "--replica-stale",
        "1s",
    ]
}

/// Facts of a campaign database about epochs, read once its coordinator is gone.
struct Epochs {
    /// (epoch, restored) of each epoch begun.
    begun: Vec<(i64, bool)>,
    /// Results whose epoch differs from their lease's (must be none).
    mismatched: i64,
    /// Leases granted in one epoch and acted on by a later one.
    adopted: i64,
    /// Results stored per epoch.
    results_by_epoch: Vec<(i64, i64)>,
}

/// What every failover must leave: exports equal to an undisturbed run's, the history
/// checker's invariants, and no result taken on a lease its epoch had not granted or
/// adopted; the history checker's findings and the epochs, for the caller's own checks.
fn exports_history_and_epochs(
    db: &Path,
    reference: &str,
    coordinator_logs: &[PathBuf],
    worker_logs: &[PathBuf],
) -> (history::Checked, Epochs) {
    assert_eq!(
        export_all(db),
        reference,
        "exports equal an undisturbed run's"
    );
    let checked = history::check(db, coordinator_logs, worker_logs);
    eprintln!("{checked:?}");
    let e = epochs(db);
    assert_eq!(
        e.mismatched, 0,
        "no result was taken on a lease its epoch had not granted or adopted"
    );
    (checked, e)
}

fn epochs(db: &Path) -> Epochs {
    use sqlx::Connection;
    rt().block_on(async {
        let mut c = read_only(db).await;
        let begun = sqlx::query_as("SELECT epoch, restored FROM epochs ORDER BY epoch")
            .fetch_all(&mut c)
            .await
            .unwrap();
        let mismatched = sqlx::query_scalar(
            "SELECT COUNT(*) FROM results r JOIN leases l ON l.id = r.lease_id WHERE r.epoch != l.epoch",
        )
        .fetch_one(&mut c)
        .await
        .unwrap();
        let adopted = sqlx::query_scalar("SELECT COUNT(*) FROM leases WHERE epoch > granted_epoch")
            .fetch_one(&mut c)
            .await
            .unwrap();
        let results_by_epoch =
            sqlx::query_as("SELECT epoch, COUNT(*) FROM results GROUP BY epoch ORDER BY epoch")
                .fetch_all(&mut c)
                .await
                .unwrap();
        c.close().await.unwrap();
        Epochs {
            begun,
            mismatched,
            adopted,
            results_by_epoch,
        }
    })
}

/// Stops a coordinator with SIGTERM (a clean handover: replica flushed, folder released).
fn stop(mut c: Coordinator, log: &Path) {
    signal(&c.child, libc::SIGTERM);
    let status = wait_exit(&mut c.child, Duration::from_secs(30));
    assert!(
        status.success(),
        "{status}: {}",
        std::fs::read_to_string(log).unwrap_or_default()
    );
}

/// Waits for every worker to exit on its own (they exit once the campaign is done); if
/// one does not, the failure shows the ends of the coordinator's and workers' logs.
fn wait_workers(workers: &mut [Child], logs: &[&Path]) {
    let limit = Duration::from_secs(180);
    let start = std::time::Instant::now();
    for w in workers.iter_mut() {
        while w.try_wait().expect("wait").is_none() {
            if start.elapsed() > limit {
                let tails: Vec<String> = logs
                    .iter()
                    .map(|l| {
                        let text = std::fs::read_to_string(l).unwrap_or_default();
                        let lines: Vec<&str> = text.lines().collect();
                        let tail = lines[lines.len().saturating_sub(15)..].join("\n");
                        format!("--- {}:\n{tail}", l.display())
                    })
                    .collect();
                for w in workers.iter_mut() {
                    let _ = w.kill();
                }
                panic!(
                    "a worker did not exit within {limit:?}\n{}",
                    tails.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    for w in workers {
        assert!(w.wait().expect("wait").success());
    }
}

/// Starts a coordinator that restores the wiped node's database on a "new node" (a
/// fresh folder), once the killed one's heartbeat is stale.
fn restore_on(node: &Path, shared: &Path, url_file: &Path, log: &Path) -> Coordinator {
    std::thread::sleep(Duration::from_millis(1200));
    let mut flags = replica_flags(shared, url_file);
    flags.extend(["--restore", "--take-over"]);
    Coordinator::start_logged(&node.join("c.db"), &flags, log)
}

#[test]
fn a_coordinator_killed_and_wiped_twice_is_restored_elsewhere_and_nothing_acknowledged_is_lost() {
    let s = Scratch::new("failover");
    let campaign_file = s.write("c.toml", &campaign(6, 3000));
    let reference = reference_export(&campaign_file, &s);
    let shared = s.path("shared");
    let url_file = s.path("coordinator.url");
    let nodes: Vec<PathBuf> = (0..3).map(|k| s.path(&format!("node{k}"))).collect();
    let coord_logs: Vec<PathBuf> = (0..3).map(|k| s.path(&format!("coord{k}.log"))).collect();
    let a = Coordinator::start_logged(
        &nodes[0].join("c.db"),
        &replica_flags(&shared, &url_file),
        &coord_logs[0],
    );
    let published = wait_for("the URL published", Duration::from_secs(10), || {
        std::fs::read_to_string(&url_file).ok()
    });
    assert_eq!(published.trim(), a.url(), "the URL was published");
    coordctl_ok(&[
        "submit",
        campaign_file.to_str().unwrap(),
        "--coordinator-file",
        url_file.to_str().unwrap(),
    ]);
    let worker_logs: Vec<PathBuf> = (0..2).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<Child> = worker_logs
        .iter()
        .map(|log| worker_following(&url_file, &["--exit-when-idle"], log))
        .collect();
    let total = jobs_total(&status(&a.url()));
    // First failover: early, while science jobs run.
    wait_for("some results", Duration::from_secs(120), || {
        (status(&a.url())["jobs"]["done"].as_u64().unwrap() >= 5).then_some(())
    });
    let mut a = a;
    let killed_ms = unix_ms();
    a.kill9();
    std::fs::remove_dir_all(&nodes[0]).unwrap();
    let b = restore_on(&nodes[1], &shared, &url_file, &coord_logs[1]);
    // Second failover: late, while the long no-op jobs hold leases the next must adopt.
    wait_for(
        "the science done and no-ops running",
        Duration::from_secs(180),
        || {
            let st = status(&b.url());
            let groups = st["groups"].as_array().unwrap();
            let science_done = groups
                .iter()
                .filter(|g| g["group"] != "noop")
                .all(|g| g["pending"] == 0 && g["leased"] == 0);
            let noops_leased = groups
                .iter()
                .any(|g| g["group"] == "noop" && g["leased"].as_u64().unwrap() >= 1);
            (science_done && noops_leased).then_some(())
        },
    );
    let mut b = b;
    let second_kill_ms = unix_ms();
    b.kill9();
    std::fs::remove_dir_all(&nodes[1]).unwrap();
    let c = restore_on(&nodes[2], &shared, &url_file, &coord_logs[2]);
    let logs: Vec<&Path> = std::iter::once(coord_logs[2].as_path())
        .chain(worker_logs.iter().map(PathBuf::as_path))
        .collect();
    wait_workers(&mut workers, &logs);
    let st = status(&c.url());
    assert_eq!(st["jobs"]["done"].as_u64(), Some(total), "{st}");
    stop(c, &coord_logs[2]);
    let db = nodes[2].join("c.db");
    let (extra_leases, wasted, first) = fault_figures(&db, killed_ms);
    let (_, _, second) = fault_figures(&db, second_kill_ms);
    eprintln!(
        "FIGURES failover: {extra_leases} leases beyond one per job, {wasted:.2} CPU-s lost, \
         first result {:?} ms after the first kill, {:?} ms after the second (each with the \
         1.2 s this test waits for the owner's 1 s stale time)",
        first.map(|f| f - killed_ms),
        second.map(|f| f - second_kill_ms)
    );
    let (_, e) = exports_history_and_epochs(&db, &reference, &coord_logs, &worker_logs);
    assert_eq!(
        e.begun,
        vec![(1, false), (2, true), (3, true)],
        "each coordinator began an epoch"
    );
    assert!(
        e.adopted >= 1,
        "a lease live at the second kill was adopted by the third epoch"
    );
    assert!(
        e.results_by_epoch.iter().all(|(_, n)| *n > 0) && e.results_by_epoch.len() == 3,
        "every epoch stored results: {:?}",
        e.results_by_epoch
    );
    // Compaction kept the folder to one snapshot and the journal after it.
    let names: Vec<String> = std::fs::read_dir(&shared)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names.iter().filter(|n| n.starts_with("snapshot-")).count(),
        1,
        "{names:?}"
    );
    assert!(!names.iter().any(|n| n == "owner"), "released: {names:?}");
}

/// Runs a coordinator that must refuse to start; returns its error output.
fn refused(db: &Path, flags: &[&str]) -> String {
    let out = Command::new(bin("coordinator"))
        .args(["--db", db.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .args(flags)
        .env("GOODBODY_LOG", "warn")
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(!out.status.success(), "the coordinator started: {flags:?}");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn one_replica_never_has_two_coordinators_and_a_wrong_database_is_refused() {
    let s = Scratch::new("replica-owner");
    let shared = s.path("shared");
    let url_file = s.path("url");
    let db = s.path("a/c.db");
    let flags = replica_flags(&shared, &url_file);
    let mut a = Coordinator::start_logged(&db, &flags, &s.path("a.log"));
    coordctl_ok(&[
        "submit",
        s.write("n.toml", "name = \"n\"\n[noop]\ncount = 3\nmillis = 10\n")
            .to_str()
            .unwrap(),
        "--coordinator",
        &a.url(),
    ]);
    // A second coordinator on the folder while the first lives: refused, with or
    // without --take-over.
    let err = refused(&s.path("b/c.db"), &flags);
    assert!(err.contains("is held by the coordinator on"), "{err}");
    let mut take = flags.clone();
    take.push("--take-over");
    let err = refused(&s.path("b/c.db"), &take);
    assert!(err.contains("is held by"), "{err}");
    // A clean stop releases the folder: the same database starts again without flags.
    let epoch1 = s.path("epoch1.db");
    std::fs::copy(&db, &epoch1).unwrap();
    signal(&a.child, libc::SIGTERM);
    assert!(wait_exit(&mut a.child, Duration::from_secs(30)).success());
    let mut a = Coordinator::start_logged(&db, &flags, &s.path("a2.log"));
    // Killed, it leaves the folder held: refused until --take-over, once stale.
    a.kill9();
    let err = refused(&db, &flags);
    assert!(err.contains("--take-over"), "{err}");
    std::thread::sleep(Duration::from_millis(1200));
    let a = Coordinator::start_logged(&db, &take, &s.path("a3.log"));
    stop(a, &s.path("a3.log"));
    // A database that is not the folder's newest (an older copy) is refused by name.
    let err = refused(&epoch1, &flags);
    assert!(err.contains("is not the database the replica"), "{err}");
    // A missing database needs --restore; --restore never writes over a database.
    let err = refused(&s.path("c/c.db"), &flags);
    assert!(err.contains("pass --restore"), "{err}");
    let mut restore = flags.clone();
    restore.push("--restore");
    let err = refused(&db, &restore);
    assert!(err.contains("move it away first"), "{err}");
    let err = refused(
        &s.path("d/c.db"),
        &["--replica", s.path("empty").to_str().unwrap(), "--restore"],
    );
    assert!(err.contains("holds no campaign to restore"), "{err}");
    // And a restore elsewhere carries on with the campaign.
    let c = Coordinator::start_logged(&s.path("c/c.db"), &restore, &s.path("c.log"));
    assert_eq!(jobs_total(&status(&c.url())), 3);
    stop(c, &s.path("c.log"));
}

/// A tiny deterministic generator for the kill points (xorshift).
fn next(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

#[test]
fn twenty_kills_inside_replica_writes_lose_nothing_acknowledged() {
    let s = Scratch::new("replica-stall");
    let campaign_file = s.write("c.toml", &campaign(40, 200));
    let reference = reference_export(&campaign_file, &s);
    let shared = s.path("shared");
    let url_file = s.path("url");
    let mut coord_logs = Vec::new();
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let worker_logs: Vec<PathBuf> = (0..2).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<Child> = Vec::new();
    let mut kills = 0;
    let mut torn_snapshots = 0;
    let mut node = PathBuf::new();
    for round in 0..20 {
        let kind = if round % 2 == 0 {
            "journal"
        } else {
            "snapshot"
        };
        // The first snapshot is the one every start writes; a stall there would stop the
        // coordinator before it listens, so snapshot stalls come at compaction (every
        // record with --replica-compact-mb 0).
        let at = 2 + next(&mut seed) % 6;
        let stall = format!("{kind}:{at}");
        let log = s.path(&format!("coord{round}.log"));
        let mut flags = replica_flags(&shared, &url_file);
        if round > 0 {
            std::thread::sleep(Duration::from_millis(1200));
            flags.extend(["--restore", "--take-over"]);
        }
        flags.extend(["--replica-compact-mb", "0"]);
        let next_node = s.path(&format!("node{round}"));
        let mut c = Coordinator::start_logged_env(
            &next_node.join("c.db"),
            &flags,
            &log,
            &[("GOODBODY_REPLICA_STALL", &stall)],
        );
        if round > 0 {
            std::fs::remove_dir_all(&node).ok();
        }
        node = next_node;
        coord_logs.push(log.clone());
        if round == 0 {
            coordctl_ok(&[
                "submit",
                campaign_file.to_str().unwrap(),
                "--coordinator",
                &c.url(),
            ]);
            workers = worker_logs
                .iter()
                .map(|l| worker_following(&url_file, &["--exit-when-idle"], l))
                .collect();
        }
        let started = Instant::now();
        let stalled = loop {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            if text.contains("stalled inside") {
                break true;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "round {round}: no stall at {stall}"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(stalled);
        c.kill9();
        kills += 1;
        if kind == "snapshot" {
            torn_snapshots += 1;
        }
    }
    // The last coordinator, without a stall, finishes the campaign.
    std::thread::sleep(Duration::from_millis(1200));
    let last_log = s.path("coord-last.log");
    let mut flags = replica_flags(&shared, &url_file);
    flags.extend(["--restore", "--take-over"]);
    let last_node = s.path("node-last");
    let c = Coordinator::start_logged(&last_node.join("c.db"), &flags, &last_log);
    std::fs::remove_dir_all(&node).ok();
    coord_logs.push(last_log);
    let logs: Vec<&Path> = std::iter::once(coord_logs.last().unwrap().as_path())
        .chain(worker_logs.iter().map(PathBuf::as_path))
        .collect();
    wait_workers(&mut workers, &logs);
    stop(c, coord_logs.last().unwrap());
    let db = last_node.join("c.db");
    let (checked, e) = exports_history_and_epochs(&db, &reference, &coord_logs, &worker_logs);
    let (extra_leases, wasted, _) = fault_figures(&db, 0);
    assert_eq!(e.begun.len(), 21, "one epoch per coordinator");
    let torn = coord_logs
        .iter()
        .filter(|l| {
            std::fs::read_to_string(l)
                .unwrap_or_default()
                .contains("the journal's last record is torn")
        })
        .count();
    eprintln!(
        "FIGURES replica stalls: {kills} kills ({torn_snapshots} inside snapshots), {torn} \
         restores found a torn journal record, {extra_leases} leases beyond one per job, \
         {wasted:.2} CPU-s lost: {checked:?}"
    );
    assert!(torn >= 5, "restores found torn journal records: {torn}");
}

#[test]
fn the_coordinators_host_torn_down_and_its_disk_wiped_moves_to_another_host() {
    if let Err(why) = Hosts::available() {
        eprintln!("host failover test skipped: {why}");
        return;
    }
    let s = Scratch::new("host-failover");
    let campaign_file = s.write("c.toml", &campaign(6, 3000));
    let reference = reference_export(&campaign_file, &s);
    let mut hosts = Hosts::up(1);
    hosts.add_second_coordinator_host();
    let shared = s.path("shared");
    let url_file = s.path("coordinator.url");
    let (node_a, node_b) = (s.path("host-a"), s.path("host-b"));
    let coord_logs = [s.path("coord-a.log"), s.path("coord-b.log")];
    let port = "50071";
    // Off loopback a coordinator needs a token, and so does every client.
    let token = s.write_secret("token", "failover-token-5e6f7a8b9c0d1e\n");
    let tok = token.to_str().unwrap().to_string();
    let start = |ns: &str, ip: &str, node: &Path, log: &Path, restore: bool| {
        let listen = format!("{ip}:{port}");
        let db = node.join("c.db");
        let mut args = vec![
            "--db",
            db.to_str().unwrap(),
            "--listen",
            &listen,
            "--lease-ttl",
            "2s",
            "--restart-grace",
            "3s",
            "--token-file",
            &tok,
        ];
        args.extend(replica_flags(&shared, &url_file));
        if restore {
            args.extend(["--restore", "--take-over"]);
        }
        let child = Hosts::spawn(ns, &bin("coordinator"), &args, log);
        let expect = format!("http://{listen}");
        wait_for("the URL published", Duration::from_secs(20), || {
            (std::fs::read_to_string(&url_file).ok()?.trim() == expect).then_some(())
        });
        child
    };
    let group = hosts.group_ns(1);
    let mut a = start(
        &hosts.coordinator_ns(),
        &hosts.coordinator_ip(1),
        &node_a,
        &coord_logs[0],
        false,
    );
    let file = url_file.to_str().unwrap();
    coordctl_in(
        &group,
        &[
            "submit",
            campaign_file.to_str().unwrap(),
            "--coordinator-file",
            file,
            "--token-file",
            &tok,
        ],
    );
    let worker_logs: Vec<PathBuf> = (0..2).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<Child> = worker_logs
        .iter()
        .map(|log| {
            Hosts::spawn(
                &group,
                &bin("worker"),
                &[
                    "--coordinator-file",
                    file,
                    "--token-file",
                    &tok,
                    "--threads",
                    "1",
                    "--checkpoint-every",
                    "1s",
                    "--exit-when-idle",
                ],
                log,
            )
        })
        .collect();
    let status_of = || -> serde_json::Value {
        serde_json::from_str(&coordctl_in(
            &group,
            &[
                "status",
                "--coordinator-file",
                file,
                "--token-file",
                &tok,
                "--json",
            ],
        ))
        .unwrap()
    };
    let begun = Instant::now();
    while status_of()["jobs"]["done"].as_u64().unwrap() < 5 {
        assert!(
            begun.elapsed() < Duration::from_secs(120),
            "no results in 120 s; a worker's log: {}\nthe coordinator's: {}",
            std::fs::read_to_string(&worker_logs[0]).unwrap_or_default(),
            std::fs::read_to_string(&coord_logs[0]).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // The host vanishes: its coordinator SIGKILLed, its namespace deleted, its disk gone.
    let killed_ms = unix_ms();
    let _ = a.kill();
    let _ = a.wait();
    hosts.tear_down_coordinator_host();
    std::fs::remove_dir_all(&node_a).unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    let mut b = start(
        &hosts.second_coordinator_ns(),
        &hosts.second_coordinator_ip(1),
        &node_b,
        &coord_logs[1],
        true,
    );
    for w in &mut workers {
        assert!(wait_exit(w, Duration::from_secs(180)).success());
    }
    signal(&b, libc::SIGTERM);
    assert!(wait_exit(&mut b, Duration::from_secs(30)).success());
    let db = node_b.join("c.db");
    let (extra_leases, wasted, first) = fault_figures(&db, killed_ms);
    eprintln!(
        "FIGURES host failover: {extra_leases} leases beyond one per job, {wasted:.2} CPU-s \
         lost, first result {:?} ms after the kill (with the 1.2 s wait for the 1 s stale time)",
        first.map(|f| f - killed_ms)
    );
    let (_, e) = exports_history_and_epochs(&db, &reference, &coord_logs, &worker_logs);
    assert_eq!(e.begun, vec![(1, false), (2, true)]);
}
