//! The co-optimization job of model.md §5 and its homeostasis (DTW) progression (§6).
//!
//! Borg MOEA minimises the four per-environment scores. Variant `coopt` searches body
//! and policy (`l1x, l1y, l2x, l2y` in `[-0.5, 0.5]`, `w1, w2` in `[-1, 1]`); variant
//! `baseline` searches the policy only, on the fixed baseline body.
//!
//! Variant `coopt_homeostasis` (beyond the paper, which ends suggesting it: "including
//! homeostasis in future loss functions may further improve sample efficiency") searches
//! as `coopt` does, with the design's DTW homeostasis score (§6) as a fifth objective of
//! the same Borg run: every evaluation also traces the four trajectories and scores their
//! sensor signals, at the resolution `dtw_stride` names (recorded with the result; the
//! same stride as the progression of best candidates). Everything else — the evaluation count, success, the trace (over the four
//! environments only), the DTW progression of the best candidates — is as in `coopt`.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::scoring::Scoring;
use crate::dtw;
use crate::engine::Engine;
use crate::error::SpecError;
use crate::optim::{BorgOptions, BorgRun, Budget, SearchSpace, StopReason};
use crate::rng::Rng;
use crate::sim::{self, Design, Policy, SimParams, Stop, Vec2, SENSOR_LIMIT, WEIGHT_LIMIT};
use crate::sweep::{self as design_sweep, GCounts, Grid};

/// Which co-optimization.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Body and policy together (6 parameters).
    Coopt,
    /// Policy only, on the baseline body (2 parameters).
    Baseline,
    /// Body and policy, with the homeostasis score as a fifth objective (6 parameters).
    CooptHomeostasis,
}

impl Variant {
    /// Every variant.
    pub const ALL: [Variant; 3] = [Variant::Coopt, Variant::Baseline, Variant::CooptHomeostasis];

    /// The variant's name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Coopt => "coopt",
            Variant::Baseline => "baseline",
            Variant::CooptHomeostasis => "coopt_homeostasis",
        }
    }

    /// Parses a variant name.
    pub fn parse(name: &str) -> Result<Self, SpecError> {
        <Self as crate::names::Named>::parse(name)
    }

    /// The search space of the genome.
    pub fn space(self) -> SearchSpace {
        let s = (-SENSOR_LIMIT, SENSOR_LIMIT);
        let w = (-WEIGHT_LIMIT, WEIGHT_LIMIT);
        match self {
            Variant::Coopt | Variant::CooptHomeostasis => SearchSpace::new(&[s, s, s, s, w, w]),
            Variant::Baseline => SearchSpace::new(&[w, w]),
        }
        .expect("fixed, valid ranges")
    }

    /// The body and policy a genome stands for.
    pub fn decode(self, g: &[f64]) -> (Design, Policy) {
        match self {
            Variant::Coopt | Variant::CooptHomeostasis => (
                Design::new(Vec2::new(g[0], g[1]), Vec2::new(g[2], g[3])),
                Policy::new(g[4], g[5]),
            ),
            Variant::Baseline => (Design::baseline(), Policy::new(g[0], g[1])),
        }
    }

    /// Borg's objectives: the four environments' scores, and the homeostasis score for
    /// `coopt_homeostasis`.
    pub fn objectives(self) -> usize {
        match self {
            Variant::CooptHomeostasis => 5,
            Variant::Coopt | Variant::Baseline => 4,
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a co-optimization job computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptSpec {
    /// Which variant runs: `coopt` (body and policy), `baseline` (the fixed body) or
    /// `coopt_homeostasis`.
    pub variant: Variant,
    /// Borg's options; the paper's budget is 500 evaluations.
    pub borg: BorgOptions,
    /// Simulation parameters.
    pub params: SimParams,
    /// Compute the DTW progression (model.md §6).
    pub dtw: bool,
    /// Use every `dtw_stride`-th kept state in the DTW signals (1: every state, as the
    /// reference; larger values trade fidelity for speed and are recorded with the result).
    /// `coopt_homeostasis` scores its fifth objective on signals of this stride too.
    pub dtw_stride: usize,
}

impl CooptSpec {
    /// The paper's protocol for a variant: 500 evaluations, DTW over every kept state.
    pub fn new(variant: Variant) -> Self {
        Self {
            variant,
            borg: BorgOptions {
                budget: Budget::evals(500),
                ..BorgOptions::default()
            },
            params: SimParams::reference(),
            dtw: true,
            dtw_stride: 1,
        }
    }

    /// Checks the spec.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.params.validate()?;
        self.borg.budget.normalised().validate()?;
        self.borg.validate()?;
        if self.dtw_stride == 0 {
            return Err(SpecError::Invalid {
                name: "dtw_stride".into(),
                reason: "must be at least 1".into(),
            });
        }
        super::work::check_borg(
            &self.borg,
            crate::sim::ENVIRONMENTS,
            2,
            &self.params,
            self.dtw_stride,
            self.variant == Variant::CooptHomeostasis,
            self.dtw,
        )
    }
}

/// The reference's per-step trace row, for the current best candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptTracePoint {
    /// Evaluations so far.
    pub evaluation: u64,
    /// Mean of the best candidate's four objectives.
    pub mean: f64,
    /// Best (smallest) of them.
    pub best: f64,
    /// Worst (largest) of them.
    pub worst: f64,
    /// How many of the four are below the success radius.
    pub solved: u8,
}

impl CooptTracePoint {
    /// The row of a best candidate at `evaluation` from its first `k` objectives (its
    /// environments' scores; an objective after them is the homeostasis score).
    pub(crate) fn of(evaluation: u64, objectives: &[f64], k: usize, success_radius: f64) -> Self {
        let o = &objectives[..objectives.len().min(k)];
        Self {
            evaluation,
            mean: o.iter().sum::<f64>() / o.len() as f64,
            best: o.iter().copied().fold(f64::INFINITY, f64::min),
            worst: o.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            solved: o.iter().filter(|&&d| d < success_radius).count() as u8,
        }
    }
}

/// The DTW score of a genome scored before (a best candidate displaced and best again):
/// DTW is a pure function of the genome, never run twice for one.
pub(crate) fn known_dtw(scored: &[DtwPoint], genome: &[f64]) -> Option<f64> {
    scored
        .iter()
        .find(|p| {
            p.genome
                .iter()
                .map(|v| v.to_bits())
                .eq(genome.iter().map(|v| v.to_bits()))
        })
        .map(|p| p.score)
}

/// The homeostasis score of one best candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DtwPoint {
    /// Evaluations when this candidate became the best.
    pub evaluation: u64,
    /// Its genome.
    pub genome: Vec<f64>,
    /// Its design's DTW score (lower: the four environments feel more alike).
    pub score: f64,
}

/// The result of a co-optimization job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptResult {
    /// Counted evaluations.
    pub evaluations: u64,
    /// First evaluation whose candidate solved all four environments (`None`: censored):
    /// the first-candidate statistic. The reference's is [`CooptResult::best_candidate_success`].
    pub evals_to_success: Option<u64>,
    /// True when no candidate solved all four.
    pub censored: bool,
    /// The best candidate's genome (6 values, or 2 for the baseline variant).
    pub best_genome: Vec<f64>,
    /// The best candidate's objectives: its four environments' scores (and, for
    /// `coopt_homeostasis`, its homeostasis score fifth).
    pub best_objectives: Vec<f64>,
    /// One row per step.
    pub trace: Vec<CooptTracePoint>,
    /// The DTW score each time the best candidate changed (empty when disabled).
    pub dtw: Vec<DtwPoint>,
    /// The stride used for the DTW signals (of `coopt_homeostasis`'s fifth objective too).
    pub dtw_stride: usize,
    /// Borg steps run.
    pub steps: u64,
    /// Why the run stopped.
    pub stop_reason: StopReason,
    /// What a run whose best candidate never solves every environment counts as: the
    /// evaluation budget (500), not the 501 or 502 evaluations run (absent in results
    /// stored before it; they count as their evaluations).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub censored_as: Option<u64>,
}

impl CooptResult {
    /// Evaluations to success as the reference defines it (model.md §5): the evaluation
    /// count of the first step whose best candidate solves all `k` environments (never
    /// below the initial population's evaluations).
    pub fn best_candidate_success(&self, k: usize) -> Option<u64> {
        self.trace
            .iter()
            .find(|p| usize::from(p.solved) == k)
            .map(|p| p.evaluation)
    }

    /// [`Self::best_candidate_success`], or what a run without it counts as.
    pub fn evals_or_cap(&self, k: usize) -> f64 {
        self.best_candidate_success(k)
            .unwrap_or(self.censored_as.unwrap_or(self.evaluations)) as f64
    }
}

/// A co-optimization job in progress; serialisable after any step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptJob {
    spec: CooptSpec,
    run: BorgRun,
    evaluations: u64,
    evals_to_success: Option<u64>,
    trace: Vec<CooptTracePoint>,
    /// Each new best candidate: (evaluation, genome).
    bests: Vec<(u64, Vec<f64>)>,
    /// DTW scores computed so far, one per entry of `bests` (after the Borg run).
    dtw: Vec<DtwPoint>,
    /// How candidates are scored: a choice of the process running the job, not part of
    /// the job (engines with one sine/cosine give the same run), so neither the spec nor
    /// the checkpoint carries it; a resumed job scores with the default [`Scoring`].
    /// DTW signals always come from the scalar reference's traces.
    #[serde(skip)]
    scoring: Scoring,
}

/// The checkpoint kind of co-optimization jobs.
pub const CHECKPOINT_KIND: &str = "coopt";

/// The homeostasis score of one body and policy: sensor signals over the whole
/// trajectory in each environment, DTW over the 6 environment pairs per sensor.
///
/// A signal ends at its first non-finite reading (a sensor on the light).
pub fn design_dtw(design: &Design, policy: &Policy, params: &SimParams, stride: usize) -> f64 {
    #[cfg(test)]
    tests::DTW_CALLS.with(|c| c.set(c.get() + 1));
    let starts = params.start_states();
    let signals: Vec<[Vec<f64>; 2]> = starts
        .par_iter()
        .map(|&s| {
            let (_, points) = sim::trace(design, policy, s, params, Stop::Exact);
            let mut out = [Vec::new(), Vec::new()];
            for p in points.iter().step_by(stride) {
                if !(p.sensors[0].is_finite() && p.sensors[1].is_finite()) {
                    break;
                }
                out[0].push(p.sensors[0]);
                out[1].push(p.sensors[1]);
            }
            out
        })
        .collect();
    let signals: [[Vec<f64>; 2]; 4] = signals.try_into().expect("four environments");
    dtw::homeostasis_score(&signals)
}

impl CooptJob {
    /// Sets the job up on the fast kernel.
    pub fn new(spec: CooptSpec, rng: Rng) -> Result<Self, SpecError> {
        Self::scored(spec, rng, Scoring::default())
    }

    /// Sets the job up to score its candidates with `engine`.
    pub fn on_engine(spec: CooptSpec, rng: Rng, engine: Engine) -> Result<Self, SpecError> {
        Self::scored(spec, rng, Scoring::on(engine))
    }

    /// Sets the job up to score its candidates as `scoring` says. Each Borg candidate is
    /// a body of its own and the kernel runs one body per batch, so co-optimization
    /// scores its candidates one at a time whatever `scoring.batch` says (BENCHMARKS.md,
    /// issue 20, says why and what batching it would gain).
    pub fn scored(spec: CooptSpec, rng: Rng, scoring: Scoring) -> Result<Self, SpecError> {
        spec.validate()?;
        let run = BorgRun::new(
            spec.variant.space(),
            spec.variant.objectives(),
            spec.borg.clone(),
            rng,
        )?;
        Ok(Self {
            spec,
            run,
            evaluations: 0,
            evals_to_success: None,
            trace: Vec::new(),
            bests: Vec::new(),
            dtw: Vec::new(),
            scoring,
        })
    }

    /// Runs one step: a Borg step with its trace row while the run lasts, then one DTW
    /// score per step. Returns true once finished.
    pub fn step(&mut self) -> bool {
        if self.run.stopped().is_some() {
            if let Some((evaluation, g)) = self.pending_dtw() {
                // A best candidate that was best before (and was displaced in between) has
                // its score already: DTW is a pure function of the genome, never run twice.
                let score = known_dtw(&self.dtw, &g).unwrap_or_else(|| {
                    let (d, p) = self.spec.variant.decode(&g);
                    design_dtw(&d, &p, &self.spec.params, self.spec.dtw_stride)
                });
                self.dtw.push(DtwPoint {
                    evaluation,
                    genome: g,
                    score,
                });
            }
            return self.is_done();
        }
        let (variant, params, scoring) = (self.spec.variant, self.spec.params, self.scoring);
        let homeostasis = (variant == Variant::CooptHomeostasis).then_some(self.spec.dtw_stride);
        let evaluations = &mut self.evaluations;
        let evals_to_success = &mut self.evals_to_success;
        let mut f = |g: &[f64]| {
            let (design, policy) = variant.decode(g);
            let outcomes = scoring.score_one(&design, policy, &params);
            *evaluations += 1;
            if outcomes.iter().all(|o| o.success) && evals_to_success.is_none() {
                *evals_to_success = Some(*evaluations);
            }
            let mut objectives: Vec<f64> = outcomes.iter().map(|o| o.min_distance).collect();
            if let Some(stride) = homeostasis {
                objectives.push(design_dtw(&design, &policy, &params, stride));
            }
            objectives
        };
        self.run.step(&mut f);
        if let Some((genome, fit)) = self.run.best() {
            // The four environments' scores (a fifth objective is the homeostasis score).
            self.trace.push(CooptTracePoint::of(
                self.run.evaluations(),
                &fit.orig,
                4,
                params.success_radius,
            ));
            if self
                .bests
                .last()
                .is_none_or(|(_, g)| g.as_slice() != genome)
            {
                self.bests.push((self.run.evaluations(), genome.to_vec()));
            }
        }
        self.is_done()
    }

    /// Sweeps the final best candidate's body over every policy of `grid`'s weights
    /// (model.md §5), with the job's engine; `None` before the run has a best candidate.
    pub fn sweep_final_body(&self, grid: &Grid) -> Option<FinalBody> {
        let (genome, _) = self.run.best()?;
        let (design, _) = self.spec.variant.decode(genome);
        let s =
            design_sweep::sweep_design_with(self.scoring.engine, &design, grid, &self.spec.params);
        Some(FinalBody {
            l1: design.l1,
            l2: design.l2,
            weight_points: grid.weight_points,
            g: s.g,
            m_l: s.m_l,
            m_ci: s.m_ci,
        })
    }

    fn pending_dtw(&self) -> Option<(u64, Vec<f64>)> {
        if !self.spec.dtw {
            return None;
        }
        self.bests.get(self.dtw.len()).cloned()
    }

    /// Whether the job has finished (the Borg run and every DTW score).
    pub fn is_done(&self) -> bool {
        self.run.stopped().is_some() && self.pending_dtw().is_none()
    }

    /// Evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.run.evaluations()
    }

    /// The spec this run was started from (a checkpoint must match it to resume).
    pub fn spec(&self) -> &CooptSpec {
        &self.spec
    }

    /// Runs to the end and returns the result.
    pub fn run_to_end(&mut self) -> CooptResult {
        while !self.step() {}
        self.result().expect("a finished job has a result")
    }

    /// The result, once finished.
    pub fn result(&self) -> Option<CooptResult> {
        if !self.is_done() {
            return None;
        }
        let stop_reason = self.run.stopped()?;
        let (genome, fit) = self.run.best()?;
        let dtw = self.dtw.clone();
        Some(CooptResult {
            evaluations: self.run.evaluations(),
            evals_to_success: self.evals_to_success,
            censored: self.evals_to_success.is_none(),
            best_genome: genome.to_vec(),
            best_objectives: fit.orig.clone(),
            trace: self.trace.clone(),
            dtw,
            dtw_stride: self.spec.dtw_stride,
            steps: self.run.steps(),
            stop_reason,
            censored_as: self.spec.borg.budget.cap(),
        })
    }
}

/// The identity of a co-optimization job within its campaign (its random stream's key): variant and seed.
pub fn identity(variant: Variant, seed: u64) -> String {
    format!("coopt/{variant}/seed={seed}")
}

crate::names::named!(Variant, "co-optimization variant");

/// The learnability of a run's final body: its sweep over every policy of the weight
/// grid, as the sweep phase computes it for grid designs (model.md §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalBody {
    /// First sensor.
    pub l1: Vec2,
    /// Second sensor.
    pub l2: Vec2,
    /// Weight points per axis of the grid swept.
    pub weight_points: usize,
    /// `g_0..g_4`.
    pub g: GCounts,
    /// Learnability.
    pub m_l: f64,
    /// Resistance to catastrophic interference.
    pub m_ci: f64,
}

/// The result of a co-optimization job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CooptOutput {
    /// The variant that ran.
    pub variant: Variant,
    /// The run's seed.
    pub seed: u64,
    /// The run.
    pub result: CooptResult,
    /// Its final body's sweep, when the job asked for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_body: Option<FinalBody>,
}

#[cfg(test)]
mod tests {
    use super::*;

    thread_local! {
        /// How many homeostasis scores this thread computed.
        pub(super) static DTW_CALLS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    }

    #[test]
    fn a_best_candidate_that_returns_reuses_its_dtw_score() {
        let mut spec = CooptSpec::new(Variant::Coopt);
        spec.params.steps = 300;
        spec.dtw_stride = 10;
        spec.borg.budget = Budget::evals(120);
        let mut job = CooptJob::new(spec, Rng::for_job(1, "coopt/coopt/seed=1")).unwrap();
        while job.run.stopped().is_none() {
            job.step();
        }
        assert!(!job.bests.is_empty());
        // The first best candidate comes back as the last one (A, ..., A).
        let (_, first) = job.bests[0].clone();
        let evaluation = job.run.evaluations() + 1;
        job.bests.push((evaluation, first));
        let distinct = {
            let mut g: Vec<Vec<u64>> = job
                .bests
                .iter()
                .map(|(_, g)| g.iter().map(|v| v.to_bits()).collect())
                .collect();
            g.sort();
            g.dedup();
            g.len()
        };
        DTW_CALLS.with(|c| c.set(0));
        let result = job.run_to_end();
        assert_eq!(
            DTW_CALLS.with(|c| c.get()),
            distinct,
            "one DTW per distinct best candidate"
        );
        assert_eq!(result.dtw.len(), job.bests.len());
        assert_eq!(
            result.dtw.last().unwrap().score.to_bits(),
            result.dtw[0].score.to_bits()
        );
    }

    fn homeostasis_spec() -> CooptSpec {
        let mut spec = CooptSpec::new(Variant::CooptHomeostasis);
        spec.params.steps = 400;
        spec.dtw_stride = 8;
        spec.borg.budget = Budget::evals(90);
        spec
    }

    #[test]
    fn the_homeostasis_variant_minimises_the_dtw_score_as_a_fifth_objective() {
        let spec = homeostasis_spec();
        let key = identity(Variant::CooptHomeostasis, 2);
        DTW_CALLS.with(|c| c.set(0));
        let r = CooptJob::new(spec.clone(), Rng::for_job(1, &key))
            .unwrap()
            .run_to_end();
        // Every evaluation scored homeostasis, and each best candidate once more.
        assert_eq!(
            DTW_CALLS.with(|c| c.get()) as u64,
            r.evaluations + r.dtw.len() as u64 - repeats(&r),
            "{r:?}"
        );
        assert_eq!(r.best_objectives.len(), 5);
        let (d, p) = Variant::CooptHomeostasis.decode(&r.best_genome);
        assert_eq!(
            r.best_objectives[4].to_bits(),
            design_dtw(&d, &p, &spec.params, 8).to_bits(),
            "the fifth objective is the best genome's score"
        );
        let distances: Vec<f64> = Scoring::default()
            .score_one(&d, p, &spec.params)
            .iter()
            .map(|o| o.min_distance)
            .collect();
        assert_eq!(
            r.best_objectives[..4]
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>(),
            distances.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert!(r.trace.iter().all(|t| t.solved <= 4));
        assert_eq!(r.dtw_stride, 8, "the objective's resolution is recorded");
        assert!(
            (91..=92).contains(&r.evaluations),
            "evaluations counted as in coopt: {}",
            r.evaluations
        );
        // The same seed gives the same run, and a resumed job the same result.
        let again = CooptJob::new(spec.clone(), Rng::for_job(1, &key))
            .unwrap()
            .run_to_end();
        assert_eq!(
            serde_json::to_string(&again).unwrap(),
            serde_json::to_string(&r).unwrap()
        );
        let mut job = CooptJob::new(spec, Rng::for_job(1, &key)).unwrap();
        for _ in 0..7 {
            job.step();
        }
        let bytes = crate::checkpoint::encode(CHECKPOINT_KIND, &job);
        let mut resumed: CooptJob = crate::checkpoint::decode(CHECKPOINT_KIND, &bytes).unwrap();
        assert_eq!(
            serde_json::to_string(&resumed.run_to_end()).unwrap(),
            serde_json::to_string(&r).unwrap(),
            "resumed from a checkpoint"
        );
    }

    /// DTW progression entries that reused an earlier best candidate's score.
    fn repeats(r: &CooptResult) -> u64 {
        let mut seen: Vec<Vec<u64>> = Vec::new();
        let mut n = 0;
        for p in &r.dtw {
            let g: Vec<u64> = p.genome.iter().map(|v| v.to_bits()).collect();
            if seen.contains(&g) {
                n += 1;
            } else {
                seen.push(g);
            }
        }
        n
    }

    #[test]
    fn the_plain_variants_are_as_they_were() {
        for v in [Variant::Coopt, Variant::Baseline] {
            assert!(
                !serde_json::to_string(&CooptSpec::new(v))
                    .unwrap()
                    .contains("homeostasis"),
                "stored specs of {v} are unchanged (resubmission is a no-op)"
            );
            assert_eq!(v.objectives(), 4);
        }
        // The new variant comes last, so checkpoints of the others decode as before.
        assert_eq!(Variant::ALL.last(), Some(&Variant::CooptHomeostasis));
        assert_eq!(Variant::CooptHomeostasis.objectives(), 5);
        assert_eq!(
            Variant::parse("coopt_homeostasis").unwrap(),
            Variant::CooptHomeostasis
        );
    }
}
