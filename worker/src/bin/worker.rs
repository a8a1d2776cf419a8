//! `worker`: pulls leases from a goodbody coordinator and runs their jobs.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use goodbody_common::kernel::choice::SHAPES;
use goodbody_common::kernel::Isa;
use goodbody_common::names::Named;
use goodbody_process::flags::{parse_duration, ConnArgs};
use goodbody_process::logging::init_logging;
use goodbody_process::signals::stop_signal;
use goodbody_worker::{calibration, ExitReason, WorkerConfig};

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
    /// Jobs each thread holds at once (1–256): a thread's training runs of one body
    /// have their candidates scored together, sharing the kernel's lane groups. The
    /// results are the same bits; only the time differs (BENCHMARKS.md, "Cohorts").
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    cohort: u32,
    /// Exit once the coordinator has no pending or leased jobs left.
    #[arg(long)]
    exit_when_idle: bool,
    /// Stop (checkpoint, release, exit 0) after this long, e.g. 90s, 45m, 12h.
    #[arg(long, value_parser = parse_duration)]
    max_runtime: Option<Duration>,
    /// Checkpoint running jobs this often, e.g. 60s.
    #[arg(long, value_parser = parse_duration, default_value = "60s")]
    checkpoint_every: Duration,
    /// Run every kernel batch on this instruction set's build (`avx512`, `avx2`,
    /// `baseline`). Default: each batch shape on the build measured fastest at start
    /// (about a second). Every build gives the same bits.
    #[arg(long, value_parser = parse_isa)]
    isa: Option<Isa>,
}

/// An instruction set this CPU can run, by name.
fn parse_isa(name: &str) -> Result<Isa, String> {
    let isa = Isa::parse(name).map_err(|e| e.to_string())?;
    if !isa.available() {
        return Err(format!(
            "this CPU cannot run the {} build (it has {})",
            isa.name(),
            Isa::detect().name()
        ));
    }
    Ok(isa)
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Err(e) = init_logging("info") {
        eprintln!("worker: error: {e}");
        return ExitCode::from(2);
    }
    let result = (|| -> anyhow::Result<ExitReason> {
        let file = args.conn.url_file();
        let url = match &file {
            Some(f) => f.display().to_string(),
            None => args.conn.url().ok_or_else(|| {
                anyhow::anyhow!("name the coordinator with --coordinator URL (or GOODBODY_COORDINATOR) or --coordinator-file FILE")
            })?,
        };
        let mut config = WorkerConfig::new(url);
        config.coordinator_file = file;
        config.token = args.conn.token()?;
        config.tls_ca = args.conn.tls_ca_pem()?;
        if let Some(t) = args.threads {
            anyhow::ensure!(
                (1..=4096).contains(&t),
                "--threads must be between 1 and 4096, got {t}"
            );
            config.threads = t;
        }
        config.cohort = args.cohort as usize;
        config.exit_when_idle = args.exit_when_idle;
        config.max_runtime = args.max_runtime;
        config.checkpoint_every = args.checkpoint_every;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        let isa = args.isa;
        rt.block_on(async move {
            let stop = stop_signal();
            tokio::pin!(stop);
            // The stop signal's handlers first, then the calibration (about a second):
            // a SIGTERM during it (a preemption at start) ends the worker at once, exit 0,
            // with nothing yet to hand back.
            tokio::select! {
                biased;
                () = &mut stop => return Ok(ExitReason::Stopped),
                () = std::future::ready(()) => {}
            }
            let calibrating = tokio::task::spawn_blocking(move || {
                calibration::install(isa, &SHAPES, calibration::BUDGET)
            });
            let choice = tokio::select! {
                c = calibrating => c?,
                () = &mut stop => return Ok(ExitReason::Stopped),
            };
            config.isa = choice.summary();
            log_choice(choice);
            goodbody_worker::run(config, stop).await
        })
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

/// The kernel's builds this worker runs, in its log.
fn log_choice(choice: &goodbody_common::kernel::choice::Choice) {
    for t in choice.chosen() {
        tracing::info!(
            trajectories = t.trajectories,
            isa = t.isa.name(),
            lanes = t.lanes,
            ns_per_lane_step = format!("{:.2}", t.ns_per_lane_step),
            "kernel build chosen by measurement"
        );
    }
    if let Some(isa) = choice.forced {
        tracing::info!(isa = isa.name(), "kernel build forced by --isa");
    }
}
