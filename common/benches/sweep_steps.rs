//! Euler steps per second of the baseline design sweep, for the fast kernel and the
//! scalar reference, on one thread and on all cores; and training evaluations per
//! second per core (one evaluation = the four trajectories of one candidate, scored
//! with `Stop::Exact` as training does) on a failing and on a succeeding candidate.
//!
//! Run: `cargo bench -p goodbody-common --bench sweep_steps -- [--weights N] [--runs R] [--skip-reference]`.

use std::time::Instant;

use goodbody_common::engine::Engine;
use goodbody_common::kernel::{self, Isa};
use goodbody_common::sim::{self, Design, Policy, SimParams, Stop};
use goodbody_common::sweep::{sweep_design_with, Grid};

mod support;
use support::{arg, median};

fn sweep(engine: Engine, threads: usize, grid: &Grid, runs: usize) -> (f64, u64, [u64; 5]) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let mut secs = Vec::new();
    let (mut steps, mut g) = (0, [0; 5]);
    for _ in 0..runs {
        let t = Instant::now();
        let r = pool.install(|| {
            sweep_design_with(engine, &Design::baseline(), grid, &SimParams::reference())
        });
        secs.push(t.elapsed().as_secs_f64());
        steps = r.steps_executed;
        g = r.g;
    }
    (median(secs), steps, g)
}

/// Evaluations per second on one thread, over about `seconds`.
fn evals_per_second(policy: Policy, fast: bool, seconds: f64) -> (f64, u64) {
    let (d, p) = (Design::baseline(), SimParams::reference());
    let (mut n, mut steps) = (0u64, 0u64);
    let t = Instant::now();
    while t.elapsed().as_secs_f64() < seconds {
        let o = if fast {
            kernel::score_policy(&d, &policy, &p, Stop::Exact)
        } else {
            sim::simulate_all(&d, &policy, &p, Stop::Exact)
        };
        steps = o.iter().map(|o| o.steps_executed as u64).sum();
        n += 1;
    }
    (n as f64 / t.elapsed().as_secs_f64(), steps)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let grid = Grid::new(9, arg(&args, "--weights", 121)).expect("grid");
    let runs = arg(&args, "--runs", 3);
    let skip_reference = args.iter().any(|a| a == "--skip-reference");
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    println!(
        "baseline design sweep, {}x{} policies, median of {runs}; fast kernel ISA: {}",
        grid.weight_points,
        grid.weight_points,
        Isa::detect().name()
    );
    let mut reference_steps = None;
    let engines: &[Engine] = if skip_reference {
        &[Engine::Fast]
    } else {
        &[Engine::Reference, Engine::Fast]
    };
    for &engine in engines {
        for threads in [1, cores] {
            let (wall, steps, g) = sweep(engine, threads, &grid, runs);
            if engine == Engine::Reference {
                reference_steps = Some(steps);
            }
            let rate = steps as f64 / wall / threads as f64;
            let effective = reference_steps
                .map(|r| {
                    format!(
                        " reference-equivalent steps/s/core={:.3e}",
                        r as f64 / wall / threads as f64
                    )
                })
                .unwrap_or_default();
            println!(
                "engine={:<9} threads={threads} wall={wall:.3}s steps={steps} steps/s/core={rate:.3e} ns/step/core={:.2}{effective} g={g:?}",
                engine.name(),
                1e9 / rate
            );
        }
    }
    // A candidate that fails everywhere (spins in place for all 10,000 steps) and one
    // that solves all four environments.
    let failing = Policy::new(-0.5, 2.0 / 3.0);
    let solving = {
        let p = SimParams::reference();
        let g = Grid::paper();
        let mut found = None;
        'search: for i in 0..g.weight_points {
            for j in 0..g.weight_points {
                let o = kernel::score_policy(&Design::baseline(), &g.policy(i, j), &p, Stop::Exact);
                if o.iter().all(|o| o.success) {
                    found = Some(g.policy(i, j));
                    break 'search;
                }
            }
        }
        found.expect("the baseline has 26 policies that solve all four environments")
    };
    for (name, policy) in [("failing", failing), ("succeeding", solving)] {
        for fast in [false, true] {
            if !fast && skip_reference {
                continue;
            }
            let (rate, steps) = evals_per_second(policy, fast, 3.0);
            println!(
                "training candidate={name:<10} w=({:.4}, {:.4}) engine={:<9} steps/eval={steps} evals/s/core={rate:.0}",
                policy.w1,
                policy.w2,
                if fast { "fast" } else { "reference" }
            );
        }
    }
}
