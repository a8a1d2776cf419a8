//! `coordctl cancel`: cancel jobs that have not finished.

use clap::Args;
use goodbody_common::job::Phase;
use serde::Serialize;

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;

/// Arguments of `coordctl cancel`.
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// Where.
    #[command(flatten)]
    pub source: SourceArgs,
    /// These job ids.
    #[arg(long, num_args = 1.., conflicts_with = "phase")]
    pub job: Vec<u64>,
    /// Every unfinished job of this phase.
    #[arg(long, value_enum)]
    pub phase: Option<Phase>,
}

/// What `coordctl cancel` prints.
#[derive(Debug, Serialize)]
pub struct Cancelled {
    /// The jobs cancelled.
    pub job_ids: Vec<goodbody_coordinator::ids::JobId>,
}

/// Runs `coordctl cancel`.
pub async fn run(args: &CancelArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let sel = super::resubmit::selector(false, None, &args.job, args.phase)?;
    let mut src = Source::open(&args.source).await?;
    let job_ids = src.cancel(sel).await?;
    out.print(&Cancelled { job_ids }, |w, c| {
        writeln!(w, "cancelled {} jobs", c.job_ids.len())
    })
}
