//! Test-only results for `coordctl bench --campaign`: every job of a real campaign (the
//! paper's 134,601) completed at once with a result of the right shape, so that the
//! bookkeeping at that size — the store, `coordctl status`, the dashboard, the export —
//! can be measured without 500,000 CPU-hours. The numbers are made up from each job's
//! identity and are never science: no command but the bench writes them.
//!
//! Training jobs get a `TrainingOutput` as the export reads it (a budget's evaluations, a
//! success or a censored run, a trace of a dozen improvements); sweep jobs an overlap
//! matrix of made-up entries of the real size, from which `g`, `M_L`, `M_CI` and the
//! packed matrix are computed as a real sweep's are, with the symmetric designs the job
//! delivers; co-optimization jobs a run of a budget's evaluations with a trace and
//! homeostasis scores.

use std::hash::{DefaultHasher, Hash, Hasher};

use goodbody_common::job::coopt::{CooptResult, CooptTracePoint, DtwPoint};
use goodbody_common::job::training::{TrainingResult, TrainingTracePoint};
use goodbody_common::job::{
    CooptOutput, JobOutput, JobSpec, SweepOutput, SymmetricDesign, TrainingOutput,
};
use goodbody_common::optim::StopReason;
use goodbody_common::sweep::DesignSweep;

/// Improvements in a made-up trace (real runs of the quick campaign record 5–30).
const TRACE_POINTS: u64 = 12;

/// A made-up number stream from a job's identity (SplitMix64).
struct Made(u64);

impl Made {
    fn of(identity: &str) -> Made {
        let mut h = DefaultHasher::new();
        identity.hash(&mut h);
        Made(h.finish())
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The test-only result of the job whose spec is `spec_json`: the JSON a worker sends
/// and its blob (a sweep's packed overlap matrix).
pub fn result(identity: &str, spec_json: &str) -> anyhow::Result<(String, Vec<u8>)> {
    let spec: JobSpec = serde_json::from_str(spec_json)?;
    let partners = spec.sweep_partners();
    let mut m = Made::of(identity);
    let output = match spec {
        JobSpec::Training {
            design_index,
            seed,
            spec,
            ..
        } => {
            let evaluations = 200 + m.next() % 9_800;
            let success = !m.next().is_multiple_of(4);
            let best_loss = m.unit() * 2.0;
            let trace = (1..=TRACE_POINTS)
                .map(|k| TrainingTracePoint {
                    evaluation: evaluations * k / TRACE_POINTS,
                    best_loss: best_loss * (1.0 + (TRACE_POINTS - k) as f64),
                    solved: (k * 4 / TRACE_POINTS) as u8,
                })
                .collect();
            JobOutput::Training(TrainingOutput {
                design: design_index,
                l1: spec.design.l1,
                l2: spec.design.l2,
                method: spec.method,
                seed,
                result: TrainingResult {
                    evaluations,
                    evals_to_success: success.then_some(evaluations / 2),
                    censored: !success,
                    best_loss,
                    best_weights: [m.unit() * 2.0 - 1.0, m.unit() * 2.0 - 1.0],
                    trace,
                    steps: evaluations / 4,
                    stop_reason: StopReason::MaxSteps,
                    first_candidate_success: None,
                    censored_as: None,
                    best_log: Vec::new(),
                },
            })
        }
        JobSpec::Sweep {
            design,
            grid,
            params,
            ..
        } => {
            let n = grid.weight_points;
            let overlap: Vec<u8> = (0..n * n).map(|_| (m.next() % 5) as u8).collect();
            let swept = DesignSweep::from_overlap(n, overlap, 0);
            let mut out = SweepOutput::new(design, &grid.design(design)?, &grid, &params, &swept);
            out.symmetric = partners
                .iter()
                .filter_map(|&(symmetry, d)| {
                    Some(SymmetricDesign::new(symmetry, d, &grid.design(d).ok()?))
                })
                .collect();
            JobOutput::Sweep(out)
        }
        JobSpec::GeneralTraining { .. } | JobSpec::GeneralCoopt { .. } => {
            anyhow::bail!("the bookkeeping bench makes up training and co-optimization results for the paper's model only")
        }
        JobSpec::GeneralSweep(spec) => {
            // Made-up overlap entries 0..K, through the job's own output.
            let k = spec.model.environments() as u64 + 1;
            let mut state = goodbody_common::job::GeneralSweepState::start(&spec)?;
            let overlap: Vec<u8> = (0..spec.policies).map(|_| (m.next() % k) as u8).collect();
            state.set_overlap_for_tests(overlap);
            JobOutput::GeneralSweep(state.output())
        }
        JobSpec::Coopt { seed, spec, .. } => {
            let evaluations = spec.borg.budget.max_evals.max(1);
            let stride = spec.dtw_stride.max(1);
            let genome = |m: &mut Made| (0..6).map(|_| m.unit() * 2.0 - 1.0).collect::<Vec<f64>>();
            let trace = (1..=TRACE_POINTS)
                .map(|k| {
                    let best = m.unit();
                    CooptTracePoint {
                        evaluation: evaluations * k / TRACE_POINTS,
                        mean: best + 0.5,
                        best,
                        worst: best + 1.0,
                        solved: (k * 4 / TRACE_POINTS) as u8,
                    }
                })
                .collect();
            let dtw = (1..=evaluations / stride as u64)
                .map(|k| DtwPoint {
                    evaluation: k * stride as u64,
                    genome: genome(&mut m),
                    score: m.unit(),
                })
                .collect();
            JobOutput::Coopt(CooptOutput {
                variant: spec.variant,
                seed,
                result: CooptResult {
                    evaluations,
                    evals_to_success: None,
                    censored: true,
                    best_genome: genome(&mut m),
                    best_objectives: vec![m.unit(), m.unit()],
                    trace,
                    dtw,
                    dtw_stride: stride,
                    steps: evaluations,
                    stop_reason: StopReason::MaxEvaluations,
                    censored_as: None,
                },
                final_body: None,
            })
        }
        JobSpec::Noop { .. } => JobOutput::Noop,
    };
    let blob = output.blob();
    Ok((serde_json::to_string(&output)?, blob))
}
