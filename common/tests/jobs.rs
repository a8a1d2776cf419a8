//! Training and co-optimization jobs (model.md §4–6): outcomes, determinism and
//! checkpoint-resume bit identity of whole jobs.

use goodbody_common::checkpoint;
use goodbody_common::engine::Engine;
use goodbody_common::job::coopt::{self, CooptJob, CooptSpec, Variant};
use goodbody_common::job::training::{self, Protocol, TrainingJob, TrainingSpec, CHECKPOINT_KIND};
use goodbody_common::optim::{Budget, Method, StopReason};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, SimParams, Vec2};

fn short_params() -> SimParams {
    SimParams {
        steps: 2000,
        ..SimParams::reference()
    }
}

fn training_job(
    design: Design,
    method: Method,
    budget: Budget,
    params: SimParams,
    seed: u64,
) -> TrainingJob {
    let spec = TrainingSpec {
        budget,
        params,
        ..TrainingSpec::new(design, method)
    };
    TrainingJob::new(
        spec,
        Rng::for_job(
            1,
            &training::identity(&design, method, seed, Protocol::Prose),
        ),
    )
    .unwrap()
}

#[test]
fn coincident_sensors_are_censored_at_the_budget_and_the_same_seed_gives_identical_json() {
    let p = Vec2::new(0.0, 0.0);
    let design = Design::new(p, p);
    let run = || {
        training_job(
            design,
            Method::RandomSearch,
            Budget::steps(300),
            SimParams::reference(),
            1,
        )
        .run_to_end()
    };
    let a = run();
    assert!(a.censored && a.evals_to_success.is_none());
    assert_eq!(a.evaluations, 301);
    assert_eq!(a.stop_reason, StopReason::MaxSteps);
    let b = run();
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    let other = training_job(
        design,
        Method::RandomSearch,
        Budget::steps(300),
        SimParams::reference(),
        2,
    )
    .run_to_end();
    assert_ne!(
        a.best_weights, other.best_weights,
        "another seed is another run"
    );
}

#[test]
fn training_on_the_baseline_body_finds_a_full_solution_and_stops_there() {
    let r = training_job(
        Design::baseline(),
        Method::DeRand1Bin,
        Budget::default(),
        SimParams::reference(),
        1,
    )
    .run_to_end();
    let at = r
        .evals_to_success
        .expect("DE solves the baseline body within its default budget");
    assert!(!r.censored);
    assert_eq!(r.stop_reason, StopReason::GoalReached);
    assert!(
        r.evaluations >= at && r.evaluations <= at + 1,
        "stops in the step of the first success"
    );
    // The trace is a strictly improving sequence of best losses.
    for w in r.trace.windows(2) {
        assert!(w[1].evaluation > w[0].evaluation && w[1].best_loss < w[0].best_loss);
    }
    assert_eq!(r.trace.last().unwrap().best_loss, r.best_loss);
    // The best weights really have the best loss (training scores with the fast kernel;
    // the scalar reference agrees up to the kernel's last-ulp sine/cosine differences).
    let policy = goodbody_common::sim::Policy::new(r.best_weights[0], r.best_weights[1]);
    let stop = goodbody_common::sim::Stop::Exact;
    let fast = goodbody_common::kernel::score_policy(
        &Design::baseline(),
        &policy,
        &SimParams::reference(),
        stop,
    );
    assert_eq!(
        fast.iter().map(|o| o.min_distance).sum::<f64>(),
        r.best_loss
    );
    let scalar = goodbody_common::sim::simulate_all(
        &Design::baseline(),
        &policy,
        &SimParams::reference(),
        stop,
    );
    let scalar_loss: f64 = scalar.iter().map(|o| o.min_distance).sum();
    assert!(
        (scalar_loss - r.best_loss).abs() <= 1e-9 * r.best_loss,
        "{scalar_loss} vs {}",
        r.best_loss
    );
}

#[test]
fn a_whole_training_job_resumes_bit_identically_for_every_method() {
    for method in Method::TRAINING
        .into_iter()
        .chain([Method::AdaptiveDeRand1BinRadiuslimited])
    {
        let fresh = || {
            training_job(
                Design::baseline(),
                method,
                Budget::steps(40),
                short_params(),
                3,
            )
        };
        let mut reference = fresh();
        let want = reference.run_to_end();
        for cut in [0usize, 1, 2, 17, 39] {
            let mut job = fresh();
            for _ in 0..cut {
                job.step();
            }
            let bytes = checkpoint::encode(CHECKPOINT_KIND, &job);
            let mut resumed: TrainingJob = checkpoint::decode(CHECKPOINT_KIND, &bytes).unwrap();
            let got = resumed.run_to_end();
            assert_eq!(got, want, "{method} resumed after step {cut}");
            assert_eq!(
                serde_json::to_string(&got).unwrap(),
                serde_json::to_string(&want).unwrap()
            );
        }
    }
}

fn coopt_job(variant: Variant, seed: u64) -> CooptJob {
    let mut spec = CooptSpec::new(variant);
    spec.borg.budget = Budget::evals(150);
    spec.params = short_params();
    spec.dtw_stride = 20;
    CooptJob::new(spec, Rng::for_job(1, &coopt::identity(variant, seed))).unwrap()
}

#[test]
fn a_whole_coopt_job_resumes_bit_identically() {
    for variant in Variant::ALL {
        let mut reference = coopt_job(variant, 4);
        let want = reference.run_to_end();
        assert!((151..=152).contains(&want.evaluations));
        assert_eq!(
            want.best_genome.len(),
            if variant == Variant::Baseline { 2 } else { 6 }
        );
        assert_eq!(want.best_objectives.len(), variant.objectives());
        assert_eq!(want.trace.len() as u64, want.steps);
        assert!(!want.dtw.is_empty());
        for cut in [0usize, 1, 2, 40] {
            let mut job = coopt_job(variant, 4);
            for _ in 0..cut {
                job.step();
            }
            let bytes = checkpoint::encode(coopt::CHECKPOINT_KIND, &job);
            let mut resumed: CooptJob = checkpoint::decode(coopt::CHECKPOINT_KIND, &bytes).unwrap();
            assert_eq!(
                resumed.run_to_end(),
                want,
                "{variant} resumed after step {cut}"
            );
        }
    }
}

#[test]
fn coopt_trace_follows_the_reference_row() {
    let r = coopt_job(Variant::Coopt, 5).run_to_end();
    for t in &r.trace {
        assert!(t.best <= t.mean && t.mean <= t.worst);
        assert!(t.solved <= 4);
    }
    let last = r.trace.last().unwrap();
    assert_eq!(last.evaluation, r.evaluations);
    let solved = r.best_objectives.iter().filter(|&&o| o < 0.075).count() as u8;
    assert_eq!(last.solved, solved);
    if let Some(at) = r.evals_to_success {
        assert!(at <= r.evaluations && !r.censored);
    }
    for d in &r.dtw {
        assert!(d.score.is_finite() && d.score >= 0.0);
    }
}

#[test]
fn job_specs_with_bad_values_are_refused() {
    let bad = Design::new(Vec2::new(0.7, 0.0), Vec2::new(0.0, 0.0));
    let spec = TrainingSpec::new(bad, Method::RandomSearch);
    assert!(TrainingJob::new(spec, Rng::seed(1)).is_err());
    let spec = TrainingSpec::new(Design::baseline(), Method::BorgMoea);
    assert!(TrainingJob::new(spec, Rng::seed(1)).is_err());
    let mut spec = CooptSpec::new(Variant::Coopt);
    spec.dtw_stride = 0;
    assert!(CooptJob::new(spec, Rng::seed(1)).is_err());
    assert!(checkpoint::decode::<TrainingJob>(CHECKPOINT_KIND, b"GBCK\x01\x00garbage").is_err());
}

#[test]
fn engines_with_the_same_sine_give_the_same_training_and_coopt_runs() {
    let coincident = Design::new(Vec2::new(0.0, 0.0), Vec2::new(0.0, 0.0));
    for method in Method::ALL.into_iter().filter(|m| m.is_single_objective()) {
        for design in [Design::baseline(), coincident] {
            let run = |engine: Engine| {
                let spec = TrainingSpec {
                    budget: Budget::steps(40),
                    params: short_params(),
                    ..TrainingSpec::new(design, method)
                };
                let mut job = TrainingJob::on_engine(
                    spec,
                    Rng::for_job(1, &training::identity(&design, method, 3, Protocol::Prose)),
                    engine,
                )
                .unwrap();
                serde_json::to_string(&job.run_to_end()).unwrap()
            };
            assert_eq!(
                run(Engine::Fast),
                run(Engine::Reference),
                "{method} on {design:?}: kernel against the scalar reference"
            );
            assert_eq!(
                run(Engine::FastLibm),
                run(Engine::ReferenceLibm),
                "{method} on {design:?}: the same on libm"
            );
        }
    }
    for variant in [Variant::Coopt, Variant::Baseline] {
        let run = |engine: Engine| {
            let mut spec = CooptSpec::new(variant);
            spec.borg.budget = Budget::evals(60);
            spec.params = short_params();
            spec.dtw_stride = 20;
            let mut job =
                CooptJob::on_engine(spec, Rng::for_job(1, &coopt::identity(variant, 2)), engine)
                    .unwrap();
            serde_json::to_string(&job.run_to_end()).unwrap()
        };
        assert_eq!(
            run(Engine::Fast),
            run(Engine::Reference),
            "{variant}: kernel against the scalar reference"
        );
    }
}

/// A co-optimization job that sweeps its final body: the sweep is the sweep phase's of
/// the final genome's body, the job resumes bit-identically from any step (the sweep
/// runs after the last Borg step's checkpoint), and a checkpoint of a job without the
/// sweep is not taken for one with it.
#[test]
fn a_coopt_job_sweeps_its_final_body_and_resumes_bit_identically() {
    use goodbody_common::job::{JobOutput, JobSpec, JobState};
    use goodbody_common::sweep::{self, Grid};
    let grid = Grid::new(9, 11).unwrap();
    let mut spec = CooptSpec::new(Variant::Coopt);
    spec.borg.budget = Budget::evals(120);
    spec.params = short_params();
    spec.dtw_stride = 50;
    let with = JobSpec::Coopt {
        seed: 3,
        spec: spec.clone(),
        sweep_final_body: Some(grid),
    };
    let identity = coopt::identity(Variant::Coopt, 3);
    let run = |state: &mut JobState| -> JobOutput {
        while !state.step() {}
        state.output().unwrap()
    };
    let mut first = JobState::start(&with, 1, &identity).unwrap();
    let JobOutput::Coopt(out) = run(&mut first) else {
        panic!("not a coopt output")
    };
    let body = out.final_body.clone().expect("the final body was swept");
    let (design, _) = Variant::Coopt.decode(&out.result.best_genome);
    let direct = sweep::sweep_design(&design, &grid, &spec.params);
    assert_eq!((body.l1, body.l2), (design.l1, design.l2));
    assert_eq!(body.g, direct.g);
    assert_eq!(body.g.iter().sum::<u64>(), 121);
    assert_eq!(body.m_l.to_bits(), direct.m_l.to_bits());
    assert_eq!(body.m_ci.to_bits(), direct.m_ci.to_bits());
    // The same run as the job without the sweep.
    let without = JobSpec::Coopt {
        seed: 3,
        spec,
        sweep_final_body: None,
    };
    let mut plain = JobState::start(&without, 1, &identity).unwrap();
    let JobOutput::Coopt(plain_out) = run(&mut plain) else {
        panic!("not a coopt output")
    };
    assert_eq!(plain_out.result, out.result);
    assert_eq!(plain_out.final_body, None);
    // Resume from the start, mid-run, and around the end of the Borg run and the sweep.
    let mut steps = 0;
    let mut s = JobState::start(&with, 1, &identity).unwrap();
    while !s.step() {
        steps += 1;
    }
    for cut in [0, 1, steps / 2, steps - 2, steps - 1, steps] {
        let mut job = JobState::start(&with, 1, &identity).unwrap();
        for _ in 0..cut {
            job.step();
        }
        let mut resumed = JobState::resume(&with, &job.checkpoint()).unwrap();
        assert_eq!(
            run(&mut resumed),
            JobOutput::Coopt(out.clone()),
            "resumed after step {cut}"
        );
        if cut == 0 {
            assert!(JobState::resume(&without, &job.checkpoint()).is_err());
            let other = JobState::start(&without, 1, &identity).unwrap();
            assert!(JobState::resume(&with, &other.checkpoint()).is_err());
        }
    }
    // The spec's JSON names the grid only when the sweep is asked for.
    let json = serde_json::to_string(&without).unwrap();
    assert!(!json.contains("sweep_final_body"), "{json}");
    assert!(serde_json::to_string(&with)
        .unwrap()
        .contains("sweep_final_body"));
}
