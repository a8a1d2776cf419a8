//! `coordctl submit`: validate a campaign file here (so errors name the file, key and
//! line even offline), then submit its jobs; submitting twice adds nothing.

use anyhow::Context;
use clap::Args;

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;

use goodbody_coordinator::millis::Millis;

/// Arguments of `coordctl submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The campaign file.
    pub campaign: std::path::PathBuf,
    /// Where to submit.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Take the result of every job whose content key matches a result in this
    /// database instead of computing it (repeatable; also `[reuse] databases`; with
    /// `--db` only, before a coordinator serves the file).
    #[arg(long, value_name = "DB")]
    pub reuse: Vec<std::path::PathBuf>,
}

/// Runs `coordctl submit`.
pub async fn run(args: &SubmitArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.campaign)
        .with_context(|| format!("reading {}", args.campaign.display()))?;
    let name = args.campaign.display().to_string();
    let campaign = goodbody_common::campaign::parse(&text, &name)?;
    let reuse = crate::reuse::databases(&args.reuse, &args.campaign, &campaign.reuse);
    if !reuse.is_empty() && args.source.db.is_none() {
        anyhow::bail!("--reuse (or [reuse] databases) needs --db: results are taken into the database file before a coordinator serves it");
    }
    let mut src = Source::open_or_create(&args.source).await?;
    let s = src.submit(&text, &name).await?;
    if let Source::Local(store) = &src {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as i64);
        for r in crate::reuse::reuse(store.write()?, &reuse, Millis::new(now)).await? {
            out.note(format_args!(
                "reused {} results ({:.0} CPU-seconds) from {}",
                r.jobs, r.cpu_seconds, r.origin
            ))?;
        }
    }
    out.print(&s, |w, s| {
        writeln!(w, "campaign '{}' (id {})", s.name, s.campaign_id)?;
        for p in &s.phases {
            writeln!(
                w,
                "  {:<9} {:>8} jobs ({} new)",
                p.phase.name(),
                p.total,
                p.added
            )?;
        }
        Ok(())
    })
}
