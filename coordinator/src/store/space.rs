//! Room on the disk under the database, watched so that a filling disk refuses new work
//! with a clear error instead of reaching SQLite as "database or disk is full".
//!
//! Why: a write-ahead log that cannot grow, and a checkpoint that cannot extend the
//! database file, leave SQLite at its least tested edge (a run on a full tmpfs saw
//! committed transactions disappear). So below `min_free` bytes of free space the store
//! refuses what adds data — new campaigns, new leases, results, checkpoints — with
//! [`CoordError::DiskFull`] (gRPC `RESOURCE_EXHAUSTED`, which workers retry while keeping
//! their results), and keeps serving what keeps the campaign alive and is small:
//! heartbeats, failures, releases, the reaper, every read. The free space is measured
//! (`statvfs`) by the WAL task a few times a second, so the check on the request path is
//! one atomic load.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::error::{CoordError, CoordResult};

/// The default floor: 64 MiB.
pub const DEFAULT_MIN_FREE: u64 = 64 << 20;

/// Free space under the database and the floor below which writes that add data stop.
#[derive(Debug)]
pub struct Space {
    dir: PathBuf,
    free: AtomicU64,
    min_free: AtomicU64,
    low: AtomicBool,
}

/// Bytes free for an unprivileged writer on the filesystem holding `dir`.
fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs writes into the zeroed struct we own; the path is a valid C string.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: as above.
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut s) };
    (rc == 0).then(|| (s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
}

impl Space {
    /// Watches the filesystem of the database at `db`.
    pub fn new(db: &Path) -> Self {
        let dir = db
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf();
        let s = Self {
            free: AtomicU64::new(u64::MAX),
            min_free: AtomicU64::new(DEFAULT_MIN_FREE),
            low: AtomicBool::new(false),
            dir,
        };
        s.measure(false);
        s
    }

    /// Measures again; logs when the disk crosses the floor either way.
    pub fn refresh(&self) {
        self.measure(true);
    }

    fn measure(&self, log: bool) {
        let Some(free) = free_bytes(&self.dir) else {
            return;
        };
        self.free.store(free, Ordering::Relaxed);
        let min = self.min_free.load(Ordering::Relaxed);
        let low = free < min;
        if self.low.swap(low, Ordering::Relaxed) != low && log {
            if low {
                tracing::error!(free_mib = free >> 20, min_free_mib = min >> 20, dir = %self.dir.display(), "disk under the database nearly full: refusing new work and results until space is freed");
            } else {
                tracing::warn!(
                    free_mib = free >> 20,
                    "disk space under the database is back: accepting work again"
                );
            }
        }
    }

    /// Sets the floor (bytes; 0 turns the check off).
    pub fn set_min_free(&self, bytes: u64) {
        self.min_free.store(bytes, Ordering::Relaxed);
        self.measure(false);
    }

    /// Refuses a write that adds data while free space is below the floor.
    pub fn check(&self) -> CoordResult<()> {
        let (free, min) = (
            self.free.load(Ordering::Relaxed),
            self.min_free.load(Ordering::Relaxed),
        );
        if free < min {
            return Err(CoordError::DiskFull { free, min });
        }
        Ok(())
    }
}
