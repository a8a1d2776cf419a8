//! The training claims: for each of the reference's four methods, evaluations to success
//! fall as `M_L` and as `M_CI` rise — judged on reference-protocol runs only, over the
//! designs the reference's analysis kept, with the paper's statistic beside the correct.

use std::collections::BTreeMap;

use goodbody_common::job::training::REFERENCE_EVALS;
use goodbody_common::job::TrainingOutput;
use goodbody_common::stats;

use super::{
    at_paper_grid, correlation_claim, names, Claim, Inputs, Verdict, PAPER_DESIGNS, PAPER_METHODS,
    PAPER_SEEDS,
};

/// A run of the reference protocol at its budget (500 evaluations, a run without success
/// counted as 500).
fn reference_run(t: &TrainingOutput) -> bool {
    t.result.censored_as == Some(REFERENCE_EVALS)
}

/// Adds the training claims.
pub(super) fn claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = format!(
        "{} (metrics from {})",
        names(i.campaigns, "training"),
        names(i.campaigns, "sweep")
    );
    // Per-design metrics of the paper's grid, by sensor offsets.
    let key = |l1: goodbody_common::sim::Vec2, l2: goodbody_common::sim::Vec2| {
        [l1.x, l1.y, l2.x, l2.y].map(f64::to_bits)
    };
    let metrics: BTreeMap<[u64; 4], (f64, f64)> = i
        .sweeps
        .iter()
        .filter(|s| at_paper_grid(s))
        .map(|s| (key(s.l1, s.l2), (s.m_l, s.m_ci)))
        .collect();
    for method in PAPER_METHODS {
        let all: Vec<&TrainingOutput> = i.trainings.iter().filter(|t| t.method == method).collect();
        let runs: Vec<&TrainingOutput> = all.iter().copied().filter(|t| reference_run(t)).collect();
        let mut per_design: BTreeMap<[u64; 4], Vec<f64>> = BTreeMap::new();
        for t in &runs {
            per_design
                .entry(key(t.l1, t.l2))
                .or_default()
                .push(t.result.evals_or_cap());
        }
        // The designs the reference's analysis kept: M_L > 0 and M_CI > 0.
        let (mut ml, mut mci, mut ev) = (Vec::new(), Vec::new(), Vec::new());
        for (k, e) in &per_design {
            if let Some(&(l, c)) = metrics.get(k) {
                if l > 0.0 && c > 0.0 {
                    ml.push(l);
                    mci.push(c);
                    ev.push(e.iter().sum::<f64>() / e.len() as f64);
                }
            }
        }
        let never = runs.iter().filter(|t| t.result.censored).count();
        let complete = runs.len() >= PAPER_DESIGNS * PAPER_SEEDS;
        let sample = format!(
            "{} reference-protocol runs on {} designs ({} kept: M_L > 0 and M_CI > 0); {} of them ({:.1}%) never succeed; the paper: {PAPER_DESIGNS} designs × {PAPER_SEEDS} seeds",
            runs.len(),
            per_design.len(),
            ev.len(),
            never,
            if runs.is_empty() { 0.0 } else { 100.0 * never as f64 / runs.len() as f64 }
        );
        for (metric, x) in [("M_L", &ml), ("M_CI", &mci)] {
            let (verdict, ours) = if !runs.is_empty() && metrics.is_empty() {
                (
                    Verdict::NotRun,
                    "no sweep at the paper's grid to give the designs' metrics".to_string(),
                )
            } else if runs.is_empty() {
                (
                    Verdict::NotRun,
                    if all.is_empty() {
                        "no training runs".to_string()
                    } else {
                        format!("{} runs, none at the reference protocol", all.len())
                    },
                )
            } else {
                correlation_claim(
                    stats::pearson(x, &ev).as_ref(),
                    stats::spearman(x, &ev).as_ref(),
                    false,
                    if complete { ev.len() } else { usize::MAX },
                )
            };
            claims.push(Claim {
                id: format!(
                    "training.{}.{}",
                    method.name(),
                    metric.to_lowercase().replace('_', "")
                ),
                claim: format!("{}: evaluations to success fall as {metric} rises", method.name()),
                paper: "negative, p < 0.001".into(),
                ours,
                campaign: campaign.clone(),
                sample: sample.clone(),
                verdict,
                note: "per design, the mean over its runs of evaluations to success (the first step whose best candidate solves all four, else 500); the cap at 500 and the selection of designs shape this statistic, hence the rank correlation beside it".into(),
            });
        }
    }
}
