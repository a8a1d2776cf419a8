//! The one conversion module between protobuf messages and the coordinator's records.

use goodbody_proto::v1 as pb;

use crate::records::{
    LeaseCheck, LeaseGrant, PhaseCount, Provenance, ResultRecord, SlurmIds, StateCounts, StatusSummary, SubmitSummary,
    WorkerRecord, WorkerRegistration,
};

/// SLURM ids from the wire.
pub fn slurm_from(s: Option<pb::Slurm>) -> SlurmIds {
    let s = s.unwrap_or_default();
    SlurmIds { job_id: s.job_id, array_job_id: s.array_job_id, array_task_id: s.array_task_id, restart_count: s.restart_count }
}

/// SLURM ids to the wire.
pub fn slurm_to(s: &SlurmIds) -> pb::Slurm {
    pb::Slurm {
        job_id: s.job_id.clone(),
        array_job_id: s.array_job_id.clone(),
        array_task_id: s.array_task_id.clone(),
        restart_count: s.restart_count,
    }
}

/// A registration from the wire.
pub fn registration_from(r: pb::RegisterRequest) -> WorkerRegistration {
    WorkerRegistration { host: r.host, pid: r.pid, slots: r.slots, slurm: slurm_from(r.slurm), build: r.build }
}

/// A lease to the wire.
pub fn lease_to(g: LeaseGrant) -> pb::Lease {
    pb::Lease {
        lease_id: g.lease_id,
        job_id: g.job_id,
        job_key: g.identity,
        attempt: g.attempt,
        spec_json: g.spec_json,
        checkpoint: g.checkpoint,
        expires_at_ms: g.expires_ms.max(0) as u64,
        campaign_seed: g.campaign_seed,
    }
}

/// A heartbeat answer to the wire.
pub fn lease_check_to(c: LeaseCheck) -> pb::LeaseState {
    pb::LeaseState { lease_id: c.lease_id, valid: c.valid, reason: c.reason, expires_at_ms: c.expires_ms.max(0) as u64 }
}

/// Provenance from the wire.
pub fn provenance_from(p: Option<pb::Provenance>) -> Provenance {
    let p = p.unwrap_or_default();
    Provenance { host: p.host, slurm: slurm_from(p.slurm), cpu_seconds: p.cpu_seconds, wall_seconds: p.wall_seconds, build: p.build }
}

/// Provenance to the wire.
pub fn provenance_to(p: &Provenance) -> pb::Provenance {
    pb::Provenance {
        host: p.host.clone(),
        slurm: Some(slurm_to(&p.slurm)),
        cpu_seconds: p.cpu_seconds,
        wall_seconds: p.wall_seconds,
        build: p.build.clone(),
    }
}

fn counts_to(c: &StateCounts) -> pb::StateCounts {
    pb::StateCounts { group: c.group.clone(), pending: c.pending, leased: c.leased, done: c.done, failed: c.failed }
}

fn counts_from(c: pb::StateCounts) -> StateCounts {
    StateCounts { group: c.group, pending: c.pending, leased: c.leased, done: c.done, failed: c.failed }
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
    }
}

/// A submission summary to the wire.
pub fn submit_to(s: &SubmitSummary) -> pb::SubmitReply {
    pb::SubmitReply {
        campaign_id: s.campaign_id,
        name: s.name.clone(),
        phases: s.phases.iter().map(|p| pb::PhaseCount { phase: p.phase.clone(), total: p.total, added: p.added }).collect(),
    }
}

/// A submission summary from the wire.
pub fn submit_from(r: pb::SubmitReply) -> SubmitSummary {
    SubmitSummary {
        campaign_id: r.campaign_id,
        name: r.name,
        phases: r.phases.into_iter().map(|p| PhaseCount { phase: p.phase, total: p.total, added: p.added }).collect(),
    }
}

/// A result row to the wire.
pub fn result_to(r: ResultRecord) -> pb::ResultRow {
    pb::ResultRow {
        job_id: r.job_id,
        job_key: r.job_key,
        phase: r.phase,
        result_json: r.result_json,
        blob: r.blob,
        attempt: r.attempt,
        worker_id: r.worker_id,
        provenance: Some(provenance_to(&r.provenance)),
    }
}

/// A result row from the wire.
pub fn result_from(r: pb::ResultRow) -> ResultRecord {
    ResultRecord {
        job_id: r.job_id,
        job_key: r.job_key,
        phase: r.phase,
        result_json: r.result_json,
        blob: r.blob,
        attempt: r.attempt,
        worker_id: r.worker_id,
        provenance: provenance_from(r.provenance),
    }
}

/// A worker record to the wire.
pub fn worker_to(w: WorkerRecord) -> pb::WorkerInfo {
    pb::WorkerInfo {
        worker_id: w.worker_id,
        host: w.registration.host,
        pid: w.registration.pid,
        slots: w.registration.slots,
        slurm: Some(slurm_to(&w.registration.slurm)),
        last_seen_ms: w.last_seen_ms.max(0) as u64,
        alive: w.alive,
        leases: w.leases,
    }
}

/// A worker record from the wire.
pub fn worker_from(w: pb::WorkerInfo) -> WorkerRecord {
    WorkerRecord {
        worker_id: w.worker_id,
        registration: WorkerRegistration {
            host: w.host,
            pid: w.pid,
            slots: w.slots,
            slurm: slurm_from(w.slurm),
            build: String::new(),
        },
        last_seen_ms: w.last_seen_ms as i64,
        alive: w.alive,
        leases: w.leases,
    }
}
