//! Faults between hosts, across real network namespaces (`hosts.rs`). Every scenario's
//! record — both sides' history events and the database — goes through the one checker
//! (`history.rs`).
//!
//! A worker group cut off from the coordinator for four lease TTLs, then healed: the link is taken down, so its connections hang
//! rather than fail. Its leases expire and are re-leased to the other group; its late
//! results are refused by fencing (never stored twice); its worker neither crashes nor
//! spins while cut off, and rejoins and takes new work once healed. Every job is done
//! exactly once and the results equal an undisturbed `coordctl run`.
//!
//! Flapping links: for a minute while the campaign runs, one group's link goes down and
//! up every few seconds (down longer than a TTL at times) and the other's is cut one way
//! every other second, out of step; it finishes with every job once and the same results.
//!
//! A one-way link: for four TTLs the coordinator's packets to one group are dropped while
//! the group's still arrive — requests get through, their answers do not. Whatever the
//! coordinator stored from that group is stored once (a repeat is a duplicate, never a
//! second result), the group's worker rejoins once the link is mended, and the campaign
//! ends with every job once and the same results.
//!
//! The coordinator's host vanishing: every link down and the process SIGKILLed while
//! workers hold jobs; it comes back on the same database after a while. The workers
//! keep computing, reconnect with bounded backoff, deliver what they kept, and the
//! campaign finishes with every job done exactly once and the same results.

use std::path::Path;
use std::time::{Duration, Instant};

use goodbody_tests::hosts::{coordctl_in, cpu_seconds, Hosts};
use goodbody_tests::*;

const CAMPAIGN: &str =
    "name = \"part\"\nseed = 9\n[sim]\nsteps = 1500\n[noop]\ncount = 36\nmillis = 2500\n\
                        [sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [0, 13, 40]\n";

/// One training job of about ten seconds (it never succeeds early).
const TRAINING: &str = "[training]\nmethods = [\"random_search\"]\nseeds = [1]\nsensor_points = 3\ndesigns = [40]\nmax_steps = STEPS\n";

/// The training job's budget: about 10 s of this machine's core, timed on 20,000 steps of
/// the same run first. It must still run at the cut, which comes after its first
/// checkpoint and group 2's start (2–3 s in); a fixed 100,000 steps took 5 s on a Zen 3
/// and 2 s on a Zen 5, done before the cut. How long it runs after the cut does not
/// matter: "not spinning" is measured once it is done.
fn training_steps() -> String {
    let per_step = seconds_per_training_step(1500, 20_000);
    ((10.0 / per_step) as u64)
        .clamp(100_000, 2_000_000)
        .to_string()
}

struct Proc(std::process::Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts the coordinator in its namespace on `port` ("0": any), with the token; returns
/// it and the port it listens on.
fn coordinator_in(
    hosts: &Hosts,
    db: &Path,
    token: &str,
    port: &str,
    extra: &[&str],
    log: &Path,
) -> (Proc, String) {
    let listen = format!("0.0.0.0:{port}");
    let mut args = vec![
        "--db",
        db.to_str().unwrap(),
        "--listen",
        listen.as_str(),
        "--token-file",
        token,
    ];
    args.extend_from_slice(extra);
    let mut p = Proc(Hosts::spawn(
        &hosts.coordinator_ns(),
        &bin("coordinator"),
        &args,
        log,
    ));
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(p.0.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let port = line.trim().rsplit(':').next().unwrap().to_string();
    (p, port)
}

/// Starts a worker (3 threads, checkpoints every second) in group `k`'s namespace.
fn worker_in(hosts: &Hosts, k: u32, port: &str, token: &str, log: &Path) -> Proc {
    let url = format!("http://{}:{port}", hosts.coordinator_ip(k));
    let args = [
        "--coordinator",
        url.as_str(),
        "--token-file",
        token,
        "--threads",
        "3",
        "--exit-when-idle",
        "--checkpoint-every",
        "1s",
    ];
    Proc(Hosts::spawn(&hosts.group_ns(k), &bin("worker"), &args, log))
}

#[test]
fn a_partitioned_worker_group_is_fenced_neither_crashes_nor_spins_and_rejoins() {
    if let Err(why) = Hosts::available() {
        eprintln!("partition test skipped: {why}");
        return;
    }
    let s = Scratch::new("partition");
    let hosts = Hosts::up(2);
    let token = s.write_secret("token", "partition-token-0a1b2c3d4e5f\n");
    let tok = token.to_str().unwrap();
    let db = s.path("c.db");
    let c = hosts.coordinator_ns();
    let (coord, port) = coordinator_in(
        &hosts,
        &db,
        tok,
        "0",
        &["--lease-ttl", "2s", "--restart-grace", "3s"],
        &s.path("coordinator.log"),
    );
    let local = format!("http://127.0.0.1:{port}");
    // With one training job of several seconds that checkpoints every second: cut off
    // with group 1, it must resume elsewhere from its newest acknowledged checkpoint. (At
    // 100,000 steps it took about 2 s on a Zen 5 and was done before the cut.)
    let text = format!("{CAMPAIGN}{}", TRAINING.replace("STEPS", &training_steps()));
    let campaign = s.write("part.toml", &text);
    coordctl_in(
        &c,
        &[
            "submit",
            campaign.to_str().unwrap(),
            "--coordinator",
            &local,
            "--token-file",
            tok,
        ],
    );
    let start_worker =
        |k: u32| worker_in(&hosts, k, &port, tok, &s.path(&format!("worker{k}.log")));
    let mut w1 = start_worker(1);
    let status = || -> serde_json::Value {
        serde_json::from_str(&coordctl_in(
            &c,
            &[
                "status",
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ],
        ))
        .unwrap()
    };
    let worker_of = |pid: u32| -> serde_json::Value {
        let w: serde_json::Value = serde_json::from_str(&coordctl_in(
            &c,
            &[
                "workers",
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ],
        ))
        .unwrap();
        w.as_array()
            .unwrap()
            .iter()
            .find(|w| w["registration"]["pid"] == pid)
            .cloned()
            .unwrap_or_default()
    };
    // Group 1 alone first, until it runs the training job (job 4, after the 3 sweep jobs)
    // and has checkpointed it; then group 2 joins.
    let job4 = || -> serde_json::Value {
        serde_json::from_str(&coordctl_in(
            &c,
            &[
                "jobs",
                "show",
                "4",
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ],
        ))
        .unwrap()
    };
    wait_for(
        "group 1 to run the training job",
        Duration::from_secs(60),
        || (job4()["state"] == "leased").then_some(()),
    );
    let w1_id = worker_of(w1.0.id())["worker_id"].as_u64().unwrap();
    assert_eq!(
        job4()["history"][0]["worker_id"].as_u64(),
        Some(w1_id),
        "group 1 holds the training job"
    );
    let lease4 = job4()["history"][0]["lease_id"].as_u64().unwrap();
    wait_for(
        "group 1 to checkpoint the training job",
        Duration::from_secs(30),
        || {
            std::fs::read_to_string(s.path("worker1.log"))
                .unwrap_or_default()
                .contains(&format!("checkpointed lease={lease4} "))
                .then_some(())
        },
    );
    let mut w2 = start_worker(2);
    wait_for("group 2 to work", Duration::from_secs(60), || {
        (worker_of(w2.0.id())["leases"].as_u64().unwrap_or(0) > 0).then_some(())
    });

    // Cut group 1 off. It finishes the training job it holds (it cannot know the lease is
    // gone), so "not spinning" is measured over 3 s once that job is done: when its worker
    // first uses less than a third of a core over a second. A worker that retried without
    // pause would never get there.
    hosts.link(1, false);
    let cut = Instant::now();
    let mut cpu_before = cpu_seconds(w1.0.id());
    wait_for(
        "the cut-off worker to finish its job and idle",
        Duration::from_secs(90),
        || {
            std::thread::sleep(Duration::from_secs(1));
            let now = cpu_seconds(w1.0.id());
            let used = now - std::mem::replace(&mut cpu_before, now);
            (used < 0.33).then_some(())
        },
    );
    let idle = Instant::now();
    std::thread::sleep(Duration::from_secs(3));
    let during = status();
    let cpu_cut = cpu_seconds(w1.0.id()) - cpu_before;
    assert!(
        w1.0.try_wait().unwrap().is_none(),
        "the cut-off worker is still running"
    );
    assert!(
        during["expirations"].as_u64().unwrap() >= 1,
        "its leases expired: {during}"
    );
    assert!(
        cpu_cut < 1.0,
        "the cut-off worker does not spin: {cpu_cut:.2} CPU-s in {:?} ({:?} after the cut)",
        idle.elapsed(),
        cut.elapsed()
    );
    let healed_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis() as i64;
    hosts.link(1, true);

    wait_for("the campaign to finish", Duration::from_secs(180), || {
        let st = status();
        (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
    });
    assert!(
        wait_exit(&mut w1.0, Duration::from_secs(60)).success(),
        "group 1's worker ends cleanly"
    );
    assert!(wait_exit(&mut w2.0, Duration::from_secs(60)).success());
    let st = status();
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(40), Some(0), Some(0)),
        "{st}"
    );
    // It rejoined: it was granted leases after the link came back.
    let mut after_heal = 0;
    for id in 1..=40 {
        let h: serde_json::Value = serde_json::from_str(&coordctl_in(
            &c,
            &[
                "jobs",
                "show",
                &id.to_string(),
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ],
        ))
        .unwrap();
        after_heal += h["history"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["worker_id"] == w1_id && a["granted_ms"].as_i64().unwrap() > healed_ms)
            .count();
    }
    assert!(
        after_heal >= 1,
        "group 1's worker took new work after healing"
    );
    let log1 = std::fs::read_to_string(s.path("worker1.log")).unwrap();
    drop(coord);
    // Every job once, and nothing inconsistent in the file.
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(40)),
        "{doctor}"
    );
    eprintln!(
        "partition: {} leases expired, group 1's worker used {cpu_cut:.2} CPU-s while cut off, {after_heal} leases after healing, {} results refused by fencing",
        during["expirations"],
        log1.matches("refused a result").count()
    );
    let checked = history::check(
        &db,
        &[s.path("coordinator.log")],
        &[s.path("worker1.log"), s.path("worker2.log")],
    );
    eprintln!("history checked: {checked:?}");
    assert!(
        checked.fenced >= 1 || log1.matches("refused a result").count() == 0,
        "fencing is in the history"
    );
    assert!(
        checked.resumed >= 1 && checked.checkpoints >= 1,
        "the training job resumed from a checkpoint: {checked:?}"
    );
    // The undisturbed run: the same campaign, its noop jobs (not exported) without the wait.
    let reference = s.write(
        "reference.toml",
        &text.replace("millis = 2500", "millis = 1"),
    );
    let (reruns, wasted, first) = fault_figures(&db, healed_ms);
    eprintln!(
        "FIGURES partition: jobs re-run {reruns}, CPU-s lost {wasted:.1}, results refused by fencing {}, first result {} ms after healing",
        log1.matches("refused a result").count(),
        first.map_or(-1, |t| t - healed_ms)
    );
    assert_eq!(
        export_all(&db),
        reference_export(Path::new(&reference), &s),
        "results equal an undisturbed run"
    );
    drop(hosts);
}

#[test]
fn workers_outlive_a_vanished_coordinator_host_and_deliver_what_they_kept() {
    if let Err(why) = Hosts::available() {
        eprintln!("vanished-host test skipped: {why}");
        return;
    }
    let s = Scratch::new("vanish");
    let hosts = Hosts::up(2);
    let token = s.write_secret("token", "vanish-token-0a1b2c3d4e5f6a\n");
    let tok = token.to_str().unwrap();
    let db = s.path("c.db");
    let c = hosts.coordinator_ns();
    let start = |port: &str| {
        coordinator_in(
            &hosts,
            &db,
            tok,
            port,
            &["--lease-ttl", "3s", "--restart-grace", "10s"],
            &s.path(&format!("coordinator-{port}.log")),
        )
    };
    let (mut coord, port) = start("0");
    let local = format!("http://127.0.0.1:{port}");
    let campaign = s.write("vanish.toml", &CAMPAIGN.replace("\"part\"", "\"vanish\""));
    coordctl_in(
        &c,
        &[
            "submit",
            campaign.to_str().unwrap(),
            "--coordinator",
            &local,
            "--token-file",
            tok,
        ],
    );
    let workers: Vec<Proc> = (1..=2)
        .map(|k| worker_in(&hosts, k, &port, tok, &s.path(&format!("vworker{k}.log"))))
        .collect();
    let status = || -> Option<serde_json::Value> {
        let out = Hosts::command(&c, &bin("coordctl"))
            .args([
                "status",
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ])
            .output()
            .ok()?;
        serde_json::from_slice(&out.stdout).ok()
    };
    wait_for("jobs leased on both hosts", Duration::from_secs(60), || {
        (status()?["jobs"]["leased"].as_u64()? >= 6).then_some(())
    });
    // The host vanishes: links first (no FIN, no RST reaches the workers), then the process.
    hosts.link(1, false);
    hosts.link(2, false);
    coord.0.kill().unwrap();
    let _ = coord.0.wait();
    std::thread::sleep(Duration::from_secs(6));
    let restarted_ms = unix_ms();
    let (_coord2, _) = start(&port);
    hosts.link(1, true);
    hosts.link(2, true);
    wait_for(
        "the campaign to finish after the host came back",
        Duration::from_secs(180),
        || {
            let st = status()?;
            (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
        },
    );
    for mut w in workers {
        assert!(
            wait_exit(&mut w.0, Duration::from_secs(60)).success(),
            "the workers end cleanly"
        );
    }
    let st = status().unwrap();
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(39), Some(0), Some(0)),
        "{st}"
    );
    drop(_coord2);
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(39)),
        "{doctor}"
    );
    let checked = history::check(
        &db,
        &[
            s.path("coordinator-0.log"),
            s.path(&format!("coordinator-{port}.log")),
        ],
        &[s.path("vworker1.log"), s.path("vworker2.log")],
    );
    eprintln!("history checked: {checked:?}");
    let (reruns, wasted, first) = fault_figures(&db, restarted_ms);
    let refused: usize = (1..=2)
        .map(|k| {
            std::fs::read_to_string(s.path(&format!("vworker{k}.log")))
                .unwrap_or_default()
                .matches("refused a result")
                .count()
        })
        .sum();
    eprintln!(
        "FIGURES vanished host: jobs re-run {reruns}, CPU-s lost {wasted:.1}, results refused by fencing {refused}, first result {} ms after the restart",
        first.map_or(-1, |t| t - restarted_ms)
    );
    let reference = s.write(
        "reference.toml",
        &CAMPAIGN
            .replace("\"part\"", "\"vanish\"")
            .replace("millis = 2500", "millis = 1"),
    );
    assert_eq!(
        export_all(&db),
        reference_export(Path::new(&reference), &s),
        "results equal an undisturbed run"
    );
    drop(hosts);
}

#[test]
fn a_campaign_finishes_exactly_once_through_a_minute_of_flapping_links() {
    if let Err(why) = Hosts::available() {
        eprintln!("flapping test skipped: {why}");
        return;
    }
    let s = Scratch::new("flap");
    let hosts = Hosts::up(2);
    let token = s.write_secret("token", "flap-token-0a1b2c3d4e5f6a7b\n");
    let tok = token.to_str().unwrap();
    let db = s.path("c.db");
    let c = hosts.coordinator_ns();
    let (coord, port) = coordinator_in(
        &hosts,
        &db,
        tok,
        "0",
        &["--lease-ttl", "2s", "--restart-grace", "3s"],
        &s.path("coordinator.log"),
    );
    let local = format!("http://127.0.0.1:{port}");
    // Enough work for the minute: 60 noop jobs of 2.5 s on 6 slots, and the sweep.
    let text = CAMPAIGN
        .replace("\"part\"", "\"flap\"")
        .replace("count = 36", "count = 60");
    let campaign = s.write("flap.toml", &text);
    coordctl_in(
        &c,
        &[
            "submit",
            campaign.to_str().unwrap(),
            "--coordinator",
            &local,
            "--token-file",
            tok,
        ],
    );
    let workers: Vec<Proc> = (1..=2)
        .map(|k| worker_in(&hosts, k, &port, tok, &s.path(&format!("fworker{k}.log"))))
        .collect();
    // A minute of flapping, on a fixed schedule: group 1's link down 3 s of every 5 (both
    // directions); group 2's one way (the coordinator's packets to it dropped) 1 s of
    // every 2; both at once at times.
    let began = Instant::now();
    let mut t = 0u64;
    while began.elapsed() < Duration::from_secs(60) {
        hosts.link(1, t % 5 >= 3);
        hosts.one_way(2, t.is_multiple_of(2));
        std::thread::sleep(Duration::from_secs(1));
        t += 1;
    }
    hosts.link(1, true);
    if t % 2 == 1 {
        hosts.one_way(2, false);
    }
    let status = || -> serde_json::Value {
        serde_json::from_str(&coordctl_in(
            &c,
            &[
                "status",
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ],
        ))
        .unwrap()
    };
    wait_for(
        "the campaign to finish after the flapping",
        Duration::from_secs(180),
        || {
            let st = status();
            (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
        },
    );
    for mut w in workers {
        assert!(
            wait_exit(&mut w.0, Duration::from_secs(60)).success(),
            "the workers end cleanly"
        );
    }
    let st = status();
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(63), Some(0), Some(0)),
        "{st}"
    );
    drop(coord);
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(63)),
        "{doctor}"
    );
    let checked = history::check(
        &db,
        &[s.path("coordinator.log")],
        &[s.path("fworker1.log"), s.path("fworker2.log")],
    );
    eprintln!("history checked: {checked:?}");
    let (reruns, wasted, _) = fault_figures(&db, 0);
    let refused: usize = (1..=2)
        .map(|k| {
            std::fs::read_to_string(s.path(&format!("fworker{k}.log")))
                .unwrap_or_default()
                .matches("refused a result")
                .count()
        })
        .sum();
    eprintln!("FIGURES flapping: jobs re-run {reruns}, CPU-s lost {wasted:.1}, results refused by fencing {refused}, leases expired {}", st["expirations"]);
    let reference = s.write(
        "reference.toml",
        &text.replace("millis = 2500", "millis = 1"),
    );
    assert_eq!(
        export_all(&db),
        reference_export(Path::new(&reference), &s),
        "results equal an undisturbed run"
    );
    drop(hosts);
}

#[test]
fn a_one_way_link_stores_what_arrives_once_and_the_group_rejoins() {
    if let Err(why) = Hosts::available() {
        eprintln!("one-way link test skipped: {why}");
        return;
    }
    let s = Scratch::new("one-way");
    let hosts = Hosts::up(2);
    let token = s.write_secret("token", "one-way-token-0a1b2c3d4e5f6\n");
    let tok = token.to_str().unwrap();
    let db = s.path("c.db");
    let c = hosts.coordinator_ns();
    let coordinator_log = s.path("coordinator.log");
    let (coord, port) = coordinator_in(
        &hosts,
        &db,
        tok,
        "0",
        &["--lease-ttl", "2s", "--restart-grace", "3s"],
        &coordinator_log,
    );
    let local = format!("http://127.0.0.1:{port}");
    let text = CAMPAIGN.replace("\"part\"", "\"one-way\"");
    let campaign = s.write("one-way.toml", &text);
    coordctl_in(
        &c,
        &[
            "submit",
            campaign.to_str().unwrap(),
            "--coordinator",
            &local,
            "--token-file",
            tok,
        ],
    );
    let logs: Vec<_> = (1..=2).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<Proc> = (1..=2)
        .map(|k| worker_in(&hosts, k, &port, tok, &logs[k as usize - 1]))
        .collect();
    let status = || -> serde_json::Value {
        serde_json::from_str(&coordctl_in(
            &c,
            &[
                "status",
                "--coordinator",
                &local,
                "--token-file",
                tok,
                "--json",
            ],
        ))
        .unwrap()
    };
    let accepted = |log: &Path| {
        std::fs::read_to_string(log)
            .unwrap_or_default()
            .matches(" accepted")
            .count()
    };
    wait_for(
        "both groups to deliver results",
        Duration::from_secs(60),
        || (accepted(&logs[0]) >= 2 && accepted(&logs[1]) >= 2).then_some(()),
    );

    // Four TTLs of a one-way link for group 1.
    let log_len = |p: &Path| std::fs::metadata(p).map(|m| m.len() as usize).unwrap_or(0);
    let (coord_at_cut, w1_at_cut) = (log_len(&coordinator_log), log_len(&logs[0]));
    let (rx0, tx0) = hosts.packets(1);
    hosts.one_way(1, true);
    std::thread::sleep(Duration::from_secs(8));
    let (rx1, tx1) = hosts.packets(1);
    let (coord_at_heal, w1_at_heal) = (log_len(&coordinator_log), log_len(&logs[0]));
    let healed_ms = unix_ms();
    hosts.one_way(1, false);
    assert!(
        workers[0].0.try_wait().unwrap().is_none(),
        "the half-cut worker is still running"
    );
    // The fault was one way: group 1's packets kept arriving, nothing went back (the
    // neighbour protocol's own few answers are not routed, so they may still leave).
    eprintln!(
        "one-way cut: the coordinator's end received {} packets and sent {}",
        rx1 - rx0,
        tx1 - tx0
    );
    assert!(
        rx1 - rx0 >= 5 && tx1 - tx0 <= 3,
        "received {} packets, sent {}",
        rx1 - rx0,
        tx1 - tx0
    );

    wait_for("the campaign to finish", Duration::from_secs(180), || {
        let st = status();
        (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
    });
    for w in &mut workers {
        assert!(
            wait_exit(&mut w.0, Duration::from_secs(60)).success(),
            "the workers end cleanly"
        );
    }
    let st = status();
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(39), Some(0), Some(0)),
        "{st}"
    );
    drop(coord);
    // What happened during the cut, from both logs' records of it: the coordinator stored
    // results of group 1's leases (their requests arrived) while group 1's worker saw
    // none of its results accepted (the answers were lost).
    let events = |p: &Path, from: usize, to: usize| -> Vec<history::Event> {
        let text = std::fs::read_to_string(p).unwrap();
        let part = s.write(
            &format!("{}.part", p.file_name().unwrap().to_string_lossy()),
            &text[from..to],
        );
        history::read(&[part])
    };
    let group1_leases: std::collections::BTreeSet<String> = history::read(&[logs[0].clone()])
        .iter()
        .filter(|e| e.name == "leased")
        .map(|e| e.fields["lease"].clone())
        .collect();
    let stored_one_way = events(&coordinator_log, coord_at_cut, coord_at_heal)
        .iter()
        .filter(|e| e.name == "stored" && group1_leases.contains(&e.fields["lease"]))
        .count();
    let answered = events(&logs[0], w1_at_cut, w1_at_heal)
        .iter()
        .filter(|e| e.name == "accepted")
        .count();
    assert_eq!(answered, 0, "no answer reached the half-cut group");
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(39)),
        "{doctor}"
    );
    let checked = history::check(&db, std::slice::from_ref(&coordinator_log), &logs);
    eprintln!("history checked: {checked:?}");
    // It rejoined: leases granted to group 1 after the link was mended.
    let after_mending = events(&logs[0], w1_at_heal, log_len(&logs[0]));
    assert!(
        after_mending.iter().any(|e| e.name == "leased"),
        "group 1's worker took new work after the link was mended"
    );
    let (reruns, wasted, first) = fault_figures(&db, healed_ms);
    let refused = std::fs::read_to_string(&logs[0])
        .unwrap()
        .matches("refused a result")
        .count();
    eprintln!(
        "FIGURES one-way link: jobs re-run {reruns}, CPU-s lost {wasted:.1}, results refused by fencing {refused}, results stored from requests whose answers were lost {stored_one_way}, repeats answered as duplicates {}, first result {} ms after mending",
        checked.duplicates,
        first.map_or(-1, |t| t - healed_ms)
    );
    let reference = s.write(
        "reference.toml",
        &text.replace("millis = 2500", "millis = 1"),
    );
    assert_eq!(
        export_all(&db),
        reference_export(Path::new(&reference), &s),
        "results equal an undisturbed run"
    );
    drop(hosts);
}
