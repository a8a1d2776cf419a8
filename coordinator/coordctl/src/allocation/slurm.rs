//! The three SLURM commands `coordctl alloc` runs — `squeue`, `sbatch`, `scancel` — and
//! what their output says. Each runs through the coordinator's one SLURM call
//! ([`goodbody_coordinator::slurm::call`]: no shell, a time limit), and is counted.

use std::collections::BTreeMap;
use std::path::PathBuf;

use goodbody_coordinator::slurm::call;
use serde::Serialize;

/// SLURM commands this allocator ran (each counted before it runs, failed or not).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Calls {
    /// `sbatch` calls.
    pub sbatch: u64,
    /// `squeue` calls.
    pub squeue: u64,
    /// `scancel` calls.
    pub scancel: u64,
}

/// One array's tasks in SLURM's queue.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Queued {
    /// The array job id.
    pub slurm_job_id: String,
    /// Tasks running (or configuring, or suspended).
    pub running: u32,
    /// Ids of the tasks waiting.
    pub queued: Vec<u32>,
    /// Why the waiting tasks wait (SLURM's reason), if any does.
    pub reason: Option<String>,
}

/// The `squeue -h -r -o '%F|%K|%j|%T|%r'` lines, by job name. A task that is completing
/// counts as neither running nor queued: it is on its way out.
pub fn parse_squeue(out: &str) -> BTreeMap<String, Queued> {
    let mut by_name: BTreeMap<String, Queued> = BTreeMap::new();
    for line in out.lines() {
        let f: Vec<&str> = line.trim().split('|').collect();
        let [job, task, name, state, reason] = f[..] else {
            continue;
        };
        let q = by_name.entry(name.to_string()).or_default();
        q.slurm_job_id = job.to_string();
        match state {
            "PENDING" | "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED" => {
                if let Ok(t) = task.parse() {
                    q.queued.push(t);
                }
                if q.reason.is_none() && !reason.is_empty() && reason != "None" {
                    q.reason = Some(reason.to_string());
                }
            }
            "RUNNING" | "CONFIGURING" | "SUSPENDED" | "RESIZING" | "SIGNALING" | "STAGE_OUT" => {
                q.running += 1;
            }
            _ => {}
        }
    }
    by_name
}

/// What every array is submitted with.
#[derive(Debug, Clone)]
pub struct Submission {
    /// The batch script.
    pub script: PathBuf,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--time`.
    pub time: Option<String>,
    /// `--cpus-per-task`.
    pub cpus_per_task: u32,
    /// The variables the workers need (`GOODBODY_COORDINATOR`, `GOODBODY_TOKEN_FILE`),
    /// exported on top of the allocator's environment (`--export=ALL,...`).
    pub export: Vec<(String, String)>,
    /// Further `sbatch` arguments, as given.
    pub extra: Vec<String>,
}

impl Submission {
    /// The `sbatch` arguments of one array named `name` with `tasks` tasks.
    pub fn args(&self, name: &str, tasks: u32) -> Vec<String> {
        let mut a = vec![
            "--parsable".to_string(),
            format!("--job-name={name}"),
            format!("--array=0-{}", tasks.saturating_sub(1)),
            format!("--cpus-per-task={}", self.cpus_per_task),
        ];
        if let Some(p) = &self.partition {
            a.push(format!("--partition={p}"));
        }
        if let Some(acc) = &self.account {
            a.push(format!("--account={acc}"));
        }
        if let Some(t) = &self.time {
            a.push(format!("--time={t}"));
        }
        let vars: Vec<String> = self
            .export
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        a.push(format!(
            "--export=ALL{}",
            vars.iter().map(|v| format!(",{v}")).collect::<String>()
        ));
        a.extend(self.extra.iter().cloned());
        a.push(self.script.display().to_string());
        a
    }
}

/// The SLURM side of the allocator.
#[derive(Debug, Default)]
pub struct Slurm {
    /// Calls made so far.
    pub calls: Calls,
}

impl Slurm {
    /// Our arrays in SLURM's queue, by job name: one `squeue` for all of them.
    pub async fn queue(&mut self, names: &[&str]) -> Result<BTreeMap<String, Queued>, String> {
        self.calls.squeue += 1;
        let names = format!("--name={}", names.join(","));
        call("squeue", &["-h", "-r", &names, "-o", "%F|%K|%j|%T|%r"])
            .await
            .map(|out| parse_squeue(&out))
    }

    /// Submits one array; returns SLURM's job id.
    pub async fn submit(
        &mut self,
        s: &Submission,
        name: &str,
        tasks: u32,
    ) -> Result<String, String> {
        self.calls.sbatch += 1;
        let args = s.args(name, tasks);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = call("sbatch", &args).await?;
        // --parsable prints "jobid" or "jobid;cluster".
        let id = out.trim().split(';').next().unwrap_or("").to_string();
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!("sbatch printed no job id: {:?}", out.trim()));
        }
        Ok(id)
    }

    /// Cancels the named tasks (`JOB_[a-b]` specs), all in one `scancel`.
    pub async fn cancel(&mut self, specs: &[String]) -> Result<(), String> {
        self.calls.scancel += 1;
        let args: Vec<&str> = specs.iter().map(String::as_str).collect();
        call("scancel", &args).await.map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_give_running_and_queued_tasks_per_array() {
        let out =
            "47|4|goodbody-ab12-3|PENDING|Resources\n47|5|goodbody-ab12-3|PENDING|Resources\n\
                   47|0|goodbody-ab12-3|RUNNING|None\n47|1|goodbody-ab12-3|COMPLETING|None\n\
                   52|0|goodbody-ab12-4|PENDING|PartitionDown\nnot a line\n";
        let q = parse_squeue(out);
        let a = &q["goodbody-ab12-3"];
        assert_eq!(
            (
                a.slurm_job_id.as_str(),
                a.running,
                a.queued.as_slice(),
                a.reason.as_deref()
            ),
            ("47", 1, &[4, 5][..], Some("Resources"))
        );
        assert_eq!(
            q["goodbody-ab12-4"].reason.as_deref(),
            Some("PartitionDown")
        );
        assert_eq!(q.len(), 2);
    }

    #[test]
    fn sbatch_arguments_carry_every_limit_and_the_workers_environment() {
        let s = Submission {
            script: "w.sbatch".into(),
            partition: Some("short".into()),
            account: Some("lab".into()),
            time: Some("01:00:00".into()),
            cpus_per_task: 4,
            export: vec![("GOODBODY_COORDINATOR".into(), "http://h:1".into())],
            extra: vec!["--mem=2G".into()],
        };
        assert_eq!(
            s.args("goodbody-x-1", 8),
            [
                "--parsable",
                "--job-name=goodbody-x-1",
                "--array=0-7",
                "--cpus-per-task=4",
                "--partition=short",
                "--account=lab",
                "--time=01:00:00",
                "--export=ALL,GOODBODY_COORDINATOR=http://h:1",
                "--mem=2G",
                "w.sbatch"
            ]
        );
    }
}
