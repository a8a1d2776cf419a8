//! `coordctl compare-reference DIR`: a campaign's results against the paper's reference
//! repository's published outputs (a checkout of github.com/jpp46/ARXIV2021, or any part
//! of its output folders), for anyone reproducing the study:
//! - `metrics/N.csv` (N = design + 1; lines `l1x\tl1y`, `l2x\tl2y`, `M_L\tM_CI`): the
//!   per-design metrics against our sweep's, with the difference in policies of `g_4`;
//! - `<method>/design-N_seed-S.csv` (the reference's log after every optimizer step:
//!   `evals, mean, best, worst, success num`): evaluations to success (the first row
//!   solving all four, else 500) against our reference-protocol runs, per method pooled
//!   and per design (Mann–Whitney);
//! - `borg_moea/seed-S.csv` and `borg_moea_fixed/seed-S.csv` (the same log of Borg runs):
//!   against our co-optimization and fixed-baseline runs.
//!
//! The reference's random streams are Julia's, so runs compare by distribution; the
//! sweep's metrics are deterministic and compare design by design.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use clap::Args;
use goodbody_common::engine::Engine;
use goodbody_common::job::training::REFERENCE_EVALS;
use goodbody_common::job::JobOutput;
use goodbody_common::optim::Method;
use goodbody_common::sim::SimParams;
use goodbody_common::stats;
use serde::Serialize;

use crate::args::SourceArgs;

mod metrics;
use crate::output::Output;
pub use metrics::MetricsComparison;

/// Arguments of `coordctl compare-reference`.
#[derive(Debug, Args)]
pub struct CompareReferenceArgs {
    /// A checkout (or partial copy) of the reference repository's output folders.
    pub dir: PathBuf,
    /// Where our results are.
    #[command(flatten)]
    pub source: SourceArgs,
    /// More of our results: databases, or training tables in Parquet (as `report --merge`).
    #[arg(long, value_name = "DB")]
    pub merge: Vec<PathBuf>,
    /// Instead of reading our sweep, sweep every design of the reference's `metrics/` on
    /// this machine with this engine (for example `julia-order`) and compare only those
    /// metrics; no campaign is read.
    #[arg(long, value_enum, value_name = "ENGINE")]
    pub recompute: Option<Engine>,
    /// With `--recompute julia-order`: the fusion choices of the reference's order of
    /// operations to measure instead of the engine's own, one row each — names such as
    /// `r0-b0-e1` (reduction, BLAS rotation, Euler: unfused 0 or fused 1), or `all`.
    #[arg(long, requires = "recompute", value_name = "FUSION")]
    pub fusion: Vec<String>,
}

/// One method's or variant's distributions of evaluations to success.
#[derive(Debug, Serialize)]
pub struct RunsComparison {
    /// The method or variant.
    pub name: String,
    /// Our runs and their mean.
    pub ours: (usize, f64),
    /// The reference's runs and their mean.
    pub theirs: (usize, f64),
    /// Runs that solve all four: ours, theirs.
    pub successes: (usize, usize),
    /// Two-sided Mann–Whitney p of the pooled runs.
    pub p: Option<f64>,
    /// Designs with runs on both sides, and of those the designs whose runs differ at p < 0.05.
    pub designs: Option<(usize, usize)>,
}

/// What `coordctl compare-reference` prints.
#[derive(Debug, Serialize)]
pub struct Comparison {
    /// The sweep's metrics, design by design (one row per arithmetic with `--fusions`).
    pub metrics: Vec<MetricsComparison>,
    /// Training, per method.
    pub training: Vec<RunsComparison>,
    /// Borg, per variant.
    pub coopt: Vec<RunsComparison>,
}

/// The evaluations to success of a reference log: the first row solving all four, else
/// the budget.
fn log_success(path: &Path) -> anyhow::Result<f64> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    for (n, line) in text.lines().enumerate().skip(1) {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != 5 {
            anyhow::bail!(
                "{} line {}: expected 5 cells, found {}",
                path.display(),
                n + 1,
                cells.len()
            );
        }
        let bad = |what: &str| anyhow!("{} line {}: {what} is not a number", path.display(), n + 1);
        let evals: f64 = cells[0].parse().map_err(|_| bad("evals"))?;
        let solved: u32 = cells[4].parse().map_err(|_| bad("success num"))?;
        if solved == 4 {
            return Ok(evals);
        }
    }
    Ok(REFERENCE_EVALS as f64)
}

/// `name-N_seed-S.csv` or `seed-S.csv`: (N, S).
fn numbers(file: &str) -> Option<(Option<usize>, u64)> {
    let stem = file.strip_suffix(".csv")?;
    match stem.strip_prefix("design-") {
        Some(rest) => {
            let (n, s) = rest.split_once("_seed-")?;
            Some((Some(n.parse().ok()?), s.parse().ok()?))
        }
        None => Some((None, stem.strip_prefix("seed-")?.parse().ok()?)),
    }
}

/// The logs of a folder, `design-N_seed-S.csv` (with N) or `seed-S.csv` (without), in
/// file-name order; other files are passed over.
fn logs(dir: &Path) -> anyhow::Result<Vec<(Option<usize>, PathBuf)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if let Some((n, _seed)) = numbers(name) {
            out.push((n, p));
        }
    }
    out.sort();
    Ok(out)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn runs(
    name: &str,
    ours: &[f64],
    theirs: &[f64],
    designs: Option<(usize, usize)>,
    cap: f64,
) -> RunsComparison {
    RunsComparison {
        name: name.into(),
        ours: (ours.len(), mean(ours)),
        theirs: (theirs.len(), mean(theirs)),
        successes: (
            ours.iter().filter(|&&e| e < cap).count(),
            theirs.iter().filter(|&&e| e < cap).count(),
        ),
        p: stats::mann_whitney(ours, theirs).map(|m| m.p),
        designs,
    }
}

/// Runs `coordctl compare-reference`.
pub async fn run(args: &CompareReferenceArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    if !args.dir.is_dir() {
        anyhow::bail!(
            "{}: not a folder (a checkout of the reference repository)",
            args.dir.display()
        );
    }
    let references = metrics::read_all(&args.dir)?;
    if let Some(engine) = args.recompute {
        let c = Comparison {
            metrics: metrics::recompute(engine, &args.fusion, references).await?,
            training: Vec::new(),
            coopt: Vec::new(),
        };
        return print(out, &c);
    }
    // Our results, as `report` gathers them.
    let (mut sources, tables) = crate::gather::open_merged(&args.source, &args.merge).await?;
    let records = crate::gather::gather(&mut sources, tables).await?.records;
    let (mut sweep, mut training, mut coopt) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    for r in &records {
        match goodbody_report::tables::output_of(r)? {
            JobOutput::Sweep(s) => {
                for d in s.expand() {
                    if d.sensor_points == 9
                        && d.weight_points == 121
                        && d.params == SimParams::reference()
                    {
                        sweep.insert(d.design, (d.m_l, d.m_ci, d.g[4]));
                    }
                }
            }
            JobOutput::Training(t) if t.result.censored_as == Some(REFERENCE_EVALS) => training
                .entry(t.method)
                .or_insert_with(BTreeMap::new)
                .entry(t.design)
                .or_insert_with(Vec::new)
                .push(t.result.evals_or_cap()),
            JobOutput::Coopt(c) => coopt
                .entry(c.variant.name().to_string())
                .or_insert_with(Vec::new)
                .push(c.result.evals_or_cap(4)),
            _ => {}
        }
    }

    // The metrics, design by design.
    let metrics = vec![metrics::compare("campaign", &references, |d| {
        sweep.get(&d).copied()
    })];

    // Training, per method.
    let mut training_rows = Vec::new();
    for method in Method::ALL.into_iter().filter(|m| m.is_single_objective()) {
        let dir = args.dir.join(method.name());
        if !dir.is_dir() {
            continue;
        }
        let mut theirs: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for (n, p) in logs(&dir)? {
            if let Some(n) = n.filter(|&n| n >= 1) {
                theirs.entry(n - 1).or_default().push(log_success(&p)?);
            }
        }
        let ours = training.get(&method).cloned().unwrap_or_default();
        let both: Vec<usize> = theirs
            .keys()
            .filter(|d| ours.contains_key(d))
            .copied()
            .collect();
        let differ = both
            .iter()
            .filter(|d| stats::mann_whitney(&ours[d], &theirs[d]).is_some_and(|m| m.p < 0.05))
            .count();
        let flat = |m: &BTreeMap<usize, Vec<f64>>, only: Option<&[usize]>| -> Vec<f64> {
            m.iter()
                .filter(|(d, _)| only.is_none_or(|o| o.contains(d)))
                .flat_map(|(_, v)| v.iter().copied())
                .collect()
        };
        training_rows.push(runs(
            method.name(),
            &flat(&ours, Some(&both)),
            &flat(&theirs, Some(&both)),
            Some((both.len(), differ)),
            REFERENCE_EVALS as f64,
        ));
    }

    // Borg, per variant.
    let mut coopt_rows = Vec::new();
    for (folder, variant) in [("borg_moea", "coopt"), ("borg_moea_fixed", "baseline")] {
        let dir = args.dir.join(folder);
        if !dir.is_dir() {
            continue;
        }
        let mut theirs = Vec::new();
        for (n, p) in logs(&dir)? {
            if n.is_none() {
                theirs.push(log_success(&p)?);
            }
        }
        let ours = coopt.get(variant).cloned().unwrap_or_default();
        coopt_rows.push(runs(variant, &ours, &theirs, None, REFERENCE_EVALS as f64));
    }

    let c = Comparison {
        metrics,
        training: training_rows,
        coopt: coopt_rows,
    };
    print(out, &c)
}

/// Prints a comparison: one line per metrics row, then the runs.
fn print(out: &mut Output<'_>, c: &Comparison) -> anyhow::Result<()> {
    out.print(c, |w, c| {
        for m in &c.metrics {
            metrics::print_row(w, m)?;
        }
        for (title, rows) in [("training (evaluations to success)", &c.training), ("co-optimization (evaluations to success)", &c.coopt)] {
            if rows.is_empty() {
                continue;
            }
            writeln!(w, "{title}:")?;
            for r in rows.iter() {
                let p = r.p.map_or_else(|| "no test".to_string(), |p| format!("Mann-Whitney p = {p:.3}"));
                let d = r.designs.map(|(n, k)| format!("; {k} of {n} designs differ at p < 0.05")).unwrap_or_default();
                writeln!(w, "  {}: ours {} runs, mean {:.1}, {} solve; theirs {} runs, mean {:.1}, {} solve; {p}{d}", r.name, r.ours.0, r.ours.1, r.successes.0, r.theirs.0, r.theirs.1, r.successes.1)?;
            }
        }
        Ok(())
    })
}
