//! The policy-training job of model.md §4: one optimizer, one fixed body, one seed.
//!
//! The loss (minimised) is the sum over the four environments of the trajectory scores
//! (minimum distances, each over the whole trajectory).
//!
//! Two protocols ([`Protocol`]) say what a run is and what its "evaluations to success"
//! means. The paper's reference code (`reference`, the default of campaigns and flags)
//! runs `MaxFuncEvals = 500` and, after every optimizer step, logs the current best
//! candidate (the archive's first entry) with its four scores; a run succeeds at the
//! evaluation count of the first step whose best candidate solves all four. The paper's
//! prose (`prose`, today's behaviour before that was known) runs `MaxSteps = 10,000` and
//! counts the first evaluated candidate that solves all four. The two differ: a solver
//! whose loss is not the lowest seen is never the best candidate, and a step's count
//! includes the evaluations after the solver. The prose job's stored forms are the
//! same as before the reference protocol existed, so its results and checkpoints keep
//! their bits.

use serde::{Deserialize, Serialize};

use super::coopt::CooptTracePoint;
use super::scoring::{Ahead, Scoring, Wanted};
use crate::engine::Engine;
use crate::error::SpecError;
use crate::optim::{Budget, Method, SearchSpace, SingleOptions, SingleRun, StopReason};
use crate::rng::Rng;
use crate::sim::{Design, Outcome, Policy, SimParams, Vec2, WEIGHT_LIMIT};

/// Which experiment a training run is (model.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// The reference code's: 500 evaluations, the best candidate's success after every step.
    Reference,
    /// The prose's: the library's 10,000 steps, the first candidate that solves all four.
    Prose,
}

impl Protocol {
    /// Both protocols, the default first.
    pub const ALL: [Protocol; 2] = [Protocol::Reference, Protocol::Prose];

    /// The protocol's name.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Reference => "reference",
            Protocol::Prose => "prose",
        }
    }

    /// The budget a run of this protocol has unless one is given: `MaxFuncEvals = 500`,
    /// or the library's `MaxSteps = 10,000`.
    pub fn budget(self) -> Budget {
        match self {
            Protocol::Reference => Budget::evals(REFERENCE_EVALS),
            Protocol::Prose => Budget::default(),
        }
    }

    /// The seeds per (design, method) a campaign of this protocol runs: 10 or 5.
    pub fn seeds(self) -> u64 {
        match self {
            Protocol::Reference => 10,
            Protocol::Prose => 5,
        }
    }

    /// A stored spec without the field is from before the reference protocol: prose.
    pub(crate) fn stored_default() -> Self {
        Protocol::Prose
    }

    /// Whether this is the prose protocol (not written in stored specs).
    pub(crate) fn is_prose(&self) -> bool {
        *self == Protocol::Prose
    }
}

crate::names::named!(Protocol, "protocol");

/// `MaxFuncEvals` of the reference code's training script.
pub const REFERENCE_EVALS: u64 = 500;

/// What a training job computes.
///
/// Stored as JSON (in the database) without `protocol` when it is `prose`, so specs
/// stored before protocols existed are what they were; in checkpoints (postcard, whose
/// fields are positional) always with it (see [`prose_form`] for the prose checkpoint).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TrainingSpec {
    /// The fixed body.
    pub design: Design,
    /// The optimizer (single-objective).
    pub method: Method,
    /// Run length; the default is the reference's `MaxSteps = 10,000`.
    pub budget: Budget,
    /// Simulation parameters.
    pub params: SimParams,
    /// Stop at the step in which the run first succeeds (as its protocol defines success).
    pub stop_at_success: bool,
    /// The experiment (not written in JSON for `prose`, so older stored specs read as
    /// what they are).
    #[serde(default = "Protocol::stored_default")]
    pub protocol: Protocol,
}

impl Serialize for TrainingSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let with_protocol = !s.is_human_readable() || !self.protocol.is_prose();
        let mut st = s.serialize_struct("TrainingSpec", 5 + usize::from(with_protocol))?;
        st.serialize_field("design", &self.design)?;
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

impl TrainingSpec {
    /// A spec of the prose protocol (`MaxSteps = 10,000`, first-candidate success) with
    /// the reference code's simulation, for everything but body and method.
    pub fn new(design: Design, method: Method) -> Self {
        Self {
            design,
            method,
            budget: Budget::default(),
            params: SimParams::reference(),
            stop_at_success: true,
            protocol: Protocol::Prose,
        }
    }

    /// A spec of `protocol` with its default budget, for everything but body and method.
    pub fn of_protocol(design: Design, method: Method, protocol: Protocol) -> Self {
        Self {
            budget: protocol.budget(),
            protocol,
            ..Self::new(design, method)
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
        super::work::check_training(2, crate::sim::ENVIRONMENTS, &self.budget, &self.params)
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
    /// Reference protocol: the first evaluated candidate that solved all four (the prose
    /// statistic, reported beside `evals_to_success`, never instead of it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_candidate_success: Option<u64>,
    /// Reference protocol: what a run without success counts as (500, not the 501 or so
    /// evaluations it ran).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub censored_as: Option<u64>,
    /// Reference protocol: the reference's log of the best candidate after every step,
    /// one row per step at which the best candidate changed (the rows between repeat the
    /// row before with the step's evaluation count).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub best_log: Vec<CooptTracePoint>,
}

impl TrainingResult {
    /// Evaluations to success, or what a run without success counts as: the protocol's
    /// cap (500 under the reference protocol), else the evaluations run.
    pub fn evals_or_cap(&self) -> f64 {
        self.evals_to_success
            .unwrap_or(self.censored_as.unwrap_or(self.evaluations)) as f64
    }
}

/// The reference protocol's record of a run: the best candidate after every step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct BestLog {
    /// The points whose loss is the lowest seen, with their scores and the number of
    /// environments they solve; the archive's best candidate is one of them (its ties
    /// put the latest first), found by its exact bits.
    champions: Vec<(Vec<f64>, Vec<f64>, u8)>,
    /// The genome of the last row.
    last: Vec<f64>,
    /// One row per step at which the best candidate changed.
    rows: Vec<CooptTracePoint>,
    /// The evaluation count of the first step whose best candidate solved all.
    success: Option<u64>,
}

impl BestLog {
    fn new() -> Self {
        Self {
            champions: Vec::new(),
            last: Vec::new(),
            rows: Vec::new(),
            success: None,
        }
    }
}

/// What a training run has recorded of its evaluations (shared with the general model's
/// training, `job/general/training.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Progress {
    pub(crate) evaluations: u64,
    pub(crate) best_loss: f64,
    /// The first candidate that solved every environment.
    pub(crate) evals_to_success: Option<u64>,
    pub(crate) trace: Vec<TrainingTracePoint>,
    /// The reference protocol's log (absent under the prose protocol, whose checkpoints
    /// keep their form through [`prose_form`]).
    #[serde(default)]
    best_log: Option<BestLog>,
}

/// A prose run's progress as its checkpoints hold it (the fields before protocols).
#[derive(Serialize, Deserialize)]
pub(crate) struct ProseProgress {
    evaluations: u64,
    best_loss: f64,
    evals_to_success: Option<u64>,
    trace: Vec<TrainingTracePoint>,
}

impl Progress {
    /// The prose checkpoint form, or `None` for a reference run's progress.
    pub(crate) fn prose_form(&self) -> Option<ProseProgress> {
        self.best_log.is_none().then(|| ProseProgress {
            evaluations: self.evaluations,
            best_loss: self.best_loss,
            evals_to_success: self.evals_to_success,
            trace: self.trace.clone(),
        })
    }

    /// A prose run's progress from its checkpoint form.
    pub(crate) fn from_prose_form(p: ProseProgress) -> Self {
        Self {
            evaluations: p.evaluations,
            best_loss: p.best_loss,
            evals_to_success: p.evals_to_success,
            trace: p.trace,
            best_log: None,
        }
    }

    /// Nothing evaluated yet, under `protocol`.
    pub(crate) fn new(protocol: Protocol) -> Self {
        Self {
            evaluations: 0,
            best_loss: f64::INFINITY,
            evals_to_success: None,
            trace: Vec::new(),
            best_log: (protocol == Protocol::Reference).then(BestLog::new),
        }
    }

    /// Counts one evaluation of the point `x` whose `outcomes` (one per environment) are
    /// given and returns its loss, the sum of the scores: a new best loss joins the
    /// trace, the first candidate to solve every environment is the first-candidate
    /// success; under the reference protocol a point of the lowest loss seen joins the
    /// champions.
    pub(crate) fn record(&mut self, x: &[f64], outcomes: &[Outcome]) -> f64 {
        let loss: f64 = outcomes.iter().map(|o| o.min_distance).sum();
        let solved = outcomes.iter().filter(|o| o.success).count();
        self.evaluations += 1;
        if let Some(log) = &mut self.best_log {
            if loss < self.best_loss {
                log.champions.clear();
            }
            if loss <= self.best_loss {
                let scores = outcomes.iter().map(|o| o.min_distance).collect();
                log.champions.push((x.to_vec(), scores, solved as u8));
            }
        }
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

    /// The reference's callback after a step: logs the run's best candidate `best` (the
    /// archive's first entry) with the evaluations so far, a row whenever it changed, and
    /// the first step whose best candidate solves all `k` environments as the success.
    /// Does nothing under the prose protocol.
    pub(crate) fn log_step(&mut self, best: Option<&[f64]>, k: usize) {
        let (Some(log), Some(best)) = (&mut self.best_log, best) else {
            return;
        };
        if log.rows.is_empty() || !same_bits(&log.last, best) {
            // The archive's best has the lowest loss recorded, so it is a champion (a
            // NaN loss, which the archive ranks as +inf, never is: it logs nothing).
            let found = log
                .champions
                .iter()
                .rev()
                .find(|(x, _, _)| same_bits(x, best));
            let Some((_, scores, solved)) = found else {
                return;
            };
            let mut row = CooptTracePoint::of(self.evaluations, scores, k, f64::INFINITY);
            row.solved = *solved;
            log.rows.push(row);
            log.last = best.to_vec();
        }
        let solved_all = log.rows.last().is_some_and(|r| usize::from(r.solved) == k);
        if log.success.is_none() && solved_all {
            log.success = Some(self.evaluations);
        }
    }

    /// The protocol's success: the best candidate's (reference) or the first candidate's
    /// (prose).
    pub(crate) fn success(&self) -> Option<u64> {
        match &self.best_log {
            Some(log) => log.success,
            None => self.evals_to_success,
        }
    }

    /// The result fields the reference protocol adds, for a run of `budget` that made
    /// `evaluations`: (first-candidate success, what a run without success counts as —
    /// the evaluation budget, else the evaluations made —, best log); all empty under the
    /// prose protocol.
    pub(crate) fn reference_fields(
        &self,
        budget: Budget,
        evaluations: u64,
    ) -> (Option<u64>, Option<u64>, Vec<CooptTracePoint>) {
        match &self.best_log {
            Some(log) => (
                self.evals_to_success,
                Some(budget.cap().unwrap_or(evaluations)),
                log.rows.clone(),
            ),
            None => (None, None, Vec::new()),
        }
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
            self.record(x, &outcomes)
        }
    }
}

/// Whether two points are the same, bit for bit.
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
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
        let mut progress = Progress::new(spec.protocol);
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
        if self.spec.stop_at_success && self.progress.success().is_some() {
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
            self.progress.log_step(self.run.best().map(|(x, _)| x), 4);
            self.check_goal();
        }
        self.is_done()
    }

    /// What must be scored before the next step (none when the job is finished, scores
    /// one at a time, or has every point of its next step scored): what a cohort
    /// gathers from its runs.
    pub(crate) fn wanted(&mut self) -> Option<Wanted> {
        if self.run.stopped().is_some() {
            return None;
        }
        self.ahead.wanted(&self.run, self.scoring.batch, policy)
    }

    /// Holds the scores of what [`TrainingJob::wanted`] asked for.
    pub(crate) fn fill(
        &mut self,
        wanted: Wanted,
        outcomes: impl IntoIterator<Item = [crate::sim::Outcome; crate::sim::ENVIRONMENTS]>,
    ) {
        self.ahead.fill(wanted, outcomes);
    }

    /// How this job's candidates are scored: its body, its simulation and its scoring
    /// (runs that agree on all three can share a kernel batch).
    pub(crate) fn scored_as(&self) -> (&Design, &SimParams, &Scoring) {
        (&self.spec.design, &self.spec.params, &self.scoring)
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

    /// Trajectory steps the kernel ran for the candidates scored ahead so far.
    pub fn lookahead_lane_steps(&self) -> u64 {
        self.ahead.lane_steps
    }

    /// The spec this run was started from (a checkpoint must match it to resume).
    pub fn spec(&self) -> &TrainingSpec {
        &self.spec
    }

    /// The result, once finished.
    pub fn result(&self) -> Option<TrainingResult> {
        let stop_reason = self.run.stopped()?;
        let (best, best_loss) = self.run.best()?;
        let (first_candidate_success, censored_as, best_log) = self
            .progress
            .reference_fields(self.spec.budget, self.run.evaluations());
        Some(TrainingResult {
            evaluations: self.run.evaluations(),
            evals_to_success: self.progress.success(),
            censored: self.progress.success().is_none(),
            best_loss,
            best_weights: [best[0], best[1]],
            trace: self.progress.trace.clone(),
            steps: self.run.steps(),
            stop_reason,
            first_candidate_success,
            censored_as,
            best_log,
        })
    }
}

/// The checkpoint form of a prose training job, byte for byte what it was before
/// protocols existed (the spec's first five fields, the run, the progress's first four):
/// `JobState::Training` stores its job through it, `JobState::ReferenceTraining` stores
/// the whole job. Postcard's fields are positional, so a field cannot be left out of one
/// form and read as absent; each protocol has its own variant instead.
pub(crate) mod prose_form {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::{Progress, ProseProgress, Protocol, TrainingJob, TrainingSpec};
    use crate::optim::{Budget, Method, SingleRun};
    use crate::sim::{Design, SimParams};

    #[derive(Serialize, Deserialize)]
    struct Spec {
        design: Design,
        method: Method,
        budget: Budget,
        params: SimParams,
        stop_at_success: bool,
    }

    #[derive(Serialize, Deserialize)]
    struct Job {
        spec: Spec,
        run: SingleRun,
        progress: ProseProgress,
    }

    /// Writes a prose job (a reference one cannot be written in this form).
    #[allow(clippy::borrowed_box)]
    pub(crate) fn serialize<S: Serializer>(
        job: &Box<TrainingJob>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        let progress = match job.progress.prose_form() {
            Some(p) if job.spec.protocol == Protocol::Prose => p,
            _ => {
                return Err(serde::ser::Error::custom(
                    "a reference-protocol training job has its own checkpoint form",
                ))
            }
        };
        let t = &job.spec;
        Job {
            spec: Spec {
                design: t.design,
                method: t.method,
                budget: t.budget,
                params: t.params,
                stop_at_success: t.stop_at_success,
            },
            run: job.run.clone(),
            progress,
        }
        .serialize(s)
    }

    /// Reads a prose job.
    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Box<TrainingJob>, D::Error> {
        let j = Job::deserialize(d)?;
        Ok(Box::new(TrainingJob {
            spec: TrainingSpec {
                design: j.spec.design,
                method: j.spec.method,
                budget: j.spec.budget,
                params: j.spec.params,
                stop_at_success: j.spec.stop_at_success,
                protocol: Protocol::Prose,
            },
            run: j.run,
            progress: Progress::from_prose_form(j.progress),
            scoring: Default::default(),
            ahead: Default::default(),
        }))
    }
}

/// The identity of a training job within its campaign: body coordinates, method and
/// seed. (A job's key, `campaign:identity`, is unique over a database.)
///
/// The job's random stream is `Rng::for_job(campaign_seed, identity)`, so the same job gives
/// the same result wherever and however often it runs. A reference-protocol job's identity
/// ends in `/reference`; a prose job's is what it was before protocols existed.
pub fn identity(design: &Design, method: Method, seed: u64, protocol: Protocol) -> String {
    let suffix = match protocol {
        Protocol::Reference => "/reference",
        Protocol::Prose => "",
    };
    format!(
        "training/l1={},{}/l2={},{}/{}/seed={}{suffix}",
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

#[cfg(test)]
mod tests {
    use super::*;

    fn outcomes(scores: [f64; 4]) -> Vec<Outcome> {
        scores
            .iter()
            .map(|&d| Outcome {
                min_distance: d,
                success: d < 0.075,
                steps_executed: 10_000,
            })
            .collect()
    }

    /// A constructed run where the first candidate to solve all four is not the best
    /// candidate: the reference statistic waits for the step whose best solves all four
    /// and counts that step's evaluations; the first-candidate statistic does not.
    #[test]
    fn success_is_the_first_step_whose_best_candidate_solves_all_four() {
        let mut p = Progress::new(Protocol::Reference);
        // Step 1: A solves three with the loss 0.03 · 3 + 0.2 = 0.29, then B solves
        // all four with the higher loss 0.074 · 4 = 0.296.
        let a = [0.1, 0.2];
        let b = [0.3, 0.4];
        p.record(&a, &outcomes([0.03, 0.03, 0.03, 0.2]));
        p.record(&b, &outcomes([0.074, 0.074, 0.074, 0.074]));
        p.log_step(Some(&a), 4);
        assert_eq!(p.evals_to_success, Some(2), "B is the first solver");
        assert_eq!(p.success(), None, "the best candidate, A, solves three");
        // Step 2: a worse candidate; the best is still A (no new row).
        p.record(&[0.5, 0.5], &outcomes([1.0, 1.0, 1.0, 1.0]));
        p.log_step(Some(&a), 4);
        // Step 3: C solves all four with the lowest loss, then one more evaluation in
        // the same step: success counts the step's evaluations, 5.
        let c = [0.6, 0.7];
        p.record(&c, &outcomes([0.01, 0.01, 0.01, 0.01]));
        p.record(&[0.8, 0.9], &outcomes([2.0, 2.0, 2.0, 2.0]));
        p.log_step(Some(&c), 4);
        assert_eq!(p.success(), Some(5));
        let (first, cap, rows) = p.reference_fields(Budget::evals(500), 5);
        assert_eq!((first, cap), (Some(2), Some(500)));
        assert_eq!(rows.len(), 2, "a row per change of the best candidate");
        assert_eq!((rows[0].evaluation, rows[0].solved), (2, 3));
        assert_eq!((rows[1].evaluation, rows[1].solved), (5, 4));
        assert_eq!(rows[0].best, 0.03);
        assert_eq!(rows[0].worst, 0.2);
        assert!((rows[0].mean - 0.0725).abs() < 1e-15);
    }

    /// A tie with the best loss makes the later point the best (the top list's rule);
    /// its own scores are logged, found by its bits.
    #[test]
    fn a_tie_with_the_best_logs_the_later_point() {
        let mut p = Progress::new(Protocol::Reference);
        p.record(&[0.1, 0.1], &outcomes([0.1, 0.1, 0.1, 0.1]));
        p.record(&[0.2, 0.2], &outcomes([0.05, 0.05, 0.05, 0.25]));
        p.log_step(Some(&[0.2, 0.2]), 4);
        let (_, _, rows) = p.reference_fields(Budget::evals(500), 2);
        assert_eq!(rows[0].solved, 3);
        assert_eq!(rows[0].worst, 0.25);
    }

    /// The prose protocol keeps no log, and its success is the first candidate's.
    #[test]
    fn prose_keeps_the_first_candidate_statistic_and_no_log() {
        let mut p = Progress::new(Protocol::Prose);
        p.record(&[0.1, 0.1], &outcomes([0.03, 0.03, 0.03, 0.2]));
        p.record(&[0.2, 0.2], &outcomes([0.074, 0.074, 0.074, 0.074]));
        p.log_step(Some(&[0.1, 0.1]), 4);
        assert_eq!(p.success(), Some(2));
        assert_eq!(
            p.reference_fields(Budget::evals(500), 2),
            (None, None, Vec::new())
        );
        assert!(p.prose_form().is_some(), "it has the prose checkpoint form");
    }

    /// A prose spec is stored as before protocols existed, and a stored spec without
    /// the field reads as prose; a reference spec names its protocol.
    #[test]
    fn stored_specs_keep_their_form() {
        let prose = TrainingSpec::new(Design::baseline(), Method::RandomSearch);
        let json = serde_json::to_string(&prose).unwrap();
        assert!(!json.contains("protocol"), "{json}");
        let back: TrainingSpec = serde_json::from_str(&json).unwrap();
        assert_eq!(back.protocol, Protocol::Prose);
        let reference =
            TrainingSpec::of_protocol(Design::baseline(), Method::DeRand2Bin, Protocol::Reference);
        let json = serde_json::to_string(&reference).unwrap();
        assert!(json.contains(r#""protocol":"reference""#), "{json}");
        assert_eq!(reference.budget, Budget::evals(500));
        assert_eq!(
            serde_json::from_str::<TrainingSpec>(&json).unwrap(),
            reference
        );
    }
}
