//! `coordctl submit`: validate a campaign file here (so errors name the file, key and
//! line even offline), then submit its jobs; submitting twice adds nothing.

use anyhow::Context;
use clap::Args;

use crate::args::SourceArgs;
use crate::output::Output;
use crate::source::Source;

/// Arguments of `coordctl submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The campaign file.
    pub campaign: std::path::PathBuf,
    /// Where to submit.
    #[command(flatten)]
    pub source: SourceArgs,
}

/// Runs `coordctl submit`.
pub async fn run(args: &SubmitArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.campaign)
        .with_context(|| format!("reading {}", args.campaign.display()))?;
    let name = args.campaign.display().to_string();
    goodbody_common::campaign::parse(&text, &name)?;
    let mut src = Source::open_or_create(&args.source).await?;
    let s = src.submit(&text, &name).await?;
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
