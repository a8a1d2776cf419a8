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
use goodbody_coordinator::store::Store;
use goodbody_proto::flags::read_serving_token;

use crate::output::Output;

/// Workers count as alive when seen this recently (three default lease TTLs).
const ALIVE_WITHIN_MS: i64 = 90_000;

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
}

/// Runs `coordctl dashboard`.
pub async fn run(args: &DashboardArgs, _out: &mut Output<'_>) -> anyhow::Result<()> {
    let token = read_serving_token(args.token_file.as_deref())?;
    dashboard::may_serve(args.http_listen, token.as_deref())
        .map_err(|e| anyhow::anyhow!("--http-listen: {e}"))?;
    let store = Store::open_reader(&args.db)
        .await
        .map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?;
    let listener = tokio::net::TcpListener::bind(args.http_listen)
        .await
        .map_err(|e| anyhow::anyhow!("--http-listen {}: {e}", args.http_listen))?;
    let addr = listener.local_addr()?;
    // Not the command's result: on standard error in either output mode.
    eprintln!("dashboard on http://{addr} (Ctrl-C to stop)");
    let d = Dashboard::new(store.clone(), token, Arc::new(SystemClock), ALIVE_WITHIN_MS)
        .with_figures(Some(crate::report::live::LiveFigures::shared()));
    dashboard::serve(listener, d, goodbody_proto::flags::stop_signal()).await?;
    store.close().await;
    Ok(())
}
