//! The chaos test: 521 jobs (noop, sweep, training) run by 4 worker processes while a
//! seeded schedule SIGKILLs workers, SIGTERMs workers, SIGKILLs and restarts the
//! coordinator on the same database, and injects duplicate and stale completions.
//! Everything must be done exactly once, with the results of an undisturbed run.

use std::process::Child;
use std::time::{Duration, Instant};

use goodbody_common::rng::Rng;
use goodbody_proto::v1 as pb;
use goodbody_proto::v1::worker_client::WorkerClient;
use goodbody_tests::*;

const CAMPAIGN: &str = r#"
name = "chaos"
seed = 9
[sim]
steps = 1500
[sweep]
sensor_points = 3
weight_points = 5
[training]
methods = ["random_search", "de_rand_1_bin"]
seeds = 1
sensor_points = 3
designs = [0, 4, 8, 12, 13, 17, 21, 26, 30, 35, 40, 44, 48, 53, 57, 61, 66, 70, 74, 78]
max_steps = 6
[noop]
count = 454
# Long enough that work is still running when the schedule's later signals arrive.
millis = 150
[jobs]
max_attempts = 3
retry_backoff_ms = 100
"#;
// 81 designs in 27 sweep jobs (one per orbit of the two symmetries), 40 training runs,
// 454 noops.
const JOBS: u64 = 27 + 40 + 454;

#[derive(Default, Debug)]
struct Figures {
    worker_kills: u32,
    worker_terms: u32,
    coordinator_restarts: u32,
    duplicates_harmless: u32,
    stale_refused: u32,
}

/// A fake worker speaking raw RPCs: takes noop leases and sits on them, or completes
/// them twice.
struct Fake {
    url: String,
    withheld: Vec<(u64, u64, String)>,
}

impl Fake {
    fn poke(&mut self, rng: &mut Rng, figures: &mut Figures) {
        let url = self.url.clone();
        // Sit on the first few leases (any kind of job): they go stale once other workers
        // finish their jobs. Complete the later noop ones twice.
        let withhold = self.withheld.len() < 4 || rng.coin();
        let out = rt().block_on(async move {
            let mut c = WorkerClient::connect(url).await.ok()?;
            let w = c
                .register(pb::RegisterRequest {
                    protocol_version: goodbody_proto::PROTOCOL_VERSION,
                    host: "fake".into(),
                    pid: 1,
                    threads: 1,
                    ..Default::default()
                })
                .await
                .ok()?
                .into_inner();
            let (w, secret) = (w.worker_id, w.worker_secret);
            let leases = c
                .acquire(pb::AcquireRequest {
                    worker_id: w,
                    max_leases: 1,
                    remaining_seconds: 0,
                    worker_secret: secret.clone(),
                })
                .await
                .ok()?
                .into_inner()
                .leases;
            let lease = leases.first()?.clone();
            if withhold {
                return Some((w, secret, Some((lease.lease_id, false))));
            }
            if !lease.spec_json.contains("\"noop\"") {
                c.release(pb::ReleaseRequest {
                    worker_id: w,
                    lease_ids: vec![lease.lease_id],
                    reason: pb::ReleaseReason::Shutdown as i32,
                    worker_secret: secret.clone(),
                })
                .await
                .ok()?;
                return Some((w, secret, None));
            }
            let req = pb::CompleteRequest {
                worker_id: w,
                lease_id: lease.lease_id,
                result_json: serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap(),
                blob: vec![],
                provenance: None,
                worker_secret: secret.clone(),
            };
            let first = c.complete(req.clone()).await.ok()?.into_inner();
            let second = c.complete(req).await.ok()?.into_inner();
            assert!(
                !first.duplicate && second.duplicate,
                "the repeated completion is a harmless duplicate"
            );
            Some((w, secret, Some((lease.lease_id, true))))
        });
        match out {
            Some((_, _, Some((_, true)))) => figures.duplicates_harmless += 1,
            Some((w, secret, Some((lease, false)))) => self.withheld.push((lease, w, secret)),
            _ => {}
        }
    }

    /// Sends every withheld lease's result now that other workers have finished those jobs.
    fn send_stale(&self, figures: &mut Figures) {
        for (lease_id, worker_id, secret) in &self.withheld {
            let (lease_id, worker_id, secret) = (*lease_id, *worker_id, secret.clone());
            let url = self.url.clone();
            let code = rt().block_on(async move {
                let mut c = WorkerClient::connect(url).await.unwrap();
                let req = pb::CompleteRequest {
                    worker_id,
                    lease_id,
                    result_json: serde_json::to_string(&goodbody_common::job::JobOutput::Noop)
                        .unwrap(),
                    blob: vec![],
                    provenance: None,
                    worker_secret: secret,
                };
                c.complete(req).await.err().map(|e| e.code())
            });
            assert_eq!(
                code,
                Some(tonic::Code::FailedPrecondition),
                "a stale completion (lease {lease_id}) is refused"
            );
            figures.stale_refused += 1;
        }
    }
}

#[test]
fn chaos_loses_nothing_and_duplicates_nothing() {
    let s = Scratch::new("chaos");
    let campaign = s.write("chaos.toml", CAMPAIGN);
    let db = s.path("c.db");
    let mut coord = Coordinator::start(&db, &[]);
    let addr = coord.addr.clone();
    let url = coord.url();
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let mut workers: Vec<Child> = (0..4).map(|_| worker(&url, &[])).collect();
    let mut rng = Rng::seed(2026);
    let mut f = Figures::default();
    let mut fake = Fake {
        url: url.clone(),
        withheld: Vec::new(),
    };
    let start = Instant::now();
    let mut last_restart = Instant::now();
    while f.worker_kills < 20
        || f.coordinator_restarts < 3
        || f.worker_terms < 3
        || fake.withheld.len() < 4
    {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the schedule took too long: {f:?}"
        );
        std::thread::sleep(Duration::from_millis(150 + rng.below(350) as u64));
        if last_restart.elapsed() > Duration::from_secs(4) && f.coordinator_restarts < 3 {
            coord.kill9();
            std::thread::sleep(Duration::from_millis(200 + rng.below(800) as u64));
            coord = Coordinator::start_on(&db, &addr, &[]);
            f.coordinator_restarts += 1;
            last_restart = Instant::now();
            continue;
        }
        let i = rng.below(workers.len());
        match rng.below(20) {
            0..=10 => {
                let _ = workers[i].kill();
                let _ = workers[i].wait();
                workers[i] = worker(&url, &[]);
                f.worker_kills += 1;
            }
            11..=14 => {
                signal(&workers[i], libc::SIGTERM);
                let code = wait_exit(&mut workers[i], Duration::from_secs(25));
                assert!(code.success(), "SIGTERM: a worker exits 0 ({code:?})");
                workers[i] = worker(&url, &[]);
                f.worker_terms += 1;
            }
            _ => fake.poke(&mut rng, &mut f),
        }
    }
    wait_for("every job to finish", Duration::from_secs(180), || {
        let st = status(&url);
        (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(st)
    });
    fake.send_stale(&mut f);
    for w in workers.iter_mut() {
        signal(w, libc::SIGTERM);
        assert!(wait_exit(w, Duration::from_secs(25)).success());
    }
    let st = status(&url);
    println!(
        "chaos figures: {f:?}; preemptions {}, expired leases {}, error attempts {}",
        st["preemptions"], st["expirations"], st["attempts"]
    );
    assert_eq!(st["jobs"]["done"].as_u64(), Some(JOBS), "every job done");
    assert_eq!(st["jobs"]["failed"], 0);
    assert_eq!(
        st["attempts"], 0,
        "crashes and preemptions charge no error attempt"
    );
    assert!(
        f.stale_refused >= 4,
        "stale completions were injected and refused"
    );
    assert!(
        st["preemptions"].as_u64().unwrap() >= 1,
        "SIGTERMed workers' releases are counted as preemptions"
    );
    drop(coord);
    let rows = rt().block_on(async {
        let store = goodbody_coordinator::store::Store::open_existing(&db)
            .await
            .unwrap();
        let rows = store.export(None).await.unwrap();
        assert_eq!(
            store.integrity_check().await.unwrap(),
            "ok",
            "SQLite integrity_check"
        );
        rows
    });
    let mut ids: Vec<u64> = rows.iter().map(|r| r.job_id.get()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(
        (rows.len() as u64, ids.len() as u64),
        (JOBS, JOBS),
        "exactly one result per job: none lost, none duplicated"
    );
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "results identical to an undisturbed run"
    );
    println!(
        "chaos: {} worker SIGKILLs, {} worker SIGTERMs, {} coordinator restarts, {} stale results refused, {} duplicates harmless, 0 lost, 0 duplicated",
        f.worker_kills, f.worker_terms, f.coordinator_restarts, f.stale_refused, f.duplicates_harmless
    );
}
