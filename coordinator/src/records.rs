//! The coordinator's own records: what the store returns and the services and
//! `coordctl` exchange, free of protobuf and SQL types.

use goodbody_common::attempt::Reason;
use goodbody_common::job::Phase;
use serde::Serialize;

use crate::ids::{JobId, LeaseId, WorkerId};
use crate::states::{JobStatus, LeaseStatus};

pub use goodbody_proto::lease::Lease;
pub use goodbody_proto::provenance::{Provenance, SlurmIds};

/// A worker announcing itself.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct WorkerRegistration {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: u32,
    /// Jobs it runs at once (its `--threads`).
    pub threads: u32,
    /// SLURM identity.
    pub slurm: SlurmIds,
    /// Build version.
    pub build: String,
    /// The SHA-256 (hex) of the secret its registration was given; never shown.
    #[serde(skip)]
    pub secret_sha256: Option<String>,
}

/// The answer to one heartbeat of one lease.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LeaseCheck {
    /// The lease asked about.
    pub lease_id: LeaseId,
    /// Still valid (and extended).
    pub valid: bool,
    /// Why not.
    pub reason: String,
    /// New expiry.
    pub expires_ms: crate::millis::Millis,
}

/// One result a worker hands in.
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    /// The lease it was computed under.
    pub lease_id: LeaseId,
    /// The phase of the output.
    pub phase: Phase,
    /// The output, JSON.
    pub payload: String,
    /// Its binary side-car.
    pub blob: Vec<u8>,
    /// Where and how the result was computed (host, build, CPU, SLURM ids).
    pub provenance: Provenance,
}

/// Counts of jobs by state.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct StateCounts {
    /// Group name (phase, method or design), or "total".
    pub group: String,
    /// Waiting for a lease.
    pub pending: u64,
    /// Leased to a worker.
    pub leased: u64,
    /// Finished with a result.
    pub done: u64,
    /// Failed for good.
    pub failed: u64,
}

/// What `coordctl status` shows.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StatusSummary {
    /// Campaign totals.
    pub jobs: StateCounts,
    /// Per group.
    pub groups: Vec<StateCounts>,
    /// Workers seen within three heartbeat TTLs.
    pub workers_alive: u64,
    /// Results stored in the last minute.
    pub completions_per_minute: f64,
    /// CPU seconds of all stored results.
    pub cpu_seconds: f64,
    /// Seconds of work lost to expired leases.
    pub wasted_cpu_seconds: f64,
    /// Estimated seconds to finish (None when unknown).
    pub eta_seconds: Option<f64>,
    /// Preemptions (releases) over all jobs.
    pub preemptions: u64,
    /// Expired leases over all jobs.
    pub expirations: u64,
    /// Error attempts over all jobs.
    pub attempts: u64,
    /// Attempts that ended without a result, per reason (every reason, zeros included).
    pub reasons: Vec<ReasonCount>,
    /// Worker arrays `coordctl alloc` submitted, per state (states with none left out).
    pub allocations: Vec<AllocationCount>,
}

/// How many attempts ended for one reason.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ReasonCount {
    /// Why the attempts ended.
    pub reason: Reason,
    /// How many attempts ended for that reason.
    pub attempts: u64,
}

/// One attempt at a job (one lease), as the job's history shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttemptRecord {
    /// The lease this attempt ran under.
    pub lease_id: LeaseId,
    /// Which attempt of the job's error budget it ran under.
    pub attempt: u64,
    /// The worker.
    pub worker_id: WorkerId,
    /// The worker's host.
    pub host: String,
    /// The worker's SLURM job.
    pub slurm: SlurmIds,
    /// When it was granted (ms since the epoch).
    pub granted_ms: i64,
    /// When it ended without a result, if it did.
    pub ended_ms: Option<i64>,
    /// How it stands or how it ended.
    pub state: LeaseStatus,
    /// Why it ended without a result, if it did.
    pub reason: Option<Reason>,
    /// The error or panic message.
    pub message: Option<String>,
}

/// One job and every attempt at it (`coordctl jobs show`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobHistory {
    /// The job whose attempts these are.
    pub job_id: JobId,
    /// `campaign:identity`.
    pub key: String,
    /// The job's phase.
    pub phase: Phase,
    /// Where it is in its life.
    pub state: JobStatus,
    /// Error attempts charged.
    pub attempts: u64,
    /// Releases (preemptions and time limits).
    pub preemptions: u64,
    /// Lost leases.
    pub expirations: u64,
    /// The latest reason an attempt ended without a result.
    pub last_reason: Option<Reason>,
    /// The latest error message.
    pub last_error: Option<String>,
    /// Every attempt, oldest first.
    pub history: Vec<AttemptRecord>,
}

/// One stored result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResultRecord {
    /// The job the result belongs to.
    pub job_id: JobId,
    /// Job key: `campaign:identity`, unique over every campaign of a database.
    pub job_key: String,
    /// The job's phase, which tells how to read `result_json`.
    pub phase: Phase,
    /// The output, JSON.
    pub result_json: String,
    /// The binary side-car (packed overlap matrix for sweeps).
    #[serde(skip)]
    pub blob: Vec<u8>,
    /// Attempt that produced it.
    pub attempt: u32,
    /// Worker that produced it.
    pub worker_id: WorkerId,
    /// Where and how the result was computed (host, build, CPU, SLURM ids).
    pub provenance: Provenance,
    /// When it was stored, ms since the epoch (0 where a table did not keep it).
    pub stored_ms: i64,
    /// Where a reused result was taken from ("" for one computed for this database).
    pub origin: String,
}

impl StateCounts {
    fn add(&mut self, o: &StateCounts) {
        self.pending += o.pending;
        self.leased += o.leased;
        self.done += o.done;
        self.failed += o.failed;
    }
}

impl StatusSummary {
    /// Adds another campaign database's status to this one (the report of merged
    /// databases): counts of groups with the same name add up, rates and times too; the
    /// ETA is left out (the campaigns run apart).
    pub fn merge(&mut self, o: &StatusSummary) {
        self.jobs.add(&o.jobs);
        for g in &o.groups {
            match self.groups.iter_mut().find(|m| m.group == g.group) {
                Some(m) => m.add(g),
                None => self.groups.push(g.clone()),
            }
        }
        self.workers_alive += o.workers_alive;
        self.completions_per_minute += o.completions_per_minute;
        self.cpu_seconds += o.cpu_seconds;
        self.wasted_cpu_seconds += o.wasted_cpu_seconds;
        self.eta_seconds = None;
        self.preemptions += o.preemptions;
        self.expirations += o.expirations;
        self.attempts += o.attempts;
    }
}

/// A registered worker.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorkerRecord {
    /// The worker's id, given at registration.
    pub worker_id: WorkerId,
    /// What the worker announced when it registered.
    pub registration: WorkerRegistration,
    /// Last contact.
    pub last_seen_ms: i64,
    /// Seen recently.
    pub alive: bool,
    /// Live leases held.
    pub leases: u64,
}

/// What `coordctl submit` reports per phase.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PhaseCount {
    /// The phase counted.
    pub phase: Phase,
    /// Jobs of the campaign in this phase.
    pub total: u64,
    /// Jobs this submission added.
    pub added: u64,
}

/// The outcome of a submission.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SubmitSummary {
    /// The campaign's id in the database.
    pub campaign_id: u64,
    /// Campaign name.
    pub name: String,
    /// Per phase.
    pub phases: Vec<PhaseCount>,
}

/// Which jobs to resubmit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Selector {
    /// Every failed job.
    Failed,
    /// These jobs.
    Jobs(Vec<JobId>),
    /// Every job of a phase.
    Phase(Phase),
    /// Every failed job whose latest attempt ended for this reason.
    Reason(Reason),
}

/// How `status` groups jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum GroupBy {
    /// By phase.
    #[default]
    Phase,
    /// By optimizer (training and co-optimization jobs).
    Method,
    /// By design index (sweep and training jobs).
    Design,
    /// By the latest reason an attempt of the job ended without a result (`none`: no
    /// such attempt).
    Reason,
}

/// Where a worker array submitted by `coordctl alloc` stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AllocationState {
    /// Recorded; its `sbatch` call has not answered yet (or the allocator died meanwhile).
    Submitting,
    /// In SLURM's queue, no task running.
    Queued,
    /// At least one task running.
    Running,
    /// Gone from SLURM's queue after at least one of its workers registered.
    Ended,
    /// Its queued tasks were cancelled by the allocator (no longer needed).
    Cancelled,
    /// Gone from SLURM's queue without a single worker registering.
    FailedToStart,
    /// `sbatch` refused it, or it never reached SLURM's queue.
    SubmitFailed,
}

impl AllocationState {
    /// Every state, in the order of the lifecycle.
    pub const ALL: [AllocationState; 7] = [
        AllocationState::Submitting,
        AllocationState::Queued,
        AllocationState::Running,
        AllocationState::Ended,
        AllocationState::Cancelled,
        AllocationState::FailedToStart,
        AllocationState::SubmitFailed,
    ];

    /// The state's name, as the database and the JSON output spell it.
    pub fn name(self) -> &'static str {
        match self {
            AllocationState::Submitting => "submitting",
            AllocationState::Queued => "queued",
            AllocationState::Running => "running",
            AllocationState::Ended => "ended",
            AllocationState::Cancelled => "cancelled",
            AllocationState::FailedToStart => "failed_to_start",
            AllocationState::SubmitFailed => "submit_failed",
        }
    }

    /// The state named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// Still in (or on its way into) SLURM's queue.
    pub fn is_open(self) -> bool {
        matches!(
            self,
            AllocationState::Submitting | AllocationState::Queued | AllocationState::Running
        )
    }

    /// An allocation that produced no worker at all.
    pub fn is_failure(self) -> bool {
        matches!(
            self,
            AllocationState::FailedToStart | AllocationState::SubmitFailed
        )
    }
}

impl std::fmt::Display for AllocationState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One worker array submitted by `coordctl alloc`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Allocation {
    /// Its id in the database (0 before it is stored).
    pub id: u64,
    /// The SLURM job name it is submitted under (unique: the database's tag and the id).
    pub name: String,
    /// SLURM's array job id, once `sbatch` answered (empty before).
    pub slurm_job_id: String,
    /// Array tasks (workers) asked for.
    pub tasks: u32,
    /// CPUs per task, which is each worker's `--threads`.
    pub cpus_per_task: u32,
    /// Where it stands.
    pub state: AllocationState,
    /// When it was recorded.
    pub submitted_ms: i64,
    /// When it left SLURM's queue (0 while open).
    pub ended_ms: i64,
    /// What went wrong, or why its tasks wait (SLURM's pending reason).
    pub message: String,
    /// Workers that registered from this array (read side only).
    pub workers: u64,
    /// Live leases its workers hold (read side only).
    pub leases: u64,
}

/// How many allocations are in one state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct AllocationCount {
    /// The allocations' state.
    pub state: AllocationState,
    /// Allocations in it.
    pub count: u64,
}

/// What an allocator sees at each tick: its right to submit, its open arrays and the
/// backlog they serve.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct AllocatorView {
    /// The allocator's epoch (every write carries it; a newer allocator fences it).
    pub epoch: u64,
    /// The database's tag, part of every SLURM job name.
    pub tag: String,
    /// Arrays still open (submitting, queued or running), oldest first.
    pub open: Vec<Allocation>,
    /// Allocations since the last one whose workers registered that produced none.
    pub failures_in_a_row: u32,
    /// When the latest of those was recorded (0 if none).
    pub last_failure_ms: i64,
    /// Every allocation ever recorded, by state.
    pub by_state: Vec<AllocationCount>,
    /// Jobs waiting for a lease.
    pub pending: u64,
    /// Jobs leased.
    pub leased: u64,
    /// Whether any job has finished (done, failed for good or cancelled).
    pub any_finished: bool,
}

/// Results stored in one minute (the dashboard's throughput over time).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MinuteCount {
    /// The minute's start (ms since the epoch).
    pub minute_ms: i64,
    /// Results stored in it.
    pub results: u64,
}

/// A worker with the jobs it holds now (the dashboard's workers page).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorkerView {
    /// The worker as registered.
    pub worker: WorkerRecord,
    /// Jobs of its live leases, lowest first (at most twenty).
    pub jobs: Vec<JobId>,
}

/// Jobs whose latest error is the same message.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ErrorGroup {
    /// The message.
    pub error: String,
    /// Jobs whose latest error it is.
    pub jobs: u64,
    /// The lowest of them.
    pub first_job: JobId,
}

/// One job in a list (the dashboard's failures page).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobLine {
    /// The job's id (what `coordctl jobs show` takes).
    pub job_id: JobId,
    /// `campaign:identity`.
    pub key: String,
    /// Where it is in its life.
    pub state: JobStatus,
    /// Error attempts charged.
    pub attempts: u64,
    /// The latest reason an attempt ended without a result.
    pub last_reason: Option<Reason>,
    /// The latest error message.
    pub last_error: Option<String>,
}

/// A campaign as submitted to a database.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CampaignRecord {
    /// Its name.
    pub name: String,
    /// Its seed.
    pub seed: u64,
    /// The campaign file's text as submitted.
    pub source: String,
    /// When it was first submitted (ms since the epoch).
    pub created_ms: i64,
}
