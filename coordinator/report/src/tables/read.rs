//! Reading a table back: a Parquet file `coordctl export` wrote, as a [`Table`], and a
//! training table as the results it was made of, so that `coordctl report --merge
//! FILE.parquet` reports a campaign part from its committed per-job results when its
//! database is on another machine (or gone).
//!
//! A training table carries every number the report reads of a run; what it does not
//! carry (the trace of improvements, the reference's per-step log of the best candidate)
//! comes back empty, and the report does not use it. A job's key (campaign and
//! identity) is the `job_key` provenance column, so a job found in a database and in a
//! table counts once.

use std::fs::File;
use std::path::Path;

use ::parquet::file::reader::{FileReader, SerializedFileReader};
use ::parquet::record::Field;
use anyhow::{anyhow, bail, Context};
use goodbody_common::job::training::{TrainingOutput, TrainingResult};
use goodbody_common::job::{JobOutput, Phase};
use goodbody_common::optim::{Method, StopReason};
use goodbody_common::sim::Vec2;
use goodbody_coordinator::ids::{JobId, WorkerId};
use goodbody_coordinator::records::{ResultRecord, StateCounts, StatusSummary};
use goodbody_proto::provenance::{Provenance, SlurmIds};
use serde_json::Value;

use super::{ColumnType, Table};

/// The table in a Parquet file, its columns typed as the file's schema says.
pub fn from_parquet(path: &Path) -> anyhow::Result<Table> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let reader = SerializedFileReader::new(file)
        .with_context(|| format!("{} is not a Parquet file", path.display()))?;
    let schema = reader.metadata().file_metadata().schema_descr();
    let mut header = Vec::new();
    let mut types = Vec::new();
    for c in schema.columns() {
        use ::parquet::basic::Type as Physical;
        header.push(c.name().to_string());
        types.push(match c.physical_type() {
            Physical::INT64 | Physical::INT32 => ColumnType::Int,
            Physical::DOUBLE | Physical::FLOAT => ColumnType::Float,
            Physical::BOOLEAN => ColumnType::Bool,
            _ => ColumnType::Text,
        });
    }
    let mut rows = Vec::new();
    for row in reader.get_row_iter(None)? {
        let row = row.with_context(|| format!("reading {}", path.display()))?;
        rows.push(
            row.get_column_iter()
                .map(|(_, f)| match f {
                    Field::Null => Ok(Value::Null),
                    Field::Bool(b) => Ok(Value::from(*b)),
                    Field::Long(i) => Ok(Value::from(*i)),
                    Field::Double(d) => Ok(Value::from(*d)),
                    Field::Str(s) => Ok(Value::from(s.as_str())),
                    other => Err(anyhow!("an unexpected cell {other}")),
                })
                .collect::<anyhow::Result<Vec<_>>>()?,
        );
    }
    Ok(Table {
        header,
        types,
        rows,
    })
}

/// A row's cells by column name.
struct Row<'a> {
    table: &'a Table,
    row: &'a [Value],
    line: usize,
}

impl Row<'_> {
    fn cell(&self, name: &str) -> anyhow::Result<&Value> {
        let i = self
            .table
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| anyhow!("the table has no column {name}"))?;
        Ok(&self.row[i])
    }

    fn int(&self, name: &str) -> anyhow::Result<Option<u64>> {
        match self.cell(name)? {
            Value::Null => Ok(None),
            v => v
                .as_u64()
                .map(Some)
                .ok_or_else(|| anyhow!("row {}: {name} = {v} is not a count", self.line)),
        }
    }

    fn float(&self, name: &str) -> anyhow::Result<f64> {
        self.cell(name)?
            .as_f64()
            .ok_or_else(|| anyhow!("row {}: {name} is not a number", self.line))
    }

    /// A count column that older tables lack: `None` when absent or null.
    fn optional_int(&self, name: &str) -> anyhow::Result<Option<u64>> {
        if !self.table.header.iter().any(|h| h == name) {
            return Ok(None);
        }
        self.int(name)
    }

    /// A text column that older tables lack: empty when absent or null.
    fn optional_text(&self, name: &str) -> anyhow::Result<&str> {
        if !self.table.header.iter().any(|h| h == name) {
            return Ok("");
        }
        match self.cell(name)? {
            Value::Null => Ok(""),
            _ => self.text(name),
        }
    }

    fn text(&self, name: &str) -> anyhow::Result<&str> {
        self.cell(name)?
            .as_str()
            .ok_or_else(|| anyhow!("row {}: {name} is not text", self.line))
    }
}

/// A sensor offset from an identity's `l1=x,y` segment.
fn offset(identity: &str, name: &str) -> anyhow::Result<Vec2> {
    let seg = identity
        .split('/')
        .find_map(|s| s.strip_prefix(name))
        .ok_or_else(|| anyhow!("identity {identity} names no {name}"))?;
    let (x, y) = seg
        .split_once(',')
        .ok_or_else(|| anyhow!("identity {identity}: {name}{seg} is not x,y"))?;
    Ok(Vec2::new(x.parse()?, y.parse()?))
}

/// The results a table read back holds, and their status: a results archive's
/// (`--what results`, any phase, exactly as stored) or a training table's (with
/// provenance).
pub fn records(table: &Table) -> anyhow::Result<(Vec<ResultRecord>, StatusSummary)> {
    if table.header.iter().any(|h| h == "payload") {
        archive_records(table)
    } else {
        training_records(table)
    }
}

/// A row's provenance columns.
fn provenance_of(r: &Row) -> anyhow::Result<Provenance> {
    Ok(Provenance {
        host: r.text("host")?.to_string(),
        slurm: SlurmIds {
            job_id: r.optional_text("slurm_job_id")?.to_string(),
            array_job_id: r.optional_text("slurm_array_job_id")?.to_string(),
            array_task_id: r.optional_text("slurm_array_task_id")?.to_string(),
            restart_count: match r.table.header.iter().any(|h| h == "slurm_restart_count") {
                true => r.int("slurm_restart_count")?.unwrap_or(0) as u32,
                false => 0,
            },
        },
        cpu_seconds: r.float("cpu_seconds")?,
        wall_seconds: r.float("wall_seconds")?,
        build: r.text("build")?.to_string(),
        // Tables exported before these columns existed have neither.
        cpu: r.optional_text("cpu")?.to_string(),
        isa: r.optional_text("isa")?.to_string(),
    })
}

/// Lower-case or upper-case hex as bytes.
fn unhex(text: &str) -> anyhow::Result<Vec<u8>> {
    if !text.len().is_multiple_of(2) {
        bail!("odd number of hex digits");
    }
    (0..text.len())
        .step_by(2)
        .map(|i| {
            text.get(i..i + 2)
                .and_then(|d| u8::from_str_radix(d, 16).ok())
                .ok_or_else(|| anyhow!("not hex at digit {}", i + 1))
        })
        .collect()
}

/// The status of `records`, every one a finished job.
fn finished(records: &[ResultRecord]) -> StatusSummary {
    let mut by: std::collections::BTreeMap<&str, u64> = std::collections::BTreeMap::new();
    for r in records {
        *by.entry(r.phase.name()).or_default() += 1;
    }
    let counts = |group: &str, done: u64| StateCounts {
        group: group.into(),
        done,
        ..StateCounts::default()
    };
    StatusSummary {
        jobs: counts("total", records.len() as u64),
        groups: by.into_iter().map(|(g, n)| counts(g, n)).collect(),
        cpu_seconds: records.iter().map(|r| r.provenance.cpu_seconds).sum(),
        ..StatusSummary::default()
    }
}

/// The results a results archive holds, exactly as they were stored.
fn archive_records(table: &Table) -> anyhow::Result<(Vec<ResultRecord>, StatusSummary)> {
    let mut records = Vec::with_capacity(table.rows.len());
    for (i, row) in table.rows.iter().enumerate() {
        let r = Row {
            table,
            row,
            line: i + 1,
        };
        let phase = Phase::parse(r.text("phase")?).map_err(|e| anyhow!("row {}: {e}", i + 1))?;
        let result_json = r.text("payload")?.to_string();
        // Checked here, so that a damaged archive is named by row, not by a later reader.
        let output = JobOutput::from_json(&result_json)
            .map_err(|e| anyhow!("row {}: payload is not a job output: {e}", i + 1))?;
        if output.phase() != phase {
            bail!(
                "row {}: a {} result under phase {phase}",
                i + 1,
                output.phase()
            );
        }
        records.push(ResultRecord {
            job_id: JobId::try_from(r.int("job_id")?.unwrap_or(0))?,
            job_key: r.text("job_key")?.to_string(),
            phase,
            result_json,
            blob: unhex(r.text("blob")?).map_err(|e| anyhow!("row {}: blob: {e}", i + 1))?,
            attempt: r.int("attempt")?.unwrap_or(1) as u32,
            worker_id: WorkerId::try_from(r.int("worker")?.unwrap_or(0))?,
            provenance: provenance_of(&r)?,
            stored_ms: r.optional_int("stored_ms")?.unwrap_or(0) as i64,
            origin: r.optional_text("origin")?.to_string(),
        });
    }
    let status = finished(&records);
    Ok((records, status))
}

/// The training results a training table (with provenance) holds, and their status
/// (every row a finished job, with its CPU seconds).
pub fn training_records(table: &Table) -> anyhow::Result<(Vec<ResultRecord>, StatusSummary)> {
    let mut records = Vec::with_capacity(table.rows.len());
    for (i, row) in table.rows.iter().enumerate() {
        let r = Row {
            table,
            row,
            line: i + 1,
        };
        let key = r.text("job_key")?.to_string();
        let Some((_, identity)) = key.split_once(':') else {
            bail!("row {}: job_key {key} is not campaign:identity", i + 1);
        };
        if !identity.starts_with("training/") {
            bail!("row {}: {identity} is not a training job", i + 1);
        }
        let stop: StopReason = serde_json::from_value(Value::from(r.text("stop_reason")?))
            .map_err(|e| anyhow!("row {}: stop_reason: {e}", i + 1))?;
        let evaluations = r.int("evaluations")?.unwrap_or(0);
        let evals_to_success = r.int("evals_to_success")?;
        let output = JobOutput::Training(TrainingOutput {
            design: r.int("design")?.unwrap_or(0) as usize,
            l1: offset(identity, "l1=")?,
            l2: offset(identity, "l2=")?,
            method: Method::parse(r.text("method")?)?,
            seed: r.int("seed")?.unwrap_or(0),
            result: TrainingResult {
                evaluations,
                evals_to_success,
                censored: evals_to_success.is_none(),
                best_loss: r.float("best_loss")?,
                best_weights: [r.float("w1")?, r.float("w2")?],
                trace: Vec::new(),
                steps: r.int("steps")?.unwrap_or(0),
                stop_reason: stop,
                first_candidate_success: r.int("first_candidate_success")?,
                censored_as: r.int("censored_as")?,
                best_log: Vec::new(),
            },
        });
        records.push(ResultRecord {
            job_id: JobId::try_from(r.int("job_id")?.unwrap_or(0))?,
            job_key: key,
            phase: Phase::Training,
            result_json: serde_json::to_string(&output)?,
            blob: Vec::new(),
            attempt: r.int("attempt")?.unwrap_or(1) as u32,
            worker_id: WorkerId::try_from(r.int("worker")?.unwrap_or(0))?,
            provenance: provenance_of(&r)?,
            stored_ms: r.optional_int("stored_ms")?.unwrap_or(0) as i64,
            origin: r.optional_text("origin")?.to_string(),
        });
    }
    let status = finished(&records);
    Ok((records, status))
}
