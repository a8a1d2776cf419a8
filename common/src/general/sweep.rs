//! Sweeping one design's policies under a general [`Model`]: design indexing on the
//! sensor grid for `N` sensors, the policy set (the whole weight grid for two weights, a
//! documented sample of it for more), and the metrics generalised to `K` environments.
//!
//! - **Designs**: sensor `i`'s position index `p_i = xi · n + yi` (x-major, as the paper's);
//!   the design index is `p_1 · P^(N−1) + … + p_N` with `P = n²` positions, so for two
//!   sensors it is the paper's `index(l1) · 81 + index(l2)`.
//! - **Policies**: with two weights, every pair of the weight grid, row-major (`w1` rows,
//!   `w2` columns), the paper's order. With more, `policies` points of the grid drawn once
//!   for the whole campaign: policy `p`'s weight `k` is grid value `r.below(n)` of a
//!   xoshiro256++ stream `r` seeded with [`POLICY_SAMPLE_SEED`] and drawn in the order
//!   `p = 0, 1, …`, `k = 1..W` — the same policies for every design, so designs compare.
//! - **Metrics**: `O` counts the environments each policy solves (0..K), `g_k` how many
//!   policies solve exactly `k`, `M_L = g_K / policies`, `M_CI = g_K / (g_1 + … + g_K)`
//!   (0 when no policy solves any).

use super::kernel::{self, Trajectory};
use super::{Model, MAX_SYNAPSES};
use crate::error::SpecError;
use crate::kernel::Isa;
use crate::rng::Rng;
use crate::sim::{Outcome, SimParams, Stop, Vec2};
use crate::sweep::Grid;

/// The seed of the stream the policy sample of more than two weights is drawn from.
pub const POLICY_SAMPLE_SEED: u64 = 0x676f_6f64_626f_6479; // "goodbody"

/// Most policies a sampled sweep may ask for.
pub const MAX_POLICIES: usize = 1 << 22;

/// Number of designs of `sensors` sensors on `grid` (`(n²)^N`).
pub fn designs(grid: &Grid, sensors: usize) -> usize {
    grid.positions().pow(sensors as u32)
}

/// The sensor offsets of design `index` (see the module's doc).
pub fn design(grid: &Grid, sensors: usize, index: usize) -> Result<Vec<Vec2>, SpecError> {
    let total = designs(grid, sensors);
    if index >= total {
        return Err(SpecError::Invalid {
            name: "design".into(),
            reason: format!(
                "index {index} is beyond the grid's {total} designs of {sensors} sensors"
            ),
        });
    }
    let p = grid.positions();
    let mut rest = index;
    let mut out = vec![Vec2::new(0.0, 0.0); sensors];
    for slot in out.iter_mut().rev() {
        *slot = grid.position(rest % p);
        rest /= p;
    }
    Ok(out)
}

/// The policies a sweep of `weights` weights on `grid` covers: every pair of the grid
/// for two weights (then `count` must be the grid's `n²`), else `count` sampled points.
pub fn policies(grid: &Grid, weights: usize, count: usize) -> Vec<[f64; MAX_SYNAPSES]> {
    let n = grid.weight_points;
    let mut out = Vec::with_capacity(count);
    if weights == 2 {
        for i in 0..n {
            for j in 0..n {
                let mut w = [0.0; MAX_SYNAPSES];
                w[0] = grid.weight_value(i);
                w[1] = grid.weight_value(j);
                out.push(w);
            }
        }
        return out;
    }
    let mut rng = Rng::seed(POLICY_SAMPLE_SEED);
    for _ in 0..count {
        let mut w = [0.0; MAX_SYNAPSES];
        for slot in w.iter_mut().take(weights) {
            *slot = grid.weight_value(rng.below(n));
        }
        out.push(w);
    }
    out
}

/// The number of policies a sweep of `weights` weights covers by default: the grid's
/// `n²` (all pairs for two weights; as many samples for more).
pub fn default_policies(grid: &Grid) -> usize {
    grid.policies()
}

/// Checks a policy count for `weights` weights on `grid`.
pub fn check_policies(grid: &Grid, weights: usize, count: usize) -> Result<(), SpecError> {
    if weights == 2 && count != grid.policies() {
        return Err(SpecError::Invalid {
            name: "policies".into(),
            reason: format!(
                "two weights sweep the whole grid: {} policies, not {count}",
                grid.policies()
            ),
        });
    }
    if count == 0 || count > MAX_POLICIES {
        return Err(SpecError::Invalid {
            name: "policies".into(),
            reason: format!("must be between 1 and {MAX_POLICIES}, got {count}"),
        });
    }
    Ok(())
}

/// How many environments each of `policies` solves, and the Euler steps it took: every
/// trajectory (policy × environment) one kernel batch on `isa`.
pub fn overlap(
    isa: Isa,
    model: &Model,
    design: &[Vec2],
    params: &SimParams,
    policies: &[[f64; MAX_SYNAPSES]],
) -> (Vec<u8>, u64) {
    let k = model.environments();
    let items: Vec<Trajectory> = policies
        .iter()
        .flat_map(|w| {
            model
                .starts
                .iter()
                .map(|&start| Trajectory { weights: *w, start })
        })
        .collect();
    let mut out = vec![
        Outcome {
            min_distance: f64::INFINITY,
            success: false,
            steps_executed: 0
        };
        items.len()
    ];
    kernel::simulate_batch(isa, model, design, params, Stop::Early, &items, &mut out);
    let steps = out.iter().map(|o| o.steps_executed as u64).sum();
    (
        out.chunks(k)
            .map(|c| c.iter().filter(|o| o.success).count() as u8)
            .collect(),
        steps,
    )
}

/// [`overlap`] with the scalar reference, trajectory by trajectory.
pub fn overlap_reference(
    model: &Model,
    design: &[Vec2],
    params: &SimParams,
    policies: &[[f64; MAX_SYNAPSES]],
) -> (Vec<u8>, u64) {
    let mut steps = 0;
    let o = policies
        .iter()
        .map(|w| {
            let outcomes =
                super::simulate_all(model, design, &w[..model.weights()], params, Stop::Early);
            steps += outcomes
                .iter()
                .map(|o| o.steps_executed as u64)
                .sum::<u64>();
            outcomes.iter().filter(|o| o.success).count() as u8
        })
        .collect();
    (o, steps)
}

/// `g_0..g_K` of an overlap vector with entries `0..=k`.
pub fn g_counts(overlap: &[u8], k: usize) -> Vec<u64> {
    let mut g = vec![0u64; k + 1];
    for &o in overlap {
        g[o as usize] += 1;
    }
    g
}

/// `M_L = g_K / policies` (0 without policies).
pub fn learnability(g: &[u64]) -> f64 {
    let total: u64 = g.iter().sum();
    if total == 0 {
        0.0
    } else {
        g[g.len() - 1] as f64 / total as f64
    }
}

/// `M_CI = g_K / (g_1 + … + g_K)`, 0 when no policy solves any environment.
pub fn interference_resistance(g: &[u64]) -> f64 {
    let any: u64 = g[1..].iter().sum();
    if any == 0 {
        0.0
    } else {
        g[g.len() - 1] as f64 / any as f64
    }
}
