//! The co-optimized bodies' own learnability (model.md §5): each run's final body swept
//! over the full weight grid, as the reference swept every best genome it saved, placed
//! in the sweep's distribution of designs. Two claims rest on it: the abstract's
//! "CI-resistant structures", and that homeostasis follows design quality (a run whose
//! final body scores a lower DTW distance has the higher `M_CI`).

use goodbody_common::job::coopt::FinalBody;
use goodbody_common::job::{CooptOutput, SweepOutput};
use goodbody_common::stats;

use super::{at_paper_grid, directional, names, reader, Claim, Inputs, Verdict, PAPER_COOPT_RUNS};

/// Weight points of the paper's grid.
const PAPER_WEIGHT_POINTS: usize = 121;

/// The mid-rank percentile of `v` in `sample`: the share below it plus half the share
/// equal to it, in percent.
pub(crate) fn percentile(sample: &[f64], v: f64) -> f64 {
    let below = sample.iter().filter(|&&s| s < v).count() as f64;
    let equal = sample.iter().filter(|&&s| s == v).count() as f64;
    100.0 * (below + equal / 2.0) / sample.len() as f64
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

/// The swept final bodies of a variant's runs, on the paper's weight grid.
fn bodies<'a>(coopts: &'a [CooptOutput], variant: &str) -> Vec<(&'a CooptOutput, &'a FinalBody)> {
    coopts
        .iter()
        .filter(|c| c.variant.name() == variant)
        .filter_map(|c| Some((c, c.final_body.as_ref()?)))
        .filter(|(_, b)| b.weight_points == PAPER_WEIGHT_POINTS)
        .collect()
}

/// Adds the final-body claims.
pub(super) fn claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = names(i.campaigns, "coopt");
    let sweep: Vec<&SweepOutput> = i.sweeps.iter().filter(|s| at_paper_grid(s)).collect();
    let co = bodies(i.coopts, "coopt");
    let m_ci: Vec<f64> = sweep.iter().map(|s| s.m_ci).collect();
    let m_l: Vec<f64> = sweep.iter().map(|s| s.m_l).collect();
    let learnable: Vec<f64> = sweep
        .iter()
        .filter(|s| s.m_l > 0.0)
        .map(|s| s.m_ci)
        .collect();

    let (verdict, ours, note) = if co.is_empty() || learnable.is_empty() {
        (
            Verdict::NotRun,
            match (co.is_empty(), learnable.is_empty()) {
                (true, _) if i.coopts.iter().any(|c| c.final_body.is_some()) => {
                    "final bodies swept on a weight grid other than the paper's 121 points".to_string()
                }
                (true, _) => "no co-optimization run with its final body swept ([coopt] sweep_final_body = true)".to_string(),
                (false, _) => "no sweep of the paper's grid to compare the final bodies with".to_string(),
            },
            String::new(),
        )
    } else {
        let threshold = median(&learnable);
        let ci: Vec<f64> = co.iter().map(|(_, b)| b.m_ci).collect();
        let ml: Vec<f64> = co.iter().map(|(_, b)| b.m_l).collect();
        let above = ci.iter().filter(|&&v| v > threshold).count() as u64;
        let below = ci.iter().filter(|&&v| v < threshold).count() as u64;
        let p = stats::sign_test(above, below).unwrap_or(1.0);
        let pct = |sample: &[f64], v: &[f64]| -> Vec<f64> {
            v.iter().map(|&x| percentile(sample, x)).collect()
        };
        let baseline = bodies(i.coopts, "baseline")
            .first()
            .map(|(_, b)| {
                format!(
                    "; the fixed baseline body: M_L {:.4}, M_CI {:.4} (percentile {:.1} in M_CI)",
                    b.m_l,
                    b.m_ci,
                    percentile(&m_ci, b.m_ci)
                )
            })
            .unwrap_or_default();
        let best = co
            .iter()
            .max_by(|a, b| a.1.m_ci.total_cmp(&b.1.m_ci))
            .map(|(c, b)| {
                format!(
                    "; the most CI-resistant, seed {}: {} with M_CI {:.4}",
                    c.seed,
                    reader(b.l1, b.l2),
                    b.m_ci
                )
            })
            .unwrap_or_default();
        (
            directional(above > below, p, co.len(), PAPER_COOPT_RUNS),
            format!(
                "{above} of {} final bodies above the median M_CI of the {} learnable designs ({threshold:.4}), {below} below; sign test p = {p:.2e}. Median M_CI {:.4} (percentile {:.1} of all {} designs, {:.1} of the learnable), median M_L {:.4} (percentile {:.1}){baseline}{best}",
                co.len(),
                learnable.len(),
                median(&ci),
                median(&pct(&m_ci, &ci)),
                m_ci.len(),
                median(&pct(&learnable, &ci)),
                median(&ml),
                median(&pct(&m_l, &ml)),
            ),
            "a body is CI-resistant here when its M_CI is above the median of the designs with M_L > 0 (the designs the paper's correlations keep); the median over all designs is 0 (most designs solve nothing), which any learnable body beats. Percentiles are mid-ranks in the sweep's distribution".to_string(),
        )
    };
    claims.push(Claim {
        id: "coopt.ci_resistant_bodies".into(),
        claim: "co-optimization yields CI-resistant bodies (the final bodies' M_CI against the sweep's distribution)".into(),
        paper: "CI-resistant structures (abstract)".into(),
        ours,
        campaign: campaign.clone(),
        sample: format!(
            "{} co-optimization runs' final bodies, each swept over 14,641 policies; {} swept designs",
            co.len(),
            sweep.len()
        ),
        verdict,
        note,
    });

    // Homeostasis follows design quality: the final best candidate's DTW score against
    // its body's M_CI, over runs (lower DTW: the four environments feel more alike).
    let pairs: Vec<(f64, f64)> = co
        .iter()
        .filter(|(c, _)| c.result.dtw_stride == 1)
        .filter_map(|(c, b)| Some((c.result.dtw.last()?.score, b.m_ci)))
        .collect();
    let (x, y): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
    let (verdict, ours) = match stats::spearman(&x, &y) {
        _ if pairs.is_empty() => (
            Verdict::NotRun,
            "no co-optimization run with a full-resolution DTW progression and its final body swept".to_string(),
        ),
        None => (
            Verdict::Underpowered,
            format!("no correlation over {} runs (a constant sample)", pairs.len()),
        ),
        Some(c) => {
            let pearson = stats::pearson(&x, &y)
                .map(|p| format!("; Pearson r = {:.3}", p.r))
                .unwrap_or_default();
            (
                directional(c.r < 0.0, c.p, c.n, PAPER_COOPT_RUNS),
                format!(
                    "Spearman ρ = {:.3} between the final DTW score and the final body's M_CI over {} runs, p = {:.2e}{pearson}",
                    c.r, c.n, c.p
                ),
            )
        }
    };
    claims.push(Claim {
        id: "coopt.homeostasis_follows_quality".into(),
        claim: "homeostasis follows design quality: a co-optimized body with a lower DTW score is more CI-resistant".into(),
        paper: "\"homeostasis increases as designs improve\" (its reading of the falling DTW curve)".into(),
        ours,
        campaign,
        sample: format!("{} co-optimization runs", pairs.len()),
        verdict,
        note: "one point per run: the DTW score of its final best candidate and the M_CI of that candidate's body; the paper draws the fall of the mean curve and gives no test across bodies".into(),
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use goodbody_common::job::coopt::{CooptResult, DtwPoint, Variant};
    use goodbody_common::optim::StopReason;
    use goodbody_common::sim::{SimParams, Vec2};
    use std::collections::BTreeMap;

    fn sweep(design: usize, m_l: f64, m_ci: f64) -> SweepOutput {
        SweepOutput {
            design,
            l1: Vec2::new(0.0, 0.0),
            l2: Vec2::new(0.5, 0.5),
            g: [0; 5],
            m_l,
            m_ci,
            steps_executed: 0,
            weight_points: PAPER_WEIGHT_POINTS,
            sensor_points: 9,
            params: SimParams::reference(),
            symmetric: Vec::new(),
            derived_from: None,
            overlap_packed: Vec::new(),
        }
    }

    fn run(variant: Variant, seed: u64, m_ci: f64, last_dtw: f64) -> CooptOutput {
        let point = |evaluation, score| DtwPoint {
            evaluation,
            genome: vec![0.0; 6],
            score,
        };
        CooptOutput {
            variant,
            seed,
            result: CooptResult {
                evaluations: 501,
                evals_to_success: None,
                censored: true,
                best_genome: vec![0.0; 6],
                best_objectives: vec![1.0; 4],
                trace: Vec::new(),
                dtw: vec![point(50, 1.0), point(400, last_dtw)],
                dtw_stride: 1,
                steps: 451,
                stop_reason: StopReason::MaxEvaluations,
                censored_as: Some(500),
            },
            final_body: Some(FinalBody {
                l1: Vec2::new(-0.25, 0.5),
                l2: Vec2::new(0.25, 0.5),
                weight_points: PAPER_WEIGHT_POINTS,
                g: [0; 5],
                m_l: m_ci / 10.0,
                m_ci,
            }),
        }
    }

    fn judge(sweeps: &[SweepOutput], coopts: &[CooptOutput]) -> Vec<Claim> {
        let campaigns = BTreeMap::new();
        let training = BTreeMap::new();
        let inputs = Inputs {
            sweeps,
            trainings: &[],
            coopts,
            sweep: None,
            training: &training,
            coopt: None,
            campaigns: &campaigns,
        };
        let mut out = Vec::new();
        claims(&inputs, &mut out);
        out
    }

    #[test]
    fn final_bodies_are_judged_against_the_learnable_designs_median() {
        // 100 designs: half score nothing; the learnable ones' M_CI run 0.01..0.50
        // (median 0.255).
        let sweeps: Vec<SweepOutput> = (0..100)
            .map(|d| match d {
                0..50 => sweep(d, 0.0, 0.0),
                _ => sweep(d, 0.01, (d - 49) as f64 / 100.0),
            })
            .collect();
        // 30 bodies above the median, the more CI-resistant with the lower DTW score.
        let high: Vec<CooptOutput> = (1..=30)
            .map(|s| {
                run(
                    Variant::Coopt,
                    s,
                    0.3 + s as f64 / 100.0,
                    1.0 - s as f64 / 100.0,
                )
            })
            .chain([run(Variant::Baseline, 1, 0.02, 0.5)])
            .collect();
        let c = judge(&sweeps, &high);
        assert_eq!(c[0].id, "coopt.ci_resistant_bodies");
        assert_eq!(c[0].verdict, Verdict::Reproduced, "{}", c[0].ours);
        assert!(
            c[0].ours.starts_with("30 of 30 final bodies above"),
            "{}",
            c[0].ours
        );
        assert!(
            c[0].ours.contains("the fixed baseline body"),
            "{}",
            c[0].ours
        );
        assert_eq!(c[1].id, "coopt.homeostasis_follows_quality");
        assert_eq!(c[1].verdict, Verdict::Reproduced, "{}", c[1].ours);
        assert!(
            c[1].ours.starts_with("Spearman ρ = -1.000"),
            "{}",
            c[1].ours
        );
        // Bodies below the median, with DTW rising with M_CI: both differ.
        let low: Vec<CooptOutput> = (1..=30)
            .map(|s| run(Variant::Coopt, s, s as f64 / 200.0, s as f64))
            .collect();
        let c = judge(&sweeps, &low);
        assert_eq!(c[0].verdict, Verdict::Differs, "{}", c[0].ours);
        assert_eq!(c[1].verdict, Verdict::Differs, "{}", c[1].ours);
        // Five bodies cannot refute; none, or no sweep, is not run.
        let c = judge(&sweeps, &low[..5]);
        assert_eq!(c[0].verdict, Verdict::Underpowered, "{}", c[0].ours);
        assert_eq!(judge(&sweeps, &[])[0].verdict, Verdict::NotRun);
        assert_eq!(judge(&[], &high)[0].verdict, Verdict::NotRun);
        let mut other_grid = high.clone();
        for r in &mut other_grid {
            r.final_body.as_mut().unwrap().weight_points = 21;
        }
        let c = judge(&sweeps, &other_grid);
        assert_eq!(c[0].verdict, Verdict::NotRun);
        assert!(
            c[0].ours.contains("other than the paper's"),
            "{}",
            c[0].ours
        );
    }

    #[test]
    fn percentiles_are_mid_ranks() {
        let s = [0.0, 0.0, 0.1, 0.2, 0.3];
        assert_eq!(percentile(&s, 0.0), 20.0);
        assert_eq!(percentile(&s, 0.2), 70.0);
        assert_eq!(percentile(&s, 0.5), 100.0);
        assert_eq!(percentile(&s, -1.0), 0.0);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
