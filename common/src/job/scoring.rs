//! How a job scores its candidates: which simulator, which instruction set, how many
//! candidates per kernel batch — and the scores computed ahead of the optimizer.
//!
//! One training evaluation is four trajectories: a quarter of a 16-lane group, half of
//! one AVX-512 register. So before a step the job asks its run which points it will
//! evaluate next ([`SingleRun::lookahead`]), scores all of them in one batch of the
//! kernel (candidates × environments as lanes), and answers the step's evaluations
//! from those scores, matched by the exact bits of the point. A point the run asks
//! that was not predicted is scored on the spot, so a wrong prediction costs time
//! and never a result: counts, stop rules, archive, trace and random stream are the
//! one-at-a-time run's, bit for bit. Scores nobody asked for were never counted.
//!
//! None of this is part of the job: neither spec nor checkpoint carries it, a resumed
//! job starts with nothing scored ahead and gives the same run.

use std::collections::VecDeque;

use crate::engine::Engine;
use crate::kernel::Isa;
use crate::optim::SingleRun;
use crate::sim::{Design, Outcome, Policy, SimParams, Stop, ENVIRONMENTS};

/// How candidates are scored: a choice of the process running a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scoring {
    /// The simulator.
    pub engine: Engine,
    /// The kernel's instruction set (one the CPU lacks falls back to the best it has).
    pub isa: Isa,
    /// Candidates scored ahead per kernel batch; 1 scores each candidate alone, as
    /// every evaluation was scored before batching.
    pub batch: usize,
}

/// Candidates per batch unless asked otherwise: 16 candidates are 64 trajectories,
/// four rounds of the kernel's 16-lane groups (measured in BENCHMARKS.md, issue 20).
pub const DEFAULT_BATCH: usize = 16;

impl Default for Scoring {
    fn default() -> Self {
        Self {
            engine: Engine::Fast,
            isa: Isa::detect(),
            batch: DEFAULT_BATCH,
        }
    }
}

impl Scoring {
    /// The default scoring on another engine.
    pub fn on(engine: Engine) -> Self {
        Self {
            engine,
            ..Self::default()
        }
    }

    /// Scores candidates of one body (`Stop::Exact`, as training and co-optimization
    /// score), appending each candidate's four outcomes to `out`.
    pub fn score(
        &self,
        design: &Design,
        policies: &[Policy],
        params: &SimParams,
        out: &mut Vec<[Outcome; ENVIRONMENTS]>,
    ) {
        self.engine
            .score_policies(self.isa, design, policies, params, Stop::Exact, out);
    }

    /// Scores one candidate (one training or co-optimization evaluation on its own).
    pub fn score_one(
        &self,
        design: &Design,
        policy: Policy,
        params: &SimParams,
    ) -> [Outcome; ENVIRONMENTS] {
        let mut out = Vec::with_capacity(1);
        self.score(design, &[policy], params, &mut out);
        out[0]
    }
}

/// Scores computed ahead of the optimizer, oldest prediction first.
#[derive(Debug, Clone, Default)]
pub struct Ahead {
    scored: VecDeque<(Vec<u64>, [Outcome; ENVIRONMENTS])>,
    /// How many candidates were scored ahead (for measurements).
    pub predicted: u64,
    /// How many predicted scores a step used.
    pub used: u64,
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

impl Ahead {
    /// Makes sure the next step's points are scored: if any of the points the run
    /// will ask in its next step is not, scores the run's lookahead of `scoring.batch`
    /// points in one batch (keeping the scores it already has for points still in it,
    /// dropping the rest). `policy` turns a point into the policy to score.
    pub fn prepare(
        &mut self,
        run: &SingleRun,
        scoring: &Scoring,
        design: &Design,
        params: &SimParams,
        policy: impl Fn(&[f64]) -> Policy,
    ) {
        if scoring.batch <= 1 {
            return;
        }
        if run
            .lookahead(1)
            .iter()
            .all(|x| self.position(&bits(x)).is_some())
        {
            return;
        }
        let mut kept = Vec::new();
        let mut missing = Vec::new();
        for x in run.lookahead(scoring.batch) {
            let key = bits(&x);
            match self.position(&key) {
                Some(at) => kept.push(self.scored.remove(at).expect("a found position")),
                None => missing.push((key, policy(&x))),
            }
        }
        let policies: Vec<Policy> = missing.iter().map(|(_, p)| *p).collect();
        let mut outcomes = Vec::with_capacity(policies.len());
        scoring.score(design, &policies, params, &mut outcomes);
        self.predicted += policies.len() as u64;
        self.scored = kept
            .into_iter()
            .chain(missing.into_iter().map(|(k, _)| k).zip(outcomes))
            .collect();
    }

    fn position(&self, key: &[u64]) -> Option<usize> {
        self.scored.iter().position(|(k, _)| k.as_slice() == key)
    }

    /// The scores of point `x` if they were computed ahead (each is handed out once).
    pub fn take(&mut self, x: &[f64]) -> Option<[Outcome; ENVIRONMENTS]> {
        let at = self.position(&bits(x))?;
        self.used += 1;
        self.scored.remove(at).map(|(_, o)| o)
    }
}
