//! `coordctl export`: one table of results as CSV, JSON or Parquet, to a file or standard
//! output.

use anyhow::Context;
use clap::Args;

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;
use goodbody_report::tables::{self, What};

/// The file format of an export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Comma-separated values with a header line.
    Csv,
    /// A JSON array of objects keyed by column.
    Json,
    /// A Parquet file with typed columns (integers, doubles, booleans, strings; empty
    /// cells null).
    Parquet,
}

/// Arguments of `coordctl export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Where to read.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Which table.
    #[arg(long, value_enum)]
    pub what: What,
    /// The file format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
    /// Output file ("-" for standard output).
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Leave out the provenance columns (worker, host, attempt, timings, SLURM ids; the
    /// results archive keeps them).
    #[arg(long)]
    pub no_provenance: bool,
}

/// Runs `coordctl export`.
pub async fn run(args: &ExportArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let mut src = Source::open_to_read(&args.source).await?;
    let records = src.export(args.what.phase()).await?;
    let table = tables::table(args.what, &records, !args.no_provenance)?;
    let bytes = match args.format {
        Format::Csv => table.to_csv().into_bytes(),
        Format::Json => (serde_json::to_string_pretty(&table.to_json())? + "\n").into_bytes(),
        Format::Parquet => tables::parquet::to_parquet(&table)?,
    };
    if args.out.as_os_str() == "-" {
        out.raw().write_all(&bytes)?;
    } else {
        std::fs::write(&args.out, bytes)
            .with_context(|| format!("writing --out {}", args.out.display()))?;
        eprintln!("wrote {} rows to {}", table.rows.len(), args.out.display());
    }
    Ok(())
}
