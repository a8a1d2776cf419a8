//! The store's lease rules against a real SQLite file, with time given explicitly.

use goodbody_common::attempt::Reason;
use goodbody_coordinator::lease::LeasePolicy;
use goodbody_coordinator::records::{Completion, Provenance, WorkerRegistration};
use goodbody_coordinator::store::Store;

use goodbody_common::job::Phase;
use goodbody_coordinator::ids::{JobId, LeaseId};
use goodbody_coordinator::records::Lease;
use goodbody_test_support::{noop_campaign, rt, Scratch};

/// A grant's ids as the store takes them (the wire's `Lease` carries them as `u64`).
trait Grant {
    fn lease(&self) -> LeaseId;
    fn job(&self) -> JobId;
}

impl Grant for Lease {
    fn lease(&self) -> LeaseId {
        id(self.lease_id)
    }
    fn job(&self) -> JobId {
        id(self.job_id)
    }
}

/// A noop job's result under `lease`.
fn noop(lease: LeaseId, output: &str, prov: &Provenance) -> Completion {
    Completion {
        lease_id: lease,
        phase: Phase::Noop,
        payload: output.to_string(),
        blob: Vec::new(),
        provenance: prov.clone(),
    }
}

fn id<T: TryFrom<u64>>(n: u64) -> T
where
    T::Error: std::fmt::Debug,
{
    T::try_from(n).unwrap()
}

#[test]
fn no_lease_is_granted_for_jobs_longer_than_the_time_a_worker_has_left() {
    rt().block_on(async {
        let scratch = Scratch::new("store-remaining");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy::default();
        store.submit(&noop_campaign("r", 3), "", 0).await.unwrap();
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    ..Default::default()
                },
                0,
            )
            .await
            .unwrap();
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let g = store.acquire(w, 1, 0, &policy, 1_000).await.unwrap();
        let prov = Provenance {
            wall_seconds: 100.0,
            ..Default::default()
        };
        store
            .complete(w, noop(g[0].lease(), &output, &prov), 2_000)
            .await
            .unwrap();
        // Noop jobs take 100 s on average: a worker with 50 s left gets none, with 500 s one.
        assert!(store
            .acquire(w, 1, 50, &policy, 3_000)
            .await
            .unwrap()
            .is_empty());
        assert_eq!(
            store
                .acquire(w, 1, 500, &policy, 3_000)
                .await
                .unwrap()
                .len(),
            1
        );
        assert_eq!(
            store.acquire(w, 1, 0, &policy, 3_000).await.unwrap().len(),
            1,
            "0 means no limit"
        );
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
        let policy = LeasePolicy {
            ttl_ms: 1_000,
            restart_grace_ms: 5_000,
        };
        let campaign = goodbody_common::campaign::parse(
            "name = \"l\"\n[noop]\ncount = 1\nmillis = 1\n[jobs]\nmax_lost = 2\n",
            "test",
        )
        .unwrap();
        store.submit(&campaign, "", 0).await.unwrap();
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    ..Default::default()
                },
                0,
            )
            .await
            .unwrap();
        let a = store.acquire(w, 1, 0, &policy, 0).await.unwrap()[0].lease();
        // A heartbeat before expiry extends the lease; reaping before the new expiry does nothing.
        assert!(store.heartbeat(w, &[a], &policy, 900).await.unwrap()[0].valid);
        assert_eq!(store.reap(1_500).await.unwrap(), 0);
        // A coordinator restart at 1,800 gives it until 6,800.
        store.grant_restart_grace(&policy, 1_800).await.unwrap();
        assert_eq!(store.reap(6_000).await.unwrap(), 0);
        assert!(store.heartbeat(w, &[a], &policy, 6_500).await.unwrap()[0].valid);
        // Expired: reaped, and the lease is fenced from then on.
        assert_eq!(store.reap(8_000).await.unwrap(), 1);
        assert!(!store.heartbeat(w, &[a], &policy, 8_001).await.unwrap()[0].valid);
        assert!(store
            .put_checkpoint(w, a, 1, b"x", 0.0, 8_001)
            .await
            .is_err());
        // A second lost lease fails the job (max_lost = 2).
        let b = store.acquire(w, 1, 0, &policy, 9_000).await.unwrap()[0].lease();
        assert_eq!(store.reap(20_000).await.unwrap(), 1);
        let (state, attempts, _, expirations, error) = store.job_summary(id(1)).await.unwrap();
        assert_eq!((state.name(), attempts, expirations), ("failed", 0, 2));
        assert!(error.unwrap().contains("lost its lease"));
        assert!(
            store
                .release(w, &[b], Reason::Preempted, 20_001)
                .await
                .unwrap()
                == 0,
            "nothing to release on a fenced lease"
        );
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}

#[test]
fn every_migration_file_is_applied() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("migrations");
    let files = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "sql")
        })
        .count();
    assert_eq!(
        files,
        goodbody_coordinator::store::MIGRATION_COUNT,
        "a migration file in {} is not listed in the store",
        dir.display()
    );
}

#[test]
fn a_campaign_is_stored_once_in_its_order_and_a_changed_job_refuses_the_whole_submission() {
    use goodbody_common::job::JobSpec;
    rt().block_on(async {
        let scratch = Scratch::new("store-submit");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let counts = |s: &goodbody_coordinator::records::SubmitSummary| {
            s.phases
                .iter()
                .map(|p| (p.phase, p.total, p.added))
                .collect::<Vec<_>>()
        };
        // More jobs than one statement takes, so the chunks must join up.
        let first = noop_campaign("s", 4_500);
        assert_eq!(
            counts(&store.submit(&first, "", 0).await.unwrap()),
            vec![(Phase::Noop, 4_500, 4_500)]
        );
        assert_eq!(
            counts(&store.submit(&first, "", 0).await.unwrap()),
            vec![(Phase::Noop, 4_500, 0)],
            "the same file again adds nothing"
        );
        let longer = noop_campaign("s", 5_000);
        assert_eq!(
            counts(&store.submit(&longer, "", 0).await.unwrap()),
            vec![(Phase::Noop, 5_000, 500)],
            "only the new jobs are added"
        );

        // A job listed twice counts once; listed twice with two specs, it is refused.
        let mut twice = noop_campaign("t", 3);
        twice.jobs.push(twice.jobs[1].clone());
        assert_eq!(
            counts(&store.submit(&twice, "", 0).await.unwrap()),
            vec![(Phase::Noop, 4, 3)]
        );
        let mut clash = noop_campaign("u", 3);
        let mut other = clash.jobs[1].clone();
        other.spec = JobSpec::Noop {
            millis: 9,
            fail: false,
            panic: false,
            alloc_mb: 0,
        };
        clash.jobs.push(other);
        let err = store.submit(&clash, "", 0).await.unwrap_err().to_string();
        assert!(
            err.contains("u:") && err.contains("different settings"),
            "{err}"
        );

        // A changed job late in a list refuses the submission, and nothing of it stays,
        // though the chunks before it had new jobs to add.
        let full = noop_campaign("v", 4_001);
        let mut last = full.clone();
        last.jobs = vec![full.jobs[4_000].clone()];
        store.submit(&last, "", 0).await.unwrap();
        let mut changed = full.clone();
        changed.jobs[4_000].spec = JobSpec::Noop {
            millis: 7,
            fail: false,
            panic: false,
            alloc_mb: 0,
        };
        let err = store.submit(&changed, "", 0).await.unwrap_err().to_string();
        assert!(
            err.contains(&format!("v:{}", full.jobs[4_000].identity))
                && err.contains("different settings"),
            "{err}"
        );
        assert_eq!(
            counts(&store.submit(&full, "", 0).await.unwrap()),
            vec![(Phase::Noop, 4_001, 4_000)],
            "the refused submission added nothing"
        );

        // Job ids follow the campaign's order, which is the order leases are handed out in.
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    ..Default::default()
                },
                0,
            )
            .await
            .unwrap();
        let leased: Vec<String> = store
            .acquire(w, 8, 0, &LeasePolicy::default(), 1_000)
            .await
            .unwrap()
            .into_iter()
            .map(|l| l.identity)
            .collect();
        let listed: Vec<String> = longer.jobs[..8]
            .iter()
            .map(|j| j.identity.clone())
            .collect();
        assert_eq!(leased, listed);
        store.close().await;
    });
}

#[test]
fn every_attempt_without_a_result_keeps_its_reason_in_history_status_and_resubmission() {
    use goodbody_coordinator::records::{GroupBy, Selector, SlurmIds};
    rt().block_on(async {
        let scratch = Scratch::new("store-reasons");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy { ttl_ms: 1_000, restart_grace_ms: 1_000 };
        let campaign = goodbody_common::campaign::parse(
            "name = \"why\"\n[noop]\ncount = 4\nmillis = 1\n[jobs]\nmax_attempts = 2\nretry_backoff_ms = 10\n",
            "test",
        )
        .unwrap();
        store.submit(&campaign, "", 0).await.unwrap();
        let slurm = SlurmIds { job_id: "42".into(), array_job_id: "40".into(), array_task_id: "2".into(), restart_count: 1 };
        let reg = WorkerRegistration { host: "node7".into(), threads: 4, slurm, ..Default::default() };
        let w = store.register_worker(&reg, 0).await.unwrap();
        let g = store.acquire(w, 4, 0, &policy, 0).await.unwrap();
        assert_eq!(g.len(), 4);
        let job = |i: usize| g[i].job();
        store.fail(w, g[0].lease(), Reason::AppError, "bad input", 100).await.unwrap();
        store.fail(w, g[1].lease(), Reason::Panic, "job panicked: boom", 100).await.unwrap();
        assert_eq!(store.release(w, &[g[2].lease()], Reason::Preempted, 100).await.unwrap(), 1);
        // The fourth goes silent: its lease expires.
        assert_eq!(store.reap(2_000).await.unwrap(), 1);

        let st = store.status(GroupBy::Reason, 0, 2_000).await.unwrap();
        let count = |r: Reason| st.reasons.iter().find(|c| c.reason == r).unwrap().attempts;
        assert_eq!(st.reasons.len(), Reason::ALL.len(), "every reason is listed, zeros included");
        for (r, n) in [(Reason::AppError, 1), (Reason::Panic, 1), (Reason::Preempted, 1), (Reason::Lost, 1), (Reason::Oom, 0), (Reason::Timeout, 0)] {
            assert_eq!(count(r), n, "{r}");
        }
        let group = |name: &str| st.groups.iter().find(|c| c.group == name).map(|c| (c.pending, c.failed));
        for name in ["app_error", "panic", "preempted", "lost"] {
            assert_eq!(group(name), Some((1, 0)), "{name}: one pending job whose latest attempt ended so");
        }
        assert_eq!(st.attempts, 2, "only the app error and the panic charged an attempt");

        let h = store.job_history(job(0)).await.unwrap();
        assert_eq!((h.state.name(), h.attempts, h.last_reason), ("pending", 1, Some(Reason::AppError)));
        assert_eq!(h.history.len(), 1);
        let a = &h.history[0];
        assert_eq!((a.lease_id, a.state.name(), a.reason, a.message.as_deref()), (g[0].lease(), "failed", Some(Reason::AppError), Some("bad input")));
        assert_eq!((a.host.as_str(), a.slurm.array_job_id.as_str(), a.slurm.array_task_id.as_str(), a.ended_ms), ("node7", "40", "2", Some(100)));
        let lost = store.job_history(job(3)).await.unwrap();
        assert_eq!((lost.history[0].state.name(), lost.history[0].reason, lost.expirations), ("expired", Some(Reason::Lost), 1));

        // The app error's job fails again and is failed for good (max_attempts = 2); its
        // history shows both attempts; resubmitting by reason picks it and only it.
        let again = store.acquire(w, 4, 0, &policy, 3_000).await.unwrap();
        let retry = again.iter().find(|l| l.job() == job(0)).expect("the app error's job is retried after its backoff");
        store.fail(w, retry.lease(), Reason::AppError, "bad input again", 3_100).await.unwrap();
        let h = store.job_history(job(0)).await.unwrap();
        assert_eq!((h.state.name(), h.attempts, h.history.len()), ("failed", 2, 2));
        assert_eq!(h.history[1].message.as_deref(), Some("bad input again"));
        assert_eq!(store.resubmit(&Selector::Reason(Reason::Panic), true, 3_200).await.unwrap(), Vec::<JobId>::new(), "the panicked job is pending, not failed");
        assert_eq!(store.resubmit(&Selector::Reason(Reason::AppError), false, 3_200).await.unwrap(), vec![job(0)]);
        assert_eq!(store.job_history(job(0)).await.unwrap().state.name(), "pending");
        assert!(store.job_history(id(999)).await.is_err(), "an unknown job is an error, not an empty history");
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}

#[test]
fn time_limits_and_ooms_have_their_own_caps_and_a_lost_attempt_is_refined_from_slurm() {
    use goodbody_coordinator::records::{Selector, SlurmIds};
    rt().block_on(async {
        let scratch = Scratch::new("store-caps");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy { ttl_ms: 1_000, restart_grace_ms: 1_000 };
        let campaign = goodbody_common::campaign::parse(
            "name = \"caps\"\n[noop]\ncount = 2\nmillis = 1\n[jobs]\nmax_timeout = 2\nmax_oom = 1\n",
            "test",
        )
        .unwrap();
        store.submit(&campaign, "", 0).await.unwrap();
        let reg = WorkerRegistration { threads: 1, slurm: SlurmIds { job_id: "77".into(), ..Default::default() }, ..Default::default() };
        let w = store.register_worker(&reg, 0).await.unwrap();
        // Job A reaches its time limit twice (max_timeout = 2): quarantined, with why.
        let a = store.acquire(w, 1, 0, &policy, 0).await.unwrap()[0].clone();
        store.release(w, &[a.lease()], Reason::Timeout, 10).await.unwrap();
        assert_eq!(store.job_history(a.job()).await.unwrap().state.name(), "pending", "one time limit: retried");
        let again = store.acquire(w, 1, 0, &policy, 20).await.unwrap()[0].clone();
        assert_eq!(again.job_id, a.job_id);
        store.release(w, &[again.lease()], Reason::Timeout, 30).await.unwrap();
        let h = store.job_history(a.job()).await.unwrap();
        assert_eq!((h.state.name(), h.attempts, h.last_reason), ("failed", 0, Some(Reason::Timeout)));
        assert!(h.last_error.unwrap().contains("max_timeout"));
        // Job B's worker goes silent; SLURM later says OUT_OF_MEMORY: the attempt becomes
        // oom, and with max_oom = 1 the waiting job is quarantined.
        let b = store.acquire(w, 1, 0, &policy, 40).await.unwrap()[0].clone();
        assert_ne!(b.job_id, a.job_id);
        assert_eq!(store.reap(5_000).await.unwrap(), 1);
        assert_eq!(store.lost_slurm_attempts(10).await.unwrap(), vec![(b.lease(), "77".to_string())], "what the SLURM poller asks about");
        assert!(!store.refine_lost(a.lease(), Reason::Oom, 5_001).await.unwrap(), "a released attempt was not lost: nothing to refine");
        let refined = Reason::from_slurm_state("OUT_OF_MEMORY").unwrap();
        assert!(store.refine_lost(b.lease(), refined, 5_001).await.unwrap());
        assert!(!store.refine_lost(b.lease(), Reason::Oom, 5_002).await.unwrap(), "refined once");
        assert!(store.lost_slurm_attempts(10).await.unwrap().is_empty(), "a refined attempt is not asked about again");
        let h = store.job_history(b.job()).await.unwrap();
        assert_eq!((h.state.name(), h.last_reason, h.history[0].reason), ("failed", Some(Reason::Oom), Some(Reason::Oom)));
        assert!(h.last_error.unwrap().contains("max_oom"));
        let st = store.status(goodbody_coordinator::records::GroupBy::Reason, 0, 6_000).await.unwrap();
        let n = |r: Reason| st.reasons.iter().find(|c| c.reason == r).unwrap().attempts;
        assert_eq!((n(Reason::Timeout), n(Reason::Oom), n(Reason::Lost)), (2, 1, 0), "the lost attempt now counts as oom");
        // Resubmission gives a fresh set of every count: one more time limit is one.
        assert_eq!(store.resubmit(&Selector::Reason(Reason::Timeout), false, 7_000).await.unwrap(), vec![a.job()]);
        let third = store.acquire(w, 1, 0, &policy, 7_100).await.unwrap()[0].clone();
        assert_eq!(third.job_id, a.job_id);
        store.release(w, &[third.lease()], Reason::Timeout, 7_200).await.unwrap();
        assert_eq!(store.job_history(a.job()).await.unwrap().state.name(), "pending", "the count started again at the resubmission");
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}

#[test]
fn a_lost_attempt_slurm_says_nothing_about_is_asked_about_once() {
    use goodbody_coordinator::records::SlurmIds;
    rt().block_on(async {
        let scratch = Scratch::new("store-slurm-checked");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy {
            ttl_ms: 1_000,
            restart_grace_ms: 1_000,
        };
        store.submit(&noop_campaign("chk", 2), "", 0).await.unwrap();
        let local = store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    ..Default::default()
                },
                0,
            )
            .await
            .unwrap();
        let slurm = WorkerRegistration {
            threads: 1,
            slurm: SlurmIds {
                job_id: "5".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        let in_slurm = store.register_worker(&slurm, 0).await.unwrap();
        let a = store.acquire(local, 1, 0, &policy, 0).await.unwrap()[0].lease();
        let b = store.acquire(in_slurm, 1, 0, &policy, 0).await.unwrap()[0].lease();
        assert_eq!(store.reap(5_000).await.unwrap(), 2);
        assert_eq!(
            store.lost_slurm_attempts(10).await.unwrap(),
            vec![(b, "5".to_string())],
            "a worker outside SLURM ({a}) is nobody's to ask"
        );
        store.mark_slurm_checked(&[b]).await.unwrap();
        assert!(store.lost_slurm_attempts(10).await.unwrap().is_empty());
        assert_eq!(
            store.job_history(id(1)).await.unwrap().history[0].reason,
            Some(Reason::Lost),
            "still lost"
        );
        store.close().await;
        let _ = std::fs::remove_file(&path);
    });
}

/// A close folds the log in and removes it, however it falls against the checkpointer's
/// ticks: the checkpointer's own connection is closed first, so the store's is the last
/// one and SQLite deletes the log. (A passive checkpoint still running at close made the
/// final one "busy", and a process that exited before the checkpointer's connection
/// closed left that log behind, seen once in CI.)
#[test]
fn closing_folds_in_and_removes_the_write_ahead_log_whenever_it_comes() {
    rt().block_on(async {
        let scratch = Scratch::new("store-close-wal");
        for round in 0..5u64 {
            let path = scratch.path(&format!("c{round}.db"));
            let store = Store::open(&path).await.unwrap();
            store
                .submit(&noop_campaign(&format!("r{round}"), 5_000), "", 0)
                .await
                .unwrap();
            // Across one 250 ms tick of the checkpointer.
            tokio::time::sleep(std::time::Duration::from_millis(60 * round)).await;
            store.close().await;
            let wal = scratch.path(&format!("c{round}.db-wal"));
            assert!(
                !wal.exists(),
                "round {round}: {:?} bytes of log left at close",
                std::fs::metadata(&wal).map(|m| m.len())
            );
            // And everything written is in the file itself.
            let again = goodbody_coordinator::store::Reader::open_offline(&path)
                .await
                .unwrap();
            let status = again
                .status(goodbody_coordinator::records::GroupBy::Phase, 60_000, 0)
                .await
                .unwrap();
            assert_eq!(status.jobs.pending, 5_000, "round {round}");
            again.close().await;
        }
    });
}

#[test]
fn a_follower_of_the_results_misses_none_stored_out_of_time_and_id_order() {
    rt().block_on(async {
        let scratch = Scratch::new("store-order");
        let store = Store::open(&scratch.path("c.db")).await.unwrap();
        let policy = LeasePolicy::default();
        store.submit(&noop_campaign("o", 3), "", 0).await.unwrap();
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 3,
                    ..Default::default()
                },
                0,
            )
            .await
            .unwrap();
        let mut leases = store.acquire(w, 3, 0, &policy, 1_000).await.unwrap();
        leases.sort_by_key(|l| l.job_id);
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        let prov = Provenance::default();
        let complete = |i: usize, now: i64| {
            let (store, lease, output, prov) = (&store, leases[i].lease(), &output, &prov);
            async move {
                store
                    .complete(w, noop(lease, output, prov), now)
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
