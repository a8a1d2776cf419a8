//! The worker's computing threads: a fixed number of OS threads (`--threads`), each
//! running up to `--cohort` jobs step by step, side by side.
//!
//! Each thread runs inside a one-thread rayon pool, so the science's internal
//! parallelism stays on it, and times each job by the thread's CPU clock around that
//! job's own steps. Before a round of steps, the thread's training runs of the paper's
//! model have their candidates scored together ([`cohort::prepare`]): runs of one body
//! share the kernel's lane groups, and the kernel call's CPU time is shared out among
//! them by the candidates each contributed. Every run is still its one-run-at-a-time
//! run bit for bit (`common/tests/batching.rs`), so a cohort changes only the time.
//! With a cohort of one (the default) each thread runs one job, as a thread per job did.
//!
//! Between steps each job looks at its control flags: stop (checkpoint and hand back)
//! or checkpoint now. A job that panics fails alone, as `panic`, and its thread goes on
//! with the others.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::time::Instant;

use goodbody_common::attempt::Reason;
use goodbody_common::job::{cohort, JobSpec, JobState};
use tokio::sync::mpsc::UnboundedSender;

use crate::control::{panic_error, thread_cpu_seconds, Control, Event};
use crate::rpc::Lease;

/// A leased computing job handed to a thread.
pub(crate) struct Member {
    pub(crate) lease: Lease,
    pub(crate) spec: JobSpec,
    pub(crate) control: Arc<Control>,
    pub(crate) events: UnboundedSender<Event>,
}

/// The computing threads; they end once the pool is dropped and their jobs are done.
pub struct Pool {
    threads: Vec<(Sender<Member>, Arc<AtomicUsize>)>,
}

impl Pool {
    /// Starts `threads` computing threads (at least one).
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let threads = (0..threads.max(1))
            .map(|k| {
                let (tx, rx) = channel();
                let load = Arc::new(AtomicUsize::new(0));
                let held = load.clone();
                std::thread::Builder::new()
                    .name(format!("compute-{k}"))
                    .spawn(move || run_thread(k, rx, held))?;
                Ok((tx, load))
            })
            .collect::<std::io::Result<_>>()?;
        Ok(Self { threads })
    }

    /// Hands a job to the thread holding the fewest jobs (the first of equals).
    pub(crate) fn submit(&self, member: Member) -> std::io::Result<()> {
        let (tx, load) = self
            .threads
            .iter()
            .min_by_key(|(_, load)| load.load(Ordering::Relaxed))
            .expect("a pool has a thread");
        load.fetch_add(1, Ordering::Relaxed);
        tx.send(member).map_err(|_| {
            load.fetch_sub(1, Ordering::Relaxed);
            std::io::Error::other("a computing thread has ended")
        })
    }
}

/// A job on its thread: its state once started, and the CPU seconds of its attempt.
struct Running {
    lease_id: u64,
    state: JobState,
    control: Arc<Control>,
    events: UnboundedSender<Event>,
    cpu: f64,
    wall0: Instant,
}

impl Running {
    fn send(&self, event: Event) {
        let _ = self.events.send(event);
    }

    fn fail(&self, reason: Reason, error: String) {
        self.send(Event::Failed {
            lease_id: self.lease_id,
            reason,
            error,
        });
    }
}

/// A computing thread: takes jobs from `inbox`, steps them round by round, and ends
/// once the pool is gone and it holds none.
fn run_thread(k: usize, inbox: Receiver<Member>, load: Arc<AtomicUsize>) {
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .thread_name(move |_| format!("compute-{k}-pool"))
        .build()
    {
        Ok(p) => p,
        Err(e) => {
            // Without its pool the thread cannot compute: every job sent to it fails.
            for m in inbox {
                let _ = m.events.send(Event::Failed {
                    lease_id: m.lease.lease_id,
                    reason: Reason::AppError,
                    error: format!("cannot start a thread pool: {e}"),
                });
            }
            return;
        }
    };
    pool.install(move || {
        let mut jobs: Vec<Running> = Vec::new();
        loop {
            // New jobs: wait for one when idle, else take what has arrived.
            let mut arrived = Vec::new();
            if jobs.is_empty() {
                match inbox.recv() {
                    Ok(m) => arrived.push(m),
                    Err(_) => return,
                }
            }
            while let Ok(m) = inbox.try_recv() {
                arrived.push(m);
            }
            for m in arrived {
                match start(m) {
                    Some(r) => jobs.push(r),
                    None => {
                        load.fetch_sub(1, Ordering::Relaxed);
                    }
                }
            }
            let before = jobs.len();
            round(&mut jobs);
            load.fetch_sub(before - jobs.len(), Ordering::Relaxed);
        }
    });
}

/// Starts a job from its beginning or its checkpoint; `None` (after its failure is
/// reported) when it cannot.
fn start(m: Member) -> Option<Running> {
    let (cpu0, wall0) = (thread_cpu_seconds(), Instant::now());
    let lease = &m.lease;
    let started = catch_unwind(AssertUnwindSafe(|| {
        if lease.checkpoint.is_empty() {
            JobState::start(&m.spec, lease.campaign_seed, &lease.identity)
        } else {
            tracing::info!(
                job = lease.job_id,
                bytes = lease.checkpoint.len(),
                "resuming job from checkpoint"
            );
            JobState::resume(&m.spec, &lease.checkpoint).or_else(|e| {
                tracing::warn!(job = lease.job_id, error = %e, "checkpoint unusable; starting the job over");
                JobState::start(&m.spec, lease.campaign_seed, &lease.identity)
            })
        }
    }));
    let fail = |reason, error| {
        let _ = m.events.send(Event::Failed {
            lease_id: lease.lease_id,
            reason,
            error,
        });
        None
    };
    match started {
        Ok(Ok(state)) => Some(Running {
            lease_id: lease.lease_id,
            state,
            control: m.control.clone(),
            events: m.events.clone(),
            cpu: thread_cpu_seconds() - cpu0,
            wall0,
        }),
        Ok(Err(e)) => fail(Reason::AppError, e.to_string()),
        Err(panic) => fail(Reason::Panic, panic_error(&*panic)),
    }
}

/// One round: each job's stop and checkpoint requests, the training runs' candidates
/// scored together, then one step of every job; finished, stopped and failed jobs
/// leave `jobs`.
fn round(jobs: &mut Vec<Running>) {
    jobs.retain(|j| {
        if j.control.stop.load(Ordering::Relaxed) {
            j.send(Event::Stopped {
                lease_id: j.lease_id,
                data: j.state.checkpoint(),
                cpu_seconds: j.cpu,
            });
            return false;
        }
        if j.control.checkpoint.swap(false, Ordering::Relaxed) {
            j.send(Event::Checkpoint {
                lease_id: j.lease_id,
                data: j.state.checkpoint(),
                cpu_seconds: j.cpu,
            });
        }
        true
    });
    if jobs.len() > 1 {
        score_together(jobs);
    }
    jobs.retain_mut(|j| {
        let t = thread_cpu_seconds();
        let stepped = catch_unwind(AssertUnwindSafe(|| j.state.is_done() || j.state.step()));
        j.cpu += thread_cpu_seconds() - t;
        match stepped {
            Ok(false) => true,
            Ok(true) => {
                finish(j);
                false
            }
            Err(panic) => {
                j.fail(Reason::Panic, panic_error(&*panic));
                false
            }
        }
    });
}

/// Scores the next candidates of every training run in `jobs` together and shares the
/// CPU time out by the candidates each run contributed.
fn score_together(jobs: &mut [Running]) {
    let t = thread_cpu_seconds();
    let mut runs: Vec<_> = jobs
        .iter_mut()
        .filter_map(|j| j.state.training_mut())
        .collect();
    if runs.len() < 2 {
        return;
    }
    let prepared = catch_unwind(AssertUnwindSafe(|| cohort::prepare(&mut runs)));
    let spent = thread_cpu_seconds() - t;
    // A panic here leaves each run to score its own candidates in its step (where a
    // panic fails that job alone).
    let Ok(prepared) = prepared else { return };
    let total: usize = prepared.scored.iter().sum();
    let mut shares = prepared.scored.into_iter();
    for j in jobs.iter_mut() {
        if j.state.training_mut().is_some() {
            let n = shares.next().unwrap_or(0);
            j.cpu += if total == 0 {
                0.0
            } else {
                spent * n as f64 / total as f64
            };
        }
    }
}

/// Reports a finished job's output.
fn finish(j: &Running) {
    let Some(output) = j.state.output() else {
        return j.fail(Reason::AppError, "job ended without an output".into());
    };
    match serde_json::to_string(&output) {
        Ok(json) => j.send(Event::Finished {
            lease_id: j.lease_id,
            result_json: json,
            blob: output.blob(),
            cpu_seconds: j.cpu,
            wall_seconds: j.wall0.elapsed().as_secs_f64(),
        }),
        Err(e) => j.fail(Reason::AppError, format!("cannot encode the output: {e}")),
    }
}
