//! Borg MOEA as BlackBoxOptim implements it (`optimizers.md` §6), quirks included.

pub mod archive;
pub mod fitness;
pub mod operators;

use serde::{Deserialize, Serialize};

use self::archive::{EpsBoxArchive, MAX_ARCHIVE_SIZE};
use self::fitness::{hat_compare, IndexedFitness};
use self::operators::{Operator, RestartMutation, OPERATORS};
use super::{Budget, SearchSpace, StopReason, MAX_STEPS_WITHOUT_EVALS};
use crate::error::SpecError;
use crate::rng::Rng;

/// Borg's parameters (BorgMOEA_DefaultParameters), with the reference defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BorgOptions {
    /// Run length (the paper: `Budget::evals(500)`).
    pub budget: Budget,
    /// Minimum population size (`PopulationSize`, 50).
    pub population_size: usize,
    /// ε box size per objective (0.1; a single value is copied to every objective).
    pub epsilon: Vec<f64>,
    /// Tournament size as a fraction of the population (τ, 0.02).
    pub tau: f64,
    /// Target population-to-archive ratio (γ, 4).
    pub gamma: f64,
    /// Allowed deviation from γ (γ_δ, 0.25).
    pub gamma_delta: f64,
    /// Restart discount for operator counts (θ, 0.9).
    pub theta: f64,
    /// Dampening for operator counts (ζ, 1).
    pub zeta: f64,
    /// Steps between restart checks (1000).
    pub restart_check_period: u64,
    /// Steps between operator-probability updates (100).
    pub operators_update_period: u64,
    /// Restart when no ε-progress for this many evaluations (100).
    pub max_steps_without_eps_progress: u64,
    /// Stop when no ε-progress for more than this many evaluations (`MaxStepsWithoutProgress`, 10,000).
    pub max_evals_without_progress: u64,
    /// Fix of a reference defect: write the archive parent into the spare population
    /// slot (51) instead of overwriting member 50. Off by default (faithful).
    pub fix_transient_slot: bool,
}

/// The largest minimum population accepted (the reference's is 50).
pub const MAX_POPULATION: usize = 100_000;
/// The largest population-to-archive ratio γ accepted (the reference's is 4).
pub const MAX_GAMMA: f64 = 100.0;

impl BorgOptions {
    /// Checks the options a spec may carry (from a campaign or an RPC payload), so that
    /// none can make a run allocate without bound or compare NaN.
    pub fn validate(&self) -> Result<(), SpecError> {
        let invalid = |name: &str, reason: String| {
            Err(SpecError::Invalid {
                name: name.into(),
                reason,
            })
        };
        if !(2..=MAX_POPULATION).contains(&self.population_size) {
            return invalid(
                "population_size",
                format!(
                    "must be between 2 and {MAX_POPULATION}, got {}",
                    self.population_size
                ),
            );
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0 && self.gamma <= MAX_GAMMA) {
            return invalid(
                "gamma",
                format!("must be in (0, {MAX_GAMMA}], got {}", self.gamma),
            );
        }
        for (name, v) in [
            ("tau", self.tau),
            ("gamma_delta", self.gamma_delta),
            ("theta", self.theta),
            ("zeta", self.zeta),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(name, format!("must be finite and at least 0, got {v}"));
            }
        }
        if self.tau > 1.0 {
            return invalid("tau", format!("must be at most 1, got {}", self.tau));
        }
        for (name, v) in [
            ("restart_check_period", self.restart_check_period),
            ("operators_update_period", self.operators_update_period),
        ] {
            if v == 0 {
                return invalid(name, "must be at least 1".into());
            }
        }
        Ok(())
    }
}

impl Default for BorgOptions {
    fn default() -> Self {
        Self {
            budget: Budget::default(),
            population_size: 50,
            epsilon: vec![0.1],
            tau: 0.02,
            gamma: 4.0,
            gamma_delta: 0.25,
            theta: 0.9,
            zeta: 1.0,
            restart_check_period: 1000,
            operators_update_period: 100,
            max_steps_without_eps_progress: 100,
            max_evals_without_progress: 10_000,
            fix_transient_slot: false,
        }
    }
}

/// One Borg run, serialisable after any step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BorgRun {
    options: BorgOptions,
    budget: Budget,
    space: SearchSpace,
    objectives: usize,
    eps: Vec<f64>,
    rng: Rng,
    /// `popsize` persistent members plus one transient slot.
    population: Vec<Vec<f64>>,
    fitness: Vec<Option<IndexedFitness>>,
    popsize: usize,
    archive: EpsBoxArchive,
    probabilities: Vec<f64>,
    tournament_size: usize,
    order: Vec<usize>,
    mutation: RestartMutation,
    evaluations: u64,
    steps: u64,
    steps_without_evals: u64,
    last_restart_check: u64,
    last_update: u64,
    initialised: bool,
    stopped: Option<StopReason>,
}

impl BorgRun {
    /// Sets a run up: the uncounted validation draw, then a Latin hypercube of
    /// `popsize + 1` members with no fitness.
    pub fn new(
        space: SearchSpace,
        objectives: usize,
        options: BorgOptions,
        mut rng: Rng,
    ) -> Result<Self, SpecError> {
        let budget = options.budget.normalised();
        budget.validate()?;
        if objectives == 0 {
            return Err(SpecError::Invalid {
                name: "objectives".into(),
                reason: "need at least one".into(),
            });
        }
        if options.population_size < 2 {
            return Err(SpecError::Invalid {
                name: "population_size".into(),
                reason: "must be at least 2".into(),
            });
        }
        let eps = match options.epsilon.len() {
            1 => vec![options.epsilon[0]; objectives],
            n if n == objectives => options.epsilon.clone(),
            n => {
                return Err(SpecError::Invalid {
                    name: "epsilon".into(),
                    reason: format!("needs 1 or {objectives} values, got {n}"),
                })
            }
        };
        if eps.iter().any(|e| !(e.is_finite() && *e > 0.0)) {
            return Err(SpecError::Invalid {
                name: "epsilon".into(),
                reason: "every value must be > 0".into(),
            });
        }
        let _ = space.uniform_point(&mut rng);
        let popsize = options.population_size;
        let population = space.latin_hypercube(popsize + 1, &mut rng);
        let tournament_size = ((options.tau * popsize as f64).ceil() as usize).max(1);
        let mutation = RestartMutation::new(space.dims(), &mut rng);
        Ok(Self {
            budget,
            space,
            objectives,
            eps,
            fitness: vec![None; popsize + 1],
            population,
            popsize,
            archive: EpsBoxArchive::default(),
            probabilities: vec![1.0 / OPERATORS.len() as f64; OPERATORS.len()],
            tournament_size,
            order: Vec::new(),
            mutation,
            evaluations: 0,
            steps: 0,
            steps_without_evals: 0,
            last_restart_check: 0,
            last_update: 0,
            initialised: false,
            stopped: None,
            options,
            rng,
        })
    }

    fn evaluate(
        &mut self,
        x: &[f64],
        tag: usize,
        f: &mut dyn FnMut(&[f64]) -> Vec<f64>,
    ) -> IndexedFitness {
        let v = f(x);
        assert_eq!(
            v.len(),
            self.objectives,
            "the objective must return {} values",
            self.objectives
        );
        self.evaluations += 1;
        let fit = IndexedFitness::new(v, &self.eps);
        self.archive.add(x, fit.clone(), tag, self.evaluations);
        fit
    }

    fn transient_slot(&self) -> usize {
        if self.options.fix_transient_slot {
            self.popsize
        } else {
            self.popsize - 1 // the reference's off-by-one: a persistent member
        }
    }

    /// Tournament selection of `k` members: `min(popsize, size·k)` distinct indices in
    /// groups of `size`; a later member replaces a group's winner when it beats it.
    fn tournament(&mut self, k: usize) -> Vec<usize> {
        let m = self.popsize.min(self.tournament_size * k);
        let picks = self.rng.sample_distinct(self.popsize, m);
        picks
            .chunks(self.tournament_size)
            .take(k)
            .map(|group| {
                let mut winner = group[0];
                for &c in &group[1..] {
                    if let (Some(fc), Some(fw)) = (&self.fitness[c], &self.fitness[winner]) {
                        if hat_compare(fc, fw) < 0 {
                            winner = c;
                        }
                    }
                }
                winner
            })
            .collect()
    }

    /// `process_candidate!`: the child replaces a random member it is not worse than.
    fn process_candidate(&mut self, child: Vec<f64>, fit: IndexedFitness) {
        if self.order.len() != self.popsize {
            self.order = self.rng.permutation(self.popsize);
        }
        let lo = self.popsize.min(2 * self.tournament_size);
        let checks = self.rng.range_inclusive(lo, self.popsize);
        for i in 0..checks {
            let j = self.rng.range_inclusive(i, self.popsize - 1);
            self.order.swap(i, j);
            let m = self.order[i];
            let c = match &self.fitness[m] {
                Some(fm) => hat_compare(&fit, fm),
                None => -1,
            };
            if c > 0 {
                return;
            }
            if c < 0 {
                self.population[m] = child;
                self.fitness[m] = Some(fit);
                return;
            }
        }
        let m = self.order[self.rng.below(checks)];
        self.population[m] = child;
        self.fitness[m] = Some(fit);
    }

    fn update_probabilities(&mut self) {
        let c = self.archive.tag_counts(self.options.theta, OPERATORS.len());
        let total: f64 = c.iter().sum();
        let z = self.options.zeta;
        self.probabilities = c
            .iter()
            .map(|ck| (ck + z) / (total + OPERATORS.len() as f64 * z))
            .collect();
    }

    fn restart(&mut self, f: &mut dyn FnMut(&[f64]) -> Vec<f64>) {
        self.archive.note_restart();
        let a = self.archive.len();
        let new_size = self
            .options
            .population_size
            .max((self.options.gamma * a as f64).ceil() as usize);
        let delegates: Vec<(Vec<f64>, IndexedFitness)> = self
            .archive
            .frontier()
            .iter()
            .map(|e| (e.x.clone(), e.fitness.clone()))
            .collect();
        self.population = vec![vec![0.0; self.space.dims()]; new_size + 1];
        self.fitness = vec![None; new_size + 1];
        for (i, (x, fit)) in delegates.iter().enumerate() {
            self.population[i] = x.clone();
            self.fitness[i] = Some(fit.clone());
        }
        for i in a..new_size {
            let mut x = delegates[self.rng.below(a)].0.clone();
            self.mutation.apply(&mut x, &self.space, &mut self.rng);
            let reference = delegates[self.rng.below(a)].0.clone();
            self.space.random_bound(&mut x, &reference, &mut self.rng);
            let fit = self.evaluate(&x, 0, f);
            self.population[i] = x;
            self.fitness[i] = Some(fit);
        }
        self.popsize = new_size;
        let t = (self.options.tau * new_size as f64).ceil() as usize;
        self.tournament_size = new_size.min(t.max(3));
    }

    /// Runs one step, then the stop test. Returns the stop reason once stopped.
    pub fn step(&mut self, f: &mut dyn FnMut(&[f64]) -> Vec<f64>) -> Option<StopReason> {
        if self.stopped.is_some() {
            return self.stopped;
        }
        let before = self.evaluations;
        if !self.initialised {
            for i in 0..self.popsize {
                let x = self.population[i].clone();
                let fit = self.evaluate(&x, 0, f);
                self.fitness[i] = Some(fit);
            }
            self.initialised = true;
        }
        self.steps += 1;
        if self.steps >= self.last_restart_check + self.options.restart_check_period {
            self.last_restart_check = self.steps;
            let a = self.archive.len() as f64;
            let ratio_off = !self.archive.is_empty()
                && (self.popsize as f64 - self.options.gamma * a).abs()
                    >= self.options.gamma_delta * a;
            let stalled = self.archive.num_candidates
                - self.archive.last_progress.max(self.archive.last_restart)
                >= self.options.max_steps_without_eps_progress;
            if !self.archive.is_empty() && (ratio_off || stalled) {
                self.restart(f);
            }
        }
        if self.steps >= self.last_update + self.options.operators_update_period {
            self.last_update = self.steps;
            self.update_probabilities();
        }
        let u = self.rng.uniform();
        let mut acc = 0.0;
        let mut op = OPERATORS[OPERATORS.len() - 1];
        for (k, p) in self.probabilities.iter().enumerate() {
            acc += p;
            if u < acc {
                op = OPERATORS[k];
                break;
            }
        }
        let mut parents = self.tournament(op.parents() - 1);
        if !self.archive.is_empty() {
            let slot = self.transient_slot();
            let e = self.archive.random_element(&mut self.rng).clone();
            self.population[slot] = e.x;
            self.fitness[slot] = Some(e.fitness);
            parents.push(slot);
        } else {
            parents.extend(self.tournament(1));
        }
        let vectors: Vec<Vec<f64>> = parents
            .iter()
            .map(|&i| self.population[i].clone())
            .collect();
        let refs: Vec<&[f64]> = vectors.iter().map(|v| v.as_slice()).collect();
        let mut children = op.apply(&refs, &mut self.rng);
        for c in children.iter_mut() {
            self.space.random_bound(c, &vectors[0], &mut self.rng);
        }
        let fits: Vec<IndexedFitness> = children
            .iter()
            .map(|c| self.evaluate(c, op.tag(), f))
            .collect();
        for (c, fit) in children.into_iter().zip(fits) {
            self.process_candidate(c, fit);
        }
        if self.evaluations == before {
            self.steps_without_evals += 1;
        } else {
            self.steps_without_evals = 0;
        }
        self.stopped = self.check_stop();
        self.stopped
    }

    fn check_stop(&self) -> Option<StopReason> {
        if let Some(r) = self.budget.exhausted(self.steps, self.evaluations) {
            return Some(r);
        }
        if self.steps_without_evals > MAX_STEPS_WITHOUT_EVALS {
            return Some(StopReason::NoEvaluations);
        }
        if self.archive.num_candidates - self.archive.last_progress
            > self.options.max_evals_without_progress
        {
            return Some(StopReason::NoProgress);
        }
        if self.archive.overfull_inserts >= 10 && self.archive.len() > MAX_ARCHIVE_SIZE {
            return Some(StopReason::ArchiveFull);
        }
        None
    }

    /// Steps until a stop rule fires.
    pub fn run(&mut self, f: &mut dyn FnMut(&[f64]) -> Vec<f64>) -> StopReason {
        loop {
            if let Some(r) = self.step(f) {
                return r;
            }
        }
    }

    /// Marks the run as stopped by the caller.
    pub fn stop(&mut self, reason: StopReason) {
        self.stopped.get_or_insert(reason);
    }

    /// Counted evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Steps so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Why the run stopped, if it has.
    pub fn stopped(&self) -> Option<StopReason> {
        self.stopped
    }

    /// The best candidate (`best_front_elem`): parameters and fitness.
    pub fn best(&self) -> Option<(&[f64], &IndexedFitness)> {
        self.archive.best().map(|e| (e.x.as_slice(), &e.fitness))
    }

    /// The ε-box archive.
    pub fn archive(&self) -> &EpsBoxArchive {
        &self.archive
    }

    /// Current operator probabilities, in tag order.
    pub fn operator_probabilities(&self) -> &[f64] {
        &self.probabilities
    }

    /// Current population size (persistent members).
    pub fn population_size(&self) -> usize {
        self.popsize
    }

    /// The operator that tag `t` names.
    pub fn operator_of_tag(t: usize) -> Option<Operator> {
        t.checked_sub(1).and_then(|i| OPERATORS.get(i).copied())
    }
}
