//! The exhaustive design sweep of `model.md` §2: grids, design indexing, the overlap
//! matrix and the two metrics `M_L` (learnability) and `M_CI` (resistance to
//! catastrophic interference).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::kernel::{self, Trajectory};
use crate::sim::{self, Design, Policy, SimParams, Stop, Vec2, ENVIRONMENTS, SENSOR_LIMIT, WEIGHT_LIMIT};
use crate::trig::Trig;

/// The sensor and weight grids of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grid {
    /// Values per sensor coordinate, evenly spaced in `[-0.5, 0.5]` (9 in the paper).
    pub sensor_points: usize,
    /// Values per weight, evenly spaced in `[-1, 1]` (121 in the paper).
    pub weight_points: usize,
}

impl Default for Grid {
    fn default() -> Self {
        Self::paper()
    }
}

/// Largest grid accepted, per axis; larger grids are almost certainly a typo.
pub const MAX_GRID_POINTS: usize = 100_001;

/// The `i`-th of `n` evenly spaced values in `[-limit, limit]`, correctly rounded.
///
/// Computed as one division of two exact integers, so the values are the nearest
/// doubles to the exact grid points (as Julia's `range` gives them) and symmetric.
fn grid_value(i: usize, n: usize, limit: f64) -> f64 {
    if n == 1 {
        return 0.0;
    }
    let num = 2 * i as i64 - (n as i64 - 1);
    let den = (n as i64 - 1) as f64;
    if limit == 1.0 {
        num as f64 / den
    } else {
        // limit = 0.5: value = num / (2 den); both exact, one rounding.
        debug_assert_eq!(limit, 0.5);
        num as f64 / (2.0 * den)
    }
}

impl Grid {
    /// The paper's grids: 9 sensor values per coordinate, 121 weight values.
    pub const fn paper() -> Self {
        Self { sensor_points: 9, weight_points: 121 }
    }

    /// Builds a grid, rejecting sizes below 1 (sensor) or 2 (weights) or absurdly large.
    pub fn new(sensor_points: usize, weight_points: usize) -> Result<Self, SpecError> {
        let g = Self { sensor_points, weight_points };
        g.validate()?;
        Ok(g)
    }

    /// Checks the grid sizes.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.sensor_points < 1 || self.sensor_points > 1001 {
            return Err(SpecError::Invalid {
                name: "sensor_points".into(),
                reason: format!("must be between 1 and 1001, got {}", self.sensor_points),
            });
        }
        if self.weight_points < 2 || self.weight_points > MAX_GRID_POINTS {
            return Err(SpecError::Invalid {
                name: "weight_points".into(),
                reason: format!("must be between 2 and {MAX_GRID_POINTS}, got {}", self.weight_points),
            });
        }
        Ok(())
    }

    /// The `i`-th sensor coordinate value.
    pub fn sensor_value(&self, i: usize) -> f64 {
        grid_value(i, self.sensor_points, SENSOR_LIMIT)
    }

    /// The `i`-th weight value.
    pub fn weight_value(&self, i: usize) -> f64 {
        grid_value(i, self.weight_points, WEIGHT_LIMIT)
    }

    /// Number of sensor positions (`sensor_points²`).
    pub fn positions(&self) -> usize {
        self.sensor_points * self.sensor_points
    }

    /// Number of designs (`positions²`).
    pub fn designs(&self) -> usize {
        self.positions() * self.positions()
    }

    /// Number of policies per design (`weight_points²`).
    pub fn policies(&self) -> usize {
        self.weight_points * self.weight_points
    }

    /// The sensor offset of a position index (`xi * n + yi`, x-major).
    pub fn position(&self, index: usize) -> Vec2 {
        let n = self.sensor_points;
        Vec2::new(self.sensor_value(index / n), self.sensor_value(index % n))
    }

    /// The position index of an offset that lies exactly on the grid.
    pub fn position_index(&self, p: Vec2) -> Option<usize> {
        let n = self.sensor_points;
        let find = |v: f64| (0..n).find(|&i| self.sensor_value(i) == v);
        Some(find(p.x)? * n + find(p.y)?)
    }

    /// The design of a 0-based design index (`index(l1) * positions + index(l2)`).
    pub fn design(&self, index: usize) -> Result<Design, SpecError> {
        if index >= self.designs() {
            return Err(SpecError::Invalid {
                name: "design".into(),
                reason: format!("index {index} is beyond the grid's {} designs", self.designs()),
            });
        }
        let p = self.positions();
        Ok(Design::new(self.position(index / p), self.position(index % p)))
    }

    /// The design index of a design whose sensors both lie on the grid.
    pub fn design_index(&self, d: &Design) -> Option<usize> {
        Some(self.position_index(d.l1)? * self.positions() + self.position_index(d.l2)?)
    }

    /// The index of the design's mirror image (see [`Design::mirror`]).
    pub fn mirror_index(&self, index: usize) -> Option<usize> {
        self.design_index(&self.design(index).ok()?.mirror())
    }

    /// The policy at weight-grid row `i` (w1) and column `j` (w2).
    pub fn policy(&self, i: usize, j: usize) -> Policy {
        Policy::new(self.weight_value(i), self.weight_value(j))
    }
}

/// The `g_k` counts of an overlap matrix: how many policies solve exactly `k` environments.
pub type GCounts = [u64; ENVIRONMENTS + 1];

/// Counts `g_0..g_4` of an overlap matrix (entries 0..4).
pub fn g_counts(overlap: &[u8]) -> GCounts {
    let mut g = [0u64; ENVIRONMENTS + 1];
    for &o in overlap {
        g[o as usize] += 1;
    }
    g
}

/// Learnability `M_L = g_4 / policies`.
pub fn learnability(g: &GCounts) -> f64 {
    let total: u64 = g.iter().sum();
    if total == 0 {
        0.0
    } else {
        g[ENVIRONMENTS] as f64 / total as f64
    }
}

/// Resistance to catastrophic interference `M_CI = g_4 / (g_1 + .. + g_4)`, 0 when no policy solves any.
pub fn interference_resistance(g: &GCounts) -> f64 {
    let any: u64 = g[1..].iter().sum();
    if any == 0 {
        0.0
    } else {
        g[ENVIRONMENTS] as f64 / any as f64
    }
}

/// The result of sweeping every policy of one design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSweep {
    /// `g_0..g_4`.
    pub g: GCounts,
    /// Learnability.
    pub m_l: f64,
    /// Resistance to catastrophic interference.
    pub m_ci: f64,
    /// Euler steps executed over all trajectories (early stops make it smaller than the maximum).
    pub steps_executed: u64,
    /// Side of the overlap matrix (the weight grid size).
    pub weight_points: usize,
    /// Overlap matrix, row-major: row `i` is `w1_i`, column `j` is `w2_j`; entries 0..4.
    pub overlap: Vec<u8>,
}

impl DesignSweep {
    /// Builds the result from an overlap matrix.
    pub fn from_overlap(weight_points: usize, overlap: Vec<u8>, steps_executed: u64) -> Self {
        let g = g_counts(&overlap);
        Self { g, m_l: learnability(&g), m_ci: interference_resistance(&g), steps_executed, weight_points, overlap }
    }

    /// Number of environments policy `(i, j)` solves.
    pub fn overlap_at(&self, i: usize, j: usize) -> u8 {
        self.overlap[i * self.weight_points + j]
    }
}

/// Which simulator computes a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// The batched SIMD kernel of [`crate::kernel`] (the default).
    #[default]
    Fast,
    /// The scalar reference of [`crate::sim`], one trajectory at a time. Same sine and
    /// cosine as the kernel ([`crate::trig`]), so it gives the fast engine's bits.
    Reference,
    /// The kernel's lanes with the platform libm's sine/cosine.
    FastLibm,
    /// The scalar reference with the platform libm's sine/cosine: what the model gives
    /// with another (equally accurate) sine; `fast-libm` reproduces it bit for bit.
    ReferenceLibm,
}

impl Engine {
    /// The engine's name.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Fast => "fast",
            Engine::Reference => "reference",
            Engine::FastLibm => "fast-libm",
            Engine::ReferenceLibm => "reference-libm",
        }
    }

    /// Parses an engine name (`fast`, `reference`, `fast-libm` or `reference-libm`).
    pub fn parse(name: &str) -> Result<Self, SpecError> {
        match name {
            "fast" => Ok(Engine::Fast),
            "reference" => Ok(Engine::Reference),
            "fast-libm" => Ok(Engine::FastLibm),
            "reference-libm" => Ok(Engine::ReferenceLibm),
            other => Err(SpecError::UnknownName {
                what: "engine".into(),
                name: other.into(),
                expected: "fast, reference, fast-libm, reference-libm".into(),
            }),
        }
    }

    /// The engine with the same sine/cosine and the other simulator (fast ↔ reference).
    pub fn counterpart(self) -> Self {
        match self {
            Engine::Fast => Engine::Reference,
            Engine::Reference => Engine::Fast,
            Engine::FastLibm => Engine::ReferenceLibm,
            Engine::ReferenceLibm => Engine::FastLibm,
        }
    }
}

/// Overlap value and steps of one policy with the scalar reference.
fn policy_overlap(trig: Trig, design: &Design, policy: &Policy, params: &SimParams) -> (u8, u64) {
    let mut solved = 0u8;
    let mut steps = 0u64;
    for start in params.start_states() {
        let o = sim::simulate_with(trig, design, policy, start, params, Stop::Early);
        solved += o.success as u8;
        steps += o.steps_executed as u64;
    }
    (solved, steps)
}

/// One row of the overlap matrix (all `w2` for `w1 = w1_i`) and the steps it took,
/// with the fast kernel.
pub fn sweep_row(design: &Design, grid: &Grid, params: &SimParams, i: usize) -> (Vec<u8>, u64) {
    sweep_rows_with(Engine::Fast, design, grid, params, i..i + 1)
}

/// Consecutive rows of the overlap matrix, concatenated, and the steps they took, with
/// the chosen engine. The fast kernel runs all their trajectories as one batch (fewer
/// half-empty lane groups at the end of a batch); the values are the same however the
/// rows are grouped.
pub fn sweep_rows_with(
    engine: Engine,
    design: &Design,
    grid: &Grid,
    params: &SimParams,
    rows: std::ops::Range<usize>,
) -> (Vec<u8>, u64) {
    let n = grid.weight_points;
    let policies = || rows.clone().flat_map(|i| (0..n).map(move |j| grid.policy(i, j)));
    match engine {
        Engine::Reference | Engine::ReferenceLibm => {
            let trig = if engine == Engine::ReferenceLibm { Trig::Libm } else { Trig::Goodbody };
            let mut overlap = Vec::with_capacity(rows.len() * n);
            let mut steps = 0;
            for policy in policies() {
                let (o, s) = policy_overlap(trig, design, &policy, params);
                overlap.push(o);
                steps += s;
            }
            (overlap, steps)
        }
        Engine::Fast | Engine::FastLibm => {
            let starts = params.start_states();
            let items: Vec<Trajectory> = policies().flat_map(|policy| starts.map(|start| Trajectory { policy, start })).collect();
            let mut out = vec![sim::Outcome { min_distance: f64::INFINITY, success: false, steps_executed: 0 }; items.len()];
            let opts = kernel::Options { libm_trig: engine == Engine::FastLibm, ..kernel::Options::default() };
            kernel::simulate_batch_opts(opts, design, params, Stop::Early, &items, &mut out);
            let steps = out.iter().map(|o| o.steps_executed as u64).sum();
            let overlap = out.chunks(ENVIRONMENTS).map(|c| c.iter().filter(|o| o.success).count() as u8).collect();
            (overlap, steps)
        }
    }
}

/// Rows per parallel task of a whole-design sweep.
const ROWS_PER_TASK: usize = 8;

/// Sweeps every policy of the weight grid for one design with the fast kernel, in
/// parallel over groups of weight rows on the current rayon pool. The result does not
/// depend on the number of threads.
pub fn sweep_design(design: &Design, grid: &Grid, params: &SimParams) -> DesignSweep {
    sweep_design_with(Engine::Fast, design, grid, params)
}

/// [`sweep_design`] with the chosen engine.
pub fn sweep_design_with(engine: Engine, design: &Design, grid: &Grid, params: &SimParams) -> DesignSweep {
    let n = grid.weight_points;
    let parts: Vec<(Vec<u8>, u64)> = (0..n.div_ceil(ROWS_PER_TASK))
        .into_par_iter()
        .map(|t| sweep_rows_with(engine, design, grid, params, t * ROWS_PER_TASK..((t + 1) * ROWS_PER_TASK).min(n)))
        .collect();
    let steps = parts.iter().map(|r| r.1).sum();
    let overlap = parts.into_iter().flat_map(|r| r.0).collect();
    DesignSweep::from_overlap(n, overlap, steps)
}

/// Packs an overlap matrix (entries 0..4) two entries per byte, low nibble first.
pub fn pack_overlap(overlap: &[u8]) -> Vec<u8> {
    overlap.chunks(2).map(|c| c[0] | (c.get(1).copied().unwrap_or(0) << 4)).collect()
}

/// Unpacks `n` entries packed by [`pack_overlap`]; `None` if the bytes do not fit.
pub fn unpack_overlap(packed: &[u8], n: usize) -> Option<Vec<u8>> {
    if packed.len() != n.div_ceil(2) {
        return None;
    }
    let out: Vec<u8> = (0..n).map(|k| (packed[k / 2] >> (4 * (k % 2))) & 0x0f).collect();
    out.iter().all(|&v| v as usize <= ENVIRONMENTS).then_some(out)
}

/// The overlap matrix of a design's mirror image, derived exactly from the design's own.
///
/// Mirroring swaps `w1` and `w2` (a transpose) and permutes the environments, which
/// leaves the count of solved environments unchanged.
pub fn mirror_sweep(s: &DesignSweep) -> DesignSweep {
    let n = s.weight_points;
    let mut overlap = vec![0u8; n * n];
    for i in 0..n {
        for j in 0..n {
            overlap[j * n + i] = s.overlap[i * n + j];
        }
    }
    DesignSweep::from_overlap(n, overlap, s.steps_executed)
}
