//! The co-optimization claims: co-optimization needs fewer evaluations than the fixed
//! baseline, the baseline never solves all four, and the DTW homeostasis score falls —
//! tested per run, for both variants, and between them (does the body cause the fall?).

use goodbody_common::job::CooptOutput;
use goodbody_common::stats;

use super::{directional, names, Claim, Inputs, Verdict, PAPER_COOPT_RUNS};

/// Each run's (first, last) DTW score at full resolution (runs whose best candidate never
/// changed have one score and are left out).
fn dtw_ends(runs: &[&CooptOutput]) -> Vec<(f64, f64)> {
    runs.iter()
        .filter(|c| c.result.dtw_stride == 1 && c.result.dtw.len() >= 2)
        .map(|c| {
            let d = &c.result.dtw;
            (d[0].score, d[d.len() - 1].score)
        })
        .collect()
}

/// The sign test of falls over runs: (falls, rises, p).
fn falls(ends: &[(f64, f64)]) -> (u64, u64, f64) {
    let down = ends.iter().filter(|(a, b)| b < a).count() as u64;
    let up = ends.iter().filter(|(a, b)| b > a).count() as u64;
    (down, up, stats::sign_test(down, up).unwrap_or(1.0))
}

/// Adds the co-optimization claims.
pub(super) fn claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = names(i.campaigns, "coopt");
    // A variant's runs count when none was censored before 500 evaluations (a run that
    // succeeds early looks the same under any larger budget; only the censored runs tell
    // the budget).
    let runs = |variant: &str| -> Vec<&CooptOutput> {
        let all: Vec<&CooptOutput> = i
            .coopts
            .iter()
            .filter(|c| c.variant.name() == variant)
            .collect();
        let at_budget = all
            .iter()
            .all(|c| c.result.best_candidate_success(4).is_some() || c.result.evaluations >= 500);
        if at_budget {
            all
        } else {
            Vec::new()
        }
    };
    let (co, base) = (runs("coopt"), runs("baseline"));
    let n = co.len().min(base.len());
    let sample = format!(
        "{} co-optimization and {} fixed-baseline runs of 500 evaluations (the paper: {PAPER_COOPT_RUNS} each)",
        co.len(),
        base.len()
    );
    let evals =
        |v: &[&CooptOutput]| -> Vec<f64> { v.iter().map(|c| c.result.evals_or_cap(4)).collect() };
    let (verdict, ours) = match stats::mann_whitney(&evals(&co), &evals(&base)) {
        _ if co.is_empty() || base.is_empty() => {
            (Verdict::NotRun, "needs runs of both variants".to_string())
        }
        None => (Verdict::Underpowered, "no test".into()),
        Some(m) => {
            let (a, b) = (evals(&co), evals(&base));
            let d = stats::mean_difference_ci95(&a, &b);
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let effect = d
                .map(|d| {
                    format!(
                        "; difference {:.1} [{:.1}, {:.1}]",
                        d.difference, d.lo, d.hi
                    )
                })
                .unwrap_or_default();
            (
                directional(mean(&a) < mean(&b), m.p, n, PAPER_COOPT_RUNS),
                format!(
                    "mean evaluations to success {:.1} against {:.1}{effect}; Mann–Whitney U = {}, {}",
                    mean(&a),
                    mean(&b),
                    m.u,
                    goodbody_common::analysis::p_value(m.p)
                ),
            )
        }
    };
    claims.push(Claim {
        id: "coopt.better_than_baseline".into(),
        claim: "co-optimizing body and policy needs fewer evaluations than training a policy for the fixed baseline body".into(),
        paper: "co-optimization better, p < 0.001 (Mann–Whitney)".into(),
        ours,
        campaign: campaign.clone(),
        sample: sample.clone(),
        verdict,
        note: "evaluations to success: the first step whose best candidate solves all four, else 500 (never below the initial population's 50)".into(),
    });

    // The fixed baseline never solves all four environments.
    let solved = base
        .iter()
        .filter(|c| c.result.best_candidate_success(4).is_some())
        .count();
    let verdict = if base.is_empty() {
        Verdict::NotRun
    } else if solved > 0 {
        Verdict::Differs
    } else if base.len() < PAPER_COOPT_RUNS {
        Verdict::Underpowered
    } else {
        Verdict::Reproduced
    };
    claims.push(Claim {
        id: "coopt.baseline_never_solves".into(),
        claim: "the fixed baseline never becomes competent in all four environments".into(),
        paper: "never (0 of 30, the paper's prose)".into(),
        ours: if base.is_empty() {
            "no baseline runs".into()
        } else {
            format!("a best candidate solves all four in {solved} of {} runs", base.len())
        },
        campaign: campaign.clone(),
        sample: sample.clone(),
        verdict,
        note: "the reference's own published traces of this experiment (borg_moea_fixed/seed-N.csv) are reported (issue 27) to show the fixed baseline solving all four in 26 of 30 runs; `coordctl compare-reference` recomputes that from a copy of them".into(),
    });

    // The DTW homeostasis score falls: per run, paired (last against first), for both
    // variants; and co-optimization's falls against the control's.
    let (ends_co, ends_base) = (dtw_ends(&co), dtw_ends(&base));
    let (verdict, ours, note) = if ends_co.is_empty() {
        (
            Verdict::NotRun,
            "no co-optimization runs with a full-resolution DTW progression".to_string(),
            String::new(),
        )
    } else {
        let (down, up, p) = falls(&ends_co);
        let v = directional(down > up, p, ends_co.len(), PAPER_COOPT_RUNS);
        let control = if ends_base.is_empty() {
            "no control runs with a DTW progression".to_string()
        } else {
            let (bd, bu, bp) = falls(&ends_base);
            let fall = |e: &[(f64, f64)]| -> Vec<f64> { e.iter().map(|(a, b)| a - b).collect() };
            let between = stats::mann_whitney(&fall(&ends_co), &fall(&ends_base))
                .map(|m| {
                    format!(
                        "; co-optimization's falls against the control's: Mann–Whitney {}",
                        goodbody_common::analysis::p_value(m.p)
                    )
                })
                .unwrap_or_default();
            format!("the fixed-body control falls in {bd} of {} runs (rises in {bu}; sign test p = {bp:.2e}){between}", ends_base.len())
        };
        (
            v,
            format!(
                "last score below the first in {down} of {} co-optimization runs (above in {up}); sign test p = {p:.2e}",
                ends_co.len()
            ),
            format!("{control}. If the control falls as co-optimization does, the fall follows the policy's improvement, not the body's. Runs whose best design never changed have one score and are left out; the paper shows the mean curve and gives no test"),
        )
    };
    claims.push(Claim {
        id: "coopt.dtw_falls".into(),
        claim: "the DTW homeostasis score of the best design falls as co-optimization progresses"
            .into(),
        paper: "falls".into(),
        ours,
        campaign,
        sample: format!(
            "{} co-optimization and {} control runs at full DTW resolution",
            ends_co.len(),
            ends_base.len()
        ),
        verdict,
        note,
    });
}
