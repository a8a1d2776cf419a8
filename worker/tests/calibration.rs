//! The kernel's builds timed and chosen as a worker does at its start (issue 33): every
//! build this CPU runs is timed at every batch shape, each shape runs its fastest, the
//! choice cannot change once made, and training under it gives the scalar reference's
//! bits. (One process, one choice: this file is its own test binary for that reason.)

use std::time::Duration;

use goodbody_common::engine::Engine;
use goodbody_common::job::scoring::Scoring;
use goodbody_common::job::training::{self, TrainingJob, TrainingSpec};
use goodbody_common::kernel::choice::{self, SHAPES};
use goodbody_common::kernel::Isa;
use goodbody_common::optim::{Budget, Method};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, Vec2};
use goodbody_worker::calibration;

fn train(design: Design, method: Method, scoring: Scoring) -> String {
    let spec = TrainingSpec {
        budget: Budget::steps(40),
        ..TrainingSpec::new(design, method)
    };
    let rng = Rng::for_job(
        5,
        &training::identity(&spec.design, spec.method, 2, spec.protocol),
    );
    let r = TrainingJob::scored(spec, rng, scoring)
        .expect("a valid spec")
        .run_to_end();
    serde_json::to_string(&r).expect("a result serializes")
}

#[test]
fn every_build_is_timed_each_shape_runs_its_fastest_and_the_bits_do_not_change() {
    let available: Vec<Isa> = Isa::ALL.into_iter().filter(|i| i.available()).collect();
    let c = calibration::install(None, &SHAPES, Duration::from_millis(200));
    assert!(c.forced.is_none());
    for &shape in &SHAPES {
        let at: Vec<_> = c
            .timings
            .iter()
            .filter(|t| t.trajectories == shape)
            .collect();
        for isa in &available {
            assert!(
                at.iter().any(|t| t.isa == *isa),
                "{} timed at {shape} trajectories",
                isa.name()
            );
        }
        assert!(at.iter().all(|t| t.lanes <= shape
            && t.ns_per_lane_step.is_finite()
            && t.ns_per_lane_step > 0.0));
        let fastest = at
            .iter()
            .map(|t| t.ns_per_lane_step)
            .fold(f64::INFINITY, f64::min);
        let (isa, lanes) = c.for_batch(shape).expect("a choice at every shape");
        let chosen = at
            .iter()
            .find(|t| t.isa == isa && t.lanes == lanes)
            .expect("the choice is a timing");
        assert_eq!(chosen.ns_per_lane_step, fastest);
    }
    assert!(c
        .summary()
        .split('+')
        .all(|n| available.iter().any(|i| i.name() == n)));
    // Installed once: a later install (a forced build) gets the first choice back.
    let again = calibration::install(Some(Isa::Baseline), &SHAPES, Duration::ZERO);
    assert!(std::ptr::eq(again, c));
    assert!(std::ptr::eq(choice::installed().unwrap(), c));
    // Training under the choice (every batch shape, one candidate to sixteen) gives the
    // scalar reference's bits.
    let design = Design {
        l1: Vec2::new(0.5, 0.0),
        l2: Vec2::new(0.0, -0.5),
    };
    for method in [
        Method::RandomSearch,
        Method::SeparableNes,
        Method::DeRand1Bin,
    ] {
        for batch in [1, 4, 6, 16] {
            let fast = Scoring {
                batch,
                ..Scoring::default()
            };
            assert_eq!(
                train(design, method, fast),
                train(design, method, Scoring::on(Engine::Reference)),
                "{method:?} with batch {batch}"
            );
        }
    }
}
