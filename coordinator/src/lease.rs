//! Lease rules as plain functions over an injected clock: expiry, fencing, retry
//! backoff and what an error or a lost lease does to a job. The store applies these
//! inside its transactions; tests exercise them without a database or real time.

use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;

use crate::ids::{LeaseId, WorkerId};
use crate::millis::Millis;
use crate::states::{JobStatus, LeaseStatus};

/// A source of "now" in milliseconds since the Unix epoch.
pub trait Clock: Send + Sync {
    /// The current time.
    fn now_ms(&self) -> Millis;
}

/// Wall-clock time, as a running coordinator reads it (tests pass their own clock).
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_ms(&self) -> Millis {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(Millis::ZERO, Millis::from_duration)
    }
}

/// A clock that moves only when told to (for tests).
#[derive(Debug, Clone, Default)]
pub struct ManualClock(Arc<AtomicI64>);

impl ManualClock {
    /// A clock showing `start`.
    pub fn new(start: Millis) -> Self {
        Self(Arc::new(AtomicI64::new(start.get())))
    }

    /// Moves the clock forward.
    pub fn advance(&self, by: Millis) {
        self.0.fetch_add(by.get(), Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ms(&self) -> Millis {
        Millis::new(self.0.load(Ordering::SeqCst))
    }
}

/// Lease timing policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeasePolicy {
    /// How long a lease lives without a heartbeat.
    pub ttl_ms: Millis,
    /// Extra life given to live leases when the coordinator starts.
    pub restart_grace_ms: Millis,
}

impl Default for LeasePolicy {
    fn default() -> Self {
        Self {
            ttl_ms: Millis::from_secs(30),
            restart_grace_ms: Millis::from_secs(30),
        }
    }
}

impl LeasePolicy {
    /// The expiry of a lease granted or extended at `now`.
    pub fn expiry(&self, now: Millis) -> Millis {
        now + self.ttl_ms
    }

    /// How often workers should heartbeat: a third of the TTL.
    pub fn heartbeat_interval_ms(&self) -> Millis {
        Millis::new((self.ttl_ms.get() / 3).max(1))
    }

    /// The expiry of a live lease after a coordinator restart at `now`.
    pub fn after_restart(&self, expires_ms: Millis, now: Millis) -> Millis {
        expires_ms.max(now + self.restart_grace_ms)
    }
}

/// Why a lease may not act on its job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fenced {
    /// The lease does not exist.
    Unknown,
    /// The job's current lease is another one (or none): the job was reassigned,
    /// resubmitted, cancelled or finished.
    NotCurrent,
    /// The lease has expired.
    Expired,
    /// The lease belongs to another worker.
    WrongWorker,
}

impl std::fmt::Display for Fenced {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Fenced::Unknown => "unknown lease",
            Fenced::NotCurrent => "lease is no longer the job's current lease",
            Fenced::Expired => "lease has expired",
            Fenced::WrongWorker => "lease belongs to another worker",
        })
    }
}

/// What the store knows about a lease and its job when a request arrives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LeaseView {
    /// The lease.
    pub lease_id: LeaseId,
    /// Its worker.
    pub worker_id: WorkerId,
    /// Its expiry.
    pub expires_ms: Millis,
    /// The lease's own state.
    pub lease_state: LeaseStatus,
    /// The job's current lease.
    pub job_current_lease: Option<LeaseId>,
    /// The job's state.
    pub job_state: JobStatus,
}

/// The fencing rule: a request may act only through the job's current, unexpired,
/// live lease, held by the requesting worker.
pub fn fence(view: Option<&LeaseView>, worker_id: WorkerId, now: Millis) -> Result<(), Fenced> {
    let v = view.ok_or(Fenced::Unknown)?;
    if v.worker_id != worker_id {
        return Err(Fenced::WrongWorker);
    }
    if v.job_current_lease != Some(v.lease_id)
        || v.job_state != JobStatus::Leased
        || v.lease_state != LeaseStatus::Live
    {
        return Err(Fenced::NotCurrent);
    }
    if v.expires_ms <= now {
        return Err(Fenced::Expired);
    }
    Ok(())
}

/// What happens to a job after an error is reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterError {
    /// Back to pending, not before this time.
    Retry {
        /// Earliest time of the next lease.
        not_before_ms: Millis,
    },
    /// Failed for good.
    Fail,
}

/// Exponential backoff: `base · 2^(attempts − 1)`, capped at 10 minutes.
pub fn backoff_ms(base_ms: Millis, attempts: i64) -> Millis {
    let exp = (attempts - 1).clamp(0, 20) as u32;
    Millis::new(base_ms.get().saturating_mul(1i64 << exp).min(600_000))
}

/// The error rule: charge an attempt; fail at `max_attempts`, else retry after backoff.
pub fn after_error(
    attempts_after: i64,
    max_attempts: i64,
    base_backoff_ms: Millis,
    now: Millis,
) -> AfterError {
    if attempts_after >= max_attempts {
        AfterError::Fail
    } else {
        AfterError::Retry {
            not_before_ms: now + backoff_ms(base_backoff_ms, attempts_after),
        }
    }
}

/// Seconds of work lost when a lease expires: from the later of its grant and its last
/// checkpoint to its last heartbeat.
pub fn wasted_seconds(
    granted_ms: Millis,
    last_checkpoint_ms: Option<Millis>,
    last_heartbeat_ms: Millis,
) -> f64 {
    let from = last_checkpoint_ms.unwrap_or(granted_ms).max(granted_ms);
    (last_heartbeat_ms - from).max(Millis::ZERO).as_secs_f64()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id<T: TryFrom<u64>>(n: u64) -> T
    where
        T::Error: std::fmt::Debug,
    {
        T::try_from(n).unwrap()
    }

    fn view(expires: Millis) -> LeaseView {
        LeaseView {
            lease_id: id(7),
            worker_id: id(1),
            expires_ms: expires,
            lease_state: LeaseStatus::Live,
            job_current_lease: Some(id(7)),
            job_state: JobStatus::Leased,
        }
    }

    #[test]
    fn fencing_accepts_only_the_current_unexpired_lease_of_the_worker() {
        let clock = ManualClock::new(Millis::new(1_000));
        let policy = LeasePolicy {
            ttl_ms: Millis::new(100),
            ..Default::default()
        };
        let v = view(policy.expiry(clock.now_ms()));
        assert_eq!(fence(Some(&v), id(1), clock.now_ms()), Ok(()));
        assert_eq!(
            fence(Some(&v), id(2), clock.now_ms()),
            Err(Fenced::WrongWorker)
        );
        assert_eq!(fence(None, id(1), clock.now_ms()), Err(Fenced::Unknown));
        clock.advance(Millis::new(100));
        assert_eq!(fence(Some(&v), id(1), clock.now_ms()), Err(Fenced::Expired));
        let replaced = LeaseView {
            job_current_lease: Some(id(8)),
            ..view(Millis::new(5_000))
        };
        assert_eq!(
            fence(Some(&replaced), id(1), clock.now_ms()),
            Err(Fenced::NotCurrent)
        );
        let done = LeaseView {
            job_state: JobStatus::Done,
            ..view(Millis::new(5_000))
        };
        assert_eq!(
            fence(Some(&done), id(1), clock.now_ms()),
            Err(Fenced::NotCurrent)
        );
        let released = LeaseView {
            lease_state: LeaseStatus::Released,
            ..view(Millis::new(5_000))
        };
        assert_eq!(
            fence(Some(&released), id(1), clock.now_ms()),
            Err(Fenced::NotCurrent)
        );
    }

    #[test]
    fn errors_back_off_exponentially_and_fail_at_the_cap() {
        assert_eq!(backoff_ms(Millis::new(1000), 1), Millis::new(1000));
        assert_eq!(backoff_ms(Millis::new(1000), 3), Millis::new(4000));
        assert_eq!(backoff_ms(Millis::new(1000), 60), Millis::new(600_000));
        assert_eq!(
            after_error(1, 3, Millis::new(500), Millis::new(10)),
            AfterError::Retry {
                not_before_ms: Millis::new(510)
            }
        );
        assert_eq!(
            after_error(2, 3, Millis::new(500), Millis::new(10)),
            AfterError::Retry {
                not_before_ms: Millis::new(1010)
            }
        );
        assert_eq!(
            after_error(3, 3, Millis::new(500), Millis::new(10)),
            AfterError::Fail
        );
    }

    #[test]
    fn restart_grace_extends_but_never_shortens() {
        let p = LeasePolicy {
            ttl_ms: Millis::new(30_000),
            restart_grace_ms: Millis::new(10_000),
        };
        assert_eq!(
            p.after_restart(Millis::new(5_000), Millis::new(1_000)),
            Millis::new(11_000)
        );
        assert_eq!(
            p.after_restart(Millis::new(50_000), Millis::new(1_000)),
            Millis::new(50_000)
        );
        assert_eq!(p.heartbeat_interval_ms(), Millis::new(10_000));
    }

    #[test]
    fn wasted_time_counts_from_the_last_checkpoint() {
        assert_eq!(
            wasted_seconds(Millis::new(1_000), None, Millis::new(11_000)),
            10.0
        );
        assert_eq!(
            wasted_seconds(
                Millis::new(1_000),
                Some(Millis::new(9_000)),
                Millis::new(11_000)
            ),
            2.0
        );
        assert_eq!(
            wasted_seconds(
                Millis::new(1_000),
                Some(Millis::new(12_000)),
                Millis::new(11_000)
            ),
            0.0
        );
    }
}
