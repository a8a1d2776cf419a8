//! The replica's owner: a lock of goodbody's own, safe on network filesystems, so that two
//! coordinators never both act on one replica folder. The owner writes `DIR/owner` (who it
//! is, and when it last checked) whole and renames it in, every fifth of the stale time;
//! a coordinator finding a fresh owner file of another is refused, one finding a stale one
//! takes over only when told to (`--take-over`), and two taking over at once both re-read
//! the file after writing it, the one whose write was renamed over giving way.
//!
//! An owner acknowledges nothing unless it has seen the file as its own within half the
//! stale time (`check`): after a pause or a partition longer than that it re-reads the
//! file first, and if another took over it stops for good. A taker waits for a whole
//! stale time without a heartbeat, so the two windows never overlap as long as the
//! clocks of the nodes agree to within half the stale time. On a clean shutdown the
//! owner removes the file, and the next coordinator needs no `--take-over`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::files;
use crate::error::{CoordError, CoordResult};

/// The owner file's name in the replica folder.
pub const OWNER_FILE: &str = "owner";

/// What the owner file holds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct OwnerRecord {
    /// The owning process's random id.
    pub id: String,
    /// Its host.
    pub host: String,
    /// Its process id.
    pub pid: u32,
    /// When it last wrote the file (Unix milliseconds, its clock).
    pub heartbeat_ms: i64,
}

/// This process's hold on a replica folder.
#[derive(Debug)]
pub struct Owner {
    dir: PathBuf,
    me: OwnerRecord,
    stale: Duration,
    /// When the file was last seen (and written) as ours.
    verified: Mutex<Instant>,
    lost: AtomicBool,
}

fn unix_ms() -> i64 {
    use crate::lease::Clock;
    crate::lease::SystemClock.now_ms().get()
}

/// A random hex id of 16 bytes.
pub fn random_id() -> CoordResult<String> {
    use ring::rand::SecureRandom;
    let mut bytes = [0u8; 16];
    ring::rand::SystemRandom::new()
        .fill(&mut bytes)
        .map_err(|_| CoordError::Internal("no random bytes from the system".into()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Reads the owner file of `dir`, if there is one that parses.
pub fn read(dir: &Path) -> CoordResult<Option<OwnerRecord>> {
    match std::fs::read(dir.join(OWNER_FILE)) {
        Ok(bytes) => Ok(serde_json::from_slice(&bytes).ok()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(CoordError::Replica(format!(
            "cannot read {}: {e}",
            dir.join(OWNER_FILE).display()
        ))),
    }
}

impl Owner {
    /// Takes `dir` for this process: refused while another owner's heartbeat is younger
    /// than `stale`, and after that unless `take_over`.
    pub fn acquire(dir: &Path, take_over: bool, stale: Duration) -> CoordResult<Self> {
        let me = OwnerRecord {
            id: random_id()?,
            host: goodbody_proto::provenance::host_name(),
            pid: std::process::id(),
            heartbeat_ms: unix_ms(),
        };
        if let Some(other) = read(dir)? {
            let age = Duration::from_millis((unix_ms() - other.heartbeat_ms).max(0) as u64);
            let who = format!(
                "the coordinator on {} (pid {}), whose last heartbeat was {:.1} s ago",
                other.host,
                other.pid,
                age.as_secs_f64()
            );
            if age < stale {
                return Err(CoordError::FailedPrecondition(format!(
                    "the replica {} is held by {who}: two coordinators must never act on one replica. \
                     Stop that one first (SIGTERM hands over cleanly); if it is gone, start this one \
                     with --take-over once its heartbeat is older than {} s",
                    dir.display(),
                    stale.as_secs_f64()
                )));
            }
            if !take_over {
                return Err(CoordError::FailedPrecondition(format!(
                    "the replica {} was held by {who} and not released (it stopped without \
                     shutting down, or still runs cut off from this folder). If it is gone, \
                     start this coordinator with --take-over",
                    dir.display()
                )));
            }
            tracing::warn!(replica = %dir.display(), "taking over the replica from {who}");
        }
        let owner = Self {
            dir: dir.to_path_buf(),
            me,
            stale,
            verified: Mutex::new(Instant::now()),
            lost: AtomicBool::new(false),
        };
        owner.write()?;
        // Two takers at once: each reads the file back after a while; one sees the other.
        std::thread::sleep(Duration::from_millis(200).min(stale / 4));
        if read(dir)?.map(|r| r.id) != Some(owner.me.id.clone()) {
            return Err(CoordError::FailedPrecondition(format!(
                "another coordinator took the replica {} at the same moment; this one gives way",
                dir.display()
            )));
        }
        Ok(owner)
    }

    fn write(&self) -> CoordResult<()> {
        let mut rec = self.me.clone();
        rec.heartbeat_ms = unix_ms();
        let bytes = serde_json::to_vec(&rec)
            .map_err(|e| CoordError::Internal(format!("owner record: {e}")))?;
        files::write_atomic(&self.dir, OWNER_FILE, &bytes).map_err(|e| {
            CoordError::Replica(format!(
                "cannot write {}: {e}",
                self.dir.join(OWNER_FILE).display()
            ))
        })?;
        *self
            .verified
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Instant::now();
        Ok(())
    }

    /// Checks the file is still ours and writes a new heartbeat (blocking file I/O).
    /// Marks the hold lost, for good, if another coordinator's id is in the file.
    pub fn renew(&self) -> CoordResult<()> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(self.lost_error());
        }
        match read(&self.dir)? {
            Some(r) if r.id != self.me.id => {
                self.lost.store(true, Ordering::SeqCst);
                tracing::error!(
                    replica = %self.dir.display(),
                    "the coordinator on {} (pid {}) took over the replica: this one stops acknowledging and exits",
                    r.host,
                    r.pid
                );
                Err(self.lost_error())
            }
            _ => self.write(),
        }
    }

    fn lost_error(&self) -> CoordError {
        CoordError::Replica(format!(
            "another coordinator took over the replica {}",
            self.dir.display()
        ))
    }

    /// Whether the hold was lost to another coordinator.
    pub fn is_lost(&self) -> bool {
        self.lost.load(Ordering::SeqCst)
    }

    /// Whether the file was seen as ours recently enough to acknowledge anything now
    /// (within half the stale time); when not, the caller renews it first. An error once
    /// the hold is lost.
    pub fn fresh(&self) -> CoordResult<bool> {
        if self.is_lost() {
            return Err(self.lost_error());
        }
        let since = self
            .verified
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .elapsed();
        Ok(since < self.stale / 2)
    }

    /// How often the heartbeat task renews the file.
    pub fn interval(&self) -> Duration {
        (self.stale / 5).max(Duration::from_millis(100))
    }

    /// Removes the file if it is still ours (a clean shutdown), so that the next
    /// coordinator starts without `--take-over`.
    pub fn release(&self) {
        if self.is_lost() {
            return;
        }
        if let Ok(Some(r)) = read(&self.dir) {
            if r.id == self.me.id {
                let _ = std::fs::remove_file(self.dir.join(OWNER_FILE));
                let _ = files::sync_dir(&self.dir);
            }
        }
    }
}
