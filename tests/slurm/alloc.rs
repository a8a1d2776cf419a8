//! `coordctl alloc` on a real single-node SLURM cluster (`slurm_cluster.rs`): a campaign
//! submitted with auto-allocation and no manual `sbatch` finishes with results identical
//! to a local `coordctl run`, through `scancel` of a whole worker array (its attempts end
//! `preempted`), a SIGKILLed allocator and a SIGKILLed coordinator restarted on the same
//! database (the arrays already submitted are adopted, none is submitted twice, and the
//! workers never outnumber `--max-workers`); then a job longer than its allocation's time
//! budget ends `timeout` in the first array and resumes from its checkpoint in the next one;
//! and an array that cannot start is cancelled once a worker started by hand has done
//! the work.
//! Every `sbatch`, `squeue` and `scancel` is counted by a wrapper on the allocator's `PATH`
//! (and `scontrol`/`sacct` by the coordinator's metrics), and stays within the limits
//! deploy/slurm/README.md documents.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use goodbody_tests::slurm_cluster::{counter, metrics, sh, workers_script, Cluster};
use goodbody_tests::*;

const CAMPAIGN: &str = r#"
name = "alloc"
seed = 11
[sim]
steps = 3000
[training]
methods = ["random_search"]
seeds = 8
sensor_points = 3
designs = [40]
# Several seconds per job, so that the kills below find jobs running.
max_steps = 75000
[sweep]
sensor_points = 3
weight_points = 5
designs = [8, 78]
"#;

/// One job of about a minute of this machine's core: longer than the 30 s a worker gives
/// itself in a two-minute allocation (the script's margin), so it times out at least once
/// and finishes in a later one (a fixed 700,000 steps took 38 s on a Zen 3 EPYC and 18 s
/// on a Zen 5, which then finished inside its first allocation).
fn long_campaign() -> String {
    long_training("alloc-long", 60.0)
}

const POLL: &str = "2s";
const MAX_WORKERS: usize = 3;

/// A folder of `sbatch`, `squeue`, `scancel`, `scontrol`, `sacct` wrappers that log each
/// call to `calls.log` and run the real command.
fn counting_path(s: &Scratch) -> (String, PathBuf) {
    let dir = s.path("shim");
    std::fs::create_dir_all(&dir).unwrap();
    let log = s.path("calls.log");
    for cmd in ["sbatch", "squeue", "scancel", "scontrol", "sacct"] {
        let real = sh("sh", &["-c", &format!("command -v {cmd}")])
            .trim()
            .to_string();
        let script = format!(
            "#!/bin/sh\necho \"{cmd} $*\" >> '{}'\nexec '{real}' \"$@\"\n",
            log.display()
        );
        let p = dir.join(cmd);
        std::fs::write(&p, script).unwrap();
        std::fs::set_permissions(&p, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    }
    (
        format!(
            "{}:{}",
            dir.display(),
            std::env::var("PATH").unwrap_or_default()
        ),
        log,
    )
}

/// The logged calls of one command made by the allocator (the worker script's own
/// `squeue -o %L`, one per task start, is not the allocator's).
fn allocator_calls(log: &Path, cmd: &str) -> usize {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.split_whitespace().next() == Some(cmd) && !l.contains("%L"))
        .count()
}

struct Alloc(Child);

impl Drop for Alloc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_alloc(url: &str, token: &str, dir: &Path, path: &str, extra: &[&str]) -> Alloc {
    let child = Command::new(bin("coordctl"))
        .args([
            "alloc",
            "--coordinator",
            url,
            "--token-file",
            token,
            "--poll-interval",
            POLL,
            "--max-workers",
            "3",
            "--array-size",
            "2",
        ])
        .args([
            "--max-arrays",
            "2",
            "--cpus-per-task",
            "1",
            "--script",
            workers_script().to_str().unwrap(),
            "--json",
        ])
        .args(extra)
        .current_dir(dir)
        .env("PATH", path)
        .env("GOODBODY_WORKER", bin("worker"))
        .env("GOODBODY_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start coordctl alloc");
    Alloc(child)
}

/// Waits for an allocator to exit on its own; its JSON summary and standard error.
fn finish(mut a: Alloc, limit: Duration) -> (serde_json::Value, String) {
    let status = wait_exit(&mut a.0, limit);
    let mut out = String::new();
    let mut err = String::new();
    use std::io::Read;
    a.0.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    a.0.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success(), "coordctl alloc failed ({status}):\n{err}");
    (
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("alloc's JSON ({e}): {out}\n{err}")),
        err,
    )
}

fn status_with(url: &str, token: &str) -> serde_json::Value {
    serde_json::from_str(&coordctl_ok(&[
        "status",
        "--coordinator",
        url,
        "--token-file",
        token,
        "--json",
    ]))
    .unwrap()
}

/// Waits until the workers of earlier arrays have left (idle workers exit by themselves).
fn wait_for_no_tasks() {
    wait_for(
        "the earlier arrays' workers to leave",
        Duration::from_secs(90),
        || our_tasks().is_empty().then_some(()),
    );
}

/// Our array tasks (job names `goodbody-*`) queued or running now, by `JOB_TASK`.
fn our_tasks() -> BTreeSet<String> {
    let out = Command::new("squeue")
        .args(["-h", "-r", "-o", "%F_%K|%j|%T"])
        .output()
        .expect("squeue");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split('|').collect();
            (f.len() == 3
                && f[1].starts_with("goodbody-")
                && matches!(f[2], "PENDING" | "RUNNING" | "CONFIGURING"))
            .then(|| f[0].to_string())
        })
        .collect()
}

#[test]
fn auto_allocation_runs_a_campaign_through_kills_restarts_and_time_limits() {
    if !slurm_cluster::wanted("auto-allocation test") {
        return;
    }
    let _cluster = Cluster::up();
    let s = Scratch::new("alloc");
    std::fs::set_permissions(&s.0, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let token = s.write_secret("token", "alloc-test-token-0a1b2c3d4e5f\n");
    let tok = token.to_str().unwrap();
    let db = s.path("c.db");
    let metrics_addr = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    let coord_flags = [
        "--token-file",
        tok,
        "--lease-ttl",
        "5s",
        "--slurm-poll-interval",
        "2s",
        "--metrics-listen",
        &metrics_addr,
    ];
    let mut coord = Coordinator::start(&db, &coord_flags);
    let url = coord.url();
    let (path, log) = counting_path(&s);
    let started = Instant::now();

    // A sampler: the most of our tasks queued or running at once, and every task seen.
    let stop = Arc::new(AtomicBool::new(false));
    let most = Arc::new(AtomicU32::new(0));
    let sampler = {
        let (stop, most) = (stop.clone(), most.clone());
        std::thread::spawn(move || {
            let mut seen = BTreeSet::new();
            while !stop.load(Ordering::Relaxed) {
                let now = our_tasks();
                most.fetch_max(now.len() as u32, Ordering::Relaxed);
                seen.extend(now);
                std::thread::sleep(Duration::from_millis(300));
            }
            seen
        })
    };

    let campaign = s.write("alloc.toml", CAMPAIGN);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);
    let first = start_alloc(&url, tok, &s.0, &path, &["--time", "10"]);
    let workers = || -> Vec<serde_json::Value> {
        let w: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
            "workers",
            "--coordinator",
            &url,
            "--token-file",
            tok,
            "--json",
        ]))
        .unwrap();
        w.as_array()
            .unwrap()
            .iter()
            .filter(|w| w["alive"] == true && w["leases"].as_u64().unwrap_or(0) > 0)
            .cloned()
            .collect()
    };
    let busy = wait_for(
        "the allocator's workers to work",
        Duration::from_secs(120),
        || {
            let w = workers();
            (w.len() >= 2).then_some(w)
        },
    );
    // scancel of a whole array: its workers drain, their attempts end preempted.
    let array = busy[0]["registration"]["slurm"]["array_job_id"]
        .as_str()
        .unwrap()
        .to_string();
    sh("scancel", &[&array]);
    wait_for(
        "the cancelled array's workers to hand their jobs back",
        Duration::from_secs(60),
        || (status_with(&url, tok)["preemptions"].as_u64().unwrap() >= 1).then_some(()),
    );
    // The allocator dies without a word, and so does the coordinator, which comes back on
    // the same database and address.
    drop(first);
    coord.kill9();
    let addr = coord.addr.clone();
    std::thread::sleep(Duration::from_secs(2));
    coord = Coordinator::start_on(&db, &addr, &coord_flags);
    // Another allocator is refused while the killed one's claim is fresh …
    let refused = Command::new(bin("coordctl"))
        .args([
            "alloc",
            "--coordinator",
            &url,
            "--token-file",
            tok,
            "--poll-interval",
            POLL,
            "--script",
            workers_script().to_str().unwrap(),
        ])
        .env("PATH", &path)
        .output()
        .unwrap();
    let why = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && why.contains("another coordctl alloc"),
        "a second allocator is refused by name: {why}"
    );
    // … and one that takes over adopts the open arrays and finishes the campaign.
    let second = start_alloc(
        &url,
        tok,
        &s.0,
        &path,
        &["--time", "10", "--take-over", "--exit-when-done"],
    );
    let (sum2, err2) = finish(second, Duration::from_secs(300));
    eprintln!("second allocator: {sum2}");
    assert!(
        sum2["adopted"].as_u64().unwrap() >= 1,
        "the restarted allocator adopted the open arrays: {sum2}\n{err2}"
    );
    assert_eq!(sum2["ended"], "done");
    let st = status_with(&url, tok);
    assert_eq!(
        (
            st["jobs"]["pending"].as_u64(),
            st["jobs"]["leased"].as_u64(),
            st["jobs"]["failed"].as_u64()
        ),
        (Some(0), Some(0), Some(0)),
        "{st}"
    );
    assert_eq!(
        st["attempts"], 0,
        "neither the scancel nor the kills charged an attempt: {st}"
    );
    let ended = |st: &serde_json::Value, r: &str| {
        st["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["reason"] == r)
            .map(|c| c["attempts"].as_u64().unwrap())
            .unwrap_or(0)
    };
    assert!(
        ended(&st, "preempted") >= 1,
        "scancel of the array is a preemption: {st}"
    );

    // A job longer than its allocation: the worker stops itself before SLURM's limit
    // (timeout), and the allocator's next array resumes it from its checkpoint. The
    // ten-minute arrays' workers leave once idle; until they have, one of them could take
    // the long job and finish it within its own time.
    wait_for_no_tasks();
    let long = s.write("long.toml", &long_campaign());
    coordctl_ok(&[
        "submit",
        long.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);
    // Two-minute allocations: the script gives the worker max(time left − 150 s, 30 s) =
    // 30 s. SLURM's own warning is asked 10 s before the end (the script's 120 s would
    // come at once), and SLURM may send it up to 60 s early: still after 30 s.
    let third = start_alloc(
        &url,
        tok,
        &s.0,
        &path,
        &[
            "--time",
            "2",
            "--exit-when-done",
            "--sbatch-arg=--signal=B:TERM@10",
        ],
    );
    let (sum3, err3) = finish(third, Duration::from_secs(300));
    eprintln!("third allocator: {sum3}");
    assert!(
        sum3["submitted"].as_u64().unwrap() >= 2,
        "a second array for the timed-out job: {sum3}\n{err3}"
    );
    let st = status_with(&url, tok);
    assert!(
        ended(&st, "timeout") >= 1,
        "the time limit ended an attempt as timeout: {st}"
    );
    assert_eq!(
        (st["jobs"]["failed"].as_u64(), st["attempts"].as_u64()),
        (Some(0), Some(0)),
        "{st}"
    );
    let logs: String = std::fs::read_dir(&s.0)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("goodbody-worker-")
        })
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        logs.contains("resuming job from checkpoint"),
        "the timed-out job resumed from its checkpoint:\n{logs}"
    );

    // Queued tasks no longer needed are cancelled: an array that cannot start for an
    // hour (`--begin`) waits while a worker started by hand does the work; once the
    // backlog is gone the allocator cancels the array's queued tasks and leaves.
    wait_for_no_tasks();
    let quick = s.write(
        "quick.toml",
        "name = \"alloc-noop\"\n[noop]\ncount = 6\nmillis = 500\n",
    );
    coordctl_ok(&[
        "submit",
        quick.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);
    let fourth = start_alloc(
        &url,
        tok,
        &s.0,
        &path,
        &["--exit-when-done", "--sbatch-arg=--begin=now+3600"],
    );
    wait_for(
        "an array waiting for its begin time",
        Duration::from_secs(30),
        || (!our_tasks().is_empty()).then_some(()),
    );
    // Its build forced, the worker by hand skips the second a worker spends timing the
    // kernel's builds: it must take the backlog before the allocator's next poll.
    let widest = goodbody_common::kernel::Isa::detect().name();
    let mut by_hand = worker(
        &url,
        &["--token-file", tok, "--exit-when-idle", "--isa", widest],
    );
    let (sum4, err4) = finish(fourth, Duration::from_secs(60));
    let _ = wait_exit(&mut by_hand, Duration::from_secs(30));
    eprintln!("fourth allocator: {sum4}");
    assert_eq!(
        (sum4["submitted"].as_u64(), sum4["cancelled_tasks"].as_u64()),
        (Some(1), Some(2)),
        "{sum4}\n{err4}"
    );
    assert!(
        err4.contains("waiting: BeginTime") || err4.contains("BeginTime"),
        "the pending reason is reported:\n{err4}"
    );
    assert!(
        our_tasks().is_empty(),
        "no task of ours is left in the queue"
    );

    stop.store(true, Ordering::Relaxed);
    let tasks_seen = sampler.join().unwrap();
    let elapsed = started.elapsed();
    let metrics = metrics(&metrics_addr, Some("alloc-test-token-0a1b2c3d4e5f"));
    drop(coord);

    // No array was submitted twice, and every one was recorded: the sbatch calls are the
    // database's allocations, each with its own SLURM id, and our workers never
    // outnumbered --max-workers.
    let rows = rt().block_on(async {
        let store = goodbody_coordinator::store::Store::open_existing(&db)
            .await
            .unwrap();
        let rows = store.allocations(1000).await.unwrap();
        store.close().await;
        rows
    });
    let sbatch = allocator_calls(&log, "sbatch");
    let squeue = allocator_calls(&log, "squeue");
    let scancel = allocator_calls(&log, "scancel");
    let ids: BTreeSet<&str> = rows.iter().map(|a| a.slurm_job_id.as_str()).collect();
    eprintln!(
        "allocations: {:?}",
        rows.iter()
            .map(|a| format!(
                "{} {} {}x{} {}",
                a.name, a.slurm_job_id, a.tasks, a.cpus_per_task, a.state
            ))
            .collect::<Vec<_>>()
    );
    assert_eq!(
        sbatch,
        rows.len(),
        "every sbatch is one recorded allocation"
    );
    assert_eq!(
        ids.len(),
        rows.len(),
        "each allocation is its own SLURM array"
    );
    assert!(
        rows.iter()
            .all(|a| !a.state.is_open() && !a.state.is_failure()),
        "every allocation ended or was cancelled: {rows:?}"
    );
    assert_eq!(
        rows.iter()
            .filter(|a| a.state == goodbody_coordinator::records::AllocationState::Cancelled)
            .count(),
        1,
        "{rows:?}"
    );
    let most = most.load(Ordering::Relaxed) as usize;
    assert!(
        most <= MAX_WORKERS,
        "at most --max-workers tasks queued or running at once, saw {most}"
    );
    let tasks: u32 = rows.iter().map(|a| a.tasks).sum();
    assert!(
        tasks_seen.len() <= tasks as usize,
        "only recorded tasks ran: {tasks_seen:?}"
    );
    // Call counts: one squeue and at most one sbatch and one scancel per tick of each
    // allocator (four allocators ran, each ticking every 2 s), and the coordinator's
    // poller at most one scontrol or sacct per 2 s.
    let ticks = elapsed.as_secs() / 2 + 4;
    let (sacct, scontrol) = (
        counter(&metrics, "goodbody_slurm_calls_total{command=\"sacct\"}"),
        counter(&metrics, "goodbody_slurm_calls_total{command=\"scontrol\"}"),
    );
    eprintln!(
        "SLURM calls in {elapsed:?}: sbatch {sbatch}, squeue {squeue}, scancel {scancel} (allocators); scontrol {scontrol}, sacct {sacct} (the restarted coordinator's poller); limit per command {ticks}"
    );
    let summed = |k: &str| {
        [&sum2, &sum3, &sum4]
            .iter()
            .map(|s| s["calls"][k].as_u64().unwrap())
            .sum::<u64>()
    };
    assert!(
        summed("sbatch") as usize <= sbatch
            && summed("squeue") as usize <= squeue
            && summed("scancel") as usize <= scancel,
        "the allocators count what they call"
    );
    assert!(scancel >= 1, "the queued tasks were cancelled by scancel");
    assert!(
        sbatch as u64 <= ticks && squeue as u64 <= ticks && scancel as u64 <= ticks,
        "within one call per tick"
    );
    assert!(sacct + scontrol <= elapsed.as_secs() / 2 + 1);
    assert!(
        sbatch >= 3,
        "arrays were submitted by the allocator alone (no manual sbatch): {sbatch}"
    );

    // The results are those of a local run of the same campaigns.
    assert_eq!(
        export_all(&db),
        reference_export_many(&[&campaign, &long], &s),
        "results equal a local coordctl run"
    );
}

/// The export of local `coordctl run`s of several campaigns into one database.
fn reference_export_many(campaigns: &[&Path], s: &Scratch) -> String {
    let out = s.path("reference");
    for c in campaigns {
        coordctl_ok(&[
            "run",
            c.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--workers",
            "2",
            "--quiet",
        ]);
    }
    export_all(&out.join("campaign.db"))
}
