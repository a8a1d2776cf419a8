//! `coordctl report`: the paper's statistics and figures, recomputed from a campaign's
//! stored results — `report.md`, `report.json` (every number) and `figures/`.

pub mod ablation;
pub mod document;
pub mod figures;
pub mod general;
pub mod markdown;
pub mod provenance;
pub mod reproduction;

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::args::SourceArgs;
use crate::source::{file_name, Source};
use goodbody_coordinator::records::{GroupBy, ResultRecord, StatusSummary};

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

/// The sources a command's flags name: the database or coordinator of `source` (none
/// when only `--merge` files are named), then each `--merge` file — a database, or
/// (ending in `.parquet`) a table read back with its status (`tables::read`): a
/// training table, or a results archive of any phase.
pub async fn open_merged(
    source: &SourceArgs,
    merge: &[PathBuf],
) -> anyhow::Result<(Vec<Source>, Vec<MergedTable>)> {
    let tables_only = source.db.is_none() && source.conn.url().is_none() && !merge.is_empty();
    let mut sources = Vec::new();
    if !tables_only {
        sources.push(Source::open_to_read(source).await?);
    }
    let mut tables = Vec::new();
    for path in merge {
        let named = |e: anyhow::Error| anyhow::anyhow!("--merge {}: {e:#}", path.display());
        if path.extension().is_some_and(|e| e == "parquet") {
            let table = crate::tables::read::from_parquet(path).map_err(named)?;
            let (records, status) = crate::tables::read::records(&table).map_err(named)?;
            tables.push(MergedTable {
                name: file_name(path),
                records,
                status,
            });
        } else {
            sources.push(Source::read_only(path).await.map_err(named)?);
        }
    }
    Ok((sources, tables))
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

/// Everything the result tables and the sources hold, merged: a job's key names its
/// campaign and identity, so the same job from two places counts once (the tables'
/// rows first); the statuses add up.
pub async fn gather(sources: &mut [Source], tables: Vec<MergedTable>) -> anyhow::Result<Gathered> {
    let mut records = Vec::new();
    let mut status: Option<StatusSummary> = None;
    let mut seen = std::collections::BTreeSet::new();
    let mut origins = Vec::new();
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
    for t in tables {
        origins.push(provenance::source(&t.name, "table", &t.records, None));
        add(t.records, t.status);
    }
    for src in sources.iter_mut() {
        let rows = src.export(None).await?;
        let stored = src.stored().await?;
        let kind = if stored.is_some() {
            "database"
        } else {
            "coordinator"
        };
        origins.push(provenance::source(
            &src.name(),
            kind,
            &rows,
            stored.as_ref(),
        ));
        add(rows, src.status(GroupBy::Phase).await?);
    }
    let status = status.context("a report needs at least one source")?;
    Ok(Gathered {
        records,
        status,
        provenance: origins,
    })
}

/// Writes the report of everything the sources and the result tables hold, merged, into
/// `out`; returns the `report.md` path.
pub async fn write(
    sources: &mut [Source],
    tables: Vec<MergedTable>,
    out: &Path,
) -> anyhow::Result<PathBuf> {
    let tables_read = tables.len();
    let gathered = gather(sources, tables).await?;
    write_gathered(gathered, tables_read, out).await
}

/// Writes the report of what [`gather`] merged from `tables_read` tables and sources.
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
