//! Training throughput (issue 20), on one thread:
//!
//! 1. evaluations per second per core of whole training runs, per method, on the
//!    scalar reference and on the kernel of every instruction set this CPU runs, each
//!    one candidate at a time (as before batching) and with candidates scored ahead in
//!    batches (the default);
//! 2. nanoseconds per lane-step of the kernel for one candidate's four trajectories and
//!    for sixteen candidates' 64, per instruction set, with a clock estimate so they can
//!    be set against the operation-count bound of BENCHMARKS.md;
//! 3. with `--projection N`: N training jobs of `campaigns/paper.toml` drawn at random
//!    (design of the 9-point grid and seed 1..5; the four methods in turn; full budgets), run with the default
//!    scoring on every instruction set, and the campaign's CPU-hours projected from them.
//!
//! Run: `cargo bench -p goodbody-common --bench training -- [--steps N] [--designs K]
//! [--projection J [--projection-batch B] [--projection-isa I]] [--skip-reference]
//! [--kernel-only [--isa I] [--lanes N]]`.

use std::hint::black_box;
use std::time::Instant;

use goodbody_common::engine::Engine;
use goodbody_common::job::scoring::{Scoring, DEFAULT_BATCH};
use goodbody_common::job::training::{self, TrainingJob, TrainingSpec};
use goodbody_common::kernel::{self, Isa, Trajectory};
use goodbody_common::optim::{Budget, Method};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, Outcome, Policy, SimParams, Stop, WEIGHT_LIMIT};
use goodbody_common::sweep::Grid;

mod support;
use support::{arg, isa_arg};

/// Training jobs of `campaigns/paper.toml` (6561 designs × 4 methods × 5 seeds).
const PAPER_TRAINING_JOBS: f64 = 131_220.0;

/// Designs of the paper's grid drawn with a fixed seed (the same every run).
fn sample_designs(n: usize, rng: &mut Rng) -> Vec<Design> {
    let grid = Grid::paper();
    (0..n)
        .map(|_| {
            grid.design(rng.below(grid.designs()))
                .expect("an index on the grid")
        })
        .collect()
}

/// One whole training run; returns (evaluations, seconds).
fn run(spec: &TrainingSpec, seed: u64, scoring: Scoring) -> (u64, f64) {
    let rng = Rng::for_job(
        1,
        &training::identity(&spec.design, spec.method, seed, spec.protocol),
    );
    let t = Instant::now();
    let r = TrainingJob::scored(spec.clone(), rng, scoring)
        .expect("a valid spec")
        .run_to_end();
    (r.evaluations, t.elapsed().as_secs_f64())
}

/// Seconds per lane-step of the kernel on `isa` for `candidates` random failing-or-not
/// candidates of `design` (four trajectories each, `Stop::Exact`), over about a second.
fn ns_per_lane_step(isa: Isa, lanes: usize, design: &Design, candidates: usize) -> f64 {
    let params = SimParams::reference();
    let mut rng = Rng::seed(7);
    let items: Vec<Trajectory> = (0..candidates)
        .flat_map(|_| {
            let w1 = (rng.uniform() * 2.0 - 1.0) * WEIGHT_LIMIT;
            let w2 = (rng.uniform() * 2.0 - 1.0) * WEIGHT_LIMIT;
            params.start_states().map(move |start| Trajectory {
                policy: Policy::new(w1, w2),
                start,
            })
        })
        .collect();
    let mut out = vec![
        Outcome {
            min_distance: 0.0,
            success: false,
            steps_executed: 0
        };
        items.len()
    ];
    let opts = kernel::Options {
        isa,
        lanes,
        ..kernel::Options::default()
    };
    let (mut steps, t) = (0u64, Instant::now());
    while t.elapsed().as_secs_f64() < 1.0 {
        kernel::simulate_batch_opts(opts, design, &params, Stop::Exact, &items, &mut out);
        steps += out.iter().map(|o| o.steps_executed as u64).sum::<u64>();
    }
    t.elapsed().as_secs_f64() * 1e9 / steps as f64
}

/// Cycles per nanosecond, from a chain of dependent double multiplications (4 cycles
/// each on Intel since Skylake, Golden Cove included; 3 on AMD Zen, where the estimate
/// reads 4/3 too high). Additions would not do: Golden Cove adds in 2 cycles, and an
/// integer chain is reassociated by the compiler.
fn clock_ghz() -> f64 {
    let n = 200_000_000u64;
    let k = black_box(1.000_000_001f64);
    let mut x = black_box(1.0f64);
    let t = Instant::now();
    for _ in 0..n {
        x *= k;
    }
    black_box(x);
    4.0 * n as f64 / (t.elapsed().as_secs_f64() * 1e9)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps = arg(&args, "--steps", 2000) as u64;
    let n_designs = arg(&args, "--designs", 3);
    let projection = arg(&args, "--projection", 0);
    let skip_reference = args.iter().any(|a| a == "--skip-reference");
    let only_kernel = args.iter().any(|a| a == "--kernel-only");
    let projection_batch = arg(&args, "--projection-batch", DEFAULT_BATCH);
    let projection_isas: Vec<Isa> = isa_arg(&args, "--projection-isa").into_iter().collect();
    let isas: Vec<Isa> = Isa::ALL
        .into_iter()
        .filter(|i| i.available() && *i != Isa::Baseline)
        .collect();
    println!(
        "best ISA: {}; measured: {}",
        Isa::detect().name(),
        isas.iter().map(|i| i.name()).collect::<Vec<_>>().join(", ")
    );

    let mut configs: Vec<(String, Scoring)> = Vec::new();
    if !skip_reference {
        configs.push((
            "reference".into(),
            Scoring {
                engine: Engine::Reference,
                batch: 1,
                ..Scoring::default()
            },
        ));
    }
    for &isa in &isas {
        configs.push((
            format!("fast {} one at a time", isa.name()),
            Scoring {
                isa,
                batch: 1,
                ..Scoring::default()
            },
        ));
        configs.push((
            format!("fast {} batch {DEFAULT_BATCH}", isa.name()),
            Scoring {
                isa,
                ..Scoring::default()
            },
        ));
    }
    let designs = sample_designs(n_designs, &mut Rng::seed(2026));
    let methods = Method::TRAINING
        .into_iter()
        .chain([Method::AdaptiveDeRand1BinRadiuslimited]);
    if only_kernel {
        configs.clear();
    }
    println!("\n## training evaluations/s/core: {n_designs} designs of the paper grid, {steps} steps each, seed 1");
    for method in methods {
        let mut first = None;
        for (name, scoring) in &configs {
            let (mut evals, mut secs) = (0u64, 0.0);
            for design in &designs {
                let spec = TrainingSpec {
                    budget: Budget::steps(steps),
                    ..TrainingSpec::new(*design, method)
                };
                let (e, s) = run(&spec, 1, *scoring);
                evals += e;
                secs += s;
            }
            let rate = evals as f64 / secs;
            let vs = first
                .map(|f: f64| format!(" ({:.2}x the first line)", rate / f))
                .unwrap_or_default();
            first.get_or_insert(rate);
            println!("method={method:<38} scoring={name:<28} evaluations={evals:<7} seconds={secs:.2} evals/s/core={rate:.0}{vs}");
        }
    }

    println!(
        "\n## kernel ns per lane-step (random candidates of the first sampled design, Stop::Exact)"
    );
    let ghz = clock_ghz();
    println!("clock estimate: {ghz:.2} GHz (dependent double multiplications, 4 cycles each)");
    // `--isa NAME` and `--lanes N` keep one build's or one width's rows (for A/B timing
    // of one shape across builds of the code).
    let only_isa = isa_arg(&args, "--isa");
    let only_lanes = arg(&args, "--lanes", 0);
    for &isa in isas.iter().filter(|i| only_isa.is_none_or(|o| o == **i)) {
        // Every width on 120 candidates (480 trajectories: whole groups for each width).
        for &(lanes, _) in isa.lane_widths() {
            if only_lanes != 0 && lanes != only_lanes {
                continue;
            }
            let ns = ns_per_lane_step(isa, lanes, &designs[0], 120);
            println!("isa={:<7} lanes={lanes:<2} candidates=120 ns/lane-step={ns:.2} cycles/lane-step={:.1}", isa.name(), ns * ghz);
        }
        // What training batches get (the kernel's own choice of width).
        for candidates in [1, 4, 6, DEFAULT_BATCH] {
            if only_lanes != 0 && kernel::lane_group(isa, 4 * candidates) != only_lanes {
                continue;
            }
            let ns = ns_per_lane_step(isa, 0, &designs[0], candidates);
            println!(
                "isa={:<7} lanes={:<2} candidates={candidates:<3} trajectories={:<3} ns/lane-step={ns:.2} cycles/lane-step={:.1}",
                isa.name(),
                kernel::lane_group(isa, 4 * candidates),
                4 * candidates,
                ns * ghz
            );
        }
    }

    if projection > 0 {
        println!("\n## projection of campaigns/paper.toml: {projection} training jobs drawn at random, full budgets, batch {projection_batch}");
        let mut rng = Rng::seed(20);
        // The campaign runs every method equally often: job i uses method i mod 4.
        let jobs: Vec<(Design, Method, u64)> = (0..projection)
            .map(|i| {
                let d = sample_designs(1, &mut rng)[0];
                (d, Method::TRAINING[i % 4], 1 + rng.below(5) as u64)
            })
            .collect();
        for &isa in if projection_isas.is_empty() {
            &isas
        } else {
            &projection_isas
        } {
            let mut total = 0.0;
            for (design, method, seed) in &jobs {
                let spec = TrainingSpec::new(*design, *method);
                let (evals, secs) = run(
                    &spec,
                    *seed,
                    Scoring {
                        isa,
                        batch: projection_batch,
                        ..Scoring::default()
                    },
                );
                total += secs;
                println!(
                    "isa={:<7} l1=({},{}) l2=({},{}) method={method:<22} seed={seed} evaluations={evals:<6} seconds={secs:.2}",
                    isa.name(),
                    design.l1.x,
                    design.l1.y,
                    design.l2.x,
                    design.l2.y
                );
            }
            let per_job = total / projection as f64;
            println!(
                "isa={:<7} mean {per_job:.2} s per training job -> {:.0} CPU-hours for the paper's {PAPER_TRAINING_JOBS} training jobs",
                isa.name(),
                per_job * PAPER_TRAINING_JOBS / 3600.0
            );
        }
    }
}
