//! The run loop shared by the single-objective methods (`optimizers.md` §1.4–1.5):
//! the counting evaluator, the top-list archive and the stop rules.

use serde::{Deserialize, Serialize};

use super::de::{De, DeVariant};
use super::evaluator::Evaluator;
use super::gss::Gss;
use super::snes::Snes;
use super::toplist::TopList;
use super::{Budget, Method, SearchSpace, StopReason, MAX_STEPS_WITHOUT_EVALS};
use crate::error::SpecError;
use crate::rng::Rng;

/// `MinDeltaFitnessTolerance` of the reference.
pub const MIN_DELTA_FITNESS: f64 = 1e-50;

/// Options of a single-objective run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SingleOptions {
    /// Run length; the reference default is `MaxSteps = 10,000` (so 10,001 steps run).
    pub budget: Budget,
    /// Population size for DE (`PopulationSize`, default 50).
    pub population_size: usize,
}

impl Default for SingleOptions {
    fn default() -> Self {
        Self {
            budget: Budget::default(),
            population_size: 50,
        }
    }
}

/// A method's own state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum State {
    RandomSearch,
    Gss(Gss),
    Snes(Snes),
    De(De),
}

impl State {
    /// How many steps [`SingleRun::lookahead`] may predict. Random search draws its
    /// points from the random stream alone: any number. A generating set search's poll
    /// is known before it starts, the next poll's centre and step only once it has
    /// ended: one. Separable NES's next generation depends on this one's ranking: one.
    /// DE: see [`De::lookahead_steps`].
    fn lookahead_steps(&self) -> usize {
        match self {
            State::RandomSearch => usize::MAX,
            State::Gss(_) | State::Snes(_) => 1,
            State::De(d) => d.lookahead_steps(),
        }
    }
}

/// One single-objective optimisation run, serialisable after any step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SingleRun {
    method: Method,
    space: SearchSpace,
    budget: Budget,
    rng: Rng,
    archive: TopList,
    evaluations: u64,
    steps: u64,
    steps_without_evals: u64,
    state: State,
    stopped: Option<StopReason>,
}

impl SingleRun {
    /// Sets a run up as `bbsetup` does: the uncounted validation draw, then the method's
    /// initialisation (which, for generating set search, already evaluates one point).
    pub fn new(
        method: Method,
        space: SearchSpace,
        options: SingleOptions,
        mut rng: Rng,
        f: &mut dyn FnMut(&[f64]) -> f64,
    ) -> Result<Self, SpecError> {
        let budget = options.budget.normalised();
        budget.validate()?;
        // DE draws its parents and its target as distinct individuals.
        let needed = if method == Method::DeRand2Bin { 6 } else { 4 };
        if options.population_size < needed {
            return Err(SpecError::Invalid {
                name: "population_size".into(),
                reason: format!(
                    "{method} needs at least {needed} individuals, got {}",
                    options.population_size
                ),
            });
        }
        // setup_problem's type check: D uniform draws on a point whose value is never used.
        let _ = space.uniform_point(&mut rng);
        let mut archive = TopList::default();
        let mut evaluations = 0;
        let state = {
            let mut ev = Evaluator::new(&space, &mut rng, &mut archive, &mut evaluations, f);
            match method {
                Method::RandomSearch => State::RandomSearch,
                Method::GeneratingSetSearch => State::Gss(Gss::new(&mut ev)),
                Method::SeparableNes => State::Snes(Snes::new(&mut ev)),
                Method::DeRand1Bin => State::De(De::new(
                    DeVariant::Classic,
                    options.population_size,
                    &mut ev,
                )),
                Method::DeRand2Bin => {
                    State::De(De::new(DeVariant::Rand2, options.population_size, &mut ev))
                }
                Method::AdaptiveDeRand1BinRadiuslimited => State::De(De::new(
                    DeVariant::AdaptiveRadiusLimited,
                    options.population_size,
                    &mut ev,
                )),
                Method::BorgMoea => {
                    return Err(SpecError::Invalid {
                        name: "method".into(),
                        reason: "borg_moea is multi-objective: use BorgRun".into(),
                    })
                }
            }
        };
        Ok(Self {
            method,
            space,
            budget,
            rng,
            archive,
            evaluations,
            steps: 0,
            steps_without_evals: 0,
            state,
            stopped: None,
        })
    }

    /// Runs one step, then the stop test (which always follows a step). Returns the
    /// stop reason once the run has stopped; a stopped run does not step again.
    pub fn step(&mut self, f: &mut dyn FnMut(&[f64]) -> f64) -> Option<StopReason> {
        if self.stopped.is_some() {
            return self.stopped;
        }
        let before = self.evaluations;
        {
            let mut ev = Evaluator::new(
                &self.space,
                &mut self.rng,
                &mut self.archive,
                &mut self.evaluations,
                f,
            );
            match &mut self.state {
                State::RandomSearch => {
                    let x = ev.space.uniform_point(ev.rng);
                    ev.eval(&x);
                }
                State::Gss(g) => g.step(&mut ev),
                State::Snes(s) => s.step(&mut ev),
                State::De(d) => d.step(&mut ev),
            }
        }
        self.steps += 1;
        if self.evaluations == before {
            self.steps_without_evals += 1;
        } else {
            self.steps_without_evals = 0;
        }
        self.stopped = self.check_stop();
        self.stopped
    }

    /// The points the next steps will evaluate, in order, as far as they can be known
    /// before any of them is scored: at least the whole next step's (unless the run has
    /// stopped), then further steps' while fewer than `max` are listed and the method
    /// allows (`State::lookahead_steps` says how far, per method).
    ///
    /// A prediction, never an evaluation: it steps a clone of the run whose objective
    /// records each point and answers `+∞`, so nothing of this run changes (no count, no
    /// archive entry, not one draw of its random stream). Beyond the first point whose
    /// value matters, the list is what the run would ask if every value were hopeless
    /// (no improvement, no replacement); the caller scores the list ahead, hands the
    /// scores to the real steps by exact point, and scores on the spot whatever the run
    /// asks that is not on it. That keeps every run bit for bit what it is unbatched.
    pub fn lookahead(&self, max: usize) -> Vec<Vec<f64>> {
        let mut probe = self.clone();
        let mut points = Vec::new();
        let mut steps = 0;
        while probe.stopped.is_none()
            && steps < self.state.lookahead_steps()
            && (steps == 0 || points.len() < max)
        {
            probe.step(&mut |x: &[f64]| {
                points.push(x.to_vec());
                f64::INFINITY
            });
            steps += 1;
        }
        points
    }

    fn check_stop(&self) -> Option<StopReason> {
        if let Some(r) = self.budget.exhausted(self.steps, self.evaluations) {
            return Some(r);
        }
        if self.steps_without_evals > MAX_STEPS_WITHOUT_EVALS {
            return Some(StopReason::NoEvaluations);
        }
        if self.archive.delta_fitness() < MIN_DELTA_FITNESS {
            return Some(StopReason::DeltaFitness);
        }
        None
    }

    /// Steps until a stop rule fires.
    pub fn run(&mut self, f: &mut dyn FnMut(&[f64]) -> f64) -> StopReason {
        loop {
            if let Some(r) = self.step(f) {
                return r;
            }
        }
    }

    /// Marks the run as stopped by the caller (e.g. its goal was reached).
    pub fn stop(&mut self, reason: StopReason) {
        self.stopped.get_or_insert(reason);
    }

    /// Which optimizer this run is.
    pub fn method(&self) -> Method {
        self.method
    }

    /// Counted evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Steps run so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Why the run stopped, if it has.
    pub fn stopped(&self) -> Option<StopReason> {
        self.stopped
    }

    /// The best point and its fitness (the archive's first entry).
    pub fn best(&self) -> Option<(&[f64], f64)> {
        self.archive.best().map(|e| (e.x.as_slice(), e.fitness))
    }

    /// The top-list archive.
    pub fn archive(&self) -> &TopList {
        &self.archive
    }
}
