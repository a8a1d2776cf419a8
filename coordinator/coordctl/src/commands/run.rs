//! `coordctl run`: a whole campaign on one machine — a coordinator on a loopback port
//! inside this process, local workers talking to it over the same gRPC path, one
//! SQLite file. Running it again resumes; finished jobs are never redone.

use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use tokio::sync::watch;

use goodbody_common::campaign::Campaign;
use serde::Serialize;

use super::Exit;
use crate::output::Output;
use crate::source::{Database, Source};
use goodbody_coordinator::lease::{Clock, LeasePolicy, SystemClock};
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::records::GroupBy;
use goodbody_coordinator::server::{self, ServerConfig};
use goodbody_coordinator::store::Store;

/// Arguments of `coordctl run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The campaign file.
    pub campaign: std::path::PathBuf,
    /// The campaign database (default: OUT/campaign.db).
    #[arg(long)]
    pub db: Option<std::path::PathBuf>,
    /// Local workers (default: the number of cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Jobs each local worker holds at once: its training runs of one body share the
    /// kernel's lane groups (the same results; see `worker --cohort`).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub cohort: u32,
    /// Output folder for the database and the report (default: out/NAME).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Checkpoint running jobs this often.
    #[arg(long, value_parser = goodbody_process::flags::parse_duration, default_value = "30s")]
    pub checkpoint_every: std::time::Duration,
    /// Do not show progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Serve the web dashboard on this address while the campaign runs, and after it
    /// until Ctrl-C (e.g. 127.0.0.1:8080).
    #[arg(long)]
    pub http_listen: Option<std::net::SocketAddr>,
    /// File holding a token for the dashboard (else GOODBODY_TOKEN_FILE, else
    /// GOODBODY_TOKEN); needed to serve it off a loopback address.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// How the dashboard may be reached off loopback.
    #[command(flatten)]
    pub exposure: super::dashboard::Exposure,
    /// Take the result of every job whose content key matches a result in this
    /// database instead of computing it (repeatable; also `[reuse] databases`).
    #[arg(long, value_name = "DB")]
    pub reuse: Vec<PathBuf>,
}

/// What `coordctl run` prints at the end (`--json`).
#[derive(Debug, Serialize)]
pub struct RunSummary {
    /// The campaign's name.
    pub campaign: String,
    /// The database.
    pub db: PathBuf,
    /// Jobs of the campaign.
    pub jobs: u64,
    /// Jobs done.
    pub done: u64,
    /// Jobs failed for good.
    pub failed: u64,
    /// CPU seconds of all stored results.
    pub cpu_seconds: f64,
    /// Interrupted before every job finished (run the same command again to resume).
    pub interrupted: bool,
    /// The report written, once every job is finished.
    pub report: Option<PathBuf>,
}

/// The campaign file's text and the campaign it describes (refused with its key, line and
/// column when it is not one).
pub fn read_campaign(args: &RunArgs) -> anyhow::Result<(String, Campaign)> {
    let text = std::fs::read_to_string(&args.campaign)
        .with_context(|| format!("reading {}", args.campaign.display()))?;
    let campaign = goodbody_common::campaign::parse(&text, &args.campaign.display().to_string())?;
    Ok((text, campaign))
}

/// Where a run of the campaign named `name` writes: its output folder (`--out`, else
/// `out/NAME`) and its database (`--db`, else `OUT/campaign.db`).
pub fn places(args: &RunArgs, name: &str) -> (PathBuf, PathBuf) {
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(name));
    let db = args
        .db
        .clone()
        .unwrap_or_else(|| out_dir.join("campaign.db"));
    (out_dir, db)
}

/// Runs a campaign to the end (or until Ctrl-C).
pub async fn run(args: &RunArgs, out: &mut Output<'_>) -> anyhow::Result<Exit> {
    run_until(args, out, async {
        // An error setting up the handler means Ctrl-C is never heard, not that it came.
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    })
    .await
}

/// Runs a campaign to the end, or until `interrupt` completes, which ends it as Ctrl-C
/// does: workers stop, their jobs go back to pending, and running it again resumes
/// (Python's `goodbody.run` hands its `KeyboardInterrupt` in here).
pub async fn run_until(
    args: &RunArgs,
    out: &mut Output<'_>,
    interrupt: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<Exit> {
    let (text, campaign) = read_campaign(args)?;
    // Refused before anything is created (the dashboard checks again when it starts).
    if let Some(addr) = args.http_listen {
        let token = goodbody_process::token::read_serving_token(args.token_file.as_deref())?;
        args.exposure.check(addr, token.as_deref())?;
        args.exposure.tls()?;
    }
    let (out_dir, db) = places(args, &campaign.name);
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let store = Store::open(&db)
        .await
        .map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?;
    let clock: Arc<dyn Clock> = Arc::new(SystemClock);
    // Ctrl-C is heard from here on, so that one during a long submission (the paper's
    // 264,201 jobs take seconds) ends the command cleanly once the submission's
    // transaction is in, as at any later moment.
    let (interrupt_tx, interrupted) = watch::channel(false);
    let ctrl_c = tokio::spawn(async move {
        interrupt.await;
        let _ = interrupt_tx.send(true);
    });
    let (name, total) = submit(args, out, &store, &campaign, &text, &db, &clock).await?;
    let coordinator = Embedded::start(&store, &clock).await?;
    let dashboard = match args.http_listen {
        Some(addr) => Some(
            serve_dashboard(
                addr,
                args.token_file.as_deref(),
                &args.exposure,
                &store,
                clock.clone(),
                interrupted.clone(),
            )
            .await?,
        ),
        None => None,
    };
    run_workers(args, &coordinator, &store, &interrupted).await;
    let was_interrupted = *interrupted.borrow();
    coordinator.stop().await?;
    let summary = finish(
        out,
        &store,
        &clock,
        (name, total),
        &db,
        &out_dir,
        was_interrupted,
    )
    .await?;
    if let Some((url, served)) = dashboard {
        if !was_interrupted {
            // The listener installed at the start hears this Ctrl-C too: a new
            // `ctrl_c()` would register only when first polled, after the line below,
            // and a Ctrl-C sent as soon as the line is read would be lost.
            eprintln!("the dashboard keeps serving at {url}; Ctrl-C to stop");
            let mut rx = interrupted.clone();
            let _ = rx.wait_for(|s| *s).await;
        }
        served.abort();
        let _ = served.await;
    }
    ctrl_c.abort();
    store.close().await;
    let exit = if summary.interrupted {
        Exit::Interrupted
    } else {
        Exit::Success
    };
    out.print(&summary, |w, s| match &s.report {
        Some(r) => writeln!(w, "report: {}", r.display()),
        None => Ok(()),
    })?;
    Ok(exit)
}

/// What the run left: its summary, said, and the report once every job is finished.
async fn finish(
    out: &mut Output<'_>,
    store: &Store,
    clock: &Arc<dyn Clock>,
    (name, total): (String, u64),
    db: &std::path::Path,
    out_dir: &std::path::Path,
    was_interrupted: bool,
) -> anyhow::Result<RunSummary> {
    let status = store
        .status(GroupBy::Phase, Millis::ZERO, clock.now_ms())
        .await?;
    let mut summary = RunSummary {
        campaign: name,
        db: db.to_path_buf(),
        jobs: total,
        done: status.jobs.done,
        failed: status.jobs.failed,
        cpu_seconds: status.cpu_seconds,
        interrupted: was_interrupted || status.jobs.pending + status.jobs.leased > 0,
        report: None,
    };
    if summary.interrupted {
        out.note(format_args!(
            "interrupted with {} of {} jobs finished; run the same command again to resume",
            summary.done + summary.failed,
            total
        ))?;
    } else {
        out.note(format_args!(
            "finished: {} done, {} failed, {:.0} CPU-seconds",
            summary.done, summary.failed, summary.cpu_seconds
        ))?;
        let report = crate::gather::write(
            &mut [Source::Local(Database::Writable(store.clone()))],
            Vec::new(),
            out_dir,
        )
        .await;
        summary.report = Some(report?);
    }
    Ok(summary)
}

/// Takes back the jobs an earlier run left leased, submits the campaign and takes what
/// the reuse databases hold, saying so; its name and its number of jobs.
async fn submit(
    args: &RunArgs,
    out: &mut Output<'_>,
    store: &Store,
    campaign: &Campaign,
    text: &str,
    db: &std::path::Path,
    clock: &Arc<dyn Clock>,
) -> anyhow::Result<(String, u64)> {
    let orphans = store.reap(Millis::MAX).await?;
    let summary = store.submit(campaign, text, clock.now_ms()).await?;
    let total: u64 = summary.phases.iter().map(|p| p.total).sum();
    let added: u64 = summary.phases.iter().map(|p| p.added).sum();
    out.note(format_args!(
        "campaign '{}': {total} jobs ({added} new), database {}",
        summary.name,
        db.display()
    ))?;
    if orphans > 0 {
        out.note(format_args!(
            "recovered {orphans} jobs interrupted by an earlier run"
        ))?;
    }
    let reuse = crate::reuse::databases(&args.reuse, &args.campaign, &campaign.reuse);
    for r in crate::reuse::reuse(store, &reuse, clock.now_ms()).await? {
        out.note(format_args!(
            "reused {} results ({:.0} CPU-seconds) from {}",
            r.jobs, r.cpu_seconds, r.origin
        ))?;
    }
    Ok((summary.name, total))
}

/// The coordinator inside this process, on a loopback port.
struct Embedded {
    url: String,
    /// The embedded coordinator listens on loopback, where every local user can reach
    /// it: a random token of this run, known only to its own workers, keeps them out
    /// (issue 28, finding 2: without it anyone could cancel, submit or complete leases).
    token: String,
    stop: watch::Sender<bool>,
    server: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Embedded {
    async fn start(store: &Store, clock: &Arc<dyn Clock>) -> anyhow::Result<Embedded> {
        let token = goodbody_coordinator::token::random_secret()
            .context("drawing the run's token from /dev/urandom")?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let config = ServerConfig {
            // Leases left by an earlier run of this command belong to workers that are gone.
            policy: LeasePolicy {
                restart_grace_ms: Millis::ZERO,
                ..LeasePolicy::default()
            },
            token: Some(token.clone()),
            ..ServerConfig::default()
        };
        let (stop, stopped) = watch::channel(false);
        let (store, clock) = (store.clone(), clock.clone());
        let server = tokio::spawn(async move {
            let mut rx = stopped;
            server::run(listener.into(), store, config, clock, async move {
                let _ = rx.wait_for(|s| *s).await;
            })
            .await
        });
        Ok(Embedded {
            url,
            token,
            stop,
            server,
        })
    }

    async fn stop(self) -> anyhow::Result<()> {
        let _ = self.stop.send(true);
        self.server.await.context("coordinator task")?
    }
}

/// Runs the local workers (`--workers`, else one per core) until the campaign is done or
/// interrupted, with the progress bars unless `--quiet`.
async fn run_workers(
    args: &RunArgs,
    coordinator: &Embedded,
    store: &Store,
    interrupted: &watch::Receiver<bool>,
) {
    let workers = args
        .workers
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1);
    // The kernel's builds timed once for all the local workers, as a worker process
    // times them at its start (about a second; `worker --isa` forces one instead).
    let isa = tokio::task::spawn_blocking(|| {
        goodbody_worker::calibration::install(
            None,
            &goodbody_common::kernel::choice::SHAPES,
            goodbody_worker::calibration::BUDGET,
        )
        .summary()
    })
    .await
    .unwrap_or_else(|_| goodbody_common::kernel::Isa::detect().name().to_string());
    let mut handles = Vec::new();
    for _ in 0..workers {
        let mut config = goodbody_worker::WorkerConfig::new(coordinator.url.clone());
        config.isa = isa.clone();
        config.threads = 1;
        config.cohort = args.cohort as usize;
        config.token = Some(coordinator.token.clone());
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
        let mut src = Source::Local(Database::Writable(store.clone()));
        Some(tokio::spawn(async move {
            super::status::watch(&mut src, GroupBy::Phase).await
        }))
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
}

/// Starts the dashboard over the campaign's database on `addr` (its own read-only
/// connections); it stops at Ctrl-C during the run, or when its task is aborted.
async fn serve_dashboard(
    addr: std::net::SocketAddr,
    token_file: Option<&std::path::Path>,
    exposure: &super::dashboard::Exposure,
    store: &Store,
    clock: Arc<dyn Clock>,
    mut interrupted: watch::Receiver<bool>,
) -> anyhow::Result<(String, tokio::task::JoinHandle<()>)> {
    use goodbody_coordinator::dashboard::{self, Dashboard};
    let token = goodbody_process::token::read_serving_token(token_file)?;
    exposure.check(addr, token.as_deref())?;
    let tls = exposure.tls()?;
    let scheme = if tls.is_some() { "https" } else { "http" };
    let reader = store.reader().await?;
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| anyhow::anyhow!("--http-listen {addr}: {e}"))?;
    let url = format!("{scheme}://{}", listener.local_addr()?);
    eprintln!("dashboard on {url}");
    let d = Dashboard::new(reader, token, clock, LeasePolicy::default().ttl_ms * 3).with_tls(tls);
    let served = tokio::spawn(async move {
        // Ctrl-C during the run stops it; once the run's own Ctrl-C watch is gone (the
        // campaign over), only the abort after the second Ctrl-C does.
        let until = async move {
            if interrupted.wait_for(|s| *s).await.is_err() {
                std::future::pending::<()>().await;
            }
        };
        if let Err(e) = dashboard::serve(listener, d, until).await {
            tracing::warn!(error = %e, "the dashboard stopped");
        }
    });
    Ok((url, served))
}
