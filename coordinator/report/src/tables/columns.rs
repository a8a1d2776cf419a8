//! Every table's columns, each with its name, its type and how a row's source gives its
//! cell: one list owns all three, so a name can never drift from the value beside it
//! (they were declared apart and pushed by position before).

use goodbody_common::job::coopt::{CooptOutput, DtwPoint, Variant};
use goodbody_common::job::general::{
    GeneralCooptOutput, GeneralSweepOutput, GeneralTrainingOutput,
};
use goodbody_common::job::{SweepOutput, TrainingOutput};
use goodbody_common::optim::{Method, StopReason};
use serde_json::{json, Value};

use goodbody_coordinator::records::ResultRecord;

use super::{hex, ColumnType};
use ColumnType::{Bool, Float, Int, Text};

/// One column of a table whose rows come from an `S`.
pub struct Column<S> {
    /// The column's name in the header.
    pub name: &'static str,
    /// What its cells hold.
    pub ty: ColumnType,
    /// The cell of one row (null: an empty cell).
    pub cell: fn(&S) -> Value,
}

// By hand: a derive would ask `S: Clone`, and a function pointer is copied whatever `S` is.
impl<S> Clone for Column<S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S> Copy for Column<S> {}

const fn column<S>(name: &'static str, ty: ColumnType, cell: fn(&S) -> Value) -> Column<S> {
    Column { name, ty, cell }
}

/// Where a result came from, after every table's own columns unless asked away.
pub static PROVENANCE: &[Column<ResultRecord>] = &[
    column("job_id", Int, |r| json!(r.job_id)),
    column("worker", Int, |r| json!(r.worker_id)),
    column("host", Text, |r| json!(r.provenance.host)),
    column("attempt", Int, |r| json!(r.attempt)),
    column("cpu_seconds", Float, |r| json!(r.provenance.cpu_seconds)),
    column("wall_seconds", Float, |r| json!(r.provenance.wall_seconds)),
    column("slurm_job_id", Text, |r| json!(r.provenance.slurm.job_id)),
    column("slurm_array_job_id", Text, |r| {
        json!(r.provenance.slurm.array_job_id)
    }),
    column("slurm_array_task_id", Text, |r| {
        json!(r.provenance.slurm.array_task_id)
    }),
    column("slurm_restart_count", Int, |r| {
        json!(r.provenance.slurm.restart_count)
    }),
    column("build", Text, |r| json!(r.provenance.build)),
    column("cpu", Text, |r| json!(r.provenance.cpu)),
    column("isa", Text, |r| json!(r.provenance.isa)),
    column("stored_ms", Int, |r| json!(r.stored_ms)),
    column("origin", Text, |r| json!(r.origin)),
    column("job_key", Text, |r| json!(r.job_key)),
];

/// The results archive: the stored forms, before the provenance columns.
pub static RESULTS: &[Column<ResultRecord>] = &[
    column("phase", Text, |r| json!(r.phase.name())),
    column("payload", Text, |r| json!(r.result_json)),
    column("blob", Text, |r| json!(hex(&r.blob))),
];

/// The sweep table: design.md's columns, then the simulation setting (`dt`, `steps`), which
/// tells apart the rows of one design swept under several settings (`[sweep] settings`).
/// One row per design: a result's symmetric designs are rows of their own.
pub static SWEEP: &[Column<SweepOutput>] = &[
    column("design", Int, |s| json!(s.design)),
    column("l1x", Float, |s| json!(s.l1.x)),
    column("l1y", Float, |s| json!(s.l1.y)),
    column("l2x", Float, |s| json!(s.l2.x)),
    column("l2y", Float, |s| json!(s.l2.y)),
    column("g0", Int, |s| json!(s.g[0])),
    column("g1", Int, |s| json!(s.g[1])),
    column("g2", Int, |s| json!(s.g[2])),
    column("g3", Int, |s| json!(s.g[3])),
    column("g4", Int, |s| json!(s.g[4])),
    column("m_l", Float, |s| json!(s.m_l)),
    column("m_ci", Float, |s| json!(s.m_ci)),
    column("dt", Float, |s| json!(s.params.dt)),
    column("steps", Int, |s| json!(s.params.steps)),
];

/// A training result as its table reads it: the fields of `TrainingOutput` that have
/// columns, read from the stored text with the same types and defaults, its trace and
/// best log skipped unread. They are most of the text, and reading them was three
/// quarters of the time to parse the paper's 262,440 training results (BENCHMARKS.md,
/// "Loading a table"). `tables::table` reads stored texts through it only when they
/// start with the training tag, and `tests/tables.rs` checks that the rows are the full
/// output's.
#[derive(Debug, serde::Deserialize)]
pub struct TrainingRow {
    design: usize,
    method: Method,
    seed: u64,
    result: TrainingRowResult,
}

/// The columns' part of a `TrainingResult`.
#[derive(Debug, serde::Deserialize)]
struct TrainingRowResult {
    evaluations: u64,
    evals_to_success: Option<u64>,
    censored: bool,
    best_loss: f64,
    best_weights: [f64; 2],
    steps: u64,
    stop_reason: StopReason,
    #[serde(default)]
    first_candidate_success: Option<u64>,
    #[serde(default)]
    censored_as: Option<u64>,
}

impl From<&TrainingOutput> for TrainingRow {
    fn from(t: &TrainingOutput) -> TrainingRow {
        let r = &t.result;
        TrainingRow {
            design: t.design,
            method: t.method,
            seed: t.seed,
            result: TrainingRowResult {
                evaluations: r.evaluations,
                evals_to_success: r.evals_to_success,
                censored: r.censored,
                best_loss: r.best_loss,
                best_weights: r.best_weights,
                steps: r.steps,
                stop_reason: r.stop_reason,
                first_candidate_success: r.first_candidate_success,
                censored_as: r.censored_as,
            },
        }
    }
}

/// A training run. `evals_to_success` is the run's protocol's statistic (the reference's:
/// the first step whose best candidate solves all four); under the reference protocol
/// `first_candidate_success` is the prose's statistic beside it and `censored_as` what a
/// run without success counts as (500); both are empty for prose runs.
pub static TRAINING: &[Column<TrainingRow>] = &[
    column("design", Int, |t| json!(t.design)),
    column("method", Text, |t| json!(t.method.name())),
    column("seed", Int, |t| json!(t.seed)),
    column("evaluations", Int, |t| json!(t.result.evaluations)),
    column("evals_to_success", Int, |t| {
        json!(t.result.evals_to_success)
    }),
    column("censored", Bool, |t| json!(t.result.censored)),
    column("best_loss", Float, |t| json!(t.result.best_loss)),
    column("w1", Float, |t| json!(t.result.best_weights[0])),
    column("w2", Float, |t| json!(t.result.best_weights[1])),
    column("first_candidate_success", Int, |t| {
        json!(t.result.first_candidate_success)
    }),
    column("censored_as", Int, |t| json!(t.result.censored_as)),
    column("steps", Int, |t| json!(t.result.steps)),
    // A unit variant's name: its serialisation cannot fail.
    column("stop_reason", Text, |t| {
        serde_json::to_value(t.result.stop_reason).unwrap_or(Value::Null)
    }),
];

/// What carries a genome of the paper's co-optimization: six values for `coopt`, the two
/// weights only for `baseline`.
pub trait Genome {
    /// The genome.
    fn genome(&self) -> &[f64];
}

impl Genome for CooptOutput {
    fn genome(&self) -> &[f64] {
        &self.result.best_genome
    }
}

/// One point of a co-optimization run's DTW progression, with the run it belongs to.
pub struct DtwRow {
    /// The run's variant.
    pub variant: Variant,
    /// The run's seed.
    pub seed: u64,
    /// The point.
    pub point: DtwPoint,
}

impl Genome for DtwRow {
    fn genome(&self) -> &[f64] {
        &self.point.genome
    }
}

/// The cell of the genome's `i`-th column of six: a `baseline` genome's two weights fill
/// the last two, its fixed body is left empty.
fn gene(genome: &[f64], i: usize) -> Value {
    let first = 6 - genome.len().min(6);
    i.checked_sub(first)
        .and_then(|k| genome.get(k))
        .map_or(Value::Null, |v| json!(v))
}

/// The body and the policy of a genome, in six columns.
fn genome<S: Genome>() -> [Column<S>; 6] {
    [
        column("l1x", Float, |s: &S| gene(s.genome(), 0)),
        column("l1y", Float, |s: &S| gene(s.genome(), 1)),
        column("l2x", Float, |s: &S| gene(s.genome(), 2)),
        column("l2y", Float, |s: &S| gene(s.genome(), 3)),
        column("w1", Float, |s: &S| gene(s.genome(), 4)),
        column("w2", Float, |s: &S| gene(s.genome(), 5)),
    ]
}

/// A co-optimization run: `evals_to_success` the first candidate to solve all four,
/// `best_candidate_success` the reference's statistic (the first step whose best
/// candidate does), `censored_as` what a run without it counts as; then its best genome,
/// then its final body swept over the weight grid (empty when the job did not ask for
/// it): its `M_L`, `M_CI` and `g_0..g_4`.
pub fn coopt() -> Vec<Column<CooptOutput>> {
    let run: [Column<CooptOutput>; 7] = [
        column("variant", Text, |c| json!(c.variant.name())),
        column("seed", Int, |c| json!(c.seed)),
        column("evaluations", Int, |c| json!(c.result.evaluations)),
        column("evals_to_success", Int, |c| {
            json!(c.result.evals_to_success)
        }),
        column("censored", Bool, |c| json!(c.result.censored)),
        column("best_candidate_success", Int, |c| {
            json!(c.result.best_candidate_success(4))
        }),
        column("censored_as", Int, |c| json!(c.result.censored_as)),
    ];
    let final_body: [Column<CooptOutput>; 7] = [
        column("final_m_l", Float, |c| {
            json!(c.final_body.as_ref().map(|b| b.m_l))
        }),
        column("final_m_ci", Float, |c| {
            json!(c.final_body.as_ref().map(|b| b.m_ci))
        }),
        column("final_g0", Int, |c| {
            json!(c.final_body.as_ref().map(|b| b.g[0]))
        }),
        column("final_g1", Int, |c| {
            json!(c.final_body.as_ref().map(|b| b.g[1]))
        }),
        column("final_g2", Int, |c| {
            json!(c.final_body.as_ref().map(|b| b.g[2]))
        }),
        column("final_g3", Int, |c| {
            json!(c.final_body.as_ref().map(|b| b.g[3]))
        }),
        column("final_g4", Int, |c| {
            json!(c.final_body.as_ref().map(|b| b.g[4]))
        }),
    ];
    [run.as_slice(), &genome(), &final_body].concat()
}

/// The DTW progression of every co-optimization run, one row per point, with the genome.
pub fn dtw() -> Vec<Column<DtwRow>> {
    let point: [Column<DtwRow>; 4] = [
        column("variant", Text, |d| json!(d.variant.name())),
        column("seed", Int, |d| json!(d.seed)),
        column("evaluation", Int, |d| json!(d.point.evaluation)),
        column("score", Float, |d| json!(d.point.score)),
    ];
    [point.as_slice(), &genome()].concat()
}

/// Numbers joined by spaces (no commas: CSV cells stay unquoted).
fn spaced<T: ToString>(values: &[T]) -> Value {
    json!(values
        .iter()
        .map(T::to_string)
        .collect::<Vec<_>>()
        .join(" "))
}

/// Sensors as `x y` pairs joined by `;`, sensor 1 first.
fn sensors(sensors: &[[f64; 2]]) -> Value {
    json!(sensors
        .iter()
        .map(|[x, y]| format!("{x} {y}"))
        .collect::<Vec<_>>()
        .join(";"))
}

/// A general sweep's design: its sensors, `g` as `g_0..g_K` joined by spaces.
pub static GENERAL_SWEEP: &[Column<GeneralSweepOutput>] = &[
    column("design", Int, |s| json!(s.design)),
    column("sensors", Text, |s| sensors(&s.sensors)),
    column("environments", Int, |s| json!(s.model.environments())),
    column("weights", Int, |s| json!(s.model.weights())),
    column("policies", Int, |s| json!(s.policies)),
    column("g", Text, |s| spaced(&s.g)),
    column("m_l", Float, |s| json!(s.m_l)),
    column("m_ci", Float, |s| json!(s.m_ci)),
    column("dt", Float, |s| json!(s.params.dt)),
    column("steps", Int, |s| json!(s.params.steps)),
];

/// A general training run; `best_weights` joined by spaces, one per synapse.
pub static GENERAL_TRAINING: &[Column<GeneralTrainingOutput>] = &[
    column("design", Int, |t| json!(t.design)),
    column("sensors", Text, |t| sensors(&t.sensors)),
    column("environments", Int, |t| json!(t.model.environments())),
    column("method", Text, |t| json!(t.method.name())),
    column("seed", Int, |t| json!(t.seed)),
    column("evaluations", Int, |t| json!(t.result.evaluations)),
    column("evals_to_success", Int, |t| {
        json!(t.result.evals_to_success)
    }),
    column("censored", Bool, |t| json!(t.result.censored)),
    column("best_loss", Float, |t| json!(t.result.best_loss)),
    column("best_weights", Text, |t| spaced(&t.result.best_weights)),
];

/// A general co-optimization run; `best_genome` joined by spaces (the body's `2N`
/// coordinates, then the weights; the weights only for `baseline`).
pub static GENERAL_COOPT: &[Column<GeneralCooptOutput>] = &[
    column("variant", Text, |c| json!(c.variant.name())),
    column("seed", Int, |c| json!(c.seed)),
    column("environments", Int, |c| json!(c.model.environments())),
    column("evaluations", Int, |c| json!(c.result.evaluations)),
    column("evals_to_success", Int, |c| {
        json!(c.result.evals_to_success)
    }),
    column("censored", Bool, |c| json!(c.result.censored)),
    column("best_genome", Text, |c| spaced(&c.result.best_genome)),
];
