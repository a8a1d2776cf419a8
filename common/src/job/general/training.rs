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
use crate::job::coopt::CooptTracePoint;
use crate::job::training::{Progress, Protocol, TrainingTracePoint};
use crate::optim::{Budget, Method, SearchSpace, SingleOptions, SingleRun, StopReason};
use crate::rng::Rng;
use crate::sim::{Outcome, SimParams, Stop, Vec2, WEIGHT_LIMIT};
use crate::sweep::Grid;

/// What a general training job computes (stored as the paper's `TrainingSpec` is: JSON
/// without a `prose` protocol, checkpoints always with it).
#[derive(Debug, Clone, PartialEq, Deserialize)]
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
    /// Stop at the step in which the run first succeeds (as its protocol defines success).
    pub stop_at_success: bool,
    /// The experiment, as for the paper's training (not written in JSON for `prose`).
    #[serde(default = "Protocol::stored_default")]
    pub protocol: Protocol,
}

impl Serialize for GeneralTrainingSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let with_protocol = !s.is_human_readable() || self.protocol != Protocol::Prose;
        let mut st = s.serialize_struct("GeneralTrainingSpec", 7 + usize::from(with_protocol))?;
        st.serialize_field("model", &self.model)?;
        st.serialize_field("design", &self.design)?;
        st.serialize_field("sensor_points", &self.sensor_points)?;
        st.serialize_field("method", &self.method)?;
        st.serialize_field("budget", &self.budget)?;
        st.serialize_field("params", &self.params)?;
        st.serialize_field("stop_at_success", &self.stop_at_success)?;
        if with_protocol {
            st.serialize_field("protocol", &self.protocol)?;
        } else {
            st.skip_field("protocol")?;
        }
        st.end()
    }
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
        crate::job::work::check_training(
            self.model.weights(),
            self.model.environments(),
            &self.budget,
            &self.params,
        )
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
    /// Reference protocol: the first evaluated candidate that solved every environment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_candidate_success: Option<u64>,
    /// Reference protocol: what a run without success counts as.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub censored_as: Option<u64>,
    /// Reference protocol: the best candidate after every step, a row per change.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub best_log: Vec<CooptTracePoint>,
}

impl GeneralTrainingResult {
    /// Evaluations to success, or what a run without success counts as.
    pub fn evals_or_cap(&self) -> f64 {
        self.evals_to_success
            .unwrap_or(self.censored_as.unwrap_or(self.evaluations)) as f64
    }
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
    move |x: &[f64]| progress.record(x, &score(&spec.model, sensors, &spec.params, x))
}

/// A general training job in progress; serialisable after any step (its checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralTrainingJob {
    spec: GeneralTrainingSpec,
    sensors: Vec<Vec2>,
    run: SingleRun,
    progress: Progress,
}

/// The checkpoint form of a prose general training job, what it was before protocols
/// existed (as `training::prose_form` is for the paper's).
pub(crate) mod prose_form {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::{GeneralTrainingJob, GeneralTrainingSpec};
    use crate::general::Model;
    use crate::job::training::{Progress, Protocol};
    use crate::optim::{Budget, Method, SingleRun};
    use crate::sim::{SimParams, Vec2};

    #[derive(Serialize, Deserialize)]
    struct Spec {
        model: Model,
        design: usize,
        sensor_points: usize,
        method: Method,
        budget: Budget,
        params: SimParams,
        stop_at_success: bool,
    }

    #[derive(Serialize, Deserialize)]
    struct Job {
        spec: Spec,
        sensors: Vec<Vec2>,
        run: SingleRun,
        progress: crate::job::training::ProseProgress,
    }

    /// Writes a prose job (a reference one cannot be written in this form).
    #[allow(clippy::borrowed_box)]
    pub(crate) fn serialize<S: Serializer>(
        job: &Box<GeneralTrainingJob>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        let Some(progress) = job.progress.prose_form() else {
            return Err(serde::ser::Error::custom(
                "a reference-protocol training job has its own checkpoint form",
            ));
        };
        let t = &job.spec;
        if t.protocol != Protocol::Prose {
            return Err(serde::ser::Error::custom(
                "a reference-protocol training job has its own checkpoint form",
            ));
        }
        Job {
            spec: Spec {
                model: t.model.clone(),
                design: t.design,
                sensor_points: t.sensor_points,
                method: t.method,
                budget: t.budget,
                params: t.params,
                stop_at_success: t.stop_at_success,
            },
            sensors: job.sensors.clone(),
            run: job.run.clone(),
            progress,
        }
        .serialize(s)
    }

    /// Reads a prose job.
    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Box<GeneralTrainingJob>, D::Error> {
        let j = Job::deserialize(d)?;
        Ok(Box::new(GeneralTrainingJob {
            spec: GeneralTrainingSpec {
                model: j.spec.model,
                design: j.spec.design,
                sensor_points: j.spec.sensor_points,
                method: j.spec.method,
                budget: j.spec.budget,
                params: j.spec.params,
                stop_at_success: j.spec.stop_at_success,
                protocol: Protocol::Prose,
            },
            sensors: j.sensors,
            run: j.run,
            progress: Progress::from_prose_form(j.progress),
        }))
    }
}

impl GeneralTrainingJob {
    /// Sets the job up (for generating set search this already evaluates one point).
    pub fn new(spec: GeneralTrainingSpec, rng: Rng) -> Result<Self, SpecError> {
        spec.validate()?;
        let sensors = spec.sensors()?;
        let space = SearchSpace::uniform_box(spec.model.weights(), -WEIGHT_LIMIT, WEIGHT_LIMIT)?;
        let mut progress = Progress::new(spec.protocol);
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
        if self.spec.stop_at_success && self.progress.success().is_some() {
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
            let k = self.spec.model.environments();
            self.progress.log_step(self.run.best().map(|(x, _)| x), k);
            self.check_goal();
        }
        self.is_done()
    }

    /// Whether the job has finished.
    pub fn is_done(&self) -> bool {
        self.run.stopped().is_some()
    }

    /// The spec this run was started from (a checkpoint must match it to resume).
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
        let (first_candidate_success, censored_as, best_log) = self
            .progress
            .reference_fields(self.spec.budget, self.run.evaluations());
        Some(GeneralTrainingResult {
            first_candidate_success,
            censored_as,
            best_log,
            evaluations: self.run.evaluations(),
            evals_to_success: self.progress.success(),
            censored: self.progress.success().is_none(),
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
