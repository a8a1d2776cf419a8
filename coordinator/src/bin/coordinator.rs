//! `coordinator`: the goodbody gRPC coordinator over one SQLite file, with its dashboard
//! and metrics when asked for. Its package links neither the worker nor a plotting
//! library: the dashboard draws its own charts.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use goodbody_coordinator::lease::{Clock, LeasePolicy, SystemClock};
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::server::{self, ServerConfig};
use goodbody_coordinator::store::replica::{write_whole, ReplicaConfig};
use goodbody_coordinator::store::Store;
use goodbody_process::flags::parse_duration;
use goodbody_process::logging::init_logging;
use goodbody_process::token::read_serving_token;

/// The goodbody coordinator.
#[derive(Debug, Parser)]
#[command(name = "coordinator", version, about)]
struct Args {
    /// The campaign database (created if missing). Keep it on node-local disk (with
    /// --replica, a copy on shared disk lets another node carry on).
    #[arg(long)]
    db: PathBuf,
    /// Address to listen on, e.g. 127.0.0.1:50051 (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: SocketAddr,
    /// File holding the shared token (else GOODBODY_TOKEN_FILE, else GOODBODY_TOKEN).
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// PEM certificate for TLS (with --tls-key).
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// PEM private key for TLS (with --tls-cert).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Lease lifetime without a heartbeat.
    #[arg(long, value_parser = parse_duration, default_value = "30s")]
    lease_ttl: Duration,
    /// Grace given to live leases when the coordinator starts.
    #[arg(long, value_parser = parse_duration, default_value = "30s")]
    restart_grace: Duration,
    /// Serve Prometheus metrics on this address (GET /metrics), e.g. 127.0.0.1:9464.
    #[arg(long)]
    metrics_listen: Option<SocketAddr>,
    /// Serve the web dashboard on this address, e.g. 127.0.0.1:8080 (it needs the token
    /// whenever there is one, and a token off a loopback address).
    #[arg(long)]
    http_listen: Option<SocketAddr>,
    /// File holding the dashboard's own token (at least 22 characters, mode 0600): it
    /// opens the dashboard and the metrics, which only read, and no RPC. Give it to
    /// viewers instead of the campaign's token.
    #[arg(long)]
    dashboard_token_file: Option<PathBuf>,
    /// Serve the dashboard off a loopback address over plain HTTP, without TLS. Its
    /// login then sends the token in clear text: only on a network you trust.
    #[arg(long)]
    insecure_http: bool,
    /// How often to ask SLURM (`sacct`, else `scontrol show job`) why the workers of lost
    /// leases went silent, one call for all of them: at most one call per interval, and
    /// none while no lost attempt of a SLURM worker waits.
    #[arg(long, value_parser = parse_duration, default_value = "30s")]
    slurm_poll_interval: Duration,
    /// Never ask SLURM about lost leases.
    #[arg(long)]
    no_slurm_poll: bool,
    /// Write the bound address to this file once listening (for scripts and SLURM).
    #[arg(long)]
    addr_file: Option<PathBuf>,
    /// Refuse new work, results and checkpoints (RESOURCE_EXHAUSTED, which workers retry,
    /// keeping their results) while the disk under the database has less free space than
    /// this, in MiB; heartbeats, releases and reads go on. 0 turns it off.
    #[arg(long, default_value_t = 64)]
    min_free_mb: u64,
    /// Keep a replica of the database in this folder, on a filesystem other nodes see
    /// (NFS, Lustre, GPFS): a snapshot and a journal, written only whole-file-and-rename
    /// and append-and-fsync. Nothing is acknowledged before it is in the replica; another
    /// node's coordinator carries on from it with --restore.
    #[arg(long)]
    replica: Option<PathBuf>,
    /// Rebuild --db, which must not exist, from --replica, then carry on (a new epoch).
    #[arg(long, requires = "replica")]
    restore: bool,
    /// Take --replica over from a coordinator that did not release it (killed, or its
    /// node lost), once its heartbeat is older than --replica-stale.
    #[arg(long, requires = "replica")]
    take_over: bool,
    /// How old the replica owner's heartbeat must be for its coordinator to count as gone.
    #[arg(long, value_parser = parse_duration, default_value = "10s", requires = "replica")]
    replica_stale: Duration,
    /// Journal size, in MiB, past which (and past the last snapshot's size) the replica
    /// takes a new snapshot and drops the journal before it; 0 takes one after every
    /// record (for tests: every flush then copies the whole database).
    #[arg(long, default_value_t = 256, requires = "replica")]
    replica_compact_mb: u64,
    /// Write this coordinator's URL to this file (whole, by rename) once listening:
    /// workers and coordctl given --coordinator-file follow it wherever it restarts.
    #[arg(long)]
    publish_url: Option<PathBuf>,
    /// The host name --publish-url writes when listening on every interface (default:
    /// this machine's name).
    #[arg(long, requires = "publish_url")]
    publish_host: Option<String>,
}

/// The URL workers reach a listener at: its address, or this host's name when it
/// listens on every interface.
fn reachable_url(addr: SocketAddr, tls: bool, host: Option<&str>) -> String {
    let scheme = if tls { "https" } else { "http" };
    if addr.ip().is_unspecified() {
        let host = host.map_or_else(goodbody_proto::provenance::host_name, str::to_string);
        format!("{scheme}://{host}:{}", addr.port())
    } else {
        format!("{scheme}://{addr}")
    }
}

/// The stop signal, its handlers installed now (before the address is printed).
fn shutdown_signal() -> impl std::future::Future<Output = ()> {
    let signal = goodbody_process::signals::stop_signal();
    async move {
        signal.await;
        tracing::info!("shutting down");
    }
}

async fn serve(args: Args) -> anyhow::Result<()> {
    let token = read_serving_token(args.token_file.as_deref())?;
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(c), Some(k)) => Some((
            std::fs::read(c).map_err(|e| anyhow::anyhow!("--tls-cert {}: {e}", c.display()))?,
            std::fs::read(k).map_err(|e| anyhow::anyhow!("--tls-key {}: {e}", k.display()))?,
        )),
        _ => None,
    };
    let config = ServerConfig {
        policy: LeasePolicy {
            ttl_ms: Millis::new(args.lease_ttl.as_millis() as i64),
            restart_grace_ms: Millis::new(args.restart_grace.as_millis() as i64),
        },
        token,
        tls,
        metrics: args.metrics_listen,
        dashboard: args.http_listen,
        slurm_poll: (!args.no_slurm_poll).then_some(args.slurm_poll_interval),
        dashboard_token: args
            .dashboard_token_file
            .as_deref()
            .map(|f| read_serving_token(Some(f)))
            .transpose()?
            .flatten(),
        insecure_http: args.insecure_http,
        ..ServerConfig::default()
    };
    // Every refusal to listen comes before the database is opened or created.
    config.check(args.listen).map_err(|e| anyhow::anyhow!(e))?;
    // A new database's folder is made, as `coordctl run` makes its output folder.
    if let Some(dir) = args.db.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| {
            anyhow::anyhow!(
                "--db {}: cannot create {}: {e}",
                args.db.display(),
                dir.display()
            )
        })?;
    }
    let store = match &args.replica {
        None => Store::open(&args.db)
            .await
            .map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?,
        Some(dir) => {
            let replica = ReplicaConfig {
                dir: dir.clone(),
                restore: args.restore,
                take_over: args.take_over,
                stale: args.replica_stale,
                compact_bytes: args.replica_compact_mb.saturating_mul(1 << 20),
                snapshot_pause: std::time::Duration::ZERO,
            };
            let (store, start) = Store::open_replicated(&args.db, &replica, SystemClock.now_ms())
                .await
                .map_err(|e| anyhow::anyhow!("--replica {}: {e}", dir.display()))?;
            match &start.restored {
                Some(r) => tracing::info!(
                    epoch = start.epoch,
                    snapshot = r.snapshot_seq,
                    records = r.records,
                    torn_tail = r.torn_tail,
                    "restored from the replica; a new epoch begins"
                ),
                None => tracing::info!(epoch = start.epoch, "replica ready"),
            }
            store
        }
    };
    store.set_min_free(args.min_free_mb.saturating_mul(1 << 20));
    // A damaged file is refused before any worker is served from it.
    let check = store
        .quick_check()
        .await
        .map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?;
    if check != "ok" {
        store.close().await;
        anyhow::bail!("--db {} is damaged (SQLite's quick check: {check}); restore a backup, and see coordctl doctor --db FILE", args.db.display());
    }
    let signal = shutdown_signal();
    let listeners = server::Listeners::bind(args.listen, &config).await?;
    let addr = listeners.grpc.local_addr()?;
    // The bound addresses on standard output, one line each, for scripts and tests.
    println!("listening on {addr}");
    if let Some(l) = &listeners.metrics {
        println!("metrics on {}", l.local_addr()?);
    }
    if let Some(l) = &listeners.dashboard {
        let scheme = if config.tls.is_some() {
            "https"
        } else {
            "http"
        };
        println!("dashboard on {scheme}://{}", l.local_addr()?);
    }
    if let Some(f) = &args.addr_file {
        std::fs::write(f, format!("{addr}\n"))
            .map_err(|e| anyhow::anyhow!("--addr-file {}: {e}", f.display()))?;
    }
    if let Some(f) = &args.publish_url {
        write_whole(
            f,
            format!(
                "{}\n",
                reachable_url(addr, config.tls.is_some(), args.publish_host.as_deref())
            ),
        )
        .map_err(|e| anyhow::anyhow!("--publish-url {}: {e}", f.display()))?;
    }
    tracing::info!(%addr, db = %args.db.display(), "coordinator ready");
    let lost = store.clone();
    let stop = async move {
        tokio::select! {
            () = signal => false,
            () = lost.replica_lost() => true,
        }
    };
    let taken = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = taken.clone();
    let served = server::run(
        listeners,
        store.clone(),
        config,
        Arc::new(SystemClock),
        async move {
            flag.store(stop.await, std::sync::atomic::Ordering::SeqCst);
        },
    )
    .await;
    store.close().await;
    if let Some(stats) = store.replica_stats() {
        tracing::info!(?stats, "the replica's writes");
    }
    served?;
    if taken.load(std::sync::atomic::Ordering::SeqCst) {
        anyhow::bail!("another coordinator took over the replica; this one stopped");
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Err(e) = init_logging("info") {
        eprintln!("coordinator: error: {e}");
        return ExitCode::from(2);
    }
    if let Err(e) = goodbody_coordinator::limits::raise_open_files() {
        tracing::warn!(error = %e, "cannot raise the open-files limit");
    }
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(serve(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coordinator: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
