//! What a running job and the worker's session tell each other: the control flags the
//! session sets (stop, checkpoint now), the events a job reports (a panic's error
//! among them), and the thread CPU clock that times each job.

use std::sync::atomic::{AtomicBool, Ordering};

use goodbody_common::attempt::Reason;
use tokio::sync::Notify;

/// Flags the async side sets for a running job.
#[derive(Debug, Default)]
pub struct Control {
    /// Stop at the next step boundary and hand the state back (set through
    /// [`Control::request_stop`], which also wakes a waiting job).
    pub stop: AtomicBool,
    /// Send a checkpoint at the next step boundary.
    pub checkpoint: AtomicBool,
    wake: Notify,
}

impl Control {
    /// Asks the job to stop at its next step boundary.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
        self.wake.notify_waiters();
    }

    /// Resolves once a stop was requested.
    pub(crate) async fn stopped(&self) {
        loop {
            let notified = self.wake.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if self.stop.load(Ordering::Relaxed) {
                return;
            }
            notified.await;
        }
    }
}

/// What a job thread reports.
#[derive(Debug)]
pub enum Event {
    /// A periodic checkpoint.
    Checkpoint {
        /// Lease.
        lease_id: u64,
        /// State bytes.
        data: Vec<u8>,
        /// CPU seconds so far in this attempt.
        cpu_seconds: f64,
    },
    /// Stopped on request; `data` is the checkpoint (empty for noop jobs).
    Stopped {
        /// Lease.
        lease_id: u64,
        /// State bytes.
        data: Vec<u8>,
        /// CPU seconds so far in this attempt.
        cpu_seconds: f64,
    },
    /// The job finished with its output.
    Finished {
        /// Lease.
        lease_id: u64,
        /// The output, JSON.
        result_json: String,
        /// The output's binary side-car.
        blob: Vec<u8>,
        /// CPU seconds of this attempt.
        cpu_seconds: f64,
        /// Wall seconds of this attempt.
        wall_seconds: f64,
    },
    /// Could not run: the job's error (`app_error`) or its panic (`panic`).
    Failed {
        /// Lease.
        lease_id: u64,
        /// `app_error` or `panic`.
        reason: Reason,
        /// Why.
        error: String,
    },
}

/// CPU time of the calling thread, in seconds.
pub fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_THREAD_CPUTIME_ID is valid on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// The error a job's panic is reported with (`job panicked: MESSAGE`).
pub(crate) fn panic_error(panic: &(dyn std::any::Any + Send)) -> String {
    let msg = panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown panic".into());
    format!("job panicked: {msg}")
}
