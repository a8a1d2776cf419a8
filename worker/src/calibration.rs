//! Timing the kernel's builds on this CPU, so that each batch shape runs on the fastest
//! (issue 33; the table and the rule are `common::kernel::choice`'s).
//!
//! Each build this CPU runs is timed at each lane width a shape fills, on the same
//! trajectories: random candidates of one body of the paper's grid, scored as training
//! scores them (`Stop::Exact`), each candidate's four start states. A timing is the
//! nanoseconds per lane-step over a slice of the budget (at least one batch). A second
//! is enough to rank builds that differ by a fifth; closer ones may rank either way
//! from one start to the next, which costs nothing but that fraction, because every
//! build gives the same bits.

use std::time::{Duration, Instant};

use goodbody_common::kernel::choice::{self, Choice, Timing, SHAPES};
use goodbody_common::kernel::{self, Isa, Options, Trajectory};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, Outcome, Policy, SimParams, Stop, Vec2, WEIGHT_LIMIT};

/// The budget of a worker's calibration at start.
pub const BUDGET: Duration = Duration::from_secs(1);

/// Rounds of timing: every candidate is timed once per round, in turn, and keeps its
/// fastest round, so that a burst of other work on the core slows one round of some
/// candidates rather than the whole of one.
const ROUNDS: u32 = 4;

/// Times every build and width at `shapes` within about `budget` (on this thread).
pub fn measure(shapes: &[usize], budget: Duration) -> Choice {
    let candidates = choice::candidates(shapes);
    let slice = budget / (ROUNDS * candidates.len().max(1) as u32);
    let params = SimParams::reference();
    // A body whose candidates mostly fail, as most of the grid's do: full trajectories.
    let design = Design {
        l1: Vec2::new(0.25, 0.5),
        l2: Vec2::new(-0.5, 0.25),
    };
    let longest = shapes.iter().copied().max().unwrap_or(SHAPES[0]);
    let items = trajectories(&params, longest);
    let mut out = vec![UNSET; items.len()];
    let mut best = vec![f64::INFINITY; candidates.len()];
    for _ in 0..ROUNDS {
        for (k, &(shape, isa, lanes)) in candidates.iter().enumerate() {
            let opts = Options {
                isa,
                lanes,
                ..Options::default()
            };
            let ns = ns_per_lane_step(
                opts,
                &design,
                &params,
                &items[..shape],
                &mut out[..shape],
                slice,
            );
            best[k] = best[k].min(ns);
        }
    }
    let timings = candidates
        .into_iter()
        .zip(best)
        .map(|((trajectories, isa, lanes), ns_per_lane_step)| Timing {
            trajectories,
            isa,
            lanes,
            ns_per_lane_step,
        })
        .collect();
    Choice::measured(timings)
}

/// Installs this process's choice: `forced` when given, else one measured at `shapes`
/// within `budget`. Returns the choice the process runs with (an earlier one, if this
/// process had already installed one).
pub fn install(forced: Option<Isa>, shapes: &[usize], budget: Duration) -> &'static Choice {
    if choice::installed().is_none() {
        let c = match forced {
            Some(isa) => Choice::forced(isa),
            None => measure(shapes, budget),
        };
        let _ = choice::install(c);
    }
    choice::installed().expect("a choice was just installed")
}

/// `n` trajectories: random candidates' four start states each.
fn trajectories(params: &SimParams, n: usize) -> Vec<Trajectory> {
    let mut rng = Rng::seed(33);
    let starts = params.start_states();
    (0..n.div_ceil(starts.len()))
        .flat_map(|_| {
            let w1 = (rng.uniform() * 2.0 - 1.0) * WEIGHT_LIMIT;
            let w2 = (rng.uniform() * 2.0 - 1.0) * WEIGHT_LIMIT;
            starts.map(move |start| Trajectory {
                policy: Policy::new(w1, w2),
                start,
            })
        })
        .take(n)
        .collect()
}

/// Nanoseconds per executed lane-step of `items` under `opts`, batches repeated for
/// `slice` (at least one).
fn ns_per_lane_step(
    opts: Options,
    design: &Design,
    params: &SimParams,
    items: &[Trajectory],
    out: &mut [Outcome],
    slice: Duration,
) -> f64 {
    let (mut steps, t) = (0u64, Instant::now());
    loop {
        kernel::simulate_batch_opts(opts, design, params, Stop::Exact, items, out);
        steps += out.iter().map(|o| u64::from(o.steps_executed)).sum::<u64>();
        if t.elapsed() >= slice {
            break;
        }
    }
    t.elapsed().as_secs_f64() * 1e9 / steps.max(1) as f64
}

const UNSET: Outcome = Outcome {
    min_distance: f64::INFINITY,
    success: false,
    steps_executed: 0,
};
