//! Running one leased job away from the async runtime.
//!
//! A computing job runs on its own OS thread, inside a one-thread rayon pool, so the
//! science's internal parallelism stays on this thread (jobs run side by side, one per
//! thread) and the thread's CPU clock measures exactly the job's CPU time. Between steps
//! the job looks at its control flags: stop (checkpoint and hand back) or checkpoint now.
//!
//! A noop job only waits, so it waits as a task on Tokio's clock instead of holding an OS
//! thread: it costs nothing while it waits, answers a stop at once, and follows a paused
//! clock in tests exactly.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use goodbody_common::attempt::Reason;
use goodbody_common::job::{JobOutput, JobSpec, JobState};
use tokio::sync::mpsc::UnboundedSender;
use tokio::sync::Notify;

use crate::rpc::Lease;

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
    async fn stopped(&self) {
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

/// Starts the job of `lease`: a noop job as a task on the current runtime, any other on
/// a new thread.
pub fn spawn(
    lease: Lease,
    control: Arc<Control>,
    events: UnboundedSender<Event>,
) -> std::io::Result<()> {
    let spec: JobSpec = match serde_json::from_str(&lease.spec_json) {
        Ok(s) => s,
        Err(e) => {
            let _ = events.send(Event::Failed {
                lease_id: lease.lease_id,
                reason: Reason::AppError,
                error: format!("unreadable job spec: {e}"),
            });
            return Ok(());
        }
    };
    match spec {
        JobSpec::Noop {
            millis,
            panic: true,
            ..
        } => {
            // The test fixture's panic takes the same road as a real job's.
            let length = Duration::from_millis(millis);
            on_thread(lease, events, move |_, _| {
                std::thread::sleep(length);
                panic!("noop job configured to panic");
            })
        }
        JobSpec::Noop {
            millis,
            fail,
            alloc_mb,
            ..
        } => {
            // The test fixture's memory is touched (a non-zero fill), so it is really used.
            let held = vec![1u8; (alloc_mb as usize) << 20];
            tokio::spawn(async move {
                wait(
                    lease.lease_id,
                    Duration::from_millis(millis),
                    fail,
                    control,
                    events,
                )
                .await;
                drop(held);
            });
            Ok(())
        }
        spec => on_thread(lease, events, move |lease, events| {
            compute(lease, spec, &control, events);
        }),
    }
}

/// Runs `job` on a thread of its own; a panic becomes a `panic` failure with its message.
fn on_thread(
    lease: Lease,
    events: UnboundedSender<Event>,
    job: impl FnOnce(&Lease, &UnboundedSender<Event>) + Send + 'static,
) -> std::io::Result<()> {
    std::thread::Builder::new()
        .name(format!("job-{}", lease.job_id))
        .spawn(move || {
            let lease_id = lease.lease_id;
            let outcome =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(&lease, &events)));
            if let Err(panic) = outcome {
                let msg = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                let _ = events.send(Event::Failed {
                    lease_id,
                    reason: Reason::Panic,
                    error: format!("job panicked: {msg}"),
                });
            }
        })?;
    Ok(())
}

/// A noop job: waits `length` on Tokio's clock unless stopped first, then finishes (or
/// fails, when configured to).
async fn wait(
    lease_id: u64,
    length: Duration,
    fails: bool,
    control: Arc<Control>,
    events: UnboundedSender<Event>,
) {
    let started = tokio::time::Instant::now();
    tokio::select! {
        _ = tokio::time::sleep(length) => {}
        _ = control.stopped() => {
            let _ = events.send(Event::Stopped { lease_id, data: Vec::new(), cpu_seconds: 0.0 });
            return;
        }
    }
    let _ = events.send(if fails {
        Event::Failed {
            lease_id,
            reason: Reason::AppError,
            error: "noop job configured to fail".into(),
        }
    } else {
        Event::Finished {
            lease_id,
            result_json: serde_json::to_string(&JobOutput::Noop).expect("noop output"),
            blob: Vec::new(),
            cpu_seconds: 0.0,
            wall_seconds: started.elapsed().as_secs_f64(),
        }
    });
}

/// A computing job, on its own thread, from its start or its checkpoint to its output.
fn compute(lease: &Lease, spec: JobSpec, control: &Control, events: &UnboundedSender<Event>) {
    let lease_id = lease.lease_id;
    let fail = |error: String| {
        let _ = events.send(Event::Failed {
            lease_id,
            reason: Reason::AppError,
            error,
        });
    };
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .thread_name(move |_| format!("job-{lease_id}-pool"))
        .build()
    {
        Ok(p) => p,
        Err(e) => return fail(format!("cannot start a thread pool: {e}")),
    };
    pool.install(|| {
        let cpu0 = thread_cpu_seconds();
        let wall0 = Instant::now();
        let cpu = || thread_cpu_seconds() - cpu0;
        let mut state = if lease.checkpoint.is_empty() {
            JobState::start(&spec, lease.campaign_seed, &lease.identity)
        } else {
            tracing::info!(job = lease.job_id, bytes = lease.checkpoint.len(), "resuming job from checkpoint");
            JobState::resume(&spec, &lease.checkpoint).or_else(|e| {
                tracing::warn!(job = lease.job_id, error = %e, "checkpoint unusable; starting the job over");
                JobState::start(&spec, lease.campaign_seed, &lease.identity)
            })
        };
        let state = match &mut state {
            Ok(s) => s,
            Err(e) => return fail(e.to_string()),
        };
        loop {
            if control.stop.load(Ordering::Relaxed) {
                let _ = events.send(Event::Stopped { lease_id, data: state.checkpoint(), cpu_seconds: cpu() });
                return;
            }
            if control.checkpoint.swap(false, Ordering::Relaxed) {
                let _ = events.send(Event::Checkpoint { lease_id, data: state.checkpoint(), cpu_seconds: cpu() });
            }
            if state.is_done() || state.step() {
                break;
            }
        }
        let Some(output) = state.output() else { return fail("job ended without an output".into()) };
        match serde_json::to_string(&output) {
            Ok(json) => {
                let _ = events.send(Event::Finished {
                    lease_id,
                    result_json: json,
                    blob: output.blob(),
                    cpu_seconds: cpu(),
                    wall_seconds: wall0.elapsed().as_secs_f64(),
                });
            }
            Err(e) => fail(format!("cannot encode the output: {e}")),
        }
    });
}
