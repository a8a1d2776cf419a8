//! The prose protocol is what training was before protocols existed, bit for bit: its
//! job identities, its stored specs, its checkpoints and its results. The values below
//! were printed by the code of commit 668dc4b (before the reference protocol) for six
//! prose jobs of every method: the identity, a hash of the job spec's JSON (as the
//! database stores it), the digest of the job's checkpoint after five steps, and a hash of
//! its output's JSON (as the database stores it).

use goodbody_common::checkpoint;
use goodbody_common::job::training::{self, Protocol, TrainingSpec};
use goodbody_common::job::{JobSpec, JobState};
use goodbody_common::optim::{Budget, Method};
use goodbody_common::rng::stable_hash;
use goodbody_common::sweep::Grid;

type Golden = (
    usize,
    &'static str,
    u64,
    &'static str,
    u64,
    &'static str,
    u64,
);

const GOLDEN: [Golden; 6] = [
    (
        6552,
        "random_search",
        1,
        "training/l1=0.5,0.5/l2=0.5,-0.5/random_search/seed=1",
        0x397ae8855d9ec207,
        "0c21308ca719921f",
        0xf5f653bacbb3aba4,
    ),
    (
        79,
        "generating_set_search",
        2,
        "training/l1=-0.5,-0.5/l2=0.5,0.375/generating_set_search/seed=2",
        0x689a4ffff7a74c67,
        "731e189e1724ed78",
        0xb48a0c948f8ec621,
    ),
    (
        3000,
        "separable_nes",
        3,
        "training/l1=0,-0.375/l2=-0.5,-0.125/separable_nes/seed=3",
        0xc356fe41442b2f61,
        "1820251eb4bf9b82",
        0xbd7c3ae6dcf0c4b6,
    ),
    (
        79,
        "de_rand_1_bin",
        4,
        "training/l1=-0.5,-0.5/l2=0.5,0.375/de_rand_1_bin/seed=4",
        0x2949a5fa2a04ae81,
        "b1ff203fdd47029a",
        0xd3c24667d668517f,
    ),
    (
        1234,
        "adaptive_de_rand_1_bin_radiuslimited",
        5,
        "training/l1=-0.375,0.25/l2=-0.25,-0.375/adaptive_de_rand_1_bin_radiuslimited/seed=5",
        0x3b00da1403c0fad8,
        "2a39c7fddd93837d",
        0xdba95f40e4451e58,
    ),
    (
        0,
        "de_rand_1_bin",
        1,
        "training/l1=-0.5,-0.5/l2=-0.5,-0.5/de_rand_1_bin/seed=1",
        0x45a4fba35b2d6755,
        "e6718cc5ec3940b3",
        0xee39fe7fe9ea5f58,
    ),
];

#[test]
fn prose_jobs_are_what_they_were_before_protocols_bit_for_bit() {
    let g = Grid::paper();
    for (d, method, seed, want_identity, want_spec, want_checkpoint, want_output) in GOLDEN {
        let method = Method::parse(method).unwrap();
        let design = g.design(d).unwrap();
        let spec = TrainingSpec {
            budget: Budget::steps(300),
            ..TrainingSpec::new(design, method)
        };
        assert_eq!(spec.protocol, Protocol::Prose);
        let identity = training::identity(&design, method, seed, Protocol::Prose);
        assert_eq!(identity, want_identity);
        let job = JobSpec::Training {
            design_index: d,
            sensor_points: 9,
            seed,
            spec,
        };
        let spec_json = serde_json::to_string(&job).unwrap();
        assert_eq!(
            stable_hash(spec_json.as_bytes()),
            want_spec,
            "{identity}: stored spec"
        );
        let mut state = JobState::start(&job, 1, &identity).unwrap();
        for _ in 0..5 {
            state.step();
        }
        let bytes = state.checkpoint();
        assert_eq!(
            checkpoint::digest(&bytes),
            want_checkpoint,
            "{identity}: checkpoint"
        );
        // And the old checkpoint resumes to the same output.
        let mut resumed = JobState::resume(&job, &bytes).unwrap();
        while !state.step() {}
        while !resumed.step() {}
        let out = serde_json::to_string(&state.output().unwrap()).unwrap();
        assert_eq!(
            stable_hash(out.as_bytes()),
            want_output,
            "{identity}: output"
        );
        assert_eq!(
            out,
            serde_json::to_string(&resumed.output().unwrap()).unwrap()
        );
    }
}

/// A reference-protocol job checkpoints in its own form and resumes from any step to the
/// uninterrupted run; its output carries the reference's statistics.
#[test]
fn reference_jobs_resume_from_their_checkpoints_to_the_same_run() {
    let g = Grid::paper();
    for (d, method, seed) in [
        (6552usize, Method::DeRand2Bin, 1u64),
        (79, Method::GeneratingSetSearch, 2),
        (3000, Method::SeparableNes, 3),
        (0, Method::RandomSearch, 1),
    ] {
        let design = g.design(d).unwrap();
        let spec = TrainingSpec::of_protocol(design, method, Protocol::Reference);
        let identity = training::identity(&design, method, seed, Protocol::Reference);
        assert!(identity.ends_with("/reference"));
        let job = JobSpec::Training {
            design_index: d,
            sensor_points: 9,
            seed,
            spec,
        };
        let mut whole = JobState::start(&job, 1, &identity).unwrap();
        while !whole.step() {}
        let want = serde_json::to_string(&whole.output().unwrap()).unwrap();
        for cut in [1, 7, 40] {
            let mut part = JobState::start(&job, 1, &identity).unwrap();
            for _ in 0..cut {
                part.step();
            }
            let mut resumed = JobState::resume(&job, &part.checkpoint()).unwrap();
            while !resumed.step() {}
            let got = serde_json::to_string(&resumed.output().unwrap()).unwrap();
            assert_eq!(got, want, "{identity}: resumed after step {cut}");
        }
        let Some(goodbody_common::job::JobOutput::Training(t)) = whole.output() else {
            panic!()
        };
        let r = &t.result;
        assert_eq!(r.censored_as, Some(500), "{identity}");
        assert!(!r.best_log.is_empty(), "{identity}");
        match r.evals_to_success {
            // The run stopped at the step whose best candidate solves all four: the last
            // row of the log is that candidate, and the first solver came no later.
            Some(n) => {
                let last = r.best_log.last().unwrap();
                assert_eq!((last.solved, last.evaluation), (4, n), "{identity}");
                assert!(
                    r.first_candidate_success.is_some_and(|f| f <= n),
                    "{identity}"
                );
                assert_eq!(r.evaluations, n, "{identity}: stopped at that step");
            }
            // Censored: more than 500 evaluations, at most one step's worth more.
            None => assert!((501..=506).contains(&r.evaluations), "{identity}: {r:?}"),
        }
    }
}
