//! The general model's kernel against the paper kernel, one thread, every instruction set
//! the CPU runs: the baseline design's sweep rows under the paper's model through both
//! kernels (the same trajectories, the same outcomes: ns per Euler step and their ratio),
//! then ns per Euler step of the general kernel for other worlds and bodies (eight
//! environments on a ring; three and four sensors fully wired), on the baseline-like
//! front-corner bodies.
//!
//! Run: `cargo bench -p goodbody-common --bench general -- [--rows N] [--runs R]`.

use std::time::Instant;

use goodbody_common::general::kernel::{self as gkernel, Trajectory};
use goodbody_common::general::sweep as gsweep;
use goodbody_common::general::{full_wiring, ring, Model};
use goodbody_common::kernel::{self, Isa};
use goodbody_common::sim::{Design, Outcome, SimParams, Stop, Vec2};
use goodbody_common::sweep::Grid;

mod support;
use support::{arg, median};

fn unset(n: usize) -> Vec<Outcome> {
    vec![
        Outcome {
            min_distance: f64::INFINITY,
            success: false,
            steps_executed: 0
        };
        n
    ]
}

/// Median wall seconds and the steps of `runs` runs of `f`.
fn time(runs: usize, mut f: impl FnMut() -> u64) -> (f64, u64) {
    let mut secs = Vec::new();
    let mut steps = 0;
    for _ in 0..runs {
        let t = Instant::now();
        steps = f();
        secs.push(t.elapsed().as_secs_f64());
    }
    (median(secs), steps)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rows = arg(&args, "--rows", 24);
    let runs = arg(&args, "--runs", 3);
    let p = SimParams::reference();
    let grid = Grid::paper();
    let paper = Model::paper(&p);
    let design = Design::baseline();
    let policies = &gsweep::policies(&grid, 2, grid.policies())[..rows * grid.weight_points];
    let items: Vec<Trajectory> = policies
        .iter()
        .flat_map(|w| {
            paper
                .starts
                .iter()
                .map(|&start| Trajectory { weights: *w, start })
        })
        .collect();
    let paper_items: Vec<kernel::Trajectory> = (0..rows)
        .flat_map(|i| (0..grid.weight_points).map(move |j| grid.policy(i, j)))
        .flat_map(|policy| {
            p.start_states()
                .map(|start| kernel::Trajectory { policy, start })
        })
        .collect();
    println!("baseline design, {rows} rows of 121 policies x 4 environments, one thread, median of {runs}");
    for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
        let (pw, ps) = time(runs, || {
            let mut out = unset(paper_items.len());
            kernel::simulate_batch_with(isa, &design, &p, Stop::Early, &paper_items, &mut out);
            out.iter().map(|o| o.steps_executed as u64).sum()
        });
        let (gw, gs) = time(runs, || {
            let mut out = unset(items.len());
            gkernel::simulate_batch(
                isa,
                &paper,
                &[design.l1, design.l2],
                &p,
                Stop::Early,
                &items,
                &mut out,
            );
            out.iter().map(|o| o.steps_executed as u64).sum()
        });
        assert_eq!(ps, gs, "the same trajectories take the same steps");
        for &(width, _) in isa.lane_widths() {
            let (w, s) = time(runs, || {
                let mut out = unset(items.len());
                gkernel::simulate_batch_lanes(
                    isa,
                    width,
                    &paper,
                    &[design.l1, design.l2],
                    &p,
                    Stop::Early,
                    &items,
                    &mut out,
                );
                out.iter().map(|o| o.steps_executed as u64).sum()
            });
            println!(
                "isa={:<8} general kernel at {width} lanes: {:.2} ns/step",
                isa.name(),
                w * 1e9 / s as f64
            );
        }
        println!(
            "isa={:<8} paper kernel {:.2} ns/step, general kernel {:.2} ns/step, ratio general/paper {:.3} ({} steps)",
            isa.name(),
            pw * 1e9 / ps as f64,
            gw * 1e9 / gs as f64,
            gw / pw,
            ps
        );
    }
    let corners = |n: usize| -> Vec<Vec2> {
        let y = |i: usize| {
            if n == 1 {
                0.0
            } else {
                0.5 - i as f64 / (n - 1) as f64
            }
        };
        (0..n).map(|i| Vec2::new(0.5, y(i))).collect()
    };
    let others = [
        (
            "8 environments (ring), 2 contralateral",
            Model {
                starts: ring(8, 4.0, std::f64::consts::FRAC_PI_4, 0.0),
                ..paper.clone()
            },
            2,
        ),
        (
            "3 sensors fully wired, 4 environments",
            Model {
                sensors: 3,
                wiring: full_wiring(3),
                starts: paper.starts.clone(),
            },
            3,
        ),
        (
            "4 sensors fully wired, 4 environments",
            Model {
                sensors: 4,
                wiring: full_wiring(4),
                starts: paper.starts.clone(),
            },
            4,
        ),
    ];
    for (name, model, n) in others {
        let body = corners(n);
        let pols = gsweep::policies(
            &Grid {
                sensor_points: 9,
                weight_points: 21,
            },
            model.weights(),
            rows * 121,
        );
        let items: Vec<Trajectory> = pols
            .iter()
            .flat_map(|w| {
                model
                    .starts
                    .iter()
                    .map(|&start| Trajectory { weights: *w, start })
            })
            .collect();
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            let (w, s) = time(runs, || {
                let mut out = unset(items.len());
                gkernel::simulate_batch(isa, &model, &body, &p, Stop::Early, &items, &mut out);
                out.iter().map(|o| o.steps_executed as u64).sum()
            });
            println!(
                "{name}: isa={:<8} {:.2} ns/step ({} trajectories, {s} steps)",
                isa.name(),
                w * 1e9 / s as f64,
                items.len()
            );
        }
    }
}
