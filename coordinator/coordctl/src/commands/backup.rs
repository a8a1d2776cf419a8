//! `coordctl backup`: `VACUUM INTO` a new file, then check the copy's integrity (safe
//! while the coordinator runs).

use clap::Args;
use goodbody_coordinator::store::Store;
use serde::Serialize;

use crate::output::Output;

/// Arguments of `coordctl backup`.
#[derive(Debug, Args)]
pub struct BackupArgs {
    /// The campaign database.
    #[arg(long)]
    pub db: std::path::PathBuf,
    /// The snapshot file to create (must not exist).
    #[arg(long)]
    pub out: std::path::PathBuf,
}

/// What `coordctl backup` prints.
#[derive(Debug, Serialize)]
pub struct BackedUp {
    /// The snapshot written.
    pub backup: std::path::PathBuf,
    /// SQLite's integrity check of the snapshot ("ok").
    pub integrity: String,
}

/// Runs `coordctl backup`.
pub async fn run(args: &BackupArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let store = Store::open_existing(&args.db)
        .await
        .map_err(|e| anyhow::anyhow!("--db {}: {e}", args.db.display()))?;
    store
        .backup(&args.out)
        .await
        .map_err(|e| anyhow::anyhow!("--out {}: {e}", args.out.display()))?;
    store.close().await;
    let copy = Store::open_existing(&args.out).await?;
    let integrity = copy.integrity_check().await?;
    copy.close().await;
    anyhow::ensure!(
        integrity == "ok",
        "the snapshot failed its integrity check: {integrity}"
    );
    out.print(
        &BackedUp {
            backup: args.out.clone(),
            integrity,
        },
        |w, b| writeln!(w, "backup: {} (integrity ok)", b.backup.display()),
    )
}
