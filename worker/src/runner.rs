//! Starting one leased job away from the async runtime.
//!
//! A computing job goes to the worker's computing threads ([`crate::pool`]), which step
//! it beside the others they hold.
//!
//! A noop job only waits, so it waits as a task on Tokio's clock instead of holding an OS
//! thread: it costs nothing while it waits, answers a stop at once, and follows a paused
//! clock in tests exactly.

use std::sync::Arc;
use std::time::Duration;

use goodbody_common::attempt::Reason;
use goodbody_common::job::{JobOutput, JobSpec};
use tokio::sync::mpsc::UnboundedSender;

use crate::control::{panic_error, Control, Event};
use crate::pool::{Member, Pool};
use crate::rpc::Lease;

/// Starts the job of `lease`: a noop job as a task on the current runtime, any other on
/// one of `pool`'s computing threads.
pub fn spawn(
    pool: &Pool,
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
        spec => pool.submit(Member {
            lease,
            spec,
            control,
            events,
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
                let _ = events.send(Event::Failed {
                    lease_id,
                    reason: Reason::Panic,
                    error: panic_error(&*panic),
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
