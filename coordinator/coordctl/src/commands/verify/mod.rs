//! `coordctl verify DIR`: one command that says whether a results folder is what it
//! claims, in three independent checks, each of which would catch a tampered file on
//! its own:
//!
//! 1. the `MANIFEST` (`crate::manifest`): every file there, unchanged, and nothing else;
//! 2. the report rebuilt (`rebuild`): `report.json`, `report.md` and every figure
//!    written again from the folder's own tables — the sources its provenance names —
//!    and compared number for number and byte for byte; every other table in the
//!    folder compared row for row with the same table made from those sources;
//! 3. jobs recomputed (`recompute`): a sample (every phase and method present, or
//!    `--sample N`, or `--all`) run again on this machine from the folder's campaign
//!    files and compared with the stored results bit for bit.
//!
//! It prints a verdict per check and fails naming the first file, row or job that
//! disagrees.

mod rebuild;
mod recompute;

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use crate::output::Output;

/// Arguments of `coordctl verify`.
#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// The results folder (report.json, figures/, its tables, campaigns/, MANIFEST).
    pub dir: PathBuf,
    /// Recompute this many jobs, spread over the phases and methods present (default:
    /// two of each).
    #[arg(long, conflicts_with = "all")]
    pub sample: Option<usize>,
    /// Recompute every job.
    #[arg(long)]
    pub all: bool,
    /// The seed that picks the sample (default: from the clock; printed either way).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Threads for the recomputation (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// One check's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// What was checked, as the verdict table names it.
    pub check: String,
    /// Whether it passed.
    pub pass: bool,
    /// What was checked, or the first disagreement.
    pub detail: String,
}

/// What `coordctl verify` prints.
#[derive(Debug, Serialize)]
pub struct Verification {
    /// The folder.
    pub dir: PathBuf,
    /// The sample's seed.
    pub seed: u64,
    /// Every check, in order.
    pub verdicts: Vec<Verdict>,
}

fn verdict(check: &str, r: anyhow::Result<String>) -> Verdict {
    match r {
        Ok(detail) => Verdict {
            check: check.into(),
            pass: true,
            detail,
        },
        Err(e) => Verdict {
            check: check.into(),
            pass: false,
            detail: format!("{e:#}"),
        },
    }
}

/// Runs `coordctl verify`.
pub async fn run(args: &VerifyArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    anyhow::ensure!(args.dir.is_dir(), "{} is not a folder", args.dir.display());
    let seed = args.seed.unwrap_or_else(|| {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64)
    });
    out.note(format_args!(
        "verifying {} (sample seed {seed})",
        args.dir.display()
    ))?;
    let mut verdicts = vec![verdict(
        "manifest",
        crate::manifest::check(&args.dir).map(|n| format!("{n} files, each with its SHA-256")),
    )];
    let rebuilt = rebuild::rebuild(&args.dir).await;
    let (records, partial) = match rebuilt {
        Ok(r) => {
            verdicts.push(verdict("report", Ok(r.report)));
            verdicts.push(verdict("tables", r.tables));
            (Some(r.records), r.partial)
        }
        Err(e) => {
            verdicts.push(verdict("report", Err(e)));
            (None, Default::default())
        }
    };
    verdicts.push(verdict(
        "recomputed",
        match records {
            Some(records) => {
                let pick = match (args.all, args.sample) {
                    (true, _) => recompute::Pick::All,
                    (false, Some(n)) => recompute::Pick::Total(n),
                    (false, None) => recompute::Pick::PerGroup(2),
                };
                recompute::recompute(&args.dir, records, partial, pick, seed, args.threads).await
            }
            None => Err(anyhow::anyhow!(
                "not run: the report's sources could not be read"
            )),
        },
    ));
    let v = Verification {
        dir: args.dir.clone(),
        seed,
        verdicts,
    };
    out.print(&v, |w, v| {
        writeln!(w, "| check | verdict | detail |\n|---|---|---|")?;
        for c in &v.verdicts {
            let verdict = if c.pass { "pass" } else { "FAIL" };
            writeln!(w, "| {} | {verdict} | {} |", c.check, c.detail)?;
        }
        Ok(())
    })?;
    if let Some(first) = v.verdicts.iter().find(|c| !c.pass) {
        anyhow::bail!("{}: {} ({})", args.dir.display(), first.detail, first.check);
    }
    Ok(())
}
