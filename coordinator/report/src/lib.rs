//! The report of a campaign and its result tables, from stored results alone: the
//! paper's statistics and figures (`report.md`, `report.json` with every number,
//! `figures/`), the claim-by-claim reproduction table, and the tables `coordctl export`
//! writes (`tables/`, CSV, JSON and Parquet) and reads back.
//!
//! Why its own crate: it is the largest part of `coordctl` and needs neither a source
//! nor a command line, so it compiles beside the rest of the tool instead of after it
//! (BENCHMARKS.md, "Build time"), and `coordctl` and the Python package share it. It
//! reads results (`goodbody_coordinator::records`), never a database or a coordinator:
//! gathering them from sources is `coordctl`'s (`gather.rs`).

pub mod ablation;
pub mod document;
pub mod figures;
pub mod general;
pub mod markdown;
pub mod provenance;
pub mod reproduction;
pub mod tables;

use std::path::{Path, PathBuf};

use anyhow::Context;
use goodbody_coordinator::records::{CampaignRecord, ResultRecord, StatusSummary};

/// A Parquet table read back for `--merge`: its file name, the results it holds and
/// the status they make.
#[derive(Debug, Clone)]
pub struct MergedTable {
    /// The file name it was read from.
    pub name: String,
    /// Its results.
    pub records: Vec<ResultRecord>,
    /// Every row a finished job.
    pub status: StatusSummary,
}

/// Everything the sources and the tables hold, merged.
#[derive(Debug, Clone)]
pub struct Gathered {
    /// Every job's result once.
    pub records: Vec<ResultRecord>,
    /// The statuses added up.
    pub status: StatusSummary,
    /// Each source's provenance: the tables first, then the sources, as they are read.
    pub provenance: Vec<provenance::SourceProvenance>,
}

/// What a database adds to its results' provenance.
#[derive(Debug, Clone, Default)]
pub struct Stored {
    /// Its campaigns.
    pub campaigns: Vec<CampaignRecord>,
    /// When its first and last result were stored, ms since the epoch.
    pub span: Option<(i64, i64)>,
}

/// A path's last component, as a report names its sources.
pub fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Writes the report of what was gathered (coordctl's `gather`) from `tables_read`
/// tables and sources into `out`; returns the `report.md` path.
pub async fn write_gathered(
    gathered: Gathered,
    tables_read: usize,
    out: &Path,
) -> anyhow::Result<PathBuf> {
    let caveat = (tables_read > 0).then(|| {
        format!(
            "{tables_read} of the merged sources are Parquet tables, which hold finished runs only: jobs of those parts that never finished are not counted above (check each part's status before exporting it)"
        )
    });
    let Gathered {
        records,
        status,
        provenance: origins,
    } = gathered;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out_owned = out.to_path_buf();
    // Figures redraw trajectories and encode images: CPU work, off the async runtime.
    let report = tokio::task::spawn_blocking(move || -> anyhow::Result<document::Report> {
        let mut report = document::analyze(&records, &status)?;
        report.completeness.caveats.extend(caveat);
        report.provenance = Some(provenance::report(origins));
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
