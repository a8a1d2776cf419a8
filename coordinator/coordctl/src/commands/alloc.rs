//! `coordctl alloc`: submit and size the SLURM worker arrays of a running coordinator
//! until its campaign is done (the loop is `allocation/`; this file holds its flags).
//!
//! Run it where `sbatch` works (a login node), against the coordinator the workers will
//! reach: `GOODBODY_COORDINATOR` (or `--coordinator`) and the token as for every command.
//! The workers get the same URL and token file (`--export=ALL,GOODBODY_COORDINATOR=...`),
//! and everything else of this environment, `GOODBODY_WORKER` included.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use goodbody_process::flags::{parse_duration, ConnArgs};

use crate::allocation::plan::Limits;
use crate::allocation::slurm::Submission;
use crate::allocation::{self, Config, Summary};
use crate::output::Output;
use crate::source::Source;

/// The shortest tick allowed: SLURM's controller is shared by everyone on the cluster.
pub const MIN_INTERVAL: Duration = Duration::from_secs(1);

/// Arguments of `coordctl alloc`.
#[derive(Debug, Args)]
pub struct AllocArgs {
    /// Connection to the running coordinator (its URL is also the workers').
    #[command(flatten)]
    pub conn: ConnArgs,
    /// SLURM partition to submit to (default: the cluster's default).
    #[arg(long)]
    pub partition: Option<String>,
    /// SLURM account to charge.
    #[arg(long)]
    pub account: Option<String>,
    /// Time limit of each worker, in SLURM's form (minutes, MM:SS, HH:MM:SS, D-HH[:MM[:SS]])
    /// (default: the script's, 4 hours).
    #[arg(long, value_parser = parse_slurm_time)]
    pub time: Option<String>,
    /// CPUs per worker; each worker runs this many jobs at once.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub cpus_per_task: u32,
    /// Most workers (array tasks) queued or running at once.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub max_workers: u32,
    /// Most worker arrays in SLURM's queue at once.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub max_arrays: u32,
    /// Most tasks in one array.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub array_size: u32,
    /// The worker batch script.
    #[arg(long, default_value = "deploy/slurm/workers.sbatch")]
    pub script: PathBuf,
    /// How often to look at the backlog and SLURM's queue (at least 1 s). Each tick runs
    /// at most one squeue, one sbatch and one scancel.
    #[arg(long, default_value = "30s", value_parser = parse_duration)]
    pub poll_interval: Duration,
    /// Exit once the campaign is done (nothing pending or leased), after cancelling any
    /// queued worker; otherwise keep allocating for campaigns submitted later, until
    /// Ctrl-C or SIGTERM.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Take over from another `coordctl alloc` that still looks alive.
    #[arg(long)]
    pub take_over: bool,
    /// A further sbatch argument (repeat for more), e.g. `--sbatch-arg=--mem=2G`.
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
}

/// SLURM's time-limit forms: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`.
fn parse_slurm_time(s: &str) -> Result<String, String> {
    let bad =
        || format!("{s:?} is not a SLURM time limit (minutes, MM:SS, HH:MM:SS or D-HH[:MM[:SS]])");
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, s),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let numeric = |p: &str| !p.is_empty() && p.len() <= 6 && p.bytes().all(|b| b.is_ascii_digit());
    if days.is_some_and(|d| !numeric(d)) || parts.len() > 3 || !parts.iter().all(|p| numeric(p)) {
        return Err(bad());
    }
    if days.is_none() && parts.len() == 1 && parts[0].parse::<u64>().map_err(|_| bad())? == 0 {
        return Err("a time limit of 0 minutes lets no worker run".into());
    }
    Ok(s.to_string())
}

fn no_comma(what: &str, v: &str) -> anyhow::Result<()> {
    anyhow::ensure!(
        !v.contains(','),
        "{what} {v:?} contains a comma, which sbatch's --export cannot pass"
    );
    Ok(())
}

impl AllocArgs {
    fn config(&self) -> anyhow::Result<Config> {
        anyhow::ensure!(
            self.poll_interval >= MIN_INTERVAL,
            "--poll-interval must be at least {} s (SLURM's controller is shared)",
            MIN_INTERVAL.as_secs()
        );
        anyhow::ensure!(
            self.script.is_file(),
            "--script {}: no such file",
            self.script.display()
        );
        let script = std::fs::canonicalize(&self.script)
            .map_err(|e| anyhow::anyhow!("--script {}: {e}", self.script.display()))?;
        let absolute = |p: &std::path::Path, flag: &str| -> anyhow::Result<String> {
            let p = std::fs::canonicalize(p)
                .map_err(|e| anyhow::anyhow!("{flag} {}: {e}", p.display()))?;
            let s = p.display().to_string();
            no_comma(flag, &s)?;
            Ok(s)
        };
        // The workers follow the coordinator's file when this process does, so that a
        // coordinator restarted on another node keeps its arrays.
        let mut export = match (self.conn.url(), self.conn.url_file()) {
            (Some(url), _) => {
                no_comma("the coordinator URL", &url)?;
                vec![("GOODBODY_COORDINATOR".to_string(), url)]
            }
            (None, Some(file)) => vec![(
                "GOODBODY_COORDINATOR_FILE".to_string(),
                absolute(&file, "--coordinator-file")?,
            )],
            (None, None) => anyhow::bail!(
                "name the coordinator with --coordinator URL (or GOODBODY_COORDINATOR) or \
                 --coordinator-file FILE"
            ),
        };
        if let Some(t) = &self.conn.token_file {
            export.push(("GOODBODY_TOKEN_FILE".into(), absolute(t, "--token-file")?));
        }
        if let Some(ca) = &self.conn.tls_ca {
            export.push(("GOODBODY_TLS_CA".into(), absolute(ca, "--tls-ca")?));
        }
        for (flag, v) in [
            ("--partition", &self.partition),
            ("--account", &self.account),
        ] {
            if let Some(v) = v {
                anyhow::ensure!(
                    !v.is_empty() && !v.contains(char::is_whitespace),
                    "{flag} {v:?} is not a SLURM name"
                );
            }
        }
        let host = goodbody_proto::provenance::host_name();
        Ok(Config {
            limits: Limits {
                max_workers: self.max_workers,
                max_arrays: self.max_arrays,
                array_size: self.array_size,
                cpus_per_task: self.cpus_per_task,
            },
            submission: Submission {
                script,
                partition: self.partition.clone(),
                account: self.account.clone(),
                time: self.time.clone(),
                cpus_per_task: self.cpus_per_task,
                export,
                extra: self.sbatch_args.clone(),
            },
            interval: self.poll_interval,
            exit_when_done: self.exit_when_done,
            take_over: self.take_over,
            holder: format!("{host}:{}", std::process::id()),
        })
    }
}

fn print_summary(out: &mut dyn Write, s: &Summary) -> std::io::Result<()> {
    writeln!(
        out,
        "allocator {}: adopted {} arrays, submitted {} ({} workers), cancelled {} queued tasks",
        s.ended, s.adopted, s.submitted, s.submitted_tasks, s.cancelled_tasks
    )?;
    writeln!(out, "allocations that produced no worker: {}", s.failed)?;
    if let Some(f) = &s.last_failure {
        writeln!(out, "  latest: {f}")?;
    }
    writeln!(
        out,
        "SLURM calls: sbatch {}   squeue {}   scancel {}   (ticks retried: {})",
        s.calls.sbatch, s.calls.squeue, s.calls.scancel, s.retries
    )
}

/// Runs `coordctl alloc`; `Ok(true)` when interrupted.
pub async fn run(args: &AllocArgs, out: &mut Output<'_>) -> anyhow::Result<bool> {
    let cfg = args.config()?;
    let mut source = Source::connect(&args.conn)?;
    let summary = allocation::run(
        &mut source,
        &cfg,
        goodbody_process::signals::stop_signal(),
        out,
    )
    .await?;
    out.print(&summary, print_summary)?;
    Ok(summary.ended == "interrupted")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_time_limits_are_checked() {
        for ok in ["30", "10:00", "04:00:00", "2-0", "1-12:00", "1-00:00:00"] {
            assert_eq!(parse_slurm_time(ok).as_deref(), Ok(ok));
        }
        for bad in ["", "0", "1h", "1:2:3:4", "a-1", "-5", "10:", "1--2"] {
            assert!(parse_slurm_time(bad).is_err(), "{bad}");
        }
    }
}
