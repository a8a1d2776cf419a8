//! Turning stored results into tables (`coordctl export`): one row per job, the
//! columns design.md fixes, then provenance columns; each column with its type, which
//! the Parquet file (`parquet.rs`) keeps and CSV and JSON show as text.

pub mod columns;
pub mod parquet;
pub mod read;

use std::borrow::Borrow;

use goodbody_common::job::{JobOutput, Phase};
use serde_json::Value;

use columns::{Column, DtwRow, TrainingRow};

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

/// Decodes a stored result.
pub fn output_of(r: &ResultRecord) -> anyhow::Result<JobOutput> {
    JobOutput::from_json(&r.result_json)
        .map_err(|e| anyhow::anyhow!("stored result of job {} is unreadable: {e}", r.job_id))
}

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

/// Builds the table of `what` from results (other phases are skipped).
pub fn table(what: What, records: &[ResultRecord], with_provenance: bool) -> anyhow::Result<Table> {
    // Parsing the stored outputs is most of the work (the paper's 262,440 training
    // results are 270 MB of JSON): done on every core, in order.
    let parsed = || -> anyhow::Result<Vec<(&ResultRecord, JobOutput)>> {
        use rayon::prelude::*;
        let phase = what.phase();
        let records: Vec<&ResultRecord> =
            records.iter().filter(|r| Some(r.phase) == phase).collect();
        records
            .par_iter()
            .map(|r| Ok((*r, output_of(r)?)))
            .collect()
    };
    let prov = with_provenance;
    let mut table = match what {
        What::Sweep => tabulate(columns::SWEEP, prov, &parsed()?, |o| match o {
            JobOutput::Sweep(s) => Some(s.clone().expand()),
            _ => None,
        })?,
        What::Training => training(records, prov)?,
        What::Coopt => tabulate(&columns::coopt(), prov, &parsed()?, |o| match o {
            JobOutput::Coopt(c) => Some(vec![c]),
            _ => None,
        })?,
        What::Dtw => tabulate(&columns::dtw(), prov, &parsed()?, |o| match o {
            JobOutput::Coopt(c) => Some(
                c.result
                    .dtw
                    .iter()
                    .map(|point| DtwRow {
                        variant: c.variant,
                        seed: c.seed,
                        point: point.clone(),
                    })
                    .collect(),
            ),
            _ => None,
        })?,
        What::GeneralSweep => tabulate(columns::GENERAL_SWEEP, prov, &parsed()?, |o| match o {
            JobOutput::GeneralSweep(s) => Some(vec![s]),
            _ => None,
        })?,
        What::GeneralTraining => {
            tabulate(columns::GENERAL_TRAINING, prov, &parsed()?, |o| match o {
                JobOutput::GeneralTraining(t) => Some(vec![t]),
                _ => None,
            })?
        }
        What::GeneralCoopt => tabulate(columns::GENERAL_COOPT, prov, &parsed()?, |o| match o {
            JobOutput::GeneralCoopt(c) => Some(vec![c]),
            _ => None,
        })?,
        // The archive keeps its provenance always: a report is rebuilt from it.
        What::Results => build(columns::RESULTS, true, records.iter().map(|r| (r, r))),
    };
    if what.phase() == Some(Phase::Sweep) {
        // Mirror designs arrive with their partners; list designs in index order.
        table
            .rows
            .sort_by_key(|r| r.first().and_then(Value::as_u64));
    }
    Ok(table)
}

/// The training table, each stored text read through [`TrainingRow`] when it starts
/// with the training tag (its trace and best log skipped unread), else whole. Every
/// stored text was read whole once already, when it was stored (the service refuses a
/// result that does not read, as the archive reader refuses a row), so the row reads
/// only what its columns show.
fn training(records: &[ResultRecord], with_provenance: bool) -> anyhow::Result<Table> {
    use rayon::prelude::*;
    let records: Vec<&ResultRecord> = records
        .iter()
        .filter(|r| r.phase == Phase::Training)
        .collect();
    let rows: Vec<Option<(&ResultRecord, TrainingRow)>> = records
        .par_iter()
        .map(|r| {
            if JobOutput::tag(&r.result_json) == Some("training") {
                if let Ok(row) = serde_json::from_str::<TrainingRow>(&r.result_json) {
                    return Ok(Some((*r, row)));
                }
            }
            let out = output_of(r)?;
            let row = match &out {
                JobOutput::Training(t) => Some(TrainingRow::from(t)),
                _ => None,
            };
            Ok(picked(r, &out, row)?.map(|row| (*r, row)))
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(build(
        columns::TRAINING,
        with_provenance,
        rows.into_iter().flatten(),
    ))
}

/// What a table made of `r`'s output `out` (`items`: `None` for an output not of the
/// table). An output of the table's phase but of the other model's table gives nothing:
/// the paper's and the general model's results have tables of their own (the DTW
/// progression of general runs is in their stored results only). An output of another
/// phase is an error: its job's record is inconsistent.
fn picked<S>(r: &ResultRecord, out: &JobOutput, items: Option<S>) -> anyhow::Result<Option<S>> {
    match items {
        Some(items) => Ok(Some(items)),
        None if out.phase() == r.phase => Ok(None),
        None => anyhow::bail!(
            "job {} of phase {} holds a {:?} result",
            r.job_id,
            r.phase,
            out.phase()
        ),
    }
}

/// The rows each output gives, by [`picked`]'s rule.
fn rows<'a, S>(
    outputs: &'a [(&'a ResultRecord, JobOutput)],
    pick: impl Fn(&'a JobOutput) -> Option<Vec<S>>,
) -> anyhow::Result<Vec<(&'a ResultRecord, S)>> {
    let mut rows = Vec::with_capacity(outputs.len());
    for (r, out) in outputs {
        if let Some(items) = picked(r, out, pick(out))? {
            rows.extend(items.into_iter().map(|s| (*r, s)));
        }
    }
    Ok(rows)
}

/// The table of `columns` over the rows `pick` finds in `outputs` ([`rows`]).
fn tabulate<'a, S, B: Borrow<S>>(
    columns: &[Column<S>],
    with_provenance: bool,
    outputs: &'a [(&'a ResultRecord, JobOutput)],
    pick: impl Fn(&'a JobOutput) -> Option<Vec<B>>,
) -> anyhow::Result<Table> {
    Ok(build(columns, with_provenance, rows(outputs, pick)?))
}

/// A table of `columns` over `rows`, each row followed by its record's provenance when
/// asked.
fn build<'a, S, B: Borrow<S>>(
    columns: &[Column<S>],
    with_provenance: bool,
    rows: impl IntoIterator<Item = (&'a ResultRecord, B)>,
) -> Table {
    let provenance: &[Column<ResultRecord>] = if with_provenance {
        columns::PROVENANCE
    } else {
        &[]
    };
    let names = columns
        .iter()
        .map(|c| c.name)
        .chain(provenance.iter().map(|c| c.name));
    let types = columns
        .iter()
        .map(|c| c.ty)
        .chain(provenance.iter().map(|c| c.ty));
    Table {
        header: names.map(str::to_string).collect(),
        types: types.collect(),
        rows: rows
            .into_iter()
            .map(|(r, item)| {
                let item = item.borrow();
                let cells = columns.iter().map(|c| (c.cell)(item));
                cells
                    .chain(provenance.iter().map(|c| (c.cell)(r)))
                    .collect()
            })
            .collect(),
    }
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
