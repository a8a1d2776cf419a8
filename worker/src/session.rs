//! The worker's session: register, keep every thread busy with leases, heartbeat all
//! leases in one RPC, checkpoint periodically, deliver results (kept and retried while
//! the coordinator is unreachable), and on a stop signal checkpoint, release and exit.
//!
//! The state lives in [`Lifecycle`]; this module carries out its network side, each
//! part on its own schedule of Tokio's clock (so tests run it on a paused clock):
//! heartbeats in a task of their own, never waiting behind an upload or a stalled
//! acquire; deliveries when there is something to deliver and again after a failure;
//! acquires when a thread is free. Nothing polls.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, watch};
use tokio::time::{sleep_until, Instant};

use crate::control::{Control, Event};
use crate::lifecycle::{ExitReason, Lifecycle};
use crate::pool::Pool;
use crate::rpc::{self, BearerToken, Client, Provenance, SlurmIds};
use crate::runner;

/// Everything a worker needs to know (built from flags, or directly by tests).
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Coordinator URL (with `coordinator_file`, that file's name, for messages).
    pub coordinator: String,
    /// A file holding the coordinator's URL, followed as it changes
    /// (`--coordinator-file`; `goodbody_proto::channel::followed`).
    pub coordinator_file: Option<std::path::PathBuf>,
    /// Shared token.
    pub token: Option<String>,
    /// PEM CA certificate to trust for TLS.
    pub tls_ca: Option<Vec<u8>>,
    /// Computing threads (the `--threads` flag).
    pub threads: usize,
    /// Jobs each computing thread holds at once (the `--cohort` flag): a thread's
    /// training runs of one body share the kernel's lane groups. 1 runs one job per
    /// thread.
    pub cohort: usize,
    /// Exit once the coordinator has no pending or leased jobs left.
    pub exit_when_idle: bool,
    /// Stop (checkpoint, release, exit) after this long.
    pub max_runtime: Option<Duration>,
    /// Checkpoint running jobs this often.
    pub checkpoint_every: Duration,
    /// How long a stop may take before the worker exits regardless.
    pub drain_timeout: Duration,
    /// How often to ask for work when idle (and how long to wait before delivering
    /// again after a failed delivery).
    pub poll_interval: Duration,
    /// The deadline of each RPC of the worker: an unanswered request fails after it and
    /// is retried on the next schedule.
    pub rpc_timeout: Duration,
    /// Host name for provenance.
    pub host: String,
    /// SLURM identity for provenance.
    pub slurm: SlurmIds,
    /// Build for provenance ([`crate::build_info::BuildInfo::id`]).
    pub build: String,
    /// CPU model name for provenance.
    pub cpu: String,
    /// The kernel's instruction-set builds, for provenance: those the process's
    /// installed choice runs (`Choice::summary`, e.g. `avx512` or `avx512+avx2`), else
    /// the best this CPU runs, which the kernel then picks.
    pub isa: String,
}

impl WorkerConfig {
    /// Defaults for everything but the coordinator URL.
    pub fn new(coordinator: impl Into<String>) -> Self {
        Self {
            coordinator: coordinator.into(),
            coordinator_file: None,
            token: None,
            tls_ca: None,
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            cohort: 1,
            exit_when_idle: false,
            max_runtime: None,
            checkpoint_every: Duration::from_secs(60),
            drain_timeout: Duration::from_secs(20),
            poll_interval: Duration::from_millis(250),
            rpc_timeout: Duration::from_secs(5),
            host: hostname(),
            slurm: SlurmIds::from_env(),
            build: crate::build_info::BUILD.id(),
            cpu: cpu_model(),
            isa: goodbody_common::kernel::Isa::detect().name().to_string(),
        }
    }
}

pub use goodbody_proto::provenance::host_name as hostname;

/// The CPU's model name from `/proc/cpuinfo` (the first "model name" line), or "".
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find_map(|l| l.strip_prefix("model name"))
                .and_then(|rest| rest.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_default()
}

/// Resolves once the watch holds true (the guard `wait_for` returns is not held).
async fn until_set(rx: &mut watch::Receiver<bool>) {
    let _ = rx.wait_for(|s| *s).await;
}

/// Most results delivered in one request.
const MAX_RESULTS_PER_REQUEST: usize = 256;

async fn timed<T>(
    limit: Duration,
    f: impl Future<Output = Result<T, tonic::Status>>,
) -> Result<T, tonic::Status> {
    tokio::time::timeout(limit, f).await.unwrap_or_else(|_| {
        Err(tonic::Status::deadline_exceeded(
            "coordinator did not answer in time",
        ))
    })
}

/// Registers, retrying with jittered, bounded backoff until the coordinator answers;
/// `None` when stopped first.
async fn register(
    client: &mut Client,
    config: &WorkerConfig,
    stop: &mut watch::Receiver<bool>,
) -> anyhow::Result<Option<rpc::Registered>> {
    let mut backoff = Duration::from_millis(200);
    loop {
        let r = tokio::select! {
            r = timed(config.rpc_timeout, client.register(&config.host, config.threads as u32, &config.slurm, &config.build)) => r,
            _ = until_set(stop) => return Ok(None),
        };
        match r {
            Ok(r) => return Ok(Some(r)),
            Err(e)
                if e.code() == tonic::Code::Unauthenticated
                    || e.code() == tonic::Code::FailedPrecondition =>
            {
                anyhow::bail!("coordinator refused registration: {}", e.message());
            }
            Err(e) => {
                tracing::warn!(error = %e.message(), "coordinator unreachable; retrying");
                tokio::select! {
                    _ = tokio::time::sleep(jitter(backoff)) => {}
                    _ = until_set(stop) => return Ok(None),
                }
                backoff = (backoff * 2).min(Duration::from_secs(10));
            }
        }
    }
}

/// Heartbeats the current leases every `every`, on its own: an upload or acquire in
/// flight never delays it. Sends back the leases the coordinator no longer honours.
async fn heartbeats(
    mut client: Client,
    worker: watch::Receiver<u64>,
    leases: watch::Receiver<Vec<u64>>,
    every: Duration,
    limit: Duration,
    revoked: mpsc::UnboundedSender<(u64, String)>,
) {
    let mut tick = tokio::time::interval_at(Instant::now() + every, every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Leases the coordinator has refused, left out until the session's list drops them
    // (so a tick that comes before the session has seen the verdict does not ask again).
    let mut refused = std::collections::HashSet::new();
    loop {
        tick.tick().await;
        let published = leases.borrow().clone();
        refused.retain(|l| published.contains(l));
        let ids: Vec<u64> = published
            .into_iter()
            .filter(|l| !refused.contains(l))
            .collect();
        if ids.is_empty() {
            continue;
        }
        let worker_id = *worker.borrow();
        match timed(limit, client.heartbeat(worker_id, ids)).await {
            Ok(invalid) => {
                for r in invalid {
                    refused.insert(r.0);
                    if revoked.send(r).is_err() {
                        return;
                    }
                }
            }
            Err(e) => tracing::debug!(error = %e.message(), "heartbeat failed; will retry"),
        }
    }
}

/// Runs the worker until it is idle, stopped by `stop`, or out of time, connecting to
/// `config.coordinator`.
pub async fn run(
    config: WorkerConfig,
    stop: impl Future<Output = ()>,
) -> anyhow::Result<ExitReason> {
    let channel = match &config.coordinator_file {
        Some(file) => goodbody_proto::channel::followed(file, config.tls_ca.as_deref())?,
        None => rpc::channel(&config.coordinator, config.tls_ca.as_deref())?,
    };
    run_on(config, channel, stop).await
}

/// Runs the worker over a channel made by the caller (`config.coordinator` and
/// `config.tls_ca` are not used): the injected transport, as mini-redis injects its
/// listener, lets tests drive a whole worker in-process on a paused clock.
pub async fn run_on(
    config: WorkerConfig,
    channel: tonic::transport::Channel,
    stop: impl Future<Output = ()>,
) -> anyhow::Result<ExitReason> {
    let mut client = Client::new(channel, BearerToken::new(config.token.as_deref())?);
    let threads = config.threads.max(1);
    let started = Instant::now();
    let (stop_tx, mut stopped) = watch::channel(false);
    let stop_watch = async move {
        stop.await;
        let _ = stop_tx.send(true);
    };
    tokio::pin!(stop_watch);
    let session = async {
        let Some(reg) = register(&mut client, &config, &mut stopped).await? else {
            return Ok(ExitReason::Stopped);
        };
        tracing::info!(
            worker = reg.worker_id,
            threads,
            cohort = config.cohort.max(1),
            "registered"
        );
        let pool = Pool::new(threads)?;
        Session::new(&config, client, reg, started, pool)
            .run(&mut stopped)
            .await
    };
    tokio::pin!(session);
    // The stop future resolves once; the session sees it through the watch from then on.
    tokio::select! {
        r = &mut session => return r,
        _ = &mut stop_watch => {}
    }
    session.await
}

struct Session<'a> {
    config: &'a WorkerConfig,
    client: Client,
    reg: rpc::Registered,
    started: Instant,
    state: Lifecycle,
    events: (mpsc::UnboundedSender<Event>, mpsc::UnboundedReceiver<Event>),
    worker_id: watch::Sender<u64>,
    leases: watch::Sender<Vec<u64>>,
    revoked: mpsc::UnboundedReceiver<(u64, String)>,
    heartbeat: tokio::task::JoinHandle<()>,
    pool: Pool,
    prov: Provenance,
    next_acquire: Instant,
    next_delivery: Instant,
    idle_polls: u32,
}

impl Drop for Session<'_> {
    fn drop(&mut self) {
        // The heartbeat task lives exactly as long as the session.
        self.heartbeat.abort();
    }
}

impl<'a> Session<'a> {
    fn new(
        config: &'a WorkerConfig,
        client: Client,
        reg: rpc::Registered,
        started: Instant,
        pool: Pool,
    ) -> Self {
        let (worker_id, worker_rx) = watch::channel(reg.worker_id);
        let (leases, leases_rx) = watch::channel(Vec::new());
        let (revoked_tx, revoked) = mpsc::unbounded_channel();
        let heartbeat = tokio::spawn(heartbeats(
            client.clone(),
            worker_rx,
            leases_rx,
            reg.heartbeat_interval,
            config.rpc_timeout,
            revoked_tx,
        ));
        let prov = Provenance {
            host: config.host.clone(),
            slurm: config.slurm.clone(),
            build: config.build.clone(),
            cpu: config.cpu.clone(),
            isa: config.isa.clone(),
            ..Default::default()
        };
        let now = Instant::now();
        Self {
            config,
            client,
            reg,
            started,
            state: Lifecycle::default(),
            events: mpsc::unbounded_channel(),
            worker_id,
            leases,
            revoked,
            heartbeat,
            pool,
            prov,
            next_acquire: now,
            next_delivery: now,
            idle_polls: 0,
        }
    }

    fn publish_leases(&self) {
        self.leases.send_replace(self.state.lease_ids());
    }

    async fn run(mut self, stopped: &mut watch::Receiver<bool>) -> anyhow::Result<ExitReason> {
        let config = self.config;
        let far = Instant::now() + Duration::from_secs(86_400 * 365);
        let deadline = config.max_runtime.map(|m| self.started + m).unwrap_or(far);
        let mut checkpoint = tokio::time::interval_at(
            Instant::now() + config.checkpoint_every,
            config.checkpoint_every,
        );
        checkpoint.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            let draining = self.state.draining();
            let deliver_at = if self.state.has_undelivered() {
                self.next_delivery
            } else {
                far
            };
            let acquire_at = if draining.is_none() && self.state.running() < config.threads.max(1) {
                self.next_acquire
            } else {
                far
            };
            let drain_ends = draining
                .map(|(since, _)| since + config.drain_timeout)
                .unwrap_or(far);
            tokio::select! {
                _ = until_set(stopped), if draining.is_none() => {
                    tracing::info!(jobs = self.state.running(), "stop requested: checkpointing and releasing");
                    self.state.start_drain(Instant::now(), ExitReason::Stopped);
                }
                _ = sleep_until(deadline), if draining.is_none() => {
                    tracing::info!("maximum runtime reached: checkpointing and releasing");
                    self.state.start_drain(Instant::now(), ExitReason::MaxRuntime);
                }
                Some(ev) = self.events.1.recv() => {
                    if self.state.on_job_event(ev, &self.prov) {
                        self.next_acquire = Instant::now();
                    }
                    self.next_delivery = self.next_delivery.min(Instant::now());
                    self.publish_leases();
                }
                Some((lease_id, reason)) = self.revoked.recv() => {
                    self.state.revoke(lease_id, &reason);
                    self.publish_leases();
                }
                _ = checkpoint.tick(), if draining.is_none() => self.state.request_checkpoints(),
                _ = sleep_until(deliver_at) => {
                    if !self.deliver().await {
                        self.next_delivery = Instant::now() + config.poll_interval;
                    }
                }
                _ = sleep_until(acquire_at) => {
                    if let Some(reason) = self.acquire().await {
                        return Ok(reason);
                    }
                }
                _ = sleep_until(drain_ends) => {
                    tracing::warn!("stop took longer than the drain timeout; exiting anyway");
                    return Ok(self.release().await);
                }
            }
            if self.state.draining().is_some() && self.state.settled() {
                return Ok(self.release().await);
            }
        }
    }

    /// Hands back the leases of jobs stopped by the drain; returns the drain's reason.
    async fn release(&mut self) -> ExitReason {
        let reason = self
            .state
            .draining()
            .map(|(_, r)| r)
            .unwrap_or(ExitReason::Stopped);
        let ids = self.state.take_to_release();
        if !ids.is_empty() {
            if let Err(e) = timed(
                self.config.rpc_timeout,
                self.client
                    .release(self.reg.worker_id, ids, reason == ExitReason::Stopped),
            )
            .await
            {
                tracing::warn!(error = %e.message(), "could not release leases; they will expire");
            }
        }
        reason
    }

    /// Delivers results (in one request, one transaction), errors and checkpoints.
    /// Returns false when the coordinator could not be reached (try again later).
    async fn deliver(&mut self) -> bool {
        let limit = self.config.rpc_timeout;
        let worker_id = self.reg.worker_id;
        let batch = self.state.completions(MAX_RESULTS_PER_REQUEST);
        if !batch.is_empty() {
            let Ok(answers) = timed(limit, self.client.complete_many(worker_id, batch)).await
            else {
                return false;
            };
            for (lease_id, r) in answers {
                match r {
                    Ok(()) => {
                        tracing::debug!(target: goodbody_proto::HISTORY, lease = lease_id, "accepted");
                        self.state.settle(lease_id);
                    }
                    Err(e) if rpc::is_final(&e) => {
                        tracing::debug!(target: goodbody_proto::HISTORY, lease = lease_id, "refused");
                        tracing::warn!(lease = lease_id, error = %e.message(), "coordinator refused a result; dropping it");
                        self.state.settle(lease_id);
                    }
                    Err(_) => {}
                }
            }
        }
        for (lease_id, reason, error) in self.state.failures() {
            match timed(limit, self.client.fail(worker_id, lease_id, reason, error)).await {
                Ok(()) => self.state.settle(lease_id),
                Err(e) if rpc::is_final(&e) => {
                    tracing::warn!(error = %e.message(), "coordinator refused an error report; dropping it");
                    self.state.settle(lease_id);
                }
                Err(_) => return false,
            }
        }
        for (lease_id, data, cpu) in self.state.unstored_checkpoints() {
            let hash = goodbody_common::checkpoint::digest(&data);
            match timed(
                limit,
                self.client.put_checkpoint(worker_id, lease_id, data, cpu),
            )
            .await
            {
                Ok(()) => {
                    tracing::debug!(target: goodbody_proto::HISTORY, lease = lease_id, hash = %hash, "checkpointed");
                    self.state.checkpoint_stored(lease_id);
                }
                Err(e) if rpc::is_final(&e) => {
                    self.state.revoke(lease_id, e.message());
                    self.publish_leases();
                }
                Err(_) => return false,
            }
        }
        // A result that is neither accepted nor refused for good waits for the next try.
        self.state.completions(1).is_empty()
    }

    /// Fills free threads with new leases. Returns an exit reason when the campaign has
    /// nothing left and the worker was asked to exit when idle.
    async fn acquire(&mut self) -> Option<ExitReason> {
        let config = self.config;
        let free =
            (config.threads.max(1) * config.cohort.max(1)).saturating_sub(self.state.running());
        let remaining = config
            .max_runtime
            .map(|m| m.saturating_sub(self.started.elapsed()).as_secs().max(1))
            .unwrap_or(0);
        match timed(
            config.rpc_timeout,
            self.client
                .acquire(self.reg.worker_id, free as u32, remaining),
        )
        .await
        {
            Ok((leases, left)) => {
                if leases.is_empty() {
                    self.next_acquire = Instant::now() + config.poll_interval;
                    self.idle_polls += 1;
                    if config.exit_when_idle
                        && self.state.running() == 0
                        && !self.state.has_outgoing()
                        && left == 0
                        && self.idle_polls >= 2
                    {
                        tracing::info!("no work left; exiting");
                        return Some(ExitReason::Idle);
                    }
                } else {
                    self.idle_polls = 0;
                    self.next_acquire = Instant::now();
                }
                for lease in leases {
                    let control = Arc::new(Control::default());
                    let lease_id = lease.lease_id;
                    tracing::debug!(
                        lease = lease_id,
                        job = lease.job_id,
                        attempt = lease.attempt,
                        resumed = !lease.checkpoint.is_empty(),
                        "starting job"
                    );
                    tracing::debug!(target: goodbody_proto::HISTORY, lease = lease_id, job = lease.job_id, resumed_from = %goodbody_common::checkpoint::digest(&lease.checkpoint), "leased");
                    match runner::spawn(&self.pool, lease, control.clone(), self.events.0.clone()) {
                        Ok(()) => self.state.started(lease_id, control),
                        Err(e) => self
                            .state
                            .failed_to_start(lease_id, format!("cannot start a thread: {e}")),
                    }
                }
                self.publish_leases();
            }
            // Unknown, or known under another registration's secret: the coordinator's
            // database lost this registration (restored from a backup, say) and may
            // have given its id to a registration whose answer never came back.
            Err(e)
                if matches!(
                    e.code(),
                    tonic::Code::NotFound | tonic::Code::Unauthenticated
                ) =>
            {
                tracing::warn!(error = %e.message(), "coordinator does not know this registration; registering again");
                if let Ok(r) = timed(
                    config.rpc_timeout,
                    self.client.register(
                        &config.host,
                        config.threads as u32,
                        &config.slurm,
                        &config.build,
                    ),
                )
                .await
                {
                    self.reg = r;
                    self.worker_id.send_replace(r.worker_id);
                }
                self.next_acquire = Instant::now() + config.poll_interval;
            }
            Err(e) => {
                tracing::debug!(error = %e.message(), "acquire failed; will retry");
                self.next_acquire = Instant::now() + jitter(config.poll_interval * 4);
            }
        }
        None
    }
}

/// A duration scaled by a pseudo-random factor in [0.5, 1.5).
fn jitter(d: Duration) -> Duration {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|t| t.subsec_nanos())
        .unwrap_or(0);
    let f = 0.5 + (nanos % 1000) as f64 / 1000.0;
    d.mul_f64(f)
}
