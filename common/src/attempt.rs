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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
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
    pub const ALL: [Reason; 7] =
        [Reason::Preempted, Reason::Timeout, Reason::Oom, Reason::NodeFail, Reason::Lost, Reason::AppError, Reason::Panic];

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
        let word = state.trim().split(|c: char| c == ' ' || c == '+').next().unwrap_or("");
        match word {
            "OUT_OF_MEMORY" => Some(Reason::Oom),
            "TIMEOUT" | "DEADLINE" => Some(Reason::Timeout),
            "NODE_FAIL" | "BOOT_FAIL" => Some(Reason::NodeFail),
            "PREEMPTED" | "CANCELLED" | "REQUEUED" | "REQUEUE_FED" | "REQUEUE_HOLD" => Some(Reason::Preempted),
            _ => None,
        }
    }
}

crate::names::named!(Reason, "reason");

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
            assert_eq!(serde_json::to_string(&r).unwrap(), format!("\"{}\"", r.name()));
        }
        let e = Reason::parse("evicted").unwrap_err().to_string();
        assert!(e.contains("evicted") && e.contains("node_fail") && e.contains("app_error"), "{e}");
    }

    #[test]
    fn only_the_jobs_own_failures_charge_an_attempt() {
        let charged: Vec<Reason> = Reason::ALL.into_iter().filter(|r| r.charges_attempt()).collect();
        assert_eq!(charged, [Reason::AppError, Reason::Panic]);
    }

    #[test]
    fn slurm_states_refine_a_lost_attempt() {
        assert_eq!(Reason::from_slurm_state("OUT_OF_MEMORY"), Some(Reason::Oom));
        assert_eq!(Reason::from_slurm_state("TIMEOUT"), Some(Reason::Timeout));
        assert_eq!(Reason::from_slurm_state("NODE_FAIL"), Some(Reason::NodeFail));
        assert_eq!(Reason::from_slurm_state("PREEMPTED"), Some(Reason::Preempted));
        assert_eq!(Reason::from_slurm_state("CANCELLED by 0"), Some(Reason::Preempted));
        assert_eq!(Reason::from_slurm_state("CANCELLED+"), Some(Reason::Preempted));
        assert_eq!(Reason::from_slurm_state(" OUT_OF_MEMORY "), Some(Reason::Oom));
        for quiet in ["RUNNING", "COMPLETED", "FAILED", "PENDING", "", "out_of_memory"] {
            assert_eq!(Reason::from_slurm_state(quiet), None, "{quiet}");
        }
    }
}
