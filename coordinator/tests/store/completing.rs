//! Completing: results stored, repeated and fenced, and the followers of the results.

use super::*;

use goodbody_coordinator::millis::Millis;

/// Two noop jobs leased to one worker: the store, the worker and both grants.
async fn two_leased(
    scratch: &Scratch,
    policy: &LeasePolicy,
) -> (Store, goodbody_coordinator::ids::WorkerId, Vec<Lease>) {
    let store = Store::open(&scratch.path("c.db")).await.unwrap();
    store
        .submit(&noop_campaign("c", 2), "", Millis::new(0))
        .await
        .unwrap();
    let w = store
        .register_worker(
            &WorkerRegistration {
                threads: 2,
                ..Default::default()
            },
            Millis::new(0),
        )
        .await
        .unwrap();
    let mut leases = store
        .acquire(w, 2, 0, policy, Millis::new(1_000))
        .await
        .unwrap();
    leases.sort_by_key(|l| l.job_id);
    (store, w, leases)
}

#[test]
fn a_result_is_stored_once_repeated_harmlessly_and_refused_from_a_fenced_lease() {
    rt().block_on(async {
        let scratch = Scratch::new("store-complete");
        let policy = LeasePolicy {
            ttl_ms: Millis::new(1_000),
            restart_grace_ms: Millis::new(0),
        };
        let (store, w, leases) = two_leased(&scratch, &policy).await;
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let prov = Provenance::default();
        let (a, b) = (leases[0].lease(), leases[1].lease());
        // Stored anew, then the same lease's result again: a harmless duplicate.
        assert!(!store
            .complete(w, noop(a, &output, &prov), Millis::new(1_500))
            .await
            .unwrap());
        assert!(store
            .complete(w, noop(a, &output, &prov), Millis::new(1_600))
            .await
            .unwrap());
        // The second lease expires and is reaped: its result is fenced, and its job is
        // pending again, with no result.
        assert_eq!(store.reap(Millis::new(5_000)).await.unwrap(), 1);
        let answers = store
            .complete_many(
                w,
                vec![noop(a, &output, &prov), noop(b, &output, &prov)],
                Millis::new(5_100),
            )
            .await
            .unwrap();
        assert!(matches!(answers[0], Ok(true)), "{answers:?}");
        let refused = answers[1].as_ref().unwrap_err().to_string();
        assert!(
            refused.contains("lease"),
            "the fenced one names its lease: {refused}"
        );
        // Done, with no failed attempt counted against it.
        let (state, failed, ..) = store.job_summary(leases[0].job()).await.unwrap();
        assert_eq!((state.name(), failed), ("done", 0));
        let (state, ..) = store.job_summary(leases[1].job()).await.unwrap();
        assert_eq!(state.name(), "pending");
        let stored = store.results_since(0, 10).await.unwrap();
        assert_eq!(stored.len(), 1, "one result, stored once");
        assert_eq!(stored[0].1.job_id, leases[0].job());
        // A result of a lease never granted is refused too, and stores nothing.
        let never = id::<LeaseId>(999);
        assert!(store
            .complete(w, noop(never, &output, &prov), Millis::new(5_200))
            .await
            .is_err());
        assert_eq!(store.results_since(0, 10).await.unwrap().len(), 1);
        store.close().await;
    });
}

#[test]
fn a_follower_of_the_results_misses_none_stored_out_of_time_and_id_order() {
    rt().block_on(async {
        let scratch = Scratch::new("store-order");
        let store = Store::open(&scratch.path("c.db")).await.unwrap();
        let policy = LeasePolicy::default();
        store
            .submit(&noop_campaign("o", 3), "", Millis::new(0))
            .await
            .unwrap();
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 3,
                    ..Default::default()
                },
                Millis::new(0),
            )
            .await
            .unwrap();
        let mut leases = store
            .acquire(w, 3, 0, &policy, Millis::new(1_000))
            .await
            .unwrap();
        leases.sort_by_key(|l| l.job_id);
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let prov = Provenance::default();
        let complete = |i: usize, now: i64| {
            let (store, lease, output, prov) = (&store, leases[i].lease(), &output, &prov);
            async move {
                store
                    .complete(w, noop(lease, output, prov), Millis::new(now))
                    .await
                    .unwrap();
            }
        };
        // The last job's result first; the follower reads it.
        complete(2, 5_000).await;
        let first = store.results_since(0, 100).await.unwrap();
        assert_eq!(first.len(), 1);
        assert_eq!(first[0].1.job_id, leases[2].job());
        let after = first[0].0;
        // Then one with an earlier request time and one in the same millisecond with a
        // smaller job id: a storing-time cursor had passed both.
        complete(0, 4_000).await;
        complete(1, 5_000).await;
        let next = store.results_since(after, 100).await.unwrap();
        let jobs: Vec<JobId> = next.iter().map(|(_, r)| r.job_id).collect();
        assert_eq!(jobs, vec![leases[0].job(), leases[1].job()]);
        assert!(next.iter().all(|(order, _)| *order > after));
        assert!(store
            .results_since(next[1].0, 100)
            .await
            .unwrap()
            .is_empty());
        // Read from the start, all three in the order stored.
        let all: Vec<JobId> = store
            .results_since(0, 100)
            .await
            .unwrap()
            .iter()
            .map(|(_, r)| r.job_id)
            .collect();
        assert_eq!(all, vec![leases[2].job(), leases[0].job(), leases[1].job()]);
        store.close().await;
    });
}
