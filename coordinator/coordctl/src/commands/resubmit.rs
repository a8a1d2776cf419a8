//! `coordctl resubmit`: return jobs to pending — every failed job, the failed jobs whose
//! latest attempt ended for one reason, given ids, or a whole phase.

use clap::Args;
use goodbody_common::attempt::Reason;
use goodbody_common::job::Phase;
use goodbody_coordinator::convert;
use goodbody_coordinator::records::Selector;
use serde::Serialize;

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;

/// Arguments of `coordctl resubmit`.
#[derive(Debug, Args)]
pub struct ResubmitArgs {
    /// Where.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Every failed job.
    #[arg(long, conflicts_with_all = ["job", "phase", "reason"])]
    pub failed: bool,
    /// The failed jobs whose latest attempt ended for this reason (`oom` after raising
    /// `--mem`, say).
    #[arg(long, value_enum, conflicts_with_all = ["job", "phase"])]
    pub reason: Option<Reason>,
    /// These job ids.
    #[arg(long, num_args = 1.., conflicts_with = "phase")]
    pub job: Vec<u64>,
    /// Every job of this phase.
    #[arg(long, value_enum)]
    pub phase: Option<Phase>,
    /// Only list the jobs that would be resubmitted.
    #[arg(long)]
    pub dry_run: bool,
}

/// Exactly one of `--failed`, `--reason R`, `--job ID...`, `--phase P`.
pub fn selector(
    failed: bool,
    reason: Option<Reason>,
    jobs: &[u64],
    phase: Option<Phase>,
) -> anyhow::Result<Selector> {
    match (failed, reason, jobs.is_empty(), phase) {
        (true, None, true, None) => Ok(Selector::Failed),
        (false, Some(r), true, None) => Ok(Selector::Reason(r)),
        (false, None, false, None) => Ok(Selector::Jobs(
            jobs.iter()
                .map(|&j| convert::id(j))
                .collect::<Result<_, _>>()?,
        )),
        (false, None, true, Some(p)) => Ok(Selector::Phase(p)),
        _ => anyhow::bail!("choose exactly one of --failed, --reason R, --job ID..., --phase P"),
    }
}

/// What `coordctl resubmit` prints.
#[derive(Debug, Serialize)]
pub struct Resubmitted {
    /// The jobs returned to pending (or that would be).
    pub job_ids: Vec<goodbody_coordinator::ids::JobId>,
    /// Whether nothing was changed.
    pub dry_run: bool,
}

/// Runs `coordctl resubmit`.
pub async fn run(args: &ResubmitArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let sel = selector(args.failed, args.reason, &args.job, args.phase)?;
    let mut src = Source::open(&args.source).await?;
    let job_ids = src.resubmit(sel, args.dry_run).await?;
    out.print(
        &Resubmitted {
            job_ids,
            dry_run: args.dry_run,
        },
        |w, r| {
            let verb = if r.dry_run {
                "would resubmit"
            } else {
                "resubmitted"
            };
            let ids = if r.job_ids.is_empty() {
                String::new()
            } else {
                format!(": {:?}", r.job_ids)
            };
            writeln!(w, "{verb} {} jobs{ids}", r.job_ids.len())
        },
    )
}
