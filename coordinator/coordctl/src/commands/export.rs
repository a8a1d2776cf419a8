//! `coordctl export`: one table of results as CSV or JSON, to a file or standard output.


use anyhow::Context;
use clap::Args;

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;
use crate::tables::{self, What};

/// The file format of an export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Comma-separated values with a header line.
    Csv,
    /// A JSON array of objects keyed by column.
    Json,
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
    /// Leave out the provenance columns (worker, host, attempt, timings, SLURM ids).
    #[arg(long)]
    pub no_provenance: bool,
}

/// Runs `coordctl export`.
pub async fn run(args: &ExportArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let mut src = Source::open(&args.source).await?;
    let records = src.export(Some(args.what.phase())).await?;
    let table = tables::table(args.what, &records, !args.no_provenance)?;
    let text = match args.format {
        Format::Csv => table.to_csv(),
        Format::Json => serde_json::to_string_pretty(&table.to_json())? + "\n",
    };
    if args.out.as_os_str() == "-" {
        out.raw().write_all(text.as_bytes())?;
    } else {
        std::fs::write(&args.out, text).with_context(|| format!("writing --out {}", args.out.display()))?;
        eprintln!("wrote {} rows to {}", table.rows.len(), args.out.display());
    }
    Ok(())
}
