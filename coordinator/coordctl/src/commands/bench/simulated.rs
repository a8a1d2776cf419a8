//! The simulated workers: each registers, leases jobs in batches and hands their results
//! back in batches, retrying what fails as a real worker does, on a schedule of its own
//! under `--rate` or flat out; [`drive`] runs them all and sums what they did.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use goodbody_worker::rpc::{self, BearerToken, Client, Provenance, SlurmIds};
use tokio::sync::watch;

use super::synthetic;

/// What a simulated worker does besides leasing and completing.
#[derive(Clone)]
pub struct Plan {
    pub url: String,
    pub batch: u32,
    /// Made-up results of the leased job's kind (`--campaign`), else noop results.
    pub synthetic: bool,
    pub heartbeats: bool,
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

/// What every simulated worker did, together.
pub struct Totals {
    /// Jobs completed.
    pub completed: u64,
    /// Every RPC's latency in ms (acquire and complete), sorted.
    pub latencies: Vec<f64>,
    /// Seconds from the first scheduled request to the last result taken.
    pub elapsed_s: f64,
    /// Heartbeats sent.
    pub heartbeats: u64,
    /// RPCs that failed and were retried.
    pub failures: u64,
}

/// Runs `workers` simulated workers to the end of the campaign. Under a `rate` (> 0)
/// they share the offered load evenly, their schedules staggered.
pub async fn drive(plan: Plan, workers: usize, rate: f64) -> anyhow::Result<Totals> {
    let period = (rate > 0.0)
        .then(|| Duration::from_secs_f64(workers as f64 * f64::from(plan.batch) / rate));
    let start = tokio::time::Instant::now() + Duration::from_millis(50);
    let t0 = start.into_std();
    let tasks: Vec<_> = (0..workers)
        .map(|w| {
            let schedule = period.map(|p| (start + p.mul_f64(w as f64 / workers as f64), p));
            tokio::spawn(simulated_worker(plan.clone(), schedule))
        })
        .collect();
    let mut totals = Totals {
        completed: 0,
        latencies: Vec::new(),
        elapsed_s: 0.0,
        heartbeats: 0,
        failures: 0,
    };
    let mut end = t0;
    for t in tasks {
        let w = t.await??;
        totals.completed += w.completed;
        totals.latencies.extend(w.latencies);
        end = end.max(w.last);
        totals.heartbeats += w.heartbeats;
        totals.failures += w.failures;
    }
    totals.latencies.sort_by(f64::total_cmp);
    totals.elapsed_s = end.saturating_duration_since(t0).as_secs_f64().max(1e-9);
    Ok(totals)
}
