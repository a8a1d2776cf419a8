//! A paused coordinator (SIGSTOP for longer than the lease TTL, then SIGCONT) must not
//! expire the leases of healthy workers: when it resumes, it notices the pause and gives
//! every live lease a grace window before it judges any heartbeat or reaps anything, so
//! every job is leased exactly once and nothing is redone.

use std::time::Duration;

use goodbody_tests::slurm_cluster::{counter, metrics};
use goodbody_tests::*;

#[test]
fn a_coordinator_paused_longer_than_the_ttl_expires_no_healthy_lease() {
    let s = Scratch::new("pause");
    let db = s.path("c.db");
    let metrics_addr = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    let coord = Coordinator::start_logged(
        &db,
        &[
            "--lease-ttl",
            "2s",
            "--restart-grace",
            "4s",
            "--metrics-listen",
            &metrics_addr,
        ],
        &s.path("coordinator.log"),
    );
    let url = coord.url();
    let campaign = s.write(
        "p.toml",
        "name = \"pause\"\n[noop]\ncount = 6\nmillis = 9000\n",
    );
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let logs: Vec<_> = (0..3).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<_> = logs
        .iter()
        .map(|log| worker_logged(&url, &["--exit-when-idle"], log))
        .collect();
    wait_for("three jobs leased", Duration::from_secs(30), || {
        (status(&url)["jobs"]["leased"] == 3).then_some(())
    });
    // Paused for 5 s: two and a half TTLs without a single heartbeat handled.
    signal(&coord.child, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(5));
    signal(&coord.child, libc::SIGCONT);
    let resumed_ms = unix_ms();
    wait_for("the campaign to finish", Duration::from_secs(90), || {
        let st = status(&url);
        (st["jobs"]["done"] == 6).then_some(())
    });
    for w in &mut workers {
        assert!(wait_exit(w, Duration::from_secs(30)).success());
    }
    let st = status(&url);
    assert_eq!(st["expirations"], 0, "no healthy lease expired: {st}");
    for id in 1..=6 {
        let h: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
            "jobs",
            "show",
            &id.to_string(),
            "--coordinator",
            &url,
            "--json",
        ]))
        .unwrap();
        assert_eq!(
            h["history"].as_array().unwrap().len(),
            1,
            "job {id} was leased once: {h}"
        );
    }
    let m = metrics(&metrics_addr, None);
    assert!(
        counter(&m, "goodbody_stalls_total") >= 1,
        "the pause was noticed:\n{m}"
    );
    assert_eq!(counter(&m, "goodbody_leases_expired_total"), 0);
    drop(coord);
    let checked = history::check(&db, &[s.path("coordinator.log")], &logs);
    eprintln!("history checked: {checked:?}");
    let (reruns, wasted, first) = fault_figures(&db, resumed_ms);
    eprintln!("FIGURES pause: jobs re-run {reruns}, CPU-s lost {wasted:.1}, first result {} ms after SIGCONT", first.map_or(-1, |t| t - resumed_ms));
}
