//! `worker`: pulls leases from a goodbody coordinator and runs their jobs.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use goodbody_worker::flags::{parse_duration, read_token};
use goodbody_worker::{ExitReason, WorkerConfig};

/// A stateless goodbody worker.
#[derive(Debug, Parser)]
#[command(name = "worker", version, about)]
struct Args {
    /// Coordinator URL (or GOODBODY_COORDINATOR), e.g. http://127.0.0.1:50051.
    #[arg(long, env = "GOODBODY_COORDINATOR")]
    coordinator: String,
    /// File holding the shared token (else GOODBODY_TOKEN_FILE, else GOODBODY_TOKEN).
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// PEM CA certificate to trust when the coordinator uses TLS.
    #[arg(long)]
    tls_ca: Option<PathBuf>,
    /// Jobs to run at once (default: the number of cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Exit once the coordinator has no pending or leased jobs left.
    #[arg(long)]
    exit_when_idle: bool,
    /// Stop (checkpoint, release, exit 0) after this long, e.g. 90s, 45m, 12h.
    #[arg(long, value_parser = parse_duration)]
    max_runtime: Option<Duration>,
    /// Checkpoint running jobs this often, e.g. 60s.
    #[arg(long, value_parser = parse_duration, default_value = "60s")]
    checkpoint_every: Duration,
}

async fn stop_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).expect("install SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("install SIGINT handler");
    tokio::select! {
        _ = term.recv() => tracing::info!("SIGTERM"),
        _ = int.recv() => tracing::info!("SIGINT"),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    goodbody_worker::flags::init_logging("info");
    let result = (|| -> anyhow::Result<ExitReason> {
        let mut config = WorkerConfig::new(args.coordinator.clone());
        config.token = read_token(args.token_file.as_deref())?;
        if let Some(ca) = &args.tls_ca {
            config.tls_ca = Some(std::fs::read(ca).map_err(|e| anyhow::anyhow!("--tls-ca {}: {e}", ca.display()))?);
        }
        if let Some(t) = args.threads {
            anyhow::ensure!(t >= 1 && t <= 4096, "--threads must be between 1 and 4096, got {t}");
            config.slots = t;
        }
        config.exit_when_idle = args.exit_when_idle;
        config.max_runtime = args.max_runtime;
        config.checkpoint_every = args.checkpoint_every;
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        rt.block_on(goodbody_worker::run(config, stop_signal()))
    })();
    match result {
        Ok(reason) => {
            tracing::info!(?reason, "worker exiting");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("worker: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
