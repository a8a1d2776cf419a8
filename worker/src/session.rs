//! The worker's main loop: register, keep every slot busy with leases, heartbeat all
//! leases in one RPC, checkpoint periodically, deliver results (retrying while the
//! coordinator is unreachable), and on a stop signal checkpoint, release and exit.

use std::collections::{HashMap, VecDeque};
use std::future::Future;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use crate::rpc::{self, BearerToken, Client, Provenance, Slurm};
use crate::runner::{self, Control, Event};

/// Everything a worker needs to know (built from flags, or directly by tests).
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Coordinator URL.
    pub coordinator: String,
    /// Shared token.
    pub token: Option<String>,
    /// PEM CA certificate to trust for TLS.
    pub tls_ca: Option<Vec<u8>>,
    /// Jobs run at once.
    pub slots: usize,
    /// Exit once the coordinator has no pending or leased jobs left.
    pub exit_when_idle: bool,
    /// Stop (checkpoint, release, exit) after this long.
    pub max_runtime: Option<Duration>,
    /// Checkpoint running jobs this often.
    pub checkpoint_every: Duration,
    /// How long a stop may take before the worker exits regardless.
    pub drain_timeout: Duration,
    /// How often to ask for work when idle.
    pub poll_interval: Duration,
    /// Host name for provenance.
    pub host: String,
    /// SLURM identity for provenance.
    pub slurm: Slurm,
    /// Build version for provenance.
    pub build: String,
}

impl WorkerConfig {
    /// Defaults for everything but the coordinator URL.
    pub fn new(coordinator: impl Into<String>) -> Self {
        Self {
            coordinator: coordinator.into(),
            token: None,
            tls_ca: None,
            slots: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            exit_when_idle: false,
            max_runtime: None,
            checkpoint_every: Duration::from_secs(60),
            drain_timeout: Duration::from_secs(20),
            poll_interval: Duration::from_millis(250),
            host: hostname(),
            slurm: Slurm::from_env(),
            build: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// The machine's host name.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| "unknown".into())
}

/// Why the worker stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitReason {
    /// Nothing left to do.
    Idle,
    /// A stop signal (SIGTERM/SIGINT or the embedding program).
    Stopped,
    /// `--max-runtime` elapsed.
    MaxRuntime,
}

enum Outgoing {
    Complete { lease_id: u64, result_json: String, blob: Vec<u8>, prov: Provenance },
    Fail { lease_id: u64, error: String },
}

struct Running {
    control: Arc<Control>,
    revoked: bool,
}

const RPC_TIMEOUT: Duration = Duration::from_secs(5);

async fn timed<T>(f: impl Future<Output = Result<T, tonic::Status>>) -> Result<T, tonic::Status> {
    tokio::time::timeout(RPC_TIMEOUT, f).await.unwrap_or_else(|_| Err(tonic::Status::deadline_exceeded("coordinator did not answer in time")))
}

/// Runs the worker until it is idle, stopped by `stop`, or out of time.
pub async fn run(config: WorkerConfig, stop: impl Future<Output = ()>) -> anyhow::Result<ExitReason> {
    let channel = rpc::channel(&config.coordinator, config.tls_ca.as_deref())?;
    let mut client = Client::new(channel, BearerToken::new(config.token.as_deref())?);
    tokio::pin!(stop);
    let started = Instant::now();
    let slots = config.slots.max(1);

    // Register, retrying with jittered backoff until the coordinator answers.
    let mut backoff = Duration::from_millis(200);
    let mut reg = loop {
        tokio::select! {
            r = timed(client.register(&config.host, slots as u32, &config.slurm, &config.build)) => match r {
                Ok(r) => break r,
                Err(e) if e.code() == tonic::Code::Unauthenticated || e.code() == tonic::Code::FailedPrecondition => {
                    anyhow::bail!("coordinator refused registration: {}", e.message());
                }
                Err(e) => {
                    tracing::warn!(error = %e.message(), "coordinator unreachable; retrying");
                    tokio::time::sleep(jitter(backoff)).await;
                    backoff = (backoff * 2).min(Duration::from_secs(10));
                }
            },
            _ = &mut stop => return Ok(ExitReason::Stopped),
        }
    };
    tracing::info!(worker = reg.worker_id, slots, "registered");

    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();
    let mut running: HashMap<u64, Running> = HashMap::new();
    let mut outbox: VecDeque<Outgoing> = VecDeque::new();
    let mut checkpoints: HashMap<u64, (Vec<u8>, f64)> = HashMap::new();
    let mut to_release: Vec<u64> = Vec::new();
    let mut draining: Option<(Instant, ExitReason)> = None;
    let mut last_heartbeat = Instant::now();
    let mut last_checkpoint = Instant::now();
    let mut next_acquire = Instant::now();
    let mut idle_polls = 0u32;
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);

    loop {
        tokio::select! {
            _ = &mut stop, if draining.is_none() => {
                tracing::info!(jobs = running.len(), "stop requested: checkpointing and releasing");
                draining = Some((Instant::now(), ExitReason::Stopped));
                for r in running.values() { r.control.stop.store(true, Ordering::Relaxed); }
            }
            Some(ev) = rx.recv() => match ev {
                Event::Checkpoint { lease_id, data, cpu_seconds } => { checkpoints.insert(lease_id, (data, cpu_seconds)); }
                Event::Stopped { lease_id, data, cpu_seconds } => {
                    if let Some(r) = running.remove(&lease_id) {
                        if !r.revoked {
                            if !data.is_empty() { checkpoints.insert(lease_id, (data, cpu_seconds)); }
                            to_release.push(lease_id);
                        } else {
                            checkpoints.remove(&lease_id);
                        }
                    }
                }
                Event::Finished { lease_id, result_json, blob, cpu_seconds, wall_seconds } => {
                    running.remove(&lease_id);
                    checkpoints.remove(&lease_id);
                    let prov = Provenance { host: config.host.clone(), slurm: config.slurm.clone(), cpu_seconds, wall_seconds, build: config.build.clone() };
                    outbox.push_back(Outgoing::Complete { lease_id, result_json, blob, prov });
                    next_acquire = Instant::now();
                }
                Event::Failed { lease_id, error } => {
                    running.remove(&lease_id);
                    checkpoints.remove(&lease_id);
                    tracing::warn!(lease = lease_id, %error, "job failed");
                    outbox.push_back(Outgoing::Fail { lease_id, error });
                    next_acquire = Instant::now();
                }
            },
            _ = tick.tick() => {}
        }

        if draining.is_none() {
            if let Some(max) = config.max_runtime {
                if started.elapsed() >= max {
                    tracing::info!("maximum runtime reached: checkpointing and releasing");
                    draining = Some((Instant::now(), ExitReason::MaxRuntime));
                    for r in running.values() { r.control.stop.store(true, Ordering::Relaxed); }
                }
            }
        }

        // Deliver results (in one request, one transaction) and errors; keep them while
        // the coordinator is away.
        if outbox.iter().any(|m| matches!(m, Outgoing::Complete { .. })) {
            let batch: Vec<(u64, String, Vec<u8>, Provenance)> = outbox
                .iter()
                .filter_map(|m| match m {
                    Outgoing::Complete { lease_id, result_json, blob, prov } => Some((*lease_id, result_json.clone(), blob.clone(), prov.clone())),
                    Outgoing::Fail { .. } => None,
                })
                .take(256)
                .collect();
            if let Ok(answers) = timed(client.complete_many(reg.worker_id, batch)).await {
                for (lease_id, r) in answers {
                    let settled = match r {
                        Ok(()) => true,
                        Err(e) if rpc::is_final(&e) => {
                            tracing::warn!(lease = lease_id, error = %e.message(), "coordinator refused a result; dropping it");
                            true
                        }
                        Err(_) => false,
                    };
                    if settled {
                        outbox.retain(|m| !matches!(m, Outgoing::Complete { lease_id: l, .. } if *l == lease_id));
                    }
                }
            }
        }
        while let Some(pos) = outbox.iter().position(|m| matches!(m, Outgoing::Fail { .. })) {
            let Outgoing::Fail { lease_id, error } = &outbox[pos] else { unreachable!() };
            match timed(client.fail(reg.worker_id, *lease_id, error.clone())).await {
                Ok(()) => {
                    outbox.remove(pos);
                }
                Err(e) if rpc::is_final(&e) => {
                    tracing::warn!(error = %e.message(), "coordinator refused an error report; dropping it");
                    outbox.remove(pos);
                }
                Err(_) => break,
            }
        }

        // Checkpoints: the latest per lease.
        let pending: Vec<u64> = checkpoints.keys().copied().collect();
        for lease_id in pending {
            let (data, cpu) = checkpoints[&lease_id].clone();
            match timed(client.put_checkpoint(reg.worker_id, lease_id, data, cpu)).await {
                Ok(()) => { checkpoints.remove(&lease_id); }
                Err(e) if rpc::is_final(&e) => {
                    checkpoints.remove(&lease_id);
                    if let Some(r) = running.get_mut(&lease_id) {
                        tracing::warn!(lease = lease_id, error = %e.message(), "lease lost; stopping its job");
                        r.revoked = true;
                        r.control.stop.store(true, Ordering::Relaxed);
                    }
                    to_release.retain(|&l| l != lease_id);
                }
                Err(_) => break,
            }
        }

        if let Some((since, reason)) = draining {
            let timed_out = since.elapsed() > config.drain_timeout;
            if running.is_empty() && checkpoints.is_empty() && outbox.is_empty() || timed_out {
                if !to_release.is_empty() {
                    let why = if reason == ExitReason::Stopped { "preempted" } else { "shutdown" };
                    if let Err(e) = timed(client.release(reg.worker_id, to_release.clone(), why)).await {
                        tracing::warn!(error = %e.message(), "could not release leases; they will expire");
                    }
                }
                if timed_out {
                    tracing::warn!("stop took longer than the drain timeout; exiting anyway");
                }
                return Ok(reason);
            }
            continue;
        }

        // Heartbeat every lease in one RPC.
        if last_heartbeat.elapsed() >= reg.heartbeat_interval && !running.is_empty() {
            let ids: Vec<u64> = running.keys().copied().collect();
            match timed(client.heartbeat(reg.worker_id, ids)).await {
                Ok(invalid) => {
                    last_heartbeat = Instant::now();
                    for (lease_id, reason) in invalid {
                        if let Some(r) = running.get_mut(&lease_id) {
                            tracing::warn!(lease = lease_id, %reason, "coordinator says stop this job");
                            r.revoked = true;
                            r.control.stop.store(true, Ordering::Relaxed);
                        }
                    }
                }
                Err(e) => tracing::debug!(error = %e.message(), "heartbeat failed; will retry"),
            }
        }

        if last_checkpoint.elapsed() >= config.checkpoint_every {
            last_checkpoint = Instant::now();
            for r in running.values() { r.control.checkpoint.store(true, Ordering::Relaxed); }
        }

        // Keep every slot busy.
        let free = slots.saturating_sub(running.len());
        if free > 0 && Instant::now() >= next_acquire {
            let remaining = config.max_runtime.map(|m| m.saturating_sub(started.elapsed()).as_secs().max(1)).unwrap_or(0);
            match timed(client.acquire(reg.worker_id, free as u32, remaining)).await {
                Ok((leases, left)) => {
                    if leases.is_empty() {
                        next_acquire = Instant::now() + config.poll_interval;
                        idle_polls += 1;
                        if config.exit_when_idle && running.is_empty() && outbox.is_empty() && left == 0 && idle_polls >= 2 {
                            tracing::info!("no work left; exiting");
                            return Ok(ExitReason::Idle);
                        }
                    } else {
                        idle_polls = 0;
                    }
                    for lease in leases {
                        let control = Arc::new(Control::default());
                        let lease_id = lease.lease_id;
                        tracing::debug!(lease = lease_id, job = lease.job_id, attempt = lease.attempt, resumed = !lease.checkpoint.is_empty(), "starting job");
                        if let Err(e) = runner::spawn(lease, control.clone(), tx.clone()) {
                            outbox.push_back(Outgoing::Fail { lease_id, error: format!("cannot start a thread: {e}") });
                            continue;
                        }
                        running.insert(lease_id, Running { control, revoked: false });
                    }
                }
                Err(e) if e.code() == tonic::Code::NotFound => {
                    tracing::warn!("coordinator does not know this worker; registering again");
                    if let Ok(r) = timed(client.register(&config.host, slots as u32, &config.slurm, &config.build)).await {
                        reg = r;
                    }
                    next_acquire = Instant::now() + config.poll_interval;
                }
                Err(e) => {
                    tracing::debug!(error = %e.message(), "acquire failed; will retry");
                    next_acquire = Instant::now() + jitter(config.poll_interval * 4);
                }
            }
        }
    }
}

/// A duration scaled by a pseudo-random factor in [0.5, 1.5).
fn jitter(d: Duration) -> Duration {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|t| t.subsec_nanos()).unwrap_or(0);
    let f = 0.5 + (nanos % 1000) as f64 / 1000.0;
    d.mul_f64(f)
}
