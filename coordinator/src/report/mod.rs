//! `coordctl report`: the paper's statistics and figures, recomputed from a campaign's
//! stored results — `report.md`, `report.json` (every number) and `figures/`.

pub mod analysis;
pub mod figures;
pub mod markdown;

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::client::Source;
use crate::records::GroupBy;

/// Writes the report of everything `src` holds into `out`; returns the `report.md` path.
pub async fn write(src: &mut Source, out: &Path) -> anyhow::Result<PathBuf> {
    let records = src.export(None).await?;
    let status = src.status(GroupBy::Phase).await?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out_owned = out.to_path_buf();
    // Figures redraw trajectories and encode images: CPU work, off the async runtime.
    let report = tokio::task::spawn_blocking(move || -> anyhow::Result<analysis::Report> {
        let mut report = analysis::analyze(&records, &status)?;
        report.figures = figures::render_all(&report, &out_owned.join("figures"))?;
        Ok(report)
    })
    .await??;
    std::fs::write(out.join("report.json"), serde_json::to_string_pretty(&report)? + "\n")?;
    let md = out.join("report.md");
    std::fs::write(&md, markdown::render(&report))?;
    Ok(md)
}
