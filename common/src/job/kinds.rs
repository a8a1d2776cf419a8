//! The [`Job`] trait, which every kind of job's running state implements, and those
//! states: a worker (through `JobState`) steps any job, asks whether it is done, takes
//! its output, and checks a checkpoint against a spec, through this one interface.
//!
//! Why the structs: each was a struct-like variant of `JobState`, matched over in every
//! method. A variant holding a struct with the same fields in the same order is stored
//! identically (serde's externally tagged form, postcard's positional fields), so
//! checkpoints written before keep their bytes and tags (`tests/checkpoint_forms.rs`).

use serde::{Deserialize, Serialize};

use super::coopt::{CooptJob, FinalBody};
use super::general::{GeneralCooptJob, GeneralSweepState, GeneralTrainingJob};
use super::sweep::SweepState;
use super::training::{self, TrainingJob};
use super::{
    general, CooptOutput, GeneralCooptOutput, GeneralTrainingOutput, JobOutput, JobSpec,
    TrainingOutput,
};
use crate::sweep::Grid;

/// A job as a worker drives it, whatever its kind.
pub trait Job {
    /// Runs one step. Returns true once the job is finished.
    fn step(&mut self) -> bool;
    /// Whether the job is finished.
    fn is_done(&self) -> bool;
    /// The output, once finished (`None` before).
    fn output(&self) -> Option<JobOutput>;
    /// Whether this state is the job `spec` describes (a checkpoint of another job, or
    /// of another kind, is not resumed).
    fn spec_matches(&self, spec: &JobSpec) -> bool;
}

impl Job for SweepState {
    fn step(&mut self) -> bool {
        SweepState::step(self)
    }

    fn is_done(&self) -> bool {
        SweepState::is_done(self)
    }

    fn output(&self) -> Option<JobOutput> {
        SweepState::is_done(self).then(|| JobOutput::Sweep(SweepState::output(self)))
    }

    fn spec_matches(&self, spec: &JobSpec) -> bool {
        self.matches(spec)
    }
}

impl Job for GeneralSweepState {
    fn step(&mut self) -> bool {
        GeneralSweepState::step(self)
    }

    fn is_done(&self) -> bool {
        GeneralSweepState::is_done(self)
    }

    fn output(&self) -> Option<JobOutput> {
        GeneralSweepState::is_done(self)
            .then(|| JobOutput::GeneralSweep(GeneralSweepState::output(self)))
    }

    fn spec_matches(&self, spec: &JobSpec) -> bool {
        matches!(spec, JobSpec::GeneralSweep(spec) if self.matches(spec))
    }
}

/// A training run of the prose protocol, in the checkpoint form it had before protocols
/// existed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProseTraining {
    /// Design index on the training grid.
    pub design_index: usize,
    /// The run's seed.
    pub seed: u64,
    /// The optimizer run.
    #[serde(with = "training::prose_form")]
    pub job: Box<TrainingJob>,
}

/// A training run of the reference protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceTraining {
    /// Design index on the training grid.
    pub design_index: usize,
    /// The run's seed.
    pub seed: u64,
    /// The optimizer run.
    pub job: Box<TrainingJob>,
}

/// What a training run of either protocol gives, once its optimizer has finished.
fn training_output(design_index: usize, seed: u64, job: &TrainingJob) -> Option<JobOutput> {
    let spec = job.spec();
    Some(JobOutput::Training(TrainingOutput {
        design: design_index,
        l1: spec.design.l1,
        l2: spec.design.l2,
        method: spec.method,
        seed,
        result: job.result()?,
    }))
}

/// Whether a training run of `seed` and `job` is the one `spec` describes.
fn training_matches(seed: u64, job: &TrainingJob, spec: &JobSpec) -> bool {
    matches!(spec, JobSpec::Training { seed: s, spec, .. } if *s == seed && job.spec() == spec)
}

/// The `Job` of a training run's state type: both protocols run alike and differ only in
/// their stored form.
macro_rules! training_job {
    ($state:ty) => {
        impl Job for $state {
            fn step(&mut self) -> bool {
                self.job.step()
            }

            fn is_done(&self) -> bool {
                self.job.is_done()
            }

            fn output(&self) -> Option<JobOutput> {
                if !self.job.is_done() {
                    return None;
                }
                training_output(self.design_index, self.seed, &self.job)
            }

            fn spec_matches(&self, spec: &JobSpec) -> bool {
                training_matches(self.seed, &self.job, spec)
            }
        }
    };
}

training_job!(ProseTraining);
training_job!(ReferenceTraining);

/// A training run of the prose protocol under the general model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralProseTraining {
    /// The run's seed.
    pub seed: u64,
    /// The optimizer run.
    #[serde(with = "general::training::prose_form")]
    pub job: Box<GeneralTrainingJob>,
}

/// A training run of the reference protocol under the general model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralReferenceTraining {
    /// The run's seed.
    pub seed: u64,
    /// The optimizer run.
    pub job: Box<GeneralTrainingJob>,
}

macro_rules! general_training_job {
    ($state:ty) => {
        impl Job for $state {
            fn step(&mut self) -> bool {
                self.job.step()
            }

            fn is_done(&self) -> bool {
                self.job.is_done()
            }

            fn output(&self) -> Option<JobOutput> {
                if !self.job.is_done() {
                    return None;
                }
                let spec = self.job.spec();
                Some(JobOutput::GeneralTraining(GeneralTrainingOutput {
                    design: spec.design,
                    sensors: self.job.sensors().iter().map(|l| [l.x, l.y]).collect(),
                    method: spec.method,
                    seed: self.seed,
                    model: spec.model.clone(),
                    result: self.job.result()?,
                }))
            }

            fn spec_matches(&self, spec: &JobSpec) -> bool {
                matches!(spec, JobSpec::GeneralTraining { seed, spec }
                    if *seed == self.seed && self.job.spec() == spec)
            }
        }
    };
}

general_training_job!(GeneralProseTraining);
general_training_job!(GeneralReferenceTraining);

/// What a finished co-optimization run gives, with its final body's sweep when it made one.
fn coopt_output(seed: u64, job: &CooptJob, final_body: Option<FinalBody>) -> Option<JobOutput> {
    Some(JobOutput::Coopt(CooptOutput {
        variant: job.spec().variant,
        seed,
        result: job.result()?,
        final_body,
    }))
}

/// A co-optimization run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coopt {
    /// The run's seed.
    pub seed: u64,
    /// The Borg run.
    pub job: Box<CooptJob>,
}

impl Job for Coopt {
    fn step(&mut self) -> bool {
        self.job.step()
    }

    fn is_done(&self) -> bool {
        self.job.is_done()
    }

    fn output(&self) -> Option<JobOutput> {
        if !self.job.is_done() {
            return None;
        }
        coopt_output(self.seed, &self.job, None)
    }

    fn spec_matches(&self, spec: &JobSpec) -> bool {
        matches!(spec, JobSpec::Coopt { seed, spec, sweep_final_body: None }
            if *seed == self.seed && self.job.spec() == spec)
    }
}

/// A co-optimization run that ends by sweeping its final body's weight grid (model.md §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptFinalBody {
    /// The run's seed.
    pub seed: u64,
    /// The grid whose weights the final body is swept on.
    pub grid: Grid,
    /// The Borg run.
    pub job: Box<CooptJob>,
    /// The final body's sweep, once done.
    pub body: Option<FinalBody>,
}

impl Job for CooptFinalBody {
    fn step(&mut self) -> bool {
        if !self.job.is_done() {
            // The Borg run's last step is checkpointed before the sweep starts.
            self.job.step();
            return false;
        }
        if self.body.is_none() {
            self.body = self.job.sweep_final_body(&self.grid);
        }
        self.body.is_some()
    }

    fn is_done(&self) -> bool {
        self.job.is_done() && self.body.is_some()
    }

    fn output(&self) -> Option<JobOutput> {
        if !self.is_done() {
            return None;
        }
        coopt_output(self.seed, &self.job, self.body.clone())
    }

    fn spec_matches(&self, spec: &JobSpec) -> bool {
        matches!(spec, JobSpec::Coopt { seed, spec, sweep_final_body: Some(g) }
            if *seed == self.seed && self.job.spec() == spec && *g == self.grid)
    }
}

/// A co-optimization run under the general model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralCoopt {
    /// The run's seed.
    pub seed: u64,
    /// The Borg run.
    pub job: Box<GeneralCooptJob>,
}

impl Job for GeneralCoopt {
    fn step(&mut self) -> bool {
        self.job.step()
    }

    fn is_done(&self) -> bool {
        self.job.is_done()
    }

    fn output(&self) -> Option<JobOutput> {
        if !self.job.is_done() {
            return None;
        }
        let spec = self.job.spec();
        Some(JobOutput::GeneralCoopt(GeneralCooptOutput {
            variant: spec.variant,
            seed: self.seed,
            model: spec.model.clone(),
            result: self.job.result()?,
        }))
    }

    fn spec_matches(&self, spec: &JobSpec) -> bool {
        matches!(spec, JobSpec::GeneralCoopt { seed, spec }
            if *seed == self.seed && self.job.spec() == spec)
    }
}
