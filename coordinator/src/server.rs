//! Running the coordinator: the gRPC server on a given listener, the bearer-token
//! check, optional TLS, the lease reaper and the metrics endpoint.
//!
//! Shutdown has one owner: the future the caller passes to [`run`]. When it resolves,
//! the gRPC server stops taking requests and finishes those in flight, then `run`
//! tells its background tasks (reaper, metrics) through one `watch` channel, waits for
//! them to end, and returns. The store belongs to the caller: `run` takes a handle and never closes it,
//! so an embedding program (`coordctl run`) goes on using the same store afterwards.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use goodbody_proto::v1::admin_server::AdminServer;
use goodbody_proto::v1::worker_server::WorkerServer;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use tonic::{Request, Status};

use crate::connections::{Capped, Limits};
use crate::error::CoordError;
use crate::lease::{Clock, LeasePolicy};
use crate::metrics::Metrics;
use crate::service::Coordinator;
use crate::stall::StallGate;
use crate::store::Store;
use crate::token::{Check, Guesses};

/// Largest request message accepted (checkpoints, results, campaign files).
pub const MAX_MESSAGE_BYTES: usize = 32 << 20;

/// How long a gRPC connection may be quiet before the server pings it.
pub const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(20);
/// How long the server waits for a ping's answer before closing the connection.
pub const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(20);

/// A validated coordinator configuration (built from flags, or directly by tests).
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Lease timing.
    pub policy: LeasePolicy,
    /// Shared bearer token; every RPC must carry it when set.
    pub token: Option<String>,
    /// PEM certificate and key for TLS.
    pub tls: Option<(Vec<u8>, Vec<u8>)>,
    /// How often expired leases are reaped.
    pub reap_interval: Duration,
    /// Where to serve Prometheus metrics (`GET /metrics`), if anywhere.
    pub metrics: Option<SocketAddr>,
    /// Where to serve the web dashboard, if anywhere (`crate::dashboard`).
    pub dashboard: Option<SocketAddr>,
    /// How often to ask SLURM why lost attempts' workers went silent (`None`: never).
    pub slurm_poll: Option<Duration>,
    /// The dashboard's own token, which opens the dashboard and the metrics but no RPC.
    pub dashboard_token: Option<String>,
    /// Serve the dashboard off loopback over plain HTTP (the login then sends the token
    /// in clear text).
    pub insecure_http: bool,
}

impl ServerConfig {
    /// Refuses, before anything is opened or created, to serve gRPC on `listen`, the
    /// dashboard or the metrics off a loopback address without a token.
    pub fn check(&self, listen: SocketAddr) -> Result<(), String> {
        if self.token.is_none() && !listen.ip().is_loopback() {
            return Err(format!("refusing to listen on non-loopback address {listen} without a token (--token-file or GOODBODY_TOKEN)"));
        }
        if let Some(addr) = self.dashboard {
            crate::dashboard::may_serve(
                addr,
                self.token.as_deref(),
                self.tls.is_some(),
                self.insecure_http,
            )?;
        }
        if let Some((cert, key)) = &self.tls {
            crate::tls::server_config(cert, key)?;
        }
        if let Some(addr) = self.metrics {
            crate::metrics::may_serve(addr, self.token.as_deref())?;
        }
        Ok(())
    }
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            policy: LeasePolicy::default(),
            token: None,
            tls: None,
            reap_interval: Duration::from_millis(500),
            metrics: None,
            dashboard: None,
            slurm_poll: None,
            dashboard_token: None,
            insecure_http: false,
        }
    }
}

/// The bearer-token interceptor (a no-op when no token is configured). Wrong tokens
/// count against the caller's address in the coordinator's one [`Guesses`].
#[derive(Clone)]
pub struct Auth {
    expected: Option<Arc<Vec<u8>>>,
    guesses: Arc<Guesses>,
}

impl Auth {
    /// Checks `authorization: Bearer <token>` against `token`, braking guesses with
    /// `guesses`.
    pub fn new(token: Option<&str>, guesses: Arc<Guesses>) -> Self {
        Self {
            expected: token.map(|t| Arc::new(format!("Bearer {t}").into_bytes())),
            guesses,
        }
    }
}

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.expected else {
            return Ok(req);
        };
        let given = req
            .metadata()
            .get("authorization")
            .map_or(&[][..], |v| v.as_bytes());
        let peer = req.remote_addr().map(|a| a.ip());
        match self
            .guesses
            .check(peer, given, expected, std::time::Instant::now())
        {
            Check::Right => Ok(req),
            Check::Wrong => Err(CoordError::Unauthenticated.into()),
            Check::TooMany => Err(CoordError::TooManyGuesses.into()),
        }
    }
}

/// The listeners a coordinator serves on, bound by its caller (mini-redis's injected
/// listener): gRPC, and the metrics and the dashboard when the configuration asks for
/// them. The caller learns every bound address from them and tells whom it must (the
/// binary prints them); the library prints nothing.
#[derive(Debug)]
pub struct Listeners {
    /// The gRPC services.
    pub grpc: TcpListener,
    /// `GET /metrics` ([`ServerConfig::metrics`]).
    pub metrics: Option<TcpListener>,
    /// The web dashboard ([`ServerConfig::dashboard`]).
    pub dashboard: Option<TcpListener>,
}

impl Listeners {
    /// Binds gRPC on `listen`, and the metrics and dashboard addresses `config` names.
    pub async fn bind(listen: SocketAddr, config: &ServerConfig) -> anyhow::Result<Self> {
        let bind = |addr: SocketAddr, what: &'static str| async move {
            TcpListener::bind(addr)
                .await
                .map_err(|e| anyhow::anyhow!("{what} {addr}: {e}"))
        };
        Ok(Self {
            grpc: bind(listen, "--listen").await?,
            metrics: match config.metrics {
                Some(addr) => Some(bind(addr, "metrics address").await?),
                None => None,
            },
            dashboard: match config.dashboard {
                Some(addr) => Some(bind(addr, "dashboard address").await?),
                None => None,
            },
        })
    }
}

impl From<TcpListener> for Listeners {
    /// gRPC alone.
    fn from(grpc: TcpListener) -> Self {
        Self {
            grpc,
            metrics: None,
            dashboard: None,
        }
    }
}

/// Serves on `listeners` until `shutdown` resolves. Live leases first get the restart
/// grace window.
pub async fn run(
    listeners: Listeners,
    store: Store,
    config: ServerConfig,
    clock: Arc<dyn Clock>,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    let Listeners {
        grpc: listener,
        metrics: metrics_listener,
        dashboard: dashboard_listener,
    } = listeners;
    config
        .check(listener.local_addr()?)
        .map_err(|e| anyhow::anyhow!(e))?;
    let graced = store
        .grant_restart_grace(&config.policy, clock.now_ms())
        .await?;
    if graced > 0 {
        tracing::info!(leases = graced, "gave live leases a restart grace window");
    }
    let metrics = Arc::new(Metrics::default());
    let guesses = Arc::new(Guesses::default());
    let stall = Arc::new(StallGate::new(&config.policy));
    // Requests that wait (a follower's `ResultsSince`) hear the shutdown begin, so that
    // the graceful drain does not wait for them.
    let (drain, draining) = watch::channel(false);
    let shutdown = async move {
        shutdown.await;
        let _ = drain.send(true);
    };
    let coordinator = Coordinator {
        store: store.clone(),
        reader: store.reader().await?,
        clock: clock.clone(),
        policy: config.policy,
        metrics: metrics.clone(),
        stall,
        credentials: Arc::new(crate::credentials::Credentials::default()),
        draining,
    };
    let (stop_tasks, stopping) = watch::channel(false);
    let mut tasks = Vec::new();
    if let Some(l) = metrics_listener {
        tracing::info!(addr = %l.local_addr()?, "metrics at /metrics");
        let scrape = crate::metrics::Scrape::new(
            metrics.clone(),
            store.clone(),
            store.reader().await?,
            [config.token.clone(), config.dashboard_token.clone()],
            guesses.clone(),
            clock.clone(),
            config.policy.ttl_ms * 3,
        );
        let serve = crate::metrics::serve(l, scrape, stopping.clone());
        tasks.push(tokio::spawn(serve));
    }
    if let Some(l) = dashboard_listener {
        let reader = store.reader().await?;
        let dashboard = crate::dashboard::Dashboard::new(
            reader,
            config.token.clone(),
            clock.clone(),
            config.policy.ttl_ms * 3,
        )
        .with_guesses(guesses.clone())
        .with_dashboard_token(config.dashboard_token.clone())
        .with_tls(match &config.tls {
            Some((cert, key)) => {
                Some(crate::tls::server_config(cert, key).map_err(|e| anyhow::anyhow!(e))?)
            }
            None => None,
        });
        tracing::info!(addr = %l.local_addr()?, "dashboard at /");
        let mut stop = stopping.clone();
        tasks.push(tokio::spawn(async move {
            let until = async move {
                let _ = stop.wait_for(|s| *s).await;
            };
            if let Err(e) = crate::dashboard::serve(l, dashboard, until).await {
                tracing::warn!(error = %e, "the dashboard stopped");
            }
        }));
    }
    if let Some(every) = config.slurm_poll {
        tasks.push(tokio::spawn(crate::slurm::poll(
            store.clone(),
            clock.clone(),
            every,
            metrics.clone(),
            stopping.clone(),
        )));
    }
    tasks.push(tokio::spawn(tick(coordinator.clone(), stopping.clone())));
    tasks.push(tokio::spawn(reap(
        coordinator.clone(),
        config.reap_interval,
        stopping,
    )));
    let auth = Auth::new(config.token.as_deref(), guesses);
    let worker =
        WorkerServer::new(coordinator.clone()).max_decoding_message_size(MAX_MESSAGE_BYTES);
    let admin = AdminServer::new(coordinator)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(1 << 30);
    // Keepalive pings make a live but quiet connection (a worker between heartbeats)
    // answer within the capped listener's silence bound, and end one whose peer is gone.
    let mut builder = Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE_INTERVAL))
        .http2_keepalive_timeout(Some(KEEPALIVE_TIMEOUT));
    if let Some((cert, key)) = &config.tls {
        builder =
            builder.tls_config(ServerTlsConfig::new().identity(Identity::from_pem(cert, key)))?;
    }
    let result = builder
        .add_service(InterceptedService::new(worker, auth.clone()))
        .add_service(InterceptedService::new(admin, auth))
        .serve_with_incoming_shutdown(
            Capped::new(listener, Limits::grpc(crate::limits::open_files())).into_stream(),
            shutdown,
        )
        .await;
    let _ = stop_tasks.send(true);
    for t in tasks {
        if let Err(e) = t.await {
            tracing::warn!(error = %e, "a coordinator task panicked");
        }
    }
    result.map_err(Into::into)
}

/// Takes the time every [`crate::stall::TICK`] until told to stop, so that a pause of the
/// process is noticed (and the leases' grace granted) even when no request comes.
async fn tick(c: Coordinator, mut stop: watch::Receiver<bool>) {
    let mut t = tokio::time::interval(crate::stall::TICK);
    t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = t.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        if let Err(e) = c.time().await {
            tracing::warn!(error = %e, "could not grant the grace after a pause");
        }
    }
}

/// Returns the jobs of expired leases to pending every `every`, until told to stop.
/// It takes the time through the stall gate, so that after a pause of the process the
/// leases' grace is granted before anything is reaped.
async fn reap(c: Coordinator, every: Duration, mut stop: watch::Receiver<bool>) {
    let mut tick = tokio::time::interval(every);
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        let now = match c.time().await {
            Ok(now) => now,
            Err(e) => {
                tracing::warn!(error = %e, "lease reaper cannot take the time");
                continue;
            }
        };
        match c.store.reap(now).await {
            Ok(0) => {}
            Ok(n) => {
                Metrics::add(&c.metrics.leases_expired, n);
                tracing::info!(leases = n, "expired leases returned their jobs to pending");
            }
            Err(e) => tracing::warn!(error = %e, "lease reaper failed"),
        }
    }
}
