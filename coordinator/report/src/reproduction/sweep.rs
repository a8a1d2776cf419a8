//! The sweep's claims: the baseline's counts, the best designs (values, orbits), the
//! designs that score nothing, how rare good designs are, where the mirror-symmetric
//! designs rank, and the correlation of the two metrics.

use goodbody_common::job::SweepOutput;
use goodbody_common::sim::Vec2;
use goodbody_common::stats;
use goodbody_common::sweep::{Grid, Symmetry};

use super::{
    at_paper_grid, correlation_claim, names, on_the_whole_sweep, reader, symmetric, Claim, Inputs,
    Verdict, PAPER_BASELINE_G, PAPER_BEST_MCI, PAPER_BEST_ML, PAPER_DESIGNS, PAPER_POLICIES,
    REFERENCE_DESIGN_79, ULP_SENSITIVITY_POLICIES,
};

/// The orbit of a design of the paper's grid under both symmetries, as its smallest index.
fn orbit_of(design: usize) -> usize {
    Grid::paper()
        .orbit(design, &Symmetry::group(true, true))
        .into_iter()
        .map(|(_, m)| m)
        .chain([design])
        .min()
        .unwrap_or(design)
}

/// Adds the sweep's claims.
pub(super) fn claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = names(i.campaigns, "sweep");
    let paper: Vec<&SweepOutput> = i.sweeps.iter().filter(|s| at_paper_grid(s)).collect();
    let complete = paper.len() >= PAPER_DESIGNS;
    let sample = format!(
        "{} of {PAPER_DESIGNS} designs at the paper's grid ({} designs in all)",
        paper.len(),
        i.sweeps.len()
    );
    let push = |claims: &mut Vec<Claim>,
                id: &str,
                claim: &str,
                paper_text: String,
                (ours, verdict, note): (String, Verdict, String)| {
        claims.push(Claim {
            id: id.into(),
            claim: claim.into(),
            paper: paper_text,
            ours,
            campaign: campaign.clone(),
            sample: sample.clone(),
            verdict,
            note,
        });
    };
    let not_run = || {
        let text = if i.sweeps.is_empty() {
            "no sweep results".to_string()
        } else {
            "no sweep at the paper's grid and integration".to_string()
        };
        (text, Verdict::NotRun, String::new())
    };

    // The baseline's exact counts.
    let baseline = paper
        .iter()
        .find(|s| s.l1 == Vec2::new(0.5, 0.5) && s.l2 == Vec2::new(0.5, -0.5));
    for (id, what, paper_text, ml) in [
        (
            "sweep.baseline_ml",
            "baseline body's learnability M_L",
            "0.0018 (g4 = 26 of 14,641)",
            true,
        ),
        (
            "sweep.baseline_mci",
            "baseline body's resistance to interference M_CI",
            "0.0142 (26 of 1830)",
            false,
        ),
    ] {
        let row = match baseline {
            Some(b) => {
                let exact = b.g == PAPER_BASELINE_G;
                (
                    format!("{:.4} (g = {:?})", if ml { b.m_l } else { b.m_ci }, b.g),
                    if exact {
                        Verdict::Reproduced
                    } else {
                        Verdict::Differs
                    },
                    if exact {
                        "exact counts".into()
                    } else {
                        format!("g differs from the paper's {PAPER_BASELINE_G:?}")
                    },
                )
            }
            None => not_run(),
        };
        push(claims, id, what, paper_text.into(), row);
    }

    // The best values, within the model's own last-bit sensitivity.
    let best =
        |f: fn(&SweepOutput) -> f64| goodbody_common::analysis::best_by(paper.iter().copied(), f);
    let reference_note = format!(
        "the reference's own published per-design metrics (metrics/80.csv) give design 79 M_L = {:.4} and M_CI = {:.4}, as ours do: the paper's printed 0.1206 / 0.6479 are not what its published code and data produce",
        REFERENCE_DESIGN_79.0, REFERENCE_DESIGN_79.1
    );
    for (id, what, paper_value, f, ml) in [
        (
            "sweep.best_ml",
            "highest learnability M_L over all designs",
            PAPER_BEST_ML,
            (|s: &SweepOutput| s.m_l) as fn(&SweepOutput) -> f64,
            true,
        ),
        (
            "sweep.best_mci",
            "highest resistance to interference M_CI over all designs",
            PAPER_BEST_MCI,
            |s: &SweepOutput| s.m_ci,
            false,
        ),
    ] {
        let row = match best(f) {
            Some(b) => {
                // ±40 policies in g_4: of 14,641 for M_L; of the design's g_1..g_4 for M_CI.
                let denominator = if ml {
                    PAPER_POLICIES
                } else {
                    b.g[1..].iter().sum::<u64>().max(1) as f64
                };
                let tolerance = ULP_SENSITIVITY_POLICIES / denominator;
                let delta = f(b) - paper_value;
                let v = on_the_whole_sweep(complete, delta.abs() <= tolerance);
                let note = match v {
                    Verdict::Underpowered => {
                        "the sweep is not complete: the best design may be among those not swept"
                            .to_string()
                    }
                    Verdict::Differs => format!(
                        "ours is {delta:+.4} from the paper's, beyond ±{tolerance:.4} (±40 policies in g_4); {reference_note}"
                    ),
                    _ => format!("within ±{tolerance:.4} ({delta:+.4})"),
                };
                (
                    format!(
                        "{:.4}, design {} ({}), g = {:?}",
                        f(b),
                        b.design,
                        reader(b.l1, b.l2),
                        b.g
                    ),
                    v,
                    note,
                )
            }
            None => not_run(),
        };
        push(claims, id, what, format!("{paper_value}"), row);
    }

    // Best M_L and best M_CI on two designs: orbits, not members.
    let row = match (best(|s| s.m_l), best(|s| s.m_ci)) {
        (Some(a), Some(b)) if complete => {
            let (oa, ob) = (orbit_of(a.design), orbit_of(b.design));
            if oa == ob {
                (
                    format!(
                        "both on the orbit of design {oa} ({}; every member has g = {:?})",
                        reader(a.l1, a.l2),
                        a.g
                    ),
                    Verdict::Inconclusive,
                    "the members of an orbit of the model's two exact symmetries tie exactly here; in the reference they differ by a policy (floating point), so whether the two bests sit on two designs is not a property of the model".into(),
                )
            } else {
                (
                    format!(
                        "designs {} and {} (orbits {oa} and {ob})",
                        a.design, b.design
                    ),
                    Verdict::Reproduced,
                    String::new(),
                )
            }
        }
        (Some(_), Some(_)) => (
            "the sweep is not complete".into(),
            Verdict::Underpowered,
            String::new(),
        ),
        _ => not_run(),
    };
    push(
        claims,
        "sweep.best_two_designs",
        "best M_L and best M_CI come from two different (similar) designs",
        "two similar designs".into(),
        row,
    );

    // Designs whose sensors coincide score nothing; how many score nothing at all.
    let coincident: Vec<&&SweepOutput> = paper.iter().filter(|s| s.l1 == s.l2).collect();
    let zero = paper.iter().filter(|s| s.g[4] == 0).count();
    let row = if paper.is_empty() {
        not_run()
    } else {
        let all_zero = coincident.iter().all(|s| s.m_l == 0.0 && s.m_ci == 0.0);
        (
            format!(
                "{} of {} coincident-sensor designs score M_L = M_CI = 0; {zero} of {} designs have no policy solving all four",
                coincident.iter().filter(|s| s.m_l == 0.0 && s.m_ci == 0.0).count(),
                coincident.len(),
                paper.len()
            ),
            match (all_zero, coincident.len() >= 81) {
                (false, _) => Verdict::Differs,
                (true, true) => Verdict::Reproduced,
                (true, false) => Verdict::Underpowered,
            },
            "81 designs of the grid have coincident sensors".into(),
        )
    };
    push(
        claims,
        "sweep.coincident_zero",
        "designs whose two sensors coincide score zero",
        "M_L = M_CI = 0".into(),
        row,
    );

    // High-scoring designs are rare: fewer than 5% reach half the best M_L.
    let row = match best(|s| s.m_l) {
        Some(b) if complete && b.m_l > 0.0 => {
            let high = paper.iter().filter(|s| s.m_l >= b.m_l / 2.0).count();
            let share = high as f64 / paper.len() as f64;
            (
                format!(
                    "{high} of {} designs ({:.2}%) reach half the best M_L ({:.4})",
                    paper.len(),
                    100.0 * share,
                    b.m_l / 2.0
                ),
                if share < 0.05 {
                    Verdict::Reproduced
                } else {
                    Verdict::Differs
                },
                "rule: rare when fewer than 5% of designs reach half the best M_L".into(),
            )
        }
        Some(_) => (
            "the sweep is not complete".into(),
            Verdict::Underpowered,
            String::new(),
        ),
        None => not_run(),
    };
    push(
        claims,
        "sweep.good_designs_rare",
        "high-scoring designs are rare",
        "rare".into(),
        row,
    );

    // Intuitive, mirror-symmetric designs score poorly: none in the top decile by M_L.
    let row = if complete {
        let mut by_ml: Vec<&&SweepOutput> = paper.iter().collect();
        by_ml.sort_by(|a, b| b.m_l.total_cmp(&a.m_l).then(a.design.cmp(&b.design)));
        let rank = by_ml
            .iter()
            .position(|s| symmetric(s.l1, s.l2))
            .map(|r| r + 1);
        let count = paper.iter().filter(|s| symmetric(s.l1, s.l2)).count();
        match rank {
            Some(r) => {
                let s = by_ml[r - 1];
                let top_decile = r <= paper.len() / 10;
                (
                    format!(
                        "the best of {count} mirror-symmetric designs ranks {r} of {} by M_L (design {}, {}, M_L = {:.4})",
                        paper.len(),
                        s.design,
                        reader(s.l1, s.l2),
                        s.m_l
                    ),
                    if top_decile {
                        Verdict::Differs
                    } else {
                        Verdict::Reproduced
                    },
                    "rule: reproduced when no mirror-symmetric design (its own mirror image, as the baseline is) is in the top 10% by M_L; this replaces \"the best designs are asymmetric\", true of 98.8% of designs by construction".into(),
                )
            }
            None => (
                "no mirror-symmetric design swept".into(),
                Verdict::Underpowered,
                String::new(),
            ),
        }
    } else if paper.is_empty() {
        not_run()
    } else {
        (
            "the sweep is not complete".into(),
            Verdict::Underpowered,
            String::new(),
        )
    };
    push(
        claims,
        "sweep.symmetric_poor",
        "intuitive, mirror-symmetric designs score poorly",
        "poorly".into(),
        row,
    );

    // The correlation of the two metrics, over the designs the paper's analysis kept.
    let kept: Vec<&&SweepOutput> = paper
        .iter()
        .filter(|s| s.m_l > 0.0 && s.m_ci > 0.0)
        .collect();
    let x: Vec<f64> = kept.iter().map(|s| s.m_l).collect();
    let y: Vec<f64> = kept.iter().map(|s| s.m_ci).collect();
    let row = if paper.is_empty() {
        not_run()
    } else {
        let (v, text) = correlation_claim(
            stats::pearson(&x, &y).as_ref(),
            stats::spearman(&x, &y).as_ref(),
            true,
            // The paper kept the designs with both metrics positive: so many designs here.
            if complete { kept.len() } else { usize::MAX },
        );
        (
            text,
            v,
            format!(
                "over the {} designs with M_L > 0 and M_CI > 0, as the reference's analysis selects them",
                kept.len()
            ),
        )
    };
    push(
        claims,
        "sweep.corr_ml_mci",
        "M_L and M_CI are positively correlated over designs",
        "positive, p < 0.001".into(),
        row,
    );
}
