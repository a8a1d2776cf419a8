//! What `coordctl alloc` does at one tick, decided from what it sees: a pure function,
//! so that every rule is tested without SLURM.
//!
//! Sizing. A worker of an allocation runs `cpus_per_task` jobs at once (the SLURM script
//! passes `SLURM_CPUS_PER_TASK` as its `--threads`). The work our workers could do is the
//! jobs waiting for a lease plus the leases our own workers hold, so we want
//! `ceil((pending + held) / cpus_per_task)` workers, at most `max_workers`. The workers
//! we have are our arrays' running and queued tasks (and the tasks of an array whose
//! `sbatch` has not answered). Workers run elsewhere (by hand) are neither counted nor
//! disturbed: they shrink the backlog as they take jobs.
//!
//! Rules:
//! - submit one array when jobs are waiting and we want more workers than we have: the
//!   missing workers, at most `array_size`, while fewer than `max_arrays` of our arrays
//!   are open; at most one `sbatch` per tick;
//! - after allocations that produced no worker (failed to start, or refused by `sbatch`),
//!   wait `interval × 2^failures` (at most [`MAX_BACKOFF_MS`]) after the latest before
//!   submitting again, and then submit one array only and wait until a worker of it
//!   registers before any other, so a broken script or partition is reported, never
//!   retried in a tight loop;
//! - cancel queued tasks we no longer need (we have more than we want), newest array and
//!   highest task first, all in one `scancel`; running tasks are never cancelled — their
//!   workers leave by themselves when idle (`--exit-when-idle`).

/// The longest wait between failed allocations.
pub const MAX_BACKOFF_MS: i64 = 30 * 60 * 1000;

/// The limits a user sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most workers (array tasks) of ours queued or running at once.
    pub max_workers: u32,
    /// Most of our arrays open (queued or running) at once.
    pub max_arrays: u32,
    /// Most tasks in one array.
    pub array_size: u32,
    /// CPUs per task, which is each worker's jobs at once.
    pub cpus_per_task: u32,
}

/// One of our arrays as SLURM's queue shows it now.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ArrayNow {
    /// SLURM's array job id (empty if `sbatch` has not answered).
    pub slurm_job_id: String,
    /// Tasks running.
    pub running: u32,
    /// Ids of the tasks still queued.
    pub queued: Vec<u32>,
    /// Workers that registered from it so far.
    pub workers: u64,
}

/// What the allocator sees at a tick.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Seen {
    /// Jobs waiting for a lease.
    pub pending: u64,
    /// Live leases our workers hold.
    pub held: u64,
    /// Our open arrays.
    pub arrays: Vec<ArrayNow>,
    /// Allocations in a row that produced no worker.
    pub failures_in_a_row: u32,
    /// When the latest of them was recorded.
    pub last_failure_ms: i64,
    /// Now.
    pub now_ms: i64,
    /// The tick interval.
    pub interval_ms: i64,
}

/// What to do at this tick.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Plan {
    /// Workers wanted.
    pub want: u32,
    /// Workers we have (running and queued).
    pub have: u32,
    /// Submit one array of this many tasks.
    pub submit: Option<u32>,
    /// Submission is held back until then, after failed allocations.
    pub backoff_until_ms: Option<i64>,
    /// Queued tasks to cancel: (array job id, task ids).
    pub cancel: Vec<(String, Vec<u32>)>,
}

/// When submitting is allowed again after `failures` failed allocations, the latest at
/// `last_ms` (`None`: at once).
pub fn backoff_until(failures: u32, last_ms: i64, interval_ms: i64) -> Option<i64> {
    if failures == 0 {
        return None;
    }
    let wait = interval_ms
        .saturating_mul(1i64 << failures.min(20))
        .min(MAX_BACKOFF_MS);
    Some(last_ms.saturating_add(wait))
}

/// Decides one tick.
pub fn plan(seen: &Seen, limits: &Limits) -> Plan {
    let cpus = u64::from(limits.cpus_per_task.max(1));
    let want = (seen.pending + seen.held)
        .div_ceil(cpus)
        .min(u64::from(limits.max_workers)) as u32;
    let have: u32 = seen
        .arrays
        .iter()
        .map(|a| a.running + a.queued.len() as u32)
        .sum();
    let mut plan = Plan {
        want,
        have,
        ..Plan::default()
    };
    let backoff = backoff_until(
        seen.failures_in_a_row,
        seen.last_failure_ms,
        seen.interval_ms,
    )
    .filter(|t| *t > seen.now_ms);
    // After failures, one array at a time proves that workers start again.
    let probing = seen.failures_in_a_row > 0 && seen.arrays.iter().any(|a| a.workers == 0);
    if seen.pending > 0 && want > have && (seen.arrays.len() as u32) < limits.max_arrays && !probing
    {
        match backoff {
            Some(t) => plan.backoff_until_ms = Some(t),
            None => plan.submit = Some((want - have).min(limits.array_size)),
        }
    }
    let mut surplus = have.saturating_sub(want);
    for a in seen.arrays.iter().rev() {
        if surplus == 0 {
            break;
        }
        if a.slurm_job_id.is_empty() || a.queued.is_empty() {
            continue;
        }
        let mut tasks = a.queued.clone();
        tasks.sort_unstable();
        let n = (surplus as usize).min(tasks.len());
        let cut = tasks.split_off(tasks.len() - n);
        surplus -= n as u32;
        plan.cancel.push((a.slurm_job_id.clone(), cut));
    }
    plan
}

/// `scancel`'s names for some tasks of one array: `JOB_[a-b,c]`.
pub fn task_spec(job: &str, tasks: &[u32]) -> String {
    let mut t = tasks.to_vec();
    t.sort_unstable();
    t.dedup();
    let mut parts = Vec::new();
    let mut i = 0;
    while i < t.len() {
        let mut j = i;
        while j + 1 < t.len() && t[j + 1] == t[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            t[i].to_string()
        } else {
            format!("{}-{}", t[i], t[j])
        });
        i = j + 1;
    }
    format!("{job}_[{}]", parts.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: Limits = Limits {
        max_workers: 10,
        max_arrays: 3,
        array_size: 4,
        cpus_per_task: 2,
    };

    fn seen(pending: u64, held: u64, arrays: Vec<ArrayNow>) -> Seen {
        Seen {
            pending,
            held,
            arrays,
            now_ms: 100_000,
            interval_ms: 10_000,
            ..Seen::default()
        }
    }

    fn array(id: &str, running: u32, queued: &[u32]) -> ArrayNow {
        ArrayNow {
            slurm_job_id: id.into(),
            running,
            queued: queued.to_vec(),
            workers: 1,
        }
    }

    #[test]
    fn a_backlog_gets_one_array_of_at_most_array_size_per_tick() {
        // 7 waiting jobs on 2-CPU workers: 4 workers wanted, one array of 4.
        let p = plan(&seen(7, 0, vec![]), &LIMITS);
        assert_eq!((p.want, p.have, p.submit), (4, 0, Some(4)));
        // 100 jobs: capped at max_workers 10, one array of array_size 4 at a time.
        let p = plan(&seen(100, 0, vec![array("5", 0, &[0, 1, 2, 3])]), &LIMITS);
        assert_eq!((p.want, p.have, p.submit), (10, 4, Some(4)));
        let p = plan(
            &seen(100, 0, vec![array("5", 4, &[]), array("6", 2, &[2, 3])]),
            &LIMITS,
        );
        assert_eq!(p.submit, Some(2), "the last 2 of max_workers 10");
        assert!(p.cancel.is_empty());
    }

    #[test]
    fn leases_our_workers_hold_count_as_work_they_do() {
        // 3 workers run 6 leases, 2 jobs wait: 4 workers wanted, one more.
        let p = plan(&seen(2, 6, vec![array("5", 3, &[])]), &LIMITS);
        assert_eq!((p.want, p.have, p.submit), (4, 3, Some(1)));
        // Nothing waits: nothing is submitted even if we have fewer workers than leases.
        let p = plan(&seen(0, 6, vec![array("5", 1, &[])]), &LIMITS);
        assert_eq!(p.submit, None);
    }

    #[test]
    fn no_more_than_max_arrays_open_and_no_more_than_max_workers() {
        let arrays = vec![array("5", 1, &[]), array("6", 1, &[]), array("7", 1, &[])];
        assert_eq!(
            plan(&seen(100, 2, arrays), &LIMITS).submit,
            None,
            "max_arrays 3 reached"
        );
        let full = vec![array("5", 4, &[]), array("6", 4, &[]), array("7", 2, &[])];
        assert_eq!(
            plan(&seen(1000, 0, full), &LIMITS).submit,
            None,
            "max_workers 10 reached"
        );
        // A recorded array whose sbatch has not answered counts with its tasks.
        let p = plan(
            &seen(
                8,
                0,
                vec![ArrayNow {
                    slurm_job_id: String::new(),
                    running: 0,
                    queued: vec![0, 1, 2, 3],
                    workers: 0,
                }],
            ),
            &LIMITS,
        );
        assert_eq!(p.submit, None);
    }

    #[test]
    fn queued_tasks_no_longer_needed_are_cancelled_newest_first_running_ones_never() {
        // The backlog is gone: every queued task goes, running tasks stay.
        let p = plan(
            &seen(
                0,
                2,
                vec![array("5", 1, &[1, 2]), array("6", 0, &[0, 1, 2, 3])],
            ),
            &LIMITS,
        );
        assert_eq!((p.want, p.have), (1, 7));
        assert_eq!(
            p.cancel,
            vec![
                ("6".to_string(), vec![0, 1, 2, 3]),
                ("5".to_string(), vec![1, 2])
            ]
        );
        // Some are still needed: only the surplus, from the newest array's highest tasks.
        let p = plan(
            &seen(
                6,
                0,
                vec![array("5", 0, &[0, 1]), array("6", 0, &[0, 1, 2])],
            ),
            &LIMITS,
        );
        assert_eq!((p.want, p.have), (3, 5));
        assert_eq!(p.cancel, vec![("6".to_string(), vec![1, 2])]);
        assert_eq!(p.submit, None);
    }

    #[test]
    fn failed_allocations_back_off_exponentially_up_to_a_cap() {
        let mut s = seen(10, 0, vec![]);
        s.failures_in_a_row = 1;
        s.last_failure_ms = 95_000;
        let p = plan(&s, &LIMITS);
        assert_eq!(
            (p.submit, p.backoff_until_ms),
            (None, Some(115_000)),
            "2 intervals after the first failure"
        );
        s.failures_in_a_row = 3;
        assert_eq!(
            plan(&s, &LIMITS).backoff_until_ms,
            Some(175_000),
            "8 intervals after the third"
        );
        s.now_ms = 175_000;
        assert_eq!(plan(&s, &LIMITS).submit, Some(4), "and then it tries again");
        // One array only, until a worker of it registers.
        s.arrays = vec![ArrayNow {
            workers: 0,
            ..array("9", 1, &[1, 2, 3])
        }];
        s.pending = 100;
        assert_eq!(
            plan(&s, &LIMITS).submit,
            None,
            "no second array while the probe has no worker"
        );
        s.arrays[0].workers = 1;
        assert_eq!(
            plan(&s, &LIMITS).submit,
            Some(4),
            "the probe started a worker"
        );
        s.failures_in_a_row = 0;
        s.arrays[0].workers = 0;
        assert_eq!(
            plan(&s, &LIMITS).submit,
            Some(4),
            "without failures, queued arrays need no worker yet"
        );
        assert_eq!(backoff_until(40, 0, 10_000), Some(MAX_BACKOFF_MS));
        assert_eq!(backoff_until(0, 5, 10_000), None);
    }

    #[test]
    fn scancel_names_task_ranges() {
        assert_eq!(task_spec("17", &[3, 0, 1, 2, 7, 9, 8]), "17_[0-3,7-9]");
        assert_eq!(task_spec("17", &[5]), "17_[5]");
    }
}
