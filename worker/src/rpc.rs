//! The worker's side of the wire: connecting (token, TLS) and every RPC, converting
//! protobuf messages to and from plain values. The only worker module that knows
//! protobuf types.

use std::time::Duration;

use goodbody_proto::v1 as pb;
use goodbody_proto::v1::worker_client::WorkerClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Code, Request, Status};

/// Adds `authorization: Bearer <token>` to every request.
#[derive(Clone)]
pub struct BearerToken(Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>);

impl BearerToken {
    /// A token interceptor (no header when `None`).
    pub fn new(token: Option<&str>) -> anyhow::Result<Self> {
        match token {
            None => Ok(Self(None)),
            Some(t) => Ok(Self(Some(
                format!("Bearer {t}").parse().map_err(|_| anyhow::anyhow!("the token contains characters not allowed in a header"))?,
            ))),
        }
    }
}

impl tonic::service::Interceptor for BearerToken {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert("authorization", v.clone());
        }
        Ok(req)
    }
}

/// A channel to the coordinator that connects lazily and reconnects by itself.
pub fn channel(url: &str, tls_ca: Option<&[u8]>) -> anyhow::Result<Channel> {
    let mut ep = Endpoint::from_shared(url.to_string())
        .map_err(|e| anyhow::anyhow!("coordinator URL '{url}': {e}"))?
        .connect_timeout(Duration::from_secs(5))
        .timeout(Duration::from_secs(30))
        .tcp_nodelay(true);
    if url.starts_with("https://") || tls_ca.is_some() {
        let mut tls = ClientTlsConfig::new();
        if let Some(ca) = tls_ca {
            tls = tls.ca_certificate(Certificate::from_pem(ca));
        }
        ep = ep.tls_config(tls)?;
    }
    Ok(ep.connect_lazy())
}

/// A lease as the worker sees it.
#[derive(Debug, Clone)]
pub struct Lease {
    /// Lease id.
    pub lease_id: u64,
    /// Job id.
    pub job_id: u64,
    /// Job identity (random stream key).
    pub identity: String,
    /// Attempt number.
    pub attempt: u32,
    /// Job spec, JSON.
    pub spec_json: String,
    /// Checkpoint to resume from (empty: start).
    pub checkpoint: Vec<u8>,
    /// Campaign seed.
    pub campaign_seed: u64,
}

/// SLURM identity (empty outside SLURM).
#[derive(Debug, Clone, Default)]
pub struct Slurm {
    /// `SLURM_JOB_ID`.
    pub job_id: String,
    /// `SLURM_ARRAY_JOB_ID`.
    pub array_job_id: String,
    /// `SLURM_ARRAY_TASK_ID`.
    pub array_task_id: String,
    /// `SLURM_RESTART_COUNT`.
    pub restart_count: u32,
}

impl Slurm {
    /// Reads the SLURM environment variables.
    pub fn from_env() -> Self {
        let get = |k: &str| std::env::var(k).unwrap_or_default();
        Self {
            job_id: get("SLURM_JOB_ID"),
            array_job_id: get("SLURM_ARRAY_JOB_ID"),
            array_task_id: get("SLURM_ARRAY_TASK_ID"),
            restart_count: get("SLURM_RESTART_COUNT").parse().unwrap_or(0),
        }
    }

    fn to_pb(&self) -> pb::Slurm {
        pb::Slurm {
            job_id: self.job_id.clone(),
            array_job_id: self.array_job_id.clone(),
            array_task_id: self.array_task_id.clone(),
            restart_count: self.restart_count,
        }
    }
}

/// What registration returned.
#[derive(Debug, Clone, Copy)]
pub struct Registered {
    /// Our id.
    pub worker_id: u64,
    /// Lease TTL.
    pub lease_ttl: Duration,
    /// Heartbeat interval.
    pub heartbeat_interval: Duration,
}

/// Result provenance sent with a completion.
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    /// Host name.
    pub host: String,
    /// SLURM ids.
    pub slurm: Slurm,
    /// CPU seconds of this attempt.
    pub cpu_seconds: f64,
    /// Wall seconds of this attempt.
    pub wall_seconds: f64,
    /// Build version.
    pub build: String,
}

/// Whether an RPC error means the request can never succeed (as opposed to the
/// coordinator being unreachable or restarting, which is worth retrying).
pub fn is_final(s: &Status) -> bool {
    matches!(s.code(), Code::FailedPrecondition | Code::InvalidArgument | Code::NotFound | Code::Unauthenticated | Code::PermissionDenied)
}

/// The worker's client.
#[derive(Clone)]
pub struct Client {
    inner: WorkerClient<InterceptedService<Channel, BearerToken>>,
}

impl Client {
    /// A client over `channel` sending `token`.
    pub fn new(channel: Channel, token: BearerToken) -> Self {
        Self { inner: WorkerClient::with_interceptor(channel, token).max_decoding_message_size(64 << 20) }
    }

    /// Registers this process.
    pub async fn register(&mut self, host: &str, slots: u32, slurm: &Slurm, build: &str) -> Result<Registered, Status> {
        let r = self
            .inner
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                host: host.into(),
                pid: std::process::id(),
                slots,
                slurm: Some(slurm.to_pb()),
                build: build.into(),
            })
            .await?
            .into_inner();
        Ok(Registered {
            worker_id: r.worker_id,
            lease_ttl: Duration::from_millis(r.lease_ttl_ms),
            heartbeat_interval: Duration::from_millis(r.heartbeat_interval_ms.max(10)),
        })
    }

    /// Asks for up to `max` leases; also returns how many jobs remain in all.
    pub async fn acquire(&mut self, worker_id: u64, max: u32, remaining_seconds: u64) -> Result<(Vec<Lease>, u64), Status> {
        let r = self.inner.acquire(pb::AcquireRequest { worker_id, max_leases: max, remaining_seconds }).await?.into_inner();
        let leases = r
            .leases
            .into_iter()
            .map(|l| Lease {
                lease_id: l.lease_id,
                job_id: l.job_id,
                identity: l.job_key,
                attempt: l.attempt,
                spec_json: l.spec_json,
                checkpoint: l.checkpoint,
                campaign_seed: l.campaign_seed,
            })
            .collect();
        Ok((leases, r.remaining_jobs))
    }

    /// Heartbeats every lease; returns the ones that are no longer valid, with reasons.
    pub async fn heartbeat(&mut self, worker_id: u64, lease_ids: Vec<u64>) -> Result<Vec<(u64, String)>, Status> {
        let r = self.inner.heartbeat(pb::HeartbeatRequest { worker_id, lease_ids }).await?.into_inner();
        Ok(r.leases.into_iter().filter(|l| !l.valid).map(|l| (l.lease_id, l.reason)).collect())
    }

    /// Stores a checkpoint.
    pub async fn put_checkpoint(&mut self, worker_id: u64, lease_id: u64, data: Vec<u8>, cpu_seconds: f64) -> Result<(), Status> {
        self.inner
            .put_checkpoint(pb::PutCheckpointRequest {
                worker_id,
                lease_id,
                version: goodbody_common::checkpoint::VERSION as u32,
                data,
                cpu_seconds,
            })
            .await?;
        Ok(())
    }

    /// Sends a result.
    pub async fn complete(&mut self, worker_id: u64, lease_id: u64, result_json: String, blob: Vec<u8>, p: &Provenance) -> Result<(), Status> {
        self.inner
            .complete(pb::CompleteRequest {
                worker_id,
                lease_id,
                result_json,
                blob,
                provenance: Some(pb::Provenance {
                    host: p.host.clone(),
                    slurm: Some(p.slurm.to_pb()),
                    cpu_seconds: p.cpu_seconds,
                    wall_seconds: p.wall_seconds,
                    build: p.build.clone(),
                }),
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
        let req = pb::CompleteManyRequest {
            items: items
                .into_iter()
                .map(|(lease_id, result_json, blob, p)| pb::CompleteRequest {
                    worker_id,
                    lease_id,
                    result_json,
                    blob,
                    provenance: Some(pb::Provenance {
                        host: p.host,
                        slurm: Some(p.slurm.to_pb()),
                        cpu_seconds: p.cpu_seconds,
                        wall_seconds: p.wall_seconds,
                        build: p.build,
                    }),
                })
                .collect(),
        };
        let r = self.inner.complete_many(req).await?.into_inner();
        Ok(r
            .items
            .into_iter()
            .map(|i| (i.lease_id, if i.ok { Ok(()) } else { Err(Status::new(Code::from_i32(i.code), i.message)) }))
            .collect())
    }

    /// Reports a job error.
    pub async fn fail(&mut self, worker_id: u64, lease_id: u64, error: String) -> Result<(), Status> {
        self.inner.fail(pb::FailRequest { worker_id, lease_id, error }).await?;
        Ok(())
    }

    /// Gives leases back.
    pub async fn release(&mut self, worker_id: u64, lease_ids: Vec<u64>, reason: &str) -> Result<(), Status> {
        self.inner.release(pb::ReleaseRequest { worker_id, lease_ids, reason: reason.into() }).await?;
        Ok(())
    }
}
