//! `coordctl manifest DIR`: writes the folder's RO-Crate (`ro-crate-metadata.json`) and
//! its `MANIFEST` (the SHA-256 of every file in it) for `coordctl verify` and
//! `sha256sum -c` to check.

use clap::Args;
use serde::Serialize;

use crate::output::Output;

/// Arguments of `coordctl manifest`.
#[derive(Debug, Args)]
pub struct ManifestArgs {
    /// The results folder.
    pub dir: std::path::PathBuf,
}

/// What `coordctl manifest` prints.
#[derive(Debug, Serialize)]
pub struct Written {
    /// The manifest written.
    pub manifest: std::path::PathBuf,
    /// How many files it lists.
    pub files: usize,
}

/// Runs `coordctl manifest`.
pub fn run(args: &ManifestArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    // The crate first: the manifest lists it, and it lists every other file.
    crate::ro_crate::write(&args.dir)?;
    let files = crate::manifest::write(&args.dir)?;
    let w = Written {
        manifest: args.dir.join(crate::manifest::NAME),
        files,
    };
    out.print(&w, |o, w| {
        writeln!(o, "{}: {} files", w.manifest.display(), w.files)
    })
}
