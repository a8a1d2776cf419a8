//! The per-design metrics of `compare-reference`: the reference's `metrics/N.csv` against
//! a campaign's sweep, or against sweeps recomputed here with a chosen engine — the
//! measurement of how close an arithmetic comes to the reference's own bits
//! (`--recompute julia-order --fusion all`).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use goodbody_common::arithmetic::Arithmetic;
use goodbody_common::engine::Engine;
use goodbody_common::julia_order::Fusion;
use goodbody_common::sim::SimParams;
use goodbody_common::sweep::{sweep_design_in, Grid};
use serde::Serialize;

/// Policies per design on the paper's grid.
const POLICIES: f64 = 14_641.0;

/// One reference file: the design (N − 1), its `M_L` and `M_CI`.
#[derive(Debug, Clone, Copy)]
pub struct Reference {
    design: usize,
    m_l: f64,
    m_ci: f64,
}

/// The metrics comparison of one source of our metrics.
#[derive(Debug, Default, Serialize)]
pub struct MetricsComparison {
    /// How our metrics were obtained: `campaign`, or the engine (and fusion) that
    /// recomputed them here.
    pub ours: String,
    /// Reference designs read that we have metrics for.
    pub designs: usize,
    /// Of those, designs whose M_L and M_CI are ours exactly.
    pub identical: usize,
    /// Designs whose `g_4` (the policies solving all four) is ours, whatever `M_CI`'s
    /// denominator (the policies solving at least one) says.
    pub g4_identical: usize,
    /// |g_4 ours − g_4 theirs| in policies: median, 90th percentile, largest.
    pub g4_difference: Option<[u64; 3]>,
    /// Total |g_4 ours − g_4 theirs| over the designs, in policies.
    pub g4_difference_total: u64,
    /// The design with the largest difference, with ours and theirs.
    pub largest: Option<(usize, u64, u64)>,
    /// Reference files without a design of ours.
    pub unmatched: usize,
    /// Every design whose `g_4` differs: (design, ours, theirs).
    pub g4_differing: Vec<(usize, u64, u64)>,
}

/// The reference's `metrics/N.csv`: (design, M_L, M_CI).
fn read_one(path: &Path) -> anyhow::Result<Reference> {
    let n: usize = path
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.parse().ok())
        .filter(|&n| n >= 1)
        .ok_or_else(|| anyhow!("{}: not metrics/N.csv with N ≥ 1", path.display()))?;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let line = text
        .lines()
        .nth(2)
        .ok_or_else(|| anyhow!("{}: no third line (M_L, M_CI)", path.display()))?;
    let mut cells = line.split_whitespace().map(str::parse::<f64>);
    match (cells.next(), cells.next()) {
        (Some(Ok(m_l)), Some(Ok(m_ci))) => Ok(Reference {
            design: n - 1,
            m_l,
            m_ci,
        }),
        _ => Err(anyhow!("{} line 3: expected M_L and M_CI", path.display())),
    }
}

/// Every `metrics/*.csv` of a checkout, in file-name order (none without the folder).
pub fn read_all(dir: &Path) -> anyhow::Result<Vec<Reference>> {
    let metrics_dir = dir.join("metrics");
    if !metrics_dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(&metrics_dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    files.iter().map(|f| read_one(f)).collect()
}

/// The reference's metrics against ours, `ours(design)` = `(M_L, M_CI, g_4)`.
pub fn compare(
    label: &str,
    references: &[Reference],
    ours: impl Fn(usize) -> Option<(f64, f64, u64)>,
) -> MetricsComparison {
    let mut m = MetricsComparison {
        ours: label.to_string(),
        ..MetricsComparison::default()
    };
    let mut diffs = Vec::new();
    for r in references {
        let Some((our_ml, our_mci, our_g4)) = ours(r.design) else {
            m.unmatched += 1;
            continue;
        };
        m.designs += 1;
        if our_ml == r.m_l && our_mci == r.m_ci {
            m.identical += 1;
        }
        let their_g4 = (r.m_l * POLICIES).round() as u64;
        let d = our_g4.abs_diff(their_g4);
        m.g4_identical += (d == 0) as usize;
        if d != 0 {
            m.g4_differing.push((r.design, our_g4, their_g4));
        }
        if m.largest.is_none_or(|(_, a, b)| d > a.abs_diff(b)) {
            m.largest = Some((r.design, our_g4, their_g4));
        }
        diffs.push(d);
    }
    diffs.sort_unstable();
    m.g4_difference_total = diffs.iter().sum();
    if !diffs.is_empty() {
        let at = |q: f64| diffs[((diffs.len() - 1) as f64 * q).round() as usize];
        m.g4_difference = Some([at(0.5), at(0.9), diffs[diffs.len() - 1]]);
    }
    m
}

/// Sweeps every referenced design of the paper's grid here, with `engine` (or with the
/// named fusions of the reference order), and compares. CPU work runs on the blocking
/// pool, the designs in parallel on rayon's.
pub async fn recompute(
    engine: Engine,
    fusions: &[String],
    references: Vec<Reference>,
) -> anyhow::Result<Vec<MetricsComparison>> {
    let mut arithmetics = Vec::new();
    for name in fusions {
        if !matches!(engine.arithmetic(), Arithmetic::Julia(_)) {
            anyhow::bail!(
                "--fusion: only the julia-order engines have fusion choices, not {}",
                engine.name()
            );
        }
        let chosen = if name == "all" {
            Fusion::ALL.to_vec()
        } else {
            vec![Fusion::parse(name).ok_or_else(|| {
                anyhow!("--fusion {name}: expected `all` or a name such as r0-b0-e1 (each digit 0 or 1)")
            })?]
        };
        for f in chosen {
            arithmetics.push((
                format!("{} {}", engine.name(), f.name()),
                Arithmetic::Julia(f),
            ));
        }
    }
    if arithmetics.is_empty() {
        arithmetics.push((engine.name().to_string(), engine.arithmetic()));
    }
    let kernel = engine.kernel_isa();
    tokio::task::spawn_blocking(move || {
        let grid = Grid::paper();
        let params = SimParams::reference();
        let mut rows = Vec::new();
        for (label, arithmetic) in arithmetics {
            let mut swept = std::collections::BTreeMap::new();
            for r in &references {
                let Ok(design) = grid.design(r.design) else {
                    continue;
                };
                let s = sweep_design_in(arithmetic, kernel, &design, &grid, &params);
                swept.insert(r.design, (s.m_l, s.m_ci, s.g[4]));
            }
            rows.push(compare(&label, &references, |d| swept.get(&d).copied()));
        }
        rows
    })
    .await
    .context("the recomputation stopped")
}

/// One metrics row as text.
pub fn print_row(w: &mut dyn Write, m: &MetricsComparison) -> std::io::Result<()> {
    writeln!(
        w,
        "per-design metrics ({}): {} designs compared, {} identical (M_L and M_CI), {} with the same g_4, {} reference files without a design of ours",
        m.ours, m.designs, m.identical, m.g4_identical, m.unmatched
    )?;
    if let Some([med, p90, max]) = m.g4_difference {
        writeln!(
            w,
            "  |g_4 ours - theirs|: median {med}, 90th percentile {p90}, largest {max}, total {} policies of 14,641 per design",
            m.g4_difference_total
        )?;
    }
    if let Some((d, a, b)) = m.largest {
        writeln!(w, "  largest on design {d}: ours {a}, theirs {b}")?;
    }
    Ok(())
}
