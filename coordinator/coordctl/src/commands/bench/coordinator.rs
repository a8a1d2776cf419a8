//! The coordinator under load: served in this process over the store the bench opened
//! (with the dashboard beside it when asked), or run as its own process, the store handed
//! over to it, so that its own memory and descriptors can be measured.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use goodbody_coordinator::dashboard::{self, Dashboard};
use goodbody_coordinator::lease::{Clock, LeasePolicy, SystemClock};
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::server::{self, ServerConfig};
use goodbody_coordinator::store::Store;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use super::process::CoordinatorProcess;

/// A running coordinator.
pub struct Coordinator {
    /// Its gRPC URL.
    pub url: String,
    /// Its dashboard's address, when it serves one.
    pub dashboard: Option<SocketAddr>,
    run: Running,
}

enum Running {
    InProcess {
        store: Store,
        server: JoinHandle<anyhow::Result<()>>,
        stop: watch::Sender<bool>,
    },
    Own(CoordinatorProcess),
}

impl Coordinator {
    /// Starts a coordinator over `store` (the database at `db`), in this process or as its
    /// own (`own_process`), with a dashboard when `with_dashboard`.
    pub async fn start(
        store: Store,
        db: &Path,
        own_process: bool,
        with_dashboard: bool,
    ) -> anyhow::Result<Coordinator> {
        if own_process {
            store.close().await;
            let p = CoordinatorProcess::start(db, with_dashboard).await?;
            return Ok(Coordinator {
                url: p.url.clone(),
                dashboard: p.dashboard,
                run: Running::Own(p),
            });
        }
        let (stop, stopped) = watch::channel(false);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let config = ServerConfig {
            policy: LeasePolicy::default(),
            ..ServerConfig::default()
        };
        let clock: Arc<dyn Clock> = Arc::new(SystemClock);
        let server = tokio::spawn(server::run(
            listener.into(),
            store.clone(),
            config,
            clock.clone(),
            stopped_by(stopped.clone()),
        ));
        // The dashboard, as the coordinator serves it: its own read-only connections.
        let dashboard = if with_dashboard {
            let web = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
            let addr = web.local_addr()?;
            let d = Dashboard::new(store.reader().await?, None, clock, Millis::from_secs(90));
            tokio::spawn(dashboard::serve(web, d, stopped_by(stopped)));
            Some(addr)
        } else {
            None
        };
        Ok(Coordinator {
            url,
            dashboard,
            run: Running::InProcess {
                store,
                server,
                stop,
            },
        })
    }

    /// The process whose memory and descriptors are measured: the coordinator's own, or
    /// this one.
    pub fn pid(&self) -> u32 {
        match &self.run {
            Running::Own(p) => p.pid(),
            Running::InProcess { .. } => std::process::id(),
        }
    }

    /// Stops it (and its dashboard), its store closed.
    pub async fn stop(self) -> anyhow::Result<()> {
        match self.run {
            Running::InProcess {
                store,
                server,
                stop,
            } => {
                let _ = stop.send(true);
                server.await??;
                store.close().await;
                Ok(())
            }
            Running::Own(p) => p.stop().await,
        }
    }
}

/// A future that ends when `stop` says so.
async fn stopped_by(mut stop: watch::Receiver<bool>) {
    let _ = stop.wait_for(|s| *s).await;
}
