//! Acquiring: which pending jobs a worker is dealt.

use super::*;

use goodbody_coordinator::millis::Millis;

#[test]
fn no_lease_is_granted_for_jobs_longer_than_the_time_a_worker_has_left() {
    rt().block_on(async {
        let scratch = Scratch::new("store-remaining");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy::default();
        store
            .submit(&noop_campaign("r", 3), "", Millis::new(0))
            .await
            .unwrap();
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    ..Default::default()
                },
                Millis::new(0),
            )
            .await
            .unwrap();
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let g = store
            .acquire(w, 1, 0, &policy, Millis::new(1_000))
            .await
            .unwrap();
        let prov = Provenance {
            wall_seconds: 100.0,
            ..Default::default()
        };
        store
            .complete(w, noop(g[0].lease(), &output, &prov), Millis::new(2_000))
            .await
            .unwrap();
        // Noop jobs take 100 s on average: a worker with 50 s left gets none, with 500 s one.
        assert!(store
            .acquire(w, 1, 50, &policy, Millis::new(3_000))
            .await
            .unwrap()
            .is_empty());
        assert_eq!(
            store
                .acquire(w, 1, 500, &policy, Millis::new(3_000))
                .await
                .unwrap()
                .len(),
            1
        );
        assert_eq!(
            store
                .acquire(w, 1, 0, &policy, Millis::new(3_000))
                .await
                .unwrap()
                .len(),
            1,
            "0 means no limit"
        );
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}
