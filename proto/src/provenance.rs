//! Who computed a result: the worker's host, its SLURM allocation, the time the job
//! took and the build. One type for both ends, converted to and from protobuf here.

use serde::Serialize;

use crate::v1 as pb;

/// SLURM identity of a worker's allocation (empty strings outside SLURM).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct SlurmIds {
    /// `SLURM_JOB_ID`.
    pub job_id: String,
    /// `SLURM_ARRAY_JOB_ID`.
    pub array_job_id: String,
    /// `SLURM_ARRAY_TASK_ID`.
    pub array_task_id: String,
    /// `SLURM_RESTART_COUNT`.
    pub restart_count: u32,
}

impl SlurmIds {
    /// Reads the SLURM environment variables of this process.
    pub fn from_env() -> Self {
        let get = |k: &str| std::env::var(k).unwrap_or_default();
        Self {
            job_id: get("SLURM_JOB_ID"),
            array_job_id: get("SLURM_ARRAY_JOB_ID"),
            array_task_id: get("SLURM_ARRAY_TASK_ID"),
            restart_count: get("SLURM_RESTART_COUNT").parse().unwrap_or(0),
        }
    }
}

/// The machine's host name (the kernel's; "unknown" when it cannot be read).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Provenance of a result.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Provenance {
    /// The host the worker ran on.
    pub host: String,
    /// SLURM identity.
    pub slurm: SlurmIds,
    /// CPU seconds the job took (summed over its attempts' checkpoints once stored).
    pub cpu_seconds: f64,
    /// Wall seconds of the final attempt.
    pub wall_seconds: f64,
    /// The build that computed it (`goodbody VERSION COMMIT`, see the worker's
    /// `build_info`).
    pub build: String,
    /// The CPU's model name, as `/proc/cpuinfo` gives it (empty when unknown).
    pub cpu: String,
    /// The kernel's instruction-set build the worker ran (`avx512`, `avx2`, `baseline`).
    pub isa: String,
}

impl From<Option<pb::Slurm>> for SlurmIds {
    fn from(s: Option<pb::Slurm>) -> Self {
        let s = s.unwrap_or_default();
        Self {
            job_id: s.job_id,
            array_job_id: s.array_job_id,
            array_task_id: s.array_task_id,
            restart_count: s.restart_count,
        }
    }
}

impl From<&SlurmIds> for pb::Slurm {
    fn from(s: &SlurmIds) -> Self {
        pb::Slurm {
            job_id: s.job_id.clone(),
            array_job_id: s.array_job_id.clone(),
            array_task_id: s.array_task_id.clone(),
            restart_count: s.restart_count,
        }
    }
}

impl From<Option<pb::Provenance>> for Provenance {
    fn from(p: Option<pb::Provenance>) -> Self {
        let p = p.unwrap_or_default();
        Self {
            host: p.host,
            slurm: p.slurm.into(),
            cpu_seconds: p.cpu_seconds,
            wall_seconds: p.wall_seconds,
            build: p.build,
            cpu: p.cpu,
            isa: p.isa,
        }
    }
}

impl From<&Provenance> for pb::Provenance {
    fn from(p: &Provenance) -> Self {
        pb::Provenance {
            host: p.host.clone(),
            slurm: Some((&p.slurm).into()),
            cpu_seconds: p.cpu_seconds,
            wall_seconds: p.wall_seconds,
            build: p.build.clone(),
            cpu: p.cpu.clone(),
            isa: p.isa.clone(),
        }
    }
}
