//! `coordctl report`: the paper's statistics and figures, recomputed from a campaign's
//! stored results — `report.md`, `report.json` (every number) and `figures/`.

pub mod ablation;
pub mod analysis;
pub mod document;
pub mod figures;
pub mod general;
pub mod live;
pub mod markdown;
pub mod reproduction;

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::args::SourceArgs;
use crate::source::Source;
use goodbody_coordinator::records::{GroupBy, ResultRecord, StatusSummary};

/// The sources a command's flags name: the database or coordinator of `source`, then
/// each `--merge` file — a database, or (ending in `.parquet`) a training table read back
/// with its status (`tables::read`), a part's committed per-job results.
#[allow(clippy::type_complexity)]
pub async fn open_merged(
    source: &SourceArgs,
    merge: &[PathBuf],
) -> anyhow::Result<(Vec<Source>, Vec<(Vec<ResultRecord>, StatusSummary)>)> {
    let mut sources = vec![Source::open_to_read(source).await?];
    let mut tables = Vec::new();
    for path in merge {
        let named = |e: anyhow::Error| anyhow::anyhow!("--merge {}: {e:#}", path.display());
        if path.extension().is_some_and(|e| e == "parquet") {
            let table = crate::tables::read::from_parquet(path).map_err(named)?;
            tables.push(crate::tables::read::training_records(&table).map_err(named)?);
        } else {
            sources.push(Source::read_only(path).await.map_err(named)?);
        }
    }
    Ok((sources, tables))
}

/// Everything the result tables and the sources hold, merged: a job's key names its
/// campaign and identity, so the same job from two places counts once (the tables'
/// rows first); the statuses add up.
pub async fn gather(
    sources: &mut [Source],
    tables: Vec<(Vec<ResultRecord>, StatusSummary)>,
) -> anyhow::Result<(Vec<ResultRecord>, StatusSummary)> {
    let mut records = Vec::new();
    let mut status: Option<StatusSummary> = None;
    let mut seen = std::collections::BTreeSet::new();
    let mut add = |rows: Vec<ResultRecord>, s: StatusSummary| {
        records.extend(rows.into_iter().filter(|r| seen.insert(r.job_key.clone())));
        status = Some(match status.take() {
            None => s,
            Some(mut merged) => {
                merged.merge(&s);
                merged
            }
        });
    };
    for (rows, s) in tables {
        add(rows, s);
    }
    for src in sources.iter_mut() {
        let rows = src.export(None).await?;
        add(rows, src.status(GroupBy::Phase).await?);
    }
    let status = status.context("a report needs at least one source")?;
    Ok((records, status))
}

/// Writes the report of everything the sources and the result tables hold, merged, into
/// `out`; returns the `report.md` path.
pub async fn write(
    sources: &mut [Source],
    tables: Vec<(Vec<ResultRecord>, StatusSummary)>,
    out: &Path,
) -> anyhow::Result<PathBuf> {
    let caveat = (!tables.is_empty()).then(|| {
        format!(
            "{} of the merged sources are Parquet tables, which hold finished runs only: jobs of those parts that never finished are not counted above (check each part's status before exporting it)",
            tables.len()
        )
    });
    let (records, status) = gather(sources, tables).await?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out_owned = out.to_path_buf();
    // Figures redraw trajectories and encode images: CPU work, off the async runtime.
    let report = tokio::task::spawn_blocking(move || -> anyhow::Result<document::Report> {
        let mut report = document::analyze(&records, &status)?;
        report.completeness.caveats.extend(caveat);
        report.figures = figures::render_all(&report, &out_owned.join("figures"))?;
        Ok(report)
    })
    .await??;
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    let md = out.join("report.md");
    std::fs::write(&md, markdown::render(&report))?;
    Ok(md)
}
