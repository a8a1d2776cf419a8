//! The subcommands of `coordctl`, one file each with its arguments next to its handler
//! (HyperQueue's `client/commands/`). Local science runs on this thread; campaign
//! commands run on a small Tokio runtime made here, once.

use clap::{Parser, Subcommand};

use crate::output::{Output, OutputMode};

pub mod alloc;
pub mod backup;
pub mod bench;
pub mod cancel;
pub mod compare_reference;
pub mod coopt;
pub mod dashboard;
pub mod design;
pub mod doctor;
pub mod export;
pub mod jobs;
pub mod manifest;
pub mod report;
pub mod resubmit;
pub mod run;
pub mod simulate;
pub mod status;
pub mod submit;
pub mod train;
pub mod verify;
pub mod verify_kernel;
pub mod why;
pub mod workers;

/// goodbody's control tool: run science locally, drive and inspect campaigns.
#[derive(Debug, Parser)]
#[command(name = "coordctl", version, about)]
pub struct Cli {
    /// How to print results.
    #[arg(long, global = true, value_enum, default_value = "text")]
    pub output: OutputMode,
    /// Print machine-readable JSON (the same as `--output json`).
    #[arg(long, global = true)]
    pub json: bool,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

impl Cli {
    /// The output mode the flags ask for.
    pub fn output_mode(&self) -> OutputMode {
        if self.json {
            OutputMode::Json
        } else {
            self.output
        }
    }
}

/// The subcommands of `coordctl`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Sweep every policy of one design: its g counts, M_L and M_CI.
    Design(design::DesignArgs),
    /// Simulate one policy of one design in the four environments.
    Simulate(simulate::SimulateArgs),
    /// Train a policy for one fixed design with one optimizer and seed (one training job).
    Train(train::TrainArgs),
    /// Co-optimize body and policy with Borg MOEA (one co-optimization job).
    Coopt(coopt::CooptArgs),
    /// Validate a campaign file and submit its jobs (submitting twice adds nothing).
    Submit(submit::SubmitArgs),
    /// Job counts per phase, workers, throughput, CPU time and ETA.
    Status(status::StatusArgs),
    /// Return jobs to pending (failed ones, those failed for a reason, given ids, or a
    /// whole phase).
    Resubmit(resubmit::ResubmitArgs),
    /// One job's whole attempt history (`jobs show ID`).
    Jobs(jobs::JobsArgs),
    /// Cancel jobs that have not finished.
    Cancel(cancel::CancelArgs),
    /// Write one phase's results as CSV, JSON or Parquet.
    Export(export::ExportArgs),
    /// List registered workers.
    Workers(workers::WorkersArgs),
    /// Submit and size SLURM worker arrays for a running coordinator until its campaign
    /// is done (auto-allocation).
    Alloc(alloc::AllocArgs),
    /// Run a whole campaign on this machine: embedded coordinator and local workers.
    Run(run::RunArgs),
    /// Write the report (report.md, report.json, figures) of a campaign's results.
    Report(report::ReportArgs),
    /// Say what a database file is and whether it is sound (read-only).
    Doctor(doctor::DoctorArgs),
    /// Serve the web dashboard of a campaign database (read-only, until Ctrl-C).
    Dashboard(dashboard::DashboardArgs),
    /// Write a consistent snapshot of a campaign database (safe while the coordinator runs).
    Backup(backup::BackupArgs),
    /// Load-test the coordinator with noop jobs through real gRPC and a real SQLite file.
    Bench(bench::BenchArgs),
    /// Compare the fast kernel's sweeps with the scalar reference's on sampled designs.
    VerifyKernel(verify_kernel::VerifyKernelArgs),
    /// Compare a campaign's results with the reference repository's published outputs.
    CompareReference(compare_reference::CompareReferenceArgs),
    /// Write a results folder's MANIFEST (the SHA-256 of every file in it).
    Manifest(manifest::ManifestArgs),
    /// Check a results folder: its manifest, its report rebuilt from its tables number
    /// for number, and a sample of its jobs recomputed bit for bit.
    Verify(verify::VerifyArgs),
    /// Why a job's result would or would not be reused from another database.
    Why(why::WhyArgs),
}

/// How a command ended when it did not fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// Done.
    Success,
    /// Interrupted by Ctrl-C (exit code 130); running it again resumes.
    Interrupted,
}

/// The small runtime campaign commands run on (two threads: the work is the
/// coordinator's or the workers', not this client's).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// Runs one subcommand.
pub fn run(command: Command, out: &mut Output) -> anyhow::Result<Exit> {
    let done = |r: anyhow::Result<()>| r.map(|()| Exit::Success);
    match command {
        Command::Design(a) => done(design::run(&a, out)),
        Command::Simulate(a) => done(simulate::run(&a, out)),
        Command::Train(a) => done(train::run(&a, out)),
        Command::Coopt(a) => done(coopt::run(&a, out)),
        Command::VerifyKernel(a) => done(verify_kernel::run(&a, out)),
        Command::Manifest(a) => done(manifest::run(&a, out)),
        command => runtime()?.block_on(async {
            match command {
                Command::Submit(a) => done(submit::run(&a, out).await),
                Command::Status(a) => done(status::run(&a, out).await),
                Command::Resubmit(a) => done(resubmit::run(&a, out).await),
                Command::Jobs(a) => done(jobs::run(&a, out).await),
                Command::Cancel(a) => done(cancel::run(&a, out).await),
                Command::Export(a) => done(export::run(&a, out).await),
                Command::Workers(a) => done(workers::run(&a, out).await),
                Command::Report(a) => done(report::run(&a, out).await),
                Command::CompareReference(a) => done(compare_reference::run(&a, out).await),
                Command::Backup(a) => done(backup::run(&a, out).await),
                Command::Doctor(a) => done(doctor::run(&a, out).await),
                Command::Dashboard(a) => done(dashboard::run(&a, out).await),
                Command::Bench(a) => done(bench::run(&a, out).await),
                Command::Verify(a) => done(verify::run(&a, out).await),
                Command::Why(a) => done(why::run(&a, out).await),
                Command::Run(a) => run::run(&a, out).await,
                Command::Alloc(a) => Ok(if alloc::run(&a, out).await? {
                    Exit::Interrupted
                } else {
                    Exit::Success
                }),
                Command::Design(_)
                | Command::Simulate(_)
                | Command::Train(_)
                | Command::Coopt(_)
                | Command::VerifyKernel(_)
                | Command::Manifest(_) => {
                    unreachable!("local commands are handled above")
                }
            }
        }),
    }
}
