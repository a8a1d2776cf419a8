//! The numbers of the report, computed from stored results alone (so they can be
//! recomputed from an export): sweep metrics and their correlation, training sample
//! efficiency against the metrics, co-optimization against the fixed baseline, and
//! the homeostasis (DTW) trend.
//!
//! They live in `common`, as pure computation over the jobs' outputs, because two
//! edges draw them: the report's files (coordctl) and the dashboard's live figures
//! (the coordinator), which must not depend on each other.

use std::collections::BTreeMap;

use crate::job::{CooptOutput, SweepOutput};
use crate::sim::Vec2;
use crate::stats::{self, Correlation, MannWhitney, MeanCi};
use crate::sweep;
use serde::Serialize;

/// One design of the sweep, as the report shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignSummary {
    /// Design index.
    pub design: usize,
    /// Sensor 1 offset.
    #[serde(with = "crate::sim::pair")]
    pub l1: Vec2,
    /// Sensor 2 offset.
    #[serde(with = "crate::sim::pair")]
    pub l2: Vec2,
    /// `g_0..g_4`.
    pub g: [u64; 5],
    /// Learnability.
    pub m_l: f64,
    /// Resistance to catastrophic interference.
    pub m_ci: f64,
    /// Weight grid size.
    pub weight_points: usize,
    /// Overlap matrix (row `w1`, column `w2`).
    #[serde(skip)]
    pub overlap: Vec<u8>,
    /// Simulation parameters of the sweep.
    #[serde(skip)]
    pub params: crate::sim::SimParams,
}

/// The sweep section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepReport {
    /// Designs with results (swept or derived by symmetry).
    pub designs: usize,
    /// Of those, the designs derived from a symmetric design's sweep.
    pub derived_by_symmetry: usize,
    /// The baseline body (sensors at the two front corners), when swept.
    pub baseline: Option<DesignSummary>,
    /// The design with the highest `M_L` (lowest index on ties).
    pub best_ml: DesignSummary,
    /// The design with the highest `M_CI` (lowest index on ties).
    pub best_mci: DesignSummary,
    /// Pearson correlation of `M_L` and `M_CI` over all designs.
    pub corr_ml_mci: Option<Correlation>,
    /// `(M_L, M_CI)` of every design, for the scatter.
    #[serde(skip)]
    pub points: Vec<(f64, f64)>,
}

/// One optimizer's training section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodReport {
    /// Training runs.
    pub runs: usize,
    /// Runs that never solved all four environments.
    pub censored: usize,
    /// Designs with runs and sweep metrics.
    pub designs: usize,
    /// Mean over all runs of evaluations to success (censored runs at their evaluations).
    pub mean_evals_to_success: f64,
    /// Correlation of `M_L` with the per-design mean evaluations to success.
    pub ml: Option<Correlation>,
    /// Correlation of `M_CI` with the per-design mean evaluations to success.
    pub mci: Option<Correlation>,
    /// `(M_L, M_CI, mean evaluations)` per design, for the scatters.
    #[serde(skip)]
    pub points: Vec<(f64, f64, f64)>,
}

/// A mean curve with its 95% band over runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Curve {
    /// Evaluation counts.
    pub evaluations: Vec<u64>,
    /// Mean and interval at each count.
    pub values: Vec<MeanCi>,
}

/// One co-optimization variant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantReport {
    /// Runs of the variant that finished.
    pub runs: usize,
    /// Runs that solved all four environments.
    pub successes: usize,
    /// Evaluations to success (censored runs at their evaluations), mean with 95% CI.
    pub evals_to_success: Option<MeanCi>,
    /// Mean environments solved by the best candidate against evaluations.
    #[serde(skip)]
    pub solved: Curve,
    /// Mean DTW homeostasis score against evaluations.
    #[serde(skip)]
    pub dtw: Curve,
}

/// How the DTW score moved over a variant's runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DtwTrend {
    /// Mean score at the first evaluation count with data.
    pub first: f64,
    /// Mean score at the last.
    pub last: f64,
    /// Runs whose last score is below their first (a paired comparison per run; no
    /// test is made over the points of the averaged curve, which are not independent).
    pub runs_falling: u64,
    /// Runs whose last score is above their first.
    pub runs_rising: u64,
    /// The exact two-sided sign test of falls against rises over runs.
    pub sign_test_p: Option<f64>,
}

/// The co-optimization section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CooptReport {
    /// Per variant (`coopt`, `baseline`).
    pub variants: BTreeMap<String, VariantReport>,
    /// Two-sided Mann–Whitney U test of evaluations to success, coopt against baseline.
    pub mannwhitney: Option<MannWhitney>,
    /// The same test for `coopt_homeostasis` against each of the others, keyed
    /// `"coopt_homeostasis vs coopt"` and `"coopt_homeostasis vs baseline"` (when both
    /// sides have runs).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub homeostasis_tests: BTreeMap<String, MannWhitney>,
    /// The DTW trend of each variant.
    pub dtw_trend: BTreeMap<String, DtwTrend>,
}

/// A correlation as figures title it: `r = 0.412, p = 3.10e-5, n = 81`, or why there is
/// none.
pub fn correlation_text(c: Option<&Correlation>) -> String {
    match c {
        Some(c) => format!("r = {:.3}, p = {:.2e}, n = {}", c.r, c.p, c.n),
        None => "r undefined (too few or constant values)".into(),
    }
}

/// A design's exact key: the bits of its two sensor positions.
pub fn key(l1: Vec2, l2: Vec2) -> [u64; 4] {
    [
        l1.x.to_bits(),
        l1.y.to_bits(),
        l2.x.to_bits(),
        l2.y.to_bits(),
    ]
}

pub fn summary(s: &SweepOutput) -> DesignSummary {
    DesignSummary {
        design: s.design,
        l1: s.l1,
        l2: s.l2,
        g: s.g,
        m_l: s.m_l,
        m_ci: s.m_ci,
        weight_points: s.weight_points,
        overlap: sweep::unpack_overlap(&s.overlap_packed, s.weight_points * s.weight_points)
            .unwrap_or_default(),
        params: s.params,
    }
}

/// The design with the highest `f` (the lowest index on ties); `None` without designs.
pub fn best_by<'a>(
    sweeps: impl IntoIterator<Item = &'a SweepOutput>,
    f: impl Fn(&SweepOutput) -> f64,
) -> Option<&'a SweepOutput> {
    let mut best: Option<&SweepOutput> = None;
    for s in sweeps {
        if best.is_none_or(|b| f(s) > f(b) || (f(s) == f(b) && s.design < b.design)) {
            best = Some(s);
        }
    }
    best
}

/// One method's training section from its runs — each `(design, evaluations to success
/// or at the budget, censored)` — and the sweep's `(M_L, M_CI)` by design: the per-design
/// mean over seeds correlated with each metric over the designs that have both.
pub fn method_report<K: Ord + Clone>(
    runs: &[(K, f64, bool)],
    metrics: &BTreeMap<K, (f64, f64)>,
) -> MethodReport {
    let mut per_design: BTreeMap<K, Vec<f64>> = BTreeMap::new();
    for (k, evals, _) in runs {
        per_design.entry(k.clone()).or_default().push(*evals);
    }
    let points: Vec<(f64, f64, f64)> = per_design
        .iter()
        .filter_map(|(k, v)| {
            metrics
                .get(k)
                .map(|(ml, mci)| (*ml, *mci, v.iter().sum::<f64>() / v.len() as f64))
        })
        .collect();
    let ml: Vec<f64> = points.iter().map(|p| p.0).collect();
    let mci: Vec<f64> = points.iter().map(|p| p.1).collect();
    let ev: Vec<f64> = points.iter().map(|p| p.2).collect();
    MethodReport {
        runs: runs.len(),
        censored: runs.iter().filter(|r| r.2).count(),
        designs: points.len(),
        mean_evals_to_success: runs.iter().map(|r| r.1).sum::<f64>() / runs.len() as f64,
        ml: stats::pearson(&ml, &ev),
        mci: stats::pearson(&mci, &ev),
        points,
    }
}

fn step_value(points: &[(u64, f64)], e: u64) -> Option<f64> {
    points
        .iter()
        .take_while(|(x, _)| *x <= e)
        .last()
        .map(|(_, v)| *v)
}

fn curve(runs: &[Vec<(u64, f64)>], step: u64) -> Curve {
    let start = runs
        .iter()
        .filter_map(|r| r.first().map(|p| p.0))
        .max()
        .unwrap_or(0);
    let end = runs
        .iter()
        .filter_map(|r| r.last().map(|p| p.0))
        .max()
        .unwrap_or(0);
    let mut evaluations = Vec::new();
    let mut values = Vec::new();
    if runs.is_empty() || start > end {
        return Curve {
            evaluations,
            values,
        };
    }
    let mut e = start;
    loop {
        let at: Vec<f64> = runs.iter().filter_map(|r| step_value(r, e)).collect();
        if let Some(m) = stats::mean_ci95(&at) {
            evaluations.push(e);
            values.push(m);
        }
        if e >= end {
            break;
        }
        e = (e + step).min(end);
    }
    Curve {
        evaluations,
        values,
    }
}

/// The co-optimization section of runs in `k` environments. Evaluations to success are
/// the reference's (model.md §5): the first step whose best candidate solves all `k`,
/// else the budget.
pub fn coopt_report(runs: &[CooptOutput], k: usize) -> CooptReport {
    let mut variants = BTreeMap::new();
    let mut dtw_trend = BTreeMap::new();
    let mut samples: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for variant in crate::job::coopt::Variant::ALL.map(|v| v.name()) {
        let mine: Vec<&CooptOutput> = runs
            .iter()
            .filter(|c| c.variant.name() == variant)
            .collect();
        if mine.is_empty() {
            continue;
        }
        let evals: Vec<f64> = mine.iter().map(|c| c.result.evals_or_cap(k)).collect();
        let solved: Vec<Vec<(u64, f64)>> = mine
            .iter()
            .map(|c| {
                c.result
                    .trace
                    .iter()
                    .map(|t| (t.evaluation, t.solved as f64))
                    .collect()
            })
            .collect();
        // Each run's DTW score holds from one best candidate to the next, up to its last evaluation.
        let dtw: Vec<Vec<(u64, f64)>> = mine
            .iter()
            .map(|c| {
                let mut v: Vec<(u64, f64)> = c
                    .result
                    .dtw
                    .iter()
                    .map(|d| (d.evaluation, d.score))
                    .collect();
                if let Some(&(e, score)) = v.last() {
                    if e < c.result.evaluations {
                        v.push((c.result.evaluations, score));
                    }
                }
                v
            })
            .filter(|v| !v.is_empty())
            .collect();
        let dtw_curve = curve(&dtw, 5);
        if let (Some(first), Some(last)) = (dtw_curve.values.first(), dtw_curve.values.last()) {
            let ends: Vec<(f64, f64)> = mine
                .iter()
                .filter(|c| c.result.dtw.len() >= 2)
                .map(|c| {
                    (
                        c.result.dtw[0].score,
                        c.result.dtw[c.result.dtw.len() - 1].score,
                    )
                })
                .collect();
            let down = ends.iter().filter(|(a, b)| b < a).count() as u64;
            let up = ends.iter().filter(|(a, b)| b > a).count() as u64;
            dtw_trend.insert(
                variant.to_string(),
                DtwTrend {
                    first: first.mean,
                    last: last.mean,
                    runs_falling: down,
                    runs_rising: up,
                    sign_test_p: stats::sign_test(down, up),
                },
            );
        }
        variants.insert(
            variant.to_string(),
            VariantReport {
                runs: mine.len(),
                successes: mine
                    .iter()
                    .filter(|c| c.result.best_candidate_success(k).is_some())
                    .count(),
                evals_to_success: stats::mean_ci95(&evals),
                solved: curve(&solved, 5),
                dtw: dtw_curve,
            },
        );
        samples.insert(variant.to_string(), evals);
    }
    let test = |a: &str, b: &str| match (samples.get(a), samples.get(b)) {
        (Some(a), Some(b)) => stats::mann_whitney(a, b),
        _ => None,
    };
    let mannwhitney = test("coopt", "baseline");
    let homeostasis_tests = ["coopt", "baseline"]
        .iter()
        .filter_map(|other| {
            Some((
                format!("coopt_homeostasis vs {other}"),
                test("coopt_homeostasis", other)?,
            ))
        })
        .collect();
    CooptReport {
        variants,
        mannwhitney,
        homeostasis_tests,
        dtw_trend,
    }
}

/// `p = 1.924e-5` as text; a p-value too small for a double (it underflows to 0) reads
/// `p < 1e-300`.
pub fn p_value(p: f64) -> String {
    if p == 0.0 {
        "p < 1e-300".into()
    } else {
        format!("p = {p:.3e}")
    }
}
