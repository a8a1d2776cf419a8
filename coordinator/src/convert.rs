//! The one conversion module between protobuf messages and the coordinator's records,
//! for both ends: the services (records to the wire) and `coordctl`'s remote source
//! (the wire to records). Provenance converts in the proto crate, next to its type.

use goodbody_common::attempt::Reason;
use goodbody_common::job::Phase;
use goodbody_proto::v1 as pb;

use crate::error::{CoordError, CoordResult};
use crate::ids::IdOutOfRange;
use crate::records::{
    Allocation, AllocationCount, AllocationState, AllocatorView, AttemptRecord, GroupBy,
    JobHistory, LeaseCheck, PhaseCount, ReasonCount, ResultRecord, Selector, StateCounts,
    StatusSummary, SubmitSummary, WorkerRecord, WorkerRegistration,
};
use crate::states::{JobStatus, LeaseStatus};

/// An id from the wire: one no row can have is refused by name, not wrapped negative.
pub fn id<T: TryFrom<u64, Error = IdOutOfRange>>(value: u64) -> CoordResult<T> {
    T::try_from(value).map_err(|e| CoordError::InvalidArgument(e.to_string()))
}

/// A job's or lease's state from the wire, by its name.
fn state_from<T>(name: &str, parse: fn(&str) -> Option<T>) -> CoordResult<T> {
    parse(name).ok_or_else(|| CoordError::InvalidArgument(format!("unknown state '{name}'")))
}

/// A reason to the wire.
pub fn reason_to(r: Reason) -> i32 {
    (match r {
        Reason::Preempted => pb::Reason::Preempted,
        Reason::Timeout => pb::Reason::Timeout,
        Reason::Oom => pb::Reason::Oom,
        Reason::NodeFail => pb::Reason::NodeFail,
        Reason::Lost => pb::Reason::Lost,
        Reason::AppError => pb::Reason::AppError,
        Reason::Panic => pb::Reason::Panic,
    }) as i32
}

/// An optional reason to the wire (`None`: unspecified).
pub fn reason_option_to(r: Option<Reason>) -> i32 {
    r.map(reason_to).unwrap_or(pb::Reason::Unspecified as i32)
}

/// A reason from the wire; `None` when unspecified.
pub fn reason_from(v: i32) -> CoordResult<Option<Reason>> {
    Ok(Some(match pb::Reason::try_from(v) {
        Ok(pb::Reason::Unspecified) => return Ok(None),
        Ok(pb::Reason::Preempted) => Reason::Preempted,
        Ok(pb::Reason::Timeout) => Reason::Timeout,
        Ok(pb::Reason::Oom) => Reason::Oom,
        Ok(pb::Reason::NodeFail) => Reason::NodeFail,
        Ok(pb::Reason::Lost) => Reason::Lost,
        Ok(pb::Reason::AppError) => Reason::AppError,
        Ok(pb::Reason::Panic) => Reason::Panic,
        Err(_) => {
            return Err(CoordError::InvalidArgument(format!(
                "unknown reason number {v}"
            )))
        }
    }))
}

/// A phase to the wire.
pub fn phase_to(p: Phase) -> i32 {
    (match p {
        Phase::Sweep => pb::Phase::Sweep,
        Phase::Training => pb::Phase::Training,
        Phase::Coopt => pb::Phase::Coopt,
        Phase::Noop => pb::Phase::Noop,
    }) as i32
}

/// An optional phase to the wire (`None`: unspecified, every phase).
pub fn phase_option_to(p: Option<Phase>) -> i32 {
    p.map(phase_to).unwrap_or(pb::Phase::Unspecified as i32)
}

/// A phase from the wire; `None` when unspecified.
pub fn phase_from(v: i32) -> CoordResult<Option<Phase>> {
    match pb::Phase::try_from(v) {
        Ok(pb::Phase::Unspecified) => Ok(None),
        Ok(pb::Phase::Sweep) => Ok(Some(Phase::Sweep)),
        Ok(pb::Phase::Training) => Ok(Some(Phase::Training)),
        Ok(pb::Phase::Coopt) => Ok(Some(Phase::Coopt)),
        Ok(pb::Phase::Noop) => Ok(Some(Phase::Noop)),
        Err(_) => Err(CoordError::InvalidArgument(format!(
            "unknown phase number {v}"
        ))),
    }
}

/// A phase the wire must name.
pub fn phase_required(v: i32) -> CoordResult<Phase> {
    phase_from(v)?.ok_or_else(|| CoordError::InvalidArgument("the phase is missing".into()))
}

/// A grouping to the wire.
pub fn group_by_to(g: GroupBy) -> i32 {
    (match g {
        GroupBy::Phase => pb::GroupBy::Phase,
        GroupBy::Method => pb::GroupBy::Method,
        GroupBy::Design => pb::GroupBy::Design,
        GroupBy::Reason => pb::GroupBy::Reason,
    }) as i32
}

/// A grouping from the wire.
pub fn group_by_from(v: i32) -> CoordResult<GroupBy> {
    match pb::GroupBy::try_from(v) {
        Ok(pb::GroupBy::Phase) => Ok(GroupBy::Phase),
        Ok(pb::GroupBy::Method) => Ok(GroupBy::Method),
        Ok(pb::GroupBy::Design) => Ok(GroupBy::Design),
        Ok(pb::GroupBy::Reason) => Ok(GroupBy::Reason),
        Err(_) => Err(CoordError::InvalidArgument(format!(
            "unknown grouping number {v}"
        ))),
    }
}

/// A job selection to the wire: (failed, job ids, phase, reason).
pub fn selector_to(sel: &Selector) -> (bool, Vec<u64>, i32, i32) {
    let none = (phase_option_to(None), reason_option_to(None));
    match sel {
        Selector::Failed => (true, vec![], none.0, none.1),
        Selector::Jobs(ids) => (false, ids.iter().map(|j| j.get()).collect(), none.0, none.1),
        Selector::Phase(p) => (false, vec![], phase_to(*p), none.1),
        Selector::Reason(r) => (false, vec![], none.0, reason_to(*r)),
    }
}

/// A job selection from the wire: exactly one of failed, job ids, a phase, a reason.
pub fn selector_from(
    failed: bool,
    ids: Vec<u64>,
    phase: i32,
    reason: i32,
) -> CoordResult<Selector> {
    match (
        failed,
        ids.is_empty(),
        phase_from(phase)?,
        reason_from(reason)?,
    ) {
        (true, true, None, None) => Ok(Selector::Failed),
        (false, false, None, None) => Ok(Selector::Jobs(
            ids.into_iter().map(id).collect::<CoordResult<_>>()?,
        )),
        (false, true, Some(p), None) => Ok(Selector::Phase(p)),
        (false, true, None, Some(r)) => Ok(Selector::Reason(r)),
        _ => Err(CoordError::InvalidArgument(
            "choose exactly one of: failed jobs, job ids, a phase, a reason".into(),
        )),
    }
}

/// A registration from the wire.
pub fn registration_from(r: pb::RegisterRequest) -> WorkerRegistration {
    WorkerRegistration {
        host: r.host,
        pid: r.pid,
        threads: r.threads,
        slurm: r.slurm.into(),
        build: r.build,
        secret_sha256: None,
    }
}

/// A heartbeat answer to the wire.
pub fn lease_check_to(c: LeaseCheck) -> pb::LeaseState {
    pb::LeaseState {
        lease_id: c.lease_id.get(),
        valid: c.valid,
        reason: c.reason,
        expires_at_ms: c.expires_ms.get().max(0) as u64,
    }
}

fn counts_to(c: &StateCounts) -> pb::StateCounts {
    pb::StateCounts {
        group: c.group.clone(),
        pending: c.pending,
        leased: c.leased,
        done: c.done,
        failed: c.failed,
    }
}

fn counts_from(c: pb::StateCounts) -> StateCounts {
    StateCounts {
        group: c.group,
        pending: c.pending,
        leased: c.leased,
        done: c.done,
        failed: c.failed,
    }
}

/// A status summary to the wire.
pub fn status_to(s: &StatusSummary) -> pb::StatusReply {
    pb::StatusReply {
        total: Some(counts_to(&s.jobs)),
        groups: s.groups.iter().map(counts_to).collect(),
        workers_alive: s.workers_alive,
        completions_per_minute: s.completions_per_minute,
        cpu_seconds: s.cpu_seconds,
        wasted_cpu_seconds: s.wasted_cpu_seconds,
        eta_seconds: s.eta_seconds.unwrap_or(-1.0),
        preemptions: s.preemptions,
        expirations: s.expirations,
        attempts: s.attempts,
        reasons: s
            .reasons
            .iter()
            .map(|c| pb::ReasonCount {
                reason: reason_to(c.reason),
                attempts: c.attempts,
            })
            .collect(),
        allocations: s.allocations.iter().map(allocation_count_to).collect(),
    }
}

/// A status summary from the wire.
pub fn status_from(r: pb::StatusReply) -> StatusSummary {
    StatusSummary {
        jobs: counts_from(r.total.unwrap_or_default()),
        groups: r.groups.into_iter().map(counts_from).collect(),
        workers_alive: r.workers_alive,
        completions_per_minute: r.completions_per_minute,
        cpu_seconds: r.cpu_seconds,
        wasted_cpu_seconds: r.wasted_cpu_seconds,
        eta_seconds: (r.eta_seconds >= 0.0).then_some(r.eta_seconds),
        preemptions: r.preemptions,
        expirations: r.expirations,
        attempts: r.attempts,
        reasons: r
            .reasons
            .into_iter()
            .filter_map(|c| {
                Some(ReasonCount {
                    reason: reason_from(c.reason).ok()??,
                    attempts: c.attempts,
                })
            })
            .collect(),
        allocations: r
            .allocations
            .into_iter()
            .filter_map(|c| allocation_count_from(c).ok())
            .collect(),
    }
}

/// A job's history to the wire.
pub fn history_to(h: JobHistory) -> pb::JobHistoryReply {
    pb::JobHistoryReply {
        job_id: h.job_id.get(),
        key: h.key,
        phase: phase_to(h.phase),
        state: h.state.name().to_string(),
        attempts: h.attempts,
        preemptions: h.preemptions,
        expirations: h.expirations,
        last_reason: reason_option_to(h.last_reason),
        last_error: h.last_error.unwrap_or_default(),
        history: h
            .history
            .into_iter()
            .map(|a| pb::Attempt {
                lease_id: a.lease_id.get(),
                attempt: a.attempt,
                worker_id: a.worker_id.get(),
                host: a.host,
                slurm: Some((&a.slurm).into()),
                granted_ms: a.granted_ms,
                ended_ms: a.ended_ms.unwrap_or(0),
                state: a.state.name().to_string(),
                reason: reason_option_to(a.reason),
                message: a.message.unwrap_or_default(),
            })
            .collect(),
    }
}

/// A job's history from the wire.
pub fn history_from(h: pb::JobHistoryReply) -> CoordResult<JobHistory> {
    Ok(JobHistory {
        job_id: id(h.job_id)?,
        key: h.key,
        phase: phase_required(h.phase)?,
        state: state_from(&h.state, JobStatus::parse)?,
        attempts: h.attempts,
        preemptions: h.preemptions,
        expirations: h.expirations,
        last_reason: reason_from(h.last_reason)?,
        last_error: (!h.last_error.is_empty()).then_some(h.last_error),
        history: h
            .history
            .into_iter()
            .map(|a| {
                Ok(AttemptRecord {
                    lease_id: id(a.lease_id)?,
                    attempt: a.attempt,
                    worker_id: id(a.worker_id)?,
                    host: a.host,
                    slurm: a.slurm.into(),
                    granted_ms: a.granted_ms,
                    ended_ms: (a.ended_ms != 0).then_some(a.ended_ms),
                    state: state_from(&a.state, LeaseStatus::parse)?,
                    reason: reason_from(a.reason)?,
                    message: (!a.message.is_empty()).then_some(a.message),
                })
            })
            .collect::<CoordResult<_>>()?,
    })
}

/// A submission summary to the wire.
pub fn submit_to(s: &SubmitSummary) -> pb::SubmitReply {
    pb::SubmitReply {
        campaign_id: s.campaign_id,
        name: s.name.clone(),
        phases: s
            .phases
            .iter()
            .map(|p| pb::PhaseCount {
                phase: phase_to(p.phase),
                total: p.total,
                added: p.added,
            })
            .collect(),
    }
}

/// A submission summary from the wire.
pub fn submit_from(r: pb::SubmitReply) -> CoordResult<SubmitSummary> {
    Ok(SubmitSummary {
        campaign_id: r.campaign_id,
        name: r.name,
        phases: r
            .phases
            .into_iter()
            .map(|p| {
                Ok(PhaseCount {
                    phase: phase_required(p.phase)?,
                    total: p.total,
                    added: p.added,
                })
            })
            .collect::<CoordResult<_>>()?,
    })
}

/// A result row to the wire.
pub fn result_to(r: ResultRecord) -> pb::ResultRow {
    pb::ResultRow {
        job_id: r.job_id.get(),
        job_key: r.job_key,
        phase: phase_to(r.phase),
        result_json: r.result_json,
        blob: r.blob,
        attempt: r.attempt,
        worker_id: r.worker_id.get(),
        provenance: Some((&r.provenance).into()),
        stored_ms: r.stored_ms,
        origin: r.origin.clone(),
        stored_order: 0,
    }
}

/// A result row to the wire with its place in the order results were stored
/// (`ResultsSince`).
pub fn numbered_result_to(order: u64, r: ResultRecord) -> pb::ResultRow {
    pb::ResultRow {
        stored_order: order,
        ..result_to(r)
    }
}

/// A result row from the wire.
pub fn result_from(r: pb::ResultRow) -> CoordResult<ResultRecord> {
    Ok(ResultRecord {
        job_id: id(r.job_id)?,
        job_key: r.job_key,
        phase: phase_required(r.phase)?,
        result_json: r.result_json,
        blob: r.blob,
        attempt: r.attempt,
        worker_id: id(r.worker_id)?,
        provenance: r.provenance.into(),
        stored_ms: r.stored_ms,
        origin: r.origin,
    })
}

/// A worker record to the wire.
pub fn worker_to(w: WorkerRecord) -> pb::WorkerInfo {
    pb::WorkerInfo {
        worker_id: w.worker_id.get(),
        host: w.registration.host,
        pid: w.registration.pid,
        threads: w.registration.threads,
        slurm: Some((&w.registration.slurm).into()),
        last_seen_ms: w.last_seen_ms.max(0) as u64,
        alive: w.alive,
        leases: w.leases,
    }
}

/// A worker record from the wire.
pub fn worker_from(w: pb::WorkerInfo) -> CoordResult<WorkerRecord> {
    Ok(WorkerRecord {
        worker_id: id(w.worker_id)?,
        registration: WorkerRegistration {
            host: w.host,
            pid: w.pid,
            threads: w.threads,
            slurm: w.slurm.into(),
            build: String::new(),
            secret_sha256: None,
        },
        last_seen_ms: w.last_seen_ms as i64,
        alive: w.alive,
        leases: w.leases,
    })
}

/// An allocation state to the wire.
pub fn allocation_state_to(s: AllocationState) -> i32 {
    (match s {
        AllocationState::Submitting => pb::AllocationState::Submitting,
        AllocationState::Queued => pb::AllocationState::Queued,
        AllocationState::Running => pb::AllocationState::Running,
        AllocationState::Ended => pb::AllocationState::Ended,
        AllocationState::Cancelled => pb::AllocationState::Cancelled,
        AllocationState::FailedToStart => pb::AllocationState::FailedToStart,
        AllocationState::SubmitFailed => pb::AllocationState::SubmitFailed,
    }) as i32
}

/// An allocation state from the wire.
pub fn allocation_state_from(v: i32) -> CoordResult<AllocationState> {
    Ok(match pb::AllocationState::try_from(v) {
        Ok(pb::AllocationState::Submitting) => AllocationState::Submitting,
        Ok(pb::AllocationState::Queued) => AllocationState::Queued,
        Ok(pb::AllocationState::Running) => AllocationState::Running,
        Ok(pb::AllocationState::Ended) => AllocationState::Ended,
        Ok(pb::AllocationState::Cancelled) => AllocationState::Cancelled,
        Ok(pb::AllocationState::FailedToStart) => AllocationState::FailedToStart,
        Ok(pb::AllocationState::SubmitFailed) => AllocationState::SubmitFailed,
        Ok(pb::AllocationState::Unspecified) | Err(_) => {
            return Err(CoordError::InvalidArgument(format!(
                "an allocation names its state (got number {v})"
            )))
        }
    })
}

/// An allocation count to the wire.
pub fn allocation_count_to(c: &AllocationCount) -> pb::AllocationCount {
    pb::AllocationCount {
        state: allocation_state_to(c.state),
        count: c.count,
    }
}

/// An allocation count from the wire.
pub fn allocation_count_from(c: pb::AllocationCount) -> CoordResult<AllocationCount> {
    Ok(AllocationCount {
        state: allocation_state_from(c.state)?,
        count: c.count,
    })
}

/// An allocation to the wire.
pub fn allocation_to(a: Allocation) -> pb::Allocation {
    pb::Allocation {
        id: a.id,
        name: a.name,
        slurm_job_id: a.slurm_job_id,
        tasks: a.tasks,
        cpus_per_task: a.cpus_per_task,
        state: allocation_state_to(a.state),
        submitted_ms: a.submitted_ms,
        ended_ms: a.ended_ms,
        message: a.message,
        workers: a.workers,
        leases: a.leases,
    }
}

/// An allocation from the wire.
pub fn allocation_from(a: pb::Allocation) -> CoordResult<Allocation> {
    Ok(Allocation {
        id: a.id,
        name: a.name,
        slurm_job_id: a.slurm_job_id,
        tasks: a.tasks,
        cpus_per_task: a.cpus_per_task,
        state: allocation_state_from(a.state)?,
        submitted_ms: a.submitted_ms,
        ended_ms: a.ended_ms,
        message: a.message,
        workers: a.workers,
        leases: a.leases,
    })
}

/// An allocator's view to the wire.
pub fn allocator_view_to(v: AllocatorView) -> pb::AllocatorViewReply {
    pb::AllocatorViewReply {
        epoch: v.epoch,
        tag: v.tag,
        open: v.open.into_iter().map(allocation_to).collect(),
        failures_in_a_row: v.failures_in_a_row,
        last_failure_ms: v.last_failure_ms,
        by_state: v.by_state.iter().map(allocation_count_to).collect(),
        pending: v.pending,
        leased: v.leased,
        any_finished: v.any_finished,
    }
}

/// An allocator's view from the wire.
pub fn allocator_view_from(v: pb::AllocatorViewReply) -> CoordResult<AllocatorView> {
    Ok(AllocatorView {
        epoch: v.epoch,
        tag: v.tag,
        open: v
            .open
            .into_iter()
            .map(allocation_from)
            .collect::<CoordResult<_>>()?,
        failures_in_a_row: v.failures_in_a_row,
        last_failure_ms: v.last_failure_ms,
        by_state: v
            .by_state
            .into_iter()
            .map(allocation_count_from)
            .collect::<CoordResult<_>>()?,
        pending: v.pending,
        leased: v.leased,
        any_finished: v.any_finished,
    })
}
