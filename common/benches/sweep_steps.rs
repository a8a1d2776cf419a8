//! Euler steps per second of the baseline design sweep with the scalar reference,
//! on one thread and on all cores.
//!
//! Run: `cargo bench -p goodbody-common --bench sweep_steps -- [--weights N] [--runs R]`.

use std::time::Instant;

use goodbody_common::sim::{Design, SimParams};
use goodbody_common::sweep::{sweep_design, Grid};

fn arg(args: &[String], name: &str, default: usize) -> usize {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse().unwrap_or_else(|_| panic!("{name} takes a whole number, got {v}")))
        .unwrap_or(default)
}

fn measure(threads: usize, grid: &Grid, runs: usize) -> (f64, f64, u64) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
    let mut secs = Vec::new();
    let mut steps = 0;
    for _ in 0..runs {
        let t = Instant::now();
        let r = pool.install(|| sweep_design(&Design::baseline(), grid, &SimParams::reference()));
        secs.push(t.elapsed().as_secs_f64());
        steps = r.steps_executed;
        assert_eq!(r.g.iter().sum::<u64>() as usize, grid.policies());
    }
    secs.sort_by(f64::total_cmp);
    let median = secs[secs.len() / 2];
    (median, steps as f64 / median, steps)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let grid = Grid::new(9, arg(&args, "--weights", 121)).expect("grid");
    let runs = arg(&args, "--runs", 3);
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("baseline design sweep, scalar reference, {}x{} policies, median of {runs}", grid.weight_points, grid.weight_points);
    for threads in [1, cores] {
        let (median, rate, steps) = measure(threads, &grid, runs);
        println!(
            "threads={threads:<2} wall={median:.3}s steps={steps} steps/s={rate:.3e} steps/s/core={:.3e} ns/step/core={:.2}",
            rate / threads as f64,
            1e9 * threads as f64 / rate
        );
    }
}
