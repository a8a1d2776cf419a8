//! `coordctl bench`: a load test of the coordinator through the real gRPC path and the
//! real SQLite store. Simulated workers lease `noop` jobs in batches and hand the results
//! back in batches, as real workers do. Closed loop (the default) every worker asks again
//! the moment it has an answer, so latency is mostly the queue of the other workers'
//! requests; with `--rate` the workers follow a fixed schedule that together offers that
//! many completions per second, and the latencies are those of a coordinator under that
//! load.
//!
//! `--campaign FILE` pushes a real campaign's jobs through instead (the paper's 134,601),
//! each completed with a test-only made-up result of its kind (`synthetic`);
//! `--keep-db` keeps the database for measuring what comes after (status, dashboard,
//! export); `--heartbeats` makes every simulated worker heartbeat at the coordinator's
//! interval as real workers do; `--coordinator-process` runs the coordinator as its own
//! process and reports its peak memory and open descriptors (`process`);
//! `--follow-poll HZ` follows the results as Python's `Campaign.stream` does (`follow`),
//! to measure what that costs the campaign and how soon a result is seen.

mod coordinator;
mod follow;
mod poller;
mod process;
mod simulated;
pub(crate) mod synthetic;

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use goodbody_common::campaign::{self, Campaign};
use serde::Serialize;
use tokio::sync::watch;

use crate::output::Output;
use coordinator::Coordinator;
use goodbody_coordinator::lease::{Clock, SystemClock};
use goodbody_coordinator::store::replica::ReplicaConfig;
use goodbody_coordinator::store::Store;
use simulated::Plan;

/// Arguments of `coordctl bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Noop jobs to push through.
    #[arg(long, default_value_t = 20_000)]
    pub jobs: u64,
    /// Concurrent simulated workers (each with its own connection).
    #[arg(long, default_value_t = 64)]
    pub workers: usize,
    /// Leases per acquire and results per completion request.
    #[arg(long, default_value_t = 4)]
    pub batch: u32,
    /// Offered load in completions per second over all workers, each worker pacing its
    /// acquire/complete cycles on a fixed schedule (open loop). 0: every worker runs
    /// flat out (closed loop), which measures the most the coordinator can take.
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Also serve the web dashboard (its own read-only connections, as the coordinator
    /// does) and fetch its overview and `/api/status` this many times a second each for
    /// the whole run, to measure what a dashboard costs the campaign. 0: no dashboard.
    #[arg(long, default_value_t = 0.0)]
    pub dashboard_poll: f64,
    /// Push this campaign's jobs through instead of `--jobs` noop jobs, each completed
    /// with a test-only made-up result of its kind (never science).
    #[arg(long, value_name = "FILE")]
    pub campaign: Option<PathBuf>,
    /// Keep the database at this path (which must not exist) instead of deleting it.
    #[arg(long, value_name = "FILE")]
    pub keep_db: Option<PathBuf>,
    /// Every simulated worker also heartbeats the leases it holds at the coordinator's
    /// interval (10 s), as real workers do.
    #[arg(long)]
    pub heartbeats: bool,
    /// Run the coordinator as its own process (the `coordinator` binary beside this one)
    /// and report its peak memory and open file descriptors.
    #[arg(long)]
    pub coordinator_process: bool,
    /// Also follow the results as Python's `Campaign.stream` does (a status and the
    /// results stored since the last read), this many times a second for the whole run.
    /// 0: no follower.
    #[arg(long, default_value_t = 0.0)]
    pub follow_poll: f64,
    /// Follow the results as Python's `Campaign.stream` does since it long-polls: read
    /// after read, each waiting up to this many ms on the coordinator for the next
    /// result (`ResultsSince`'s `wait_ms`). 0: no such follower; not with `--follow-poll`.
    #[arg(long, default_value_t = 0, value_name = "MS")]
    pub follow_wait: u32,
    /// Keep a replica in this folder (which must be empty or absent), as `coordinator
    /// --replica` does: every answer waits for its journal flush. Measures what the
    /// replica costs the campaign and how large it grows.
    #[arg(long, value_name = "DIR", conflicts_with = "coordinator_process")]
    pub replica: Option<PathBuf>,
}

/// What `coordctl bench --json` prints.
#[derive(Debug, Serialize)]
pub struct BenchReport {
    /// Jobs completed.
    pub jobs: u64,
    /// Concurrent simulated workers.
    pub workers: usize,
    /// Leases per acquire and results per completion request.
    pub batch: u32,
    /// Offered completions per second (0: closed loop).
    pub offered_per_s: f64,
    /// Wall time from the first acquire to the last result taken.
    pub elapsed_s: f64,
    /// Completions per second.
    pub completions_per_s: f64,
    /// Median RPC latency (acquire and complete).
    pub rpc_p50_ms: f64,
    /// 99th-percentile RPC latency.
    pub rpc_p99_ms: f64,
    /// RPCs measured.
    pub rpcs: usize,
    /// SQLite durability setting of the store.
    pub sqlite_synchronous: &'static str,
    /// Dashboard fetches asked per second, of the overview and of the API each.
    pub dashboard_poll_per_s: f64,
    /// Dashboard pages fetched during the run.
    pub dashboard_fetches: usize,
    /// Median time to fetch a dashboard page (request to last byte).
    pub dashboard_p50_ms: f64,
    /// 99th-percentile time to fetch a dashboard page.
    pub dashboard_p99_ms: f64,
    /// Follower ticks asked per second (`--follow-poll`; 0: none).
    pub follow_poll_per_s: f64,
    /// The longest each of the follower's reads waited (`--follow-wait`; 0: none).
    pub follow_wait_ms: u32,
    /// Follower ticks made.
    pub follow_polls: usize,
    /// Statuses the follower asked.
    pub follow_statuses: usize,
    /// Results the follower read (every one stored, once).
    pub follow_rows: usize,
    /// Median ms from a result's storing to the follower's reading it.
    pub follow_lag_p50_ms: f64,
    /// 99th percentile of that lag.
    pub follow_lag_p99_ms: f64,
    /// Its maximum.
    pub follow_lag_max_ms: f64,
    /// The campaign pushed through (`bench`: the noop jobs of `--jobs`).
    pub campaign: String,
    /// Seconds the store took to take the campaign (`submit`, one transaction).
    pub submit_s: f64,
    /// Heartbeats sent (0 without `--heartbeats`).
    pub heartbeats: u64,
    /// RPCs that failed and were retried (a real worker retries them too).
    pub rpc_failures: u64,
    /// Whose memory and descriptors were measured: `coordinator` (its own process) or
    /// `bench` (one process with the simulated workers).
    pub measured: &'static str,
    /// Peak resident memory of that process, MiB.
    pub peak_rss_mb: f64,
    /// Peak open file descriptors of that process.
    pub peak_fds: usize,
    /// What the replica wrote (`--replica`; absent without).
    pub replica: Option<ReplicaCost>,
}

/// What a replica cost a bench run.
#[derive(Debug, Serialize)]
pub struct ReplicaCost {
    /// Journal records flushed (each one fsync).
    pub records: u64,
    /// Bytes of them.
    pub journal_bytes: u64,
    /// Snapshots written (the first, at start, included).
    pub snapshots: u64,
    /// The replica folder's size at the end, MiB.
    pub folder_mb: f64,
    /// The database's size at the end (after its close), MiB.
    pub db_mb: f64,
}

/// The bytes of the files in a folder (not below it).
fn folder_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .filter_map(|e| e.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs the load test.
pub async fn run(args: &BenchArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    check(args)?;
    let campaign = campaign_of(args)?;
    if let Some(keep) = &args.keep_db {
        anyhow::ensure!(
            !keep.exists(),
            "--keep-db {}: the file exists (the bench needs a fresh database)",
            keep.display()
        );
    }
    let dir = std::env::temp_dir().join(format!("goodbody-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let db = args.keep_db.clone().unwrap_or_else(|| dir.join("bench.db"));
    let result = measure(args, &campaign, &db).await;
    let _ = std::fs::remove_dir_all(&dir);
    let r = result?;
    out.print(&r, print)
}

/// Refuses flags out of their ranges.
fn check(args: &BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.jobs >= 1 && args.jobs <= 10_000_000,
        "--jobs must be between 1 and 10,000,000"
    );
    anyhow::ensure!(
        args.workers >= 1 && args.workers <= 100_000,
        "--workers must be between 1 and 100,000"
    );
    anyhow::ensure!(
        args.batch >= 1 && args.batch <= 4096,
        "--batch must be between 1 and 4096"
    );
    anyhow::ensure!(
        args.rate.is_finite() && (0.0..=1e7).contains(&args.rate),
        "--rate must be between 0 and 10,000,000 completions per second"
    );
    anyhow::ensure!(
        args.dashboard_poll.is_finite() && (0.0..=1000.0).contains(&args.dashboard_poll),
        "--dashboard-poll must be between 0 and 1000 fetches per second"
    );
    anyhow::ensure!(
        args.follow_poll.is_finite() && (0.0..=1000.0).contains(&args.follow_poll),
        "--follow-poll must be between 0 and 1000 ticks per second"
    );
    anyhow::ensure!(
        args.follow_wait <= 10_000,
        "--follow-wait must be at most 10,000 ms (the longest a coordinator waits)"
    );
    anyhow::ensure!(
        args.follow_poll == 0.0 || args.follow_wait == 0,
        "--follow-poll and --follow-wait are two ways to follow: give one"
    );
    Ok(())
}

/// The campaign pushed through: `--campaign`'s, or `--jobs` noop jobs.
fn campaign_of(args: &BenchArgs) -> anyhow::Result<Campaign> {
    Ok(match &args.campaign {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("--campaign {}: {e}", path.display()))?;
            campaign::parse(&text, &path.display().to_string())?
        }
        None => campaign::parse(
            &format!(
                "name = \"bench\"\n[noop]\ncount = {}\nmillis = 0\n",
                args.jobs
            ),
            "bench",
        )?,
    })
}

/// Submits `campaign` to a fresh store at `db`, serves it, drives the simulated workers
/// through it with the asked observers beside them (the memory sampler always, the
/// dashboard poller and the follower when asked), and says what it took.
async fn measure(args: &BenchArgs, campaign: &Campaign, db: &Path) -> anyhow::Result<BenchReport> {
    let store = match &args.replica {
        None => Store::open(db).await?,
        Some(dir) => {
            anyhow::ensure!(
                std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_none()),
                "--replica {}: the folder is not empty (the bench needs a fresh replica)",
                dir.display()
            );
            let config = ReplicaConfig {
                dir: dir.clone(),
                restore: false,
                take_over: false,
                stale: std::time::Duration::from_secs(10),
                compact_bytes: 256 << 20,
                snapshot_pause: std::time::Duration::ZERO,
            };
            Store::open_replicated(db, &config, SystemClock.now_ms())
                .await
                .map_err(|e| anyhow::anyhow!("--replica {}: {e}", dir.display()))?
                .0
        }
    };
    let replicated = store.clone();
    let t = Instant::now();
    let submitted = store.submit(campaign, "", SystemClock.now_ms()).await?;
    let submit_s = t.elapsed().as_secs_f64();
    let jobs: u64 = submitted.phases.iter().map(|p| p.added).sum();
    let coordinator = Coordinator::start(
        store,
        db,
        args.coordinator_process,
        args.dashboard_poll > 0.0,
    )
    .await?;
    let (stop_sampling, sampling_stopped) = watch::channel(false);
    let sampler = tokio::spawn(process::sample(coordinator.pid(), sampling_stopped));
    let (stop_polling, polling_stopped) = watch::channel(false);
    let poller = coordinator.dashboard.map(|addr| {
        tokio::spawn(poller::poll_dashboard(
            addr,
            args.dashboard_poll,
            polling_stopped.clone(),
        ))
    });
    let pace = if args.follow_wait > 0 {
        Some(follow::Pace::Wait(std::time::Duration::from_millis(
            args.follow_wait.into(),
        )))
    } else {
        (args.follow_poll > 0.0).then(|| {
            follow::Pace::Every(std::time::Duration::from_secs_f64(1.0 / args.follow_poll))
        })
    };
    let follower = pace.map(|pace| {
        tokio::spawn(follow::follow(
            coordinator.url.clone(),
            pace,
            polling_stopped.clone(),
        ))
    });
    let plan = Plan {
        url: coordinator.url.clone(),
        batch: args.batch,
        synthetic: args.campaign.is_some(),
        heartbeats: args.heartbeats,
    };
    let totals = simulated::drive(plan, args.workers, args.rate).await?;
    let _ = stop_polling.send(true);
    let mut fetches = match poller {
        Some(p) => p.await??,
        None => Vec::new(),
    };
    fetches.sort_by(f64::total_cmp);
    let followed = match follower {
        Some(f) => f.await??,
        None => follow::Followed::default(),
    };
    anyhow::ensure!(
        follower_ok(pace.is_some(), followed.rows, jobs),
        "the follower read {} results of {jobs}",
        followed.rows
    );
    let _ = stop_sampling.send(true);
    let peaks = sampler.await?;
    coordinator.stop().await?;
    let replica = match (&args.replica, replicated.replica_stats()) {
        (Some(dir), Some(stats)) => Some(ReplicaCost {
            records: stats.records,
            journal_bytes: stats.journal_bytes,
            snapshots: stats.snapshots,
            folder_mb: folder_bytes(dir) as f64 / (1 << 20) as f64,
            db_mb: std::fs::metadata(db).map_or(0, |m| m.len()) as f64 / (1 << 20) as f64,
        }),
        _ => None,
    };
    drop(replicated);
    let completed = totals.completed;
    anyhow::ensure!(completed == jobs, "completed {completed} of {jobs} jobs");
    let latencies = &totals.latencies;
    Ok(BenchReport {
        jobs: completed,
        workers: args.workers,
        batch: args.batch,
        offered_per_s: args.rate,
        elapsed_s: totals.elapsed_s,
        completions_per_s: completed as f64 / totals.elapsed_s,
        rpc_p50_ms: percentile(latencies, 0.5),
        rpc_p99_ms: percentile(latencies, 0.99),
        rpcs: latencies.len(),
        sqlite_synchronous: "NORMAL (WAL)",
        dashboard_poll_per_s: args.dashboard_poll,
        dashboard_fetches: fetches.len(),
        dashboard_p50_ms: percentile(&fetches, 0.5),
        dashboard_p99_ms: percentile(&fetches, 0.99),
        follow_poll_per_s: args.follow_poll,
        follow_wait_ms: args.follow_wait,
        follow_polls: followed.polls,
        follow_statuses: followed.statuses,
        follow_rows: followed.rows,
        follow_lag_p50_ms: percentile(&followed.lag_ms, 0.5),
        follow_lag_p99_ms: percentile(&followed.lag_ms, 0.99),
        follow_lag_max_ms: followed.lag_ms.last().copied().unwrap_or(0.0),
        campaign: campaign.name.clone(),
        submit_s,
        heartbeats: totals.heartbeats,
        rpc_failures: totals.failures,
        measured: if args.coordinator_process {
            "coordinator"
        } else {
            "bench"
        },
        peak_rss_mb: peaks.rss_mb,
        peak_fds: peaks.fds,
        replica,
    })
}

/// The report as text.
fn print(out: &mut dyn std::io::Write, r: &BenchReport) -> std::io::Result<()> {
    let mode = if r.offered_per_s > 0.0 {
        format!("offered {:.0}/s", r.offered_per_s)
    } else {
        "closed loop".into()
    };
    writeln!(
        out,
        "{} jobs of {} (submitted in {:.2} s), {} workers, batch {}, {mode}: {:.0} completions/s, \
         RPC p50 {:.2} ms, p99 {:.2} ms ({} RPCs, {:.2} s)",
        r.jobs,
        r.campaign,
        r.submit_s,
        r.workers,
        r.batch,
        r.completions_per_s,
        r.rpc_p50_ms,
        r.rpc_p99_ms,
        r.rpcs,
        r.elapsed_s
    )?;
    writeln!(
        out,
        "{}: peak memory {:.1} MiB, peak open descriptors {}; {} heartbeats; {} RPCs failed and \
         retried",
        r.measured, r.peak_rss_mb, r.peak_fds, r.heartbeats, r.rpc_failures
    )?;
    if let Some(c) = &r.replica {
        writeln!(
            out,
            "replica: {} journal records ({:.1} MiB), {} snapshots; folder {:.1} MiB for a database of {:.1} MiB",
            c.records,
            c.journal_bytes as f64 / (1 << 20) as f64,
            c.snapshots,
            c.folder_mb,
            c.db_mb
        )?;
    }
    if r.dashboard_poll_per_s > 0.0 {
        writeln!(
            out,
            "dashboard polled {}/s (overview and API each): {} fetches, p50 {:.2} ms, p99 {:.2} ms",
            r.dashboard_poll_per_s, r.dashboard_fetches, r.dashboard_p50_ms, r.dashboard_p99_ms
        )?;
    }
    if r.follow_poll_per_s > 0.0 || r.follow_wait_ms > 0 {
        let pace = if r.follow_wait_ms > 0 {
            format!("with reads waiting up to {} ms", r.follow_wait_ms)
        } else {
            format!("{}/s", r.follow_poll_per_s)
        };
        writeln!(
            out,
            "results followed {}: {} ticks, {} statuses, {} results, lag p50 {:.0} ms, p99 {:.0} \
             ms, max {:.0} ms",
            pace,
            r.follow_polls,
            r.follow_statuses,
            r.follow_rows,
            r.follow_lag_p50_ms,
            r.follow_lag_p99_ms,
            r.follow_lag_max_ms
        )?;
    }
    Ok(())
}

/// Whether the follower, when there was one, read every result stored.
fn follower_ok(followed: bool, rows: usize, jobs: u64) -> bool {
    !followed || rows as u64 == jobs
}
