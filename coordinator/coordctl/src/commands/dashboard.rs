//! `coordctl dashboard --db FILE --http-listen ADDR`: the web dashboard over a campaign
//! database without a coordinator — a finished campaign, a copy from the cluster, or one
//! a coordinator elsewhere on this machine is writing (the dashboard only reads, through
//! read-only connections). It serves until Ctrl-C or SIGTERM.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;
use goodbody_coordinator::dashboard::{self, Dashboard};
use goodbody_coordinator::lease::SystemClock;
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::store::Reader;
use goodbody_process::token::read_serving_token;

use crate::output::Output;

/// Workers count as alive when seen this recently (three default lease TTLs).
const ALIVE_WITHIN_MS: Millis = Millis::from_secs(90);

/// Arguments of `coordctl dashboard`.
#[derive(Debug, Args)]
pub struct DashboardArgs {
    /// The campaign database.
    #[arg(long)]
    pub db: PathBuf,
    /// Address to serve on, e.g. 127.0.0.1:8080 (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub http_listen: SocketAddr,
    /// File holding the token the dashboard asks for (else GOODBODY_TOKEN_FILE, else
    /// GOODBODY_TOKEN); needed off a loopback address.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// How the dashboard may be reached off loopback.
    #[command(flatten)]
    pub exposure: Exposure,
}

/// How a dashboard served by coordctl may be reached off a loopback address: over TLS,
/// or, when the operator says so, over plain HTTP.
#[derive(Debug, Args)]
pub struct Exposure {
    /// PEM certificate to serve the dashboard over HTTPS (with --tls-key).
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key for --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Serve the dashboard off a loopback address over plain HTTP, without TLS. Its
    /// login then sends the token in clear text: only on a network you trust.
    #[arg(long)]
    pub insecure_http: bool,
}

impl Exposure {
    /// The TLS configuration, when --tls-cert and --tls-key are given.
    pub fn tls(&self) -> anyhow::Result<Option<Arc<goodbody_coordinator::tls::TlsConfig>>> {
        let (Some(cert), Some(key)) = (&self.tls_cert, &self.tls_key) else {
            return Ok(None);
        };
        let read = |p: &PathBuf, flag: &str| {
            std::fs::read(p).map_err(|e| anyhow::anyhow!("{flag} {}: {e}", p.display()))
        };
        let config = goodbody_coordinator::tls::server_config(
            &read(cert, "--tls-cert")?,
            &read(key, "--tls-key")?,
        )
        .map_err(|e| anyhow::anyhow!(e))?;
        Ok(Some(config))
    }

    /// Refuses `addr` as `dashboard::may_serve` does.
    pub fn check(&self, addr: SocketAddr, token: Option<&str>) -> anyhow::Result<()> {
        dashboard::may_serve(addr, token, self.tls_cert.is_some(), self.insecure_http)
            .map_err(|e| anyhow::anyhow!("--http-listen: {e}"))
    }
}

/// Runs `coordctl dashboard`.
pub async fn run(args: &DashboardArgs, _out: &mut Output<'_>) -> anyhow::Result<()> {
    let token = read_serving_token(args.token_file.as_deref())?;
    args.exposure.check(args.http_listen, token.as_deref())?;
    let tls = args.exposure.tls()?;
    let store = Reader::open(&args.db)
        .await
        .map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?;
    let listener = tokio::net::TcpListener::bind(args.http_listen)
        .await
        .map_err(|e| anyhow::anyhow!("--http-listen {}: {e}", args.http_listen))?;
    let addr = listener.local_addr()?;
    // Not the command's result: on standard error in either output mode.
    eprintln!(
        "dashboard on {}://{addr} (Ctrl-C to stop)",
        if tls.is_some() { "https" } else { "http" }
    );
    let d =
        Dashboard::new(store.clone(), token, Arc::new(SystemClock), ALIVE_WITHIN_MS).with_tls(tls);
    dashboard::serve(listener, d, goodbody_process::signals::stop_signal()).await?;
    store.close().await;
    Ok(())
}
