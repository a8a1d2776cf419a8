//! Jobs: what each kind computes (`JobSpec`), its resumable state (`JobState`) and its
//! output (`JobOutput`). A worker drives a `JobState` step by step, checkpointing it
//! between steps; the same spec, seed and key give the same output however often the
//! job is interrupted and resumed.

use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, CheckpointError};
use crate::coopt::{CooptJob, CooptResult, CooptSpec, Variant};
use crate::error::SpecError;
use crate::optim::Method;
use crate::rng::Rng;
use crate::sim::{Design, SimParams};
use crate::sweep::{self, DesignSweep, GCounts, Grid, Symmetry};
use crate::training::{TrainingJob, TrainingResult, TrainingSpec};

/// A campaign phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// One job per design: the exhaustive policy sweep.
    Sweep,
    /// Design × method × seed policy training.
    Training,
    /// Variant × seed co-optimization.
    Coopt,
    /// Jobs that only wait (load tests).
    Noop,
}

impl Phase {
    /// Every phase.
    pub const ALL: [Phase; 4] = [Phase::Sweep, Phase::Training, Phase::Coopt, Phase::Noop];

    /// The phase's name.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Sweep => "sweep",
            Phase::Training => "training",
            Phase::Coopt => "coopt",
            Phase::Noop => "noop",
        }
    }

    /// Parses a phase name.
    pub fn parse(name: &str) -> Result<Self, SpecError> {
        Self::ALL.into_iter().find(|p| p.name() == name).ok_or_else(|| SpecError::UnknownName {
            what: "phase".into(),
            name: name.into(),
            expected: "sweep, training, coopt, noop".into(),
        })
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What one job computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobSpec {
    /// Sweep every policy of one design of the grid.
    Sweep {
        /// Design index on the grid.
        design: usize,
        /// Sensor and weight grids.
        grid: Grid,
        /// Simulation parameters.
        params: SimParams,
        /// Also deliver the design's mirror image (model.md §2), derived exactly from
        /// this design's overlap matrix instead of being swept again. Written by
        /// campaigns submitted before `symmetric`; new campaigns write `symmetric` only.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        mirror: bool,
        /// Also deliver the images of this design under these symmetries (each a
        /// different design of the grid), derived exactly from its overlap matrix.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        symmetric: Vec<Symmetry>,
    },
    /// Train one policy.
    Training {
        /// Design index on the training grid.
        design_index: usize,
        /// Sensor points of the training grid.
        sensor_points: usize,
        /// The run's seed.
        seed: u64,
        /// The job.
        spec: TrainingSpec,
    },
    /// Co-optimize body and policy (or policy only).
    Coopt {
        /// The run's seed.
        seed: u64,
        /// The job.
        spec: CooptSpec,
    },
    /// Wait `millis` milliseconds and finish (or, with `fail`, report an error: a
    /// fixture for retry and fault-injection tests).
    Noop {
        /// How long to wait.
        millis: u64,
        /// Fail instead of finishing.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        fail: bool,
    },
}

impl JobSpec {
    /// The job's phase.
    pub fn phase(&self) -> Phase {
        match self {
            JobSpec::Sweep { .. } => Phase::Sweep,
            JobSpec::Training { .. } => Phase::Training,
            JobSpec::Coopt { .. } => Phase::Coopt,
            JobSpec::Noop { .. } => Phase::Noop,
        }
    }

    /// Checks every value of the spec (specs also arrive over the network).
    pub fn validate(&self) -> Result<(), SpecError> {
        match self {
            JobSpec::Sweep { design, grid, params, symmetric, .. } => {
                grid.validate()?;
                params.validate()?;
                grid.design(*design)?;
                if !symmetric.is_empty() && self.sweep_partners().len() != symmetric.len() {
                    return Err(SpecError::Invalid {
                        name: "symmetric".into(),
                        reason: "lists a symmetry twice, or one that maps the design to itself or to another listed image".into(),
                    });
                }
                Ok(())
            }
            JobSpec::Training { spec, .. } => spec.validate(),
            JobSpec::Coopt { spec, .. } => spec.validate(),
            JobSpec::Noop { millis, .. } => {
                if *millis > 3_600_000 {
                    return Err(SpecError::Invalid { name: "millis".into(), reason: "at most one hour".into() });
                }
                Ok(())
            }
        }
    }

    /// The symmetries whose images a sweep job delivers (empty for other jobs).
    fn sweep_symmetries(&self) -> Vec<Symmetry> {
        match self {
            JobSpec::Sweep { mirror, symmetric, .. } if symmetric.is_empty() && *mirror => vec![Symmetry::Mirror],
            JobSpec::Sweep { symmetric, .. } => symmetric.clone(),
            _ => Vec::new(),
        }
    }

    /// The designs a sweep job delivers besides its own, with the symmetry of each:
    /// distinct images, none equal to the design itself.
    pub fn sweep_partners(&self) -> Vec<(Symmetry, usize)> {
        let JobSpec::Sweep { design, grid, .. } = self else { return Vec::new() };
        grid.orbit(*design, &self.sweep_symmetries())
    }
}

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
    fn step(&mut self) -> bool {
        let end = (self.next_row + SWEEP_ROWS_PER_STEP).min(self.grid.weight_points);
        let (rows, steps) = sweep::sweep_rows_with(sweep::Engine::Fast, &self.design, &self.grid, &self.params, self.next_row..end);
        self.overlap.extend(rows);
        self.steps_executed += steps;
        self.next_row = end;
        self.next_row == self.grid.weight_points
    }
}

/// A job in progress, serialisable between steps. Noop jobs have no state here: they
/// involve no computation, only waiting, which is the worker's business.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum JobState {
    /// A sweep job.
    Sweep(SweepState),
    /// A training job.
    Training {
        /// Design index on the training grid.
        design_index: usize,
        /// The run's seed.
        seed: u64,
        /// The optimizer run.
        job: Box<TrainingJob>,
    },
    /// A co-optimization job.
    Coopt {
        /// The run's seed.
        seed: u64,
        /// The Borg run.
        job: Box<CooptJob>,
    },
}

/// The checkpoint kind of job states.
pub const CHECKPOINT_KIND: &str = "job";

/// Why a job cannot start or resume.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JobError {
    /// The spec is unusable.
    #[error("invalid job spec: {0}")]
    Spec(#[from] SpecError),
    /// The checkpoint is unusable.
    #[error("unusable checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    /// Noop jobs have no computation state.
    #[error("noop jobs have no computation state")]
    Noop,
}

impl JobState {
    /// Starts a job; its random stream is `Rng::for_job(campaign_seed, identity)`.
    pub fn start(spec: &JobSpec, campaign_seed: u64, identity: &str) -> Result<Self, JobError> {
        spec.validate()?;
        let rng = Rng::for_job(campaign_seed, identity);
        Ok(match spec {
            JobSpec::Sweep { design, grid, params, .. } => JobState::Sweep(SweepState {
                design_index: *design,
                design: grid.design(*design)?,
                grid: *grid,
                params: *params,
                next_row: 0,
                overlap: Vec::with_capacity(grid.policies()),
                steps_executed: 0,
                symmetric: spec.sweep_partners(),
            }),
            JobSpec::Training { design_index, seed, spec, .. } => JobState::Training {
                design_index: *design_index,
                seed: *seed,
                job: Box::new(TrainingJob::new(spec.clone(), rng)?),
            },
            JobSpec::Coopt { seed, spec } => JobState::Coopt { seed: *seed, job: Box::new(CooptJob::new(spec.clone(), rng)?) },
            JobSpec::Noop { .. } => return Err(JobError::Noop),
        })
    }

    /// Resumes from checkpoint bytes, checking that they belong to this spec.
    pub fn resume(spec: &JobSpec, bytes: &[u8]) -> Result<Self, JobError> {
        spec.validate()?;
        let state: JobState = checkpoint::decode(CHECKPOINT_KIND, bytes)?;
        if !state.matches(spec) {
            return Err(CheckpointError::Corrupt("the checkpoint belongs to another job".into()).into());
        }
        Ok(state)
    }

    fn matches(&self, spec: &JobSpec) -> bool {
        match (self, spec) {
            (JobState::Sweep(s), JobSpec::Sweep { design, grid, params, .. }) => {
                s.design_index == *design
                    && s.symmetric == spec.sweep_partners()
                    && s.grid == *grid
                    && s.params == *params
                    && s.overlap.len() == s.next_row * grid.weight_points
            }
            (JobState::Training { seed: a, job, .. }, JobSpec::Training { seed: b, spec, .. }) => a == b && job.spec() == spec,
            (JobState::Coopt { seed: a, job }, JobSpec::Coopt { seed: b, spec }) => a == b && job.spec() == spec,
            _ => false,
        }
    }

    /// The state as checkpoint bytes.
    pub fn checkpoint(&self) -> Vec<u8> {
        checkpoint::encode(CHECKPOINT_KIND, self)
    }

    /// Runs one step. Returns true once the job is finished.
    pub fn step(&mut self) -> bool {
        match self {
            JobState::Sweep(s) => s.step(),
            JobState::Training { job, .. } => job.step(),
            JobState::Coopt { job, .. } => job.step(),
        }
    }

    /// Whether the job is finished.
    pub fn is_done(&self) -> bool {
        match self {
            JobState::Sweep(s) => s.next_row == s.grid.weight_points,
            JobState::Training { job, .. } => job.is_done(),
            JobState::Coopt { job, .. } => job.is_done(),
        }
    }

    /// The output, once finished.
    pub fn output(&self) -> Option<JobOutput> {
        if !self.is_done() {
            return None;
        }
        Some(match self {
            JobState::Sweep(s) => {
                let r = DesignSweep::from_overlap(s.grid.weight_points, s.overlap.clone(), s.steps_executed);
                let mut out = SweepOutput::new(s.design_index, &s.design, &s.grid, &s.params, &r);
                out.symmetric = s
                    .symmetric
                    .iter()
                    .filter_map(|&(symmetry, m)| Some(SymmetricDesign::new(symmetry, m, &s.grid.design(m).ok()?)))
                    .collect();
                JobOutput::Sweep(out)
            }
            JobState::Training { design_index, seed, job } => JobOutput::Training(TrainingOutput {
                design: *design_index,
                l1: [job.spec().design.l1.x, job.spec().design.l1.y],
                l2: [job.spec().design.l2.x, job.spec().design.l2.y],
                method: job.spec().method,
                seed: *seed,
                result: job.result()?,
            }),
            JobState::Coopt { seed, job } => {
                JobOutput::Coopt(CooptOutput { variant: job.spec().variant, seed: *seed, result: job.result()? })
            }
        })
    }
}

/// The result of a sweep job. The overlap matrix travels and is stored separately,
/// packed two entries per byte ([`sweep::pack_overlap`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepOutput {
    /// Design index.
    pub design: usize,
    /// Sensor 1 offset.
    pub l1: [f64; 2],
    /// Sensor 2 offset.
    pub l2: [f64; 2],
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
    /// The design's mirror image, delivered with it, in results stored before
    /// `symmetric` (read, never written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mirror: Option<MirrorDesign>,
    /// The design's images under the model's symmetries, delivered with it (their
    /// results follow exactly from this design's; [`SweepOutput::expand`] writes them out).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetric: Vec<SymmetricDesign>,
    /// Set on a result derived by symmetry: the design it was derived from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub derived_from: Option<usize>,
    /// The packed overlap matrix (not serialised into the JSON document).
    #[serde(skip)]
    pub overlap_packed: Vec<u8>,
}

/// A design delivered with a sweep result, derived by one of the model's symmetries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SymmetricDesign {
    /// The symmetry that maps the swept design to this one.
    pub symmetry: Symmetry,
    /// Design index.
    pub design: usize,
    /// Sensor 1 offset.
    pub l1: [f64; 2],
    /// Sensor 2 offset.
    pub l2: [f64; 2],
}

impl SymmetricDesign {
    /// Design `index`, the image under `symmetry`, with its sensor offsets.
    pub fn new(symmetry: Symmetry, index: usize, d: &Design) -> Self {
        Self { symmetry, design: index, l1: [d.l1.x, d.l1.y], l2: [d.l2.x, d.l2.y] }
    }
}

/// A mirror design delivered with a sweep result (results stored before
/// [`SymmetricDesign`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MirrorDesign {
    /// Design index.
    pub design: usize,
    /// Sensor 1 offset.
    pub l1: [f64; 2],
    /// Sensor 2 offset.
    pub l2: [f64; 2],
}

impl SweepOutput {
    /// Builds the output of a finished sweep.
    pub fn new(design_index: usize, design: &Design, grid: &Grid, params: &SimParams, r: &DesignSweep) -> Self {
        Self {
            design: design_index,
            l1: [design.l1.x, design.l1.y],
            l2: [design.l2.x, design.l2.y],
            g: r.g,
            m_l: r.m_l,
            m_ci: r.m_ci,
            steps_executed: r.steps_executed,
            weight_points: r.weight_points,
            sensor_points: grid.sensor_points,
            params: *params,
            mirror: None,
            symmetric: Vec::new(),
            derived_from: None,
            overlap_packed: sweep::pack_overlap(&r.overlap),
        }
    }

    /// This result and the result of every symmetric design it carries, derived from
    /// it: the same `g`, `M_L` and `M_CI`, the overlap matrix permuted by the symmetry
    /// (when the packed matrix is attached), no steps of their own.
    pub fn expand(mut self) -> Vec<SweepOutput> {
        let mut partners = std::mem::take(&mut self.symmetric);
        if let Some(m) = self.mirror.take() {
            partners.push(SymmetricDesign { symmetry: Symmetry::Mirror, design: m.design, l1: m.l1, l2: m.l2 });
        }
        if partners.is_empty() {
            return vec![self];
        }
        let n = self.weight_points;
        let own = sweep::unpack_overlap(&self.overlap_packed, n * n).map(|o| DesignSweep::from_overlap(n, o, 0));
        let mut out = Vec::with_capacity(partners.len() + 1);
        for p in partners {
            let overlap_packed = own.as_ref().map(|o| sweep::pack_overlap(&p.symmetry.sweep(o).overlap)).unwrap_or_default();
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

/// The result of a training job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingOutput {
    /// Design index on the training grid.
    pub design: usize,
    /// Sensor 1 offset.
    pub l1: [f64; 2],
    /// Sensor 2 offset.
    pub l2: [f64; 2],
    /// The optimizer.
    pub method: Method,
    /// The run's seed.
    pub seed: u64,
    /// The run.
    pub result: TrainingResult,
}

/// The result of a co-optimization job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptOutput {
    /// The variant.
    pub variant: Variant,
    /// The run's seed.
    pub seed: u64,
    /// The run.
    pub result: CooptResult,
}

/// What a finished job produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobOutput {
    /// A design's sweep.
    Sweep(SweepOutput),
    /// A training run.
    Training(TrainingOutput),
    /// A co-optimization run.
    Coopt(CooptOutput),
    /// A noop job.
    Noop,
}

impl JobOutput {
    /// The phase that produces this output.
    pub fn phase(&self) -> Phase {
        match self {
            JobOutput::Sweep(_) => Phase::Sweep,
            JobOutput::Training(_) => Phase::Training,
            JobOutput::Coopt(_) => Phase::Coopt,
            JobOutput::Noop => Phase::Noop,
        }
    }

    /// The binary side-car stored with the result (the packed overlap matrix).
    pub fn blob(&self) -> Vec<u8> {
        match self {
            JobOutput::Sweep(s) => s.overlap_packed.clone(),
            _ => Vec::new(),
        }
    }

    /// Checks that every number is finite (results must not carry NaN).
    pub fn validate(&self) -> Result<(), SpecError> {
        let bad = |name: &str| Err(SpecError::Invalid { name: name.into(), reason: "must be finite".into() });
        match self {
            JobOutput::Sweep(s) => {
                if !(s.m_l.is_finite() && s.m_ci.is_finite()) {
                    return bad("m_l/m_ci");
                }
            }
            JobOutput::Training(t) => {
                if !t.result.best_loss.is_finite() || t.result.best_weights.iter().any(|w| !w.is_finite()) {
                    return bad("best_loss/best_weights");
                }
            }
            JobOutput::Coopt(c) => {
                if c.result.best_genome.iter().chain(&c.result.best_objectives).any(|v| !v.is_finite())
                    || c.result.dtw.iter().any(|d| !d.score.is_finite())
                {
                    return bad("best_genome/best_objectives/dtw");
                }
            }
            JobOutput::Noop => {}
        }
        Ok(())
    }
}
