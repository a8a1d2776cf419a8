//! `worker`: pulls leases from a goodbody coordinator and runs their jobs.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use goodbody_process::flags::{parse_duration, ConnArgs};
use goodbody_process::logging::init_logging;
use goodbody_process::signals::stop_signal;
use goodbody_worker::{ExitReason, WorkerConfig};

/// A stateless goodbody worker.
#[derive(Debug, Parser)]
#[command(name = "worker", version, about)]
struct Args {
    /// How to reach the coordinator.
    #[command(flatten)]
    conn: ConnArgs,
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

fn main() -> ExitCode {
    let args = Args::parse();
    if let Err(e) = init_logging("info") {
        eprintln!("worker: error: {e}");
        return ExitCode::from(2);
    }
    let result = (|| -> anyhow::Result<ExitReason> {
        let url = args.conn.url().ok_or_else(|| {
            anyhow::anyhow!("name the coordinator with --coordinator URL (or GOODBODY_COORDINATOR)")
        })?;
        let mut config = WorkerConfig::new(url);
        config.token = args.conn.token()?;
        config.tls_ca = args.conn.tls_ca_pem()?;
        if let Some(t) = args.threads {
            anyhow::ensure!(
                (1..=4096).contains(&t),
                "--threads must be between 1 and 4096, got {t}"
            );
            config.threads = t;
        }
        config.exit_when_idle = args.exit_when_idle;
        config.max_runtime = args.max_runtime;
        config.checkpoint_every = args.checkpoint_every;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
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
