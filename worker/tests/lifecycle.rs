//! The worker's lifecycle in-process: a real worker session over real gRPC, with an
//! in-memory transport injected in place of TCP (as mini-redis injects its listener),
//! against a small model coordinator written here, on Tokio's paused clock.
//!
//! Timers fire in virtual time, so what takes seconds or minutes in the process tests
//! (a lease left to expire, heartbeats under a stalled upload, the drain, a coordinator
//! that is away) runs in milliseconds, and the times the model records are exact. Noop
//! jobs wait on the same clock. The one computing job here (the drain's sweep) runs on
//! its own OS thread in real time, while the idle runtime's clock jumps from timer to
//! timer; hence the long drain timeout, and no assertion depends on how long it takes.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use goodbody_common::job::JobSpec;
use goodbody_proto::channel::{CONNECT_TIMEOUT, RPC_TIMEOUT};
use goodbody_proto::v1 as pb;
use goodbody_proto::v1::worker_server::{Worker, WorkerServer};
use goodbody_worker::rpc::SlurmIds;
use goodbody_worker::{run_on, ExitReason, WorkerConfig};
use tokio::sync::{mpsc, oneshot};
use tokio::time::{sleep, sleep_until, Instant};
use tonic::transport::{Channel, Endpoint, Server};
use tonic::{Request, Response, Status};

const S: Duration = Duration::from_secs(1);
const MS: Duration = Duration::from_millis(1);

/// One request as the model coordinator received it.
#[derive(Debug, Clone, PartialEq)]
enum Call {
    Register,
    Acquire {
        leased: Vec<u64>,
    },
    Heartbeat {
        leases: Vec<u64>,
    },
    Checkpoint {
        lease: u64,
        bytes: usize,
    },
    /// The leases of the results it accepted.
    Complete {
        accepted: Vec<u64>,
    },
    Fail {
        lease: u64,
    },
    Release {
        leases: Vec<u64>,
        reason: pb::ReleaseReason,
    },
}

/// A request, when it arrived (since the model started) and whether it was answered
/// `Unavailable` (the coordinator away) instead of served.
#[derive(Debug, Clone)]
struct Entry {
    at: Duration,
    call: Call,
    refused: bool,
}

struct LeaseRecord {
    job: u64,
    expires: Instant,
    open: bool,
}

/// A coordinator reduced to what a worker can observe: jobs to lease, leases that
/// expire after `ttl` without a heartbeat, results fenced by lease, and faults switched
/// on by time.
struct Model {
    start: Instant,
    ttl: Duration,
    heartbeat_every: Duration,
    /// Every job's spec JSON, by job id.
    specs: HashMap<u64, String>,
    /// Jobs waiting, first in line first.
    pending: VecDeque<u64>,
    leases: HashMap<u64, LeaseRecord>,
    next_lease: u64,
    log: Vec<Entry>,
    /// Requests of the named RPC hang until this time (then are served).
    stalls: HashMap<&'static str, (Instant, Instant)>,
    /// Every RPC is answered `Unavailable` within this window.
    away: Option<(Instant, Instant)>,
    /// Once the first lease is handed out, the coordinator is away for this long.
    away_after_first_lease: Option<Duration>,
    /// New connections are refused until this time.
    refuse_connections_until: Instant,
    /// Connection attempts, and whether each was refused.
    connects: Vec<(Duration, bool)>,
}

impl Model {
    fn new(jobs: Vec<JobSpec>) -> Self {
        let start = Instant::now();
        Self {
            start,
            ttl: 10 * S,
            heartbeat_every: S,
            specs: jobs
                .iter()
                .enumerate()
                .map(|(i, s)| (i as u64 + 1, serde_json::to_string(s).unwrap()))
                .collect(),
            pending: (1..=jobs.len() as u64).collect(),
            leases: HashMap::new(),
            next_lease: 1,
            log: Vec::new(),
            stalls: HashMap::new(),
            away: None,
            away_after_first_lease: None,
            refuse_connections_until: start,
            connects: Vec::new(),
        }
    }

    fn at(&self, t: Duration) -> Instant {
        self.start + t
    }

    fn stall(&mut self, rpc: &'static str, from: Duration, until: Duration) {
        self.stalls.insert(rpc, (self.at(from), self.at(until)));
    }

    fn calls(&self, pred: impl Fn(&Call) -> bool) -> Vec<Entry> {
        self.log
            .iter()
            .filter(|e| !e.refused && pred(&e.call))
            .cloned()
            .collect()
    }

    /// Leases past their expiry are closed and their jobs wait again, first in line.
    fn reap(&mut self, now: Instant) {
        let mut expired: Vec<(u64, u64)> = self
            .leases
            .iter()
            .filter(|(_, l)| l.open && l.expires < now)
            .map(|(&id, l)| (id, l.job))
            .collect();
        expired.sort_unstable();
        for (id, job) in expired.into_iter().rev() {
            self.leases.get_mut(&id).unwrap().open = false;
            self.pending.push_front(job);
        }
    }
}

/// The secret the model gives at registration; every lease RPC must carry it back.
const SECRET: &str = "the-model-registration-secret";

/// Refuses a lease RPC without the registration's secret, as the coordinator does.
fn secret(got: &str) -> Result<(), Status> {
    if got == SECRET {
        Ok(())
    } else {
        Err(Status::unauthenticated(format!(
            "worker secret {got:?} is not the registration's"
        )))
    }
}

#[derive(Clone)]
struct Fake {
    model: Arc<Mutex<Model>>,
}

impl Fake {
    /// Applies the faults of the moment to a request of `rpc`: hangs through a stall,
    /// answers `Unavailable` while away, and logs the request on arrival (returning
    /// its entry's index, for the handler to record what it did).
    async fn gate(&self, rpc: &'static str, call: Call) -> Result<usize, Status> {
        let (stall_end, refused, index) = {
            let mut m = self.model.lock().unwrap();
            let now = Instant::now();
            let refused = m.away.is_some_and(|(a, b)| a <= now && now < b);
            let at = now - m.start;
            m.log.push(Entry { at, call, refused });
            (
                m.stalls
                    .get(rpc)
                    .filter(|(a, b)| *a <= now && now < *b)
                    .map(|(_, b)| *b),
                refused,
                m.log.len() - 1,
            )
        };
        if refused {
            return Err(Status::unavailable("model coordinator is away"));
        }
        if let Some(end) = stall_end {
            sleep_until(end).await;
        }
        Ok(index)
    }
}

#[tonic::async_trait]
impl Worker for Fake {
    async fn register(
        &self,
        req: Request<pb::RegisterRequest>,
    ) -> Result<Response<pb::RegisterReply>, Status> {
        assert_eq!(
            req.get_ref().protocol_version,
            goodbody_proto::PROTOCOL_VERSION
        );
        self.gate("register", Call::Register).await?;
        let m = self.model.lock().unwrap();
        Ok(Response::new(pb::RegisterReply {
            worker_id: 1,
            lease_ttl_ms: m.ttl.as_millis() as u64,
            heartbeat_interval_ms: m.heartbeat_every.as_millis() as u64,
            worker_secret: SECRET.into(),
        }))
    }

    async fn acquire(
        &self,
        req: Request<pb::AcquireRequest>,
    ) -> Result<Response<pb::AcquireReply>, Status> {
        secret(&req.get_ref().worker_secret)?;
        let max = req.get_ref().max_leases as usize;
        let entry = self
            .gate("acquire", Call::Acquire { leased: vec![] })
            .await?;
        let mut m = self.model.lock().unwrap();
        let now = Instant::now();
        m.reap(now);
        let mut leases = Vec::new();
        while leases.len() < max {
            let Some(job) = m.pending.pop_front() else {
                break;
            };
            let spec_json = m.specs[&job].clone();
            let lease_id = m.next_lease;
            m.next_lease += 1;
            let expires = now + m.ttl;
            m.leases.insert(
                lease_id,
                LeaseRecord {
                    job,
                    expires,
                    open: true,
                },
            );
            leases.push(pb::Lease {
                lease_id,
                job_id: job,
                identity: format!("job-{job}"),
                attempt: 1,
                spec_json,
                checkpoint: vec![],
                expires_at_ms: 0,
                campaign_seed: 7,
            });
        }
        if !leases.is_empty() {
            if let Some(away) = m.away_after_first_lease.take() {
                m.away = Some((now, now + away));
            }
        }
        let leased: Vec<u64> = leases.iter().map(|l| l.lease_id).collect();
        m.log[entry].call = Call::Acquire { leased };
        let remaining_jobs =
            (m.pending.len() + m.leases.values().filter(|l| l.open).count()) as u64;
        Ok(Response::new(pb::AcquireReply {
            leases,
            remaining_jobs,
        }))
    }

    async fn heartbeat(
        &self,
        req: Request<pb::HeartbeatRequest>,
    ) -> Result<Response<pb::HeartbeatReply>, Status> {
        secret(&req.get_ref().worker_secret)?;
        let ids = req.into_inner().lease_ids;
        self.gate(
            "heartbeat",
            Call::Heartbeat {
                leases: ids.clone(),
            },
        )
        .await?;
        let mut m = self.model.lock().unwrap();
        let now = Instant::now();
        let ttl = m.ttl;
        let leases = ids
            .into_iter()
            .map(|lease_id| match m.leases.get_mut(&lease_id) {
                Some(l) if l.open && now <= l.expires => {
                    l.expires = now + ttl;
                    pb::LeaseState {
                        lease_id,
                        valid: true,
                        reason: String::new(),
                        expires_at_ms: 0,
                    }
                }
                _ => pb::LeaseState {
                    lease_id,
                    valid: false,
                    reason: "lease expired".into(),
                    expires_at_ms: 0,
                },
            })
            .collect();
        Ok(Response::new(pb::HeartbeatReply { leases }))
    }

    async fn put_checkpoint(
        &self,
        req: Request<pb::PutCheckpointRequest>,
    ) -> Result<Response<pb::Ack>, Status> {
        let r = req.into_inner();
        secret(&r.worker_secret)?;
        self.gate(
            "put_checkpoint",
            Call::Checkpoint {
                lease: r.lease_id,
                bytes: r.data.len(),
            },
        )
        .await?;
        Ok(Response::new(pb::Ack { duplicate: false }))
    }

    async fn complete(&self, _: Request<pb::CompleteRequest>) -> Result<Response<pb::Ack>, Status> {
        Err(Status::unimplemented(
            "workers deliver through CompleteMany",
        ))
    }

    async fn complete_many(
        &self,
        req: Request<pb::CompleteManyRequest>,
    ) -> Result<Response<pb::CompleteManyReply>, Status> {
        let items = req.into_inner().items;
        for i in &items {
            secret(&i.worker_secret)?;
        }
        let entry = self
            .gate("complete_many", Call::Complete { accepted: vec![] })
            .await?;
        let mut m = self.model.lock().unwrap();
        let now = Instant::now();
        let mut accepted = Vec::new();
        let items = items
            .into_iter()
            .map(|i| match m.leases.get_mut(&i.lease_id) {
                Some(l) if l.open && now <= l.expires => {
                    l.open = false;
                    accepted.push(i.lease_id);
                    pb::ItemResult {
                        lease_id: i.lease_id,
                        ok: true,
                        duplicate: false,
                        code: 0,
                        message: String::new(),
                    }
                }
                _ => pb::ItemResult {
                    lease_id: i.lease_id,
                    ok: false,
                    duplicate: false,
                    code: tonic::Code::FailedPrecondition as i32,
                    message: "lease expired".into(),
                },
            })
            .collect();
        m.log[entry].call = Call::Complete { accepted };
        Ok(Response::new(pb::CompleteManyReply { items }))
    }

    async fn fail(&self, req: Request<pb::FailRequest>) -> Result<Response<pb::Ack>, Status> {
        secret(&req.get_ref().worker_secret)?;
        self.gate(
            "fail",
            Call::Fail {
                lease: req.get_ref().lease_id,
            },
        )
        .await?;
        Ok(Response::new(pb::Ack { duplicate: false }))
    }

    async fn release(&self, req: Request<pb::ReleaseRequest>) -> Result<Response<pb::Ack>, Status> {
        let r = req.into_inner();
        secret(&r.worker_secret)?;
        let reason =
            pb::ReleaseReason::try_from(r.reason).unwrap_or(pb::ReleaseReason::Unspecified);
        self.gate(
            "release",
            Call::Release {
                leases: r.lease_ids.clone(),
                reason,
            },
        )
        .await?;
        let mut m = self.model.lock().unwrap();
        for id in r.lease_ids {
            if let Some(l) = m.leases.get_mut(&id) {
                l.open = false;
            }
        }
        Ok(Response::new(pb::Ack { duplicate: false }))
    }
}

/// Serves the model over an in-memory transport and returns a channel to it, built as
/// the worker's own (`goodbody_proto::channel`) is: lazy, with the same connect and
/// request deadlines. Every connection attempt is logged and refused while the model
/// says so.
fn serve(model: &Arc<Mutex<Model>>) -> Channel {
    let (tx, rx) = mpsc::unbounded_channel::<Result<tokio::io::DuplexStream, std::io::Error>>();
    let service = WorkerServer::new(Fake {
        model: model.clone(),
    });
    tokio::spawn(
        Server::builder()
            .add_service(service)
            .serve_with_incoming(tokio_stream::wrappers::UnboundedReceiverStream::new(rx)),
    );
    let model = model.clone();
    Endpoint::from_static("http://model.coordinator")
        .connect_timeout(CONNECT_TIMEOUT)
        .timeout(RPC_TIMEOUT)
        .connect_with_connector_lazy(tower::service_fn(move |_| {
            let (tx, model) = (tx.clone(), model.clone());
            async move {
                let refused = {
                    let mut m = model.lock().unwrap();
                    let now = Instant::now();
                    let refused = now < m.refuse_connections_until;
                    let at = now - m.start;
                    m.connects.push((at, refused));
                    refused
                };
                if refused {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::ConnectionRefused,
                        "model coordinator refuses connections",
                    ));
                }
                let (client, server) = tokio::io::duplex(1 << 20);
                tx.send(Ok(server))
                    .map_err(|_| std::io::Error::other("model coordinator gone"))?;
                Ok(hyper_util::rt::TokioIo::new(client))
            }
        }))
}

/// A worker of `threads` threads with the defaults of the binary, except a drain
/// timeout long enough for a job thread to notice a stop while the paused clock races.
fn config(threads: usize) -> WorkerConfig {
    let mut c = WorkerConfig::new("http://model.coordinator");
    c.threads = threads;
    c.host = "model-host".into();
    c.slurm = SlurmIds::default();
    c.drain_timeout = Duration::from_secs(86_400);
    c
}

fn noop(millis: u64) -> JobSpec {
    JobSpec::Noop {
        millis,
        fail: false,
        panic: false,
        alloc_mb: 0,
    }
}

/// The worker running as a task, with its stop switch.
struct Running {
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<ExitReason>>,
}

fn start(model: &Arc<Mutex<Model>>, config: WorkerConfig) -> Running {
    let channel = serve(model);
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(run_on(config, channel, async move {
        let _ = stopped.await;
    }));
    Running {
        stop: Some(stop),
        task,
    }
}

impl Running {
    fn stop(&mut self) {
        let _ = self.stop.take().expect("stopped once").send(());
    }

    async fn exit(self) -> ExitReason {
        let task = self.task;
        tokio::time::timeout(Duration::from_secs(86_400 * 7), task)
            .await
            .expect("the worker exits")
            .unwrap()
            .unwrap()
    }
}

/// Waits (in virtual time) until the model's state satisfies `pred`.
async fn until(model: &Arc<Mutex<Model>>, what: &str, pred: impl Fn(&Model) -> bool) {
    let give_up = Instant::now() + Duration::from_secs(3_600);
    while !pred(&model.lock().unwrap()) {
        assert!(
            Instant::now() < give_up,
            "never happened within an hour: {what}"
        );
        sleep(100 * MS).await;
    }
}

fn heartbeat_times(m: &Model, lease: u64) -> Vec<Duration> {
    m.calls(|c| matches!(c, Call::Heartbeat { leases } if leases.contains(&lease)))
        .iter()
        .map(|e| e.at)
        .collect()
}

fn accepted(m: &Model, lease: u64) -> Vec<Duration> {
    m.calls(|c| matches!(c, Call::Complete { accepted } if accepted.contains(&lease)))
        .iter()
        .map(|e| e.at)
        .collect()
}

#[tokio::test(start_paused = true)]
async fn heartbeats_keep_their_interval_while_an_upload_hangs() {
    // Job 1 finishes at once; job 2 runs until stopped. Uploads hang for the first minute.
    let mut model = Model::new(vec![noop(0), noop(3_600_000)]);
    model.stall("complete_many", Duration::ZERO, 60 * S);
    let model = Arc::new(Mutex::new(model));
    let mut worker = start(&model, config(2));
    until(&model, "job 1's result accepted", |m| {
        !accepted(m, 1).is_empty()
    })
    .await;
    until(&model, "ten more heartbeats", |m| {
        heartbeat_times(m, 2)
            .iter()
            .filter(|t| **t > 60 * S)
            .count()
            >= 10
    })
    .await;
    worker.stop();
    assert_eq!(worker.exit().await, ExitReason::Stopped);

    let m = model.lock().unwrap();
    let beats = heartbeat_times(&m, 2);
    let gaps: Vec<Duration> = beats.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        gaps.iter()
            .all(|g| *g >= m.heartbeat_every && *g <= m.heartbeat_every + 50 * MS),
        "heartbeats every {:?}, whatever the uploads do: {gaps:?}",
        m.heartbeat_every
    );
    assert!(
        beats.iter().filter(|t| **t < 60 * S).count() >= 55,
        "heartbeats went on through the hung uploads"
    );
    let uploads = m
        .log
        .iter()
        .filter(|e| matches!(e.call, Call::Complete { .. }))
        .count();
    assert!(
        uploads >= 2,
        "the hung upload timed out and was tried again ({uploads} tries)"
    );
    assert_eq!(
        accepted(&m, 1).len(),
        1,
        "the result was accepted exactly once"
    );
    let rpc_timeout = WorkerConfig::new("x").rpc_timeout;
    assert!(
        accepted(&m, 1)[0] + rpc_timeout > 60 * S,
        "by the upload in flight when uploads answered again"
    );
    let kept_alive = heartbeat_times(&m, 1);
    assert!(
        kept_alive.iter().filter(|t| **t < 60 * S).count() >= 55,
        "the waiting result's lease (TTL {:?}) was heartbeated through the minute",
        m.ttl
    );
    let releases = m.calls(|c| matches!(c, Call::Release { .. }));
    assert_eq!(releases.len(), 1);
    assert_eq!(
        releases[0].call,
        Call::Release {
            leases: vec![2],
            reason: pb::ReleaseReason::Preempted
        }
    );
}

#[tokio::test(start_paused = true)]
async fn a_lease_the_coordinator_let_expire_stops_its_job_and_delivers_nothing_of_it() {
    // Heartbeats hang from 2 s to 10 s: the lease (TTL 3 s) expires at the coordinator,
    // which tells the worker so once heartbeats are answered again.
    let mut model = Model::new(vec![noop(3_600_000)]);
    model.ttl = 3 * S;
    model.stall("heartbeat", 2 * S, 10 * S);
    let model = Arc::new(Mutex::new(model));
    let mut worker = start(&model, config(1));
    until(&model, "the job leased again", |m| {
        m.leases.contains_key(&2)
    })
    .await;
    until(&model, "heartbeats for the new lease", |m| {
        heartbeat_times(m, 2).len() >= 3
    })
    .await;
    worker.stop();
    assert_eq!(worker.exit().await, ExitReason::Stopped);

    let m = model.lock().unwrap();
    let beats = heartbeat_times(&m, 1);
    assert_eq!(
        beats[0], S,
        "the first heartbeat comes one interval after the lease"
    );
    let hung = beats.iter().find(|t| **t >= 2 * S).copied().unwrap();
    let next = beats.iter().find(|t| **t > hung).copied().unwrap();
    let rpc_timeout = WorkerConfig::new("x").rpc_timeout;
    assert!(
        next <= hung + rpc_timeout + m.heartbeat_every,
        "a hung heartbeat has a deadline: {hung:?} then {next:?}"
    );
    assert!(
        beats.iter().all(|t| *t < 10 * S),
        "no heartbeat for the expired lease once the worker was told (at 10 s): {beats:?}"
    );
    assert_eq!(m.leases[&2].job, 1, "the expired job was leased again");
    let of_lease_1 = m.calls(|c| match c {
        Call::Complete { accepted } => accepted.contains(&1),
        Call::Checkpoint { lease, .. } | Call::Fail { lease } => *lease == 1,
        Call::Release { leases, .. } => leases.contains(&1),
        _ => false,
    });
    assert!(
        of_lease_1.is_empty(),
        "nothing of the expired lease was delivered or released: {of_lease_1:?}"
    );
    assert_eq!(
        m.calls(|c| matches!(c, Call::Release { .. }))[0].call,
        Call::Release {
            leases: vec![2],
            reason: pb::ReleaseReason::Preempted
        }
    );
}

#[tokio::test(start_paused = true)]
async fn a_stop_drains_checkpoints_delivers_kept_results_then_releases_as_preempted() {
    // Job 1 finishes at 2 s, while the coordinator is away (from 1 s to 30 s); job 2 is
    // a real sweep of one design, stopped at 5 s, which checkpoints.
    let sweep = goodbody_common::campaign::parse(
        "name = \"d\"\n[sweep]\nsensor_points = 3\nweight_points = 11\n",
        "test",
    )
    .unwrap();
    let mut model = Model::new(vec![noop(2000), sweep.jobs[0].spec.clone()]);
    model.ttl = 120 * S;
    model.away = Some((model.at(S), model.at(30 * S)));
    let model = Arc::new(Mutex::new(model));
    let mut worker = start(&model, config(2));
    until(&model, "both jobs leased", |m| m.leases.len() == 2).await;
    let at_5s = model.lock().unwrap().at(5 * S);
    sleep_until(at_5s).await;
    worker.stop();
    assert_eq!(worker.exit().await, ExitReason::Stopped);

    let m = model.lock().unwrap();
    let acquires_after_stop = m
        .log
        .iter()
        .filter(|e| e.at > 5 * S && matches!(e.call, Call::Acquire { .. }))
        .count();
    assert_eq!(acquires_after_stop, 0, "a draining worker asks for no work");
    let served: Vec<&Entry> = m
        .log
        .iter()
        .filter(|e| !e.refused && e.at > 5 * S)
        .collect();
    let position = |pred: &dyn Fn(&Call) -> bool| served.iter().position(|e| pred(&e.call));
    let checkpoint = position(&|c| matches!(c, Call::Checkpoint { lease: 2, bytes } if *bytes > 0))
        .expect("the sweep's checkpoint is stored");
    let result = position(&|c| matches!(c, Call::Complete { accepted } if accepted.contains(&1)))
        .expect("the kept result is delivered");
    let release = position(&|c| matches!(c, Call::Release { .. })).expect("the lease is released");
    assert!(
        checkpoint < release && result < release,
        "checkpoint and result before the release: {served:?}"
    );
    assert!(
        served[result].at >= 30 * S,
        "the result waited for the coordinator to come back"
    );
    assert_eq!(
        served[release].call,
        Call::Release {
            leases: vec![2],
            reason: pb::ReleaseReason::Preempted
        }
    );
    assert_eq!(
        served.last().unwrap().call,
        served[release].call,
        "the release is the last word"
    );
}

#[tokio::test(start_paused = true)]
async fn at_max_runtime_the_worker_releases_as_shutdown() {
    let model = Arc::new(Mutex::new(Model::new(vec![noop(3_600_000)])));
    let mut c = config(1);
    c.max_runtime = Some(30 * S);
    let worker = start(&model, c);
    assert_eq!(worker.exit().await, ExitReason::MaxRuntime);
    let m = model.lock().unwrap();
    let release = &m.calls(|c| matches!(c, Call::Release { .. }))[0];
    assert_eq!(
        release.call,
        Call::Release {
            leases: vec![1],
            reason: pb::ReleaseReason::Shutdown
        }
    );
    assert!(
        release.at >= 30 * S,
        "not before the maximum runtime: {:?}",
        release.at
    );
    let acquire = &m.calls(|c| matches!(c, Call::Acquire { leased } if !leased.is_empty()))[0];
    assert_eq!(acquire.at, Duration::ZERO);
}

#[tokio::test(start_paused = true)]
async fn a_coordinator_that_is_away_is_waited_for_with_bounded_backoff() {
    // No connection for the first two minutes; then, once the job is leased, every
    // request is refused for another two minutes while its result waits.
    let mut model = Model::new(vec![noop(0)]);
    // Long enough that the lease outlives the absence (a restarted coordinator's grace).
    model.ttl = 600 * S;
    model.refuse_connections_until = model.at(120 * S);
    model.away_after_first_lease = Some(120 * S);
    let model = Arc::new(Mutex::new(model));
    let mut c = config(1);
    c.exit_when_idle = true;
    let poll = c.poll_interval;
    let worker = start(&model, c);
    assert_eq!(
        worker.exit().await,
        ExitReason::Idle,
        "the worker finishes the campaign and leaves"
    );

    let m = model.lock().unwrap();
    let refused: Vec<Duration> = m
        .connects
        .iter()
        .filter(|(_, r)| *r)
        .map(|(t, _)| *t)
        .collect();
    let gaps: Vec<Duration> = refused.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        gaps.iter().all(|g| *g <= 15 * S),
        "backoff is bounded (10 s, jittered up to 1.5×): {gaps:?}"
    );
    assert!(
        refused.len() >= 8 && refused.len() <= 40,
        "neither giving up nor spinning: {} attempts in 120 s",
        refused.len()
    );
    assert!(gaps.first() < gaps.last(), "the backoff grows: {gaps:?}");
    let registered = m.calls(|c| *c == Call::Register);
    assert_eq!(
        registered.len(),
        1,
        "registered once, when the coordinator came back"
    );
    assert!(registered[0].at >= 120 * S);

    let leased_at = m.calls(|c| matches!(c, Call::Acquire { leased } if !leased.is_empty()))[0].at;
    let tries: Vec<Duration> = m
        .log
        .iter()
        .filter(|e| matches!(e.call, Call::Complete { .. }))
        .map(|e| e.at)
        .collect();
    assert_eq!(
        accepted(&m, 1).len(),
        1,
        "the kept result is delivered exactly once"
    );
    assert!(
        accepted(&m, 1)[0] >= leased_at + 120 * S,
        "after the coordinator came back"
    );
    let spacing: Vec<Duration> = tries.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        spacing.iter().all(|g| *g >= poll),
        "deliveries are retried no faster than the poll interval: {spacing:?}"
    );
}
