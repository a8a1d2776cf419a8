//! The claim-by-claim reproduction table: each claim of the paper, the paper's number or
//! statement, ours, what campaign and sample ours rests on, and a verdict given by the
//! written rules of [`RULES`], never by judgement.
//!
//! A verdict is only as strong as the data: a claim is judged at the paper's settings
//! (grid, budgets, DTW resolution) or not at all, and a sample smaller than the paper's
//! can reproduce a claim but never refute one.

use goodbody_common::job::{CooptOutput, SweepOutput, TrainingOutput};
use goodbody_common::optim::{Method, StopReason};
use goodbody_common::sim::{Design, SimParams, Vec2};
use goodbody_common::stats::{self, Correlation};
use serde::Serialize;

use super::analysis::{CooptReport, MethodReport, SweepReport};

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Our data at the paper's settings support the claim by its rule.
    Reproduced,
    /// Our data at the paper's settings contradict it by its rule.
    Differs,
    /// No data at the paper's settings.
    NotRun,
    /// Data at the paper's settings, but too few to decide.
    Underpowered,
}

impl Verdict {
    /// The verdict as the table prints it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Differs => "differs",
            Verdict::NotRun => "not run",
            Verdict::Underpowered => "underpowered",
        }
    }
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// A stable identifier (`sweep.best_ml`, `training.random_search.ml`, ...).
    pub id: String,
    /// The claim in words.
    pub claim: String,
    /// What the paper states or reports.
    pub paper: String,
    /// What our data show.
    pub ours: String,
    /// The campaign(s) our figure comes from.
    pub campaign: String,
    /// The sample it rests on.
    pub sample: String,
    /// The verdict by [`RULES`].
    pub verdict: Verdict,
    /// By how much and what we know of why, where it differs; caveats otherwise.
    pub note: String,
}

/// The reproduction section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reproduction {
    /// The rules the verdicts follow.
    pub rules: Vec<String>,
    /// One row per claim.
    pub claims: Vec<Claim>,
}

/// The rules, printed with the table.
pub const RULES: &[&str] = &[
    "A claim is judged only on data at the paper's settings: sweep claims on the 9-point sensor grid and 121-point weight grid with the reference preset (dt 0.05, 10,000 steps); training claims on runs with the default budget (MaxSteps 10,000: no run censored by a smaller step or evaluation limit); co-optimization claims on runs of 500 evaluations (no run of the variant censored earlier); DTW claims on full-resolution signals (dtw_stride 1). Without such data the verdict is `not run`, and our figures at other settings are shown for information.",
    "Numbers: `reproduced` when ours equals the paper's (exact counts for the baseline; within 0.005 for the best M_L and M_CI), `differs` otherwise. Best-design claims need the complete sweep (all 6561 designs): a partial sweep is `underpowered`.",
    "Significance claims (the paper: p < 0.001): `reproduced` when ours has the paper's sign with p < 0.001; `differs` when ours has the opposite sign with p < 0.05, or, on a sample at least as large as the paper's, misses p < 0.001; otherwise (a smaller sample that does not reach p < 0.001) `underpowered`. Claims the paper states without a p-value (the DTW trend) use p < 0.05.",
    "Evaluations to success: a run that never succeeds counts at the evaluations it made (censored at its budget), in training as in co-optimization, as the paper's analysis does.",
    "Statements of fact about runs (the baseline never solves all four environments): `reproduced` when every run agrees, `differs` when one does not (any sample size), `underpowered` when fewer runs than the paper's 30 all agree.",
];

/// The paper's sample sizes.
const PAPER_DESIGNS: usize = 6561;
const PAPER_SEEDS: usize = 5;
const PAPER_COOPT_RUNS: usize = 30;
pub(crate) const PAPER_BEST_ML: f64 = 0.1206;
pub(crate) const PAPER_BEST_MCI: f64 = 0.6479;
pub(crate) const PAPER_BASELINE_G: [u64; 5] = [12811, 146, 336, 1322, 26];
const NUMBER_TOLERANCE: f64 = 0.005;
/// The four optimizers of the paper's training study.
const PAPER_METHODS: [Method; 4] = [
    Method::RandomSearch,
    Method::GeneratingSetSearch,
    Method::SeparableNes,
    Method::DeRand1Bin,
];

/// What the table is built from.
pub struct Inputs<'a> {
    /// Every swept or derived design.
    pub sweeps: &'a [SweepOutput],
    /// Every training run.
    pub trainings: &'a [TrainingOutput],
    /// Every co-optimization run.
    pub coopts: &'a [CooptOutput],
    /// The report's sweep section.
    pub sweep: Option<&'a SweepReport>,
    /// The report's training sections, by method name.
    pub training: &'a std::collections::BTreeMap<String, MethodReport>,
    /// The report's co-optimization section.
    pub coopt: Option<&'a CooptReport>,
    /// The campaign names each phase's results come from.
    pub campaigns: &'a std::collections::BTreeMap<String, Vec<String>>,
}

fn at_paper_grid(s: &SweepOutput) -> bool {
    s.sensor_points == 9 && s.weight_points == 121 && s.params == SimParams::reference()
}

/// A training run is at the paper's budget unless it was censored by a smaller limit.
fn at_paper_budget(t: &TrainingOutput) -> bool {
    let r = &t.result;
    !r.censored
        || match r.stop_reason {
            StopReason::MaxSteps => r.steps >= 10_000,
            StopReason::MaxEvaluations => false,
            _ => true,
        }
}

/// The rule for a claim about the best designs: only the complete sweep can tell.
fn on_the_whole_sweep(complete: bool, holds: bool) -> Verdict {
    match (complete, holds) {
        (false, _) => Verdict::Underpowered,
        (true, true) => Verdict::Reproduced,
        (true, false) => Verdict::Differs,
    }
}

/// The rule for a claim of a direction at a significance level (`alpha`: 0.001 where the
/// paper gives p < 0.001, 0.05 where it gives no test): reproduced with the paper's
/// direction at `alpha`; differs with the opposite direction at 0.05, or when a sample as
/// large as the paper's misses `alpha`; underpowered otherwise.
fn directional(
    same_direction: bool,
    opposite: bool,
    p: f64,
    alpha: f64,
    n: usize,
    paper_n: usize,
) -> Verdict {
    if same_direction && p < alpha {
        Verdict::Reproduced
    } else if (opposite && p < 0.05) || n >= paper_n {
        Verdict::Differs
    } else {
        Verdict::Underpowered
    }
}

fn significance(
    c: Option<&Correlation>,
    want_positive: bool,
    n: usize,
    paper_n: usize,
) -> (Verdict, String) {
    let Some(c) = c else {
        return (
            Verdict::Underpowered,
            "no correlation (too few points or a constant sample)".into(),
        );
    };
    let same = (c.r > 0.0) == want_positive;
    let v = directional(same, !same, c.p, 0.001, n, paper_n);
    (
        v,
        format!(
            "r = {:.3}, {}, n = {}",
            c.r,
            super::analysis::p_value(c.p),
            c.n
        ),
    )
}

fn names(campaigns: &std::collections::BTreeMap<String, Vec<String>>, phase: &str) -> String {
    campaigns
        .get(phase)
        .map(|v| v.join(", "))
        .unwrap_or_else(|| "—".into())
}

fn design_text(d: &super::analysis::DesignSummary) -> String {
    format!("design {} ({:?}/{:?})", d.design, d.l1, d.l2)
}

/// A design is left-right symmetric when it is its own mirror image ([`Design::mirror`]).
fn symmetric(l1: Vec2, l2: Vec2) -> bool {
    let d = Design::new(l1, l2);
    d.mirror() == d
}

/// Builds the table.
pub fn build(i: &Inputs) -> Reproduction {
    let mut claims = Vec::new();
    sweep_claims(i, &mut claims);
    training_claims(i, &mut claims);
    coopt_claims(i, &mut claims);
    Reproduction {
        rules: RULES.iter().map(|r| r.to_string()).collect(),
        claims,
    }
}

fn sweep_claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = names(i.campaigns, "sweep");
    let paper: Vec<&SweepOutput> = i.sweeps.iter().filter(|s| at_paper_grid(s)).collect();
    let complete = paper.len() >= PAPER_DESIGNS;
    let sample = format!(
        "{} of {PAPER_DESIGNS} designs at the paper's grid ({} designs in all)",
        paper.len(),
        i.sweeps.len()
    );
    let other = |what: String| {
        if i.sweeps.is_empty() {
            "no sweep results".to_string()
        } else {
            format!("{what} (other settings)")
        }
    };
    let baseline = paper
        .iter()
        .find(|s| s.l1 == Vec2::new(0.5, 0.5) && s.l2 == Vec2::new(0.5, -0.5));
    let any_baseline = i.sweep.and_then(|s| s.baseline.as_ref());
    for (id, what, paper_text, value) in [
        (
            "sweep.baseline_ml",
            "baseline body's learnability M_L",
            "0.0018 (g4 = 26 of 14,641)",
            baseline.map(|b| b.m_l),
        ),
        (
            "sweep.baseline_mci",
            "baseline body's resistance to interference M_CI",
            "0.0142 (26 of 1830)",
            baseline.map(|b| b.m_ci),
        ),
    ] {
        let (ours, verdict, note) = match baseline {
            Some(b) => {
                let v = if b.g == PAPER_BASELINE_G {
                    Verdict::Reproduced
                } else {
                    Verdict::Differs
                };
                (
                    format!("{:.4} (g = {:?})", value.unwrap_or_default(), b.g),
                    v,
                    if v == Verdict::Differs {
                        format!("g differs from the paper's {PAPER_BASELINE_G:?}")
                    } else {
                        "exact counts".into()
                    },
                )
            }
            None => (
                other(
                    any_baseline
                        .map(|b| format!("{:.4}", if id.ends_with("ml") { b.m_l } else { b.m_ci }))
                        .unwrap_or_else(|| "baseline not swept".into()),
                ),
                Verdict::NotRun,
                String::new(),
            ),
        };
        claims.push(Claim {
            id: id.into(),
            claim: what.into(),
            paper: paper_text.into(),
            ours,
            campaign: campaign.clone(),
            sample: "1 design".into(),
            verdict,
            note,
        });
    }
    let best = |f: fn(&SweepOutput) -> f64| super::analysis::best_by(paper.iter().copied(), f);
    let why = "model.md §1: the paper's prose and its code disagree on the integration (dt 0.1 × 100,000 steps against 0.05 × 10,000; only the code's reproduces the baseline); BENCHMARKS.md's 1-ulp table: a last-bit change of sin/cos moves individual designs' g counts, so the paper's Julia/libm build may rank designs differently; issue #19's ablation asks whether other settings give the paper's best designs";
    for (id, what, paper_value, f) in [
        (
            "sweep.best_ml",
            "highest learnability M_L over all designs",
            PAPER_BEST_ML,
            (|s: &SweepOutput| s.m_l) as fn(&SweepOutput) -> f64,
        ),
        (
            "sweep.best_mci",
            "highest resistance to interference M_CI over all designs",
            PAPER_BEST_MCI,
            |s: &SweepOutput| s.m_ci,
        ),
    ] {
        let (ours, verdict, note) = match best(f) {
            Some(b) => {
                let delta = f(b) - paper_value;
                let v = on_the_whole_sweep(complete, delta.abs() <= NUMBER_TOLERANCE);
                let note = match v {
                    Verdict::Differs => format!(
                        "ours is {delta:+.4} ({:+.1}%) from the paper's; {why}",
                        100.0 * delta / paper_value
                    ),
                    Verdict::Underpowered => {
                        "the sweep is not complete: the best design may be among those not swept"
                            .into()
                    }
                    _ => format!("within {NUMBER_TOLERANCE} ({delta:+.4})"),
                };
                (
                    format!(
                        "{:.4}, design {} ({:?}/{:?}), g = {:?}",
                        f(b),
                        b.design,
                        b.l1,
                        b.l2,
                        b.g
                    ),
                    v,
                    note,
                )
            }
            None => (
                other(
                    i.sweep
                        .map(|s| {
                            format!(
                                "{:.4}",
                                if id.ends_with("ml") {
                                    s.best_ml.m_l
                                } else {
                                    s.best_mci.m_ci
                                }
                            )
                        })
                        .unwrap_or_default(),
                ),
                Verdict::NotRun,
                String::new(),
            ),
        };
        claims.push(Claim {
            id: id.into(),
            claim: what.into(),
            paper: format!("{paper_value}"),
            ours,
            campaign: campaign.clone(),
            sample: sample.clone(),
            verdict,
            note,
        });
    }
    // The best designs are asymmetric, and two different (similar) designs.
    let (ours, verdict, note) = match (best(|s| s.m_l), best(|s| s.m_ci)) {
        (Some(a), Some(b)) => {
            let asym = !symmetric(a.l1, a.l2) && !symmetric(b.l1, b.l2);
            let v = on_the_whole_sweep(complete, asym);
            (
                format!(
                    "best M_L on design {}, best M_CI on design {}: {}",
                    a.design,
                    b.design,
                    if asym {
                        "both asymmetric"
                    } else {
                        "not both asymmetric"
                    }
                ),
                v,
                "asymmetric: not its own mirror image (l1 ≠ mirror(l2))".to_string(),
            )
        }
        _ => (
            other(
                i.sweep
                    .map(|s| format!("{} / {}", design_text(&s.best_ml), design_text(&s.best_mci)))
                    .unwrap_or_default(),
            ),
            Verdict::NotRun,
            String::new(),
        ),
    };
    claims.push(Claim {
        id: "sweep.best_asymmetric".into(),
        claim: "the best designs are asymmetric".into(),
        paper: "asymmetric".into(),
        ours,
        campaign: campaign.clone(),
        sample: sample.clone(),
        verdict,
        note,
    });
    let (ours, verdict, note) = match (best(|s| s.m_l), best(|s| s.m_ci)) {
        (Some(a), Some(b)) => {
            let same = a.design == b.design || a.g == b.g;
            let v = on_the_whole_sweep(complete, !same);
            (
                if same {
                    format!(
                        "one design (or symmetric designs with the same g) holds both: {}",
                        a.design
                    )
                } else {
                    format!("designs {} and {}", a.design, b.design)
                },
                v,
                if same {
                    format!("designs related by the model's symmetries share g and rank together; {why}")
                } else {
                    String::new()
                },
            )
        }
        _ => (
            "no sweep at the paper's grid".into(),
            Verdict::NotRun,
            String::new(),
        ),
    };
    claims.push(Claim {
        id: "sweep.best_two_designs".into(),
        claim: "best M_L and best M_CI come from two different (similar) designs".into(),
        paper: "two similar designs".into(),
        ours,
        campaign: campaign.clone(),
        sample: sample.clone(),
        verdict,
        note,
    });
    // The correlation of the two metrics.
    let x: Vec<f64> = paper.iter().map(|s| s.m_l).collect();
    let y: Vec<f64> = paper.iter().map(|s| s.m_ci).collect();
    let c = stats::pearson(&x, &y);
    let (verdict, ours) = if paper.is_empty() {
        (
            Verdict::NotRun,
            other(
                i.sweep
                    .and_then(|s| s.corr_ml_mci.as_ref())
                    .map(|c| format!("r = {:.3}, p = {:.2e}", c.r, c.p))
                    .unwrap_or_default(),
            ),
        )
    } else {
        significance(c.as_ref(), true, paper.len(), PAPER_DESIGNS)
    };
    claims.push(Claim {
        id: "sweep.corr_ml_mci".into(),
        claim: "M_L and M_CI are positively correlated over designs".into(),
        paper: "positive, p < 0.001".into(),
        ours,
        campaign,
        sample,
        verdict,
        note: String::new(),
    });
}

fn training_claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = format!(
        "{} (metrics from {})",
        names(i.campaigns, "training"),
        names(i.campaigns, "sweep")
    );
    for method in PAPER_METHODS {
        let runs: Vec<&TrainingOutput> =
            i.trainings.iter().filter(|t| t.method == method).collect();
        let at_budget = !runs.is_empty() && runs.iter().all(|t| at_paper_budget(t));
        let report = i.training.get(method.name());
        for (metric, corr) in [
            ("M_L", report.and_then(|r| r.ml.as_ref())),
            ("M_CI", report.and_then(|r| r.mci.as_ref())),
        ] {
            let designs = report.map_or(0, |r| r.designs);
            let seeds = if designs == 0 {
                0
            } else {
                runs.len() / designs.max(1)
            };
            let sample = format!("{} runs on {designs} designs with sweep metrics (≈{seeds} seeds each; the paper: {PAPER_DESIGNS} designs × {PAPER_SEEDS} seeds)", runs.len());
            let (verdict, ours) = if runs.is_empty() {
                (Verdict::NotRun, "no training runs".to_string())
            } else if !at_budget {
                (
                    Verdict::NotRun,
                    format!(
                        "{} (reduced budget)",
                        corr.map(|c| format!("r = {:.3}, p = {:.2e}", c.r, c.p))
                            .unwrap_or_else(|| "no correlation".into())
                    ),
                )
            } else {
                significance(corr, false, designs, PAPER_DESIGNS)
            };
            claims.push(Claim {
                id: format!(
                    "training.{}.{}",
                    method.name(),
                    metric.to_lowercase().replace('_', "")
                ),
                claim: format!(
                    "{}: evaluations to success fall as {metric} rises",
                    method.name()
                ),
                paper: "negative, p < 0.001".into(),
                ours,
                campaign: campaign.clone(),
                sample,
                verdict,
                note: String::new(),
            });
        }
    }
}

fn coopt_claims(i: &Inputs, claims: &mut Vec<Claim>) {
    let campaign = names(i.campaigns, "coopt");
    // A variant's runs are at the paper's budget when none was censored before 500
    // evaluations (a run that succeeds early looks the same under any larger budget, so
    // only the censored runs tell the budget; keeping only the successes of a smaller
    // budget would bias the comparison).
    let runs = |variant: &str| -> Vec<&CooptOutput> {
        let all: Vec<&CooptOutput> = i
            .coopts
            .iter()
            .filter(|c| c.variant.name() == variant)
            .collect();
        if all
            .iter()
            .all(|c| !c.result.censored || c.result.evaluations >= 500)
        {
            all
        } else {
            Vec::new()
        }
    };
    let (co, base) = (runs("coopt"), runs("baseline"));
    let n = co.len().min(base.len());
    let sample = format!("{} co-optimization and {} fixed-baseline runs of 500 evaluations (the paper: {PAPER_COOPT_RUNS} each)", co.len(), base.len());
    // Co-optimization needs fewer evaluations than the fixed baseline.
    let evals =
        |v: &[&CooptOutput]| -> Vec<f64> { v.iter().map(|c| c.result.evals_or_cap(4)).collect() };
    let (verdict, ours) = match stats::mann_whitney(&evals(&co), &evals(&base)) {
        _ if co.is_empty() || base.is_empty() => {
            (Verdict::NotRun, "needs runs of both variants".to_string())
        }
        None => (Verdict::Underpowered, "no test".into()),
        Some(m) => {
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (a, b) = (mean(&evals(&co)), mean(&evals(&base)));
            let v = directional(a < b, a > b, m.p, 0.001, n, PAPER_COOPT_RUNS);
            (
                v,
                format!(
                    "mean evaluations to success {a:.1} against {b:.1}; Mann–Whitney U = {}, {}",
                    m.u,
                    super::analysis::p_value(m.p)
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
        note: String::new(),
    });
    // The fixed baseline never solves all four environments.
    let solved = base.iter().filter(|c| !c.result.censored).count();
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
        ours: if base.is_empty() { "no baseline runs".into() } else { format!("{solved} of {} runs solve all four", base.len()) },
        campaign: campaign.clone(),
        sample: sample.clone(),
        verdict,
        note: "the reference code's own published traces of this experiment (github.com/jpp46/ARXIV2021, borg_moea_fixed/seed-N.csv) show the fixed baseline solving all four in 26 of 30 runs: the paper's prose is contradicted by its own data".into(),
    });
    // The homeostasis (DTW) score falls as co-optimization progresses: per run, its last
    // score against its first (a sign test over runs).
    let full_res: Vec<&&CooptOutput> = co
        .iter()
        .filter(|c| c.result.dtw_stride == 1 && c.result.dtw.len() >= 2)
        .collect();
    let (down, up) = full_res.iter().fold((0u64, 0u64), |(d, u), c| {
        let (first, last) = (
            c.result.dtw[0].score,
            c.result.dtw[c.result.dtw.len() - 1].score,
        );
        (d + (last < first) as u64, u + (last > first) as u64)
    });
    let trend = i.coopt.and_then(|c| c.dtw_trend.get("coopt"));
    let mut dtw_note =
        "runs whose best design never changed have one score and are left out".to_string();
    let (verdict, ours) = if full_res.is_empty() {
        let at = co.iter().map(|c| c.result.dtw_stride).max();
        (
            Verdict::NotRun,
            match (trend, at) {
                (Some(t), Some(s)) => format!(
                    "mean score {:.4} → {:.4} (other settings: dtw_stride {s})",
                    t.first, t.last
                ),
                _ => "no co-optimization runs with a DTW progression".into(),
            },
        )
    } else {
        let p = stats::sign_test(down, up).unwrap_or(1.0);
        let falls = down > up;
        let v = directional(falls, up > down, p, 0.05, full_res.len(), PAPER_COOPT_RUNS);
        let mean = trend
            .map(|t| format!("; mean score {:.4} → {:.4}", t.first, t.last))
            .unwrap_or_default();
        if v == Verdict::Differs && falls {
            dtw_note = format!(
                "the direction is the paper's (more runs fall than rise{}), but not consistently enough to tell from chance by the sign test over runs; the paper shows the mean curve and gives no test",
                trend.map(|t| format!(", and the mean falls from {:.4} to {:.4}", t.first, t.last)).unwrap_or_default()
            );
        }
        (v, format!("last score below the first in {down} of {} runs (above in {up}); sign test p = {p:.2e}{mean}", full_res.len()))
    };
    claims.push(Claim {
        id: "coopt.dtw_falls".into(),
        claim: "the DTW homeostasis score of the best design falls as co-optimization progresses"
            .into(),
        paper: "falls".into(),
        ours,
        campaign,
        sample: format!(
            "{} co-optimization runs at full DTW resolution",
            full_res.len()
        ),
        verdict,
        note: dtw_note,
    });
}
