//! Turning stored results into tables (`coordctl export`): one row per job, the
//! columns design.md fixes, then provenance columns; each column with its type, which
//! the Parquet file (`parquet.rs`) keeps and CSV and JSON show as text.

pub mod parquet;
pub mod read;

use goodbody_common::job::{JobOutput, Phase};
use serde_json::{json, Value};

use goodbody_coordinator::records::ResultRecord;

/// What to export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum What {
    /// Per-design sweep metrics.
    Sweep,
    /// Per-run training results.
    Training,
    /// Per-run co-optimization results.
    Coopt,
    /// The DTW progression of every co-optimization run.
    Dtw,
    /// Per-design sweep metrics under the general model (other bodies and worlds).
    GeneralSweep,
    /// Per-run training results under the general model.
    GeneralTraining,
    /// Per-run co-optimization results under the general model.
    GeneralCoopt,
    /// Every stored result of every phase as it is stored (the job's key, its phase, its
    /// output's JSON and binary side-car in hex), with provenance: the archive a report
    /// is rebuilt from (`coordctl report --merge`, `coordctl verify`), where the other
    /// tables keep only the columns people read.
    Results,
}

impl What {
    /// The phase whose results feed this table; `None` for every phase.
    pub fn phase(self) -> Option<Phase> {
        match self {
            What::Sweep | What::GeneralSweep => Some(Phase::Sweep),
            What::Training | What::GeneralTraining => Some(Phase::Training),
            What::Coopt | What::Dtw | What::GeneralCoopt => Some(Phase::Coopt),
            What::Results => None,
        }
    }
}

/// What a column holds (every column may also hold nothing: an empty cell, a null).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    /// A whole number.
    Int,
    /// A floating-point number.
    Float,
    /// True or false.
    Bool,
    /// Text (UTF-8).
    Text,
}

use ColumnType::{Bool, Float, Int, Text};

/// A table: column names and types, and rows of JSON values (null = empty cell).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Column types, one per name.
    pub types: Vec<ColumnType>,
    /// One row per result (or per design a sweep result delivers), cells in column order.
    pub rows: Vec<Vec<Value>>,
}

const PROVENANCE: [(&str, ColumnType); 16] = [
    ("job_id", Int),
    ("worker", Int),
    ("host", Text),
    ("attempt", Int),
    ("cpu_seconds", Float),
    ("wall_seconds", Float),
    ("slurm_job_id", Text),
    ("slurm_array_job_id", Text),
    ("slurm_array_task_id", Text),
    ("slurm_restart_count", Int),
    ("build", Text),
    ("cpu", Text),
    ("isa", Text),
    ("stored_ms", Int),
    ("origin", Text),
    ("job_key", Text),
];

/// The sweep table: design.md's columns, then the simulation setting (`dt`, `steps`), which
/// tells apart the rows of one design swept under several settings (`[sweep] settings`).
const SWEEP: [(&str, ColumnType); 14] = [
    ("design", Int),
    ("l1x", Float),
    ("l1y", Float),
    ("l2x", Float),
    ("l2y", Float),
    ("g0", Int),
    ("g1", Int),
    ("g2", Int),
    ("g3", Int),
    ("g4", Int),
    ("m_l", Float),
    ("m_ci", Float),
    ("dt", Float),
    ("steps", Int),
];

/// A training run. `evals_to_success` is the run's protocol's statistic (the reference's:
/// the first step whose best candidate solves all four); under the reference protocol
/// `first_candidate_success` is the prose's statistic beside it and `censored_as` what a
/// run without success counts as (500); both are empty for prose runs.
const TRAINING: [(&str, ColumnType); 13] = [
    ("design", Int),
    ("method", Text),
    ("seed", Int),
    ("evaluations", Int),
    ("evals_to_success", Int),
    ("censored", Bool),
    ("best_loss", Float),
    ("w1", Float),
    ("w2", Float),
    ("first_candidate_success", Int),
    ("censored_as", Int),
    ("steps", Int),
    ("stop_reason", Text),
];

/// The body and the policy of a genome: six values for `coopt`, the two weights only for
/// `baseline` (its body is fixed, left empty).
const GENOME: [(&str, ColumnType); 6] = [
    ("l1x", Float),
    ("l1y", Float),
    ("l2x", Float),
    ("l2y", Float),
    ("w1", Float),
    ("w2", Float),
];

/// A co-optimization run's final body swept over the weight grid (empty when the job did
/// not ask for it): its `M_L`, `M_CI` and `g_0..g_4`.
const FINAL_BODY: [(&str, ColumnType); 7] = [
    ("final_m_l", Float),
    ("final_m_ci", Float),
    ("final_g0", Int),
    ("final_g1", Int),
    ("final_g2", Int),
    ("final_g3", Int),
    ("final_g4", Int),
];

/// A co-optimization run: `evals_to_success` the first candidate to solve all four,
/// `best_candidate_success` the reference's statistic (the first step whose best
/// candidate does), `censored_as` what a run without it counts as.
const COOPT: [(&str, ColumnType); 7] = [
    ("variant", Text),
    ("seed", Int),
    ("evaluations", Int),
    ("evals_to_success", Int),
    ("censored", Bool),
    ("best_candidate_success", Int),
    ("censored_as", Int),
];

/// A general sweep's design: its sensors as `x y` pairs joined by `;`, sensor 1 first;
/// `g` as `g_0..g_K` joined by spaces (no commas: CSV cells stay unquoted).
const GENERAL_SWEEP: [(&str, ColumnType); 10] = [
    ("design", Int),
    ("sensors", Text),
    ("environments", Int),
    ("weights", Int),
    ("policies", Int),
    ("g", Text),
    ("m_l", Float),
    ("m_ci", Float),
    ("dt", Float),
    ("steps", Int),
];

/// A general training run; `best_weights` joined by spaces, one per synapse.
const GENERAL_TRAINING: [(&str, ColumnType); 10] = [
    ("design", Int),
    ("sensors", Text),
    ("environments", Int),
    ("method", Text),
    ("seed", Int),
    ("evaluations", Int),
    ("evals_to_success", Int),
    ("censored", Bool),
    ("best_loss", Float),
    ("best_weights", Text),
];

/// A general co-optimization run; `best_genome` joined by spaces (the body's `2N`
/// coordinates, then the weights; the weights only for `baseline`).
const GENERAL_COOPT: [(&str, ColumnType); 7] = [
    ("variant", Text),
    ("seed", Int),
    ("environments", Int),
    ("evaluations", Int),
    ("evals_to_success", Int),
    ("censored", Bool),
    ("best_genome", Text),
];

const DTW: [(&str, ColumnType); 4] = [
    ("variant", Text),
    ("seed", Int),
    ("evaluation", Int),
    ("score", Float),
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
        json!(p.build),
        json!(p.cpu),
        json!(p.isa),
        json!(r.stored_ms),
        json!(r.origin),
        json!(r.job_key),
    ]
}

/// Decodes a stored result.
pub fn output_of(r: &ResultRecord) -> anyhow::Result<JobOutput> {
    serde_json::from_str(&r.result_json)
        .map_err(|e| anyhow::anyhow!("stored result of job {} is unreadable: {e}", r.job_id))
}

/// The results archive: the stored forms, before the provenance columns.
const RESULTS: [(&str, ColumnType); 3] = [("phase", Text), ("payload", Text), ("blob", Text)];

/// Bytes as lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes
        .iter()
        .fold(String::with_capacity(2 * bytes.len()), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// The archive of `records` ([`What::Results`]), in job order, provenance always.
fn archive(records: &[ResultRecord]) -> Table {
    let columns = [RESULTS.as_slice(), PROVENANCE.as_slice()].concat();
    Table {
        header: columns.iter().map(|(n, _)| n.to_string()).collect(),
        types: columns.iter().map(|(_, t)| *t).collect(),
        rows: records
            .iter()
            .map(|r| {
                let mut row = vec![
                    json!(r.phase.name()),
                    json!(r.result_json),
                    json!(hex(&r.blob)),
                ];
                row.extend(provenance(r));
                row
            })
            .collect(),
    }
}

/// Builds the table of `what` from results (other phases are skipped).
pub fn table(what: What, records: &[ResultRecord], with_provenance: bool) -> anyhow::Result<Table> {
    let mut columns: Vec<(&str, ColumnType)> = match what {
        What::Results => return Ok(archive(records)),
        What::Sweep => SWEEP.to_vec(),
        What::Training => TRAINING.to_vec(),
        What::Coopt => [COOPT.as_slice(), GENOME.as_slice(), FINAL_BODY.as_slice()].concat(),
        What::Dtw => [DTW.as_slice(), GENOME.as_slice()].concat(),
        What::GeneralSweep => GENERAL_SWEEP.to_vec(),
        What::GeneralTraining => GENERAL_TRAINING.to_vec(),
        What::GeneralCoopt => GENERAL_COOPT.to_vec(),
    };
    if with_provenance {
        columns.extend(PROVENANCE);
    }
    let header = columns.iter().map(|(name, _)| name.to_string()).collect();
    let types = columns.iter().map(|(_, t)| *t).collect();
    let mut rows = Vec::new();
    // Parsing the stored outputs is most of the work (the paper's 262,440 training
    // results are 270 MB of JSON): done on every core, in order.
    let records: Vec<&ResultRecord> = records
        .iter()
        .filter(|r| Some(r.phase) == what.phase())
        .collect();
    let outputs: Vec<JobOutput> = {
        use rayon::prelude::*;
        records
            .par_iter()
            .map(|r| output_of(r))
            .collect::<anyhow::Result<_>>()?
    };
    for (r, out) in records.into_iter().zip(outputs) {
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
                    let mut v = vec![
                        json!(s.design),
                        json!(s.l1.x),
                        json!(s.l1.y),
                        json!(s.l2.x),
                        json!(s.l2.y),
                    ];
                    v.extend(s.g.iter().map(|g| json!(g)));
                    v.extend([
                        json!(s.m_l),
                        json!(s.m_ci),
                        json!(s.params.dt),
                        json!(s.params.steps),
                    ]);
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
                json!(t.result.first_candidate_success),
                json!(t.result.censored_as),
                json!(t.result.steps),
                serde_json::to_value(t.result.stop_reason)?,
            ]],
            (What::Coopt, JobOutput::Coopt(c)) => vec![{
                let mut v = vec![
                    json!(c.variant.name()),
                    json!(c.seed),
                    json!(c.result.evaluations),
                    json!(c.result.evals_to_success),
                    json!(c.result.censored),
                    json!(c.result.best_candidate_success(4)),
                    json!(c.result.censored_as),
                ];
                v.extend(genome(&c.result.best_genome));
                match &c.final_body {
                    Some(b) => {
                        v.extend([json!(b.m_l), json!(b.m_ci)]);
                        v.extend(b.g.iter().map(|g| json!(g)));
                    }
                    None => v.extend(vec![Value::Null; FINAL_BODY.len()]),
                }
                v
            }],
            (What::Dtw, JobOutput::Coopt(c)) => c
                .result
                .dtw
                .iter()
                .map(|d| {
                    let mut v = vec![
                        json!(c.variant.name()),
                        json!(c.seed),
                        json!(d.evaluation),
                        json!(d.score),
                    ];
                    v.extend(genome(&d.genome));
                    v
                })
                .collect(),
            (What::GeneralSweep, JobOutput::GeneralSweep(s)) => {
                let sensors: Vec<String> =
                    s.sensors.iter().map(|[x, y]| format!("{x} {y}")).collect();
                let g: Vec<String> = s.g.iter().map(|g| g.to_string()).collect();
                vec![vec![
                    json!(s.design),
                    json!(sensors.join(";")),
                    json!(s.model.environments()),
                    json!(s.model.weights()),
                    json!(s.policies),
                    json!(g.join(" ")),
                    json!(s.m_l),
                    json!(s.m_ci),
                    json!(s.params.dt),
                    json!(s.params.steps),
                ]]
            }
            (What::GeneralTraining, JobOutput::GeneralTraining(t)) => {
                let sensors: Vec<String> =
                    t.sensors.iter().map(|[x, y]| format!("{x} {y}")).collect();
                let w: Vec<String> = t
                    .result
                    .best_weights
                    .iter()
                    .map(|w| w.to_string())
                    .collect();
                vec![vec![
                    json!(t.design),
                    json!(sensors.join(";")),
                    json!(t.model.environments()),
                    json!(t.method.name()),
                    json!(t.seed),
                    json!(t.result.evaluations),
                    json!(t.result.evals_to_success),
                    json!(t.result.censored),
                    json!(t.result.best_loss),
                    json!(w.join(" ")),
                ]]
            }
            (What::GeneralCoopt, JobOutput::GeneralCoopt(c)) => {
                let g: Vec<String> = c.result.best_genome.iter().map(|v| v.to_string()).collect();
                vec![vec![
                    json!(c.variant.name()),
                    json!(c.seed),
                    json!(c.model.environments()),
                    json!(c.result.evaluations),
                    json!(c.result.evals_to_success),
                    json!(c.result.censored),
                    json!(g.join(" ")),
                ]]
            }
            // The paper's and the general model's results have their own tables (the DTW
            // progression of general runs is in their stored results only).
            (What::Coopt | What::Dtw, JobOutput::GeneralCoopt(_))
            | (What::GeneralCoopt, JobOutput::Coopt(_)) => Vec::new(),
            (What::Sweep, JobOutput::GeneralSweep(_))
            | (What::GeneralSweep, JobOutput::Sweep(_))
            | (What::Training, JobOutput::GeneralTraining(_))
            | (What::GeneralTraining, JobOutput::Training(_)) => Vec::new(),
            _ => anyhow::bail!(
                "job {} of phase {} holds a {:?} result",
                r.job_id,
                r.phase,
                out.phase()
            ),
        };
        if with_provenance {
            for row in new_rows.iter_mut() {
                row.extend(provenance(r));
            }
        }
        rows.extend(new_rows);
    }
    if matches!(what, What::Sweep | What::GeneralSweep) {
        // Mirror designs arrive with their partners; list designs in index order.
        rows.sort_by_key(|r| r.first().and_then(Value::as_u64));
    }
    Ok(Table {
        header,
        types,
        rows,
    })
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) if s.contains([',', '"', '\n']) => {
            format!("\"{}\"", s.replace('"', "\"\""))
        }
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
                .map(|row| {
                    Value::Object(
                        self.header
                            .iter()
                            .cloned()
                            .zip(row.iter().cloned())
                            .collect(),
                    )
                })
                .collect(),
        )
    }
}
