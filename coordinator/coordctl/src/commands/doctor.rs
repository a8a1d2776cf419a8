//! `coordctl doctor --db FILE`: what a database file is and whether it is sound — its
//! kind (goodbody's, empty, another program's, a newer goodbody's), schema version,
//! SQLite's integrity check, job counts, and the counts that must agree (jobs done against
//! results, leased jobs against live leases). It opens the file read-only and changes
//! nothing; it exits non-zero when anything is wrong.

use std::io::Write;

use clap::Args;
use goodbody_coordinator::store::doctor::{diagnose, Diagnosis};

use crate::output::Output;

/// Arguments of `coordctl doctor`.
#[derive(Debug, Args)]
pub struct DoctorArgs {
    /// The database file.
    #[arg(long)]
    pub db: std::path::PathBuf,
}

fn print(out: &mut dyn Write, d: &Diagnosis) -> std::io::Result<()> {
    writeln!(out, "file            {} ({} bytes)", d.path, d.bytes)?;
    let kind = match d.kind.as_str() {
        "goodbody" => "a goodbody campaign database".to_string(),
        "empty" => {
            "an empty SQLite database (goodbody would make it a campaign database)".to_string()
        }
        "newer" => "a database of a newer goodbody".to_string(),
        _ => format!(
            "another program's SQLite database (tables: {})",
            d.tables.join(", ")
        ),
    };
    writeln!(out, "kind            {kind}")?;
    writeln!(
        out,
        "schema version  {} (this build knows up to {})",
        d.schema_version, d.known_version
    )?;
    writeln!(out, "integrity       {}", d.integrity)?;
    if !d.jobs.is_empty() || d.kind == "goodbody" {
        let jobs: Vec<String> = d.jobs.iter().map(|(s, n)| format!("{s} {n}")).collect();
        writeln!(
            out,
            "jobs            {}",
            if jobs.is_empty() {
                "none".into()
            } else {
                jobs.join("   ")
            }
        )?;
        writeln!(out, "results         {}", d.results)?;
    }
    for c in &d.checks {
        writeln!(
            out,
            "{:<52} {}",
            c.what,
            if c.violations == 0 {
                "none".to_string()
            } else {
                format!("{} (WRONG)", c.violations)
            }
        )?;
    }
    writeln!(
        out,
        "verdict         {}",
        if d.healthy { "healthy" } else { "NOT healthy" }
    )
}

/// Runs `coordctl doctor`.
pub async fn run(args: &DoctorArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let d = diagnose(&args.db)
        .await
        .map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?;
    out.print(&d, print)?;
    anyhow::ensure!(
        d.healthy,
        "{} is not healthy (see above)",
        args.db.display()
    );
    Ok(())
}
