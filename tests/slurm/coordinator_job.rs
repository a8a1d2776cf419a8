//! The coordinator as a real SLURM job that reaches its time limit (issue 30):
//! `deploy/slurm/coordinator.sbatch` with a one-minute limit and its warning signal early,
//! so that SLURM sends it SIGTERM while the campaign runs. The coordinator hands over
//! (answers in flight, flushes and releases its replica), the script requeues the job,
//! and each new run — with a local folder of its own, as on another node — restores the
//! database from the replica and carries on, the workers following the URL it publishes.
//! The campaign finishes with results equal to an undisturbed run.

use std::path::PathBuf;
use std::time::Duration;

use goodbody_tests::slurm_cluster::{coordinator_script, sh, Cluster};
use goodbody_tests::*;

#[test]
fn a_coordinator_job_at_its_time_limit_is_requeued_and_restores_from_its_replica() {
    if !slurm_cluster::wanted("SLURM coordinator test") {
        return;
    }
    let _cluster = Cluster::up();
    let s = Scratch::new("slurm-coordinator");
    std::fs::set_permissions(&s.0, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    // Long enough to outlive one run of the job: 40 no-op jobs of 3 s on two workers.
    let campaign_text = SMALL_CAMPAIGN.replace(
        "[noop]\ncount = 6\nmillis = 100",
        "[noop]\ncount = 40\nmillis = 3000",
    );
    let campaign = s.write("c.toml", &campaign_text);
    let reference = reference_export(&campaign, &s);
    let shared = s.path("shared");
    let local = s.path("local");
    let port = free_port().rsplit_once(':').unwrap().1.to_string();
    let export = format!(
        "ALL,GOODBODY_SHARED={},GOODBODY_LOCAL={},GOODBODY_PORT={port},GOODBODY_PUBLISH_HOST=127.0.0.1,GOODBODY_COORDINATOR_BIN={},GOODBODY_LOG=info",
        shared.display(),
        local.display(),
        bin("coordinator").display()
    );
    let out = s.path("coordinator-%j.out");
    let job = sh(
        "sbatch",
        &[
            "--parsable",
            "--time=1",
            "--signal=B:TERM@40",
            "--output",
            out.to_str().unwrap(),
            "--chdir",
            s.0.to_str().unwrap(),
            "--export",
            &export,
            coordinator_script().to_str().unwrap(),
        ],
    )
    .trim()
    .to_string();
    let url_file = shared.join("coordinator.url");
    let token = shared.join("token");
    wait_for(
        "the coordinator job's URL",
        Duration::from_secs(120),
        || url_file.exists().then_some(()),
    );
    let (file, tok) = (url_file.to_str().unwrap(), token.to_str().unwrap());
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator-file",
        file,
        "--token-file",
        tok,
    ]);
    let worker_logs: Vec<PathBuf> = (0..2).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<_> = worker_logs
        .iter()
        .map(|log| worker_following(&url_file, &["--token-file", tok, "--exit-when-idle"], log))
        .collect();
    for w in &mut workers {
        assert!(wait_exit(w, Duration::from_secs(600)).success());
    }
    // Stopped for good: no requeue after this signal.
    std::fs::write(shared.join("coordinator.stop"), "").unwrap();
    let status: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--coordinator-file",
        file,
        "--token-file",
        tok,
        "--json",
    ]))
    .unwrap();
    sh("scancel", &[&job]);
    wait_for("the coordinator job gone", Duration::from_secs(120), || {
        sh("squeue", &["-h", "-j", &job])
            .trim()
            .is_empty()
            .then_some(())
    });
    assert_eq!(status["jobs"]["pending"], 0, "{status}");
    assert_eq!(status["jobs"]["leased"], 0, "{status}");
    let log = std::fs::read_to_string(s.path(&format!("coordinator-{job}.out"))).unwrap();
    let handovers = log.matches("requeueing: the next run restores").count();
    eprintln!("FIGURES slurm coordinator: {handovers} handovers at the time limit");
    assert!(
        handovers >= 1,
        "the job reached its time limit and was requeued at least once:\n{log}"
    );
    assert!(
        log.contains("--restore --take-over"),
        "a requeued run restored from the replica:\n{log}"
    );
    // The last run's database is gone with its folder (the script removes it): the
    // replica is the campaign. Restore it once more, here, to compare.
    let db = s.path("final/c.db");
    let restored = std::process::Command::new(bin("coordinator"))
        .args(["--db", db.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .args([
            "--replica",
            shared.join("replica").to_str().unwrap(),
            "--restore",
        ])
        .args(["--token-file", tok])
        .env("GOODBODY_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut restored = restored;
    wait_for("the final restore", Duration::from_secs(60), || {
        db.exists().then_some(())
    });
    std::thread::sleep(Duration::from_secs(1));
    signal(&restored, libc::SIGTERM);
    assert!(wait_exit(&mut restored, Duration::from_secs(30)).success());
    assert_eq!(
        export_all(&db),
        reference,
        "results equal an undisturbed run's"
    );
}
