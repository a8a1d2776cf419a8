//! The command line against the environment, as processes: flags win over environment
//! defaults, logs redirected to files carry no terminal colour codes, campaign errors
//! read like cargo's, and the kernel's build is chosen by timing it on this CPU.

use std::process::{Command, Stdio};
use std::time::Duration;

use goodbody_tests::*;

/// An environment a cluster user exports, pointing nowhere useful.
const CLUSTER_ENV: [(&str, &str); 2] = [
    ("GOODBODY_COORDINATOR", "http://127.0.0.1:1"),
    ("GOODBODY_TOKEN_FILE", "/nonexistent/goodbody/token"),
];

fn coordctl_env(args: &[&str]) -> std::process::Output {
    Command::new(bin("coordctl"))
        .args(args)
        .envs(CLUSTER_ENV)
        .env("GOODBODY_LOG", "warn")
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = coordctl_env(args);
    assert!(
        out.status.success(),
        "coordctl {args:?} with GOODBODY_COORDINATOR exported failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn every_db_subcommand_reads_the_file_whatever_goodbody_coordinator_says() {
    let s = Scratch::new("db-env");
    let campaign = s.write("c.toml", "name = \"e\"\n[noop]\ncount = 3\nmillis = 5\n");
    let out = s.path("out");
    let db = s.path("out/campaign.db");
    let (c, o, d) = (
        campaign.to_str().unwrap(),
        out.to_str().unwrap(),
        db.to_str().unwrap(),
    );
    ok(&["run", c, "--out", o, "--workers", "1", "--quiet"]);
    let status = ok(&["status", "--db", d, "--json"]);
    assert!(status.contains("\"done\": 3"), "{status}");
    ok(&["status", "--db", d, "--by", "method"]);
    assert!(ok(&["export", "--db", d, "--what", "sweep", "--out", "-"]).starts_with("design,"));
    ok(&[
        "report",
        "--db",
        d,
        "--out",
        s.path("report").to_str().unwrap(),
    ]);
    assert!(s.path("report/report.md").exists());
    ok(&["submit", c, "--db", d]);
    ok(&["resubmit", "--db", d, "--failed", "--dry-run"]);
    ok(&["cancel", "--db", d, "--phase", "noop"]);
    ok(&["workers", "--db", d]);
    ok(&[
        "backup",
        "--db",
        d,
        "--out",
        s.path("copy.db").to_str().unwrap(),
    ]);
    ok(&["run", c, "--db", d, "--out", o, "--quiet"]);

    // Both as flags is still a contradiction, named as such.
    let both = coordctl_env(&["status", "--db", d, "--coordinator", "http://127.0.0.1:1"]);
    assert!(!both.status.success());
    assert!(
        String::from_utf8_lossy(&both.stderr).contains("cannot be used with"),
        "{}",
        String::from_utf8_lossy(&both.stderr)
    );
}

#[test]
fn a_coordinator_flag_wins_over_the_environment_and_the_environment_is_the_default() {
    let s = Scratch::new("flag-env");
    let db = s.path("c.db");
    let campaign = s.write("c.toml", "name = \"e\"\n[noop]\ncount = 2\nmillis = 5\n");
    let coord = Coordinator::start(&db, &[]);
    let url = coord.url();
    // The flag wins over an exported URL that points nowhere.
    let flag = Command::new(bin("coordctl"))
        .args(["submit", campaign.to_str().unwrap(), "--coordinator", &url])
        .env("GOODBODY_COORDINATOR", CLUSTER_ENV[0].1)
        .output()
        .unwrap();
    assert!(
        flag.status.success(),
        "{}",
        String::from_utf8_lossy(&flag.stderr)
    );
    // With no flag, the environment is used.
    let env = Command::new(bin("coordctl"))
        .args(["status", "--json"])
        .env("GOODBODY_COORDINATOR", &url)
        .output()
        .unwrap();
    assert!(
        env.status.success(),
        "{}",
        String::from_utf8_lossy(&env.stderr)
    );
    assert!(String::from_utf8_lossy(&env.stdout).contains("\"pending\": 2"));
}

fn assert_plain(log: &str, what: &str) {
    assert!(!log.is_empty(), "{what} logged nothing");
    assert!(
        !log.contains('\u{1b}'),
        "{what}'s log, redirected to a file, has escape codes: {log:?}"
    );
}

#[test]
fn logs_written_to_files_carry_no_colour_codes() {
    let s = Scratch::new("log-colour");
    // The coordinator's log to a file, as a SLURM job's output is.
    let log = std::fs::File::create(s.path("coordinator.log")).unwrap();
    let mut coord = Command::new(bin("coordinator"))
        .args([
            "--db",
            s.path("c.db").to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
        ])
        .env("GOODBODY_LOG", "info")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    wait_for(
        "the coordinator's first log line",
        Duration::from_secs(10),
        || {
            std::fs::read_to_string(s.path("coordinator.log"))
                .ok()
                .filter(|l| l.contains("INFO"))
        },
    );
    signal(&coord, libc::SIGTERM);
    wait_exit(&mut coord, Duration::from_secs(10));
    assert_plain(
        &std::fs::read_to_string(s.path("coordinator.log")).unwrap(),
        "coordinator",
    );

    // A worker that cannot reach its coordinator warns (and retries) into its file.
    let log = std::fs::File::create(s.path("worker.log")).unwrap();
    let mut w = Command::new(bin("worker"))
        .args(["--coordinator", "http://127.0.0.1:1", "--threads", "1"])
        .env("GOODBODY_LOG", "info")
        .env_remove("NO_COLOR")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    wait_for(
        "the worker's first log line",
        Duration::from_secs(10),
        || {
            std::fs::read_to_string(s.path("worker.log"))
                .ok()
                .filter(|l| !l.is_empty())
        },
    );
    let _ = w.kill();
    let _ = w.wait();
    assert_plain(
        &std::fs::read_to_string(s.path("worker.log")).unwrap(),
        "worker",
    );
}

#[test]
fn goodbody_log_asks_for_one_target_at_debug_and_gets_its_events_alone() {
    let s = Scratch::new("log-targets");
    let campaign = s.write("c.toml", "name = \"l\"\n[noop]\ncount = 3\nmillis = 5\n");
    let out = Command::new(bin("coordctl"))
        .args(["run", campaign.to_str().unwrap(), "--out"])
        .arg(s.path("out"))
        .env("GOODBODY_LOG", "warn,goodbody::history=debug")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let history: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("goodbody::history: "))
        .collect();
    for event in ["granted", "leased", "accepted"] {
        assert!(
            history
                .iter()
                .any(|l| l.contains(&format!("goodbody::history: {event} "))),
            "the history's {event} events at debug: {err}"
        );
    }
    assert!(
        !err.lines()
            .any(|l| l.contains(" DEBUG ") && !l.contains("goodbody::history")),
        "no other target's debug events: {err}"
    );
}

#[test]
fn a_goodbody_log_that_does_not_parse_is_refused_by_every_binary_before_anything_runs() {
    let s = Scratch::new("bad-log");
    for (binary, args) in [
        (
            "coordctl",
            vec!["design", "--l1", "0.5,0.5", "--l2", "0.5,-0.5"],
        ),
        ("worker", vec!["--coordinator", "http://127.0.0.1:1"]),
        (
            "coordinator",
            vec!["--db", "never.db", "--listen", "127.0.0.1:0"],
        ),
    ] {
        let out = Command::new(bin(binary))
            .args(&args)
            .current_dir(s.path(""))
            .env("GOODBODY_LOG", "info,goodbody=loud")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary}: {err}");
        assert!(
            err.contains("GOODBODY_LOG=\"info,goodbody=loud\"") && err.contains("level"),
            "{binary} names the variable and what is wrong: {err}"
        );
        assert!(out.stdout.is_empty(), "{binary} ran nothing");
    }
    assert!(!s.path("never.db").exists(), "no database was created");
}

#[test]
fn a_campaign_type_error_names_the_dotted_key_line_and_column_and_shows_the_line() {
    let s = Scratch::new("campaign-error");
    let bad = s.write("bad.toml", "name = \"x\"\n[sim]\ndt = \"fast\"\n");
    let out = Command::new(bin("coordctl"))
        .args([
            "run",
            bad.to_str().unwrap(),
            "--out",
            s.path("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("line 3, column 6: key 'sim.dt': invalid type: string \"fast\", expected f64"),
        "{err}"
    );
    assert!(
        err.contains("3 | dt = \"fast\"") && err.contains("^^^^^^"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !s.path("o/campaign.db").exists(),
        "nothing was created for a bad campaign"
    );
}

#[test]
fn every_kind_of_malformed_campaign_is_refused_by_the_binary_with_key_line_and_column() {
    let s = Scratch::new("campaign-kinds");
    // (what is wrong, file, dotted key, "line L, column C")
    let cases = [
        (
            "wrong type",
            "name = \"x\"\n[sim]\ndt = \"fast\"\n",
            "sim.dt",
            "line 3, column 6",
        ),
        (
            "unknown key in a known section",
            "name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ncolour = 1\n",
            "sweep.colour",
            "line 5, column 1",
        ),
        (
            "unknown section",
            "name = \"x\"\n[sweeps]\nsensor_points = 3\n",
            "sweeps",
            "line 2, column 2",
        ),
        (
            "missing required key",
            "name = \"x\"\n[sweep]\nsensor_points = 3\n",
            "sweep.weight_points",
            "line 2, column 1",
        ),
        (
            "out-of-range value",
            "name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 1\n",
            "sweep.weight_points",
            "line 4, column 17",
        ),
        (
            "duplicate key",
            "name = \"x\"\n[sim]\ndt = 0.1\ndt = 0.2\n",
            "sim.dt",
            "line 4, column 1",
        ),
        (
            "invalid syntax",
            "name = \"x\"\n[sim]\ndt = 0.1.2\n",
            "sim.dt",
            "line 3, column 9",
        ),
    ];
    for (i, (what, text, key, at)) in cases.iter().enumerate() {
        let file = s.write(&format!("bad{i}.toml"), text);
        let db = s.path(&format!("bad{i}.db"));
        for args in [
            vec![
                "run",
                file.to_str().unwrap(),
                "--out",
                s.path(&format!("o{i}")).to_str().unwrap(),
                "--quiet",
            ],
            vec![
                "submit",
                file.to_str().unwrap(),
                "--db",
                db.to_str().unwrap(),
            ],
        ] {
            let out = Command::new(bin("coordctl")).args(&args).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{what}: {args:?}\n{err}");
            assert!(err.contains(&format!("{at}: key '{key}'")), "{what}: {err}");
            assert!(!err.contains("panicked"), "{what}: {err}");
        }
        assert!(
            !db.exists(),
            "{what}: a refused campaign creates no database"
        );
    }
}

#[test]
fn coordctl_alloc_refuses_bad_flags_by_name_and_an_unreachable_coordinator_is_try_later() {
    let s = Scratch::new("alloc-flags");
    let script = s.write("w.sbatch", "#!/bin/bash\nexit 0\n");
    let sc = script.to_str().unwrap();
    let refused = |args: &[&str], names: &str| {
        let mut all = vec!["alloc", "--coordinator", "http://127.0.0.1:1"];
        all.extend_from_slice(args);
        let out = Command::new(bin("coordctl")).args(&all).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(names),
            "coordctl {all:?} must be refused naming {names}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    };
    refused(
        &["--script", sc, "--poll-interval", "100ms"],
        "--poll-interval",
    );
    refused(&["--script", sc, "--time", "1h"], "--time");
    refused(&["--script", sc, "--time", "0"], "0 minutes");
    refused(&["--script", sc, "--max-workers", "0"], "--max-workers");
    refused(&["--script", sc, "--array-size=-3"], "--array-size");
    refused(
        &["--script", sc, "--cpus-per-task", "many"],
        "--cpus-per-task",
    );
    refused(
        &["--script", s.path("missing.sbatch").to_str().unwrap()],
        "--script",
    );
    refused(&["--script", sc, "--partition", "two words"], "--partition");
    refused(
        &[
            "--script",
            sc,
            "--token-file",
            s.path("no-token").to_str().unwrap(),
        ],
        "--token-file",
    );
    let out = Command::new(bin("coordctl"))
        .args(["alloc", "--script", sc])
        .env_remove("GOODBODY_COORDINATOR")
        .output()
        .unwrap();
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--coordinator")
    );
    // A coordinator that is not there is "try later": still running after 2 s, and Ctrl-C
    // ends it cleanly (130) with its summary.
    let mut child = Command::new(bin("coordctl"))
        .args([
            "alloc",
            "--coordinator",
            "http://127.0.0.1:1",
            "--script",
            sc,
            "--poll-interval",
            "1s",
            "--json",
        ])
        .env("GOODBODY_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    assert!(
        child.try_wait().unwrap().is_none(),
        "an unreachable coordinator does not end the allocator"
    );
    signal(&child, libc::SIGINT);
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sum: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (sum["ended"].as_str(), sum["submitted"].as_u64()),
        (Some("interrupted"), Some(0)),
        "{sum}"
    );
    assert!(sum["retries"].as_u64().unwrap() >= 1, "{sum}");
}

/// The first of the fastest timings at `shape` (the choice's rule: ties to the first).
fn fastest_at(timings: &[serde_json::Value], shape: u64) -> &serde_json::Value {
    timings
        .iter()
        .filter(|t| t["trajectories"] == shape)
        .min_by(|a, b| {
            let ns = |t: &serde_json::Value| t["ns_per_lane_step"].as_f64().unwrap();
            ns(a).total_cmp(&ns(b))
        })
        .expect("a timing at the shape")
}

#[test]
fn verify_kernel_shows_the_builds_timed_on_this_cpu_and_runs_the_chosen_one() {
    let v: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "verify-kernel",
        "--designs",
        "1",
        "--weights",
        "5",
        "--json",
    ]))
    .unwrap();
    assert_eq!(v["passed"], true);
    let c = &v["choice"];
    assert!(c["forced"].is_null());
    let timings = c["timings"].as_array().unwrap();
    // Every shape was timed on the baseline build, which every CPU runs, and more.
    for shape in [4, 16, 24, 64, 480] {
        let at: Vec<_> = timings
            .iter()
            .filter(|t| t["trajectories"] == shape)
            .collect();
        assert!(at.iter().any(|t| t["isa"] == "baseline"), "{shape}");
        assert!(at
            .iter()
            .all(|t| t["ns_per_lane_step"].as_f64().unwrap() > 0.0));
    }
    // A sweep's batch on the 5-point grid is its 5 rows, 100 trajectories: the build
    // fastest at the 64-trajectory shape runs it.
    assert_eq!(v["isa"], fastest_at(timings, 64)["isa"]);
}

#[test]
fn design_calibrate_times_the_builds_at_its_batch_shape_and_changes_no_count() {
    let base = [
        "design",
        "--l1",
        "0.5,0.5",
        "--l2",
        "0.5,-0.5",
        "--weights",
        "5",
    ];
    let json = |extra: &[&str]| -> serde_json::Value {
        serde_json::from_str(&coordctl_ok(&[&base[..], extra, &["--json"]].concat())).unwrap()
    };
    let plain = json(&[]);
    assert!(plain.get("choice").is_none());
    let measured = json(&["--calibrate"]);
    assert_eq!(measured["g"], plain["g"]);
    assert_eq!(measured["steps_executed"], plain["steps_executed"]);
    let timings = measured["choice"]["timings"].as_array().unwrap();
    // Five rows of five policies, four environments each: the 64-trajectory shape alone.
    assert!(!timings.is_empty());
    assert!(timings.iter().all(|t| t["trajectories"] == 64));
    assert_eq!(measured["isa"], fastest_at(timings, 64)["isa"]);
    // A build forced and a build measured are two answers to one question.
    let out = coordctl_env(&[&base[..], &["--calibrate", "--isa", "baseline"]].concat());
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--calibrate"));
}
