//! Writing the replica's folder (and the published URL file) only in the ways network filesystems (NFS, Lustre, GPFS)
//! handle safely: a whole file written beside its final name, fsynced, then renamed
//! over it, and the folder fsynced so that the rename itself is durable. No locks of
//! the filesystem's, no memory maps, no SQLite on the shared folder.

use std::io::Write;
use std::path::Path;

/// Fsyncs a folder, making the names created, renamed or removed in it durable.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Writes `bytes` to `dir/name` whole: beside it first, then renamed over it.
pub fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, dir.join(name))?;
    sync_dir(dir)
}

/// Writes `bytes` to the file `path` whole, as [`write_atomic`] writes into a folder
/// (`coordinator --publish-url`'s URL file).
pub fn write_whole(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"))?;
    write_atomic(dir, &name.to_string_lossy(), bytes.as_ref())
}

/// Copies the file `from` to `dir/name` whole (as [`write_atomic`]), streaming it.
pub fn copy_atomic(from: &Path, dir: &Path, name: &str) -> std::io::Result<u64> {
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let mut src = std::fs::File::open(from)?;
    let mut f = std::fs::File::create(&tmp)?;
    let n = std::io::copy(&mut src, &mut f)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, dir.join(name))?;
    sync_dir(dir)?;
    Ok(n)
}

/// The first half of [`write_atomic`] only: the bytes beside `dir/name`, fsynced, never
/// renamed in (what a crash inside a write leaves; for the fault tests' stall).
pub fn write_atomic_unfinished(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()
}
