//! Leases: heartbeats, expiry, the restart grace, fencing, releases, failures and
//! their reasons, and lost attempts refined from SLURM.

use super::*;

use goodbody_coordinator::millis::Millis;

#[test]
fn expiry_grace_release_and_fencing_through_the_store() {
    rt().block_on(async {
        let scratch = Scratch::new("store-leases");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy {
            ttl_ms: Millis::new(1_000),
            restart_grace_ms: Millis::new(5_000),
        };
        let campaign = goodbody_common::campaign::parse(
            "name = \"l\"\n[noop]\ncount = 1\nmillis = 1\n[jobs]\nmax_lost = 2\n",
            "test",
        )
        .unwrap();
        store.submit(&campaign, "", Millis::new(0)).await.unwrap();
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
        let a = store
            .acquire(w, 1, 0, &policy, Millis::new(0))
            .await
            .unwrap()[0]
            .lease();
        // A heartbeat before expiry extends the lease; reaping before the new expiry does nothing.
        assert!(
            store
                .heartbeat(w, &[a], &policy, Millis::new(900))
                .await
                .unwrap()[0]
                .valid
        );
        assert_eq!(store.reap(Millis::new(1_500)).await.unwrap(), 0);
        // A coordinator restart at 1,800 gives it until 6,800.
        store
            .grant_restart_grace(&policy, Millis::new(1_800))
            .await
            .unwrap();
        assert_eq!(store.reap(Millis::new(6_000)).await.unwrap(), 0);
        assert!(
            store
                .heartbeat(w, &[a], &policy, Millis::new(6_500))
                .await
                .unwrap()[0]
                .valid
        );
        // Expired: reaped, and the lease is fenced from then on.
        assert_eq!(store.reap(Millis::new(8_000)).await.unwrap(), 1);
        assert!(
            !store
                .heartbeat(w, &[a], &policy, Millis::new(8_001))
                .await
                .unwrap()[0]
                .valid
        );
        assert!(store
            .put_checkpoint(w, a, 1, b"x", 0.0, Millis::new(8_001))
            .await
            .is_err());
        // A second lost lease fails the job (max_lost = 2).
        let b = store
            .acquire(w, 1, 0, &policy, Millis::new(9_000))
            .await
            .unwrap()[0]
            .lease();
        assert_eq!(store.reap(Millis::new(20_000)).await.unwrap(), 1);
        let (state, attempts, _, expirations, error) = store.job_summary(id(1)).await.unwrap();
        assert_eq!((state.name(), attempts, expirations), ("failed", 0, 2));
        assert!(error.unwrap().contains("lost its lease"));
        assert!(
            store
                .release(w, &[b], Reason::Preempted, Millis::new(20_001))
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
fn every_attempt_without_a_result_keeps_its_reason_in_history_status_and_resubmission() {
    use goodbody_coordinator::records::{GroupBy, Selector, SlurmIds};
    rt().block_on(async {
        let scratch = Scratch::new("store-reasons");
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        let policy = LeasePolicy { ttl_ms: Millis::new(1_000), restart_grace_ms: Millis::new(1_000) };
        let campaign = goodbody_common::campaign::parse(
            "name = \"why\"\n[noop]\ncount = 4\nmillis = 1\n[jobs]\nmax_attempts = 2\nretry_backoff_ms = 10\n",
            "test",
        )
        .unwrap();
        store.submit(&campaign, "", Millis::new(0)).await.unwrap();
        let slurm = SlurmIds { job_id: "42".into(), array_job_id: "40".into(), array_task_id: "2".into(), restart_count: 1 };
        let reg = WorkerRegistration { host: "node7".into(), threads: 4, slurm, ..Default::default() };
        let w = store.register_worker(&reg, Millis::new(0)).await.unwrap();
        let g = store.acquire(w, 4, 0, &policy, Millis::new(0)).await.unwrap();
        assert_eq!(g.len(), 4);
        let job = |i: usize| g[i].job();
        store.fail(w, g[0].lease(), Reason::AppError, "bad input", Millis::new(100)).await.unwrap();
        store.fail(w, g[1].lease(), Reason::Panic, "job panicked: boom", Millis::new(100)).await.unwrap();
        assert_eq!(store.release(w, &[g[2].lease()], Reason::Preempted, Millis::new(100)).await.unwrap(), 1);
        // The fourth goes silent: its lease expires.
        assert_eq!(store.reap(Millis::new(2_000)).await.unwrap(), 1);

        let st = store.status(GroupBy::Reason, Millis::new(0), Millis::new(2_000)).await.unwrap();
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
        let again = store.acquire(w, 4, 0, &policy, Millis::new(3_000)).await.unwrap();
        let retry = again.iter().find(|l| l.job() == job(0)).expect("the app error's job is retried after its backoff");
        store.fail(w, retry.lease(), Reason::AppError, "bad input again", Millis::new(3_100)).await.unwrap();
        let h = store.job_history(job(0)).await.unwrap();
        assert_eq!((h.state.name(), h.attempts, h.history.len()), ("failed", 2, 2));
        assert_eq!(h.history[1].message.as_deref(), Some("bad input again"));
        assert_eq!(store.resubmit(&Selector::Reason(Reason::Panic), true, Millis::new(3_200)).await.unwrap(), Vec::<JobId>::new(), "the panicked job is pending, not failed");
        assert_eq!(store.resubmit(&Selector::Reason(Reason::AppError), false, Millis::new(3_200)).await.unwrap(), vec![job(0)]);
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
        let policy = LeasePolicy { ttl_ms: Millis::new(1_000), restart_grace_ms: Millis::new(1_000) };
        let campaign = goodbody_common::campaign::parse(
            "name = \"caps\"\n[noop]\ncount = 2\nmillis = 1\n[jobs]\nmax_timeout = 2\nmax_oom = 1\n",
            "test",
        )
        .unwrap();
        store.submit(&campaign, "", Millis::new(0)).await.unwrap();
        let reg = WorkerRegistration { threads: 1, slurm: SlurmIds { job_id: "77".into(), ..Default::default() }, ..Default::default() };
        let w = store.register_worker(&reg, Millis::new(0)).await.unwrap();
        // Job A reaches its time limit twice (max_timeout = 2): quarantined, with why.
        let a = store.acquire(w, 1, 0, &policy, Millis::new(0)).await.unwrap()[0].clone();
        store.release(w, &[a.lease()], Reason::Timeout, Millis::new(10)).await.unwrap();
        assert_eq!(store.job_history(a.job()).await.unwrap().state.name(), "pending", "one time limit: retried");
        let again = store.acquire(w, 1, 0, &policy, Millis::new(20)).await.unwrap()[0].clone();
        assert_eq!(again.job_id, a.job_id);
        store.release(w, &[again.lease()], Reason::Timeout, Millis::new(30)).await.unwrap();
        let h = store.job_history(a.job()).await.unwrap();
        assert_eq!((h.state.name(), h.attempts, h.last_reason), ("failed", 0, Some(Reason::Timeout)));
        assert!(h.last_error.unwrap().contains("max_timeout"));
        // Job B's worker goes silent; SLURM later says OUT_OF_MEMORY: the attempt becomes
        // oom, and with max_oom = 1 the waiting job is quarantined.
        let b = store.acquire(w, 1, 0, &policy, Millis::new(40)).await.unwrap()[0].clone();
        assert_ne!(b.job_id, a.job_id);
        assert_eq!(store.reap(Millis::new(5_000)).await.unwrap(), 1);
        assert_eq!(store.lost_slurm_attempts(10).await.unwrap(), vec![(b.lease(), "77".to_string())], "what the SLURM poller asks about");
        assert!(!store.refine_lost(a.lease(), Reason::Oom, Millis::new(5_001)).await.unwrap(), "a released attempt was not lost: nothing to refine");
        let refined = Reason::from_slurm_state("OUT_OF_MEMORY").unwrap();
        assert!(store.refine_lost(b.lease(), refined, Millis::new(5_001)).await.unwrap());
        assert!(!store.refine_lost(b.lease(), Reason::Oom, Millis::new(5_002)).await.unwrap(), "refined once");
        assert!(store.lost_slurm_attempts(10).await.unwrap().is_empty(), "a refined attempt is not asked about again");
        let h = store.job_history(b.job()).await.unwrap();
        assert_eq!((h.state.name(), h.last_reason, h.history[0].reason), ("failed", Some(Reason::Oom), Some(Reason::Oom)));
        assert!(h.last_error.unwrap().contains("max_oom"));
        let st = store.status(goodbody_coordinator::records::GroupBy::Reason, Millis::new(0), Millis::new(6_000)).await.unwrap();
        let n = |r: Reason| st.reasons.iter().find(|c| c.reason == r).unwrap().attempts;
        assert_eq!((n(Reason::Timeout), n(Reason::Oom), n(Reason::Lost)), (2, 1, 0), "the lost attempt now counts as oom");
        // Resubmission gives a fresh set of every count: one more time limit is one.
        assert_eq!(store.resubmit(&Selector::Reason(Reason::Timeout), false, Millis::new(7_000)).await.unwrap(), vec![a.job()]);
        let third = store.acquire(w, 1, 0, &policy, Millis::new(7_100)).await.unwrap()[0].clone();
        assert_eq!(third.job_id, a.job_id);
        store.release(w, &[third.lease()], Reason::Timeout, Millis::new(7_200)).await.unwrap();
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
            ttl_ms: Millis::new(1_000),
            restart_grace_ms: Millis::new(1_000),
        };
        store
            .submit(&noop_campaign("chk", 2), "", Millis::new(0))
            .await
            .unwrap();
        let local = store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    ..Default::default()
                },
                Millis::new(0),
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
        let in_slurm = store.register_worker(&slurm, Millis::new(0)).await.unwrap();
        let a = store
            .acquire(local, 1, 0, &policy, Millis::new(0))
            .await
            .unwrap()[0]
            .lease();
        let b = store
            .acquire(in_slurm, 1, 0, &policy, Millis::new(0))
            .await
            .unwrap()[0]
            .lease();
        assert_eq!(store.reap(Millis::new(5_000)).await.unwrap(), 2);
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
