//! The allocations `coordctl alloc` records, against a real SQLite file with time given
//! explicitly: one allocator at a time (claim, staleness, take-over, release, fencing of a
//! superseded one), names from the database's tag, each array's workers and leases, and
//! failed allocations in a row.

use goodbody_coordinator::lease::LeasePolicy;
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::records::{Allocation, AllocationState, SlurmIds, WorkerRegistration};
use goodbody_coordinator::store::Store;
use goodbody_test_support::{noop_campaign, rt, Scratch};

fn intent(tasks: u32) -> Allocation {
    Allocation {
        id: 0,
        name: String::new(),
        slurm_job_id: String::new(),
        tasks,
        cpus_per_task: 2,
        state: AllocationState::Submitting,
        submitted_ms: 0,
        ended_ms: 0,
        message: String::new(),
        workers: 0,
        leases: 0,
    }
}

#[test]
fn one_allocator_at_a_time_and_a_superseded_one_is_fenced() {
    rt().block_on(async {
        let scratch = Scratch::new("alloc-claim");
        let store = Store::open(&scratch.path("c.db")).await.unwrap();
        let first = store
            .claim_allocator("login1:100", Millis::new(6_000), false, Millis::new(1_000))
            .await
            .unwrap();
        store
            .allocator_view(first, Millis::new(2_000))
            .await
            .unwrap();
        // Seen 3 s ago with a 6 s window: another is refused, naming the holder.
        let e = store
            .claim_allocator("login2:200", Millis::new(6_000), false, Millis::new(5_000))
            .await
            .unwrap_err()
            .to_string();
        assert!(e.contains("login1:100") && e.contains("--take-over"), "{e}");
        // Once stale it may claim; or at once with take_over.
        let second = store
            .claim_allocator("login2:200", Millis::new(6_000), true, Millis::new(5_000))
            .await
            .unwrap();
        assert!(second > first);
        // The superseded allocator can neither look nor write.
        assert!(store
            .allocator_view(first, Millis::new(5_100))
            .await
            .unwrap_err()
            .to_string()
            .contains("superseded"));
        assert!(store
            .put_allocation(first, &intent(1), Millis::new(5_100))
            .await
            .is_err());
        // A superseded allocator's release changes nothing; the holder's frees the claim.
        store.release_allocator(first).await.unwrap();
        assert!(store
            .claim_allocator("login3:300", Millis::new(6_000), false, Millis::new(6_000))
            .await
            .is_err());
        store.release_allocator(second).await.unwrap();
        let third = store
            .claim_allocator("login3:300", Millis::new(6_000), false, Millis::new(6_000))
            .await
            .unwrap();
        // Stale without a release: the next claims after the window.
        store
            .allocator_view(third, Millis::new(7_000))
            .await
            .unwrap();
        assert!(store
            .claim_allocator("login4:400", Millis::new(6_000), false, Millis::new(12_999))
            .await
            .is_err());
        assert!(store
            .claim_allocator("login4:400", Millis::new(6_000), false, Millis::new(13_000))
            .await
            .is_ok());
        store.close().await;
    });
}

#[test]
fn allocations_carry_their_workers_leases_and_failures_in_a_row() {
    rt().block_on(async {
        let scratch = Scratch::new("alloc-rows");
        let store = Store::open(&scratch.path("c.db")).await.unwrap();
        store
            .submit(&noop_campaign("a", 5), "", Millis::new(0))
            .await
            .unwrap();
        let epoch = store
            .claim_allocator("login:1", Millis::new(10_000), false, Millis::new(0))
            .await
            .unwrap();
        let view = store.allocator_view(epoch, Millis::new(0)).await.unwrap();
        assert_eq!(
            (
                view.pending,
                view.leased,
                view.any_finished,
                view.open.len()
            ),
            (5, 0, false, 0)
        );
        // Recorded before its sbatch: named from the database's tag and its id.
        let a = store
            .put_allocation(epoch, &intent(3), Millis::new(100))
            .await
            .unwrap();
        assert_eq!(a.name, format!("goodbody-{}-{}", view.tag, a.id));
        assert_eq!(
            (a.state, a.submitted_ms),
            (AllocationState::Submitting, 100)
        );
        store
            .put_allocation(
                epoch,
                &Allocation {
                    slurm_job_id: "700".into(),
                    state: AllocationState::Queued,
                    ..a
                },
                Millis::new(200),
            )
            .await
            .unwrap();
        // Two of its workers register; one holds two leases.
        let slurm = SlurmIds {
            job_id: "701".into(),
            array_job_id: "700".into(),
            array_task_id: "0".into(),
            restart_count: 0,
        };
        let w = store
            .register_worker(
                &WorkerRegistration {
                    threads: 2,
                    slurm: slurm.clone(),
                    ..Default::default()
                },
                Millis::new(300),
            )
            .await
            .unwrap();
        store
            .register_worker(
                &WorkerRegistration {
                    threads: 2,
                    slurm: SlurmIds {
                        array_task_id: "1".into(),
                        ..slurm
                    },
                    ..Default::default()
                },
                Millis::new(300),
            )
            .await
            .unwrap();
        store
            .acquire(w, 2, 0, &LeasePolicy::default(), Millis::new(400))
            .await
            .unwrap();
        let view = store.allocator_view(epoch, Millis::new(500)).await.unwrap();
        assert_eq!((view.pending, view.leased), (3, 2));
        assert_eq!(
            (view.open[0].workers, view.open[0].leases),
            (2, 2),
            "{:?}",
            view.open
        );
        // Two allocations that start no worker in a row: counted, with the latest's time;
        // the one that did start does not count, and reset the count when it ended.
        let f1 = store
            .put_allocation(epoch, &intent(1), Millis::new(600))
            .await
            .unwrap();
        store
            .put_allocation(
                epoch,
                &Allocation {
                    state: AllocationState::SubmitFailed,
                    message: "sbatch: error".into(),
                    ..f1
                },
                Millis::new(610),
            )
            .await
            .unwrap();
        let f2 = store
            .put_allocation(epoch, &intent(1), Millis::new(700))
            .await
            .unwrap();
        store
            .put_allocation(
                epoch,
                &Allocation {
                    slurm_job_id: "800".into(),
                    state: AllocationState::FailedToStart,
                    ..f2
                },
                Millis::new(710),
            )
            .await
            .unwrap();
        let view = store.allocator_view(epoch, Millis::new(800)).await.unwrap();
        assert_eq!(
            (
                view.failures_in_a_row,
                view.last_failure_ms,
                view.open.len()
            ),
            (2, 700, 1)
        );
        // A later allocation whose worker registers ends the run of failures.
        let ok = store
            .put_allocation(epoch, &intent(1), Millis::new(900))
            .await
            .unwrap();
        store
            .put_allocation(
                epoch,
                &Allocation {
                    slurm_job_id: "900".into(),
                    state: AllocationState::Running,
                    ..ok
                },
                Millis::new(910),
            )
            .await
            .unwrap();
        assert_eq!(
            store
                .allocator_view(epoch, Millis::new(920))
                .await
                .unwrap()
                .failures_in_a_row,
            2,
            "running, but no worker yet"
        );
        let s = SlurmIds {
            job_id: "901".into(),
            array_job_id: "900".into(),
            array_task_id: "0".into(),
            restart_count: 0,
        };
        store
            .register_worker(
                &WorkerRegistration {
                    threads: 1,
                    slurm: s,
                    ..Default::default()
                },
                Millis::new(930),
            )
            .await
            .unwrap();
        assert_eq!(
            store
                .allocator_view(epoch, Millis::new(940))
                .await
                .unwrap()
                .failures_in_a_row,
            0
        );
        // Status counts allocations per state.
        let st = store
            .status(Default::default(), Millis::new(90_000), Millis::new(1_000))
            .await
            .unwrap();
        let counts: Vec<(String, u64)> = st
            .allocations
            .iter()
            .map(|c| (c.state.to_string(), c.count))
            .collect();
        assert_eq!(
            counts,
            [
                ("queued".to_string(), 1),
                ("running".into(), 1),
                ("failed_to_start".into(), 1),
                ("submit_failed".into(), 1)
            ]
        );
        // Bad writes are refused.
        assert!(
            store
                .put_allocation(epoch, &intent(0), Millis::new(1_000))
                .await
                .is_err(),
            "no tasks"
        );
        assert!(
            store
                .put_allocation(
                    epoch,
                    &Allocation {
                        id: 9_999,
                        ..intent(1)
                    },
                    Millis::new(1_000)
                )
                .await
                .is_err(),
            "no such allocation"
        );
        store.close().await;
    });
}
