//! `coordctl`'s view of a campaign: a coordinator over gRPC, or a database file read
//! directly. Both give the same records.

use std::path::Path;

use goodbody_proto::v1 as pb;
use goodbody_proto::v1::admin_client::AdminClient;
use goodbody_worker::rpc::{self, BearerToken};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::convert;
use crate::lease::{Clock, SystemClock};
use crate::records::{GroupBy, ResultRecord, Selector, StatusSummary, SubmitSummary, WorkerRecord};
use crate::store::Store;

/// Where campaign data comes from.
pub enum Source {
    /// A running coordinator.
    Remote(AdminClient<InterceptedService<Channel, BearerToken>>),
    /// A database file.
    Local(Store),
}

fn status_err(s: tonic::Status) -> anyhow::Error {
    anyhow::anyhow!("coordinator: {} ({:?})", s.message(), s.code())
}

/// The liveness window for offline status (three default lease TTLs).
const OFFLINE_ALIVE_MS: i64 = 90_000;

impl Source {
    /// Connects to a coordinator.
    pub fn remote(url: &str, token: Option<&str>, tls_ca: Option<&[u8]>) -> anyhow::Result<Self> {
        let channel = rpc::channel(url, tls_ca)?;
        Ok(Self::Remote(
            AdminClient::with_interceptor(channel, BearerToken::new(token)?).max_decoding_message_size(1 << 30),
        ))
    }

    /// Opens a database file.
    pub async fn local(db: &Path) -> anyhow::Result<Self> {
        Ok(Self::Local(Store::open_existing(db).await.map_err(|e| anyhow::anyhow!("--db {}: {e}", db.display()))?))
    }

    /// Submits a campaign file.
    pub async fn submit(&mut self, toml: &str, source: &str) -> anyhow::Result<SubmitSummary> {
        match self {
            Source::Remote(c) => Ok(convert::submit_from(
                c.submit(pb::SubmitRequest { campaign_toml: toml.into(), source: source.into() }).await.map_err(status_err)?.into_inner(),
            )),
            Source::Local(s) => {
                let campaign = goodbody_common::campaign::parse(toml, source)?;
                Ok(s.submit(&campaign, toml, SystemClock.now_ms()).await?)
            }
        }
    }

    /// Job counts and run statistics.
    pub async fn status(&mut self, by: GroupBy) -> anyhow::Result<StatusSummary> {
        match self {
            Source::Remote(c) => {
                let by = match by {
                    GroupBy::Phase => "phase",
                    GroupBy::Method => "method",
                    GroupBy::Design => "design",
                };
                Ok(convert::status_from(c.status(pb::StatusRequest { by: by.into() }).await.map_err(status_err)?.into_inner()))
            }
            Source::Local(s) => Ok(s.status(by, OFFLINE_ALIVE_MS, SystemClock.now_ms()).await?),
        }
    }

    /// Stored results of a phase (all with `None`).
    pub async fn export(&mut self, phase: Option<&str>) -> anyhow::Result<Vec<ResultRecord>> {
        match self {
            Source::Remote(c) => Ok(c
                .export(pb::ExportRequest { phase: phase.unwrap_or_default().into() })
                .await
                .map_err(status_err)?
                .into_inner()
                .rows
                .into_iter()
                .map(convert::result_from)
                .collect()),
            Source::Local(s) => Ok(s.export(phase).await?),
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
                .collect()),
            Source::Local(s) => Ok(s.workers(OFFLINE_ALIVE_MS, SystemClock.now_ms()).await?),
        }
    }

    /// Resubmits jobs.
    pub async fn resubmit(&mut self, sel: Selector, dry_run: bool) -> anyhow::Result<Vec<u64>> {
        match self {
            Source::Remote(c) => {
                let (failed, job_ids, phase) = match sel {
                    Selector::Failed => (true, vec![], String::new()),
                    Selector::Jobs(ids) => (false, ids, String::new()),
                    Selector::Phase(p) => (false, vec![], p),
                };
                Ok(c.resubmit(pb::ResubmitRequest { failed, job_ids, phase, dry_run }).await.map_err(status_err)?.into_inner().job_ids)
            }
            Source::Local(s) => Ok(s.resubmit(&sel, dry_run, SystemClock.now_ms()).await?),
        }
    }

    /// Cancels jobs.
    pub async fn cancel(&mut self, sel: Selector) -> anyhow::Result<Vec<u64>> {
        match self {
            Source::Remote(c) => {
                let (job_ids, phase) = match sel {
                    Selector::Jobs(ids) => (ids, String::new()),
                    Selector::Phase(p) => (vec![], p),
                    Selector::Failed => anyhow::bail!("cancel takes job ids or a phase"),
                };
                Ok(c.cancel(pb::CancelRequest { job_ids, phase }).await.map_err(status_err)?.into_inner().job_ids)
            }
            Source::Local(s) => Ok(s.cancel(&sel, SystemClock.now_ms()).await?),
        }
    }
}
