//! A campaign run by real worker processes against a real coordinator, disturbed the
//! ways a cluster disturbs it: SIGKILLed workers, a SIGKILLed coordinator, SIGTERM
//! preemption. Every run must export exactly what an undisturbed `coordctl run` does.

use std::path::PathBuf;
use std::time::Duration;

use goodbody_tests::*;

fn done(url: &str) -> Option<serde_json::Value> {
    let s = status(url);
    let j = &s["jobs"];
    (j["pending"] == 0 && j["leased"] == 0).then_some(s)
}

#[test]
fn three_workers_complete_a_campaign_and_match_coordctl_run() {
    let s = Scratch::new("three-workers");
    let campaign = s.write("small.toml", SMALL_CAMPAIGN);
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    let out = coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
        "--json",
    ]);
    let sub: serde_json::Value = serde_json::from_str(&out).unwrap();
    let total: u64 = sub["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["total"].as_u64().unwrap())
        .sum();
    // Submitting again is a no-op.
    let again: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
        "--json",
    ]))
    .unwrap();
    assert!(again["phases"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["added"] == 0));
    // One worker on the builds it measured fastest, two on builds forced: every build
    // gives the same bits, so the export is the same whichever ran which job.
    let mut workers: Vec<_> = [&[][..], &["--isa", "baseline"], &["--isa", "avx2"]]
        .iter()
        .map(|isa| {
            let avx2 = goodbody_common::kernel::Isa::Avx2.available();
            let isa = if isa.contains(&"avx2") && !avx2 {
                &[][..]
            } else {
                isa
            };
            worker(&coord.url(), &[&["--exit-when-idle"][..], isa].concat())
        })
        .collect();
    for w in workers.iter_mut() {
        assert!(
            wait_exit(w, Duration::from_secs(120)).success(),
            "workers exit 0 when idle"
        );
    }
    let st = done(&coord.url()).expect("all jobs finished");
    assert_eq!(st["jobs"]["done"].as_u64().unwrap(), total);
    assert_eq!(st["jobs"]["failed"], 0);
    let export = export_all(&db);
    assert_eq!(
        export,
        reference_export(&campaign, &s),
        "three workers and coordctl run export the same results"
    );
}

#[test]
fn a_sigkilled_worker_loses_its_lease_and_the_job_reruns_once() {
    let s = Scratch::new("kill-worker");
    let campaign = s.write(
        "c.toml",
        "name = \"kw\"\n[noop]\ncount = 3\nmillis = 2500\n[jobs]\nmax_attempts = 3\n",
    );
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    let mut victim = worker(&coord.url(), &[]);
    wait_for(
        "the victim to hold a lease",
        Duration::from_secs(20),
        || (status(&coord.url())["jobs"]["leased"] == 1).then_some(()),
    );
    // Long enough for a heartbeat or two: that work is lost with the worker.
    std::thread::sleep(Duration::from_millis(1500));
    let _ = victim.kill(); // SIGKILL mid-job
    let _ = victim.wait();
    let mut rescuer = worker(&coord.url(), &["--exit-when-idle"]);
    assert!(wait_exit(&mut rescuer, Duration::from_secs(60)).success());
    let st = done(&coord.url()).expect("finished");
    assert_eq!(st["jobs"]["done"], 3);
    assert_eq!(
        st["expirations"], 1,
        "exactly one lease expired: the killed worker's"
    );
    assert_eq!(st["attempts"], 0, "a lost lease is not an error attempt");
    let wasted = st["wasted_cpu_seconds"].as_f64().unwrap();
    assert!(
        wasted > 0.3 && wasted < 3.0,
        "the work lost with the lease is accounted: {wasted} s"
    );
    let csv = coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "sweep",
        "--out",
        "-",
    ]);
    assert_eq!(csv.lines().count(), 1, "noop jobs export no sweep rows");
    let store_rows = wait_for("export", Duration::from_secs(5), || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let st = goodbody_coordinator::store::Store::open_existing(&db)
                .await
                .ok()?;
            st.export(None).await.ok()
        })
    });
    let mut ids: Vec<u64> = store_rows.iter().map(|r| r.job_id.get()).collect();
    ids.dedup();
    assert_eq!(ids.len(), 3, "one result per job, none duplicated");
}

/// The small campaign submitted to a new coordinator on `c.db`, `workers` workers that
/// exit when idle at work on it, once `done` of its jobs are done: the campaign file, the
/// database, the coordinator and the workers.
fn small_campaign_under_way(
    s: &Scratch,
    workers: usize,
    done: u64,
) -> (PathBuf, PathBuf, Coordinator, Vec<std::process::Child>) {
    let campaign = s.write("small.toml", SMALL_CAMPAIGN);
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    let url = coord.url();
    let workers: Vec<_> = (0..workers)
        .map(|_| worker(&url, &["--exit-when-idle"]))
        .collect();
    wait_for("some results", Duration::from_secs(60), || {
        (status(&url)["jobs"]["done"].as_u64().unwrap() >= done).then_some(())
    });
    (campaign, db, coord, workers)
}

#[test]
fn a_sigkilled_coordinator_restarts_on_its_database_and_loses_nothing() {
    let s = Scratch::new("kill-coordinator");
    let (campaign, db, mut coord, mut workers) = small_campaign_under_way(&s, 2, 3);
    let addr = coord.addr.clone();
    coord.kill9();
    std::thread::sleep(Duration::from_millis(1500));
    // Same address, so the workers re-attach by themselves.
    let coord = Coordinator::start_on(&db, &addr, &[]);
    for w in workers.iter_mut() {
        assert!(wait_exit(w, Duration::from_secs(120)).success());
    }
    let st = done(&coord.url()).expect("finished after the restart");
    assert_eq!(st["jobs"]["failed"], 0);
    drop(coord);
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "no lost, duplicated or different results"
    );
}

#[test]
fn a_worker_whose_registration_the_database_lost_registers_again() {
    // A coordinator restored from a copy that lost a registration can give its id to a
    // later one (whose answer may never have reached its worker): the worker is then
    // refused as holding another registration's secret, and must register again rather
    // than retry for ever.
    let s = Scratch::new("lost-registration");
    let (campaign, db, mut coord, mut workers) = small_campaign_under_way(&s, 1, 1);
    let mut w = workers.pop().unwrap();
    let addr = coord.addr.clone();
    coord.kill9();
    let changed = rt().block_on(async {
        use sqlx::Connection;
        let opts = sqlx::sqlite::SqliteConnectOptions::new().filename(&db);
        let mut c = sqlx::sqlite::SqliteConnection::connect_with(&opts)
            .await
            .unwrap();
        let r = sqlx::query("UPDATE workers SET secret_sha256 = printf('%064d', 0)")
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
        r.rows_affected()
    });
    assert_eq!(changed, 1);
    let coord = Coordinator::start_on(&db, &addr, &[]);
    assert!(wait_exit(&mut w, Duration::from_secs(120)).success());
    let mut log = String::new();
    std::io::Read::read_to_string(w.stderr.as_mut().unwrap(), &mut log).unwrap();
    assert!(log.contains("registering again"), "{log}");
    let st = done(&coord.url()).expect("finished by the worker registered again");
    assert_eq!(st["jobs"]["failed"], 0);
    drop(coord);
    assert_eq!(
        export_all(&db).lines().count(),
        reference_export(&campaign, &s).lines().count()
    );
}

#[test]
fn sigterm_checkpoints_releases_and_the_job_resumes_bit_identically() {
    let s = Scratch::new("sigterm");
    // About 12 s of work: SIGTERM comes 2.5 s after its lease.
    let campaign = s.write("long.toml", &long_training("long", 12.0));
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    let mut first = worker(&coord.url(), &[]);
    wait_for("the job to be leased", Duration::from_secs(20), || {
        (status(&coord.url())["jobs"]["leased"] == 1).then_some(())
    });
    std::thread::sleep(Duration::from_millis(2500));
    let t = std::time::Instant::now();
    signal(&first, libc::SIGTERM);
    let code = wait_exit(&mut first, Duration::from_secs(30));
    assert!(code.success(), "SIGTERM: exit 0, got {code:?}");
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "prompt exit after SIGTERM: {:?}",
        t.elapsed()
    );
    let st = status(&coord.url());
    assert_eq!(st["jobs"]["pending"], 1, "the job went back to pending");
    assert_eq!(st["preemptions"], 1);
    assert_eq!(st["attempts"], 0, "preemption charges no attempt");
    let mut second = worker(&coord.url(), &["--exit-when-idle"]);
    assert!(wait_exit(&mut second, Duration::from_secs(120)).success());
    let mut log = String::new();
    std::io::Read::read_to_string(second.stderr.as_mut().unwrap(), &mut log).unwrap();
    assert!(
        log.contains("resuming job from checkpoint"),
        "the second worker resumed from the checkpoint:\n{log}"
    );
    assert_eq!(done(&coord.url()).unwrap()["jobs"]["done"], 1);
    drop(coord);
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "bit-identical to an uninterrupted run"
    );
}

#[test]
fn a_cohort_preempted_mid_run_hands_back_every_job_and_each_resumes_bit_identically() {
    let s = Scratch::new("cohort");
    // Four runs of one body, about 3 s of work each alone: one thread holds all four and
    // scores their candidates together.
    let text = long_training("cohort", 3.0).replace("seeds = [1]", "seeds = [1, 2, 3, 4]");
    let campaign = s.write("cohort.toml", &text);
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    let url = coord.url();
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    // (The harness's workers run one thread and checkpoint every second.)
    let mut first = worker(&url, &["--cohort", "4"]);
    wait_for(
        "the cohort to lease all four",
        Duration::from_secs(20),
        || (status(&url)["jobs"]["leased"] == 4).then_some(()),
    );
    std::thread::sleep(Duration::from_millis(2500));
    signal(&first, libc::SIGTERM);
    let code = wait_exit(&mut first, Duration::from_secs(30));
    assert!(code.success(), "SIGTERM: exit 0, got {code:?}");
    let st = status(&url);
    assert_eq!(
        (
            st["jobs"]["pending"].as_u64(),
            st["preemptions"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(4), Some(4), Some(0)),
        "every job of the cohort went back, preempted, no attempt charged: {st}"
    );
    // Resumed by a worker that runs them two by two on its two threads.
    let mut second = worker(&url, &["--exit-when-idle", "--cohort", "2"]);
    assert!(wait_exit(&mut second, Duration::from_secs(120)).success());
    let mut log = String::new();
    std::io::Read::read_to_string(second.stderr.as_mut().unwrap(), &mut log).unwrap();
    assert_eq!(
        log.matches("resuming job from checkpoint").count(),
        4,
        "each job resumed from its own checkpoint:\n{log}"
    );
    let st = done(&url).unwrap();
    assert_eq!(st["jobs"]["done"], 4);
    assert!(
        st["cpu_seconds"].as_f64().unwrap() > 1.0,
        "the cohort's CPU time is shared out among its jobs: {st}"
    );
    drop(coord);
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "bit-identical to runs one at a time, uninterrupted"
    );
}

#[test]
fn coordctl_run_is_interrupted_by_ctrl_c_and_resumes_without_redoing_finished_jobs() {
    let s = Scratch::new("resume-run");
    let campaign = s.write("small.toml", SMALL_CAMPAIGN);
    let out = s.path("run");
    let db = out.join("campaign.db");
    let mut run = std::process::Command::new(bin("coordctl"))
        .args([
            "run",
            campaign.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--workers",
            "2",
            "--quiet",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .unwrap();
    let results = |db: &std::path::Path| -> Vec<(u64, String)> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            match goodbody_coordinator::store::Store::open_existing(db).await {
                Ok(st) => st
                    .export(None)
                    .await
                    .map(|v| {
                        v.into_iter()
                            .map(|r| (r.job_id.get(), r.result_json))
                            .collect()
                    })
                    .unwrap_or_default(),
                Err(_) => Vec::new(),
            }
        })
    };
    wait_for("some finished jobs", Duration::from_secs(60), || {
        let r = results(&db);
        (r.len() >= 4).then_some(())
    });
    signal(&run, libc::SIGINT);
    let code = wait_exit(&mut run, Duration::from_secs(30));
    assert_eq!(code.code(), Some(130), "Ctrl-C ends coordctl run with 130");
    let finished = results(&db);
    assert!(!finished.is_empty());
    let total_jobs = 5 + 3 * 2 * 3 + 2 + 6;
    assert!(finished.len() < total_jobs, "interrupted before the end");
    let mut text = String::new();
    std::io::Read::read_to_string(run.stdout.as_mut().unwrap(), &mut text).unwrap();
    assert!(
        text.contains("run the same command again to resume"),
        "{text}"
    );
    let again = coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    assert!(
        again.contains("(0 new)") && again.contains("finished"),
        "{again}"
    );
    let after = results(&db);
    assert_eq!(after.len(), total_jobs);
    for (id, json) in &finished {
        let kept = after
            .iter()
            .find(|(j, _)| j == id)
            .expect("finished job still there");
        assert_eq!(&kept.1, json, "job {id} was not redone");
    }
    assert_eq!(export_all(&db), reference_export(&campaign, &s));
}

/// A `ResultsSince` with a wait (a follower's long poll, as Python's stream makes it) on
/// a real coordinator process: with nothing stored it waits its time out and answers
/// empty; waiting when a worker stores the first result, it answers with that result
/// (on a timeout it would answer empty: it reads again only when told of a commit); and
/// a coordinator told to stop (SIGTERM) answers a waiting one at once and exits, rather
/// than hold its shutdown up for the rest of the wait.
#[test]
fn a_waiting_results_since_answers_at_the_first_result_and_at_shutdown() {
    use goodbody_proto::v1 as pb;
    use goodbody_proto::v1::admin_client::AdminClient;
    use std::time::Instant;

    let s = Scratch::new("follow");
    let mut coord = Coordinator::start(&s.path("c.db"), &[]);
    let url = coord.url();
    let campaign = s.write(
        "c.toml",
        "name = \"follow\"\n[noop]\ncount = 2\nmillis = 10\n",
    );
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let ask = |after, wait_ms| pb::ResultsSinceRequest {
        after,
        limit: 0,
        wait_ms,
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut a = AdminClient::connect(url.clone()).await.unwrap();
        let t = Instant::now();
        let empty = a.results_since(ask(0, 300)).await.unwrap().into_inner();
        assert!(empty.rows.is_empty());
        assert!(t.elapsed() >= Duration::from_millis(300), "it waited");

        let mut b = a.clone();
        let waiting = tokio::spawn(async move { b.results_since(ask(0, 10_000)).await });
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut w = KillOnDrop(worker(&url, &["--exit-when-idle"]));
        let first = waiting.await.unwrap().unwrap().into_inner().rows;
        assert!(
            !first.is_empty(),
            "the wait ended with the result a worker stored"
        );
        assert!(first.iter().all(|r| r.stored_order > 0));
        assert!(w.0.wait().unwrap().success());
        let all = a.results_since(ask(0, 0)).await.unwrap().into_inner().rows;
        assert_eq!(all.len(), 2);
        let last = all.last().unwrap().stored_order;

        let mut b = a.clone();
        let waiting = tokio::spawn(async move {
            let t = Instant::now();
            (b.results_since(ask(last, 10_000)).await, t.elapsed())
        });
        tokio::time::sleep(Duration::from_millis(300)).await;
        let pid = coord.child.id() as i32;
        // SAFETY: a signal to the child this test started and has not reaped.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
        let (answer, took) = waiting.await.unwrap();
        assert!(answer.unwrap().into_inner().rows.is_empty());
        assert!(
            took < Duration::from_secs(9),
            "the shutdown answered the wait ({took:?} of 10 s)"
        );
        let code = wait_for("the coordinator to exit", Duration::from_secs(9), || {
            coord.child.try_wait().unwrap()
        });
        assert!(code.success(), "the coordinator exited cleanly: {code:?}");
    });
}
