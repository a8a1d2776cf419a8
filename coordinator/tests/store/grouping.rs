//! Group commit against a real SQLite file: many workers acquiring and completing at once
//! are served by shared transactions, yet every request gets exactly the answer it would
//! have had alone, and a request that breaks its group's transaction fails alone.

use std::collections::HashSet;

use goodbody_coordinator::error::CoordError;
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::records::GroupBy;
use sqlx::Connection;

use crate::{id, noop, noop_campaign, worker, Completion, LeasePolicy, Provenance, Scratch, Store};

/// A noop result under the lease numbered `lease_id`.
fn result(lease_id: u64) -> Completion {
    let payload = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
    noop(id(lease_id), &payload, &Provenance::default())
}

#[test]
fn concurrent_workers_get_disjoint_leases_and_every_job_is_done_once() {
    let rt = crate::rt2();
    rt.block_on(async {
        let scratch = Scratch::new("group-concurrent");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        store
            .submit(&noop_campaign("g", 600), "", Millis::new(0))
            .await
            .unwrap();
        let mut tasks = Vec::new();
        for w in 0..24u64 {
            let store = store.clone();
            tasks.push(tokio::spawn(async move {
                let policy = LeasePolicy::default();
                let id = worker(&store).await;
                let (mut leases, mut jobs) = (Vec::new(), Vec::new());
                loop {
                    let grants = store
                        .acquire(id, 1 + (w % 7) as u32, 0, &policy, Millis::new(1_000))
                        .await
                        .unwrap();
                    if grants.is_empty() {
                        return (id, leases, jobs);
                    }
                    let mut items: Vec<Completion> =
                        grants.iter().map(|g| result(g.lease_id)).collect();
                    // The first result twice in one request: the repeat is a harmless duplicate.
                    items.push(result(grants[0].lease_id));
                    let answers = store
                        .complete_many(id, items, Millis::new(2_000))
                        .await
                        .unwrap();
                    assert!(
                        answers[..grants.len()]
                            .iter()
                            .all(|a| matches!(a, Ok(false))),
                        "{answers:?}"
                    );
                    assert!(
                        matches!(answers[grants.len()], Ok(true)),
                        "repeat within a request"
                    );
                    leases.extend(grants.iter().map(|g| g.lease_id));
                    jobs.extend(grants.iter().map(|g| g.job_id));
                }
            }));
        }
        let (mut all_leases, mut all_jobs) = (HashSet::new(), HashSet::new());
        let mut workers = Vec::new();
        for t in tasks {
            let (id, leases, jobs) = t.await.unwrap();
            for l in &leases {
                assert!(all_leases.insert(*l), "lease {l} granted twice");
            }
            for j in &jobs {
                assert!(all_jobs.insert(*j), "job {j} leased twice");
            }
            workers.push((id, leases));
        }
        assert_eq!(all_jobs.len(), 600);
        // An unknown lease is refused; a repeat of a finished lease's result is a harmless
        // duplicate, from whichever worker, and changes nothing.
        let (a, a_leases) = &workers[0];
        let (b, _) = &workers[1];
        let unknown = store
            .complete_many(*b, vec![result(1_000_000)], Millis::new(3_000))
            .await
            .unwrap();
        assert!(
            matches!(unknown[0], Err(CoordError::Fenced { .. })),
            "{unknown:?}"
        );
        for w in [a, b] {
            let again = store
                .complete_many(*w, vec![result(a_leases[0])], Millis::new(3_000))
                .await
                .unwrap();
            assert!(matches!(again[0], Ok(true)), "{again:?}");
        }
        let by_a = store
            .export(None)
            .await
            .unwrap()
            .into_iter()
            .filter(|r| r.worker_id == *a)
            .count();
        assert_eq!(
            by_a,
            a_leases.len(),
            "results stay with the worker that computed them"
        );
        let status = store
            .status(GroupBy::Phase, Millis::new(60_000), Millis::new(3_000))
            .await
            .unwrap();
        assert_eq!(
            (status.jobs.done, status.jobs.pending, status.jobs.leased),
            (600, 0, 0)
        );
        assert_eq!(store.export(None).await.unwrap().len(), 600);
        let stats = store.group_stats();
        assert!(
            stats.requests > stats.groups,
            "24 concurrent workers shared transactions: {stats:?}"
        );
        assert_eq!(stats.retried_alone, 0);
        assert_eq!(store.integrity_check().await.unwrap(), "ok");
        store.close().await;
    });
}

#[test]
fn a_request_that_breaks_its_group_fails_alone() {
    // A current-thread runtime: the three completions below are queued before the writer
    // runs, so they share one transaction.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let scratch = Scratch::new("group-alone");
    let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        store.submit(&noop_campaign("g", 3), "", Millis::new(0)).await.unwrap();
        let policy = LeasePolicy::default();
        let w = worker(&store).await;
        let grants = store.acquire(w, 3, 0, &policy, Millis::new(1_000)).await.unwrap();
        assert_eq!(grants.len(), 3);
        // Sabotage: a result row already exists for the second job, so storing its result
        // violates the primary key and aborts whatever transaction tries.
        let url = format!("sqlite://{}", path.display());
        let mut raw = sqlx::SqliteConnection::connect(&url).await.unwrap();
        sqlx::query(
            "INSERT INTO results (job_id, lease_id, phase, payload, blob, worker_id, host, slurm_job_id, slurm_array_job_id,
             slurm_array_task_id, slurm_restart_count, attempt, cpu_seconds, wall_seconds, build, created_ms)
             VALUES (?, 0, 'noop', '{}', x'', 0, '', '', '', '', 0, 1, 0, 0, '', 0)",
        )
        .bind(grants[1].job_id as i64)
        .execute(&mut raw)
        .await
        .unwrap();
        raw.close().await.unwrap();
        let calls: Vec<_> = grants
            .iter()
            .map(|g| {
                let store = store.clone();
                let lease = g.lease_id;
                tokio::spawn(async move { store.complete_many(w, vec![result(lease)], Millis::new(2_000)).await })
            })
            .collect();
        let mut answers = Vec::new();
        for c in calls {
            answers.push(c.await.unwrap());
        }
        assert!(matches!(answers[0].as_deref(), Ok([Ok(false)])), "{:?}", answers[0]);
        assert!(answers[1].is_err(), "the sabotaged result fails: {:?}", answers[1]);
        assert!(matches!(answers[2].as_deref(), Ok([Ok(false)])), "{:?}", answers[2]);
        let stats = store.group_stats();
        assert_eq!(stats.retried_alone, 1, "{stats:?}");
        let status = store.status(GroupBy::Phase, Millis::new(60_000), Millis::new(3_000)).await.unwrap();
        assert_eq!((status.jobs.done, status.jobs.leased), (2, 1));
        assert_eq!(store.integrity_check().await.unwrap(), "ok");
        store.close().await;
    });
}
