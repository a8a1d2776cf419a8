//! The store's lease rules against a real SQLite file, with time given explicitly.

use goodbody_coordinator::lease::LeasePolicy;
use goodbody_coordinator::records::{Provenance, WorkerRegistration};
use goodbody_coordinator::store::Store;

use goodbody_common::job::Phase;
use goodbody_test_support::{noop_campaign, rt, Scratch};

#[test]
fn no_lease_is_granted_for_jobs_longer_than_the_time_a_worker_has_left() {
    rt().block_on(async {
        let scratch = Scratch::new("store-remaining");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy::default();
        store.submit(&noop_campaign("r", 3), "", 0).await.unwrap();
        let w = store.register_worker(&WorkerRegistration { threads: 1, ..Default::default() }, 0).await.unwrap();
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let g = store.acquire(w, 1, 0, &policy, 1_000).await.unwrap();
        let prov = Provenance { wall_seconds: 100.0, ..Default::default() };
        store.complete(w, g[0].lease_id, Phase::Noop, &output, &[], &prov, 2_000).await.unwrap();
        // Noop jobs take 100 s on average: a worker with 50 s left gets none, with 500 s one.
        assert!(store.acquire(w, 1, 50, &policy, 3_000).await.unwrap().is_empty());
        assert_eq!(store.acquire(w, 1, 500, &policy, 3_000).await.unwrap().len(), 1);
        assert_eq!(store.acquire(w, 1, 0, &policy, 3_000).await.unwrap().len(), 1, "0 means no limit");
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}

#[test]
fn expiry_grace_release_and_fencing_through_the_store() {
    rt().block_on(async {
        let scratch = Scratch::new("store-leases");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy { ttl_ms: 1_000, restart_grace_ms: 5_000, max_lost_leases: 2 };
        store.submit(&noop_campaign("l", 1), "", 0).await.unwrap();
        let w = store.register_worker(&WorkerRegistration { threads: 1, ..Default::default() }, 0).await.unwrap();
        let a = store.acquire(w, 1, 0, &policy, 0).await.unwrap()[0].lease_id;
        // A heartbeat before expiry extends the lease; reaping before the new expiry does nothing.
        assert!(store.heartbeat(w, &[a], &policy, 900).await.unwrap()[0].valid);
        assert_eq!(store.reap(&policy, 1_500).await.unwrap(), 0);
        // A coordinator restart at 1,800 gives it until 6,800.
        store.grant_restart_grace(&policy, 1_800).await.unwrap();
        assert_eq!(store.reap(&policy, 6_000).await.unwrap(), 0);
        assert!(store.heartbeat(w, &[a], &policy, 6_500).await.unwrap()[0].valid);
        // Expired: reaped, and the lease is fenced from then on.
        assert_eq!(store.reap(&policy, 8_000).await.unwrap(), 1);
        assert!(!store.heartbeat(w, &[a], &policy, 8_001).await.unwrap()[0].valid);
        assert!(store.put_checkpoint(w, a, 1, b"x", 0.0, 8_001).await.is_err());
        // A second lost lease fails the job (max_lost_leases = 2).
        let b = store.acquire(w, 1, 0, &policy, 9_000).await.unwrap()[0].lease_id;
        assert_eq!(store.reap(&policy, 20_000).await.unwrap(), 1);
        let (state, attempts, _, expirations, error) = store.job_summary(1).await.unwrap();
        assert_eq!((state.as_str(), attempts, expirations), ("failed", 0, 2));
        assert!(error.unwrap().contains("lost its lease"));
        assert!(store.release(w, &[b], 20_001).await.unwrap() == 0, "nothing to release on a fenced lease");
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}

#[test]
fn every_migration_file_is_applied() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("migrations");
    let files = std::fs::read_dir(&dir).unwrap().filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "sql")).count();
    assert_eq!(files, goodbody_coordinator::store::MIGRATION_COUNT, "a migration file in {} is not listed in the store", dir.display());
}

#[test]
fn a_campaign_is_stored_once_in_its_order_and_a_changed_job_refuses_the_whole_submission() {
    use goodbody_common::job::JobSpec;
    rt().block_on(async {
        let scratch = Scratch::new("store-submit");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let counts = |s: &goodbody_coordinator::records::SubmitSummary| s.phases.iter().map(|p| (p.phase, p.total, p.added)).collect::<Vec<_>>();
        // More jobs than one statement takes, so the chunks must join up.
        let first = noop_campaign("s", 4_500);
        assert_eq!(counts(&store.submit(&first, "", 0).await.unwrap()), vec![(Phase::Noop, 4_500, 4_500)]);
        assert_eq!(counts(&store.submit(&first, "", 0).await.unwrap()), vec![(Phase::Noop, 4_500, 0)], "the same file again adds nothing");
        let longer = noop_campaign("s", 5_000);
        assert_eq!(counts(&store.submit(&longer, "", 0).await.unwrap()), vec![(Phase::Noop, 5_000, 500)], "only the new jobs are added");

        // A job listed twice counts once; listed twice with two specs, it is refused.
        let mut twice = noop_campaign("t", 3);
        twice.jobs.push(twice.jobs[1].clone());
        assert_eq!(counts(&store.submit(&twice, "", 0).await.unwrap()), vec![(Phase::Noop, 4, 3)]);
        let mut clash = noop_campaign("u", 3);
        let mut other = clash.jobs[1].clone();
        other.spec = JobSpec::Noop { millis: 9, fail: false };
        clash.jobs.push(other);
        let err = store.submit(&clash, "", 0).await.unwrap_err().to_string();
        assert!(err.contains("u:") && err.contains("different settings"), "{err}");

        // A changed job late in a list refuses the submission, and nothing of it stays,
        // though the chunks before it had new jobs to add.
        let full = noop_campaign("v", 4_001);
        let mut last = full.clone();
        last.jobs = vec![full.jobs[4_000].clone()];
        store.submit(&last, "", 0).await.unwrap();
        let mut changed = full.clone();
        changed.jobs[4_000].spec = JobSpec::Noop { millis: 7, fail: false };
        let err = store.submit(&changed, "", 0).await.unwrap_err().to_string();
        assert!(err.contains(&format!("v:{}", full.jobs[4_000].identity)) && err.contains("different settings"), "{err}");
        assert_eq!(counts(&store.submit(&full, "", 0).await.unwrap()), vec![(Phase::Noop, 4_001, 4_000)], "the refused submission added nothing");

        // Job ids follow the campaign's order, which is the order leases are handed out in.
        let w = store.register_worker(&WorkerRegistration { threads: 1, ..Default::default() }, 0).await.unwrap();
        let leased: Vec<String> = store.acquire(w, 8, 0, &LeasePolicy::default(), 1_000).await.unwrap().into_iter().map(|l| l.identity).collect();
        let listed: Vec<String> = longer.jobs[..8].iter().map(|j| j.identity.clone()).collect();
        assert_eq!(leased, listed);
        store.close().await;
    });
}
