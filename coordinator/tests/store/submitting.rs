//! Submitting a campaign: stored once, in its order, and refused whole when a job changed.

use super::*;

use goodbody_coordinator::millis::Millis;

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
            counts(&store.submit(&first, "", Millis::new(0)).await.unwrap()),
            vec![(Phase::Noop, 4_500, 4_500)]
        );
        assert_eq!(
            counts(&store.submit(&first, "", Millis::new(0)).await.unwrap()),
            vec![(Phase::Noop, 4_500, 0)],
            "the same file again adds nothing"
        );
        let longer = noop_campaign("s", 5_000);
        assert_eq!(
            counts(&store.submit(&longer, "", Millis::new(0)).await.unwrap()),
            vec![(Phase::Noop, 5_000, 500)],
            "only the new jobs are added"
        );

        // A job listed twice counts once; listed twice with two specs, it is refused.
        let mut twice = noop_campaign("t", 3);
        twice.jobs.push(twice.jobs[1].clone());
        assert_eq!(
            counts(&store.submit(&twice, "", Millis::new(0)).await.unwrap()),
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
        let err = store
            .submit(&clash, "", Millis::new(0))
            .await
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("u:") && err.contains("different settings"),
            "{err}"
        );

        // A changed job late in a list refuses the submission, and nothing of it stays,
        // though the chunks before it had new jobs to add.
        let full = noop_campaign("v", 4_001);
        let mut last = full.clone();
        last.jobs = vec![full.jobs[4_000].clone()];
        store.submit(&last, "", Millis::new(0)).await.unwrap();
        let mut changed = full.clone();
        changed.jobs[4_000].spec = JobSpec::Noop {
            millis: 7,
            fail: false,
            panic: false,
            alloc_mb: 0,
        };
        let err = store
            .submit(&changed, "", Millis::new(0))
            .await
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(&format!("v:{}", full.jobs[4_000].identity))
                && err.contains("different settings"),
            "{err}"
        );
        assert_eq!(
            counts(&store.submit(&full, "", Millis::new(0)).await.unwrap()),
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
                Millis::new(0),
            )
            .await
            .unwrap();
        let leased: Vec<String> = store
            .acquire(w, 8, 0, &LeasePolicy::default(), Millis::new(1_000))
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
