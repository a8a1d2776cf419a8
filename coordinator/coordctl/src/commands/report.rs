//! `coordctl report`: the report of a campaign's results (or of several databases
//! merged): `report.md`, `report.json`, figures.

use clap::Args;
use serde::Serialize;

use crate::args::SourceArgs;
use crate::output::Output;

/// Arguments of `coordctl report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Where to read.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Output folder.
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Also read these campaign databases and merge their results into one report: a
    /// campaign split into parts (each its own database), or the sweep, training and
    /// co-optimization campaigns of one reproduction. Repeatable; a job (campaign and
    /// identity) found twice counts once. A file ending in `.parquet` is a training
    /// table of `coordctl export --what training --format parquet` (with provenance): a
    /// part's committed per-job results, read instead of its database.
    #[arg(long, value_name = "DB")]
    pub merge: Vec<std::path::PathBuf>,
}

/// What `coordctl report` prints.
#[derive(Debug, Serialize)]
pub struct Written {
    /// The `report.md` written.
    pub report: std::path::PathBuf,
}

/// Runs `coordctl report`.
pub async fn run(args: &ReportArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let (mut sources, tables) = crate::gather::open_merged(&args.source, &args.merge).await?;
    let report = crate::gather::write(&mut sources, tables, &args.out).await?;
    out.print(&Written { report }, |w, r| {
        writeln!(w, "report: {}", r.report.display())
    })
}
