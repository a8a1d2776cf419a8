//! The co-optimization job of model.md §5–6 under the general model: Borg MOEA minimises
//! the `K` environments' scores of a body of `N` sensors and its policy of `W` weights.
//! Variant `coopt` searches the body's `2N` coordinates (in `[-0.5, 0.5]`, sensor 1's `x, y`
//! first) and the `W` weights (in `[-1, 1]`); `baseline` the weights on a fixed body (the
//! campaign's, or the paper's two front corners for two sensors); `coopt_homeostasis` adds
//! the design's homeostasis score over the `K(K−1)/2` pairs of environments as an
//! objective. Everything else — evaluation counting, success (all `K`), the per-step trace,
//! the DTW progression of best candidates — is the paper job's ([`crate::job::coopt`]), so
//! the paper's model co-optimizes to the same run bit for bit (`common/tests/general.rs`).

use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::general::kernel::{self as gkernel, Trajectory};
use crate::general::{self, Model, MAX_SYNAPSES};
use crate::job::coopt::{known_dtw, CooptResult, CooptTracePoint, DtwPoint, Variant};
use crate::optim::{BorgOptions, BorgRun, Budget, SearchSpace};
use crate::rng::Rng;
use crate::sim::{Design, Outcome, SimParams, Stop, Vec2, SENSOR_LIMIT, WEIGHT_LIMIT};

/// What a general co-optimization job computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralCooptSpec {
    /// Body plan and world.
    pub model: Model,
    /// Which variant runs, as for the paper's model.
    pub variant: Variant,
    /// The fixed body of the `baseline` variant, one offset `[x, y]` per sensor.
    pub baseline: Vec<[f64; 2]>,
    /// Borg's options; the paper's budget is 500 evaluations.
    pub borg: BorgOptions,
    /// Simulation parameters.
    pub params: SimParams,
    /// Compute the DTW progression (model.md §6).
    pub dtw: bool,
    /// Use every `dtw_stride`-th kept state in the DTW signals.
    pub dtw_stride: usize,
}

impl GeneralCooptSpec {
    /// The paper's protocol for a variant under `model`: 500 evaluations, DTW over every
    /// kept state; the baseline body the paper's for two sensors (else it must be set).
    pub fn new(model: Model, variant: Variant) -> Self {
        let b = Design::baseline();
        let baseline = if model.sensors == 2 {
            vec![[b.l1.x, b.l1.y], [b.l2.x, b.l2.y]]
        } else {
            Vec::new()
        };
        Self {
            model,
            variant,
            baseline,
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
        self.model.validate()?;
        self.params.validate()?;
        self.borg.budget.normalised().validate()?;
        if self.dtw_stride == 0 {
            return Err(SpecError::Invalid {
                name: "dtw_stride".into(),
                reason: "must be at least 1".into(),
            });
        }
        if (self.dtw || self.variant == Variant::CooptHomeostasis) && self.model.environments() < 2
        {
            return Err(SpecError::Invalid {
                name: "dtw".into(),
                reason:
                    "the homeostasis score compares pairs of environments: it needs at least two"
                        .into(),
            });
        }
        if self.variant == Variant::Baseline {
            let body: Vec<Vec2> = self
                .baseline
                .iter()
                .map(|&[x, y]| Vec2::new(x, y))
                .collect();
            self.model
                .check_design(&body)
                .map_err(|e| SpecError::Invalid {
                    name: "baseline".into(),
                    reason: format!("the baseline body: {e}"),
                })?;
        }
        self.borg.validate()?;
        crate::job::work::check_borg(
            &self.borg,
            self.model.environments(),
            self.model.sensors,
            &self.params,
            self.dtw_stride,
            self.variant == Variant::CooptHomeostasis,
            self.dtw,
        )
    }

    /// The search space of the genome.
    pub fn space(&self) -> Result<SearchSpace, SpecError> {
        let s = (-SENSOR_LIMIT, SENSOR_LIMIT);
        let w = (-WEIGHT_LIMIT, WEIGHT_LIMIT);
        let body = if self.variant == Variant::Baseline {
            0
        } else {
            2 * self.model.sensors
        };
        let ranges: Vec<(f64, f64)> = std::iter::repeat_n(s, body)
            .chain(std::iter::repeat_n(w, self.model.weights()))
            .collect();
        SearchSpace::new(&ranges)
    }

    /// The body and weights a genome stands for.
    pub fn decode(&self, g: &[f64]) -> (Vec<Vec2>, Vec<f64>) {
        if self.variant == Variant::Baseline {
            (
                self.baseline
                    .iter()
                    .map(|&[x, y]| Vec2::new(x, y))
                    .collect(),
                g.to_vec(),
            )
        } else {
            let n = self.model.sensors;
            (
                (0..n).map(|i| Vec2::new(g[2 * i], g[2 * i + 1])).collect(),
                g[2 * n..].to_vec(),
            )
        }
    }

    /// Borg's objectives: the `K` scores, and the homeostasis score for `coopt_homeostasis`.
    pub fn objectives(&self) -> usize {
        self.model.environments() + usize::from(self.variant == Variant::CooptHomeostasis)
    }
}

/// Scores one candidate in every environment (`Stop::Exact`, one kernel batch of `K` lanes).
fn score(model: &Model, sensors: &[Vec2], w: &[f64], params: &SimParams) -> Vec<Outcome> {
    let mut weights = [0.0; MAX_SYNAPSES];
    weights[..w.len()].copy_from_slice(w);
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

/// A general co-optimization job in progress; serialisable after any step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralCooptJob {
    spec: GeneralCooptSpec,
    run: BorgRun,
    evaluations: u64,
    evals_to_success: Option<u64>,
    trace: Vec<CooptTracePoint>,
    bests: Vec<(u64, Vec<f64>)>,
    dtw: Vec<DtwPoint>,
}

impl GeneralCooptJob {
    /// Sets the job up.
    pub fn new(spec: GeneralCooptSpec, rng: Rng) -> Result<Self, SpecError> {
        spec.validate()?;
        let run = BorgRun::new(spec.space()?, spec.objectives(), spec.borg.clone(), rng)?;
        Ok(Self {
            spec,
            run,
            evaluations: 0,
            evals_to_success: None,
            trace: Vec::new(),
            bests: Vec::new(),
            dtw: Vec::new(),
        })
    }

    /// Runs one step: a Borg step with its trace row while the run lasts, then one DTW
    /// score per step. Returns true once finished.
    pub fn step(&mut self) -> bool {
        let spec = &self.spec;
        if self.run.stopped().is_some() {
            if let Some((evaluation, g)) = self.pending_dtw() {
                let score = known_dtw(&self.dtw, &g).unwrap_or_else(|| {
                    let (body, w) = spec.decode(&g);
                    general::design_dtw(&spec.model, &body, &w, &spec.params, spec.dtw_stride)
                });
                self.dtw.push(DtwPoint {
                    evaluation,
                    genome: g,
                    score,
                });
            }
            return self.is_done();
        }
        let homeostasis = spec.variant == Variant::CooptHomeostasis;
        let k = spec.model.environments();
        let evaluations = &mut self.evaluations;
        let evals_to_success = &mut self.evals_to_success;
        let mut f = |g: &[f64]| {
            let (body, w) = spec.decode(g);
            let outcomes = score(&spec.model, &body, &w, &spec.params);
            *evaluations += 1;
            if outcomes.iter().all(|o| o.success) && evals_to_success.is_none() {
                *evals_to_success = Some(*evaluations);
            }
            let mut objectives: Vec<f64> = outcomes.iter().map(|o| o.min_distance).collect();
            if homeostasis {
                objectives.push(general::design_dtw(
                    &spec.model,
                    &body,
                    &w,
                    &spec.params,
                    spec.dtw_stride,
                ));
            }
            objectives
        };
        self.run.step(&mut f);
        if let Some((genome, fit)) = self.run.best() {
            self.trace.push(CooptTracePoint::of(
                self.run.evaluations(),
                &fit.orig,
                k,
                spec.params.success_radius,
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

    /// The spec this run was started from (a checkpoint must match it to resume).
    pub fn spec(&self) -> &GeneralCooptSpec {
        &self.spec
    }

    /// The result, once finished.
    pub fn result(&self) -> Option<CooptResult> {
        if !self.is_done() {
            return None;
        }
        let stop_reason = self.run.stopped()?;
        let (genome, fit) = self.run.best()?;
        Some(CooptResult {
            evaluations: self.run.evaluations(),
            evals_to_success: self.evals_to_success,
            censored: self.evals_to_success.is_none(),
            best_genome: genome.to_vec(),
            best_objectives: fit.orig.clone(),
            trace: self.trace.clone(),
            dtw: self.dtw.clone(),
            dtw_stride: self.spec.dtw_stride,
            steps: self.run.steps(),
            stop_reason,
            censored_as: self.spec.borg.budget.cap(),
        })
    }
}

/// The result of a general co-optimization job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralCooptOutput {
    /// The variant that ran.
    pub variant: Variant,
    /// The run's seed.
    pub seed: u64,
    /// Body plan and world.
    pub model: Model,
    /// The run (genomes: `2N` body coordinates, then `W` weights; the weights only for
    /// `baseline`).
    pub result: CooptResult,
}
