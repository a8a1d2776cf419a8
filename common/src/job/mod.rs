//! Jobs: what each kind computes (`JobSpec`), its resumable state (`JobState`) and its
//! output (`JobOutput`) — the envelopes here, each kind in its own module (`sweep`,
//! `training`, `coopt`; noop jobs only wait, which is the worker's business), and how
//! documents stored in older forms are read (`stored`). A worker drives a `JobState`
//! step by step, checkpointing it between steps; the same spec, seed and identity give
//! the same output however often the job is interrupted and resumed.

pub mod cohort;
pub mod content;
pub mod coopt;
pub mod general;
pub mod kinds;
pub mod scoring;
mod stored;
pub mod sweep;
pub mod training;
pub mod work;

pub use crate::sweep::SymmetricDesign;
pub use coopt::CooptOutput;
pub use general::{
    GeneralCooptJob, GeneralCooptOutput, GeneralCooptSpec, GeneralSweepOutput, GeneralSweepSpec,
    GeneralSweepState, GeneralTrainingJob, GeneralTrainingOutput, GeneralTrainingSpec,
};
pub use kinds::Job;
pub use sweep::{SweepOutput, SweepState, SWEEP_ROWS_PER_STEP};
pub use training::TrainingOutput;

use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, CheckpointError};
use crate::error::SpecError;
use crate::job::coopt::{CooptJob, CooptSpec};
use crate::job::training::{Protocol, TrainingJob, TrainingSpec};
use crate::rng::Rng;
use crate::sim::SimParams;
use crate::sweep::{Grid, Symmetry};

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
        <Self as crate::names::Named>::parse(name)
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The labels a job is counted under ([`JobSpec::labels`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JobLabels {
    /// The job's phase.
    pub phase: Phase,
    /// The optimizer of a training job, the variant of a co-optimization job (of the
    /// paper's model or a general one), else the phase's name.
    pub method: &'static str,
    /// The design index of a job with a fixed body on a grid (a sweep's design, a
    /// training run's design on its sensor grid); none for co-optimization, which moves
    /// the body, and for noop jobs.
    pub design: Option<usize>,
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
        /// Also deliver the images of this design under these symmetries (each a
        /// different design of the grid), derived exactly from its overlap matrix
        /// instead of being swept again. Specs stored before this field say
        /// `mirror: true` instead, read as `[mirror]`.
        #[serde(
            default,
            skip_serializing_if = "Vec::is_empty",
            alias = "mirror",
            deserialize_with = "stored::symmetries"
        )]
        symmetric: Vec<Symmetry>,
    },
    /// Sweep every policy of one design under the general model (`K` environments,
    /// `N` sensors; issue 19).
    GeneralSweep(GeneralSweepSpec),
    /// Train one policy under the general model.
    GeneralTraining {
        /// The run's seed.
        seed: u64,
        /// The job.
        spec: GeneralTrainingSpec,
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
    /// Co-optimize body and policy (or policy only) under the general model.
    GeneralCoopt {
        /// The run's seed.
        seed: u64,
        /// The job.
        spec: GeneralCooptSpec,
    },
    /// Co-optimize body and policy (or policy only).
    Coopt {
        /// The run's seed.
        seed: u64,
        /// The job.
        spec: CooptSpec,
        /// Sweep the run's final body on this grid's weights when the run ends (model.md
        /// §5: the reference swept every best genome it saved); absent in jobs without it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sweep_final_body: Option<Grid>,
    },
    /// Wait `millis` milliseconds and finish (or, with `fail`, report an error: a
    /// fixture for retry and fault-injection tests).
    Noop {
        /// How long to wait.
        millis: u64,
        /// Fail instead of finishing.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        fail: bool,
        /// Test-only: panic instead of finishing (a fixture for failure-reason tests).
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        panic: bool,
        /// Test-only: hold this many MiB of touched memory while waiting (a fixture for
        /// out-of-memory tests under SLURM's memory cgroup).
        #[serde(default, skip_serializing_if = "is_zero")]
        alloc_mb: u64,
    },
}

impl JobSpec {
    /// The job's phase.
    pub fn phase(&self) -> Phase {
        match self {
            JobSpec::Sweep { .. } | JobSpec::GeneralSweep(_) => Phase::Sweep,
            JobSpec::Training { .. } | JobSpec::GeneralTraining { .. } => Phase::Training,
            JobSpec::Coopt { .. } | JobSpec::GeneralCoopt { .. } => Phase::Coopt,
            JobSpec::Noop { .. } => Phase::Noop,
        }
    }

    /// What the store counts the job under (`status --by phase|method|design`): common
    /// owns these, so the coordinator never reads a spec's JSON to find them.
    pub fn labels(&self) -> JobLabels {
        let (method, design) = match self {
            JobSpec::Sweep { design, .. } => (None, Some(*design)),
            JobSpec::GeneralSweep(spec) => (None, Some(spec.design)),
            JobSpec::Training {
                design_index, spec, ..
            } => (Some(spec.method.name()), Some(*design_index)),
            JobSpec::GeneralTraining { spec, .. } => (Some(spec.method.name()), Some(spec.design)),
            JobSpec::Coopt { spec, .. } => (Some(spec.variant.name()), None),
            JobSpec::GeneralCoopt { spec, .. } => (Some(spec.variant.name()), None),
            JobSpec::Noop { .. } => (None, None),
        };
        let phase = self.phase();
        JobLabels {
            phase,
            method: method.unwrap_or(phase.name()),
            design,
        }
    }

    /// Checks every value of the spec (specs also arrive over the network).
    pub fn validate(&self) -> Result<(), SpecError> {
        match self {
            JobSpec::Sweep {
                design,
                grid,
                params,
                symmetric,
                ..
            } => {
                grid.validate()?;
                params.validate()?;
                grid.design(*design)?;
                work::check_sweep(
                    grid.policies(),
                    crate::sim::ENVIRONMENTS,
                    params,
                    "weight_points",
                )?;
                if !symmetric.is_empty() && self.sweep_partners().len() != symmetric.len() {
                    return Err(SpecError::Invalid {
                        name: "symmetric".into(),
                        reason: "lists a symmetry twice, or one that maps the design to itself or to another listed image".into(),
                    });
                }
                Ok(())
            }
            JobSpec::GeneralSweep(spec) => spec.validate(),
            JobSpec::GeneralTraining { spec, .. } => spec.validate(),
            JobSpec::GeneralCoopt { spec, .. } => spec.validate(),
            JobSpec::Training { spec, .. } => spec.validate(),
            JobSpec::Coopt {
                spec,
                sweep_final_body,
                ..
            } => {
                spec.validate()?;
                if let Some(grid) = sweep_final_body {
                    grid.validate()?;
                    work::check_sweep(
                        grid.policies(),
                        crate::sim::ENVIRONMENTS,
                        &spec.params,
                        "weight_points",
                    )?;
                }
                Ok(())
            }
            JobSpec::Noop {
                millis, alloc_mb, ..
            } => {
                if *millis > NOOP_MAX_MILLIS {
                    return Err(SpecError::Invalid {
                        name: "millis".into(),
                        reason: "must be at most 3,600,000 (one hour)".into(),
                    });
                }
                if *alloc_mb > NOOP_MAX_ALLOC_MB {
                    return Err(SpecError::Invalid {
                        name: "alloc_mb".into(),
                        reason: format!("must be at most {NOOP_MAX_ALLOC_MB}"),
                    });
                }
                Ok(())
            }
        }
    }

    /// The designs a sweep job delivers besides its own, with the symmetry of each:
    /// distinct images, none equal to the design itself (empty for other jobs).
    pub fn sweep_partners(&self) -> Vec<(Symmetry, usize)> {
        let JobSpec::Sweep {
            design,
            grid,
            symmetric,
            ..
        } = self
        else {
            return Vec::new();
        };
        grid.orbit(*design, symmetric)
    }
}

/// The longest a noop job may wait, in milliseconds (one hour).
pub const NOOP_MAX_MILLIS: u64 = 3_600_000;

/// The most memory a (test-only) noop job may hold, MiB.
pub const NOOP_MAX_ALLOC_MB: u64 = 16_384;

fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// A job in progress, serialisable between steps. Noop jobs have no state here: they
/// involve no computation, only waiting, which is the worker's business.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum JobState {
    /// A sweep job.
    Sweep(SweepState),
    /// A training job of the prose protocol, in the checkpoint form it had before
    /// protocols existed.
    Training(kinds::ProseTraining),
    /// A co-optimization job.
    Coopt(kinds::Coopt),
    /// A sweep under the general model (appended: checkpoints of the others keep their tags).
    GeneralSweep(Box<GeneralSweepState>),
    /// A training job of the prose protocol under the general model.
    GeneralTraining(kinds::GeneralProseTraining),
    /// A co-optimization job under the general model.
    GeneralCoopt(kinds::GeneralCoopt),
    /// A training job of the reference protocol (appended, as every later variant).
    ReferenceTraining(kinds::ReferenceTraining),
    /// A training job of the reference protocol under the general model.
    GeneralReferenceTraining(kinds::GeneralReferenceTraining),
    /// A co-optimization job that ends by sweeping its final body's weight grid
    /// (model.md §5; appended).
    CooptFinalBody(kinds::CooptFinalBody),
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
    /// The job's memory could not be reserved (issue 28, finding 4: a job fails as
    /// `app_error` then, instead of aborting its worker).
    #[error("cannot reserve {bytes} bytes for {what}")]
    Memory {
        /// What the memory was for.
        what: &'static str,
        /// How much was asked for.
        bytes: usize,
    },
}

/// An empty vector with room for `n` elements, or [`JobError::Memory`] when the
/// allocator refuses (a job's largest buffers, reserved when the job starts).
pub(crate) fn reserved<T>(n: usize, what: &'static str) -> Result<Vec<T>, JobError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| JobError::Memory {
        what,
        bytes: n.saturating_mul(std::mem::size_of::<T>()),
    })?;
    Ok(v)
}

impl JobState {
    /// Starts a job; its random stream is `Rng::for_job(campaign_seed, identity)`.
    pub fn start(spec: &JobSpec, campaign_seed: u64, identity: &str) -> Result<Self, JobError> {
        spec.validate()?;
        let rng = Rng::for_job(campaign_seed, identity);
        Ok(match spec {
            JobSpec::Sweep { .. } => JobState::Sweep(SweepState::start(spec)?),
            JobSpec::GeneralSweep(spec) => {
                JobState::GeneralSweep(Box::new(GeneralSweepState::start(spec)?))
            }
            JobSpec::GeneralTraining { seed, spec } => {
                let (seed, job) = (*seed, Box::new(GeneralTrainingJob::new(spec.clone(), rng)?));
                match spec.protocol {
                    Protocol::Prose => {
                        JobState::GeneralTraining(kinds::GeneralProseTraining { seed, job })
                    }
                    Protocol::Reference => {
                        JobState::GeneralReferenceTraining(kinds::GeneralReferenceTraining {
                            seed,
                            job,
                        })
                    }
                }
            }
            JobSpec::GeneralCoopt { seed, spec } => JobState::GeneralCoopt(kinds::GeneralCoopt {
                seed: *seed,
                job: Box::new(GeneralCooptJob::new(spec.clone(), rng)?),
            }),
            JobSpec::Training {
                design_index,
                seed,
                spec,
                ..
            } => {
                let (design_index, seed) = (*design_index, *seed);
                let job = Box::new(TrainingJob::new(spec.clone(), rng)?);
                match spec.protocol {
                    Protocol::Prose => JobState::Training(kinds::ProseTraining {
                        design_index,
                        seed,
                        job,
                    }),
                    Protocol::Reference => JobState::ReferenceTraining(kinds::ReferenceTraining {
                        design_index,
                        seed,
                        job,
                    }),
                }
            }
            JobSpec::Coopt {
                seed,
                spec,
                sweep_final_body,
            } => {
                let (seed, job) = (*seed, Box::new(CooptJob::new(spec.clone(), rng)?));
                match sweep_final_body {
                    None => JobState::Coopt(kinds::Coopt { seed, job }),
                    Some(grid) => JobState::CooptFinalBody(kinds::CooptFinalBody {
                        seed,
                        grid: *grid,
                        job,
                        body: None,
                    }),
                }
            }
            JobSpec::Noop { .. } => return Err(JobError::Noop),
        })
    }

    /// Resumes from checkpoint bytes, checking that they belong to this spec.
    pub fn resume(spec: &JobSpec, bytes: &[u8]) -> Result<Self, JobError> {
        spec.validate()?;
        let state: JobState = checkpoint::decode(CHECKPOINT_KIND, bytes)?;
        if !state.matches(spec) {
            return Err(
                CheckpointError::Corrupt("the checkpoint belongs to another job".into()).into(),
            );
        }
        Ok(state)
    }

    /// The job, whatever its kind (the one dispatch over the kinds).
    fn job(&self) -> &dyn Job {
        match self {
            JobState::Sweep(j) => j,
            JobState::Training(j) => j,
            JobState::Coopt(j) => j,
            JobState::GeneralSweep(j) => j.as_ref(),
            JobState::GeneralTraining(j) => j,
            JobState::GeneralCoopt(j) => j,
            JobState::ReferenceTraining(j) => j,
            JobState::GeneralReferenceTraining(j) => j,
            JobState::CooptFinalBody(j) => j,
        }
    }

    /// The job, to step.
    fn job_mut(&mut self) -> &mut dyn Job {
        match self {
            JobState::Sweep(j) => j,
            JobState::Training(j) => j,
            JobState::Coopt(j) => j,
            JobState::GeneralSweep(j) => j.as_mut(),
            JobState::GeneralTraining(j) => j,
            JobState::GeneralCoopt(j) => j,
            JobState::ReferenceTraining(j) => j,
            JobState::GeneralReferenceTraining(j) => j,
            JobState::CooptFinalBody(j) => j,
        }
    }

    fn matches(&self, spec: &JobSpec) -> bool {
        self.job().spec_matches(spec)
    }

    /// The state as checkpoint bytes.
    pub fn checkpoint(&self) -> Vec<u8> {
        checkpoint::encode(CHECKPOINT_KIND, self)
    }

    /// Runs one step. Returns true once the job is finished.
    pub fn step(&mut self) -> bool {
        self.job_mut().step()
    }

    /// Whether the job is finished.
    pub fn is_done(&self) -> bool {
        self.job().is_done()
    }

    /// The output, once finished.
    pub fn output(&self) -> Option<JobOutput> {
        self.job().output()
    }

    /// The optimizer run of a training job of the paper's model (either protocol), which
    /// a [`cohort`] can step together with others; none for every other kind.
    pub fn training_mut(&mut self) -> Option<&mut TrainingJob> {
        match self {
            JobState::Training(j) => Some(&mut j.job),
            JobState::ReferenceTraining(j) => Some(&mut j.job),
            _ => None,
        }
    }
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
    /// A design's sweep under the general model.
    GeneralSweep(GeneralSweepOutput),
    /// A training run under the general model.
    GeneralTraining(GeneralTrainingOutput),
    /// A co-optimization run under the general model.
    GeneralCoopt(GeneralCooptOutput),
}

impl JobOutput {
    /// The phase that produces this output.
    pub fn phase(&self) -> Phase {
        match self {
            JobOutput::Sweep(_) | JobOutput::GeneralSweep(_) => Phase::Sweep,
            JobOutput::Training(_) | JobOutput::GeneralTraining(_) => Phase::Training,
            JobOutput::Coopt(_) | JobOutput::GeneralCoopt(_) => Phase::Coopt,
            JobOutput::Noop => Phase::Noop,
        }
    }

    /// The binary side-car stored with the result (the packed overlap matrix).
    pub fn blob(&self) -> Vec<u8> {
        match self {
            JobOutput::Sweep(s) => s.overlap_packed.clone(),
            JobOutput::GeneralSweep(s) => s.overlap_packed.clone(),
            _ => Vec::new(),
        }
    }

    /// Reads a stored output: the same value as `serde_json::from_str::<JobOutput>`, and
    /// the same error for text that is not one. When the text starts with its tag as
    /// this build writes it (`{"kind":"training",…`), the variant's own struct is read
    /// straight from the text, its tag skipped as an unknown field: serde reads an
    /// internally tagged enum by first copying the whole document into a tree of its own,
    /// which cost about half the time of reading the paper's 262,440 training results
    /// (BENCHMARKS.md, "Loading a table"). Any other text takes serde's path.
    pub fn from_json(text: &str) -> Result<JobOutput, serde_json::Error> {
        fn direct<T: serde::de::DeserializeOwned>(
            text: &str,
            variant: fn(T) -> JobOutput,
        ) -> Option<JobOutput> {
            serde_json::from_str(text).ok().map(variant)
        }
        let fast = match JobOutput::tag(text) {
            Some("sweep") => direct(text, JobOutput::Sweep),
            Some("training") => direct(text, JobOutput::Training),
            Some("coopt") => direct(text, JobOutput::Coopt),
            Some("general_sweep") => direct(text, JobOutput::GeneralSweep),
            Some("general_training") => direct(text, JobOutput::GeneralTraining),
            Some("general_coopt") => direct(text, JobOutput::GeneralCoopt),
            _ => None,
        };
        // A text the variant's struct refuses (a field repeated as the tag, say) gets
        // serde's own answer, error or value.
        fast.map_or_else(|| serde_json::from_str(text), Ok)
    }

    /// The tag of a stored output's text when the text starts with it, as this build
    /// writes every output (`{"kind":"training",…` gives `training`); `None` otherwise.
    pub fn tag(text: &str) -> Option<&str> {
        text.strip_prefix("{\"kind\":\"")
            .and_then(|rest| rest.split_once('"'))
            .filter(|(_, after)| after.starts_with(','))
            .map(|(kind, _)| kind)
    }

    /// Checks that every number is finite (results must not carry NaN).
    pub fn validate(&self) -> Result<(), SpecError> {
        let bad = |name: &str| {
            Err(SpecError::Invalid {
                name: name.into(),
                reason: "must be finite".into(),
            })
        };
        match self {
            JobOutput::Sweep(s) => {
                if !(s.m_l.is_finite() && s.m_ci.is_finite()) {
                    return bad("m_l/m_ci");
                }
            }
            JobOutput::GeneralSweep(s) => {
                if !(s.m_l.is_finite() && s.m_ci.is_finite()) {
                    return bad("m_l/m_ci");
                }
            }
            JobOutput::GeneralTraining(t) => {
                if !t.result.best_loss.is_finite()
                    || t.result.best_weights.iter().any(|w| !w.is_finite())
                {
                    return bad("best_loss/best_weights");
                }
            }
            JobOutput::Training(t) => {
                if !t.result.best_loss.is_finite()
                    || t.result.best_weights.iter().any(|w| !w.is_finite())
                {
                    return bad("best_loss/best_weights");
                }
            }
            JobOutput::Coopt(CooptOutput { result, .. })
            | JobOutput::GeneralCoopt(GeneralCooptOutput { result, .. }) => {
                if result
                    .best_genome
                    .iter()
                    .chain(&result.best_objectives)
                    .any(|v| !v.is_finite())
                    || result.dtw.iter().any(|d| !d.score.is_finite())
                {
                    return bad("best_genome/best_objectives/dtw");
                }
            }
            JobOutput::Noop => {}
        }
        Ok(())
    }
}

crate::names::named!(Phase, "phase");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_the_allocator_refuses_is_a_job_error_not_an_abort() {
        let e = reserved::<u64>(usize::MAX / 4, "a test buffer").unwrap_err();
        assert!(
            matches!(
                e,
                JobError::Memory {
                    what: "a test buffer",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().starts_with("cannot reserve "), "{e}");
        assert_eq!(reserved::<u8>(16, "a small one").unwrap().capacity(), 16);
    }
}
