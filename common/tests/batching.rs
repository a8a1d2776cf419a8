//! Training with candidates scored ahead in kernel batches (issue 20) is the
//! one-at-a-time run bit for bit: every step's state (and so every checkpoint), the
//! evaluation counts, the stop rules, the trace and the best candidate, for every
//! method, for runs that succeed inside the first batch, late, and never; and a job
//! resumed from a checkpoint cut in the middle of a batch finishes as the unbatched run.

use goodbody_common::checkpoint;
use goodbody_common::engine::Engine;
use goodbody_common::job::cohort;
use goodbody_common::job::scoring::Scoring;
use goodbody_common::job::training::{self, Protocol, TrainingJob, TrainingSpec, CHECKPOINT_KIND};
use goodbody_common::kernel::Isa;
use goodbody_common::optim::{Budget, Method, StopReason};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, SimParams, Vec2};

/// The five training methods with a seed each (baseline body, 150 steps, the paper's
/// simulation) whose run succeeds early, late and never (found by running them).
const CASES: [(Method, [u64; 3]); 5] = [
    (Method::RandomSearch, [20, 14, 1]),
    (Method::GeneratingSetSearch, [29, 2, 1]),
    (Method::SeparableNes, [39, 40, 3]),
    (Method::DeRand1Bin, [22, 39, 1]),
    (Method::AdaptiveDeRand1BinRadiuslimited, [29, 20, 1]),
];

fn spec(method: Method, budget: Budget) -> TrainingSpec {
    TrainingSpec {
        budget,
        params: SimParams::reference(),
        ..TrainingSpec::new(Design::baseline(), method)
    }
}

fn job(spec: &TrainingSpec, seed: u64, batch: usize) -> TrainingJob {
    let rng = Rng::for_job(
        1,
        &training::identity(&spec.design, spec.method, seed, spec.protocol),
    );
    TrainingJob::scored(
        spec.clone(),
        rng,
        Scoring {
            batch,
            ..Scoring::default()
        },
    )
    .unwrap()
}

/// Steps the two jobs side by side and checks their states (what a checkpoint
/// carries) after every step; returns the number of steps.
fn lockstep(one: &mut TrainingJob, batched: &mut TrainingJob, what: &str) -> u64 {
    assert_eq!(
        checkpoint::encode(CHECKPOINT_KIND, one),
        checkpoint::encode(CHECKPOINT_KIND, batched),
        "{what}: set-up"
    );
    let mut steps = 0;
    loop {
        let (a, b) = (one.step(), batched.step());
        steps += 1;
        assert_eq!(a, b, "{what}: finished at different steps");
        assert!(one == batched, "{what}: state differs after step {steps}");
        if steps % 16 == 7 || a {
            assert_eq!(
                checkpoint::encode(CHECKPOINT_KIND, one),
                checkpoint::encode(CHECKPOINT_KIND, batched),
                "{what}: checkpoint after step {steps}"
            );
        }
        if a {
            return steps;
        }
    }
}

#[test]
fn batched_runs_are_the_one_at_a_time_runs_for_every_method_early_late_and_never() {
    for (method, seeds) in CASES {
        let spec = spec(method, Budget::steps(150));
        for (seed, case) in seeds.into_iter().zip(["early", "late", "never"]) {
            let mut one = job(&spec, seed, 1);
            let want = {
                let mut reference = one.clone();
                reference.run_to_end()
            };
            // The case is what its name says, so that each is really exercised.
            match case {
                "early" => assert!(
                    want.evals_to_success.is_some_and(|n| n <= 16),
                    "{method} seed {seed}: {want:?}"
                ),
                "late" => assert!(
                    want.evals_to_success.is_some_and(|n| n > 100),
                    "{method} seed {seed}: {want:?}"
                ),
                _ => assert!(
                    want.censored && want.stop_reason == StopReason::MaxSteps,
                    "{method} seed {seed}: {want:?}"
                ),
            }
            for batch in [16, 5] {
                let mut batched = job(&spec, seed, batch);
                let what = format!("{method} seed {seed} ({case}), batch {batch}");
                lockstep(&mut one.clone(), &mut batched, &what);
                let got = batched.result().unwrap();
                assert_eq!(got, want, "{what}");
                assert_eq!(
                    serde_json::to_string(&got).unwrap(),
                    serde_json::to_string(&want).unwrap(),
                    "{what}"
                );
                let (predicted, used) = batched.lookahead_use();
                assert!(
                    used > 0 && predicted >= used,
                    "{what}: the batches were used ({predicted} scored ahead, {used} used)"
                );
            }
            one.run_to_end();
        }
    }
}

#[test]
fn evaluation_budgets_and_runs_past_the_first_success_count_as_one_at_a_time() {
    // An evaluation budget that ends inside a batch, and a run that goes on after its
    // first success (so the success sits inside a batch whose later candidates count).
    for (method, seeds) in CASES {
        let mut spec = spec(method, Budget::evals(61));
        spec.stop_at_success = false;
        let seed = seeds[0];
        let want = job(&spec, seed, 1).run_to_end();
        assert!(want.evals_to_success.is_some(), "{method}: {want:?}");
        assert_eq!(
            want.stop_reason,
            StopReason::MaxEvaluations,
            "{method}: {want:?}"
        );
        let got = job(&spec, seed, 16).run_to_end();
        assert_eq!(got, want, "{method} seed {seed}");
    }
}

#[test]
fn a_job_resumed_from_a_checkpoint_cut_inside_a_batch_finishes_as_the_unbatched_run() {
    for (method, seeds) in CASES {
        let spec = spec(method, Budget::steps(150));
        let seed = seeds[1];
        let want = job(&spec, seed, 1).run_to_end();
        // Steps 1..15 end inside random search's and DE's first batch of 16; 23 and 41
        // inside later ones.
        for cut in [1usize, 3, 7, 15, 23, 41] {
            let mut batched = job(&spec, seed, 16);
            for _ in 0..cut {
                batched.step();
            }
            let bytes = checkpoint::encode(CHECKPOINT_KIND, &batched);
            let mut resumed: TrainingJob = checkpoint::decode(CHECKPOINT_KIND, &bytes).unwrap();
            let got = resumed.run_to_end();
            assert_eq!(
                got, want,
                "{method} seed {seed}: resumed after step {cut} on the default scoring"
            );
            let mut resumed: TrainingJob = checkpoint::decode(CHECKPOINT_KIND, &bytes).unwrap();
            resumed.set_scoring(Scoring {
                batch: 1,
                ..Scoring::default()
            });
            assert_eq!(
                resumed.run_to_end(),
                want,
                "{method} seed {seed}: resumed after step {cut}, one at a time"
            );
        }
    }
}

#[test]
fn every_instruction_set_and_the_reference_engine_give_the_same_batched_run() {
    let coincident = Design::new(Vec2::new(0.0, 0.0), Vec2::new(0.0, 0.0));
    for (method, seeds) in CASES {
        for design in [Design::baseline(), coincident] {
            let spec = TrainingSpec {
                budget: Budget::steps(40),
                params: SimParams::reference(),
                ..TrainingSpec::new(design, method)
            };
            let run = |scoring: Scoring| {
                let rng = Rng::for_job(
                    1,
                    &training::identity(&design, method, seeds[1], Protocol::Prose),
                );
                TrainingJob::scored(spec.clone(), rng, scoring)
                    .unwrap()
                    .run_to_end()
            };
            let want = run(Scoring {
                batch: 1,
                ..Scoring::default()
            });
            for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                assert_eq!(
                    run(Scoring {
                        isa,
                        ..Scoring::default()
                    }),
                    want,
                    "{method} on {design:?}, {}",
                    isa.name()
                );
            }
            assert_eq!(
                run(Scoring {
                    engine: Engine::Reference,
                    ..Scoring::default()
                }),
                want,
                "{method}: reference engine"
            );
        }
    }
}

/// Several runs stepped as one cohort (issue 33, point 3): every case above, two runs
/// of another body and two of the reference protocol share lane groups, and each run is
/// its one-at-a-time run after every round of steps, in its checkpoints and its result;
/// a run cut out of the cohort by a checkpoint finishes alone as the same run.
#[test]
fn runs_scored_together_in_a_cohort_are_each_the_one_at_a_time_run() {
    let other = Design::new(Vec2::new(-0.25, 0.125), Vec2::new(0.375, -0.5));
    let mut specs: Vec<(TrainingSpec, u64)> = CASES
        .iter()
        .flat_map(|(method, seeds)| {
            seeds
                .iter()
                .map(move |&seed| (spec(*method, Budget::steps(150)), seed))
        })
        .collect();
    for method in [Method::SeparableNes, Method::DeRand1Bin] {
        specs.push((
            TrainingSpec {
                budget: Budget::steps(60),
                ..TrainingSpec::new(other, method)
            },
            4,
        ));
    }
    for method in [Method::RandomSearch, Method::DeRand2Bin] {
        specs.push((
            TrainingSpec::of_protocol(Design::baseline(), method, Protocol::Reference),
            2,
        ));
    }
    let mut alone: Vec<TrainingJob> = specs.iter().map(|(s, seed)| job(s, *seed, 1)).collect();
    let mut together: Vec<TrainingJob> = specs.iter().map(|(s, seed)| job(s, *seed, 16)).collect();
    let mut cut = None;
    let mut rounds = 0;
    loop {
        let mut members: Vec<&mut TrainingJob> = together.iter_mut().collect();
        let calls = cohort::prepare(&mut members).calls;
        assert!(
            calls <= 2,
            "one kernel call per body, not per run: {calls} in round {rounds}"
        );
        let finished = cohort::step(&mut members);
        rounds += 1;
        for (k, (a, b)) in alone.iter_mut().zip(&together).enumerate() {
            if !a.is_done() {
                a.step();
            }
            assert!(*a == *b, "run {k}: state differs after round {rounds}");
            if rounds % 16 == 5 {
                assert_eq!(
                    checkpoint::encode(CHECKPOINT_KIND, a),
                    checkpoint::encode(CHECKPOINT_KIND, b),
                    "run {k}: checkpoint after round {rounds}"
                );
            }
        }
        if rounds == 7 {
            cut = Some(checkpoint::encode(CHECKPOINT_KIND, &together[13]));
        }
        if finished {
            break;
        }
    }
    assert!(alone.iter().all(TrainingJob::is_done));
    for (k, (a, b)) in alone.iter().zip(&together).enumerate() {
        assert_eq!(a.result(), b.result(), "run {k}");
        let (predicted, used) = b.lookahead_use();
        assert!(
            used > 0 && predicted >= used,
            "run {k} used scores computed together ({predicted} ahead, {used} used)"
        );
    }
    let mut resumed: TrainingJob =
        checkpoint::decode(CHECKPOINT_KIND, &cut.expect("cut in round 7")).unwrap();
    assert_eq!(
        resumed.run_to_end(),
        alone[13].result().unwrap(),
        "a run resumed alone from a checkpoint taken inside the cohort"
    );
}
