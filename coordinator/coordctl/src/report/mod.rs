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

use crate::source::Source;
use goodbody_coordinator::records::{GroupBy, ResultRecord, StatusSummary};

/// Writes the report of everything the sources and the result tables hold, merged, into
/// `out`; returns the `report.md` path. A table is a Parquet training table's results and
/// status (`tables::read`).
pub async fn write(
    sources: &mut [Source],
    tables: Vec<(Vec<ResultRecord>, StatusSummary)>,
    out: &Path,
) -> anyhow::Result<PathBuf> {
    let mut records = Vec::new();
    let mut status: Option<StatusSummary> = None;
    let mut seen = std::collections::BTreeSet::new();
    for (rows, s) in tables {
        records.extend(rows.into_iter().filter(|r| seen.insert(r.job_key.clone())));
        status = Some(match status {
            None => s,
            Some(mut merged) => {
                merged.merge(&s);
                merged
            }
        });
    }
    for src in sources.iter_mut() {
        // A job's key names its campaign and identity: the same job from two files counts once.
        records.extend(
            src.export(None)
                .await?
                .into_iter()
                .filter(|r| seen.insert(r.job_key.clone())),
        );
        let s = src.status(GroupBy::Phase).await?;
        status = Some(match status {
            None => s,
            Some(mut merged) => {
                merged.merge(&s);
                merged
            }
        });
    }
    let status = status.context("a report needs at least one source")?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out_owned = out.to_path_buf();
    // Figures redraw trajectories and encode images: CPU work, off the async runtime.
    let report = tokio::task::spawn_blocking(move || -> anyhow::Result<document::Report> {
        let mut report = document::analyze(&records, &status)?;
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
