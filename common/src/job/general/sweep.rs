//! The sweep job of the general model (issue 19): every policy of one design under a
//! [`Model`] of `K` environments and `N` sensors, a few hundred policies per step; its
//! state and its output. The paper's model keeps its own sweep job ([`super::sweep`]),
//! whose symmetries it alone provably has; this one never claims a symmetry.

use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::general::kernel as gkernel;
use crate::general::sweep as gsweep;
use crate::general::{Model, MAX_SYNAPSES};
use crate::sim::{SimParams, Vec2};
use crate::sweep::{self, Grid};

/// What a general sweep job computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralSweepSpec {
    /// Design index on the grid for the model's sensor count.
    pub design: usize,
    /// Sensor and weight grids.
    pub grid: Grid,
    /// Simulation parameters (their `start_distance` is unused: the model's starts rule).
    pub params: SimParams,
    /// Body plan and world.
    pub model: Model,
    /// Policies swept (the grid's `n²` for two weights; a sample for more).
    pub policies: usize,
}

impl GeneralSweepSpec {
    /// Checks every value (specs also arrive over the network).
    pub fn validate(&self) -> Result<(), SpecError> {
        self.grid.validate()?;
        self.params.validate()?;
        self.model.validate()?;
        gsweep::design(&self.grid, self.model.sensors, self.design)?;
        gsweep::check_policies(&self.grid, self.model.weights(), self.policies)?;
        crate::job::work::check_sweep(
            self.policies,
            self.model.environments(),
            &self.params,
            "policies",
        )
    }
}

/// Policies per step of a general sweep (the paper sweep's 8 rows of 121).
pub const POLICIES_PER_STEP: usize = 968;

/// A general sweep in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralSweepState {
    spec: GeneralSweepSpec,
    design: Vec<Vec2>,
    next: usize,
    overlap: Vec<u8>,
    steps_executed: u64,
    /// The policy set, drawn again after a resume (a function of the spec alone).
    #[serde(skip)]
    policies: Vec<[f64; MAX_SYNAPSES]>,
}

impl GeneralSweepState {
    /// A sweep of `spec` from its first policy.
    pub fn start(spec: &GeneralSweepSpec) -> Result<Self, crate::job::JobError> {
        spec.validate()?;
        Ok(Self {
            design: gsweep::design(&spec.grid, spec.model.sensors, spec.design)?,
            spec: spec.clone(),
            next: 0,
            overlap: crate::job::reserved(spec.policies, "the sweep's overlap matrix")?,
            steps_executed: 0,
            policies: Vec::new(),
        })
    }

    /// Whether this state is a sweep of `spec`.
    pub fn matches(&self, spec: &GeneralSweepSpec) -> bool {
        self.spec == *spec && self.overlap.len() == self.next && self.next <= spec.policies
    }

    /// Whether every policy is swept.
    pub fn is_done(&self) -> bool {
        self.next == self.spec.policies
    }

    /// Sweeps the next policies; true once every policy is swept.
    pub fn step(&mut self) -> bool {
        if self.policies.is_empty() {
            self.policies = gsweep::policies(
                &self.spec.grid,
                self.spec.model.weights(),
                self.spec.policies,
            );
        }
        let end = (self.next + POLICIES_PER_STEP).min(self.spec.policies);
        let (o, steps) = gsweep::overlap(
            gkernel::default_isa(),
            &self.spec.model,
            &self.design,
            &self.spec.params,
            &self.policies[self.next..end],
        );
        self.overlap.extend(o);
        self.steps_executed += steps;
        self.next = end;
        self.is_done()
    }

    /// Test-only: takes `overlap` as if every policy were swept (made-up results for the
    /// bookkeeping benchmarks of `coordctl bench --campaign`; no science).
    #[doc(hidden)]
    pub fn set_overlap_for_tests(&mut self, overlap: Vec<u8>) {
        self.next = overlap.len();
        self.overlap = overlap;
    }

    /// The output, once every policy is swept.
    pub fn output(&self) -> GeneralSweepOutput {
        let g = gsweep::g_counts(&self.overlap, self.spec.model.environments());
        GeneralSweepOutput {
            design: self.spec.design,
            sensors: self.design.iter().map(|l| [l.x, l.y]).collect(),
            m_l: gsweep::learnability(&g),
            m_ci: gsweep::interference_resistance(&g),
            g,
            policies: self.spec.policies,
            steps_executed: self.steps_executed,
            sensor_points: self.spec.grid.sensor_points,
            weight_points: self.spec.grid.weight_points,
            params: self.spec.params,
            model: self.spec.model.clone(),
            overlap_packed: sweep::pack_overlap(&self.overlap),
        }
    }
}

/// The result of a general sweep job; the overlap vector (one entry per policy, 0..K)
/// travels and is stored separately, packed two entries per byte.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralSweepOutput {
    /// Design index.
    pub design: usize,
    /// The sensor offsets `[x, y]`, sensor 1 first.
    pub sensors: Vec<[f64; 2]>,
    /// `g_0..g_K`.
    pub g: Vec<u64>,
    /// Learnability `g_K / policies`.
    pub m_l: f64,
    /// Resistance to catastrophic interference `g_K / (g_1 + … + g_K)`.
    pub m_ci: f64,
    /// Policies swept.
    pub policies: usize,
    /// Euler steps executed.
    pub steps_executed: u64,
    /// Sensor grid size.
    pub sensor_points: usize,
    /// Weight grid size.
    pub weight_points: usize,
    /// Simulation parameters.
    pub params: SimParams,
    /// Body plan and world.
    pub model: Model,
    /// The packed overlap vector (not serialised into the JSON document).
    #[serde(skip)]
    pub overlap_packed: Vec<u8>,
}
