//! Every attempt that ends without a result is labelled with its cause, end to end: real
//! worker processes whose jobs panic or fail, a worker drained by SIGTERM and one
//! SIGKILLed, against a real coordinator; `coordctl status --by reason`, `jobs show`,
//! `resubmit --reason` and the Prometheus counters all say the same; and a worker whose
//! own time limit runs out hands its job back as `timeout`, which resumes from its
//! checkpoint to the uninterrupted run's result.

use std::io::{Read, Write};
use std::time::Duration;

use goodbody_tests::*;

fn reasons(st: &serde_json::Value) -> Vec<(String, u64)> {
    st["reasons"]
        .as_array()
        .expect("reasons in status")
        .iter()
        .map(|c| {
            (
                c["reason"].as_str().unwrap().to_string(),
                c["attempts"].as_u64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn panics_errors_preemptions_and_lost_workers_each_get_their_reason() {
    let s = Scratch::new("reasons");
    // A free port for the metrics; the coordinator is killed when dropped, whatever fails.
    let metrics_addr = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    let coord = Coordinator::start(&s.path("c.db"), &["--metrics-listen", &metrics_addr]);
    let url = coord.url();

    // Jobs 1 and 2: one panics, one returns an error; one attempt each, so both fail.
    let panics = s.write(
        "p.toml",
        "name = \"p\"\n[noop]\ncount = 1\nmillis = 50\npanic = true\n[jobs]\nmax_attempts = 1\n",
    );
    let errs = s.write(
        "e.toml",
        "name = \"e\"\n[noop]\ncount = 1\nmillis = 50\nfail = true\n[jobs]\nmax_attempts = 1\n",
    );
    for c in [&panics, &errs] {
        coordctl_ok(&["submit", c.to_str().unwrap(), "--coordinator", &url]);
    }
    let mut w = worker(&url, &["--exit-when-idle"]);
    assert!(
        wait_exit(&mut w, Duration::from_secs(60)).success(),
        "a panicking job does not take its worker down"
    );
    assert_eq!(status(&url)["jobs"]["failed"], 2);

    // Jobs 3 and 4 run for seconds: one worker is drained by SIGTERM, one is SIGKILLed.
    let long = s.write("l.toml", "name = \"l\"\n[noop]\ncount = 2\nmillis = 3000\n");
    coordctl_ok(&["submit", long.to_str().unwrap(), "--coordinator", &url]);
    let one_leased = || (status(&url)["jobs"]["leased"] == 1).then_some(());
    let mut drained = worker(&url, &[]);
    wait_for("a job to be leased", Duration::from_secs(20), one_leased);
    signal(&drained, libc::SIGTERM);
    assert!(wait_exit(&mut drained, Duration::from_secs(30)).success());
    let mut killed = worker(&url, &[]);
    wait_for(
        "a job to be leased again",
        Duration::from_secs(20),
        one_leased,
    );
    let _ = killed.kill();
    let _ = killed.wait();
    let mut rescuer = worker(&url, &["--exit-when-idle"]);
    assert!(wait_exit(&mut rescuer, Duration::from_secs(60)).success());

    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--by",
        "reason",
        "--coordinator",
        &url,
        "--json",
    ]))
    .unwrap();
    assert_eq!(st["jobs"]["done"], 2, "{st}");
    let r = reasons(&st);
    for (name, n) in [
        ("panic", 1),
        ("app_error", 1),
        ("preempted", 1),
        ("lost", 1),
        ("oom", 0),
        ("timeout", 0),
        ("node_fail", 0),
    ] {
        assert!(r.contains(&(name.to_string(), n)), "{name} {n}: {r:?}");
    }
    let group = |name: &str| {
        st["groups"]
            .as_array()
            .unwrap()
            .iter()
            .find(|g| g["group"] == name)
            .cloned()
    };
    assert_eq!(group("panic").unwrap()["failed"], 1, "{st}");
    assert_eq!(group("app_error").unwrap()["failed"], 1, "{st}");
    assert_eq!(
        st["attempts"], 2,
        "preemption and the lost lease charged no attempt: {st}"
    );
    let text = coordctl_ok(&["status", "--by", "reason", "--coordinator", &url]);
    assert!(
        text.contains("attempts ended") && text.contains("panic 1") && text.contains("lost 1"),
        "{text}"
    );

    // The panicked job's history: one attempt, failed, its reason and message, its worker.
    let h: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "jobs",
        "show",
        "1",
        "--coordinator",
        &url,
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (h["state"].as_str(), h["last_reason"].as_str()),
        (Some("failed"), Some("panic")),
        "{h}"
    );
    let attempt = &h["history"][0];
    assert_eq!(
        (attempt["state"].as_str(), attempt["reason"].as_str()),
        (Some("failed"), Some("panic")),
        "{h}"
    );
    assert!(
        attempt["message"]
            .as_str()
            .unwrap()
            .contains("noop job configured to panic"),
        "{h}"
    );
    assert!(
        attempt["ended_ms"].as_i64().is_some() && !attempt["host"].as_str().unwrap().is_empty(),
        "{h}"
    );
    // One of the long jobs was preempted or lost before it was done: its history says so.
    let histories: Vec<serde_json::Value> = (3..=4)
        .map(|id| {
            serde_json::from_str(&coordctl_ok(&[
                "jobs",
                "show",
                &id.to_string(),
                "--coordinator",
                &url,
                "--json",
            ]))
            .unwrap()
        })
        .collect();
    let ends: Vec<&str> = histories
        .iter()
        .flat_map(|h| h["history"].as_array().unwrap())
        .filter_map(|a| a["reason"].as_str())
        .collect();
    assert_eq!(
        {
            let mut e = ends.clone();
            e.sort();
            e
        },
        ["lost", "preempted"],
        "{histories:?}"
    );
    assert!(histories.iter().all(|h| h["state"] == "done"
        && h["history"].as_array().unwrap().last().unwrap()["state"] == "done"));
    let missing = coordctl(&["jobs", "show", "99", "--coordinator", &url]);
    assert!(!missing.status.success() && String::from_utf8_lossy(&missing.stderr).contains("99"));

    // Resubmission by reason picks the failed job of that reason, and only it.
    let picked: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "resubmit",
        "--reason",
        "panic",
        "--dry-run",
        "--coordinator",
        &url,
        "--json",
    ]))
    .unwrap();
    assert_eq!(picked["job_ids"], serde_json::json!([1]));
    let bad = coordctl(&["resubmit", "--reason", "sideways", "--coordinator", &url]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--reason"));

    let mut sock = std::net::TcpStream::connect(&metrics_addr).unwrap();
    sock.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n")
        .unwrap();
    let mut body = String::new();
    sock.read_to_string(&mut body).unwrap();
    drop(coord);
    for (name, n) in [
        ("panic", 1),
        ("app_error", 1),
        ("preempted", 1),
        ("lost", 1),
        ("oom", 0),
    ] {
        let line = format!("goodbody_attempts_ended_total{{reason=\"{name}\"}} {n}");
        assert!(body.lines().any(|l| l == line), "{line} in\n{body}");
    }
}

#[test]
fn a_worker_whose_time_runs_out_hands_its_job_back_as_timeout_and_the_job_resumes_bit_identically()
{
    let s = Scratch::new("reasons-timeout");
    // About 12 s of work: the 4 s limit (which includes the worker's calibration) comes
    // while it runs.
    let campaign = s.write("limit.toml", &long_training("limit", 12.0));
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    let url = coord.url();
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    // The worker's own time limit (the SLURM script sets it from the allocation's).
    let mut short = worker(&url, &["--max-runtime", "4s"]);
    assert!(
        wait_exit(&mut short, Duration::from_secs(60)).success(),
        "a worker whose time is up exits 0"
    );
    let st = status(&url);
    assert_eq!(
        (st["jobs"]["pending"].as_u64(), st["attempts"].as_u64()),
        (Some(1), Some(0)),
        "handed back, no attempt charged: {st}"
    );
    assert!(reasons(&st).contains(&("timeout".to_string(), 1)), "{st}");
    let mut rescuer = worker(&url, &["--exit-when-idle"]);
    assert!(wait_exit(&mut rescuer, Duration::from_secs(120)).success());
    let mut log = String::new();
    rescuer
        .stderr
        .as_mut()
        .unwrap()
        .read_to_string(&mut log)
        .unwrap();
    assert!(
        log.contains("resuming job from checkpoint"),
        "the job resumed from the checkpoint the first worker left:\n{log}"
    );
    let h: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "jobs",
        "show",
        "1",
        "--coordinator",
        &url,
        "--json",
    ]))
    .unwrap();
    let ends: Vec<(&str, Option<&str>)> = h["history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| (a["state"].as_str().unwrap(), a["reason"].as_str()))
        .collect();
    assert_eq!(ends, [("released", Some("timeout")), ("done", None)], "{h}");
    drop(coord);
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "bit-identical to an uninterrupted run"
    );
}
