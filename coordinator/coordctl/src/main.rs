//! `coordctl`: goodbody's control tool.

use std::process::ExitCode;

use clap::Parser;
use goodbody_coordctl::commands::{self, Cli};
use goodbody_coordctl::output::Output;

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = goodbody_process::logging::init_logging("warn") {
        eprintln!("coordctl: error: {e}");
        return ExitCode::from(2);
    }
    // `run` and `dashboard` serve connections (issue 28, finding 3).
    if let Err(e) = goodbody_coordinator::limits::raise_open_files() {
        tracing::warn!(error = %e, "cannot raise the open-files limit");
    }
    let mut stdout = std::io::stdout().lock();
    let mut out = Output::new(cli.output_mode(), &mut stdout);
    match commands::run(cli.command, &mut out) {
        Ok(commands::Exit::Success) => ExitCode::SUCCESS,
        Ok(commands::Exit::Interrupted) => ExitCode::from(130),
        Err(e) => {
            eprintln!("coordctl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
