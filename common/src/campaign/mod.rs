//! Campaign files: parsing and validating the TOML, and enumerating its jobs.
//!
//! A campaign names its phases (`[sweep]`, `[training]`, `[coopt]`, `[noop]`); each
//! phase expands into independent jobs with stable keys. Errors name the offending
//! dotted key, its line and column, and show the line ([`source`] finds them from the
//! TOML parser's spans).

// A campaign file is read once, and its error carries the file, key, line, column
// and offending line for the message: worth its size, never on a hot path.
#![allow(clippy::result_large_err)]

mod model;
mod phases;
mod source;

use phases::{coopt_jobs, sweep_jobs, training_jobs};

use serde::Deserialize;

pub use model::{
    BodySection, RingSection, StartSection, SynapseSection, WiringSection, WorldSection,
};
pub use source::CampaignError;
use source::Spans;

use crate::attempt::RetryPolicy;
use crate::error::SpecError;
use crate::job::{JobSpec, Phase};
use crate::names::Named;
use crate::optim::Budget;
use crate::sim::{Preset, SimParams};
use crate::sweep::Grid;

/// A list of seeds, written as a count (`seeds = 5` means 1..=5) or explicitly.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    /// Seeds `1..=n`.
    Count(u64),
    /// These seeds.
    List(Vec<u64>),
}

impl Seeds {
    /// The seeds.
    pub fn values(&self) -> Vec<u64> {
        match self {
            Seeds::Count(n) => (1..=*n).collect(),
            Seeds::List(v) => v.clone(),
        }
    }
}

/// The designs of a phase: a list of indices, or a half-open range of them.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Designs {
    /// These designs.
    List(Vec<usize>),
    /// Designs `start..end`.
    Range {
        /// First design.
        start: usize,
        /// One past the last design.
        end: usize,
    },
}

/// `[sim]`: simulation parameters shared by every phase.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// `reference` (default) or `prose`.
    pub preset: Option<String>,
    /// Euler time step (overrides the preset).
    pub dt: Option<f64>,
    /// Euler steps (overrides the preset).
    pub steps: Option<u32>,
}

/// `[sweep]`: the exhaustive policy sweep, one job per design.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    /// Values per sensor coordinate (9 in the paper).
    pub sensor_points: usize,
    /// Values per weight (121 in the paper).
    pub weight_points: usize,
    /// Only these design indices (default: all): a list, or a half-open range
    /// `{ start = 0, end = 3281 }` (so that a long sweep can run as parts).
    pub designs: Option<Designs>,
    /// Use the x-axis mirror symmetry: sweep one design of each mirror pair and derive
    /// the other exactly (model.md §2; default true).
    pub mirror: Option<bool>,
    /// Use the half-turn symmetry `(l1, l2) -> (-l2, -l1)` likewise (model.md §2; default
    /// true). With `mirror` too, one design of each orbit of four is swept.
    pub negation: Option<bool>,
    /// Sweep the designs under each of these simulation settings instead of `[sim]`'s
    /// (each entry as `[sim]` is written: a `preset`, `dt`, `steps`): the prose-versus-code
    /// ablation of model.md §1. Each setting's jobs name it in their identity
    /// (`sweep/s9w121/dt0.1n100000/design=79`); without this key identities name none.
    pub settings: Option<Vec<SimSection>>,
    /// Policies per design when a policy has more than two weights (`[body]`): a sample
    /// of the weight grid ([`crate::general::sweep`]); default `weight_points²`.
    pub policies: Option<usize>,
}

/// `[training]`: every method × design × seed.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSection {
    /// Methods (single-objective).
    pub methods: Vec<String>,
    /// Seeds per (design, method) (default: the protocol's, 10 or 5).
    pub seeds: Option<Seeds>,
    /// Sensor grid of the designs (default: the sweep's, else 9).
    pub sensor_points: Option<usize>,
    /// Only these design indices (default: all): a list, or a half-open range
    /// `{ start = 0, end = 3281 }` (so that a long sweep can run as parts).
    pub designs: Option<Designs>,
    /// The experiment: `reference` (the default: the paper's reference code's 500
    /// evaluations and best-candidate success) or `prose` (the library's 10,000 steps and
    /// first-candidate success).
    pub protocol: Option<String>,
    /// Step budget (default: the protocol's).
    pub max_steps: Option<u64>,
    /// Evaluation budget (disables the step budget).
    pub max_evals: Option<u64>,
    /// Stop at the first full success (default true).
    pub stop_at_success: Option<bool>,
}

/// `[coopt]`: Borg co-optimization, variant × seed.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CooptSection {
    /// Variants (`coopt`, `baseline`, `coopt_homeostasis`).
    pub variants: Vec<String>,
    /// Seeds per variant (the paper: 30).
    pub seeds: Seeds,
    /// Evaluation budget (default 500).
    pub max_evals: Option<u64>,
    /// Compute the DTW progression (default true).
    pub dtw: Option<bool>,
    /// DTW signal stride (default 1: every kept state), also of `coopt_homeostasis`'s
    /// fifth objective, scored on every evaluation.
    pub dtw_stride: Option<usize>,
    /// Fix Borg's population-slot defect (default false: faithful).
    pub fix_transient_slot: Option<bool>,
    /// Sweep each run's final body over the weight grid when it ends (default false;
    /// the paper's model only; the grid is `[sweep]`'s).
    pub sweep_final_body: Option<bool>,
    /// The fixed body of the `baseline` variant under `[body]`: one `[x, y]` per sensor
    /// (default for two sensors: the paper's front corners).
    pub baseline: Option<Vec<[f64; 2]>>,
}

/// `[noop]`: jobs that only wait, for load tests.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoopSection {
    /// Number of jobs.
    pub count: u64,
    /// How long each waits, in milliseconds.
    pub millis: u64,
    /// Make every noop job fail (a fixture for retry tests; default false).
    pub fail: Option<bool>,
    /// Test-only: make every noop job panic (a fixture for failure-reason tests; default
    /// false).
    pub panic: Option<bool>,
    /// Test-only: MiB of memory every noop job holds while it waits (a fixture for
    /// out-of-memory tests; default 0).
    pub alloc_mb: Option<u64>,
}

/// `[jobs]`: retry policy.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobsSection {
    /// Errors a job may have before it is failed (default 3).
    pub max_attempts: Option<u32>,
    /// Base of the exponential retry backoff, in milliseconds (default 1000).
    pub retry_backoff_ms: Option<u64>,
    /// Attempts killed for running out of memory before the job is failed (default 2).
    pub max_oom: Option<u32>,
    /// Attempts ended by a time limit before the job is failed (default 10).
    pub max_timeout: Option<u32>,
    /// Leases lost with no word from the worker before the job is failed (default 25).
    pub max_lost: Option<u32>,
}

/// A campaign file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    /// The campaign's name; part of every job key.
    pub name: String,
    /// The campaign seed every job's random stream derives from (default 1).
    pub seed: Option<u64>,
    /// Simulation parameters.
    #[serde(default)]
    pub sim: SimSection,
    /// The environments.
    pub world: Option<WorldSection>,
    /// The robot's sensors and wiring.
    pub body: Option<BodySection>,
    /// The sweep phase.
    pub sweep: Option<SweepSection>,
    /// The training phase.
    pub training: Option<TrainingSection>,
    /// The co-optimization phase.
    pub coopt: Option<CooptSection>,
    /// The noop phase.
    pub noop: Option<NoopSection>,
    /// Retry policy.
    #[serde(default)]
    pub jobs: JobsSection,
    /// Exact reuse of other databases' results.
    #[serde(default)]
    pub reuse: ReuseSection,
}

/// `[reuse]`: databases whose results are taken for every job of this campaign with the
/// same content key (`job::content`), instead of computing them.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReuseSection {
    /// Database files, relative to the campaign file's folder unless absolute.
    #[serde(default)]
    pub databases: Vec<String>,
}

/// One job of a campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct JobDef {
    /// The job's identity within the campaign (also its random stream's key).
    pub identity: String,
    /// Its phase.
    pub phase: Phase,
    /// What it computes.
    pub spec: JobSpec,
}

/// A validated campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Campaign {
    /// The campaign's name.
    pub name: String,
    /// The campaign seed.
    pub seed: u64,
    /// How often a job may fail, and for which reasons, before it is quarantined.
    pub retry: RetryPolicy,
    /// Every job.
    pub jobs: Vec<JobDef>,
    /// `[reuse] databases`, as written.
    pub reuse: Vec<String>,
}

/// Largest number of jobs a campaign may expand to.
pub const MAX_JOBS: usize = 2_000_000;

struct Ctx<'a> {
    source: &'a str,
    name: &'a str,
    /// The document's spans, parsed only when an error needs them.
    spans: std::cell::OnceCell<Spans<'a>>,
}

impl Ctx<'_> {
    fn spans(&self) -> &Spans<'_> {
        self.spans.get_or_init(|| Spans::parse(self.source))
    }

    /// An error at key `table.key` (or the nearest table present on its path).
    fn err(&self, table: Option<&str>, key: &str, message: impl Into<String>) -> CampaignError {
        let path: Vec<&str> = table.into_iter().chain([key]).collect();
        CampaignError::new(
            self.name,
            self.source,
            Some(path.join(".")),
            self.spans().key(&path),
            message.into(),
        )
    }

    /// A spec's own validation error, at the key of `table` it names.
    fn spec_err(&self, table: &str, e: SpecError) -> CampaignError {
        match e {
            SpecError::Invalid { name, reason } => self.err(Some(table), &name, reason),
            SpecError::OutOfRange { ref name, .. } => {
                self.err(Some(table), &name.clone(), e.to_string())
            }
            other => self.err(None, table, other.to_string()),
        }
    }

    /// An error about the whole file.
    fn whole(&self, message: impl Into<String>) -> CampaignError {
        CampaignError::new(self.name, self.source, None, None, message.into())
    }

    /// A parse or type error of the TOML deserialiser, with the key its span falls in.
    fn toml(&self, e: &toml::de::Error) -> CampaignError {
        let msg = e.message().trim().to_string();
        let span = e.span();
        let mut key = span.as_ref().and_then(|s| self.spans().path_at(s));
        // A missing key has no span of its own: the error points at the table that lacks it.
        if let Some(field) = msg
            .strip_prefix("missing field `")
            .and_then(|m| m.split('`').next())
        {
            let mut path = span
                .as_ref()
                .and_then(|s| self.spans().table_with_span(s))
                .unwrap_or_default();
            path.push(field.to_string());
            key = Some(path.join("."));
        }
        // A duplicate key's span is the second occurrence: name it by its text within its table.
        if msg.contains("duplicate key") {
            key = span
                .as_ref()
                .and_then(|s| self.spans().duplicate_key(self.source, s));
        }
        CampaignError::new(self.name, self.source, key, span, msg)
    }
}

/// Parses and validates a campaign file and enumerates its jobs.
pub fn parse(source: &str, source_name: &str) -> Result<Campaign, CampaignError> {
    let cx = Ctx {
        source,
        name: source_name,
        spans: std::cell::OnceCell::new(),
    };
    let file: CampaignFile = toml::from_str(source).map_err(|e| cx.toml(&e))?;
    build(&file, &cx)
}

/// The parameters a `[sim]`-shaped table sets; problems are reported at `key` of
/// `table`, prefixed with `what` (empty for `[sim]` itself).
fn sim_params(
    sim: &SimSection,
    cx: &Ctx,
    table: &str,
    key: Option<&str>,
    what: &str,
) -> Result<SimParams, CampaignError> {
    let err = |own: &str, msg: String| {
        cx.err(
            Some(table),
            key.unwrap_or(own),
            format!(
                "{what}{}",
                if key.is_some() {
                    format!("{own} {msg}")
                } else {
                    msg
                }
            ),
        )
    };
    let mut p = match &sim.preset {
        Some(name) => {
            SimParams::preset(Preset::parse(name).map_err(|e| err("preset", e.to_string()))?)
        }
        None => SimParams::reference(),
    };
    if let Some(dt) = sim.dt {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(err("dt", format!("must be a finite number > 0, got {dt}")));
        }
        p.dt = dt;
    }
    if let Some(steps) = sim.steps {
        if steps == 0 {
            return Err(err("steps", "must be at least 1".into()));
        }
        p.steps = steps;
    }
    Ok(p)
}

fn grid(
    cx: &Ctx,
    table: &str,
    sensor_points: usize,
    weight_points: usize,
) -> Result<Grid, CampaignError> {
    let g = Grid {
        sensor_points,
        weight_points,
    };
    g.validate().map_err(|e| {
        let key = if e.to_string().starts_with("sensor") {
            "sensor_points"
        } else {
            "weight_points"
        };
        cx.err(Some(table), key, e.to_string())
    })?;
    Ok(g)
}

fn designs(
    cx: &Ctx,
    table: &str,
    count: usize,
    only: &Option<Designs>,
) -> Result<Vec<usize>, CampaignError> {
    match only {
        None if count > MAX_JOBS => Err(cx.err(Some(table), "designs", format!("the grid has {count} designs, more than a campaign's {MAX_JOBS} jobs: list some, or give a range"))),
        None => Ok((0..count).collect()),
        Some(Designs::Range { start, end }) => {
            if start >= end || *end > count {
                return Err(cx.err(
                    Some(table),
                    "designs",
                    format!("the range {start}..{end} must be non-empty and within the grid's {count} designs"),
                ));
            }
            Ok((*start..*end).collect())
        }
        Some(Designs::List(list)) => {
            if list.is_empty() {
                return Err(cx.err(Some(table), "designs", "is empty"));
            }
            for &d in list {
                if d >= count {
                    return Err(cx.err(
                        Some(table),
                        "designs",
                        format!("design {d} is beyond the grid's {count} designs"),
                    ));
                }
            }
            let mut v = list.clone();
            v.sort_unstable();
            v.dedup();
            Ok(v)
        }
    }
}

fn seeds(cx: &Ctx, table: &str, s: &Seeds) -> Result<Vec<u64>, CampaignError> {
    // Counted before anything is built: `seeds = 4000000000` must be refused, not
    // allocated (32 GB, an abort).
    let n = match s {
        Seeds::Count(n) => *n,
        Seeds::List(v) => v.len() as u64,
    };
    if n > MAX_JOBS as u64 {
        return Err(cx.err(
            Some(table),
            "seeds",
            format!("{n} seeds: more than a campaign's {MAX_JOBS} jobs"),
        ));
    }
    let v = s.values();
    if v.is_empty() {
        return Err(cx.err(Some(table), "seeds", "needs at least one seed"));
    }
    let mut d = v.clone();
    d.sort_unstable();
    d.dedup();
    if d.len() != v.len() {
        return Err(cx.err(Some(table), "seeds", "lists a seed twice"));
    }
    Ok(v)
}

fn budget(
    cx: &Ctx,
    table: &str,
    max_steps: Option<u64>,
    max_evals: Option<u64>,
    default: Budget,
) -> Result<Budget, CampaignError> {
    Budget::from_limits(max_steps, max_evals, default).map_err(|e| cx.spec_err(table, e))
}

fn build(file: &CampaignFile, cx: &Ctx) -> Result<Campaign, CampaignError> {
    let name = file.name.trim();
    if name.is_empty()
        || name.len() > 100
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        // A name is also a directory name (`coordctl run`'s default `--out`): `.`, `..`
        // or a hidden name would write into the current directory or its parent.
        || !name.starts_with(|c: char| c.is_ascii_alphanumeric())
    {
        return Err(cx.err(
            None,
            "name",
            "must be 1-100 characters of letters, digits, '-', '_' or '.', beginning with a letter or digit",
        ));
    }
    let params = sim_params(&file.sim, cx, "sim", None, "")?;
    let model = model::model(file, &params, cx)?;
    let mut jobs = Vec::new();
    let sweep_points = match &file.sweep {
        Some(s) => Some(sweep_jobs(s, params, &model, cx, &mut jobs)?),
        None => None,
    };
    if let Some(t) = &file.training {
        training_jobs(t, params, &model, sweep_points, cx, &mut jobs)?;
    }
    if let Some(c) = &file.coopt {
        // A final body is swept on the sweep's weights (the paper's grid without a sweep).
        let final_grid = match &file.sweep {
            Some(s) => grid(cx, "sweep", s.sensor_points, s.weight_points)?,
            None => Grid::paper(),
        };
        coopt_jobs(c, params, &model, final_grid, cx, &mut jobs)?;
    }
    if let Some(n) = &file.noop {
        noop_jobs(n, cx, &mut jobs)?;
    }
    if jobs.is_empty() {
        return Err(cx.whole("defines no jobs: add a [sweep], [training], [coopt] or [noop] table"));
    }
    if jobs.len() > MAX_JOBS {
        return Err(cx.whole(format!("expands to more than {MAX_JOBS} jobs")));
    }
    let d = RetryPolicy::default();
    let j = &file.jobs;
    let retry = RetryPolicy {
        max_attempts: j.max_attempts.unwrap_or(d.max_attempts),
        retry_backoff_ms: j.retry_backoff_ms.unwrap_or(d.retry_backoff_ms),
        max_oom: j.max_oom.unwrap_or(d.max_oom),
        max_timeout: j.max_timeout.unwrap_or(d.max_timeout),
        max_lost: j.max_lost.unwrap_or(d.max_lost),
    };
    for (key, v) in [
        ("max_attempts", retry.max_attempts),
        ("max_oom", retry.max_oom),
        ("max_timeout", retry.max_timeout),
        ("max_lost", retry.max_lost),
    ] {
        if v == 0 {
            return Err(cx.err(Some("jobs"), key, "must be at least 1"));
        }
    }
    Ok(Campaign {
        name: name.to_string(),
        seed: file.seed.unwrap_or(1),
        retry,
        jobs,
        reuse: file.reuse.databases.clone(),
    })
}

/// A job of `table` whose spec has checked itself (the one validation of every job
/// kind, the same a worker runs on a spec it receives).
fn job(cx: &Ctx, table: &str, identity: String, spec: JobSpec) -> Result<JobDef, CampaignError> {
    spec.validate().map_err(|e| cx.spec_err(table, e))?;
    Ok(JobDef {
        identity,
        phase: spec.phase(),
        spec,
    })
}

/// The noop jobs (load tests and fault fixtures).
fn noop_jobs(n: &NoopSection, cx: &Ctx, jobs: &mut Vec<JobDef>) -> Result<(), CampaignError> {
    if n.count > MAX_JOBS as u64 {
        return Err(cx.err(
            Some("noop"),
            "count",
            format!("{} jobs: more than a campaign's {MAX_JOBS}", n.count),
        ));
    }
    for i in 0..n.count {
        jobs.push(job(
            cx,
            "noop",
            format!("noop/{i}"),
            JobSpec::Noop {
                millis: n.millis,
                fail: n.fail.unwrap_or(false),
                panic: n.panic.unwrap_or(false),
                alloc_mb: n.alloc_mb.unwrap_or(0),
            },
        )?);
        if jobs.len() > MAX_JOBS {
            break;
        }
    }
    Ok(())
}
