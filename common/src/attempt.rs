//! Why an attempt at a job ended without a result, and which reasons cost the job one of
//! its attempts.
//!
//! Every attempt (one lease) that ends without a result gets exactly one [`Reason`]. The
//! worker reports what it knows (a drain on SIGTERM, its own time limit, an error, a
//! panic); the coordinator gives `lost` to a lease that expired without a word, and a
//! SLURM job state can refine that afterwards ([`Reason::from_slurm_state`]). Reasons
//! that are the cluster's doing — preemption, node failure, a lost lease — never use up
//! the job's attempts; the job's own errors do.

use crate::error::SpecError;

/// Why an attempt ended without a result.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// Drained on SIGTERM: SLURM preemption, `scancel`, requeue, Ctrl-C.
    Preempted,
    /// A time limit was reached: the worker's own `--max-runtime`, or SLURM's.
    Timeout,
    /// Killed by the memory cgroup or the kernel's OOM killer (known from SLURM).
    Oom,
    /// The node failed (known from SLURM).
    NodeFail,
    /// The lease expired with no word from the worker.
    Lost,
    /// The job returned an error (its message is kept).
    AppError,
    /// The job panicked (its message is kept).
    Panic,
}

impl Reason {
    /// Every reason, in a fixed order.
    pub const ALL: [Reason; 7] = [
        Reason::Preempted,
        Reason::Timeout,
        Reason::Oom,
        Reason::NodeFail,
        Reason::Lost,
        Reason::AppError,
        Reason::Panic,
    ];

    /// The reason's name, the same in flags, exports, the database and metrics.
    pub fn name(self) -> &'static str {
        match self {
            Reason::Preempted => "preempted",
            Reason::Timeout => "timeout",
            Reason::Oom => "oom",
            Reason::NodeFail => "node_fail",
            Reason::Lost => "lost",
            Reason::AppError => "app_error",
            Reason::Panic => "panic",
        }
    }

    /// Parses a reason's name.
    pub fn parse(name: &str) -> Result<Self, SpecError> {
        <Self as crate::names::Named>::parse(name)
    }

    /// Whether the attempt uses up one of the job's attempts (`max_attempts`): only the
    /// job's own failures do. Preemption, node failure and lost leases are the cluster's.
    pub fn charges_attempt(self) -> bool {
        matches!(self, Reason::AppError | Reason::Panic)
    }

    /// The reason a SLURM job state gives an attempt whose lease was lost, if it says
    /// more than "lost": the `State` of `sacct` or the `JobState` of `scontrol show job`
    /// (`CANCELLED by 0` and `CANCELLED+` forms included). States that say nothing about
    /// why the worker went silent (`RUNNING`, `COMPLETED`, `FAILED`, ...) give `None`.
    pub fn from_slurm_state(state: &str) -> Option<Reason> {
        let word = state.trim().split([' ', '+']).next().unwrap_or("");
        match word {
            "OUT_OF_MEMORY" => Some(Reason::Oom),
            "TIMEOUT" | "DEADLINE" => Some(Reason::Timeout),
            "NODE_FAIL" | "BOOT_FAIL" => Some(Reason::NodeFail),
            "PREEMPTED" | "CANCELLED" | "REQUEUED" | "REQUEUE_FED" | "REQUEUE_HOLD" => {
                Some(Reason::Preempted)
            }
            _ => None,
        }
    }
}

crate::names::named!(Reason, "reason");

/// How often a job may end an attempt for each reason before it is quarantined (failed,
/// kept with its reason and message, retried only by `coordctl resubmit`): the campaign
/// file's `[jobs]` table. Preemptions and node failures have no cap — they are the
/// cluster's doing, and the job loses nothing by them (it resumes from its checkpoint).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RetryPolicy {
    /// `max_attempts`: errors and panics (the only reasons that charge an attempt).
    pub max_attempts: u32,
    /// `retry_backoff_ms`: base of the exponential backoff after an error or a panic.
    pub retry_backoff_ms: u64,
    /// `max_oom`: attempts killed for running out of memory (retrying an OOM rarely
    /// helps; raise `--mem` and `coordctl resubmit --reason oom`).
    pub max_oom: u32,
    /// `max_timeout`: attempts ended by a time limit (each resumes from its checkpoint, so
    /// the cap only stops a job that cannot checkpoint within its allocation).
    pub max_timeout: u32,
    /// `max_lost`: leases lost with no word from the worker (a job that kills or hangs
    /// every worker that runs it).
    pub max_lost: u32,
}

impl Default for RetryPolicy {
    /// The documented defaults: 3 attempts, 1 s backoff base, 2 OOMs, 10 time limits, 25
    /// lost leases.
    fn default() -> Self {
        Self {
            max_attempts: 3,
            retry_backoff_ms: 1000,
            max_oom: 2,
            max_timeout: 10,
            max_lost: 25,
        }
    }
}

impl RetryPolicy {
    /// The cap on attempts ending for `reason`, if it has one (counted separately per
    /// reason; `app_error` and `panic` share `max_attempts`).
    pub fn cap(&self, reason: Reason) -> Option<u32> {
        match reason {
            Reason::AppError | Reason::Panic => Some(self.max_attempts),
            Reason::Oom => Some(self.max_oom),
            Reason::Timeout => Some(self.max_timeout),
            Reason::Lost => Some(self.max_lost),
            Reason::Preempted | Reason::NodeFail => None,
        }
    }

    /// The `[jobs]` key that sets the cap for `reason`.
    pub fn key(reason: Reason) -> Option<&'static str> {
        match reason {
            Reason::AppError | Reason::Panic => Some("max_attempts"),
            Reason::Oom => Some("max_oom"),
            Reason::Timeout => Some("max_timeout"),
            Reason::Lost => Some("max_lost"),
            Reason::Preempted | Reason::NodeFail => None,
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_known_ones() {
        for r in Reason::ALL {
            assert_eq!(Reason::parse(r.name()).unwrap(), r);
            assert_eq!(
                serde_json::to_string(&r).unwrap(),
                format!("\"{}\"", r.name())
            );
        }
        let e = Reason::parse("evicted").unwrap_err().to_string();
        assert!(
            e.contains("evicted") && e.contains("node_fail") && e.contains("app_error"),
            "{e}"
        );
    }

    #[test]
    fn every_capped_reason_names_its_key_and_the_clusters_own_have_no_cap() {
        let p = RetryPolicy::default();
        for r in Reason::ALL {
            assert_eq!(p.cap(r).is_some(), RetryPolicy::key(r).is_some(), "{r}");
        }
        assert_eq!(
            (
                p.cap(Reason::Panic),
                p.cap(Reason::Oom),
                p.cap(Reason::Timeout),
                p.cap(Reason::Lost)
            ),
            (Some(3), Some(2), Some(10), Some(25))
        );
        assert_eq!(
            (p.cap(Reason::Preempted), p.cap(Reason::NodeFail)),
            (None, None)
        );
    }

    #[test]
    fn only_the_jobs_own_failures_charge_an_attempt() {
        let charged: Vec<Reason> = Reason::ALL
            .into_iter()
            .filter(|r| r.charges_attempt())
            .collect();
        assert_eq!(charged, [Reason::AppError, Reason::Panic]);
    }

    #[test]
    fn slurm_states_refine_a_lost_attempt() {
        assert_eq!(Reason::from_slurm_state("OUT_OF_MEMORY"), Some(Reason::Oom));
        assert_eq!(Reason::from_slurm_state("TIMEOUT"), Some(Reason::Timeout));
        assert_eq!(
            Reason::from_slurm_state("NODE_FAIL"),
            Some(Reason::NodeFail)
        );
        assert_eq!(
            Reason::from_slurm_state("PREEMPTED"),
            Some(Reason::Preempted)
        );
        assert_eq!(
            Reason::from_slurm_state("CANCELLED by 0"),
            Some(Reason::Preempted)
        );
        assert_eq!(
            Reason::from_slurm_state("CANCELLED+"),
            Some(Reason::Preempted)
        );
        assert_eq!(
            Reason::from_slurm_state(" OUT_OF_MEMORY "),
            Some(Reason::Oom)
        );
        for quiet in [
            "RUNNING",
            "COMPLETED",
            "FAILED",
            "PENDING",
            "",
            "out_of_memory",
        ] {
            assert_eq!(Reason::from_slurm_state(quiet), None, "{quiet}");
        }
    }
}
