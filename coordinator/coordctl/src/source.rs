//! `coordctl`'s view of a campaign: a coordinator over gRPC, or a database file read
//! directly. Both give the same records.

use std::path::Path;
use std::time::Duration;

use goodbody_common::job::Phase;
use goodbody_coordinator::convert;
use goodbody_coordinator::ids::JobId;
use goodbody_coordinator::lease::{Clock, SystemClock};
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::records::{
    Allocation, AllocatorView, GroupBy, JobHistory, ResultRecord, Selector, StatusSummary,
    SubmitSummary, WorkerRecord,
};
use goodbody_coordinator::store::{Reader, Store};
use goodbody_proto::channel::BearerToken;
use goodbody_proto::v1 as pb;
use goodbody_proto::v1::admin_client::AdminClient;
use goodbody_report::{file_name, Stored};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::args::SourceArgs;

/// Where campaign data comes from.
pub enum Source {
    /// A running coordinator.
    Remote(AdminClient<InterceptedService<Channel, BearerToken>>),
    /// A database file.
    Local(Database),
}

/// A database file, opened to change it (`submit`, `resubmit`, `cancel`, `alloc` with
/// `--db`, `coordctl run`) or only to read it: a command that only looks holds a
/// [`Reader`], which cannot write.
#[derive(Debug, Clone)]
pub enum Database {
    /// Opened to change it.
    Writable(Store),
    /// Opened read-only.
    ReadOnly(Reader),
}

impl Database {
    /// The database, to read.
    pub fn read(&self) -> &Reader {
        match self {
            Database::Writable(s) => s,
            Database::ReadOnly(r) => r,
        }
    }

    /// The database, to change; refused for one opened to read.
    pub fn write(&self) -> anyhow::Result<&Store> {
        match self {
            Database::Writable(s) => Ok(s),
            Database::ReadOnly(r) => anyhow::bail!(
                "{} was opened read-only, for a command that only looks",
                r.path().display()
            ),
        }
    }

    /// Closes it (a writable one folding its log in first).
    pub async fn close(&self) {
        match self {
            Database::Writable(s) => s.close().await,
            Database::ReadOnly(r) => r.close().await,
        }
    }
}

/// A coordinator's refusal or failure, kept with its gRPC code so that a caller can tell
/// "try later" (unavailable, deadline) from "refused" (a precondition, bad input).
#[derive(Debug, thiserror::Error)]
#[error("coordinator: {message} ({code:?})")]
pub struct RemoteError {
    /// The gRPC code.
    pub code: tonic::Code,
    /// The coordinator's message.
    pub message: String,
}

fn status_err(s: tonic::Status) -> anyhow::Error {
    RemoteError {
        code: s.code(),
        message: s.message().to_string(),
    }
    .into()
}

/// The liveness window for offline status (three default lease TTLs).
const OFFLINE_ALIVE_MS: Millis = Millis::from_secs(90);

/// How often a follower of a database file reads it again while it waits for a result.
pub const FILE_FOLLOW_POLL: Duration = Duration::from_millis(100);

impl Source {
    /// The source the flags name: `--db`, else a coordinator (`--coordinator`, else
    /// `GOODBODY_COORDINATOR`).
    pub async fn open(args: &SourceArgs) -> anyhow::Result<Self> {
        match &args.db {
            Some(db) => Self::local(db).await,
            None => Self::remote(args),
        }
    }

    /// The source the flags name, for a command that only looks (`status`, `export`,
    /// `report`, `workers`, `jobs`): a database file is opened read-only, never created,
    /// migrated or written.
    pub async fn open_to_read(args: &SourceArgs) -> anyhow::Result<Self> {
        match &args.db {
            Some(db) => Self::read_only(db).await,
            None => Self::remote(args),
        }
    }

    /// A database file, read-only.
    pub async fn read_only(db: &Path) -> anyhow::Result<Self> {
        let reader = Reader::open_offline(db)
            .await
            .map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?;
        Ok(Self::Local(Database::ReadOnly(reader)))
    }

    /// The same, but a database file that does not exist yet is created (`submit`).
    pub async fn open_or_create(args: &SourceArgs) -> anyhow::Result<Self> {
        match &args.db {
            Some(db) => Ok(Self::Local(Database::Writable(
                Store::open(db)
                    .await
                    .map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?,
            ))),
            None => Self::remote(args),
        }
    }

    fn remote(args: &SourceArgs) -> anyhow::Result<Self> {
        Self::connect(&args.conn)
    }

    /// A running coordinator (`--coordinator`, else `GOODBODY_COORDINATOR`).
    pub fn connect(conn: &goodbody_process::flags::ConnArgs) -> anyhow::Result<Self> {
        let channel = conn
            .channel()?
            .ok_or_else(|| anyhow::anyhow!("name a coordinator with --coordinator URL (or GOODBODY_COORDINATOR) or --coordinator-file FILE, or a database with --db PATH"))?;
        let token = BearerToken::new(conn.token()?.as_deref())?;
        Ok(Self::Remote(
            AdminClient::with_interceptor(channel, token).max_decoding_message_size(1 << 30),
        ))
    }

    /// The coordinator at `url`, with a token and a CA certificate (PEM) to trust given
    /// as values rather than flags (`goodbody.open` in Python).
    pub fn connect_to(
        url: &str,
        token: Option<&str>,
        tls_ca_pem: Option<&[u8]>,
    ) -> anyhow::Result<Self> {
        let channel = goodbody_proto::channel::channel(url, tls_ca_pem)?;
        let token = BearerToken::new(token)?;
        Ok(Self::Remote(
            AdminClient::with_interceptor(channel, token).max_decoding_message_size(1 << 30),
        ))
    }

    /// Opens a database file.
    pub async fn local(db: &Path) -> anyhow::Result<Self> {
        let store = Store::open_existing(db)
            .await
            .map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?;
        Ok(Self::Local(Database::Writable(store)))
    }

    /// How a report names this source: a database's file name, or `coordinator`.
    pub fn name(&self) -> String {
        match self {
            Source::Remote(_) => "coordinator".into(),
            Source::Local(db) => file_name(db.read().path()),
        }
    }

    /// A database's campaigns and the span of its results' storing times; `None` for a
    /// coordinator, which does not serve them.
    pub async fn stored(&mut self) -> anyhow::Result<Option<Stored>> {
        match self {
            Source::Remote(_) => Ok(None),
            Source::Local(db) => Ok(Some(Stored {
                campaigns: db.read().campaigns().await?,
                span: db.read().result_span().await?,
            })),
        }
    }

    /// Submits a campaign file.
    pub async fn submit(&mut self, toml: &str, source: &str) -> anyhow::Result<SubmitSummary> {
        match self {
            Source::Remote(c) => Ok(convert::submit_from(
                c.submit(pb::SubmitRequest {
                    campaign_toml: toml.into(),
                    source: source.into(),
                })
                .await
                .map_err(status_err)?
                .into_inner(),
            )?),
            Source::Local(db) => {
                let campaign = goodbody_common::campaign::parse(toml, source)?;
                Ok(db
                    .write()?
                    .submit(&campaign, toml, SystemClock.now_ms())
                    .await?)
            }
        }
    }

    /// Job counts and run statistics.
    pub async fn status(&mut self, by: GroupBy) -> anyhow::Result<StatusSummary> {
        match self {
            Source::Remote(c) => {
                let by = convert::group_by_to(by);
                Ok(convert::status_from(
                    c.status(pb::StatusRequest { by })
                        .await
                        .map_err(status_err)?
                        .into_inner(),
                ))
            }
            Source::Local(db) => Ok(db
                .read()
                .status(by, OFFLINE_ALIVE_MS, SystemClock.now_ms())
                .await?),
        }
    }

    /// Stored results of a phase (all with `None`).
    pub async fn export(&mut self, phase: Option<Phase>) -> anyhow::Result<Vec<ResultRecord>> {
        match self {
            Source::Remote(c) => Ok(c
                .export(pb::ExportRequest {
                    phase: convert::phase_option_to(phase),
                })
                .await
                .map_err(status_err)?
                .into_inner()
                .rows
                .into_iter()
                .map(convert::result_from)
                .collect::<Result<_, _>>()?),
            Source::Local(db) => Ok(db.read().export(phase).await?),
        }
    }

    /// Up to `limit` results in the order they were stored, after the one numbered
    /// `after` in that order (0 from the start), each with its number: one bounded read
    /// of the results' storing order, the dashboard's cost, for following a running
    /// campaign. When none is there yet, it waits up to `wait` for the next: a
    /// coordinator answers as soon as a commit stores one (`wait_ms`, a long poll); a
    /// database file, which another process writes, is read again every
    /// [`FILE_FOLLOW_POLL`] until one comes or the wait is over.
    pub async fn results_since(
        &mut self,
        after: u64,
        limit: u32,
        wait: Duration,
    ) -> anyhow::Result<Vec<(u64, ResultRecord)>> {
        match self {
            Source::Remote(c) => c
                .results_since(pb::ResultsSinceRequest {
                    after,
                    limit,
                    wait_ms: u32::try_from(wait.as_millis()).unwrap_or(u32::MAX),
                })
                .await
                .map_err(status_err)?
                .into_inner()
                .rows
                .into_iter()
                .map(|row| Ok((row.stored_order, convert::result_from(row)?)))
                .collect(),
            Source::Local(db) => {
                let deadline = tokio::time::Instant::now() + wait;
                loop {
                    let rows = db.read().results_since(after, limit).await?;
                    let now = tokio::time::Instant::now();
                    if !rows.is_empty() || now >= deadline {
                        return Ok(rows);
                    }
                    tokio::time::sleep((deadline - now).min(FILE_FOLLOW_POLL)).await;
                }
            }
        }
    }

    /// Registered workers.
    pub async fn workers(&mut self) -> anyhow::Result<Vec<WorkerRecord>> {
        match self {
            Source::Remote(c) => Ok(c
                .workers(pb::WorkersRequest {})
                .await
                .map_err(status_err)?
                .into_inner()
                .workers
                .into_iter()
                .map(convert::worker_from)
                .collect::<Result<_, _>>()?),
            Source::Local(db) => Ok(db
                .read()
                .workers(OFFLINE_ALIVE_MS, SystemClock.now_ms())
                .await?),
        }
    }

    /// Resubmits jobs.
    pub async fn resubmit(&mut self, sel: Selector, dry_run: bool) -> anyhow::Result<Vec<JobId>> {
        match self {
            Source::Remote(c) => {
                let (failed, job_ids, phase, reason) = convert::selector_to(&sel);
                let req = pb::ResubmitRequest {
                    failed,
                    job_ids,
                    phase,
                    dry_run,
                    reason,
                };
                let ids = c
                    .resubmit(req)
                    .await
                    .map_err(status_err)?
                    .into_inner()
                    .job_ids;
                Ok(ids.into_iter().map(convert::id).collect::<Result<_, _>>()?)
            }
            Source::Local(db) => Ok(db
                .write()?
                .resubmit(&sel, dry_run, SystemClock.now_ms())
                .await?),
        }
    }

    /// One job and every attempt at it.
    pub async fn job_history(&mut self, job_id: JobId) -> anyhow::Result<JobHistory> {
        match self {
            Source::Remote(c) => Ok(convert::history_from(
                c.job_history(pb::JobHistoryRequest {
                    job_id: job_id.get(),
                })
                .await
                .map_err(status_err)?
                .into_inner(),
            )?),
            Source::Local(db) => Ok(db.read().job_history(job_id).await?),
        }
    }

    /// Cancels jobs.
    pub async fn cancel(&mut self, sel: Selector) -> anyhow::Result<Vec<JobId>> {
        match self {
            Source::Remote(c) => {
                let (failed, job_ids, phase, reason) = convert::selector_to(&sel);
                anyhow::ensure!(
                    !failed && reason == pb::Reason::Unspecified as i32,
                    "cancel takes job ids or a phase"
                );
                let ids = c
                    .cancel(pb::CancelRequest { job_ids, phase })
                    .await
                    .map_err(status_err)?
                    .into_inner()
                    .job_ids;
                Ok(ids.into_iter().map(convert::id).collect::<Result<_, _>>()?)
            }
            Source::Local(db) => Ok(db.write()?.cancel(&sel, SystemClock.now_ms()).await?),
        }
    }

    /// Becomes the one allocator (`coordctl alloc`); returns its epoch.
    pub async fn claim_allocator(
        &mut self,
        holder: &str,
        stale_ms: u64,
        take_over: bool,
    ) -> anyhow::Result<u64> {
        match self {
            Source::Remote(c) => Ok(c
                .allocator_claim(pb::AllocatorClaimRequest {
                    holder: holder.into(),
                    stale_ms,
                    take_over,
                })
                .await
                .map_err(status_err)?
                .into_inner()
                .epoch),
            Source::Local(db) => Ok(db
                .write()?
                .claim_allocator(
                    holder,
                    Millis::new(stale_ms as i64),
                    take_over,
                    SystemClock.now_ms(),
                )
                .await?),
        }
    }

    /// The allocator's open arrays and the backlog.
    pub async fn allocator_view(&mut self, epoch: u64) -> anyhow::Result<AllocatorView> {
        match self {
            Source::Remote(c) => Ok(convert::allocator_view_from(
                c.allocator_view(pb::AllocatorViewRequest { epoch })
                    .await
                    .map_err(status_err)?
                    .into_inner(),
            )?),
            Source::Local(db) => Ok(db
                .write()?
                .allocator_view(epoch, SystemClock.now_ms())
                .await?),
        }
    }

    /// Records a new allocation or a change to one.
    pub async fn put_allocation(
        &mut self,
        epoch: u64,
        a: Allocation,
    ) -> anyhow::Result<Allocation> {
        match self {
            Source::Remote(c) => {
                let req = pb::AllocationPutRequest {
                    epoch,
                    allocation: Some(convert::allocation_to(a)),
                };
                Ok(convert::allocation_from(
                    c.allocation_put(req)
                        .await
                        .map_err(status_err)?
                        .into_inner(),
                )?)
            }
            Source::Local(db) => Ok(db
                .write()?
                .put_allocation(epoch, &a, SystemClock.now_ms())
                .await?),
        }
    }

    /// The allocator of `epoch` leaves.
    pub async fn release_allocator(&mut self, epoch: u64) -> anyhow::Result<()> {
        match self {
            Source::Remote(c) => {
                c.allocator_release(pb::AllocatorReleaseRequest { epoch })
                    .await
                    .map_err(status_err)?;
                Ok(())
            }
            Source::Local(db) => Ok(db.write()?.release_allocator(epoch).await?),
        }
    }
}
