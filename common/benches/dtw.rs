//! DTW at full resolution: the row-by-row oracle against the anti-diagonal SIMD order
//! (same bits), per instruction set, on the sensor signals of a real co-optimization
//! candidate (10,001-point trajectories); and one homeostasis score (12 DTWs).
//!
//! Run: `cargo bench -p goodbody-common --bench dtw -- [--runs R] [--skip-rowwise]`.

use std::time::Instant;

use goodbody_common::dtw::{dtw_distance_rowwise, dtw_distance_with};
use goodbody_common::job::coopt::design_dtw;
use goodbody_common::kernel::Isa;
use goodbody_common::sim::{self, Design, Policy, SimParams, Stop};

mod support;
use support::median;

fn time(runs: usize, mut f: impl FnMut() -> f64) -> (f64, f64) {
    let mut secs = Vec::new();
    let mut value = 0.0;
    for _ in 0..runs {
        let t = Instant::now();
        value = f();
        secs.push(t.elapsed().as_secs_f64());
    }
    (median(secs), value)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = args
        .iter()
        .position(|a| a == "--runs")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let skip_rowwise = args.iter().any(|a| a == "--skip-rowwise");
    let params = SimParams::reference();
    // The baseline body with a policy that never reaches the light: full-length signals.
    let (d, p) = (Design::baseline(), Policy::new(0.3, -0.2));
    let starts = params.start_states();
    let signal = |k: usize| {
        sim::trace(&d, &p, starts[k], &params, Stop::Exact)
            .1
            .iter()
            .map(|t| t.sensors[0])
            .collect::<Vec<f64>>()
    };
    let (x, y) = (signal(0), signal(1));
    let cells = (x.len() * y.len()) as f64;
    println!(
        "signals: {} x {} points ({:.3e} cells)",
        x.len(),
        y.len(),
        cells
    );
    let mut rowwise = None;
    if !skip_rowwise {
        let (s, v) = time(runs, || dtw_distance_rowwise(&x, &y));
        println!(
            "rowwise (oracle)      {:>9.1} ms  {:>6.2} ns/cell  value {v:e}",
            s * 1e3,
            s * 1e9 / cells
        );
        rowwise = Some((s, v));
    }
    for isa in [Isa::Avx512, Isa::Avx2, Isa::Baseline] {
        if !isa.available() {
            println!("antidiagonal {:<9} (not supported by this CPU)", isa.name());
            continue;
        }
        let (s, v) = time(runs, || dtw_distance_with(isa, &x, &y));
        let vs = rowwise.map(|(rs, rv)| {
            assert_eq!(
                rv.to_bits(),
                v.to_bits(),
                "the anti-diagonal order must give the oracle's bits"
            );
            format!("  {:.1}x the oracle, same bits", rs / s)
        });
        println!(
            "antidiagonal {:<9}{:>9.1} ms  {:>6.2} ns/cell{}",
            isa.name(),
            s * 1e3,
            s * 1e9 / cells,
            vs.unwrap_or_default()
        );
    }
    let (s, v) = time(runs, || design_dtw(&d, &p, &params, 1));
    println!(
        "homeostasis score (4 traces + 12 DTWs, stride 1): {:.1} ms, score {v:e}",
        s * 1e3
    );
}
