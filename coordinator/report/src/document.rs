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
    let mut sweeps: Vec<SweepOutput> = Vec::new();
    let mut trainings: Vec<TrainingOutput> = Vec::new();
    let mut coopts: Vec<CooptOutput> = Vec::new();
    let mut generals: Vec<(GeneralSweepOutput, f64)> = Vec::new();
    let mut general_trainings: Vec<GeneralTrainingOutput> = Vec::new();
    let mut general_coopts: Vec<GeneralCooptOutput> = Vec::new();
    let mut campaigns: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for r in records {
        let campaign = r
            .job_key
            .split_once(':')
            .map_or(r.job_key.as_str(), |(c, _)| c);
        let names = campaigns.entry(r.phase.name().to_string()).or_default();
        if !names.iter().any(|n| n == campaign) {
            names.push(campaign.to_string());
        }
        match output_of(r)? {
            JobOutput::Sweep(mut s) => {
                s.overlap_packed = r.blob.clone();
                sweeps.extend(s.expand());
            }
            JobOutput::Training(t) => trainings.push(t),
            JobOutput::Coopt(c) => coopts.push(c),
            JobOutput::GeneralSweep(g) => generals.push((g, r.provenance.cpu_seconds)),
            JobOutput::GeneralTraining(t) => general_trainings.push(t),
            JobOutput::GeneralCoopt(c) => general_coopts.push(c),
            JobOutput::Noop => {}
        }
    }
    // Sweeps under several simulation settings (the prose-versus-code ablation) are
    // compared side by side; the first setting (the reference code's when present) is the
    // sweep every other section uses.
    let mut groups = ablation::by_setting(sweeps);
    for (_, g) in &mut groups {
        g.sort_by_key(|s| (s.sensor_points, s.weight_points, s.design));
        // Merged sources may deliver a design twice (overlapping parts of a split sweep).
        g.dedup_by_key(|s| (s.sensor_points, s.weight_points, s.design));
    }
    let ablation = ablation::ablation(&groups);
    let sweeps: Vec<SweepOutput> = if groups.is_empty() {
        Vec::new()
    } else {
        groups.swap_remove(0).1
    };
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
    let general_training = general::training_reports(&general_trainings, &generals);
    let general = general::reports(generals);
    let sweep = if sweeps.is_empty() {
        if general.is_empty() {
            missing.push("no sweep results: the sweep section and its figures are left out".into());
        }
        None
    } else {
        let x: Vec<f64> = sweeps.iter().map(|s| s.m_l).collect();
        let y: Vec<f64> = sweeps.iter().map(|s| s.m_ci).collect();
        let baseline = sweeps
            .iter()
            .find(|s| s.l1 == Vec2::new(0.5, 0.5) && s.l2 == Vec2::new(0.5, -0.5))
            .map(summary);
        if baseline.is_none() {
            missing.push("the baseline body (0.5,0.5)/(0.5,-0.5) was not swept".into());
        }
        Some(SweepReport {
            designs: sweeps.len(),
            derived_by_symmetry: sweeps.iter().filter(|s| s.derived_from.is_some()).count(),
            baseline,
            best_ml: summary(best_by(&sweeps, |s| s.m_l).expect("sweeps is not empty")),
            best_mci: summary(best_by(&sweeps, |s| s.m_ci).expect("sweeps is not empty")),
            corr_ml_mci: stats::pearson(&x, &y),
            points: x.into_iter().zip(y).collect(),
        })
    };
    let metrics: BTreeMap<[u64; 4], (f64, f64)> = sweeps
        .iter()
        .map(|s| (key(s.l1, s.l2), (s.m_l, s.m_ci)))
        .collect();
    let mut training = BTreeMap::new();
    let mut methods: Vec<_> = trainings.iter().map(|t| t.method).collect();
    methods.sort();
    methods.dedup();
    for method in methods {
        let runs: Vec<([u64; 4], f64, bool)> = trainings
            .iter()
            .filter(|t| t.method == method)
            .map(|t| (key(t.l1, t.l2), t.result.evals_or_cap(), t.result.censored))
            .collect();
        training.insert(method.name().to_string(), method_report(&runs, &metrics));
    }
    if trainings.is_empty() && general_training.is_empty() {
        missing.push("no training results: the sample-efficiency section is left out".into());
    }
    let general_coopt = general::coopt_reports(general_coopts);
    let coopt = if coopts.is_empty() {
        missing.push("no co-optimization results: that section is left out".into());
        None
    } else {
        Some(coopt_report(&coopts, 4))
    };
    let reproduction = reproduction::build(&reproduction::Inputs {
        sweeps: &sweeps,
        trainings: &trainings,
        coopts: &coopts,
        sweep: sweep.as_ref(),
        training: &training,
        coopt: coopt.as_ref(),
        campaigns: &campaigns,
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
