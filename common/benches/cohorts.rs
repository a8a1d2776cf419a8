//! The paper campaign's training at the reference protocol, one run at a time against
//! runs scored together in cohorts (issue 33, point 3), on one thread.
//!
//! Draws `--designs D` designs of the paper's grid with a fixed seed (or takes the `D`
//! designs from index `--first F` on) and runs their 40 jobs each of
//! `campaigns/paper.toml` (the four reference methods × seeds 1–10, the campaign's seed
//! 1, so each run is the campaign's own job), design after design, three ways, in
//! `--rounds R` rounds (default 2), the ways in a different order each round:
//!
//! - `one`: each run alone, as a worker runs a job today (its own lookahead batches);
//! - `method`: a cohort of 10 (one method's seeds to start with);
//! - `design`: a cohort of 40 (the design's runs to start with);
//!
//! in a cohort, each finished run's place is taken by the next, as a worker's thread
//! takes its next lease, so the design's last runs share their batches with the next
//! design's first (each body its own kernel call).
//!
//! Every way must give the same results bit for bit (checked here, as
//! `common/tests/batching.rs` checks checkpoints). Prints the thread's CPU seconds per
//! way and ISA, and the campaign's training projected from them (262,440 jobs).
//!
//! Run: `cargo bench -p goodbody-common --bench cohorts -- [--designs D] [--first F]
//! [--rounds R] [--isa I]`.

use goodbody_common::job::cohort;
use goodbody_common::job::scoring::Scoring;
use goodbody_common::job::training::{self, Protocol, TrainingJob, TrainingResult, TrainingSpec};
use goodbody_common::kernel::Isa;
use goodbody_common::optim::Method;
use goodbody_common::rng::Rng;
use goodbody_common::sim::Design;
use goodbody_common::sweep::Grid;

mod support;
use support::{arg, isa_arg};

/// Training jobs of `campaigns/paper.toml` (6561 designs × 4 methods × 10 seeds).
const PAPER_TRAINING_JOBS: f64 = 262_440.0;
/// Seeds per (design, method) at the reference protocol.
const SEEDS: u64 = 10;

fn jobs(design: &Design, methods: &[Method], scoring: Scoring) -> Vec<TrainingJob> {
    methods
        .iter()
        .flat_map(|&m| (1..=SEEDS).map(move |seed| (m, seed)))
        .map(|(method, seed)| {
            let spec = TrainingSpec::of_protocol(*design, method, Protocol::Reference);
            let rng = Rng::for_job(
                1,
                &training::identity(design, method, seed, Protocol::Reference),
            );
            TrainingJob::scored(spec, rng, scoring).expect("a valid spec")
        })
        .collect()
}

/// Runs `jobs` to the end in a cohort of up to `size` at a time, each finished run's
/// place taken by the next (as a worker's thread takes its next lease); returns their
/// results in order, and the candidates scored ahead, used, and their lane-steps.
fn run(mut jobs: Vec<TrainingJob>, size: usize) -> (Vec<TrainingResult>, [u64; 3]) {
    let mut next = 0;
    let mut active: Vec<usize> = Vec::new();
    loop {
        active.retain(|&k| !jobs[k].is_done());
        while active.len() < size && next < jobs.len() {
            active.push(next);
            next += 1;
        }
        if active.is_empty() {
            break;
        }
        let mut members: Vec<&mut TrainingJob> = jobs
            .iter_mut()
            .enumerate()
            .filter(|(k, _)| active.contains(k))
            .map(|(_, j)| j)
            .collect();
        cohort::step(&mut members);
    }
    let mut scored = [0u64; 3];
    for j in &jobs {
        let (predicted, used) = j.lookahead_use();
        scored[0] += predicted;
        scored[1] += used;
        scored[2] += j.lookahead_lane_steps();
    }
    let results = jobs
        .iter()
        .map(|j| j.result().expect("a finished job"))
        .collect();
    (results, scored)
}

/// CPU seconds of the calling thread (the measure of each way: another process on the
/// machine slows the wall clock, not this).
fn cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; the clock id is valid on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "the thread's CPU clock");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n = arg(&args, "--designs", 12);
    let rounds = arg(&args, "--rounds", 2).max(1);
    let isas: Vec<Isa> = match isa_arg(&args, "--isa") {
        Some(isa) => vec![isa],
        None => Isa::ALL
            .into_iter()
            .filter(|i| i.available() && *i != Isa::Baseline)
            .collect(),
    };
    let grid = Grid::paper();
    let mut rng = Rng::seed(33);
    // A sample drawn with a fixed seed, or the designs from `--first` on (a slice of a
    // campaign part, as `coordctl run` runs it).
    let first = args
        .iter()
        .any(|a| a == "--first")
        .then(|| arg(&args, "--first", 0));
    let designs: Vec<Design> = (0..n)
        .map(|k| {
            let index = first.map_or_else(|| rng.below(grid.designs()), |f| f + k);
            grid.design(index).expect("an index on the grid")
        })
        .collect();
    let ways: [(&str, usize); 3] = [("one", 1), ("method", SEEDS as usize), ("design", 40)];
    println!(
        "{n} designs x 40 reference-protocol runs; ways: one run alone, a method's 10 seeds, a design's 40"
    );
    for isa in isas {
        let scoring = Scoring {
            isa,
            ..Scoring::default()
        };
        let mut secs = [0.0f64; 3];
        // Candidates scored ahead, used, and the kernel's lane-steps for them, per run of
        // all the jobs (the same in every way: the runs are the same).
        let mut ahead = [0u64; 3];
        let all = || -> Vec<TrainingJob> {
            designs
                .iter()
                .flat_map(|d| jobs(d, &Method::REFERENCE_TRAINING, scoring))
                .collect()
        };
        let mut want: Option<Vec<TrainingResult>> = None;
        for round in 0..rounds {
            // The ways in a different order each round.
            for k in 0..3 {
                let w = (k + round) % 3;
                let todo = all();
                let t = cpu_seconds();
                let (r, scored) = run(todo, ways[w].1);
                secs[w] += cpu_seconds() - t;
                ahead = scored;
                match &want {
                    None => want = Some(r),
                    Some(one) => assert!(
                        &r == one,
                        "the {} cohorts differ from the runs alone",
                        ways[w].0
                    ),
                }
                println!(
                    "isa={} round={round} way={:<6} {:.3} s",
                    isa.name(),
                    ways[w].0,
                    secs[w]
                );
            }
        }
        let evals = want.iter().flatten().map(|r| r.evaluations).sum::<u64>();
        println!(
            "isa={} scored ahead {} candidates, {} used ({:.1}% in vain), {} lane-steps",
            isa.name(),
            ahead[0],
            ahead[1],
            100.0 * (1.0 - ahead[1] as f64 / ahead[0] as f64),
            ahead[2]
        );
        for (w, (name, _)) in ways.iter().enumerate() {
            let per_job = secs[w] / (40 * n * rounds) as f64;
            println!(
                "isa={} way={name:<6} {:.3} s for {} runs ({evals} evaluations), {:.4} s per job, {:.2} ns per lane-step scored ahead, ratio to one {:.3} -> {:.2} CPU-hours for the paper's training",
                isa.name(),
                secs[w],
                40 * n,
                per_job,
                secs[w] * 1e9 / (ahead[2] * rounds as u64) as f64,
                secs[w] / secs[0],
                per_job * PAPER_TRAINING_JOBS / 3600.0
            );
        }
    }
}
