//! The policy-training job of model.md §4 under the general model: one optimizer, one
//! fixed body of `N` sensors, `K` environments, one seed. The search space is the policy's
//! `W` weights in `[-1, 1]^W`; the loss is the sum of the `K` trajectory scores; success is
//! solving all `K`. Everything else — optimizers, budgets, the strict stop rules, the
//! trace — is the paper job's ([`crate::job::training`]), so the paper's model trains to
//! the same run bit for bit (`common/tests/general.rs`).
//!
//! Candidates are scored one at a time, the `K` trajectories of one evaluation as one
//! kernel batch (the paper job's look-ahead batching is not carried over).

use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::general::kernel::{self as gkernel, Trajectory};
use crate::general::sweep as gsweep;
use crate::general::{Model, MAX_SYNAPSES};
use crate::job::training::{Progress, TrainingTracePoint};
use crate::optim::{Budget, Method, SearchSpace, SingleOptions, SingleRun, StopReason};
use crate::rng::Rng;
use crate::sim::{Outcome, SimParams, Stop, Vec2, WEIGHT_LIMIT};
use crate::sweep::Grid;

/// What a general training job computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralTrainingSpec {
    /// Body plan and world.
    pub model: Model,
    /// Design index on the sensor grid for the model's sensor count.
    pub design: usize,
    /// Sensor grid points per coordinate.
    pub sensor_points: usize,
    /// The optimizer (single-objective).
    pub method: Method,
    /// Run length; the default is the reference's `MaxSteps = 10,000`.
    pub budget: Budget,
    /// Simulation parameters.
    pub params: SimParams,
    /// Stop at the step in which a candidate first solves every environment.
    pub stop_at_success: bool,
}

impl GeneralTrainingSpec {
    /// The design's sensor offsets.
    pub fn sensors(&self) -> Result<Vec<Vec2>, SpecError> {
        gsweep::design(
            &Grid {
                sensor_points: self.sensor_points,
                weight_points: 2,
            },
            self.model.sensors,
            self.design,
        )
    }

    /// Checks the spec.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.model.validate()?;
        Grid {
            sensor_points: self.sensor_points,
            weight_points: 2,
        }
        .validate()?;
        self.sensors()?;
        self.params.validate()?;
        self.budget.normalised().validate()?;
        if !self.method.is_single_objective() {
            return Err(SpecError::Invalid {
                name: "method".into(),
                reason: format!("{} is not a single-objective training method", self.method),
            });
        }
        Ok(())
    }
}

/// The result of a general training job (the paper job's, with `W` best weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralTrainingResult {
    /// Counted evaluations.
    pub evaluations: u64,
    /// First evaluation whose candidate solved every environment (`None`: censored).
    pub evals_to_success: Option<u64>,
    /// True when no candidate solved every environment within the budget.
    pub censored: bool,
    /// Best loss found.
    pub best_loss: f64,
    /// The best candidate's weights, one per synapse.
    pub best_weights: Vec<f64>,
    /// Every improvement of the best loss.
    pub trace: Vec<TrainingTracePoint>,
    /// Optimizer steps run.
    pub steps: u64,
    /// Why the run stopped.
    pub stop_reason: StopReason,
}

/// Scores one candidate in every environment (one kernel batch of `K` lanes).
fn score(model: &Model, sensors: &[Vec2], params: &SimParams, x: &[f64]) -> Vec<Outcome> {
    let mut weights = [0.0; MAX_SYNAPSES];
    weights[..x.len()].copy_from_slice(x);
    let items: Vec<Trajectory> = model
        .starts
        .iter()
        .map(|&start| Trajectory { weights, start })
        .collect();
    let mut out = vec![
        Outcome {
            min_distance: f64::INFINITY,
            success: false,
            steps_executed: 0
        };
        items.len()
    ];
    gkernel::simulate_batch(
        gkernel::default_isa(),
        model,
        sensors,
        params,
        Stop::Exact,
        &items,
        &mut out,
    );
    out
}

/// The objective of a run: one evaluation's `K` scores, recorded.
fn objective<'a>(
    progress: &'a mut Progress,
    spec: &'a GeneralTrainingSpec,
    sensors: &'a [Vec2],
) -> impl FnMut(&[f64]) -> f64 + 'a {
    move |x: &[f64]| progress.record(&score(&spec.model, sensors, &spec.params, x))
}

/// A general training job in progress; serialisable after any step (its checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralTrainingJob {
    spec: GeneralTrainingSpec,
    sensors: Vec<Vec2>,
    run: SingleRun,
    progress: Progress,
}

impl GeneralTrainingJob {
    /// Sets the job up (for generating set search this already evaluates one point).
    pub fn new(spec: GeneralTrainingSpec, rng: Rng) -> Result<Self, SpecError> {
        spec.validate()?;
        let sensors = spec.sensors()?;
        let space = SearchSpace::uniform_box(spec.model.weights(), -WEIGHT_LIMIT, WEIGHT_LIMIT)?;
        let mut progress = Progress::new();
        let options = SingleOptions {
            budget: spec.budget,
            ..SingleOptions::default()
        };
        let run = SingleRun::new(
            spec.method,
            space,
            options,
            rng,
            &mut objective(&mut progress, &spec, &sensors),
        )?;
        let mut job = Self {
            spec,
            sensors,
            run,
            progress,
        };
        job.check_goal();
        Ok(job)
    }

    fn check_goal(&mut self) {
        if self.spec.stop_at_success && self.progress.evals_to_success.is_some() {
            self.run.stop(StopReason::GoalReached);
        }
    }

    /// Runs one optimizer step. Returns true once the job is finished.
    pub fn step(&mut self) -> bool {
        if self.run.stopped().is_none() {
            {
                let mut f = objective(&mut self.progress, &self.spec, &self.sensors);
                self.run.step(&mut f);
            }
            self.check_goal();
        }
        self.is_done()
    }

    /// Whether the job has finished.
    pub fn is_done(&self) -> bool {
        self.run.stopped().is_some()
    }

    /// The spec.
    pub fn spec(&self) -> &GeneralTrainingSpec {
        &self.spec
    }

    /// The design's sensor offsets.
    pub fn sensors(&self) -> &[Vec2] {
        &self.sensors
    }

    /// The result, once finished.
    pub fn result(&self) -> Option<GeneralTrainingResult> {
        let stop_reason = self.run.stopped()?;
        let (best, best_loss) = self.run.best()?;
        Some(GeneralTrainingResult {
            evaluations: self.run.evaluations(),
            evals_to_success: self.progress.evals_to_success,
            censored: self.progress.evals_to_success.is_none(),
            best_loss,
            best_weights: best.to_vec(),
            trace: self.progress.trace.clone(),
            steps: self.run.steps(),
            stop_reason,
        })
    }
}

/// The result of a general training job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralTrainingOutput {
    /// Design index.
    pub design: usize,
    /// The sensor offsets `[x, y]`, sensor 1 first.
    pub sensors: Vec<[f64; 2]>,
    /// The optimizer.
    pub method: Method,
    /// The run's seed.
    pub seed: u64,
    /// Body plan and world.
    pub model: Model,
    /// The run.
    pub result: GeneralTrainingResult,
}
