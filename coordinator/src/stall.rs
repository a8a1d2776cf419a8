//! Noticing that the coordinator itself was paused — SIGSTOP, swapped out, a VM frozen —
//! and giving live leases a grace window before anything judges them by the clock.
//!
//! Why: while the process is stopped no heartbeat is handled, so when it resumes every
//! lease looks expired although its worker is healthy and has been retrying all along.
//! Judged by the clock alone, the first heartbeat after the pause would be fenced
//! (`Expired`), its worker would abandon the job, and the reaper would return every job to
//! pending: a mass expiry. So every request and the reaper take the time through one
//! gate: a gap since the last time taken of more than the threshold (half a lease TTL, at
//! most 3 s; a ticker takes the time every 250 ms, so an idle coordinator is not
//! "stalled") means the process was paused, and the gate first extends every live lease
//! to `now + restart_grace` — as a restart does — while it holds the gate, so no
//! request after the pause is judged before the grace is in place. The ticker is the
//! server's (`server::tick`): the service uses this gate, so the gate uses nothing of
//! the service.

use std::time::Duration;

use tokio::sync::Mutex;

use crate::error::CoordResult;
use crate::lease::{Clock, LeasePolicy};
use crate::metrics::Metrics;
use crate::millis::Millis;
use crate::store::Store;

/// How often the time is taken when no request comes.
pub const TICK: Duration = Duration::from_millis(250);

/// The time as requests see it, with pauses of the process detected.
#[derive(Debug)]
pub struct StallGate {
    /// The latest time taken (none yet at the start).
    last: Mutex<Option<Millis>>,
    threshold_ms: Millis,
}

impl StallGate {
    /// A gate for leases of `policy` (threshold: half the TTL, between 0.5 s and 3 s).
    pub fn new(policy: &LeasePolicy) -> Self {
        Self {
            last: Mutex::new(None),
            threshold_ms: (policy.ttl_ms / 2).clamp(Millis::new(500), Millis::new(3_000)),
        }
    }

    /// The current time; after a pause, first the grace for every live lease.
    pub async fn now(
        &self,
        clock: &dyn Clock,
        store: &Store,
        policy: &LeasePolicy,
        metrics: &Metrics,
    ) -> CoordResult<Millis> {
        let mut last = self.last.lock().await;
        let now = clock.now_ms();
        if let Some(before) = (*last).filter(|&before| now - before > self.threshold_ms) {
            let graced = store.grant_restart_grace(policy, now).await?;
            Metrics::add(&metrics.stalls, 1);
            tracing::warn!(
                paused_ms = (now - before).get(),
                leases = graced,
                "the coordinator was paused; gave live leases a grace window so healthy workers keep their jobs"
            );
        }
        *last = Some(last.map_or(now, |before| before.max(now)));
        Ok(now)
    }
}
