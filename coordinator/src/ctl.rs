//! The campaign commands of `coordctl`: submit, status, resubmit, cancel, export, workers.

use std::io::Write;
use std::time::Duration;

use anyhow::Context;

use crate::cli::{BackupArgs, CancelArgs, ExportArgs, ReportArgs, ResubmitArgs, SourceArgs, StatusArgs, SubmitArgs, WorkersArgs};
use crate::client::Source;
use crate::export::{self, What};
use crate::records::{GroupBy, Selector, StatusSummary};

/// Opens the source the flags name.
pub async fn open(args: &SourceArgs) -> anyhow::Result<Source> {
    open_with(args, false).await
}

/// Opens the source; with `create`, a database file that does not exist yet is created.
pub async fn open_with(args: &SourceArgs, create: bool) -> anyhow::Result<Source> {
    if let Some(db) = &args.db {
        if create {
            let store = crate::store::Store::open(db).await.map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?;
            return Ok(Source::Local(store));
        }
        return Source::local(db).await;
    }
    let url = args
        .conn
        .url()
        .ok_or_else(|| anyhow::anyhow!("name a coordinator with --coordinator URL (or GOODBODY_COORDINATOR), or a database with --db PATH"))?;
    let token = goodbody_worker::flags::read_token(args.conn.token_file.as_deref())?;
    let ca = match &args.conn.tls_ca {
        Some(p) => Some(std::fs::read(p).with_context(|| format!("--tls-ca {}", p.display()))?),
        None => None,
    };
    Source::remote(&url, token.as_deref(), ca.as_deref())
}

/// `coordctl submit`.
pub async fn submit(args: &SubmitArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.campaign).with_context(|| format!("reading {}", args.campaign.display()))?;
    let name = args.campaign.display().to_string();
    // Validate locally first so the message names the file, key and line even offline.
    goodbody_common::campaign::parse(&text, &name)?;
    let mut src = open_with(&args.source, true).await?;
    let s = src.submit(&text, &name).await?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&s)?)?;
    } else {
        writeln!(out, "campaign '{}' (id {})", s.name, s.campaign_id)?;
        for p in &s.phases {
            writeln!(out, "  {:<9} {:>8} jobs ({} new)", p.phase, p.total, p.added)?;
        }
    }
    Ok(())
}

fn group_by(s: &str) -> anyhow::Result<GroupBy> {
    Ok(match s {
        "phase" => GroupBy::Phase,
        "method" => GroupBy::Method,
        "design" => GroupBy::Design,
        other => anyhow::bail!("--by must be phase, method or design, not '{other}'"),
    })
}

fn print_status(s: &StatusSummary, out: &mut dyn Write) -> anyhow::Result<()> {
    writeln!(out, "{:<38} {:>9} {:>9} {:>9} {:>9}", "group", "pending", "leased", "done", "failed")?;
    for g in s.groups.iter().chain(std::iter::once(&s.jobs)) {
        writeln!(out, "{:<38} {:>9} {:>9} {:>9} {:>9}", g.group, g.pending, g.leased, g.done, g.failed)?;
    }
    writeln!(out, "workers alive       {}", s.workers_alive)?;
    writeln!(out, "throughput          {:.1} jobs/min", s.completions_per_minute)?;
    writeln!(out, "CPU time            {:.1} s (lost to expired leases: {:.1} s)", s.cpu_seconds, s.wasted_cpu_seconds)?;
    writeln!(out, "preemptions         {}   expired leases {}   error attempts {}", s.preemptions, s.expirations, s.attempts)?;
    match s.eta_seconds {
        Some(e) => writeln!(out, "ETA                 {:.0} s", e)?,
        None => writeln!(out, "ETA                 unknown (no recent completions)")?,
    }
    Ok(())
}

/// `coordctl status`.
pub async fn status(args: &StatusArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let by = group_by(&args.by)?;
    let mut src = open(&args.source).await?;
    if args.watch {
        return watch(&mut src, by).await;
    }
    let s = src.status(by).await?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&s)?)?;
    } else {
        print_status(&s, out)?;
    }
    Ok(())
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
        let eta = s.eta_seconds.map(|e| format!("{e:.0} s")).unwrap_or_else(|| "?".into());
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

fn selector(failed: bool, jobs: &[u64], phase: &Option<String>) -> anyhow::Result<Selector> {
    match (failed, jobs.is_empty(), phase) {
        (true, true, None) => Ok(Selector::Failed),
        (false, false, None) => Ok(Selector::Jobs(jobs.to_vec())),
        (false, true, Some(p)) => Ok(Selector::Phase(goodbody_common::job::Phase::parse(p)?.name().to_string())),
        _ => anyhow::bail!("choose exactly one of --failed, --job ID..., --phase P"),
    }
}

/// `coordctl resubmit`.
pub async fn resubmit(args: &ResubmitArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let sel = selector(args.failed, &args.job, &args.phase)?;
    let mut src = open(&args.source).await?;
    let ids = src.resubmit(sel, args.dry_run).await?;
    if args.json {
        writeln!(out, "{}", serde_json::json!({ "job_ids": ids, "dry_run": args.dry_run }))?;
    } else {
        let verb = if args.dry_run { "would resubmit" } else { "resubmitted" };
        writeln!(out, "{verb} {} jobs{}", ids.len(), if ids.is_empty() { String::new() } else { format!(": {ids:?}") })?;
    }
    Ok(())
}

/// `coordctl cancel`.
pub async fn cancel(args: &CancelArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let sel = selector(false, &args.job, &args.phase)?;
    let mut src = open(&args.source).await?;
    let ids = src.cancel(sel).await?;
    writeln!(out, "cancelled {} jobs", ids.len())?;
    Ok(())
}

/// `coordctl export`.
pub async fn export(args: &ExportArgs, _out: &mut dyn Write) -> anyhow::Result<()> {
    let what = What::parse(&args.what)?;
    if args.format != "csv" && args.format != "json" {
        anyhow::bail!("--format must be csv or json, not '{}'", args.format);
    }
    let mut src = open(&args.source).await?;
    let records = src.export(Some(what.phase())).await?;
    let table = export::table(what, &records, !args.no_provenance)?;
    let text = if args.format == "csv" { table.to_csv() } else { serde_json::to_string_pretty(&table.to_json())? + "\n" };
    if args.out.as_os_str() == "-" {
        std::io::stdout().write_all(text.as_bytes())?;
    } else {
        std::fs::write(&args.out, text).with_context(|| format!("writing --out {}", args.out.display()))?;
        eprintln!("wrote {} rows to {}", table.rows.len(), args.out.display());
    }
    Ok(())
}

/// `coordctl workers`.
pub async fn workers(args: &WorkersArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let mut src = open(&args.source).await?;
    let w = src.workers().await?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&w)?)?;
    } else {
        writeln!(out, "{:>6} {:<20} {:>8} {:>5} {:>6} {:<6} {}", "id", "host", "pid", "slots", "leases", "alive", "slurm")?;
        for r in &w {
            let s = &r.registration.slurm;
            let slurm = if s.job_id.is_empty() { String::new() } else { format!("{}_{} (restart {})", s.array_job_id, s.array_task_id, s.restart_count) };
            writeln!(
                out,
                "{:>6} {:<20} {:>8} {:>5} {:>6} {:<6} {}",
                r.worker_id, r.registration.host, r.registration.pid, r.registration.slots, r.leases, r.alive, slurm
            )?;
        }
    }
    Ok(())
}

/// `coordctl report`.
pub async fn report(args: &ReportArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let mut sources = vec![open(&args.source).await?];
    for db in &args.merge {
        sources.push(Source::local(db).await.map_err(|e| anyhow::anyhow!("--merge {}: {e}", db.display()))?);
    }
    let path = crate::report::write(&mut sources, &args.out).await?;
    writeln!(out, "report: {}", path.display())?;
    Ok(())
}

/// `coordctl backup`: `VACUUM INTO` a new file, then check the copy's integrity.
pub async fn backup(args: &BackupArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let store = crate::store::Store::open_existing(&args.db).await.map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?;
    store.backup(&args.out).await.map_err(|e| anyhow::anyhow!("--out {}: {e}", args.out.display()))?;
    store.close().await;
    let copy = crate::store::Store::open_existing(&args.out).await?;
    let check = copy.integrity_check().await?;
    copy.close().await;
    anyhow::ensure!(check == "ok", "the snapshot failed its integrity check: {check}");
    writeln!(out, "backup: {} (integrity ok)", args.out.display())?;
    Ok(())
}
