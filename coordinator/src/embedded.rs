//! `coordctl run`: a whole campaign on one machine — a coordinator on a loopback port
//! inside this process, local workers talking to it over the same gRPC path, one
//! SQLite file. Running it again resumes; finished jobs are never redone.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use tokio::sync::watch;

use crate::cli::RunArgs;
use crate::client::Source;
use crate::lease::{Clock, LeasePolicy, SystemClock};
use crate::records::GroupBy;
use crate::server::{self, ServerConfig};
use crate::store::Store;

/// What `coordctl run` ended with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunOutcome {
    /// Every job is finished (done or failed).
    Finished {
        /// The output folder.
        out: PathBuf,
        /// Jobs that failed for good.
        failed: u64,
    },
    /// Interrupted (Ctrl-C); running it again resumes.
    Interrupted,
}

/// Runs a campaign to the end (or until Ctrl-C).
pub async fn run(args: &RunArgs, out: &mut dyn Write) -> anyhow::Result<RunOutcome> {
    let text = std::fs::read_to_string(&args.campaign).with_context(|| format!("reading {}", args.campaign.display()))?;
    let campaign = goodbody_common::campaign::parse(&text, &args.campaign.display().to_string())?;
    let out_dir = args.out.clone().unwrap_or_else(|| PathBuf::from("out").join(&campaign.name));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let db = args.db.clone().unwrap_or_else(|| out_dir.join("campaign.db"));
    let store = Store::open(&db).await.map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?;
    let clock: Arc<dyn Clock> = Arc::new(SystemClock);
    // Leases left by an earlier run of this command belong to workers that are gone.
    let policy = LeasePolicy { restart_grace_ms: 0, ..LeasePolicy::default() };
    let orphans = store.reap(&policy, i64::MAX).await?;
    let summary = store.submit(&campaign, &text, clock.now_ms()).await?;
    let total: u64 = summary.phases.iter().map(|p| p.total).sum();
    let added: u64 = summary.phases.iter().map(|p| p.added).sum();
    writeln!(out, "campaign '{}': {total} jobs ({added} new), database {}", summary.name, db.display())?;
    if orphans > 0 {
        writeln!(out, "recovered {orphans} jobs interrupted by an earlier run")?;
    }

    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let url = format!("http://{}", listener.local_addr()?);
    let (stop_server, server_stopped) = watch::channel(false);
    let server = {
        let (store, clock) = (store.clone(), clock.clone());
        let config = ServerConfig { policy, ..ServerConfig::default() };
        let mut rx = server_stopped.clone();
        tokio::spawn(async move { server::run(listener, store, config, clock, async move { let _ = rx.wait_for(|s| *s).await; }).await })
    };

    let (interrupt, interrupted) = watch::channel(false);
    let ctrl_c = tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            let _ = interrupt.send(true);
        }
    });
    let workers = args.workers.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let mut handles = Vec::new();
    for _ in 0..workers {
        let mut config = goodbody_worker::WorkerConfig::new(url.clone());
        config.slots = 1;
        config.exit_when_idle = true;
        config.checkpoint_every = args.checkpoint_every;
        let mut rx = interrupted.clone();
        handles.push(tokio::spawn(goodbody_worker::run(config, async move {
            let _ = rx.wait_for(|s| *s).await;
        })));
    }
    let progress = if args.quiet {
        None
    } else {
        let mut src = Source::Local(store.clone());
        Some(tokio::spawn(async move { crate::ctl::watch(&mut src, GroupBy::Phase).await }))
    };
    for h in handles {
        match h.await {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "a local worker stopped with an error"),
            Err(e) => tracing::warn!(error = %e, "a local worker panicked"),
        }
    }
    if let Some(p) = progress {
        p.abort();
    }
    ctrl_c.abort();
    let was_interrupted = *interrupted.borrow();
    let _ = stop_server.send(true);
    server.await.context("coordinator task")??;
    let store = Store::open(&db).await?;
    let status = store.status(GroupBy::Phase, 0, clock.now_ms()).await?;
    if was_interrupted || status.jobs.pending + status.jobs.leased > 0 {
        writeln!(
            out,
            "interrupted with {} of {} jobs finished; run the same command again to resume",
            status.jobs.done + status.jobs.failed,
            total
        )?;
        store.close().await;
        return Ok(RunOutcome::Interrupted);
    }
    writeln!(out, "finished: {} done, {} failed, {:.0} CPU-seconds", status.jobs.done, status.jobs.failed, status.cpu_seconds)?;
    let report = crate::report::write(&mut [Source::Local(store.clone())], &out_dir).await?;
    writeln!(out, "report: {}", report.display())?;
    store.close().await;
    Ok(RunOutcome::Finished { out: out_dir, failed: status.jobs.failed })
}
