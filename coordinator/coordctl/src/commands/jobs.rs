//! `coordctl jobs show ID`: one job and its whole attempt history — every lease, the
//! worker and SLURM job that held it, how it ended and why (preempted, timeout, oom,
//! node_fail, lost, app_error, panic), with the error or panic message.

use std::io::Write;

use clap::{Args, Subcommand};
use goodbody_coordinator::records::JobHistory;

use crate::args::SourceArgs;
use crate::output::{shown, Output};
use crate::source::Source;

/// Arguments of `coordctl jobs`.
#[derive(Debug, Args)]
pub struct JobsArgs {
    /// What to show.
    #[command(subcommand)]
    pub command: JobsCommand,
}

/// The subcommands of `coordctl jobs`.
#[derive(Debug, Subcommand)]
pub enum JobsCommand {
    /// One job and every attempt at it.
    Show {
        /// Where to look.
        #[command(flatten)]
        source: SourceArgs,
        /// The job id (as `coordctl status`, `resubmit` and exports name it).
        id: u64,
    },
}

fn print_history(out: &mut dyn Write, h: &JobHistory) -> std::io::Result<()> {
    writeln!(
        out,
        "job {} {} ({}): {}",
        h.job_id,
        shown(&h.key),
        h.phase,
        h.state
    )?;
    writeln!(
        out,
        "error attempts {}   preemptions {}   expired leases {}",
        h.attempts, h.preemptions, h.expirations
    )?;
    if let Some(r) = h.last_reason {
        writeln!(out, "last reason    {r}")?;
    }
    if let Some(e) = &h.last_error {
        writeln!(out, "last error     {}", shown(e))?;
    }
    writeln!(
        out,
        "{:>8} {:>7} {:>6} {:<16} {:<14} {:<9} {:<10} message",
        "lease", "attempt", "worker", "host", "slurm", "state", "reason"
    )?;
    for a in &h.history {
        let s = &a.slurm;
        let slurm = if s.job_id.is_empty() {
            "-".to_string()
        } else if s.array_job_id.is_empty() {
            shown(&s.job_id).into_owned()
        } else {
            format!("{}_{}", shown(&s.array_job_id), shown(&s.array_task_id))
        };
        let reason = a.reason.map(|r| r.name()).unwrap_or("-");
        let message = shown(a.message.as_deref().unwrap_or(""));
        writeln!(
            out,
            "{:>8} {:>7} {:>6} {:<16} {:<14} {:<9} {:<10} {message}",
            a.lease_id,
            a.attempt,
            a.worker_id,
            shown(&a.host),
            slurm,
            a.state,
            reason
        )?;
    }
    Ok(())
}

/// Runs `coordctl jobs`.
pub async fn run(args: &JobsArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    match &args.command {
        JobsCommand::Show { source, id } => {
            let mut src = Source::open_to_read(source).await?;
            let h = src
                .job_history(goodbody_coordinator::convert::id(*id)?)
                .await?;
            out.print(&h, print_history)
        }
    }
}
