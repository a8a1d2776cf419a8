//! Latency, black holes and resets between a worker and the coordinator, through the
//! harness's fault proxy (`proxy.rs`): 200 ms added to every chunk both ways; a proxy that
//! accepts and never answers for five TTLs (every worker RPC has a deadline — 5 s per
//! call, 5 s to connect — so none waits forever, and the worker neither spins nor dies);
//! connections reset mid-stream every second for 15 s; answers lost for three TTLs while
//! requests still arrive (a one-way link: results stored whose senders never heard so,
//! then sent again and answered as duplicates or learned settled from a heartbeat, never
//! stored twice). Each campaign finishes
//! with every job done once and results equal to an undisturbed run.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use goodbody_tests::hosts::cpu_seconds;
use goodbody_tests::proxy::{Mode, Proxy};
use goodbody_tests::*;

const CAMPAIGN: &str =
    "name = \"slow\"\nseed = 12\n[sim]\nsteps = 1500\n[noop]\ncount = 24\nmillis = 1500\n\
                        [sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [0, 13, 40]\n";

/// The history logs a fault can watch while it acts.
struct Logs {
    coordinator: PathBuf,
    proxied: PathBuf,
}

/// Runs the campaign with one worker through the proxy and one direct (if `direct`),
/// applying `faults` once the proxied worker holds jobs; checks the outcome and returns
/// what the history checker saw.
fn run(
    name: &str,
    direct: bool,
    faults: impl FnOnce(&Proxy, &std::process::Child, &str, &Logs),
) -> history::Checked {
    let s = Scratch::new(name);
    let db = s.path("c.db");
    let coord = Coordinator::start_logged(
        &db,
        &["--lease-ttl", "2s", "--restart-grace", "3s"],
        &s.path("coordinator.log"),
    );
    let url = coord.url();
    let proxy = Proxy::start(coord.addr.parse().unwrap());
    let text = CAMPAIGN.replace("\"slow\"", &format!("\"{name}\""));
    let campaign = s.write("c.toml", &text);
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let via = format!("http://{}", proxy.addr);
    let mut logs = vec![s.path("proxied.log")];
    let mut proxied = worker_logged(&via, &["--exit-when-idle"], &logs[0]);
    let mut others = Vec::new();
    if direct {
        logs.push(s.path("direct.log"));
        others.push(worker_logged(&url, &["--exit-when-idle"], &logs[1]));
    }
    wait_for(
        "the proxied worker to hold a job",
        Duration::from_secs(60),
        || (leases_of(&url, proxied.id()) > 0).then_some(()),
    );
    let paths = Logs {
        coordinator: s.path("coordinator.log"),
        proxied: logs[0].clone(),
    };
    faults(&proxy, &proxied, &url, &paths);
    proxy.set(Mode::Pass);
    wait_for("the campaign to finish", Duration::from_secs(180), || {
        let st = status(&url);
        (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
    });
    assert!(
        wait_exit(&mut proxied, Duration::from_secs(60)).success(),
        "the proxied worker ends cleanly"
    );
    for w in &mut others {
        assert!(wait_exit(w, Duration::from_secs(60)).success());
    }
    let st = status(&url);
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(27), Some(0), Some(0)),
        "{st}"
    );
    drop(coord);
    let checked = history::check(&db, &[s.path("coordinator.log")], &logs);
    eprintln!("history checked: {checked:?}");
    let (reruns, wasted, _) = fault_figures(&db, 0);
    eprintln!("FIGURES {name}: jobs re-run {reruns}, CPU-s lost {wasted:.1}, leases expired {}, repeats answered as duplicates {}", st["expirations"], checked.duplicates);
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(27)),
        "{doctor}"
    );
    let reference = s.write(
        "reference.toml",
        &text.replace("millis = 1500", "millis = 1"),
    );
    assert_eq!(
        export_all(&db),
        reference_export(Path::new(&reference), &s),
        "results equal an undisturbed run"
    );
    checked
}

#[test]
fn a_campaign_finishes_through_200_ms_of_added_latency() {
    let _ = run("latency", false, |proxy, _, _, _| {
        proxy.set(Mode::Delay(Duration::from_millis(200)));
    });
}

#[test]
fn a_proxy_that_accepts_and_never_answers_stalls_no_rpc_forever() {
    let _ = run("blackhole", true, |proxy, proxied, url, _| {
        // The black hole must swallow a worker that still holds a lease: one that
        // finished its job just before (a loaded machine) holds none, and then nothing
        // can expire. Once the hole is in place nothing of the worker's arrives, so a
        // lease the coordinator still shows is one that will expire.
        let mut tries = 0;
        loop {
            proxy.set(Mode::BlackHole);
            std::thread::sleep(Duration::from_millis(300));
            if leases_of(url, proxied.id()) > 0 {
                break;
            }
            proxy.set(Mode::Pass);
            tries += 1;
            assert!(
                tries < 20,
                "the proxied worker never held a lease when the hole opened"
            );
            wait_for(
                "the proxied worker to hold a job again",
                Duration::from_secs(60),
                || (leases_of(url, proxied.id()) > 0).then_some(()),
            );
        }
        let cpu = cpu_seconds(proxied.id());
        let began = Instant::now();
        std::thread::sleep(Duration::from_secs(10));
        let used = cpu_seconds(proxied.id()) - cpu;
        wait_for(
            "the silent worker's lease to expire",
            Duration::from_secs(30),
            || (status(url)["expirations"].as_u64().unwrap() >= 1).then_some(()),
        );
        assert!(
            used < 1.0,
            "the worker behind the black hole does not spin: {used:.2} CPU-s in {:?}",
            began.elapsed()
        );
        let log_alive = std::fs::read_to_string(format!("/proc/{}/stat", proxied.id())).is_ok();
        assert!(log_alive, "it is still running");
        assert!(
            Proxy::swallowed() > 0,
            "the black hole swallowed the worker's requests"
        );
    });
}

#[test]
fn connections_reset_mid_stream_lose_and_duplicate_nothing() {
    let _ = run("resets", true, |proxy, _, _, _| {
        let began = Instant::now();
        while began.elapsed() < Duration::from_secs(15) {
            proxy.set(Mode::Reset);
            std::thread::sleep(Duration::from_millis(300));
            proxy.set(Mode::Pass);
            std::thread::sleep(Duration::from_millis(700));
        }
        assert!(Proxy::resets() > 0, "connections were reset");
    });
}

#[test]
fn results_whose_answers_are_lost_are_stored_once() {
    let checked = run("answers-lost", true, |proxy, _, _, logs| {
        let before = Proxy::swallowed();
        let stored_before = lease_ids(&logs.coordinator, "stored");
        proxy.set(Mode::AnswersLost);
        // Answers stay lost until the coordinator has stored a result of the proxied
        // worker that the worker has not seen accepted, and still has not a second
        // later (a fixed window can pass without one on a loaded machine, and an answer
        // already past the proxy when the mode changed is seen accepted at once).
        let unheard = || {
            let mine = lease_ids(&logs.proxied, "leased");
            let accepted = lease_ids(&logs.proxied, "accepted");
            lease_ids(&logs.coordinator, "stored")
                .iter()
                .any(|l| mine.contains(l) && !accepted.contains(l) && !stored_before.contains(l))
                .then_some(())
        };
        for _ in 0..2 {
            wait_for(
                "a result of the proxied worker stored and not heard of",
                Duration::from_secs(60),
                unheard,
            );
            std::thread::sleep(Duration::from_secs(1));
        }
        assert!(Proxy::swallowed() > before, "answers were lost");
    });
    assert!(
        checked.answers_lost >= 1,
        "a result was stored whose worker never heard so: {checked:?}"
    );
    // Either the worker sent it again (answered as a duplicate) or a heartbeat told it
    // the lease was settled; which one comes first is a race, and both are correct.
    assert_eq!(
        checked.answers_lost_then_learned, checked.answers_lost,
        "every result whose answer was lost was learned settled by its worker: {checked:?}"
    );
}

/// The leases the coordinator shows for the worker process `pid`.
fn leases_of(url: &str, pid: u32) -> u64 {
    let w: serde_json::Value =
        serde_json::from_str(&coordctl_ok(&["workers", "--coordinator", url, "--json"])).unwrap();
    w.as_array()
        .unwrap()
        .iter()
        .filter(|w| w["registration"]["pid"] == pid)
        .map(|w| w["leases"].as_u64().unwrap_or(0))
        .sum()
}

/// The leases named by a log's history events called `name`.
fn lease_ids(log: &Path, name: &str) -> BTreeSet<u64> {
    history::read(&[log.to_path_buf()])
        .into_iter()
        .filter(|e| e.name == name)
        .filter_map(|e| e.fields.get("lease").and_then(|l| l.parse().ok()))
        .collect()
}
