//! The policy-training job of model.md §4: one optimizer, one fixed body, one seed.
//!
//! The loss (minimised) is the sum over the four environments of the trajectory scores
//! (minimum distances, each over the whole trajectory). A run records the evaluation at
//! which a candidate first solved all four environments, and stops there by default.

use serde::{Deserialize, Serialize};

use super::scoring::{Ahead, Scoring};
use crate::error::SpecError;
use crate::optim::{Budget, Method, SearchSpace, SingleOptions, SingleRun, StopReason};
use crate::rng::Rng;
use crate::sim::{Design, Outcome, Policy, SimParams, Vec2, WEIGHT_LIMIT};
use crate::sweep::Engine;

/// What a training job computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSpec {
    /// The fixed body.
    pub design: Design,
    /// The optimizer (single-objective).
    pub method: Method,
    /// Run length; the default is the reference's `MaxSteps = 10,000`.
    pub budget: Budget,
    /// Simulation parameters.
    pub params: SimParams,
    /// Stop at the step in which a candidate first solves all four environments.
    pub stop_at_success: bool,
}

impl TrainingSpec {
    /// A spec with the reference defaults for everything but body and method.
    pub fn new(design: Design, method: Method) -> Self {
        Self {
            design,
            method,
            budget: Budget::default(),
            params: SimParams::reference(),
            stop_at_success: true,
        }
    }

    /// Checks the spec.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.design.validate()?;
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

/// One improvement of the best loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingTracePoint {
    /// Evaluation count at the improvement.
    pub evaluation: u64,
    /// The new best loss.
    pub best_loss: f64,
    /// Environments the new best candidate solves.
    pub solved: u8,
}

/// The result of a training job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingResult {
    /// Counted evaluations.
    pub evaluations: u64,
    /// First evaluation whose candidate solved all four environments (`None`: censored).
    pub evals_to_success: Option<u64>,
    /// True when no candidate solved all four within the budget.
    pub censored: bool,
    /// Best loss found.
    pub best_loss: f64,
    /// The weights `[w1, w2]` of the best candidate.
    pub best_weights: [f64; 2],
    /// Every improvement of the best loss.
    pub trace: Vec<TrainingTracePoint>,
    /// Optimizer steps run.
    pub steps: u64,
    /// Why the run stopped.
    pub stop_reason: StopReason,
}

/// What a training run has recorded of its evaluations (shared with the general model's
/// training, `job/general/training.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Progress {
    pub(crate) evaluations: u64,
    pub(crate) best_loss: f64,
    pub(crate) evals_to_success: Option<u64>,
    pub(crate) trace: Vec<TrainingTracePoint>,
}

impl Progress {
    /// Nothing evaluated yet.
    pub(crate) fn new() -> Self {
        Self {
            evaluations: 0,
            best_loss: f64::INFINITY,
            evals_to_success: None,
            trace: Vec::new(),
        }
    }

    /// Counts one evaluation of `outcomes` (one per environment) and returns its loss,
    /// the sum of the scores: a new best loss joins the trace, the first candidate to
    /// solve every environment is the success.
    pub(crate) fn record(&mut self, outcomes: &[Outcome]) -> f64 {
        let loss: f64 = outcomes.iter().map(|o| o.min_distance).sum();
        let solved = outcomes.iter().filter(|o| o.success).count();
        self.evaluations += 1;
        if loss < self.best_loss {
            self.best_loss = loss;
            self.trace.push(TrainingTracePoint {
                evaluation: self.evaluations,
                best_loss: loss,
                solved: solved as u8,
            });
        }
        if solved == outcomes.len() && self.evals_to_success.is_none() {
            self.evals_to_success = Some(self.evaluations);
        }
        loss
    }

    /// The loss of a point: its scores computed ahead if there are, else scored now.
    fn objective<'a>(
        &'a mut self,
        spec: &'a TrainingSpec,
        scoring: Scoring,
        ahead: &'a mut Ahead,
    ) -> impl FnMut(&[f64]) -> f64 + 'a {
        move |x: &[f64]| {
            let outcomes = ahead
                .take(x)
                .unwrap_or_else(|| scoring.score_one(&spec.design, policy(x), &spec.params));
            self.record(&outcomes)
        }
    }
}

/// The policy a point of the search space stands for.
fn policy(x: &[f64]) -> Policy {
    Policy::new(x[0], x[1])
}

/// A training job in progress; serialisable after any step (its checkpoint).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainingJob {
    spec: TrainingSpec,
    run: SingleRun,
    progress: Progress,
    /// How candidates are scored: a choice of the process running the job, not part of
    /// the job (engines with one sine/cosine give the same run), so neither the spec nor
    /// the checkpoint carries it; a resumed job scores with the default [`Scoring`].
    #[serde(skip)]
    scoring: Scoring,
    /// Scores computed ahead of the run (never part of a checkpoint).
    #[serde(skip)]
    ahead: Ahead,
}

/// Two jobs are equal when their state is (what a checkpoint carries): how the process
/// scores candidates is not part of it.
impl PartialEq for TrainingJob {
    fn eq(&self, other: &Self) -> bool {
        self.spec == other.spec && self.run == other.run && self.progress == other.progress
    }
}

/// The checkpoint kind of training jobs.
pub const CHECKPOINT_KIND: &str = "training";

impl TrainingJob {
    /// Sets the job up on the fast kernel (for generating set search this already
    /// evaluates one point).
    pub fn new(spec: TrainingSpec, rng: Rng) -> Result<Self, SpecError> {
        Self::scored(spec, rng, Scoring::default())
    }

    /// Sets the job up to score its candidates with `engine`.
    pub fn on_engine(spec: TrainingSpec, rng: Rng, engine: Engine) -> Result<Self, SpecError> {
        Self::scored(spec, rng, Scoring::on(engine))
    }

    /// Sets the job up to score its candidates as `scoring` says.
    pub fn scored(spec: TrainingSpec, rng: Rng, scoring: Scoring) -> Result<Self, SpecError> {
        spec.validate()?;
        let space = SearchSpace::uniform_box(2, -WEIGHT_LIMIT, WEIGHT_LIMIT)?;
        let mut progress = Progress::new();
        let options = SingleOptions {
            budget: spec.budget,
            ..SingleOptions::default()
        };
        let mut ahead = Ahead::default();
        let run = SingleRun::new(
            spec.method,
            space,
            options,
            rng,
            &mut progress.objective(&spec, scoring, &mut ahead),
        )?;
        let mut job = Self {
            spec,
            run,
            progress,
            scoring,
            ahead,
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
            self.ahead.prepare(
                &self.run,
                &self.scoring,
                &self.spec.design,
                &self.spec.params,
                policy,
            );
            {
                let mut f = self
                    .progress
                    .objective(&self.spec, self.scoring, &mut self.ahead);
                self.run.step(&mut f);
            }
            self.check_goal();
        }
        self.is_done()
    }

    /// Runs to the end.
    pub fn run_to_end(&mut self) -> TrainingResult {
        while !self.step() {}
        self.result().expect("a finished job has a result")
    }

    /// Whether the job has finished.
    pub fn is_done(&self) -> bool {
        self.run.stopped().is_some()
    }

    /// Steps run so far.
    pub fn steps(&self) -> u64 {
        self.run.steps()
    }

    /// Evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.run.evaluations()
    }

    /// Sets how the rest of the run scores its candidates (a resumed job's choice).
    pub fn set_scoring(&mut self, scoring: Scoring) {
        self.scoring = scoring;
        self.ahead = Ahead::default();
    }

    /// Candidates scored ahead so far, and how many of them the run used.
    pub fn lookahead_use(&self) -> (u64, u64) {
        (self.ahead.predicted, self.ahead.used)
    }

    /// The spec.
    pub fn spec(&self) -> &TrainingSpec {
        &self.spec
    }

    /// The result, once finished.
    pub fn result(&self) -> Option<TrainingResult> {
        let stop_reason = self.run.stopped()?;
        let (best, best_loss) = self.run.best()?;
        Some(TrainingResult {
            evaluations: self.run.evaluations(),
            evals_to_success: self.progress.evals_to_success,
            censored: self.progress.evals_to_success.is_none(),
            best_loss,
            best_weights: [best[0], best[1]],
            trace: self.progress.trace.clone(),
            steps: self.run.steps(),
            stop_reason,
        })
    }
}

/// The identity of a training job within its campaign: body coordinates, method and
/// seed. (A job's key, `campaign:identity`, is unique over a database.)
///
/// The job's random stream is `Rng::for_job(campaign_seed, identity)`, so the same job gives
/// the same result wherever and however often it runs.
pub fn identity(design: &Design, method: Method, seed: u64) -> String {
    format!(
        "training/l1={},{}/l2={},{}/{}/seed={}",
        design.l1.x, design.l1.y, design.l2.x, design.l2.y, method, seed
    )
}

/// The result of a training job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingOutput {
    /// Design index on the training grid.
    pub design: usize,
    /// Sensor 1 offset.
    #[serde(with = "crate::sim::pair")]
    pub l1: Vec2,
    /// Sensor 2 offset.
    #[serde(with = "crate::sim::pair")]
    pub l2: Vec2,
    /// The optimizer.
    pub method: Method,
    /// The run's seed.
    pub seed: u64,
    /// The run.
    pub result: TrainingResult,
}
