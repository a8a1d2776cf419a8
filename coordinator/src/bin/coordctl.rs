//! `coordctl`: goodbody's control tool.

use std::process::ExitCode;

use clap::Parser;
use goodbody_coordinator::cli::{Cli, Command};
use goodbody_coordinator::local;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut out = std::io::stdout().lock();
    let result = match &cli.command {
        Command::Design(a) => local::design(a, &mut out),
        Command::Simulate(a) => local::simulate(a, &mut out),
        Command::Train(a) => local::train(a, &mut out),
        Command::Coopt(a) => local::coopt(a, &mut out),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coordctl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
