//! Gathering a report's results from its sources: the database or coordinator a
//! command's flags name and the `--merge` files (databases, or Parquet tables read back),
//! merged so that a job counts once; and writing the report of them
//! ([`goodbody_report::write_gathered`]).

use std::path::{Path, PathBuf};

use anyhow::Context;
use goodbody_coordinator::records::{GroupBy, ResultRecord, StatusSummary};
use goodbody_report::{file_name, provenance, tables, Gathered, MergedTable};

use crate::args::SourceArgs;
use crate::source::Source;

/// The sources a command's flags name: the database or coordinator of `source` (none
/// when only `--merge` files are named), then each `--merge` file — a database, or
/// (ending in `.parquet`) a table read back with its status (`tables::read`): a
/// training table, or a results archive of any phase.
pub async fn open_merged(
    source: &SourceArgs,
    merge: &[PathBuf],
) -> anyhow::Result<(Vec<Source>, Vec<MergedTable>)> {
    let tables_only = source.db.is_none()
        && source.conn.url().is_none()
        && source.conn.url_file().is_none()
        && !merge.is_empty();
    let mut sources = Vec::new();
    if !tables_only {
        sources.push(Source::open_to_read(source).await?);
    }
    let mut tables = Vec::new();
    for path in merge {
        let named = |e: anyhow::Error| anyhow::anyhow!("--merge {}: {e:#}", path.display());
        if path.extension().is_some_and(|e| e == "parquet") {
            let table = tables::read::from_parquet(path).map_err(named)?;
            let (records, status) = tables::read::records(&table).map_err(named)?;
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
    goodbody_report::write_gathered(gathered, tables_read, out).await
}
