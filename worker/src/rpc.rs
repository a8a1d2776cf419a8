//! The worker's side of the wire: every RPC of the `Worker` service, converting
//! protobuf messages to and from plain values. The only worker module that knows
//! protobuf types; the channel, token and provenance come from the wire crate.

use std::sync::{Arc, RwLock};
use std::time::Duration;

use goodbody_common::attempt::Reason;
pub use goodbody_proto::channel::{channel, BearerToken};
pub use goodbody_proto::lease::Lease;
pub use goodbody_proto::provenance::{Provenance, SlurmIds};
use goodbody_proto::v1 as pb;
use goodbody_proto::v1::worker_client::WorkerClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Code, Status};

/// What registration returned.
#[derive(Debug, Clone, Copy)]
pub struct Registered {
    /// Our id.
    pub worker_id: u64,
    /// How long a lease lives without a heartbeat, as the coordinator grants it.
    pub lease_ttl: Duration,
    /// How often to heartbeat, as the coordinator asks.
    pub heartbeat_interval: Duration,
}

/// Whether an RPC error means the request can never succeed (as opposed to the
/// coordinator being unreachable or restarting, which is worth retrying).
pub fn is_final(s: &Status) -> bool {
    matches!(
        s.code(),
        Code::FailedPrecondition
            | Code::InvalidArgument
            | Code::NotFound
            | Code::Unauthenticated
            | Code::PermissionDenied
    )
}

/// The worker's client. Its clones share the registration's secret, which `register`
/// sets and every lease RPC sends beside the worker id (issue 28, finding 7).
#[derive(Clone)]
pub struct Client {
    inner: WorkerClient<InterceptedService<Channel, BearerToken>>,
    secret: Arc<RwLock<String>>,
}

impl Client {
    /// A client over `channel` sending `token`.
    pub fn new(channel: Channel, token: BearerToken) -> Self {
        Self {
            inner: WorkerClient::with_interceptor(channel, token)
                .max_decoding_message_size(64 << 20),
            secret: Arc::default(),
        }
    }

    /// The secret of the latest registration.
    fn secret(&self) -> String {
        self.secret
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Registers this process.
    pub async fn register(
        &mut self,
        host: &str,
        threads: u32,
        slurm: &SlurmIds,
        build: &str,
    ) -> Result<Registered, Status> {
        let r = self
            .inner
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                host: host.into(),
                pid: std::process::id(),
                threads,
                slurm: Some(slurm.into()),
                build: build.into(),
            })
            .await?
            .into_inner();
        *self
            .secret
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = r.worker_secret;
        Ok(Registered {
            worker_id: r.worker_id,
            lease_ttl: Duration::from_millis(r.lease_ttl_ms),
            heartbeat_interval: Duration::from_millis(r.heartbeat_interval_ms.max(10)),
        })
    }

    /// Asks for up to `max` leases; also returns how many jobs remain in all.
    pub async fn acquire(
        &mut self,
        worker_id: u64,
        max: u32,
        remaining_seconds: u64,
    ) -> Result<(Vec<Lease>, u64), Status> {
        let r = self
            .inner
            .acquire(pb::AcquireRequest {
                worker_id,
                max_leases: max,
                remaining_seconds,
                worker_secret: self.secret(),
            })
            .await?
            .into_inner();
        let leases = r.leases.into_iter().map(Lease::from).collect();
        Ok((leases, r.remaining_jobs))
    }

    /// Heartbeats every lease; returns the ones that are no longer valid, with reasons.
    pub async fn heartbeat(
        &mut self,
        worker_id: u64,
        lease_ids: Vec<u64>,
    ) -> Result<Vec<(u64, String)>, Status> {
        let r = self
            .inner
            .heartbeat(pb::HeartbeatRequest {
                worker_id,
                lease_ids,
                worker_secret: self.secret(),
            })
            .await?
            .into_inner();
        Ok(r.leases
            .into_iter()
            .filter(|l| !l.valid)
            .map(|l| (l.lease_id, l.reason))
            .collect())
    }

    /// Stores a checkpoint.
    pub async fn put_checkpoint(
        &mut self,
        worker_id: u64,
        lease_id: u64,
        data: Vec<u8>,
        cpu_seconds: f64,
    ) -> Result<(), Status> {
        self.inner
            .put_checkpoint(pb::PutCheckpointRequest {
                worker_id,
                lease_id,
                version: goodbody_common::checkpoint::VERSION as u32,
                data,
                cpu_seconds,
                worker_secret: self.secret(),
            })
            .await?;
        Ok(())
    }

    /// Sends many results in one request; answers each (`Err` carries the refusal).
    pub async fn complete_many(
        &mut self,
        worker_id: u64,
        items: Vec<(u64, String, Vec<u8>, Provenance)>,
    ) -> Result<Vec<(u64, Result<(), Status>)>, Status> {
        let secret = self.secret();
        let req = pb::CompleteManyRequest {
            items: items
                .into_iter()
                .map(|(lease_id, result_json, blob, p)| pb::CompleteRequest {
                    worker_id,
                    lease_id,
                    result_json,
                    blob,
                    provenance: Some((&p).into()),
                    worker_secret: secret.clone(),
                })
                .collect(),
        };
        let r = self.inner.complete_many(req).await?.into_inner();
        Ok(r.items
            .into_iter()
            .map(|i| {
                (
                    i.lease_id,
                    if i.ok {
                        Ok(())
                    } else {
                        Err(Status::new(Code::from_i32(i.code), i.message))
                    },
                )
            })
            .collect())
    }

    /// Reports a job error.
    pub async fn fail(
        &mut self,
        worker_id: u64,
        lease_id: u64,
        reason: Reason,
        error: String,
    ) -> Result<(), Status> {
        let reason = if reason == Reason::Panic {
            pb::Reason::Panic
        } else {
            pb::Reason::AppError
        };
        self.inner
            .fail(pb::FailRequest {
                worker_id,
                lease_id,
                error,
                reason: reason as i32,
                worker_secret: self.secret(),
            })
            .await?;
        Ok(())
    }

    /// Gives leases back, preempted (a stop signal) or at shutdown (`--max-runtime`).
    pub async fn release(
        &mut self,
        worker_id: u64,
        lease_ids: Vec<u64>,
        preempted: bool,
    ) -> Result<(), Status> {
        let reason = if preempted {
            pb::ReleaseReason::Preempted
        } else {
            pb::ReleaseReason::Shutdown
        };
        self.inner
            .release(pb::ReleaseRequest {
                worker_id,
                lease_ids,
                reason: reason as i32,
                worker_secret: self.secret(),
            })
            .await?;
        Ok(())
    }
}
