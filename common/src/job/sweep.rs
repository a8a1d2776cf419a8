//! The sweep job (model.md §2): every policy of one design, a few rows of the weight
//! grid per step, delivering the designs its symmetries map it to; its state and its
//! output.

use serde::{Deserialize, Serialize};

use super::{stored, JobSpec};
use crate::sim::{Design, SimParams, Vec2};
use crate::sweep::{self, DesignSweep, GCounts, Grid, SymmetricDesign, Symmetry};

/// Sweep rows computed per step (the checkpoint granularity of a sweep job; one kernel
/// batch of 8 × 121 × 4 trajectories on the paper grid).
pub const SWEEP_ROWS_PER_STEP: usize = 8;

/// A sweep job in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepState {
    design_index: usize,
    design: Design,
    grid: Grid,
    params: SimParams,
    next_row: usize,
    overlap: Vec<u8>,
    steps_executed: u64,
    /// The symmetric designs delivered with this one.
    symmetric: Vec<(Symmetry, usize)>,
}

impl SweepState {
    /// A sweep of `spec`'s design from its first row.
    pub(super) fn start(spec: &JobSpec) -> Result<Self, super::JobError> {
        let JobSpec::Sweep {
            design,
            grid,
            params,
            ..
        } = spec
        else {
            unreachable!("a sweep state is made from a sweep spec")
        };
        Ok(Self {
            design_index: *design,
            design: grid.design(*design)?,
            grid: *grid,
            params: *params,
            next_row: 0,
            overlap: super::reserved(grid.policies(), "the sweep's overlap matrix")?,
            steps_executed: 0,
            symmetric: spec.sweep_partners(),
        })
    }

    /// Whether this state is a sweep of `spec` (a checkpoint handed to the right job).
    pub(super) fn matches(&self, spec: &JobSpec) -> bool {
        let JobSpec::Sweep {
            design,
            grid,
            params,
            ..
        } = spec
        else {
            return false;
        };
        self.design_index == *design
            && self.symmetric == spec.sweep_partners()
            && self.grid == *grid
            && self.params == *params
            && self.overlap.len() == self.next_row * grid.weight_points
    }

    /// Whether every row is swept.
    pub(super) fn is_done(&self) -> bool {
        self.next_row == self.grid.weight_points
    }

    /// The output, once every row is swept.
    pub(super) fn output(&self) -> SweepOutput {
        let r = DesignSweep::from_overlap(
            self.grid.weight_points,
            self.overlap.clone(),
            self.steps_executed,
        );
        let mut out = SweepOutput::new(
            self.design_index,
            &self.design,
            &self.grid,
            &self.params,
            &r,
        );
        out.symmetric = self
            .symmetric
            .iter()
            .filter_map(|&(symmetry, m)| {
                Some(SymmetricDesign::new(
                    symmetry,
                    m,
                    &self.grid.design(m).ok()?,
                ))
            })
            .collect();
        out
    }

    /// Sweeps the next rows; true once every row is swept.
    pub(super) fn step(&mut self) -> bool {
        let end = (self.next_row + SWEEP_ROWS_PER_STEP).min(self.grid.weight_points);
        let (rows, steps) = sweep::sweep_rows_with(
            crate::engine::Engine::Fast,
            &self.design,
            &self.grid,
            &self.params,
            self.next_row..end,
        );
        self.overlap.extend(rows);
        self.steps_executed += steps;
        self.next_row = end;
        self.next_row == self.grid.weight_points
    }
}

/// The result of a sweep job. The overlap matrix travels and is stored separately,
/// packed two entries per byte ([`sweep::pack_overlap`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepOutput {
    /// Design index.
    pub design: usize,
    /// Sensor 1 offset.
    #[serde(with = "crate::sim::pair")]
    pub l1: Vec2,
    /// Sensor 2 offset.
    #[serde(with = "crate::sim::pair")]
    pub l2: Vec2,
    /// `g_0..g_4`.
    pub g: GCounts,
    /// Learnability.
    pub m_l: f64,
    /// Resistance to catastrophic interference.
    pub m_ci: f64,
    /// Euler steps executed.
    pub steps_executed: u64,
    /// Weight grid size.
    pub weight_points: usize,
    /// Sensor grid size (0 in results stored before it was recorded).
    #[serde(default)]
    pub sensor_points: usize,
    /// Simulation parameters of the sweep (so figures can redraw its trajectories);
    /// the reference values in results stored before they were recorded.
    #[serde(default)]
    pub params: SimParams,
    /// The design's images under the model's symmetries, delivered with it (their
    /// results follow exactly from this design's; [`SweepOutput::expand`] writes them out).
    /// Results stored before this field hold a `mirror` object instead, read here.
    #[serde(
        default,
        skip_serializing_if = "Vec::is_empty",
        alias = "mirror",
        deserialize_with = "stored::symmetric_designs"
    )]
    pub symmetric: Vec<SymmetricDesign>,
    /// Set on a result derived by symmetry: the design it was derived from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub derived_from: Option<usize>,
    /// The packed overlap matrix (not serialised into the JSON document).
    #[serde(skip)]
    pub overlap_packed: Vec<u8>,
}

impl SweepOutput {
    /// Builds the output of a finished sweep.
    pub fn new(
        design_index: usize,
        design: &Design,
        grid: &Grid,
        params: &SimParams,
        r: &DesignSweep,
    ) -> Self {
        Self {
            design: design_index,
            l1: design.l1,
            l2: design.l2,
            g: r.g,
            m_l: r.m_l,
            m_ci: r.m_ci,
            steps_executed: r.steps_executed,
            weight_points: r.weight_points,
            sensor_points: grid.sensor_points,
            params: *params,
            symmetric: Vec::new(),
            derived_from: None,
            overlap_packed: sweep::pack_overlap(&r.overlap),
        }
    }

    /// This result and the result of every symmetric design it carries, derived from
    /// it: the same `g`, `M_L` and `M_CI`, the overlap matrix permuted by the symmetry
    /// (when the packed matrix is attached), no steps of their own.
    pub fn expand(mut self) -> Vec<SweepOutput> {
        let partners = std::mem::take(&mut self.symmetric);
        if partners.is_empty() {
            return vec![self];
        }
        let n = self.weight_points;
        let own = sweep::unpack_overlap(&self.overlap_packed, n * n)
            .map(|o| DesignSweep::from_overlap(n, o, 0));
        let mut out = Vec::with_capacity(partners.len() + 1);
        for p in partners {
            let overlap_packed = own
                .as_ref()
                .map(|o| sweep::pack_overlap(&p.symmetry.sweep(o).overlap))
                .unwrap_or_default();
            out.push(SweepOutput {
                design: p.design,
                l1: p.l1,
                l2: p.l2,
                steps_executed: 0,
                derived_from: Some(self.design),
                overlap_packed,
                ..self.clone()
            });
        }
        out.insert(0, self);
        out
    }
}
