//! The report as one document: every section computed from the stored results
//! (`analysis`), the claim-by-claim reproduction table built on those sections
//! (`reproduction`), and the figures written for it. What `report.json` holds and what
//! `markdown` and `figures` render.

use std::collections::BTreeMap;

use goodbody_common::job::{
    CooptOutput, GeneralCooptOutput, GeneralSweepOutput, GeneralTrainingOutput, JobOutput,
    SweepOutput, TrainingOutput,
};
use goodbody_common::sim::Vec2;
use goodbody_common::stats;
use serde::Serialize;

use super::ablation::{self, AblationReport};
use super::general::{self, GeneralCooptReport, GeneralSweepReport, GeneralTrainingReport};
use super::reproduction::{self, Reproduction};
use crate::tables::output_of;
use goodbody_common::analysis::{
    best_by, coopt_report, key, method_report, summary, CooptReport, MethodReport, SweepReport,
};
use goodbody_coordinator::records::{ResultRecord, StateCounts, StatusSummary};

/// Everything `report.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Finished and missing work.
    pub completeness: Completeness,
    /// Run statistics.
    pub run: StatusSummary,
    /// The sweep, when any design is done.
    pub sweep: Option<SweepReport>,
    /// Training per method.
    pub training: BTreeMap<String, MethodReport>,
    /// Co-optimization, when any run is done.
    pub coopt: Option<CooptReport>,
    /// Sweeps of other bodies and worlds, one per model.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub general: Vec<GeneralSweepReport>,
    /// Training of other bodies and worlds, one per model.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub general_training: Vec<GeneralTrainingReport>,
    /// Co-optimization of other bodies and worlds, one per model.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub general_coopt: Vec<GeneralCooptReport>,
    /// The same designs swept under several simulation settings, side by side.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ablation: Option<AblationReport>,
    /// The paper's claims, one by one, against these results.
    pub reproduction: Reproduction,
    /// Figure files written (filled in when rendering).
    pub figures: Vec<String>,
    /// Where the numbers came from (filled in when writing the report's files).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub provenance: Option<super::provenance::ReportProvenance>,
}

/// Computes the report from results and the campaign status.
pub fn analyze(records: &[ResultRecord], status: &StatusSummary) -> anyhow::Result<Report> {
    let outputs = Outputs::gather(records)?;
    let (sweeps, ablation) = by_setting(outputs.sweeps);
    let mut missing = unfinished(status);
    let general_training = general::training_reports(&outputs.general_trainings, &outputs.generals);
    let general = general::reports(outputs.generals);
    let sweep = sweep_report(&sweeps);
    match &sweep {
        None if general.is_empty() => {
            missing.push("no sweep results: the sweep section and its figures are left out".into());
        }
        Some(s) if s.baseline.is_none() => {
            missing.push("the baseline body (0.5,0.5)/(0.5,-0.5) was not swept".into());
        }
        _ => {}
    }
    let trainings = &outputs.trainings;
    let training = training_reports(trainings, &sweeps);
    if trainings.is_empty() && general_training.is_empty() {
        missing.push("no training results: the sample-efficiency section is left out".into());
    }
    let general_coopt = general::coopt_reports(outputs.general_coopts);
    let coopts = &outputs.coopts;
    let coopt = if coopts.is_empty() {
        missing.push("no co-optimization results: that section is left out".into());
        None
    } else {
        Some(coopt_report(coopts, 4))
    };
    let reproduction = reproduction::build(&reproduction::Inputs {
        sweeps: &sweeps,
        trainings,
        coopts,
        sweep: sweep.as_ref(),
        training: &training,
        coopt: coopt.as_ref(),
        campaigns: &outputs.campaigns,
    });
    Ok(Report {
        completeness: Completeness {
            phases: status.groups.clone(),
            missing,
            caveats: Vec::new(),
        },
        run: status.clone(),
        sweep,
        training,
        coopt,
        general,
        general_training,
        general_coopt,
        ablation,
        reproduction,
        figures: Vec::new(),
        provenance: None,
    })
}

/// The stored outputs, by kind, and the campaigns of each phase.
struct Outputs {
    /// Every design swept, a result's symmetric designs written out.
    sweeps: Vec<SweepOutput>,
    trainings: Vec<TrainingOutput>,
    coopts: Vec<CooptOutput>,
    /// General sweeps with the CPU-seconds each took.
    generals: Vec<(GeneralSweepOutput, f64)>,
    general_trainings: Vec<GeneralTrainingOutput>,
    general_coopts: Vec<GeneralCooptOutput>,
    /// The names of the campaigns each phase's results came from, in order of appearance.
    campaigns: BTreeMap<String, Vec<String>>,
}

impl Outputs {
    /// Decodes every record (an unreadable one is an error naming its job).
    fn gather(records: &[ResultRecord]) -> anyhow::Result<Outputs> {
        let mut o = Outputs {
            sweeps: Vec::new(),
            trainings: Vec::new(),
            coopts: Vec::new(),
            generals: Vec::new(),
            general_trainings: Vec::new(),
            general_coopts: Vec::new(),
            campaigns: BTreeMap::new(),
        };
        for r in records {
            let campaign = r
                .job_key
                .split_once(':')
                .map_or(r.job_key.as_str(), |(c, _)| c);
            let names = o.campaigns.entry(r.phase.name().to_string()).or_default();
            if !names.iter().any(|n| n == campaign) {
                names.push(campaign.to_string());
            }
            match output_of(r)? {
                JobOutput::Sweep(mut s) => {
                    s.overlap_packed = r.blob.clone();
                    o.sweeps.extend(s.expand());
                }
                JobOutput::Training(t) => o.trainings.push(t),
                JobOutput::Coopt(c) => o.coopts.push(c),
                JobOutput::GeneralSweep(g) => o.generals.push((g, r.provenance.cpu_seconds)),
                JobOutput::GeneralTraining(t) => o.general_trainings.push(t),
                JobOutput::GeneralCoopt(c) => o.general_coopts.push(c),
                JobOutput::Noop => {}
            }
        }
        Ok(o)
    }
}

/// The sweep every other section uses, and the comparison of the simulation settings
/// when designs were swept under several (the prose-versus-code ablation): the first
/// setting (the reference code's when present) is the one used.
fn by_setting(sweeps: Vec<SweepOutput>) -> (Vec<SweepOutput>, Option<AblationReport>) {
    let mut groups = ablation::by_setting(sweeps);
    for (_, g) in &mut groups {
        g.sort_by_key(|s| (s.sensor_points, s.weight_points, s.design));
        // Merged sources may deliver a design twice (overlapping parts of a split sweep).
        g.dedup_by_key(|s| (s.sensor_points, s.weight_points, s.design));
    }
    let ablation = ablation::ablation(&groups);
    let sweeps = if groups.is_empty() {
        Vec::new()
    } else {
        groups.swap_remove(0).1
    };
    (sweeps, ablation)
}

/// Plain statements of the groups' unfinished and failed jobs.
fn unfinished(status: &StatusSummary) -> Vec<String> {
    let mut missing = Vec::new();
    for g in &status.groups {
        let open = g.pending + g.leased;
        if open > 0 {
            missing.push(format!(
                "{}: {open} of {} jobs not finished",
                g.group,
                open + g.done + g.failed
            ));
        }
        if g.failed > 0 {
            missing.push(format!("{}: {} jobs failed", g.group, g.failed));
        }
    }
    missing
}

/// The sweep section, when any design is done.
fn sweep_report(sweeps: &[SweepOutput]) -> Option<SweepReport> {
    let best_ml = best_by(sweeps, |s| s.m_l)?;
    let best_mci = best_by(sweeps, |s| s.m_ci)?;
    let x: Vec<f64> = sweeps.iter().map(|s| s.m_l).collect();
    let y: Vec<f64> = sweeps.iter().map(|s| s.m_ci).collect();
    Some(SweepReport {
        designs: sweeps.len(),
        derived_by_symmetry: sweeps.iter().filter(|s| s.derived_from.is_some()).count(),
        baseline: sweeps
            .iter()
            .find(|s| s.l1 == Vec2::new(0.5, 0.5) && s.l2 == Vec2::new(0.5, -0.5))
            .map(summary),
        best_ml: summary(best_ml),
        best_mci: summary(best_mci),
        corr_ml_mci: stats::pearson(&x, &y),
        points: x.into_iter().zip(y).collect(),
    })
}

/// The training section: per method, its runs against their designs' sweep metrics.
fn training_reports(
    trainings: &[TrainingOutput],
    sweeps: &[SweepOutput],
) -> BTreeMap<String, MethodReport> {
    let metrics: BTreeMap<[u64; 4], (f64, f64)> = sweeps
        .iter()
        .map(|s| (key(s.l1, s.l2), (s.m_l, s.m_ci)))
        .collect();
    let mut methods: Vec<_> = trainings.iter().map(|t| t.method).collect();
    methods.sort();
    methods.dedup();
    methods
        .into_iter()
        .map(|method| {
            let runs: Vec<([u64; 4], f64, bool)> = trainings
                .iter()
                .filter(|t| t.method == method)
                .map(|t| (key(t.l1, t.l2), t.result.evals_or_cap(), t.result.censored))
                .collect();
            (method.name().to_string(), method_report(&runs, &metrics))
        })
        .collect()
}

/// What the campaign has and has not finished.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Completeness {
    /// Per-phase counts.
    pub phases: Vec<StateCounts>,
    /// Plain statements of what is missing.
    pub missing: Vec<String>,
    /// What the counts cannot show (a Parquet table holds finished runs only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub caveats: Vec<String>,
}
