//! Auto-allocation: `coordctl alloc` submits, sizes and retires the SLURM worker arrays
//! of a running coordinator by itself (HyperQueue's `hq alloc`).
//!
//! One loop, one tick per `interval`. Each tick it
//! 1. asks the coordinator for its view (its open arrays with their workers and leases,
//!    the backlog, failed allocations in a row) — a coordinator that does not answer
//!    means "try later", and nothing is submitted without it;
//! 2. asks SLURM's queue about all its open arrays in **one** `squeue` (none when it has
//!    none) — a failing or slow `squeue` means "try later";
//! 3. records what changed (queued → running; gone from the queue: `ended` if a worker
//!    registered from it, else `failed_to_start`, reported);
//! 4. decides ([`plan::plan`]) and runs at most one `sbatch` and one `scancel`.
//!
//! So SLURM sees at most three calls per interval (at the default 30 s, six a minute),
//! whatever the campaign's size. Every array is recorded in the coordinator's database
//! *before* its `sbatch` (under the SLURM job name it will carry), and adopted by the
//! next allocator after a restart of either process: an array whose id never got back
//! to the database is still found by that name. One allocator at a time: the coordinator
//! hands out an epoch and refuses the writes of a superseded one.

pub mod plan;
pub mod slurm;

use std::time::Duration;

use goodbody_coordinator::records::{Allocation, AllocationState};
use serde::Serialize;

use self::plan::{ArrayNow, Limits, Seen};
use self::slurm::{Calls, Queued, Slurm, Submission};
use crate::output::Output;
use crate::source::{RemoteError, Source};

/// How `coordctl alloc` runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Sizes and limits.
    pub limits: Limits,
    /// What each array is submitted with.
    pub submission: Submission,
    /// The tick.
    pub interval: Duration,
    /// Leave once the campaign is done (nothing pending or leased).
    pub exit_when_done: bool,
    /// Take over from an allocator that still looks alive.
    pub take_over: bool,
    /// Who this allocator is (host:pid).
    pub holder: String,
}

/// What one run of `coordctl alloc` did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// How it ended: `done` (the campaign finished) or `interrupted`.
    pub ended: String,
    /// Arrays it found open and adopted when it started.
    pub adopted: u64,
    /// Arrays it submitted.
    pub submitted: u64,
    /// Tasks (workers) in them.
    pub submitted_tasks: u64,
    /// Queued tasks it cancelled as no longer needed.
    pub cancelled_tasks: u64,
    /// Allocations that produced no worker (refused by sbatch, or ended before any worker
    /// registered), seen by this run.
    pub failed: u64,
    /// The latest such failure.
    pub last_failure: Option<String>,
    /// SLURM commands run.
    pub calls: Calls,
    /// Ticks at which the coordinator or SLURM did not answer ("try later").
    pub retries: u64,
}

fn refused(e: &anyhow::Error) -> bool {
    e.downcast_ref::<RemoteError>().is_some_and(|r| {
        matches!(
            r.code,
            tonic::Code::FailedPrecondition
                | tonic::Code::InvalidArgument
                | tonic::Code::Unauthenticated
                | tonic::Code::Unimplemented
        )
    })
}

fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// Runs the allocator until the campaign is done (with `exit_when_done`) or `stop`.
pub async fn run(
    source: &mut Source,
    cfg: &Config,
    stop: impl std::future::Future<Output = ()>,
    out: &mut Output<'_>,
) -> anyhow::Result<Summary> {
    tokio::pin!(stop);
    let mut sum = Summary::default();
    let mut slurm = Slurm::default();
    let stale_ms = (3 * cfg.interval.as_millis() as u64).max(10_000);
    let mut tick = tokio::time::interval(cfg.interval);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Become the allocator (a coordinator that is not up yet: try later).
    let epoch = loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = &mut stop => { sum.ended = "interrupted".into(); return Ok(sum) }
        }
        match source
            .claim_allocator(&cfg.holder, stale_ms, cfg.take_over)
            .await
        {
            Ok(e) => break e,
            Err(e) if refused(&e) => return Err(e),
            Err(e) => {
                sum.retries += 1;
                tracing::warn!(error = %e, "coordinator unreachable; trying again later");
            }
        }
    };
    let mut first = true;
    let mut backoff_said = None;
    loop {
        let view = match source.allocator_view(epoch).await {
            Ok(v) => v,
            Err(e) if refused(&e) => return Err(e),
            Err(e) => {
                sum.retries += 1;
                tracing::warn!(error = %e, "coordinator unreachable; trying again later");
                if wait(&mut tick, &mut stop).await {
                    break;
                }
                continue;
            }
        };
        if first {
            first = false;
            sum.adopted = view.open.len() as u64;
            for a in &view.open {
                event(
                    out,
                    format_args!(
                        "adopted {} (SLURM {}): {} tasks, {}",
                        a.name,
                        or_dash(&a.slurm_job_id),
                        a.tasks,
                        a.state
                    ),
                )?;
            }
        }
        // A stop ends a tick mid-way too (a SLURM call in flight is killed): whatever it
        // had recorded is adopted by the next allocator.
        let mut a = Allocator {
            source: &mut *source,
            cfg,
            epoch,
            slurm: &mut slurm,
            sum: &mut sum,
            out: &mut *out,
        };
        let outcome = tokio::select! {
            r = tick_once(&mut a, view, &mut backoff_said) => r,
            _ = &mut stop => break,
        };
        match outcome {
            Ok(Tick::Done) => {
                sum.ended = "done".into();
                break;
            }
            Ok(Tick::Continue) => {}
            Err(e) if refused(&e) => return Err(e),
            Err(e) => {
                sum.retries += 1;
                tracing::warn!(error = %e, "trying again later");
            }
        }
        if wait(&mut tick, &mut stop).await {
            break;
        }
    }
    if sum.ended.is_empty() {
        sum.ended = "interrupted".into();
    }
    // Leaving: the next allocator may start at once (its arrays stay recorded and are
    // adopted). A coordinator that does not answer now lets the claim go stale instead.
    if let Err(e) = source.release_allocator(epoch).await {
        tracing::warn!(error = %e, "could not hand back the allocator's claim; the next allocator waits for it to go stale");
    }
    sum.calls = slurm.calls;
    Ok(sum)
}

/// Waits for the next tick; true when stopped instead.
async fn wait(
    tick: &mut tokio::time::Interval,
    stop: &mut std::pin::Pin<&mut impl std::future::Future<Output = ()>>,
) -> bool {
    tokio::select! {
        _ = tick.tick() => false,
        _ = stop.as_mut() => true,
    }
}

enum Tick {
    Continue,
    Done,
}

/// One thing the allocator did or saw: a line of the text output, and a log event (so a
/// `--json` run's log says it too).
fn event(out: &mut Output<'_>, line: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    tracing::info!("{line}");
    out.note(line)
}

fn or_dash(s: &str) -> &str {
    if s.is_empty() {
        "-"
    } else {
        s
    }
}

/// What one allocator's ticks act through and add to: its source and settings, its epoch,
/// SLURM, the running summary and the output.
struct Allocator<'a, 'o> {
    source: &'a mut Source,
    cfg: &'a Config,
    epoch: u64,
    slurm: &'a mut Slurm,
    sum: &'a mut Summary,
    out: &'a mut Output<'o>,
}

async fn tick_once(
    alloc: &mut Allocator<'_, '_>,
    mut view: goodbody_coordinator::records::AllocatorView,
    backoff_said: &mut Option<i64>,
) -> anyhow::Result<Tick> {
    let (cfg, epoch) = (alloc.cfg, alloc.epoch);
    // What SLURM's queue holds of our open arrays: one squeue for all.
    let names: Vec<&str> = view.open.iter().map(|a| a.name.as_str()).collect();
    let queue = if names.is_empty() {
        Default::default()
    } else {
        alloc
            .slurm
            .queue(&names)
            .await
            .map_err(anyhow::Error::msg)?
    };
    let mut changed = false;
    for a in &view.open {
        let next = reconcile(a, queue.get(&a.name), now_ms());
        if next != *a {
            let stored = alloc.source.put_allocation(epoch, next).await?;
            changed = true;
            match stored.state {
                AllocationState::FailedToStart | AllocationState::SubmitFailed => {
                    alloc.sum.failed += 1;
                    let why = format!(
                        "{} (SLURM {}) {}: {}",
                        stored.name,
                        or_dash(&stored.slurm_job_id),
                        stored.state,
                        stored.message
                    );
                    tracing::warn!("allocation produced no worker: {why}");
                    alloc
                        .out
                        .note(format_args!("allocation produced no worker: {why}"))?;
                    alloc.sum.last_failure = Some(why);
                }
                AllocationState::Ended => event(
                    alloc.out,
                    format_args!(
                        "{} (SLURM {}) ended; {} workers ran in it",
                        stored.name, stored.slurm_job_id, stored.workers
                    ),
                )?,
                s if s != a.state || stored.message != a.message => {
                    let why = if stored.message.is_empty() {
                        String::new()
                    } else {
                        format!(" ({})", stored.message)
                    };
                    event(
                        alloc.out,
                        format_args!(
                            "{} (SLURM {}) {}{why}",
                            stored.name,
                            or_dash(&stored.slurm_job_id),
                            s
                        ),
                    )?;
                }
                _ => {}
            }
        }
    }
    if changed {
        view = alloc.source.allocator_view(epoch).await?;
    }
    let now = now_ms();
    let seen = Seen {
        pending: view.pending,
        held: view.open.iter().map(|a| a.leases).sum(),
        arrays: view
            .open
            .iter()
            .map(|a| match queue.get(&a.name) {
                Some(q) => ArrayNow {
                    slurm_job_id: q.slurm_job_id.clone(),
                    running: q.running,
                    queued: q.queued.clone(),
                    workers: a.workers,
                },
                // Recorded, its sbatch not answered: count what it asked for.
                None => ArrayNow {
                    slurm_job_id: a.slurm_job_id.clone(),
                    running: 0,
                    queued: (0..a.tasks).collect(),
                    workers: a.workers,
                },
            })
            .collect(),
        failures_in_a_row: view.failures_in_a_row,
        last_failure_ms: view.last_failure_ms,
        now_ms: now,
        interval_ms: cfg.interval.as_millis() as i64,
    };
    let plan = plan::plan(&seen, &cfg.limits);
    if !plan.cancel.is_empty() {
        let specs: Vec<String> = plan
            .cancel
            .iter()
            .map(|(job, tasks)| plan::task_spec(job, tasks))
            .collect();
        let n: usize = plan.cancel.iter().map(|(_, t)| t.len()).sum();
        alloc
            .slurm
            .cancel(&specs)
            .await
            .map_err(anyhow::Error::msg)?;
        alloc.sum.cancelled_tasks += n as u64;
        event(
            alloc.out,
            format_args!(
                "cancelled {n} queued tasks no longer needed ({}); want {}, had {}",
                specs.join(" "),
                plan.want,
                plan.have
            ),
        )?;
        // An array left with nothing running or queued is over.
        for (job, tasks) in &plan.cancel {
            let all = seen
                .arrays
                .iter()
                .find(|a| &a.slurm_job_id == job)
                .is_some_and(|a| a.running == 0 && a.queued.len() == tasks.len());
            if let (true, Some(a)) = (all, view.open.iter().find(|a| &a.slurm_job_id == job)) {
                let done = Allocation {
                    state: AllocationState::Cancelled,
                    ended_ms: now,
                    message: "no longer needed".into(),
                    ..a.clone()
                };
                alloc.source.put_allocation(epoch, done).await?;
            }
        }
    }
    match (plan.submit, plan.backoff_until_ms) {
        (Some(tasks), _) => {
            *backoff_said = None;
            submit(alloc, tasks, &plan).await?;
        }
        (None, Some(until)) if *backoff_said != Some(until) => {
            *backoff_said = Some(until);
            let msg = format!(
                "{} allocations in a row produced no worker; the next is submitted in {} s",
                view.failures_in_a_row,
                (until - now).max(0) / 1000
            );
            tracing::warn!("{msg}");
            alloc.out.note(format_args!("{msg}"))?;
        }
        _ => {}
    }
    let done = view.pending == 0 && view.leased == 0 && view.any_finished;
    Ok(if cfg.exit_when_done && done {
        Tick::Done
    } else {
        Tick::Continue
    })
}

/// An open allocation after looking at SLURM's queue.
fn reconcile(a: &Allocation, q: Option<&Queued>, now: i64) -> Allocation {
    let mut next = a.clone();
    match q {
        Some(q) => {
            next.slurm_job_id = q.slurm_job_id.clone();
            if q.running > 0 {
                next.state = AllocationState::Running;
            } else if a.state == AllocationState::Submitting
                || !q.queued.is_empty() && a.state != AllocationState::Running
            {
                next.state = AllocationState::Queued;
            }
            next.message = q
                .reason
                .clone()
                .map(|r| format!("waiting: {r}"))
                .unwrap_or_default();
        }
        None if a.state == AllocationState::Submitting && a.slurm_job_id.is_empty() => {
            next.state = AllocationState::SubmitFailed;
            next.ended_ms = now;
            next.message = "never reached SLURM's queue (its sbatch call did not answer)".into();
        }
        None => {
            next.ended_ms = now;
            if a.workers > 0 {
                next.state = AllocationState::Ended;
                next.message.clear();
            } else {
                next.state = AllocationState::FailedToStart;
                next.message =
                    "left SLURM's queue before any worker registered (see its output files)".into();
            }
        }
    }
    next
}

async fn submit(a: &mut Allocator<'_, '_>, tasks: u32, plan: &plan::Plan) -> anyhow::Result<()> {
    let Allocator {
        source,
        cfg,
        epoch,
        slurm,
        sum,
        out,
    } = a;
    let (cfg, epoch) = (*cfg, *epoch);
    let intent = Allocation {
        id: 0,
        name: String::new(),
        slurm_job_id: String::new(),
        tasks,
        cpus_per_task: cfg.limits.cpus_per_task,
        state: AllocationState::Submitting,
        submitted_ms: 0,
        ended_ms: 0,
        message: String::new(),
        workers: 0,
        leases: 0,
    };
    // Recorded first: if this process dies during sbatch, the next allocator finds the
    // array by its name.
    let row = source.put_allocation(epoch, intent).await?;
    match slurm.submit(&cfg.submission, &row.name, tasks).await {
        Ok(id) => {
            sum.submitted += 1;
            sum.submitted_tasks += u64::from(tasks);
            event(
                out,
                format_args!(
                    "submitted {} (SLURM {id}): {tasks} workers; want {}, had {}",
                    row.name, plan.want, plan.have
                ),
            )?;
            source
                .put_allocation(
                    epoch,
                    Allocation {
                        slurm_job_id: id,
                        state: AllocationState::Queued,
                        ..row
                    },
                )
                .await?;
        }
        Err(e) => {
            sum.failed += 1;
            let why = format!("{}: sbatch refused it: {e}", row.name);
            tracing::warn!("{why}");
            out.note(format_args!("allocation produced no worker: {why}"))?;
            sum.last_failure = Some(why);
            let failed = Allocation {
                state: AllocationState::SubmitFailed,
                ended_ms: now_ms(),
                message: e.chars().take(4000).collect(),
                ..row
            };
            source.put_allocation(epoch, failed).await?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(state: AllocationState, job: &str, workers: u64) -> Allocation {
        Allocation {
            id: 3,
            name: "goodbody-t-3".into(),
            slurm_job_id: job.into(),
            tasks: 2,
            cpus_per_task: 1,
            state,
            submitted_ms: 1,
            ended_ms: 0,
            message: String::new(),
            workers,
            leases: 0,
        }
    }

    #[test]
    fn an_array_is_adopted_by_name_and_ends_as_what_its_workers_did() {
        let q = Queued {
            slurm_job_id: "41".into(),
            running: 0,
            queued: vec![0, 1],
            reason: Some("Priority".into()),
        };
        // A row whose sbatch answered but whose id was never recorded: found by name.
        let a = reconcile(&row(AllocationState::Submitting, "", 0), Some(&q), 9);
        assert_eq!(
            (a.state, a.slurm_job_id.as_str(), a.message.as_str()),
            (AllocationState::Queued, "41", "waiting: Priority")
        );
        let r = Queued {
            running: 1,
            queued: vec![1],
            reason: None,
            ..q.clone()
        };
        assert_eq!(reconcile(&a, Some(&r), 9).state, AllocationState::Running);
        // Gone from the queue: ended if a worker registered, else it failed to start.
        assert_eq!(
            reconcile(&row(AllocationState::Running, "41", 2), None, 9).state,
            AllocationState::Ended
        );
        let f = reconcile(&row(AllocationState::Queued, "41", 0), None, 9);
        assert_eq!((f.state, f.ended_ms), (AllocationState::FailedToStart, 9));
        // Never reached the queue at all.
        assert_eq!(
            reconcile(&row(AllocationState::Submitting, "", 0), None, 9).state,
            AllocationState::SubmitFailed
        );
    }
}
