//! `coordctl bench`: a load test of the coordinator through the real gRPC path and the
//! real SQLite store. Simulated workers lease `noop` jobs in batches and hand the results
//! back in batches, as real workers do. Closed loop (the default) every worker asks again
//! the moment it has an answer, so latency is mostly the queue of the other workers'
//! requests; with `--rate` the workers follow a fixed schedule that together offers that
//! many completions per second, and the latencies are those of a coordinator under that
//! load.

use std::sync::Arc;
use std::time::{Duration, Instant};

use goodbody_worker::rpc::{self, BearerToken, Client, Provenance, SlurmIds};
use clap::Args;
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
}

/// Fetches `path` from `addr` over HTTP/1.1 and checks it is answered 200.
async fn fetch(addr: std::net::SocketAddr, path: &str) -> anyhow::Result<()> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await?;
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes()).await?;
    let mut answer = Vec::new();
    s.read_to_end(&mut answer).await?;
    anyhow::ensure!(answer.starts_with(b"HTTP/1.1 200"), "dashboard {path}: {}", String::from_utf8_lossy(&answer[..answer.len().min(80)]));
    Ok(())
}

/// Fetches the overview and `/api/status`, `hz` times a second each, until `stop`; the
/// time each fetch took, in ms.
async fn poll_dashboard(addr: std::net::SocketAddr, hz: f64, mut stop: watch::Receiver<bool>) -> anyhow::Result<Vec<f64>> {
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

/// One simulated worker; with a schedule `(start, period)` its k-th cycle starts at
/// `start + k * period`. Returns the jobs it completed, its RPC latencies and when its last
/// result was taken.
async fn simulated_worker(url: String, batch: u32, schedule: Option<(tokio::time::Instant, Duration)>) -> anyhow::Result<(u64, Vec<f64>, Instant)> {
    let mut c = Client::new(rpc::channel(&url, None)?, BearerToken::new(None)?);
    let reg = c.register("bench", 1, &SlurmIds::default(), "bench").await?;
    let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop)?;
    let mut latencies = Vec::new();
    let mut done = 0;
    let mut last = Instant::now();
    for cycle in 0u32.. {
        if let Some((start, period)) = schedule {
            tokio::time::sleep_until(start + period * cycle).await;
        }
        let t = Instant::now();
        let (leases, left) = c.acquire(reg.worker_id, batch, 0).await?;
        latencies.push(t.elapsed().as_secs_f64() * 1e3);
        if leases.is_empty() {
            if left == 0 {
                return Ok((done, latencies, last));
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
            continue;
        }
        let items = leases.iter().map(|l| (l.lease_id, output.clone(), Vec::new(), Provenance::default())).collect();
        let t = Instant::now();
        let answers = c.complete_many(reg.worker_id, items).await?;
        latencies.push(t.elapsed().as_secs_f64() * 1e3);
        for (lease, r) in answers {
            r.map_err(|e| anyhow::anyhow!("lease {lease} refused: {}", e.message()))?;
            done += 1;
        }
        last = Instant::now();
    }
    Ok((done, latencies, last))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs the load test.
pub async fn run(args: &BenchArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    anyhow::ensure!(args.jobs >= 1 && args.jobs <= 10_000_000, "--jobs must be between 1 and 10,000,000");
    anyhow::ensure!(args.workers >= 1 && args.workers <= 4096, "--workers must be between 1 and 4096");
    anyhow::ensure!(args.batch >= 1 && args.batch <= 4096, "--batch must be between 1 and 4096");
    anyhow::ensure!(args.rate.is_finite() && (0.0..=1e7).contains(&args.rate), "--rate must be between 0 and 10,000,000 completions per second");
    anyhow::ensure!(
        args.dashboard_poll.is_finite() && (0.0..=1000.0).contains(&args.dashboard_poll),
        "--dashboard-poll must be between 0 and 1000 fetches per second"
    );
    let dir = std::env::temp_dir().join(format!("goodbody-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let db = dir.join("bench.db");
    let result = async {
        let store = Store::open(&db).await?;
        let campaign = goodbody_common::campaign::parse(&format!("name = \"bench\"\n[noop]\ncount = {}\nmillis = 0\n", args.jobs), "bench")?;
        let clock: Arc<dyn Clock> = Arc::new(SystemClock);
        store.submit(&campaign, "", clock.now_ms()).await?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let (stop, stopped) = watch::channel(false);
        let config = ServerConfig { policy: LeasePolicy::default(), ..ServerConfig::default() };
        let server = {
            let mut rx = stopped.clone();
            tokio::spawn(server::run(listener, store.clone(), config, clock, async move {
                let _ = rx.wait_for(|s| *s).await;
            }))
        };
        // The dashboard, as the coordinator serves it, and its poller.
        let (stop_polling, polling_stopped) = watch::channel(false);
        let (stop_dashboard, dashboard_stopped) = watch::channel(false);
        let poller = if args.dashboard_poll > 0.0 {
            let web = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
            let addr = web.local_addr()?;
            let d = goodbody_coordinator::dashboard::Dashboard::new(store.reader().await?, None, Arc::new(SystemClock), 90_000);
            let mut rx = dashboard_stopped.clone();
            tokio::spawn(goodbody_coordinator::dashboard::serve(web, d, async move {
                let _ = rx.wait_for(|s| *s).await;
            }));
            Some(tokio::spawn(poll_dashboard(addr, args.dashboard_poll, polling_stopped.clone())))
        } else {
            None
        };
        // Paced workers share the offered load evenly, their schedules staggered.
        let period = (args.rate > 0.0).then(|| Duration::from_secs_f64(args.workers as f64 * args.batch as f64 / args.rate));
        let start = tokio::time::Instant::now() + Duration::from_millis(50);
        let t0 = start.into_std();
        let tasks: Vec<_> = (0..args.workers)
            .map(|w| {
                let schedule = period.map(|p| (start + p.mul_f64(w as f64 / args.workers as f64), p));
                tokio::spawn(simulated_worker(url.clone(), args.batch, schedule))
            })
            .collect();
        let mut completed = 0;
        let mut latencies = Vec::new();
        let mut end = t0;
        for t in tasks {
            let (n, l, last) = t.await??;
            completed += n;
            latencies.extend(l);
            end = end.max(last);
        }
        // From the first scheduled request to the last result taken.
        let elapsed = end.saturating_duration_since(t0).as_secs_f64().max(1e-9);
        let _ = stop_polling.send(true);
        let mut fetches = match poller {
            Some(p) => p.await??,
            None => Vec::new(),
        };
        fetches.sort_by(f64::total_cmp);
        let _ = stop_dashboard.send(true);
        let _ = stop.send(true);
        server.await??;
        store.close().await;
        anyhow::ensure!(completed == args.jobs, "completed {completed} of {} jobs", args.jobs);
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
        })
    }
    .await;
    let _ = std::fs::remove_dir_all(&dir);
    let r = result?;
    out.print(&r, |out, r| {
        let mode = if r.offered_per_s > 0.0 { format!("offered {:.0}/s", r.offered_per_s) } else { "closed loop".into() };
        writeln!(
            out,
            "{} noop jobs, {} workers, batch {}, {mode}: {:.0} completions/s, RPC p50 {:.2} ms, p99 {:.2} ms ({} RPCs, {:.2} s)",
            r.jobs, r.workers, r.batch, r.completions_per_s, r.rpc_p50_ms, r.rpc_p99_ms, r.rpcs, r.elapsed_s
        )?;
        if r.dashboard_poll_per_s > 0.0 {
            writeln!(
                out,
                "dashboard polled {}/s (overview and API each): {} fetches, p50 {:.2} ms, p99 {:.2} ms",
                r.dashboard_poll_per_s, r.dashboard_fetches, r.dashboard_p50_ms, r.dashboard_p99_ms
            )?;
        }
        Ok(())
    })
}
