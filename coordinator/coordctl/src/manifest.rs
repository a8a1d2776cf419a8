//! A results folder's `MANIFEST`: the SHA-256 of every file in the folder, one line
//! each, `HASH  PATH` sorted by path — the format `sha256sum` writes, so that
//! `sha256sum -c MANIFEST` checks it too, without goodbody. `coordctl manifest DIR`
//! writes it and `coordctl verify DIR` checks it: every file listed is there with its
//! hash, and every file there is listed (a figure left over from an earlier report is
//! as wrong as a changed one).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use goodbody_coordinator::digest::sha256_hex;

/// The manifest's file name.
pub const NAME: &str = "MANIFEST";

/// Every file below `dir` but the manifest, as `/`-separated paths relative to it,
/// sorted.
pub fn files(dir: &Path) -> anyhow::Result<Vec<String>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> anyhow::Result<()> {
        for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
            let entry = entry?;
            let path = entry.path();
            let kind = entry.file_type()?;
            if kind.is_dir() {
                walk(root, &path, out)?;
            } else {
                let rel: Vec<String> = path
                    .strip_prefix(root)?
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                out.push(rel.join("/"));
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out)?;
    out.retain(|p| p != NAME);
    out.sort();
    Ok(out)
}

fn hash(dir: &Path, rel: &str) -> anyhow::Result<String> {
    let path: PathBuf = dir.join(rel);
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(sha256_hex(&bytes))
}

/// Writes `dir/MANIFEST`; returns how many files it lists.
pub fn write(dir: &Path) -> anyhow::Result<usize> {
    let files = files(dir)?;
    let mut text = String::new();
    for f in &files {
        text.push_str(&hash(dir, f)?);
        text.push_str("  ");
        text.push_str(f);
        text.push('\n');
    }
    let path = dir.join(NAME);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(files.len())
}

/// The entries of a manifest's text, in order; a malformed line is an error naming it.
pub fn parse(text: &str) -> anyhow::Result<Vec<(String, String)>> {
    let mut entries = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Some((h, path)) = line.split_once("  ") else {
            bail!("{NAME} line {}: not `SHA256  PATH`", i + 1);
        };
        if h.len() != 64 || !h.bytes().all(|b| b.is_ascii_hexdigit()) {
            bail!("{NAME} line {}: {h:?} is not a SHA-256 in hex", i + 1);
        }
        if path.is_empty() || path.starts_with('/') || path.split('/').any(|c| c == "..") {
            bail!(
                "{NAME} line {}: {path:?} is not a path inside the folder",
                i + 1
            );
        }
        entries.push((h.to_ascii_lowercase(), path.to_string()));
    }
    Ok(entries)
}

/// Checks `dir` against its manifest: `Ok(files checked)`, or an error naming the first
/// file that is missing, changed or not listed.
pub fn check(dir: &Path) -> anyhow::Result<usize> {
    let path = dir.join(NAME);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} has no {NAME} (write one with coordctl manifest)",
            dir.display()
        )
    })?;
    let entries = parse(&text)?;
    let present = files(dir)?;
    for (line, (want, rel)) in entries.iter().enumerate() {
        if !present.iter().any(|p| p == rel) {
            bail!("{rel}: listed in {NAME} (line {}) but missing", line + 1);
        }
        let got = hash(dir, rel)?;
        if &got != want {
            bail!(
                "{rel}: its SHA-256 is {got}, {NAME} line {} says {want}: the file was changed",
                line + 1
            );
        }
    }
    if let Some(extra) = present
        .iter()
        .find(|p| !entries.iter().any(|(_, e)| e == *p))
    {
        bail!("{extra}: in the folder but not in its {NAME}");
    }
    Ok(entries.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_lines_are_named() {
        let h = "a".repeat(64);
        assert!(parse(&format!("{h}  report.json\n")).is_ok());
        let e = parse(&format!("{h}  ok\nxyz  b\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2"), "{e}");
        let e = parse(&format!("{h}  ../etc/passwd\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a path inside"), "{e}");
        let e = parse(&format!("{h} one-space\n")).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }
}
