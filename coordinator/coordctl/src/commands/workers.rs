//! `coordctl workers`: the registered workers, with their SLURM ids and live leases.

use std::io::Write;

use clap::Args;
use goodbody_coordinator::records::WorkerRecord;

use crate::args::SourceArgs;
use crate::output::{shown, Output};
use crate::source::Source;

/// Arguments of `coordctl workers`.
#[derive(Debug, Args)]
pub struct WorkersArgs {
    /// Where to look.
    #[command(flatten)]
    pub source: SourceArgs,
}

fn print_workers(out: &mut dyn Write, w: &Vec<WorkerRecord>) -> std::io::Result<()> {
    writeln!(
        out,
        "{:>6} {:<20} {:>8} {:>7} {:>6} {:<6} slurm",
        "id", "host", "pid", "threads", "leases", "alive"
    )?;
    for r in w {
        let s = &r.registration.slurm;
        let slurm = if s.job_id.is_empty() {
            String::new()
        } else {
            format!(
                "{}_{} (restart {})",
                shown(&s.array_job_id),
                shown(&s.array_task_id),
                s.restart_count
            )
        };
        writeln!(
            out,
            "{:>6} {:<20} {:>8} {:>7} {:>6} {:<6} {}",
            r.worker_id,
            shown(&r.registration.host),
            r.registration.pid,
            r.registration.threads,
            r.leases,
            r.alive,
            slurm
        )?;
    }
    Ok(())
}

/// Runs `coordctl workers`.
pub async fn run(args: &WorkersArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let mut src = Source::open_to_read(&args.source).await?;
    let w = src.workers().await?;
    out.print(&w, print_workers)
}
