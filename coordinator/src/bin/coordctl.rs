//! `coordctl`: goodbody's control tool.

use std::process::ExitCode;

use clap::Parser;
use goodbody_coordinator::cli::{Cli, Command};
use goodbody_coordinator::embedded::RunOutcome;
use goodbody_coordinator::{ctl, embedded, local};

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    goodbody_worker::flags::init_logging("warn");
    let mut out = std::io::stdout().lock();
    let result = match &cli.command {
        Command::Design(a) => local::design(a, &mut out),
        Command::Simulate(a) => local::simulate(a, &mut out),
        Command::Train(a) => local::train(a, &mut out),
        Command::Coopt(a) => local::coopt(a, &mut out),
        Command::VerifyKernel(a) => goodbody_coordinator::verify::run(a, &mut out),
        command => runtime().and_then(|rt| {
            rt.block_on(async {
                match command {
                    Command::Submit(a) => ctl::submit(a, &mut out).await,
                    Command::Status(a) => ctl::status(a, &mut out).await,
                    Command::Resubmit(a) => ctl::resubmit(a, &mut out).await,
                    Command::Cancel(a) => ctl::cancel(a, &mut out).await,
                    Command::Export(a) => ctl::export(a, &mut out).await,
                    Command::Workers(a) => ctl::workers(a, &mut out).await,
                    Command::Report(a) => ctl::report(a, &mut out).await,
                    Command::Backup(a) => ctl::backup(a, &mut out).await,
                    Command::Bench(a) => goodbody_coordinator::bench::run(a, &mut out).await,
                    Command::Run(a) => match embedded::run(a, &mut out).await? {
                        RunOutcome::Finished { .. } => Ok(()),
                        RunOutcome::Interrupted => std::process::exit(130),
                    },
                    _ => unreachable!("local commands are handled above"),
                }
            })
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coordctl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
