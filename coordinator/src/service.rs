//! The gRPC services: request validation (for lease RPCs, the worker's registration
//! secret first: `credentials`), then one store call per request.

use std::sync::Arc;

use goodbody_common::attempt::Reason;
use goodbody_common::job::JobOutput;
use goodbody_proto::v1 as pb;
use goodbody_proto::v1::admin_server::Admin;
use goodbody_proto::v1::worker_server::Worker;
use goodbody_proto::PROTOCOL_VERSION;
use tonic::{Request, Response, Status};

use crate::convert;
use crate::credentials::Credentials;
use crate::error::{CoordError, CoordResult};
use crate::ids::{JobId, LeaseId, WorkerId};
use crate::lease::{Clock, LeasePolicy};
use crate::metrics::Metrics;
use crate::millis::Millis;
use crate::records::{Completion, Selector};
use crate::stall::StallGate;
use crate::store::{Reader, Store};

/// Most leases one request may ask for or heartbeat.
pub const MAX_LEASES_PER_REQUEST: usize = 4096;
/// Largest result document accepted.
pub const MAX_RESULT_BYTES: usize = 16 << 20;
/// Largest campaign file accepted.
pub const MAX_CAMPAIGN_BYTES: usize = 1 << 20;
/// Longest a `ResultsSince` waits for the next result (a longer wait asked is cut to it).
pub const MAX_RESULTS_WAIT: Millis = Millis::from_secs(10);

/// Shared state of both services.
#[derive(Clone)]
pub struct Coordinator {
    /// The database every RPC reads and writes through.
    pub store: Store,
    /// Read-only connections of the same file for the reads that follow a campaign
    /// (`ResultsSince`): in WAL mode they neither wait for the writer nor hold it up, as
    /// a read on the writer's one connection would (a follower of 15,000 results a
    /// second took 15 % of the campaign's throughput that way).
    pub reader: Reader,
    /// Time.
    pub clock: Arc<dyn Clock>,
    /// Lease timing.
    pub policy: LeasePolicy,
    /// Counters and latencies.
    pub metrics: Arc<Metrics>,
    /// The time as requests see it, with pauses of the process noticed.
    pub stall: Arc<StallGate>,
    /// The registrations' secrets, which every lease RPC must carry.
    pub credentials: Arc<Credentials>,
    /// Turns true when the server begins to shut down: a request that waits (a
    /// `ResultsSince` with `wait_ms`) answers then rather than hold the shutdown up.
    pub draining: tokio::sync::watch::Receiver<bool>,
}

impl Coordinator {
    /// The time as the coordinator judges leases by it — requests, the reaper, the stall
    /// ticker: after a pause of the process, first the leases' grace ([`StallGate`]).
    pub async fn time(&self) -> crate::error::CoordResult<Millis> {
        self.stall
            .now(
                self.clock.as_ref(),
                &self.store,
                &self.policy,
                &self.metrics,
            )
            .await
    }

    /// The time of a request.
    async fn now(&self) -> Result<Millis, Status> {
        Ok(self.time().await?)
    }

    /// Up to `limit` results stored after `after`; when there are none, waits up to
    /// `wait` for the next commit that stores one (or the shutdown), then reads again.
    /// The receiver is marked seen before each read, so a commit between the read and
    /// the wait is not missed: it shows as a change at once.
    async fn results_waiting(
        &self,
        after: u64,
        limit: u32,
        wait: Millis,
    ) -> CoordResult<Vec<(u64, crate::records::ResultRecord)>> {
        let deadline = tokio::time::Instant::now() + wait.as_duration();
        let mut stored = self.store.results_stored();
        let mut draining = self.draining.clone();
        loop {
            stored.borrow_and_update();
            let rows = self.reader.results_since(after, limit).await?;
            if !rows.is_empty() || *draining.borrow() {
                return Ok(rows);
            }
            // A drain signal whose sender is gone (no server) never comes.
            let shutdown = async {
                if draining.wait_for(|d| *d).await.is_err() {
                    std::future::pending::<()>().await;
                }
            };
            tokio::select! {
                changed = tokio::time::timeout_at(deadline, stored.changed()) => {
                    if !matches!(changed, Ok(Ok(()))) {
                        return Ok(rows);
                    }
                }
                () = shutdown => return Ok(rows),
            }
        }
    }

    /// Refuses a lease RPC whose secret is not `worker_id`'s registration's.
    /// The worker a lease request names, once its id and secret are checked.
    async fn worker(&self, worker_id: u64, secret: &str) -> Result<WorkerId, Status> {
        let worker = convert::id(worker_id)?;
        self.credentials.check(&self.store, worker, secret).await?;
        Ok(worker)
    }

    fn alive_window(&self) -> Millis {
        self.policy.ttl_ms * 3
    }
}

/// The lease ids of a request, each checked.
fn lease_ids(ids: &[u64]) -> Result<Vec<LeaseId>, Status> {
    Ok(ids
        .iter()
        .map(|&l| convert::id(l))
        .collect::<CoordResult<_>>()?)
}

fn invalid(msg: impl Into<String>) -> Status {
    CoordError::InvalidArgument(msg.into()).into()
}

/// The longest name a worker may give (a host, a build, a SLURM id, a campaign's source).
pub const MAX_NAME_BYTES: usize = 256;
/// The longest failure message kept; a longer one (a deep backtrace) is cut, not refused.
pub const MAX_MESSAGE_BYTES: usize = 8192;

/// Checks a name field at the RPC edge (issue 28, finding 8: a 10 MB host name grew the
/// coordinator by 100 MB and `/workers` to 20 MB; escape sequences in SLURM ids reached
/// an operator's terminal): at most [`MAX_NAME_BYTES`], no control characters.
fn name_field(field: &str, value: &str) -> Result<(), Status> {
    if value.len() > MAX_NAME_BYTES {
        return Err(invalid(format!(
            "{field} is {} bytes, more than {MAX_NAME_BYTES}",
            value.len()
        )));
    }
    if value.chars().any(char::is_control) {
        return Err(invalid(format!("{field} holds control characters")));
    }
    Ok(())
}

/// Checks the names of a SLURM allocation.
fn slurm_fields(s: Option<&pb::Slurm>) -> Result<(), Status> {
    if let Some(s) = s {
        name_field("slurm.job_id", &s.job_id)?;
        name_field("slurm.array_job_id", &s.array_job_id)?;
        name_field("slurm.array_task_id", &s.array_task_id)?;
    }
    Ok(())
}

/// A failure message cut to [`MAX_MESSAGE_BYTES`] at a character boundary.
fn message_field(mut text: String) -> String {
    if text.len() > MAX_MESSAGE_BYTES {
        let mut end = MAX_MESSAGE_BYTES;
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        text.truncate(end);
        text.push_str(" [cut]");
    }
    text
}

/// Validates one result: a job output without NaN, sane provenance times.
fn completion(r: pb::CompleteRequest) -> Result<Completion, Status> {
    if r.result_json.len() > MAX_RESULT_BYTES {
        return Err(invalid(format!(
            "result larger than {MAX_RESULT_BYTES} bytes"
        )));
    }
    let output = JobOutput::from_json(&r.result_json)
        .map_err(|e| invalid(format!("result is not a job output: {e}")))?;
    output
        .validate()
        .map_err(|e| invalid(format!("result rejected: {e}")))?;
    if let Some(p) = &r.provenance {
        name_field("provenance.host", &p.host)?;
        name_field("provenance.build", &p.build)?;
        name_field("provenance.cpu", &p.cpu)?;
        name_field("provenance.isa", &p.isa)?;
        slurm_fields(p.slurm.as_ref())?;
    }
    let provenance: crate::records::Provenance = r.provenance.into();
    let times_ok = provenance.cpu_seconds.is_finite()
        && provenance.cpu_seconds >= 0.0
        && provenance.wall_seconds.is_finite()
        && provenance.wall_seconds >= 0.0;
    if !times_ok {
        return Err(invalid("provenance times must be finite numbers >= 0"));
    }
    Ok(Completion {
        lease_id: convert::id(r.lease_id)?,
        phase: output.phase(),
        payload: r.result_json,
        blob: r.blob,
        provenance,
    })
}

fn history_result(lease_id: LeaseId, answer: &Result<bool, CoordError>) {
    let what = match answer {
        Ok(false) => "stored",
        Ok(true) => "duplicate",
        Err(CoordError::Fenced { .. }) => "fenced",
        Err(_) => "failed",
    };
    tracing::debug!(target: goodbody_proto::HISTORY, lease = lease_id.get(), "{what}");
}

fn item_result(lease_id: u64, r: Result<bool, Status>) -> pb::ItemResult {
    match r {
        Ok(duplicate) => pb::ItemResult {
            lease_id,
            ok: true,
            duplicate,
            code: 0,
            message: String::new(),
        },
        Err(s) => pb::ItemResult {
            lease_id,
            ok: false,
            duplicate: false,
            code: s.code() as i32,
            message: s.message().into(),
        },
    }
}

#[tonic::async_trait]
impl Worker for Coordinator {
    async fn register(
        &self,
        req: Request<pb::RegisterRequest>,
    ) -> Result<Response<pb::RegisterReply>, Status> {
        let _timer = self.metrics.time("register");
        let r = req.into_inner();
        if r.protocol_version != PROTOCOL_VERSION {
            return Err(CoordError::Protocol {
                found: r.protocol_version,
                expected: PROTOCOL_VERSION,
            }
            .into());
        }
        name_field("host", &r.host)?;
        name_field("build", &r.build)?;
        slurm_fields(r.slurm.as_ref())?;
        if r.threads == 0 || r.threads > 4096 {
            return Err(invalid(format!(
                "threads must be 1..4096, got {}",
                r.threads
            )));
        }
        let issued = crate::credentials::issue()?;
        let mut registration = convert::registration_from(r);
        registration.secret_sha256 = Some(issued.sha256.clone());
        let id = self
            .store
            .register_worker(&registration, self.now().await?)
            .await?;
        self.credentials.remember(id, issued.sha256);
        Ok(Response::new(pb::RegisterReply {
            worker_id: id.get(),
            lease_ttl_ms: self.policy.ttl_ms.get().max(0) as u64,
            heartbeat_interval_ms: self.policy.heartbeat_interval_ms().get().max(0) as u64,
            worker_secret: issued.secret,
        }))
    }

    async fn acquire(
        &self,
        req: Request<pb::AcquireRequest>,
    ) -> Result<Response<pb::AcquireReply>, Status> {
        let _timer = self.metrics.time("acquire");
        let r = req.into_inner();
        if r.max_leases as usize > MAX_LEASES_PER_REQUEST {
            return Err(invalid(format!(
                "max_leases must be at most {MAX_LEASES_PER_REQUEST}"
            )));
        }
        let worker = self.worker(r.worker_id, &r.worker_secret).await?;
        let grants = self
            .store
            .acquire(
                worker,
                r.max_leases,
                r.remaining_seconds,
                &self.policy,
                self.now().await?,
            )
            .await?;
        if tracing::enabled!(target: goodbody_proto::HISTORY, tracing::Level::DEBUG) {
            for g in &grants {
                tracing::debug!(target: goodbody_proto::HISTORY, lease = g.lease_id, job = g.job_id, worker = r.worker_id, resumed_from = %goodbody_common::checkpoint::digest(&g.checkpoint), "granted");
            }
        }
        Metrics::add(&self.metrics.leases_granted, grants.len() as u64);
        let remaining_jobs = if grants.is_empty() {
            self.store.remaining_jobs().await?
        } else {
            u64::MAX
        };
        Ok(Response::new(pb::AcquireReply {
            leases: grants.into_iter().map(Into::into).collect(),
            remaining_jobs,
        }))
    }

    async fn heartbeat(
        &self,
        req: Request<pb::HeartbeatRequest>,
    ) -> Result<Response<pb::HeartbeatReply>, Status> {
        let _timer = self.metrics.time("heartbeat");
        let r = req.into_inner();
        if r.lease_ids.len() > MAX_LEASES_PER_REQUEST {
            return Err(invalid(format!(
                "at most {MAX_LEASES_PER_REQUEST} leases per heartbeat"
            )));
        }
        let worker = self.worker(r.worker_id, &r.worker_secret).await?;
        let leases = lease_ids(&r.lease_ids)?;
        let checks = self
            .store
            .heartbeat(worker, &leases, &self.policy, self.now().await?)
            .await?;
        Metrics::add(
            &self.metrics.fenced,
            checks.iter().filter(|c| !c.valid).count() as u64,
        );
        Ok(Response::new(pb::HeartbeatReply {
            leases: checks.into_iter().map(convert::lease_check_to).collect(),
        }))
    }

    async fn put_checkpoint(
        &self,
        req: Request<pb::PutCheckpointRequest>,
    ) -> Result<Response<pb::Ack>, Status> {
        let _timer = self.metrics.time("put_checkpoint");
        let r = req.into_inner();
        if r.data.is_empty() {
            return Err(invalid("empty checkpoint"));
        }
        if !(r.cpu_seconds.is_finite() && r.cpu_seconds >= 0.0) {
            return Err(invalid("cpu_seconds must be a finite number >= 0"));
        }
        let worker = self.worker(r.worker_id, &r.worker_secret).await?;
        self.store
            .put_checkpoint(
                worker,
                convert::id(r.lease_id)?,
                r.version,
                &r.data,
                r.cpu_seconds,
                self.now().await?,
            )
            .await?;
        tracing::debug!(target: goodbody_proto::HISTORY, lease = r.lease_id, hash = %goodbody_common::checkpoint::digest(&r.data), "checkpoint");
        Ok(Response::new(pb::Ack { duplicate: false }))
    }

    async fn complete(
        &self,
        req: Request<pb::CompleteRequest>,
    ) -> Result<Response<pb::Ack>, Status> {
        let _timer = self.metrics.time("complete");
        let r = req.into_inner();
        let worker_id = self.worker(r.worker_id, &r.worker_secret).await?;
        let c = completion(r)?;
        let lease_id = c.lease_id;
        let mut answers = self
            .store
            .complete_many(worker_id, vec![c], self.now().await?)
            .await?;
        if let Some(a) = answers.first() {
            history_result(lease_id, a);
        }
        if matches!(answers.first(), Some(Err(CoordError::Fenced { .. }))) {
            Metrics::add(&self.metrics.fenced, 1);
        }
        let duplicate = answers.pop().expect("one answer")?;
        Ok(Response::new(pb::Ack { duplicate }))
    }

    async fn complete_many(
        &self,
        req: Request<pb::CompleteManyRequest>,
    ) -> Result<Response<pb::CompleteManyReply>, Status> {
        let _timer = self.metrics.time("complete_many");
        let items = req.into_inner().items;
        if items.len() > MAX_LEASES_PER_REQUEST {
            return Err(invalid(format!(
                "at most {MAX_LEASES_PER_REQUEST} results per request"
            )));
        }
        let Some(worker_id) = items.first().map(|i| i.worker_id) else {
            return Ok(Response::new(pb::CompleteManyReply { items: vec![] }));
        };
        if items.iter().any(|i| i.worker_id != worker_id) {
            return Err(invalid(
                "every result of one request must come from the same worker",
            ));
        }
        if items
            .iter()
            .any(|i| i.worker_secret != items[0].worker_secret)
        {
            return Err(invalid(
                "every result of one request must carry the same worker_secret",
            ));
        }
        let worker_id = self.worker(worker_id, &items[0].worker_secret).await?;
        // Malformed items are answered on their own; the valid ones are committed together.
        let mut answers: Vec<Option<pb::ItemResult>> = Vec::with_capacity(items.len());
        let mut valid = Vec::new();
        for item in items {
            let lease_id = item.lease_id;
            match completion(item) {
                Ok(c) => {
                    valid.push(c);
                    answers.push(None);
                }
                Err(s) => answers.push(Some(item_result(lease_id, Err(s)))),
            }
        }
        let leases: Vec<LeaseId> = valid.iter().map(|c| c.lease_id).collect();
        let stored = self
            .store
            .complete_many(worker_id, valid, self.now().await?)
            .await?;
        for (lease_id, a) in leases.iter().zip(&stored) {
            history_result(*lease_id, a);
        }
        Metrics::add(
            &self.metrics.fenced,
            stored
                .iter()
                .filter(|r| matches!(r, Err(CoordError::Fenced { .. })))
                .count() as u64,
        );
        let mut stored = leases.into_iter().zip(stored);
        let items = answers
            .into_iter()
            .map(|a| {
                a.unwrap_or_else(|| {
                    let (lease_id, r) = stored.next().expect("one answer per valid item");
                    item_result(lease_id.get(), r.map_err(Status::from))
                })
            })
            .collect();
        Ok(Response::new(pb::CompleteManyReply { items }))
    }

    async fn fail(&self, req: Request<pb::FailRequest>) -> Result<Response<pb::Ack>, Status> {
        let _timer = self.metrics.time("fail");
        let r = req.into_inner();
        let worker = self.worker(r.worker_id, &r.worker_secret).await?;
        let reason = match convert::reason_from(r.reason)? {
            None | Some(Reason::AppError) => Reason::AppError,
            Some(Reason::Panic) => Reason::Panic,
            Some(other) => {
                return Err(invalid(format!(
                    "a job fails with app_error or panic, not {other}"
                )))
            }
        };
        self.store
            .fail(
                worker,
                convert::id(r.lease_id)?,
                reason,
                &message_field(r.error),
                self.now().await?,
            )
            .await?;
        Ok(Response::new(pb::Ack { duplicate: false }))
    }

    async fn release(&self, req: Request<pb::ReleaseRequest>) -> Result<Response<pb::Ack>, Status> {
        let _timer = self.metrics.time("release");
        let r = req.into_inner();
        if r.lease_ids.len() > MAX_LEASES_PER_REQUEST {
            return Err(invalid(format!(
                "at most {MAX_LEASES_PER_REQUEST} leases per release"
            )));
        }
        let worker = self.worker(r.worker_id, &r.worker_secret).await?;
        let leases = lease_ids(&r.lease_ids)?;
        // A drain on SIGTERM is a preemption; the worker's own --max-runtime is its time limit.
        let reason = match pb::ReleaseReason::try_from(r.reason) {
            Ok(pb::ReleaseReason::Preempted) => Reason::Preempted,
            Ok(pb::ReleaseReason::Shutdown) => Reason::Timeout,
            _ => {
                return Err(invalid(format!(
                    "a release names its reason, preempted or shutdown (got number {})",
                    r.reason
                )))
            }
        };
        self.store
            .release(worker, &leases, reason, self.now().await?)
            .await?;
        Ok(Response::new(pb::Ack { duplicate: false }))
    }
}

#[tonic::async_trait]
impl Admin for Coordinator {
    async fn submit(
        &self,
        req: Request<pb::SubmitRequest>,
    ) -> Result<Response<pb::SubmitReply>, Status> {
        let _timer = self.metrics.time("submit");
        let r = req.into_inner();
        if r.campaign_toml.len() > MAX_CAMPAIGN_BYTES {
            return Err(invalid(format!(
                "campaign file larger than {MAX_CAMPAIGN_BYTES} bytes"
            )));
        }
        name_field("source", &r.source)?;
        let source = if r.source.is_empty() {
            "campaign".to_string()
        } else {
            r.source
        };
        let campaign = goodbody_common::campaign::parse(&r.campaign_toml, &source)
            .map_err(|e| invalid(e.to_string()))?;
        let summary = self
            .store
            .submit(&campaign, &r.campaign_toml, self.now().await?)
            .await?;
        Ok(Response::new(convert::submit_to(&summary)))
    }

    async fn status(
        &self,
        req: Request<pb::StatusRequest>,
    ) -> Result<Response<pb::StatusReply>, Status> {
        let _timer = self.metrics.time("status");
        let by = convert::group_by_from(req.into_inner().by)?;
        let s = self
            .store
            .status(by, self.alive_window(), self.now().await?)
            .await?;
        Ok(Response::new(convert::status_to(&s)))
    }

    async fn resubmit(
        &self,
        req: Request<pb::ResubmitRequest>,
    ) -> Result<Response<pb::ResubmitReply>, Status> {
        let _timer = self.metrics.time("resubmit");
        let r = req.into_inner();
        let sel = convert::selector_from(r.failed, r.job_ids, r.phase, r.reason)?;
        let ids = self
            .store
            .resubmit(&sel, r.dry_run, self.now().await?)
            .await?;
        Ok(Response::new(pb::ResubmitReply {
            job_ids: ids.into_iter().map(JobId::get).collect(),
        }))
    }

    async fn export(
        &self,
        req: Request<pb::ExportRequest>,
    ) -> Result<Response<pb::ExportReply>, Status> {
        let _timer = self.metrics.time("export");
        let phase = convert::phase_from(req.into_inner().phase)?;
        let rows = self.store.export(phase).await?;
        Ok(Response::new(pb::ExportReply {
            rows: rows.into_iter().map(convert::result_to).collect(),
        }))
    }

    async fn results_since(
        &self,
        req: Request<pb::ResultsSinceRequest>,
    ) -> Result<Response<pb::ExportReply>, Status> {
        let _timer = self.metrics.time("results_since");
        let r = req.into_inner();
        let limit = match r.limit {
            0 => crate::store::views::MAX_RESULTS,
            n => n,
        };
        let wait = Millis::new(i64::from(r.wait_ms)).min(MAX_RESULTS_WAIT);
        let rows = self.results_waiting(r.after, limit, wait).await?;
        Ok(Response::new(pb::ExportReply {
            rows: rows
                .into_iter()
                .map(|(order, r)| convert::numbered_result_to(order, r))
                .collect(),
        }))
    }

    async fn workers(
        &self,
        _req: Request<pb::WorkersRequest>,
    ) -> Result<Response<pb::WorkersReply>, Status> {
        let _timer = self.metrics.time("workers");
        let w = self
            .store
            .workers(self.alive_window(), self.now().await?)
            .await?;
        Ok(Response::new(pb::WorkersReply {
            workers: w.into_iter().map(convert::worker_to).collect(),
        }))
    }

    async fn cancel(
        &self,
        req: Request<pb::CancelRequest>,
    ) -> Result<Response<pb::CancelReply>, Status> {
        let _timer = self.metrics.time("cancel");
        let r = req.into_inner();
        let sel =
            convert::selector_from(false, r.job_ids, r.phase, pb::Reason::Unspecified as i32)?;
        if sel == Selector::Failed {
            return Err(invalid("cancel takes job ids or a phase"));
        }
        let ids = self.store.cancel(&sel, self.now().await?).await?;
        Ok(Response::new(pb::CancelReply {
            job_ids: ids.into_iter().map(JobId::get).collect(),
        }))
    }

    async fn job_history(
        &self,
        req: Request<pb::JobHistoryRequest>,
    ) -> Result<Response<pb::JobHistoryReply>, Status> {
        let _timer = self.metrics.time("job_history");
        let h = self
            .store
            .job_history(convert::id(req.into_inner().job_id)?)
            .await?;
        Ok(Response::new(convert::history_to(h)))
    }

    async fn allocator_claim(
        &self,
        req: Request<pb::AllocatorClaimRequest>,
    ) -> Result<Response<pb::AllocatorClaimReply>, Status> {
        let _timer = self.metrics.time("allocator_claim");
        let r = req.into_inner();
        if r.holder.is_empty() || r.holder.len() > 256 {
            return Err(invalid(
                "an allocator names itself (holder, 1 to 256 bytes)",
            ));
        }
        let stale_ms = i64::try_from(r.stale_ms)
            .ok()
            .filter(|s| (1_000..=86_400_000).contains(s));
        let stale_ms = stale_ms.ok_or_else(|| {
            invalid(format!(
                "stale_ms must be 1,000..86,400,000, got {}",
                r.stale_ms
            ))
        })?;
        let epoch = self
            .store
            .claim_allocator(
                &r.holder,
                Millis::new(stale_ms),
                r.take_over,
                self.now().await?,
            )
            .await?;
        Ok(Response::new(pb::AllocatorClaimReply { epoch }))
    }

    async fn allocator_view(
        &self,
        req: Request<pb::AllocatorViewRequest>,
    ) -> Result<Response<pb::AllocatorViewReply>, Status> {
        let _timer = self.metrics.time("allocator_view");
        let v = self
            .store
            .allocator_view(req.into_inner().epoch, self.now().await?)
            .await?;
        Ok(Response::new(convert::allocator_view_to(v)))
    }

    async fn allocation_put(
        &self,
        req: Request<pb::AllocationPutRequest>,
    ) -> Result<Response<pb::Allocation>, Status> {
        let _timer = self.metrics.time("allocation_put");
        let r = req.into_inner();
        let a = convert::allocation_from(r.allocation.ok_or_else(|| invalid("no allocation"))?)?;
        if a.slurm_job_id.len() > 64 || a.message.len() > 4096 {
            return Err(invalid(
                "an allocation's SLURM job id is at most 64 bytes and its message at most 4096",
            ));
        }
        let stored = self
            .store
            .put_allocation(r.epoch, &a, self.now().await?)
            .await?;
        Ok(Response::new(convert::allocation_to(stored)))
    }

    async fn allocator_release(
        &self,
        req: Request<pb::AllocatorReleaseRequest>,
    ) -> Result<Response<pb::Ack>, Status> {
        let _timer = self.metrics.time("allocator_release");
        self.store.release_allocator(req.into_inner().epoch).await?;
        Ok(Response::new(pb::Ack { duplicate: false }))
    }
}
