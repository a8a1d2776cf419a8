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
    /// Trajectory steps the kernel ran for the scores computed ahead (for measurements:
    /// set against the CPU time, nanoseconds per lane-step).
    pub lane_steps: u64,
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// The points a run wants scored before its next step ([`Ahead::wanted`]): scored
/// together with other runs' by [`crate::job::cohort`], or alone by [`Ahead::prepare`].
#[derive(Debug)]
pub struct Wanted {
    /// Scores already held for points still in the lookahead, in its order.
    kept: Vec<(Vec<u64>, [Outcome; ENVIRONMENTS])>,
    /// The points to score, by their bits, in the lookahead's order.
    keys: Vec<Vec<u64>>,
    /// The policies to score, one per key.
    pub policies: Vec<Policy>,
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
        let Some(wanted) = self.wanted(run, scoring.batch, policy) else {
            return;
        };
        let mut outcomes = Vec::with_capacity(wanted.policies.len());
        scoring.score(design, &wanted.policies, params, &mut outcomes);
        self.fill(wanted, outcomes);
    }

    /// What must be scored before the run's next step, or `None` when every point the
    /// next step asks is scored already (or `batch` is 1: nothing is scored ahead). The
    /// scores held for points no longer in the lookahead of `batch` are dropped; the
    /// caller scores the policies and hands them to [`Ahead::fill`].
    pub fn wanted(
        &mut self,
        run: &SingleRun,
        batch: usize,
        policy: impl Fn(&[f64]) -> Policy,
    ) -> Option<Wanted> {
        if batch <= 1
            || run
                .lookahead(1)
                .iter()
                .all(|x| self.position(&bits(x)).is_some())
        {
            return None;
        }
        let mut wanted = Wanted {
            kept: Vec::new(),
            keys: Vec::new(),
            policies: Vec::new(),
        };
        for x in run.lookahead(batch) {
            let key = bits(&x);
            match self.position(&key) {
                Some(at) => wanted
                    .kept
                    .push(self.scored.remove(at).expect("a found position")),
                None => {
                    wanted.policies.push(policy(&x));
                    wanted.keys.push(key);
                }
            }
        }
        Some(wanted)
    }

    /// Holds the scores of `wanted`'s policies, one per policy in its order, beside the
    /// ones it kept.
    pub fn fill(
        &mut self,
        wanted: Wanted,
        outcomes: impl IntoIterator<Item = [Outcome; ENVIRONMENTS]>,
    ) {
        self.predicted += wanted.keys.len() as u64;
        let lane_steps = &mut self.lane_steps;
        let fresh = wanted.keys.into_iter().zip(outcomes).inspect(|(_, o)| {
            *lane_steps += o.iter().map(|t| u64::from(t.steps_executed)).sum::<u64>();
        });
        self.scored = wanted.kept.into_iter().chain(fresh).collect();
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
