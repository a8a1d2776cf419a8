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

mod follow;
mod process;
pub(crate) mod synthetic;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::Args;
use goodbody_worker::rpc::{self, BearerToken, Client, Provenance, SlurmIds};
use serde::Serialize;
use tokio::sync::watch;

use crate::output::Output;
use goodbody_coordinator::lease::{Clock, LeasePolicy, SystemClock};
use goodbody_coordinator::server::{self, ServerConfig};
use goodbody_coordinator::store::Store;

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
}

/// Fetches `path` from `addr` over HTTP/1.1 and checks it is answered 200.
async fn fetch(addr: std::net::SocketAddr, path: &str) -> anyhow::Result<()> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await?;
    s.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await?;
    let mut answer = Vec::new();
    s.read_to_end(&mut answer).await?;
    anyhow::ensure!(
        answer.starts_with(b"HTTP/1.1 200"),
        "dashboard {path}: {}",
        String::from_utf8_lossy(&answer[..answer.len().min(80)])
    );
    Ok(())
}

/// Fetches the overview and `/api/status`, `hz` times a second each, until `stop`; the
/// time each fetch took, in ms.
async fn poll_dashboard(
    addr: std::net::SocketAddr,
    hz: f64,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<Vec<f64>> {
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut took = Vec::new();
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return Ok(took),
        }
        for path in ["/", "/api/status"] {
            let t = Instant::now();
            fetch(addr, path).await?;
            took.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
}

/// What a simulated worker does besides leasing and completing.
#[derive(Clone)]
struct Plan {
    url: String,
    batch: u32,
    /// Made-up results of the leased job's kind (`--campaign`), else noop results.
    synthetic: bool,
    heartbeats: bool,
}

/// The leases a worker holds, heartbeated at the interval the coordinator gave it until
/// `stop`; the heartbeats sent.
async fn heartbeat(
    mut c: Client,
    worker_id: u64,
    every: Duration,
    held: Arc<Mutex<Vec<u64>>>,
    mut stop: watch::Receiver<bool>,
) -> u64 {
    let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + every, every);
    let mut sent = 0;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return sent,
        }
        let leases = held.lock().map(|h| h.clone()).unwrap_or_default();
        if c.heartbeat(worker_id, leases).await.is_ok() {
            sent += 1;
        }
    }
}

/// Consecutive failed RPCs after which a simulated worker gives up.
const MAX_FAILURES: u32 = 50;

/// What one simulated worker did.
struct WorkerRun {
    completed: u64,
    latencies: Vec<f64>,
    last: Instant,
    heartbeats: u64,
    failures: u64,
}

/// Counts a failed RPC and waits before the retry, as a real worker does (a transport
/// error or an overloaded coordinator is "try again"); an error after
/// [`MAX_FAILURES`] in a row ends the run.
async fn failed(e: tonic::Status, failures: &mut u64, in_a_row: &mut u32) -> anyhow::Result<()> {
    *failures += 1;
    *in_a_row += 1;
    anyhow::ensure!(
        *in_a_row < MAX_FAILURES,
        "{MAX_FAILURES} RPCs in a row failed, the last: {e}"
    );
    tokio::time::sleep(Duration::from_millis(50 * u64::from((*in_a_row).min(10)))).await;
    Ok(())
}

/// One simulated worker; with a schedule `(start, period)` its k-th cycle starts at
/// `start + k * period`. Failed RPCs are retried (the results of a completion that
/// failed are sent again: a repeat is answered as a duplicate).
async fn simulated_worker(
    plan: Plan,
    schedule: Option<(tokio::time::Instant, Duration)>,
) -> anyhow::Result<WorkerRun> {
    let mut c = Client::new(rpc::channel(&plan.url, None)?, BearerToken::new(None)?);
    let (mut failures, mut in_a_row) = (0u64, 0u32);
    let reg = loop {
        match c.register("bench", 1, &SlurmIds::default(), "bench").await {
            Ok(r) => break r,
            Err(e) => failed(e, &mut failures, &mut in_a_row).await?,
        }
    };
    let held = Arc::new(Mutex::new(Vec::new()));
    let (stop, stopped) = watch::channel(false);
    let beats = plan.heartbeats.then(|| {
        tokio::spawn(heartbeat(
            c.clone(),
            reg.worker_id,
            reg.heartbeat_interval,
            held.clone(),
            stopped,
        ))
    });
    let noop = serde_json::to_string(&goodbody_common::job::JobOutput::Noop)?;
    let mut latencies = Vec::new();
    let mut done = 0;
    let mut last = Instant::now();
    for cycle in 0u32.. {
        if let Some((start, period)) = schedule {
            tokio::time::sleep_until(start + period * cycle).await;
        }
        let t = Instant::now();
        let (leases, left) = match c.acquire(reg.worker_id, plan.batch, 0).await {
            Ok(v) => v,
            Err(e) => {
                failed(e, &mut failures, &mut in_a_row).await?;
                continue;
            }
        };
        in_a_row = 0;
        latencies.push(t.elapsed().as_secs_f64() * 1e3);
        if leases.is_empty() {
            if left == 0 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
            continue;
        }
        if let Ok(mut h) = held.lock() {
            *h = leases.iter().map(|l| l.lease_id).collect();
        }
        let mut items = Vec::with_capacity(leases.len());
        for l in &leases {
            let (output, blob) = if plan.synthetic {
                synthetic::result(&l.identity, &l.spec_json)?
            } else {
                (noop.clone(), Vec::new())
            };
            items.push((l.lease_id, output, blob, Provenance::default()));
        }
        let answers = loop {
            let t = Instant::now();
            match c.complete_many(reg.worker_id, items.clone()).await {
                Ok(a) => {
                    latencies.push(t.elapsed().as_secs_f64() * 1e3);
                    in_a_row = 0;
                    break a;
                }
                Err(e) => failed(e, &mut failures, &mut in_a_row).await?,
            }
        };
        for (lease, r) in answers {
            r.map_err(|e| anyhow::anyhow!("lease {lease} refused: {}", e.message()))?;
            done += 1;
        }
        if let Ok(mut h) = held.lock() {
            h.clear();
        }
        last = Instant::now();
    }
    let _ = stop.send(true);
    let sent = match beats {
        Some(b) => b.await?,
        None => 0,
    };
    Ok(WorkerRun {
        completed: done,
        latencies,
        last,
        heartbeats: sent,
        failures,
    })
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs the load test.
pub async fn run(args: &BenchArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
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
    let campaign = match &args.campaign {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("--campaign {}: {e}", path.display()))?;
            goodbody_common::campaign::parse(&text, &path.display().to_string())?
        }
        None => goodbody_common::campaign::parse(
            &format!(
                "name = \"bench\"\n[noop]\ncount = {}\nmillis = 0\n",
                args.jobs
            ),
            "bench",
        )?,
    };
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
    let result = async {
        let clock: Arc<dyn Clock> = Arc::new(SystemClock);
        let store = Store::open(&db).await?;
        let t = Instant::now();
        let submitted = store.submit(&campaign, "", clock.now_ms()).await?;
        let submit_s = t.elapsed().as_secs_f64();
        let jobs: u64 = submitted.phases.iter().map(|p| p.added).sum();
        // The coordinator: in this process, or its own (the store handed over to it).
        let (stop, stopped) = watch::channel(false);
        let (stop_dashboard, dashboard_stopped) = watch::channel(false);
        let (url, web, server, external) = if args.coordinator_process {
            store.close().await;
            let p = process::CoordinatorProcess::start(&db, args.dashboard_poll > 0.0).await?;
            (p.url.clone(), p.dashboard, None, Some(p))
        } else {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
            let url = format!("http://{}", listener.local_addr()?);
            let config = ServerConfig {
                policy: LeasePolicy::default(),
                ..ServerConfig::default()
            };
            let mut rx = stopped.clone();
            let server = tokio::spawn(server::run(
                listener.into(),
                store.clone(),
                config,
                clock.clone(),
                async move {
                    let _ = rx.wait_for(|s| *s).await;
                },
            ));
            // The dashboard, as the coordinator serves it.
            let web = if args.dashboard_poll > 0.0 {
                let web = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
                let addr = web.local_addr()?;
                let d = goodbody_coordinator::dashboard::Dashboard::new(
                    store.reader().await?,
                    None,
                    Arc::new(SystemClock),
                    90_000,
                );
                let mut rx = dashboard_stopped.clone();
                tokio::spawn(goodbody_coordinator::dashboard::serve(web, d, async move {
                    let _ = rx.wait_for(|s| *s).await;
                }));
                Some(addr)
            } else {
                None
            };
            (url, web, Some(server), None)
        };
        let measured_pid = external.as_ref().map_or(std::process::id(), |p| p.pid());
        let (stop_sampling, sampling_stopped) = watch::channel(false);
        let sampler = tokio::spawn(process::sample(measured_pid, sampling_stopped));
        let (stop_polling, polling_stopped) = watch::channel(false);
        let poller = web.map(|addr| {
            tokio::spawn(poll_dashboard(
                addr,
                args.dashboard_poll,
                polling_stopped.clone(),
            ))
        });
        let follower = (args.follow_poll > 0.0).then(|| {
            tokio::spawn(follow::follow(
                url.clone(),
                args.follow_poll,
                polling_stopped.clone(),
            ))
        });
        // Paced workers share the offered load evenly, their schedules staggered.
        let period = (args.rate > 0.0)
            .then(|| Duration::from_secs_f64(args.workers as f64 * args.batch as f64 / args.rate));
        let start = tokio::time::Instant::now() + Duration::from_millis(50);
        let t0 = start.into_std();
        let plan = Plan {
            url: url.clone(),
            batch: args.batch,
            synthetic: args.campaign.is_some(),
            heartbeats: args.heartbeats,
        };
        let tasks: Vec<_> = (0..args.workers)
            .map(|w| {
                let schedule =
                    period.map(|p| (start + p.mul_f64(w as f64 / args.workers as f64), p));
                tokio::spawn(simulated_worker(plan.clone(), schedule))
            })
            .collect();
        let mut completed = 0;
        let mut latencies = Vec::new();
        let mut end = t0;
        let mut heartbeats = 0;
        let mut failures = 0;
        for t in tasks {
            let w = t.await??;
            completed += w.completed;
            latencies.extend(w.latencies);
            end = end.max(w.last);
            heartbeats += w.heartbeats;
            failures += w.failures;
        }
        // From the first scheduled request to the last result taken.
        let elapsed = end.saturating_duration_since(t0).as_secs_f64().max(1e-9);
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
            follower_ok(args.follow_poll, followed.rows, jobs),
            "the follower read {} results of {jobs}",
            followed.rows
        );
        let _ = stop_sampling.send(true);
        let peaks = sampler.await?;
        let _ = stop_dashboard.send(true);
        let _ = stop.send(true);
        if let Some(server) = server {
            server.await??;
            store.close().await;
        }
        if let Some(p) = external {
            p.stop().await?;
        }
        anyhow::ensure!(completed == jobs, "completed {completed} of {jobs} jobs");
        latencies.sort_by(f64::total_cmp);
        Ok::<_, anyhow::Error>(BenchReport {
            jobs: completed,
            workers: args.workers,
            batch: args.batch,
            offered_per_s: args.rate,
            elapsed_s: elapsed,
            completions_per_s: completed as f64 / elapsed,
            rpc_p50_ms: percentile(&latencies, 0.5),
            rpc_p99_ms: percentile(&latencies, 0.99),
            rpcs: latencies.len(),
            sqlite_synchronous: "NORMAL (WAL)",
            dashboard_poll_per_s: args.dashboard_poll,
            dashboard_fetches: fetches.len(),
            dashboard_p50_ms: percentile(&fetches, 0.5),
            dashboard_p99_ms: percentile(&fetches, 0.99),
            follow_poll_per_s: args.follow_poll,
            follow_polls: followed.polls,
            follow_statuses: followed.statuses,
            follow_rows: followed.rows,
            follow_lag_p50_ms: percentile(&followed.lag_ms, 0.5),
            follow_lag_p99_ms: percentile(&followed.lag_ms, 0.99),
            follow_lag_max_ms: followed.lag_ms.last().copied().unwrap_or(0.0),
            campaign: campaign.name.clone(),
            submit_s,
            heartbeats,
            rpc_failures: failures,
            measured: if args.coordinator_process {
                "coordinator"
            } else {
                "bench"
            },
            peak_rss_mb: peaks.rss_mb,
            peak_fds: peaks.fds,
        })
    }
    .await;
    let _ = std::fs::remove_dir_all(&dir);
    let r = result?;
    out.print(&r, |out, r| {
        let mode = if r.offered_per_s > 0.0 { format!("offered {:.0}/s", r.offered_per_s) } else { "closed loop".into() };
        writeln!(
            out,
            "{} jobs of {} (submitted in {:.2} s), {} workers, batch {}, {mode}: {:.0} completions/s, RPC p50 {:.2} ms, p99 {:.2} ms ({} RPCs, {:.2} s)",
            r.jobs, r.campaign, r.submit_s, r.workers, r.batch, r.completions_per_s, r.rpc_p50_ms, r.rpc_p99_ms, r.rpcs, r.elapsed_s
        )?;
        writeln!(
            out,
            "{}: peak memory {:.1} MiB, peak open descriptors {}; {} heartbeats; {} RPCs failed and retried",
            r.measured, r.peak_rss_mb, r.peak_fds, r.heartbeats, r.rpc_failures
        )?;
        if r.dashboard_poll_per_s > 0.0 {
            writeln!(
                out,
                "dashboard polled {}/s (overview and API each): {} fetches, p50 {:.2} ms, p99 {:.2} ms",
                r.dashboard_poll_per_s, r.dashboard_fetches, r.dashboard_p50_ms, r.dashboard_p99_ms
            )?;
        }
        if r.follow_poll_per_s > 0.0 {
            writeln!(
                out,
                "results followed {}/s: {} ticks, {} statuses, {} results, lag p50 {:.0} ms, p99 {:.0} ms, max {:.0} ms",
                r.follow_poll_per_s, r.follow_polls, r.follow_statuses, r.follow_rows, r.follow_lag_p50_ms, r.follow_lag_p99_ms, r.follow_lag_max_ms
            )?;
        }
        Ok(())
    })
}

/// Whether the follower, when there was one, read every result stored.
fn follower_ok(hz: f64, rows: usize, jobs: u64) -> bool {
    hz == 0.0 || rows as u64 == jobs
}
