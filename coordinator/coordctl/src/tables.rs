//! Turning stored results into tables (`coordctl export`): one row per job, the
//! columns design.md fixes, then provenance columns.

use goodbody_common::job::{JobOutput, Phase};
use serde_json::{json, Value};

use goodbody_coordinator::records::ResultRecord;

/// What to export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum What {
    /// Per-design sweep metrics.
    Sweep,
    /// Per-run training results.
    Training,
    /// Per-run co-optimization results.
    Coopt,
    /// The DTW progression of every co-optimization run.
    Dtw,
}

impl What {
    /// The phase whose results feed this table.
    pub fn phase(self) -> Phase {
        match self {
            What::Sweep => Phase::Sweep,
            What::Training => Phase::Training,
            What::Coopt | What::Dtw => Phase::Coopt,
        }
    }
}

/// A table: column names and rows of JSON values (null = empty cell).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<Value>>,
}

const PROVENANCE: [&str; 10] = [
    "job_id",
    "worker",
    "host",
    "attempt",
    "cpu_seconds",
    "wall_seconds",
    "slurm_job_id",
    "slurm_array_job_id",
    "slurm_array_task_id",
    "slurm_restart_count",
];

fn provenance(r: &ResultRecord) -> Vec<Value> {
    let p = &r.provenance;
    vec![
        json!(r.job_id),
        json!(r.worker_id),
        json!(p.host),
        json!(r.attempt),
        json!(p.cpu_seconds),
        json!(p.wall_seconds),
        json!(p.slurm.job_id),
        json!(p.slurm.array_job_id),
        json!(p.slurm.array_task_id),
        json!(p.slurm.restart_count),
    ]
}

/// Decodes a stored result.
pub fn output_of(r: &ResultRecord) -> anyhow::Result<JobOutput> {
    serde_json::from_str(&r.result_json).map_err(|e| anyhow::anyhow!("stored result of job {} is unreadable: {e}", r.job_id))
}

/// Builds the table of `what` from results (other phases are skipped).
pub fn table(what: What, records: &[ResultRecord], with_provenance: bool) -> anyhow::Result<Table> {
    let mut header: Vec<String> = match what {
        What::Sweep => ["design", "l1x", "l1y", "l2x", "l2y", "g0", "g1", "g2", "g3", "g4", "m_l", "m_ci"].map(String::from).to_vec(),
        What::Training => {
            ["design", "method", "seed", "evaluations", "evals_to_success", "censored", "best_loss", "w1", "w2"].map(String::from).to_vec()
        }
        What::Coopt => ["variant", "seed", "evaluations", "evals_to_success", "censored", "l1x", "l1y", "l2x", "l2y", "w1", "w2"]
            .map(String::from)
            .to_vec(),
        What::Dtw => ["variant", "seed", "evaluation", "score", "l1x", "l1y", "l2x", "l2y", "w1", "w2"].map(String::from).to_vec(),
    };
    if with_provenance {
        header.extend(PROVENANCE.map(String::from));
    }
    let mut rows = Vec::new();
    for r in records.iter().filter(|r| r.phase == what.phase()) {
        let out = output_of(r)?;
        // A genome in the columns of the body and the policy: six values for `coopt`;
        // two (the weights) for `baseline`, whose body is fixed and left empty.
        let genome = |g: &[f64]| -> Vec<Value> {
            let mut cells = vec![Value::Null; 6];
            for (cell, v) in cells[6 - g.len().min(6)..].iter_mut().zip(g) {
                *cell = json!(v);
            }
            cells
        };
        let mut new_rows: Vec<Vec<Value>> = match (what, &out) {
            (What::Sweep, JobOutput::Sweep(s)) => s
                .clone()
                .expand()
                .into_iter()
                .map(|s| {
                    let mut v = vec![json!(s.design), json!(s.l1.x), json!(s.l1.y), json!(s.l2.x), json!(s.l2.y)];
                    v.extend(s.g.iter().map(|g| json!(g)));
                    v.extend([json!(s.m_l), json!(s.m_ci)]);
                    v
                })
                .collect(),
            (What::Training, JobOutput::Training(t)) => vec![vec![
                json!(t.design),
                json!(t.method.name()),
                json!(t.seed),
                json!(t.result.evaluations),
                json!(t.result.evals_to_success),
                json!(t.result.censored),
                json!(t.result.best_loss),
                json!(t.result.best_weights[0]),
                json!(t.result.best_weights[1]),
            ]],
            (What::Coopt, JobOutput::Coopt(c)) => vec![{
                let mut v = vec![
                    json!(c.variant.name()),
                    json!(c.seed),
                    json!(c.result.evaluations),
                    json!(c.result.evals_to_success),
                    json!(c.result.censored),
                ];
                v.extend(genome(&c.result.best_genome));
                v
            }],
            (What::Dtw, JobOutput::Coopt(c)) => c
                .result
                .dtw
                .iter()
                .map(|d| {
                    let mut v = vec![json!(c.variant.name()), json!(c.seed), json!(d.evaluation), json!(d.score)];
                    v.extend(genome(&d.genome));
                    v
                })
                .collect(),
            _ => anyhow::bail!("job {} of phase {} holds a {:?} result", r.job_id, r.phase, out.phase()),
        };
        if with_provenance {
            for row in new_rows.iter_mut() {
                row.extend(provenance(r));
            }
        }
        rows.extend(new_rows);
    }
    if matches!(what, What::Sweep) {
        // Mirror designs arrive with their partners; list designs in index order.
        rows.sort_by_key(|r| r.first().and_then(Value::as_u64));
    }
    Ok(Table { header, rows })
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) if s.contains([',', '"', '\n']) => format!("\"{}\"", s.replace('"', "\"\"")),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

impl Table {
    /// CSV with a header line.
    pub fn to_csv(&self) -> String {
        let mut s = self.header.join(",");
        s.push('\n');
        for row in &self.rows {
            s.push_str(&row.iter().map(cell).collect::<Vec<_>>().join(","));
            s.push('\n');
        }
        s
    }

    /// A JSON array of objects keyed by column.
    pub fn to_json(&self) -> Value {
        Value::Array(
            self.rows
                .iter()
                .map(|row| Value::Object(self.header.iter().cloned().zip(row.iter().cloned()).collect()))
                .collect(),
        )
    }
}
