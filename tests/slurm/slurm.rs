//! goodbody on a real single-node SLURM cluster: array-job workers, SIGTERM
//! preemption with `scancel --signal=TERM --full`, `scontrol requeue`, a SIGKILLed worker
//! whose lost attempt the coordinator asks SLURM about, a worker killed by the memory
//! cgroup (its job ends `oom`), and a result identical to a local `coordctl run`.
//!
//! The cluster and when the test runs: `slurm_cluster.rs`.

use std::time::Duration;

use goodbody_tests::slurm_cluster::{counter, metrics, sh, workers_script, Cluster};
use goodbody_tests::*;

const CAMPAIGN: &str = r#"
name = "slurm"
seed = 5
[sim]
steps = 3000
[training]
methods = ["random_search"]
seeds = 8
sensor_points = 3
designs = [40]
# Jobs of several seconds each with the fast kernel (about 7 s, scoring 16 candidates per
# batch), so a preemption finds one running.
max_steps = 75000
[sweep]
sensor_points = 3
weight_points = 5
designs = [8, 78]
"#;

#[test]
fn slurm_array_workers_survive_preemption_and_requeue() {
    if !slurm_cluster::wanted("SLURM test") {
        return;
    }
    let _cluster = Cluster::up();
    let s = Scratch::new("slurm");
    std::fs::set_permissions(&s.0, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let token = s.write_secret("token", "slurm-test-token-0a1b2c3d4e5f\n");
    let db = s.path("c.db");
    // A free port for the metrics (the poller's SLURM call counts are read there).
    let metrics_addr = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    let coord = Coordinator::start(
        &db,
        &[
            "--token-file",
            token.to_str().unwrap(),
            "--lease-ttl",
            "5s",
            "--slurm-poll-interval",
            "2s",
            "--metrics-listen",
            &metrics_addr,
        ],
    );
    let started = std::time::Instant::now();
    let url = coord.url();
    let tok = token.to_str().unwrap();
    let campaign = s.write("slurm.toml", CAMPAIGN);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);

    let script = workers_script();
    let export = format!(
        "ALL,GOODBODY_COORDINATOR={url},GOODBODY_TOKEN_FILE={tok},GOODBODY_WORKER={}",
        bin("worker").display()
    );
    let out_pattern = s.path("worker-%A_%a.out");
    let array = sh(
        "sbatch",
        &[
            "--parsable",
            "--array=0-1",
            "--time=10",
            "--output",
            out_pattern.to_str().unwrap(),
            "--chdir",
            s.0.to_str().unwrap(),
            "--export",
            &export,
            script.to_str().unwrap(),
        ],
    )
    .trim()
    .to_string();
    let workers = |min_restart: u64| -> Vec<serde_json::Value> {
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
            .filter(|w| {
                w["alive"] == true
                    && w["registration"]["slurm"]["restart_count"]
                        .as_u64()
                        .unwrap_or(0)
                        >= min_restart
            })
            .cloned()
            .collect()
    };
    wait_for("both array tasks working", Duration::from_secs(120), || {
        let w = workers(0);
        (w.len() >= 2 && w.iter().all(|w| w["leases"].as_u64().unwrap_or(0) > 0)).then_some(())
    });
    // Task 0's worker dies without a word (SIGKILL): its lease is lost, and the
    // coordinator asks SLURM what became of the job.
    std::thread::sleep(Duration::from_secs(2));
    let victim = workers(0)
        .into_iter()
        .find(|w| w["registration"]["slurm"]["array_task_id"] == "0")
        .expect("task 0's worker");
    let pid = victim["registration"]["pid"].as_i64().unwrap() as i32;
    // SAFETY: kill has no memory-safety preconditions; pid is the worker's.
    assert_eq!(
        unsafe { libc::kill(pid, libc::SIGKILL) },
        0,
        "kill -9 task 0's worker ({pid})"
    );
    // Preempt task 1 the way SLURM does, then requeue it.
    let task = format!("{array}_1");
    sh("scancel", &["--signal=TERM", "--full", &task]);
    let st = |k: &str| status_with(&url, tok)[k].as_u64().unwrap();
    wait_for(
        "the preempted worker to release its job",
        Duration::from_secs(30),
        || (st("preemptions") >= 1).then_some(()),
    );
    wait_for("task 1 to end", Duration::from_secs(30), || {
        sh("squeue", &["-h", "-j", &task])
            .trim()
            .is_empty()
            .then_some(())
    });
    sh("scontrol", &["requeue", &task]);
    wait_for(
        "the requeued task to work again",
        Duration::from_secs(120),
        || (!workers(1).is_empty()).then_some(()),
    );
    wait_for("the campaign to finish", Duration::from_secs(300), || {
        let s = status_with(&url, tok);
        (s["jobs"]["pending"] == 0 && s["jobs"]["leased"] == 0).then_some(())
    });
    wait_for("the array to end", Duration::from_secs(60), || {
        sh("squeue", &["-h", "-j", &array])
            .trim()
            .is_empty()
            .then_some(())
    });

    let s2 = status_with(&url, tok);
    assert_eq!(s2["jobs"]["failed"], 0, "no job failed");
    assert_eq!(
        s2["attempts"], 0,
        "neither preemption nor the lost lease charged an attempt"
    );
    assert!(s2["preemptions"].as_u64().unwrap() >= 1);
    let ended = |r: &str| {
        s2["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["reason"] == r)
            .unwrap()["attempts"]
            .as_u64()
            .unwrap()
    };
    assert!(
        ended("preempted") >= 1,
        "the scancel'd worker's drain is a preemption: {s2}"
    );
    // The killed worker's attempt ended lost; SLURM, asked, may say why (a SIGKILLed batch
    // step is FAILED, which says nothing more, so it stays lost).
    let refined =
        ended("lost") + ended("preempted") + ended("node_fail") + ended("oom") + ended("timeout");
    assert!(
        refined >= 2,
        "the drain and the lost lease each ended an attempt: {s2}"
    );
    eprintln!("attempts ended: {}", s2["reasons"]);
    // One rate-limited poller: sacct tried once (no accounting here), then scontrol at
    // most once per interval — never once per job.
    let metrics = metrics(&metrics_addr, Some("slurm-test-token-0a1b2c3d4e5f"));
    let calls = |command: &str| {
        counter(
            &metrics,
            &format!("goodbody_slurm_calls_total{{command=\"{command}\"}}"),
        )
    };
    let (sacct, scontrol) = (calls("sacct"), calls("scontrol"));
    let allowed = started.elapsed().as_secs() / 2 + 1;
    eprintln!(
        "SLURM calls: sacct {sacct}, scontrol {scontrol} in {:?} (at most {allowed})",
        started.elapsed()
    );
    assert!(
        sacct <= 1 && scontrol >= 1 && sacct + scontrol <= allowed,
        "sacct {sacct}, scontrol {scontrol}, allowed {allowed}"
    );
    let logs: String = std::fs::read_dir(&s.0)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("worker-"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        logs.contains("resuming job from checkpoint"),
        "the preempted job resumed from its checkpoint:\n{logs}"
    );
    assert!(
        logs.contains("restart 1"),
        "the requeued task ran again with SLURM_RESTART_COUNT=1:\n{logs}"
    );
    let prov = coordctl_ok(&[
        "export",
        "--coordinator",
        &url,
        "--token-file",
        tok,
        "--what",
        "training",
        "--out",
        "-",
    ]);
    let header: Vec<&str> = prov.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "slurm_restart_count")
        .unwrap();
    let job_col = header
        .iter()
        .position(|h| *h == "slurm_array_job_id")
        .unwrap();
    assert!(
        prov.lines()
            .skip(1)
            .all(|l| l.split(',').nth(job_col) == Some(array.as_str())),
        "SLURM ids are recorded:\n{prov}"
    );
    assert!(
        prov.lines()
            .skip(1)
            .any(|l| l.split(',').nth(col) == Some("1")),
        "SLURM_RESTART_COUNT appears in provenance:\n{prov}"
    );
    // A job that outgrows its worker's memory: the memory cgroup kills the worker, the
    // lease is lost, SLURM says OUT_OF_MEMORY, and with max_oom = 1 the job is quarantined
    // as oom (the campaign's other jobs are done and charged nothing).
    let hog = s.write(
        "oom.toml",
        "name = \"oom\"\n[noop]\ncount = 1\nmillis = 60000\nalloc_mb = 600\n[jobs]\nmax_oom = 1\n",
    );
    coordctl_ok(&[
        "submit",
        hog.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);
    let oom_job = sh(
        "sbatch",
        &[
            "--parsable",
            "--array=0",
            "--mem=150M",
            "--cpus-per-task=1",
            "--time=5",
            "--output",
            s.path("oom-%j.out").to_str().unwrap(),
            "--chdir",
            s.0.to_str().unwrap(),
            "--export",
            &export,
            script.to_str().unwrap(),
        ],
    )
    .trim()
    .to_string();
    let history = || -> serde_json::Value {
        let st = status_with(&url, tok);
        let id = st["jobs"]["pending"].as_u64().unwrap()
            + st["jobs"]["leased"].as_u64().unwrap()
            + st["jobs"]["done"].as_u64().unwrap()
            + st["jobs"]["failed"].as_u64().unwrap();
        serde_json::from_str(&coordctl_ok(&[
            "jobs",
            "show",
            &id.to_string(),
            "--coordinator",
            &url,
            "--token-file",
            tok,
            "--json",
        ]))
        .unwrap()
    };
    let h = wait_for(
        "the memory hog to be quarantined as oom",
        Duration::from_secs(120),
        || {
            let h = history();
            (h["state"] == "failed").then_some(h)
        },
    );
    let state = sh("scontrol", &["show", "job", &oom_job]);
    assert!(
        state.contains("JobState=OUT_OF_MEMORY"),
        "SLURM saw the OOM:\n{state}"
    );
    assert_eq!(
        (
            h["last_reason"].as_str(),
            h["history"][0]["reason"].as_str()
        ),
        (Some("oom"), Some("oom")),
        "{h}"
    );
    assert!(h["last_error"].as_str().unwrap().contains("max_oom"), "{h}");
    let s3 = status_with(&url, tok);
    assert_eq!(
        (s3["jobs"]["failed"].as_u64(), s3["attempts"].as_u64()),
        (Some(1), Some(0)),
        "only the hog failed, and an OOM charges no attempt: {s3}"
    );
    drop(coord);
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "results equal a local coordctl run"
    );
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
