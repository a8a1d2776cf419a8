//! The prose-versus-code ablation (issue 19, model.md §1): the same designs swept under
//! several simulation settings, side by side — each setting's baseline, best designs and
//! `M_L`–`M_CI` correlation, how each metric moves against the first setting's, and what
//! the sample can and cannot say about where the paper's numbers came from.
//!
//! A sample can rule a setting out (its best `M_L` on the sample already exceeds the
//! paper's, and a full sweep can only find more), never in: the verdicts say which.

use std::collections::BTreeMap;

use goodbody_common::job::SweepOutput;
use goodbody_common::sim::{SimParams, Vec2};
use goodbody_common::stats::{self, Correlation};
use serde::Serialize;

use super::reproduction::{PAPER_BASELINE_G, PAPER_BEST_MCI, PAPER_BEST_ML};
use goodbody_common::analysis::{best_by, key, summary, DesignSummary};

/// One simulation setting's sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingReport {
    /// Euler time step.
    pub dt: f64,
    /// Euler steps.
    pub steps: u32,
    /// Simulated time, `dt × steps`.
    pub horizon: f64,
    /// Designs with results under this setting.
    pub designs: usize,
    /// Euler steps the sweep executed (its cost; derived designs cost none).
    pub euler_steps: u64,
    /// The baseline body, when in the sample.
    pub baseline: Option<DesignSummary>,
    /// Whether the baseline's `g` is the paper's exactly.
    pub baseline_is_paper: Option<bool>,
    /// Highest `M_L` of the sample.
    pub best_ml: DesignSummary,
    /// Highest `M_CI` of the sample.
    pub best_mci: DesignSummary,
    /// Whether the two best designs are one design (or images of one under the
    /// symmetries: they have equal `M_L` and `M_CI`).
    pub same_best: bool,
    /// `M_L` against `M_CI` over the sample.
    pub corr_ml_mci: Option<Correlation>,
    /// This setting's `M_L` against the first setting's, over the shared designs.
    pub ml_vs_first: Option<Correlation>,
    /// Likewise `M_CI`.
    pub mci_vs_first: Option<Correlation>,
    /// What the sample says of the paper's best `M_L` under this setting.
    pub verdict: String,
}

/// One design under every setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AblationRow {
    /// Design index.
    pub design: usize,
    /// Sensor 1 offset.
    #[serde(with = "goodbody_common::sim::pair")]
    pub l1: Vec2,
    /// Sensor 2 offset.
    #[serde(with = "goodbody_common::sim::pair")]
    pub l2: Vec2,
    /// `M_L` per setting, in the settings' order.
    pub m_l: Vec<f64>,
    /// `M_CI` per setting.
    pub m_ci: Vec<f64>,
}

/// The ablation section: present when sweeps of one grid ran under more than one setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AblationReport {
    /// The settings, the reference code's first when present, then by step and length.
    pub settings: Vec<SettingReport>,
    /// Designs swept under every setting, by design.
    pub rows: Vec<AblationRow>,
}

/// Splits the sweep results by their simulation setting: the reference code's first when
/// present, then by `dt` and steps.
pub fn by_setting(sweeps: Vec<SweepOutput>) -> Vec<(SimParams, Vec<SweepOutput>)> {
    let mut groups: Vec<(SimParams, Vec<SweepOutput>)> = Vec::new();
    for s in sweeps {
        match groups.iter_mut().find(|(p, _)| *p == s.params) {
            Some((_, v)) => v.push(s),
            None => groups.push((s.params, vec![s])),
        }
    }
    groups.sort_by(|(a, _), (b, _)| {
        let r = SimParams::reference();
        (*b == r)
            .cmp(&(*a == r))
            .then(a.dt.total_cmp(&b.dt))
            .then(a.steps.cmp(&b.steps))
    });
    groups
}

/// The ablation of settings side by side; `None` with fewer than two settings.
pub fn ablation(groups: &[(SimParams, Vec<SweepOutput>)]) -> Option<AblationReport> {
    if groups.len() < 2 {
        return None;
    }
    let maps: Vec<BTreeMap<[u64; 4], &SweepOutput>> = groups
        .iter()
        .map(|(_, v)| v.iter().map(|s| (key(s.l1, s.l2), s)).collect())
        .collect();
    let shared: Vec<&SweepOutput> = groups[0]
        .1
        .iter()
        .filter(|s| maps.iter().all(|m| m.contains_key(&key(s.l1, s.l2))))
        .collect();
    let mut rows: Vec<AblationRow> = shared
        .iter()
        .map(|s| {
            let k = key(s.l1, s.l2);
            AblationRow {
                design: s.design,
                l1: s.l1,
                l2: s.l2,
                m_l: maps.iter().map(|m| m[&k].m_l).collect(),
                m_ci: maps.iter().map(|m| m[&k].m_ci).collect(),
            }
        })
        .collect();
    rows.sort_by_key(|r| r.design);
    let column = |i: usize, f: fn(&AblationRow) -> &Vec<f64>| -> Vec<f64> {
        rows.iter().map(|r| f(r)[i]).collect()
    };
    let settings = groups
        .iter()
        .enumerate()
        .map(|(i, (p, v))| {
            let baseline = v
                .iter()
                .find(|s| s.l1 == Vec2::new(0.5, 0.5) && s.l2 == Vec2::new(0.5, -0.5))
                .map(summary);
            let best_ml = best_by(v, |s| s.m_l).expect("a group has results");
            let best_mci = best_by(v, |s| s.m_ci).expect("a group has results");
            let x: Vec<f64> = v.iter().map(|s| s.m_l).collect();
            let y: Vec<f64> = v.iter().map(|s| s.m_ci).collect();
            let paper_grid = v[0].weight_points == 121 && v[0].sensor_points == 9;
            SettingReport {
                dt: p.dt,
                steps: p.steps,
                horizon: p.dt * f64::from(p.steps),
                designs: v.len(),
                euler_steps: v.iter().map(|s| s.steps_executed).sum(),
                baseline_is_paper: baseline
                    .as_ref()
                    .filter(|_| paper_grid)
                    .map(|b| b.g == PAPER_BASELINE_G),
                baseline,
                same_best: best_ml.m_l == best_mci.m_l && best_ml.m_ci == best_mci.m_ci,
                best_ml: summary(best_ml),
                best_mci: summary(best_mci),
                corr_ml_mci: stats::pearson(&x, &y),
                ml_vs_first: stats::pearson(&column(0, |r| &r.m_l), &column(i, |r| &r.m_l)),
                mci_vs_first: stats::pearson(&column(0, |r| &r.m_ci), &column(i, |r| &r.m_ci)),
                verdict: verdict(
                    best_ml.m_l,
                    best_mci.m_ci,
                    best_ml.m_l == best_mci.m_l && best_ml.m_ci == best_mci.m_ci,
                    paper_grid,
                ),
            }
        })
        .collect();
    Some(AblationReport { settings, rows })
}

/// What a sample's best `M_L` says of the paper's: a best above it rules the setting out
/// (a full sweep's best can only be higher); anything else leaves the question open. The
/// best `M_CI` and whether one design holds both bests (the paper's are two) follow.
fn verdict(best_ml: f64, best_mci: f64, same_best: bool, paper_grid: bool) -> String {
    if !paper_grid {
        return "not the paper's grids: not compared".into();
    }
    let rest = format!(
        "; best M_CI {best_mci:.4} against the paper's {PAPER_BEST_MCI}, held by {} (the paper's: two different designs)",
        if same_best { "the best-M_L design too" } else { "another design than the best M_L" }
    );
    format!("{}{rest}", ml_verdict(best_ml))
}

fn ml_verdict(best_ml: f64) -> String {
    if best_ml > PAPER_BEST_ML + 0.0005 {
        format!("ruled out: the sample's best M_L {best_ml:.4} already exceeds the paper's {PAPER_BEST_ML} (a full sweep can only find more)")
    } else if (best_ml - PAPER_BEST_ML).abs() <= 0.0005 {
        format!("consistent: the sample's best M_L {best_ml:.4} is the paper's {PAPER_BEST_ML} (a full sweep could still find more)")
    } else {
        format!("open: the sample's best M_L {best_ml:.4} is below the paper's {PAPER_BEST_ML}; only a full sweep can say")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use goodbody_common::sweep::{DesignSweep, Grid};

    fn output(design: usize, params: SimParams, g: [u64; 5]) -> SweepOutput {
        let grid = Grid::paper();
        let d = grid.design(design).unwrap();
        let mut overlap = Vec::new();
        for (k, &n) in g.iter().enumerate() {
            overlap.extend(std::iter::repeat_n(k as u8, n as usize));
        }
        let r = DesignSweep::from_overlap(121, overlap, 1000);
        SweepOutput::new(design, &d, &grid, &params, &r)
    }

    #[test]
    fn settings_are_compared_on_their_shared_designs_with_verdicts() {
        let prose = SimParams::paper_prose();
        let r = SimParams::reference();
        let sweeps = vec![
            output(6552, prose, [12000, 100, 100, 441, 2000]),
            output(6552, r, PAPER_BASELINE_G),
            output(79, r, [12303, 345, 220, 256, 1517]),
            output(79, prose, [12000, 441, 100, 100, 2000]),
            output(80, prose, [14641, 0, 0, 0, 0]),
        ];
        let groups = by_setting(sweeps);
        assert_eq!(groups[0].0, r, "the reference code's setting comes first");
        let a = ablation(&groups).unwrap();
        assert_eq!(a.rows.len(), 2, "design 80 is swept under one setting only");
        assert_eq!(a.rows[0].design, 79);
        assert_eq!(a.settings[0].baseline_is_paper, Some(true));
        assert_eq!(a.settings[1].baseline_is_paper, Some(false));
        assert_eq!(a.settings[1].designs, 3);
        assert_eq!(a.settings[1].euler_steps, 3000);
        assert!(
            a.settings[0].verdict.starts_with("open"),
            "{}",
            a.settings[0].verdict
        );
        assert!(
            a.settings[1].verdict.starts_with("ruled out"),
            "{}",
            a.settings[1].verdict
        );
        assert_eq!(
            a.settings[1].best_ml.design, 79,
            "the lowest index on a tie"
        );
        assert_eq!(
            (a.settings[1].horizon, a.settings[0].horizon),
            (10_000.0, 500.0)
        );
        assert!(ablation(&groups[..1]).is_none());
    }
}
