//! `coordctl status`: job counts per group, workers, throughput, CPU time and ETA; with
//! `--watch`, live progress bars until every job is finished.

use std::io::Write;
use std::time::Duration;

use clap::Args;
use goodbody_coordinator::records::{GroupBy, StatusSummary};

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;

/// Arguments of `coordctl status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Where to look.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Group by phase, method, design, or the latest reason an attempt of the job ended
    /// without a result (`reason`).
    #[arg(long, value_enum, default_value = "phase")]
    pub by: GroupBy,
    /// Keep showing live progress bars until every job is finished.
    #[arg(long)]
    pub watch: bool,
}

fn print_status(out: &mut dyn Write, s: &StatusSummary) -> std::io::Result<()> {
    writeln!(
        out,
        "{:<38} {:>9} {:>9} {:>9} {:>9}",
        "group", "pending", "leased", "done", "failed"
    )?;
    for g in s.groups.iter().chain(std::iter::once(&s.jobs)) {
        writeln!(
            out,
            "{:<38} {:>9} {:>9} {:>9} {:>9}",
            g.group, g.pending, g.leased, g.done, g.failed
        )?;
    }
    writeln!(out, "workers alive       {}", s.workers_alive)?;
    writeln!(
        out,
        "throughput          {:.1} jobs/min",
        s.completions_per_minute
    )?;
    writeln!(
        out,
        "CPU time            {:.1} s (lost to expired leases: {:.1} s)",
        s.cpu_seconds, s.wasted_cpu_seconds
    )?;
    writeln!(
        out,
        "preemptions         {}   expired leases {}   error attempts {}",
        s.preemptions, s.expirations, s.attempts
    )?;
    let ended: Vec<String> = s
        .reasons
        .iter()
        .filter(|c| c.attempts > 0)
        .map(|c| format!("{} {}", c.reason, c.attempts))
        .collect();
    writeln!(
        out,
        "attempts ended      {}",
        if ended.is_empty() {
            "none without a result".to_string()
        } else {
            ended.join("   ")
        }
    )?;
    if !s.allocations.is_empty() {
        let a: Vec<String> = s
            .allocations
            .iter()
            .map(|c| format!("{} {}", c.state, c.count))
            .collect();
        writeln!(
            out,
            "worker arrays       {} (coordctl alloc)",
            a.join("   ")
        )?;
    }
    match s.eta_seconds {
        Some(e) => writeln!(out, "ETA                 {:.0} s", e)?,
        None => writeln!(out, "ETA                 unknown (no recent completions)")?,
    }
    Ok(())
}

/// Runs `coordctl status`.
pub async fn run(args: &StatusArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let mut src = Source::open_to_read(&args.source).await?;
    if args.watch {
        return watch(&mut src, args.by).await;
    }
    let s = src.status(args.by).await?;
    out.print(&s, print_status)
}

/// Live progress bars, one per group, until no job is pending or leased.
pub async fn watch(src: &mut Source, by: GroupBy) -> anyhow::Result<()> {
    use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
    let multi = MultiProgress::new();
    let style = ProgressStyle::with_template("{prefix:>12} [{bar:40.cyan/blue}] {pos}/{len} {msg}")
        .expect("valid template")
        .progress_chars("=> ");
    let mut bars: Vec<(String, ProgressBar)> = Vec::new();
    let summary = multi.add(ProgressBar::new_spinner());
    loop {
        let s = src.status(by).await?;
        for g in &s.groups {
            let bar = match bars.iter().find(|(n, _)| *n == g.group) {
                Some((_, b)) => b.clone(),
                None => {
                    let b = multi.insert_before(&summary, ProgressBar::new(0));
                    b.set_style(style.clone());
                    b.set_prefix(g.group.clone());
                    bars.push((g.group.clone(), b.clone()));
                    b
                }
            };
            bar.set_length(g.pending + g.leased + g.done + g.failed);
            bar.set_position(g.done + g.failed);
            bar.set_message(format!("{} running, {} failed", g.leased, g.failed));
        }
        let eta = s
            .eta_seconds
            .map(|e| format!("{e:.0} s"))
            .unwrap_or_else(|| "?".into());
        summary.set_message(format!(
            "{} workers, {:.1} jobs/min, CPU {:.0} s, ETA {eta}",
            s.workers_alive, s.completions_per_minute, s.cpu_seconds
        ));
        summary.tick();
        if s.jobs.pending + s.jobs.leased == 0 {
            for (_, b) in &bars {
                b.finish();
            }
            summary.finish();
            return Ok(());
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}
