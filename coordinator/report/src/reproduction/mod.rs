//! The claim-by-claim reproduction table: each claim of the paper, the paper's number or
//! statement, ours, what campaign and sample ours rests on, and a verdict given by the
//! written rules of [`RULES`], never by judgement.
//!
//! A verdict is only as strong as the data: a claim is judged on the experiment the
//! paper's reference code ran (model.md §2–§6: its grid and integration, its training
//! protocol, its budgets and DTW resolution) or not at all, and a sample smaller than
//! the paper's can reproduce a claim but never refute one. One file per phase:
//! `sweep.rs`, `training.rs`, `coopt.rs`, and `bodies.rs` for the co-optimized bodies'
//! own sweeps.

mod bodies;
mod coopt;
mod sweep;
mod training;

use goodbody_common::job::{CooptOutput, SweepOutput, TrainingOutput};
use goodbody_common::optim::Method;
use goodbody_common::sim::{Design, SimParams, Vec2};
use goodbody_common::stats::{self, Correlation};
use serde::Serialize;

use goodbody_common::analysis::{CooptReport, MethodReport, SweepReport};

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
    /// Data at the paper's settings that cannot tell: the claim's distinction does not
    /// exist in this model (designs of one orbit tie exactly).
    Inconclusive,
}

impl Verdict {
    /// The verdict as the table prints it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Differs => "differs",
            Verdict::NotRun => "not run",
            Verdict::Underpowered => "underpowered",
            Verdict::Inconclusive => "inconclusive",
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
    "Only the reference protocol's data count (model.md §2-§6): sweep claims on the 9-point sensor grid and 121-point weight grid with the reference code's integration (dt 0.05, 10,000 steps); training claims on runs of the reference protocol (500 evaluations, success when a step's best candidate solves all four, a run without success counted as 500) with the reference's four methods (its DE is DE/rand/2/bin); co-optimization claims on Borg runs of 500 evaluations, success by the same best-candidate rule; DTW claims on full-resolution signals (dtw_stride 1). A claim without such data is `not run`; our figures at other settings are shown for information.",
    "Directions, not a knife-edge: a claim of a direction is `reproduced` when ours has the paper's direction with p < 0.05, `differs` when ours has the opposite direction with p < 0.05, or when a sample at least as large as the paper's has no direction at p < 0.05; otherwise (a smaller sample) `underpowered`. Each shows its effect size with a 95% confidence interval (r by Fisher's z; a difference of means by Welch's t) and, for correlations, the paper's p-statistic as the paper computed it (Pearson over the designs with M_L > 0 and M_CI > 0, a Fisher z test with n fixed at 6561) beside the correct one (the same r, n = the designs kept).",
    "Numbers: the baseline's g counts must equal the paper's exactly. A best value (M_L, M_CI) is `reproduced` within the model's own sensitivity to a last-bit change of sin/cos: 40 policies of 14,641 in g_4 (the largest change measured over 120 designs, BENCHMARKS.md's 1-ulp table), i.e. ±0.0027 in M_L; best-design claims need the complete sweep (a partial one is `underpowered`).",
    "Designs of one orbit of the model's two exact symmetries (mirror, half turn) have identical g, so claims that compare designs compare orbits; where the paper's distinction exists only between members of one orbit (in the reference they differ by a policy, from floating point), the verdict is `inconclusive`.",
    "Statements of fact about runs (the fixed baseline never solves all four): `reproduced` when every run agrees, `differs` when one does not (any sample size), `underpowered` when fewer runs than the paper's 30 all agree. Curves over evaluations are drawn with 95% bands over seeds (the paper's bands divide the standard deviation by the square root of the number of evaluation points, not of seeds); no p-value is computed over the points of an averaged curve (they are not independent).",
];

/// The paper's sample sizes.
const PAPER_DESIGNS: usize = 6561;
const PAPER_SEEDS: usize = 10;
const PAPER_COOPT_RUNS: usize = 30;
pub(crate) const PAPER_BEST_ML: f64 = 0.1206;
pub(crate) const PAPER_BEST_MCI: f64 = 0.6479;
pub(crate) const PAPER_BASELINE_G: [u64; 5] = [12811, 146, 336, 1322, 26];
/// The largest change of a design's g_4 from a last-bit change of sin/cos measured
/// (BENCHMARKS.md's 1-ulp table: 120 designs, design 136).
const ULP_SENSITIVITY_POLICIES: f64 = 40.0;
/// Policies per design on the paper's grid.
const PAPER_POLICIES: f64 = 14_641.0;
/// The reference's published per-design metrics of design 79 (its best): M_L, M_CI.
const REFERENCE_DESIGN_79: (f64, f64) = (0.103_613_141_178_881_22, 0.648_567_764_001_710_1);
/// The four optimizers of the reference code's training study.
const PAPER_METHODS: [Method; 4] = Method::REFERENCE_TRAINING;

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

fn names(campaigns: &std::collections::BTreeMap<String, Vec<String>>, phase: &str) -> String {
    campaigns
        .get(phase)
        .map(|v| v.join(", "))
        .unwrap_or_else(|| "—".into())
}

/// A design is left-right symmetric when it is its own mirror image ([`Design::mirror`]).
fn symmetric(l1: Vec2, l2: Vec2) -> bool {
    let d = Design::new(l1, l2);
    d.mirror() == d
}

/// Builds the table.
pub fn build(i: &Inputs) -> Reproduction {
    let mut claims = Vec::new();
    sweep::claims(i, &mut claims);
    training::claims(i, &mut claims);
    coopt::claims(i, &mut claims);
    bodies::claims(i, &mut claims);
    Reproduction {
        rules: RULES.iter().map(|r| r.to_string()).collect(),
        claims,
    }
}

/// A design as a reader writes it: `l1 = (−0.5, −0.5), l2 = (0.5, 0.375)`.
pub(crate) fn reader(l1: Vec2, l2: Vec2) -> String {
    let n = |v: f64| {
        let t = format!("{v}");
        t.replacen('-', "−", 1)
    };
    format!(
        "l1 = ({}, {}), l2 = ({}, {})",
        n(l1.x),
        n(l1.y),
        n(l2.x),
        n(l2.y)
    )
}

/// The rule for a claim about the best designs: only the complete sweep can tell.
fn on_the_whole_sweep(complete: bool, holds: bool) -> Verdict {
    match (complete, holds) {
        (false, _) => Verdict::Underpowered,
        (true, true) => Verdict::Reproduced,
        (true, false) => Verdict::Differs,
    }
}

/// The rule for a claim of a direction (the second rule): reproduced with the paper's
/// direction at p < 0.05; differs with the opposite direction at p < 0.05, or when a
/// sample as large as the paper's has none; underpowered otherwise.
fn directional(same_direction: bool, p: f64, n: usize, paper_n: usize) -> Verdict {
    if p < 0.05 && same_direction {
        Verdict::Reproduced
    } else if (p < 0.05 && !same_direction) || n >= paper_n {
        Verdict::Differs
    } else {
        Verdict::Underpowered
    }
}

/// A correlation claim's verdict and text: r with its 95% interval, the correct p, the
/// paper's p (Fisher z with n fixed at 6561), Spearman's ρ beside it.
fn correlation_claim(
    c: Option<&Correlation>,
    rank: Option<&Correlation>,
    want_positive: bool,
    paper_n: usize,
) -> (Verdict, String) {
    let Some(c) = c else {
        return (
            Verdict::Underpowered,
            "no correlation (too few designs or a constant sample)".into(),
        );
    };
    let same = (c.r > 0.0) == want_positive;
    let ci = stats::correlation_ci95(c.r, c.n)
        .map(|(lo, hi)| format!(" [{lo:.3}, {hi:.3}]"))
        .unwrap_or_default();
    let paper_p = stats::fisher_p(c.r, PAPER_DESIGNS)
        .map(|p| {
            format!(
                "; the paper's statistic (n fixed at 6561): {}",
                goodbody_common::analysis::p_value(p)
            )
        })
        .unwrap_or_default();
    let rho = rank
        .map(|s| format!("; Spearman ρ = {:.3}", s.r))
        .unwrap_or_default();
    (
        directional(same, c.p, c.n, paper_n),
        format!(
            "r = {:.3}{ci}, {}, n = {}{paper_p}{rho}",
            c.r,
            goodbody_common::analysis::p_value(c.p),
            c.n
        ),
    )
}
