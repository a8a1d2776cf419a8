//! Campaign files: parsing and validating the TOML, and enumerating its jobs.
//!
//! A campaign names its phases (`[sweep]`, `[training]`, `[coopt]`, `[noop]`); each
//! phase expands into independent jobs with stable keys. Errors name the offending
//! dotted key, its line and column, and show the line ([`source`] finds them from the
//! TOML parser's spans).

mod source;

use serde::Deserialize;

pub use source::CampaignError;
use source::Spans;

use crate::job::coopt::{self, CooptSpec, Variant};
use crate::attempt::RetryPolicy;
use crate::error::SpecError;
use crate::job::{JobSpec, Phase};
use crate::optim::{Budget, Method};
use crate::names::Named;
use crate::general::sweep as gsweep;
use crate::general::{self, Model, Synapse, MAX_ENVIRONMENTS, MAX_SENSORS, MIN_SENSORS};
use crate::job::{GeneralCooptSpec, GeneralSweepSpec, GeneralTrainingSpec};
use crate::sim::{Preset, SimParams, State};
use crate::sweep::{Grid, Symmetry};
use crate::job::training::{self, TrainingSpec};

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

/// `[world]`: the environments (default: the paper's four, model.md §1). Either a
/// `ring` or a list of `starts`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSection {
    /// `K` start positions on a ring about the light.
    pub ring: Option<RingSection>,
    /// Start states, one per environment.
    pub starts: Option<Vec<StartSection>>,
}

/// `[world] ring = { count, radius, first_angle, heading }`: environment `k` (0-based)
/// at angle `first_angle + 2πk/count` radians from +x, `radius` from the light.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingSection {
    /// Environments `K` (1..=15).
    pub count: usize,
    /// Distance from the light (the paper's: 4).
    pub radius: f64,
    /// Angle of the first start, radians (default 0).
    pub first_angle: Option<f64>,
    /// Every start's heading, radians (default 0: facing +x, as the paper's).
    pub heading: Option<f64>,
}

/// One start state of `[world] starts`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSection {
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// Heading, radians (default 0).
    pub heading: Option<f64>,
}

/// `[body]`: the robot's sensors and their wiring (default: the paper's two,
/// contralateral).
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySection {
    /// Sensors per body, 2 to 4 (default 2).
    pub sensors: Option<usize>,
    /// `"contralateral"` (two sensors: the paper's), `"full"` (every sensor to both
    /// motors, motor 1's synapses first), or a list of `{ sensor, motor }` (1-based), the
    /// order of a policy's weights.
    pub wiring: Option<WiringSection>,
}

/// How `[body] wiring` is written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum WiringSection {
    /// A named wiring.
    Named(String),
    /// The synapses, in order.
    List(Vec<SynapseSection>),
}

/// One synapse of `[body] wiring`, 1-based.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynapseSection {
    /// The sensor, 1..=sensors.
    pub sensor: usize,
    /// The motor, 1 or 2.
    pub motor: usize,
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
    /// Seeds per (design, method).
    pub seeds: Seeds,
    /// Sensor grid of the designs (default: the sweep's, else 9).
    pub sensor_points: Option<usize>,
    /// Only these design indices (default: all): a list, or a half-open range
    /// `{ start = 0, end = 3281 }` (so that a long sweep can run as parts).
    pub designs: Option<Designs>,
    /// Step budget (default 10,000, the reference's MaxSteps).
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
        CampaignError::new(self.name, self.source, Some(path.join(".")), self.spans().key(&path), message.into())
    }

    /// A spec's own validation error, at the key of `table` it names.
    fn spec_err(&self, table: &str, e: SpecError) -> CampaignError {
        match e {
            SpecError::Invalid { name, reason } => self.err(Some(table), &name, reason),
            SpecError::OutOfRange { ref name, .. } => self.err(Some(table), &name.clone(), e.to_string()),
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
        if let Some(field) = msg.strip_prefix("missing field `").and_then(|m| m.split('`').next()) {
            let mut path = span.as_ref().and_then(|s| self.spans().table_with_span(s)).unwrap_or_default();
            path.push(field.to_string());
            key = Some(path.join("."));
        }
        // A duplicate key's span is the second occurrence: name it by its text within its table.
        if msg.contains("duplicate key") {
            key = span.as_ref().and_then(|s| self.spans().duplicate_key(self.source, s));
        }
        CampaignError::new(self.name, self.source, key, span, msg)
    }
}

/// Parses and validates a campaign file and enumerates its jobs.
pub fn parse(source: &str, source_name: &str) -> Result<Campaign, CampaignError> {
    let cx = Ctx { source, name: source_name, spans: std::cell::OnceCell::new() };
    let file: CampaignFile = toml::from_str(source).map_err(|e| cx.toml(&e))?;
    build(&file, &cx)
}

/// The parameters a `[sim]`-shaped table sets; problems are reported at `key` of
/// `table`, prefixed with `what` (empty for `[sim]` itself).
fn sim_params(sim: &SimSection, cx: &Ctx, table: &str, key: Option<&str>, what: &str) -> Result<SimParams, CampaignError> {
    let err = |own: &str, msg: String| cx.err(Some(table), key.unwrap_or(own), format!("{what}{}", if key.is_some() { format!("{own} {msg}") } else { msg }));
    let mut p = match &sim.preset {
        Some(name) => SimParams::preset(Preset::parse(name).map_err(|e| err("preset", e.to_string()))?),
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

/// The model of `[world]` and `[body]` (the paper's where they are left out).
fn model(file: &CampaignFile, params: &SimParams, cx: &Ctx) -> Result<Model, CampaignError> {
    let mut m = Model::paper(params);
    if let Some(w) = &file.world {
        m.starts = match (&w.ring, &w.starts) {
            (Some(_), Some(_)) => return Err(cx.err(Some("world"), "starts", "give either a ring or a list of starts, not both")),
            (None, None) => return Err(cx.err(None, "world", "needs a ring or a list of starts")),
            (Some(r), None) => {
                let finite = |v: f64| v.is_finite();
                if r.count == 0 || r.count > MAX_ENVIRONMENTS {
                    return Err(cx.err(Some("world"), "ring", format!("count must be between 1 and {MAX_ENVIRONMENTS}, got {}", r.count)));
                }
                if !(finite(r.radius) && r.radius > 0.0) {
                    return Err(cx.err(Some("world"), "ring", format!("radius must be a finite number > 0, got {}", r.radius)));
                }
                let (first, heading) = (r.first_angle.unwrap_or(0.0), r.heading.unwrap_or(0.0));
                if !(finite(first) && finite(heading)) {
                    return Err(cx.err(Some("world"), "ring", "first_angle and heading must be finite numbers (radians)"));
                }
                general::ring(r.count, r.radius, first, heading)
            }
            (None, Some(list)) => list.iter().map(|st| State { x: st.x, y: st.y, a: st.heading.unwrap_or(0.0) }).collect(),
        };
    }
    if let Some(b) = &file.body {
        m.sensors = b.sensors.unwrap_or(2);
        if !(MIN_SENSORS..=MAX_SENSORS).contains(&m.sensors) {
            return Err(cx.err(Some("body"), "sensors", format!("must be between {MIN_SENSORS} and {MAX_SENSORS}, got {}", m.sensors)));
        }
        m.wiring = match &b.wiring {
            None if m.sensors == 2 => general::CONTRALATERAL.to_vec(),
            None => return Err(cx.err(None, "body", format!("needs a wiring for {} sensors: \"full\" or a list of {{ sensor, motor }}", m.sensors))),
            Some(WiringSection::Named(n)) if n == "contralateral" => {
                if m.sensors != 2 {
                    return Err(cx.err(Some("body"), "wiring", "\"contralateral\" wires two sensors; use \"full\" or a list of { sensor, motor }"));
                }
                general::CONTRALATERAL.to_vec()
            }
            Some(WiringSection::Named(n)) if n == "full" => general::full_wiring(m.sensors),
            Some(WiringSection::Named(n)) => return Err(cx.err(Some("body"), "wiring", format!("unknown wiring '{n}': \"contralateral\", \"full\" or a list of {{ sensor, motor }}"))),
            Some(WiringSection::List(list)) => {
                let mut w = Vec::new();
                for (i, syn) in list.iter().enumerate() {
                    if syn.sensor == 0 || syn.sensor > m.sensors || !(1..=2).contains(&syn.motor) {
                        return Err(cx.err(Some("body"), "wiring", format!("synapse {} joins sensor {} to motor {}: sensors are 1..={}, motors 1 and 2", i + 1, syn.sensor, syn.motor, m.sensors)));
                    }
                    w.push(Synapse { sensor: (syn.sensor - 1) as u8, motor: (syn.motor - 1) as u8 });
                }
                w
            }
        };
    }
    m.validate().map_err(|e| match e {
        SpecError::Invalid { name, reason } if name == "environments" => cx.err(None, "world", reason),
        other => cx.err(None, "body", other.to_string()),
    })?;
    Ok(m)
}

fn grid(cx: &Ctx, table: &str, sensor_points: usize, weight_points: usize) -> Result<Grid, CampaignError> {
    let g = Grid { sensor_points, weight_points };
    g.validate().map_err(|e| {
        let key = if e.to_string().starts_with("sensor") { "sensor_points" } else { "weight_points" };
        cx.err(Some(table), key, e.to_string())
    })?;
    Ok(g)
}

fn designs(cx: &Ctx, table: &str, count: usize, only: &Option<Designs>) -> Result<Vec<usize>, CampaignError> {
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

fn budget(cx: &Ctx, table: &str, max_steps: Option<u64>, max_evals: Option<u64>, default: Budget) -> Result<Budget, CampaignError> {
    Budget::from_limits(max_steps, max_evals, default).map_err(|e| cx.spec_err(table, e))
}

fn build(file: &CampaignFile, cx: &Ctx) -> Result<Campaign, CampaignError> {
    let name = file.name.trim();
    if name.is_empty() || name.len() > 100 || !name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
        return Err(cx.err(None, "name", "must be 1-100 characters of letters, digits, '-', '_' or '.'"));
    }
    let params = sim_params(&file.sim, cx, "sim", None, "")?;
    let model = model(file, &params, cx)?;
    let mut jobs = Vec::new();
    let sweep_points = match &file.sweep {
        Some(s) => Some(sweep_jobs(s, params, &model, cx, &mut jobs)?),
        None => None,
    };
    if let Some(t) = &file.training {
        training_jobs(t, params, &model, sweep_points, cx, &mut jobs)?;
    }
    if let Some(c) = &file.coopt {
        coopt_jobs(c, params, &model, cx, &mut jobs)?;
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
    for (key, v) in [("max_attempts", retry.max_attempts), ("max_oom", retry.max_oom), ("max_timeout", retry.max_timeout), ("max_lost", retry.max_lost)] {
        if v == 0 {
            return Err(cx.err(Some("jobs"), key, "must be at least 1"));
        }
    }
    Ok(Campaign { name: name.to_string(), seed: file.seed.unwrap_or(1), retry, jobs })
}

/// A job of `table` whose spec has checked itself (the one validation of every job
/// kind, the same a worker runs on a spec it receives).
fn job(cx: &Ctx, table: &str, identity: String, spec: JobSpec) -> Result<JobDef, CampaignError> {
    spec.validate().map_err(|e| cx.spec_err(table, e))?;
    Ok(JobDef { identity, phase: spec.phase(), spec })
}

/// The sweep's jobs: one per orbit of the symmetries on the design list. Returns the
/// sensor grid's size (the training grid's default).
fn sweep_jobs(s: &SweepSection, params: SimParams, model: &Model, cx: &Ctx, jobs: &mut Vec<JobDef>) -> Result<usize, CampaignError> {
    let g = grid(cx, "sweep", s.sensor_points, s.weight_points)?;
    let paper = model.is_paper(&params);
    let list = designs(cx, "sweep", gsweep::designs(&g, model.sensors), &s.designs)?;
    if !paper {
        // The symmetries are proved for the paper's model alone (sim.rs, on
        // `Design::mirror` and `Design::negate`): refused, not assumed, elsewhere.
        for (key, asked) in [("mirror", s.mirror), ("negation", s.negation)] {
            if asked == Some(true) {
                return Err(cx.err(Some("sweep"), key, format!("the {key} symmetry is proved only for the paper's model (two contralateral sensors, its four environments); set {key} = false or leave it out")));
            }
        }
        let count = s.policies.unwrap_or(gsweep::default_policies(&g));
        gsweep::check_policies(&g, model.weights(), count).map_err(|e| cx.spec_err("sweep", e))?;
    } else if s.policies.is_some_and(|p| p != g.policies()) {
        return Err(cx.err(Some("sweep"), "policies", format!("two weights sweep the whole grid: {} policies", g.policies())));
    }
    let symmetries = if paper { Symmetry::group(s.mirror.unwrap_or(true), s.negation.unwrap_or(true)) } else { Vec::new() };
    let first = jobs.len();
    // The settings to sweep under, each with the part of the identity that names it.
    let settings: Vec<(SimParams, String)> = match &s.settings {
        None => vec![(params, String::new())],
        Some(list) if list.is_empty() => return Err(cx.err(Some("sweep"), "settings", "is empty: leave it out to sweep under [sim]")),
        Some(list) => {
            let mut v: Vec<(SimParams, String)> = Vec::new();
            for (i, entry) in list.iter().enumerate() {
                let p = sim_params(entry, cx, "sweep", Some("settings"), &format!("entry {}: ", i + 1))?;
                if v.iter().any(|(q, _)| *q == p) {
                    return Err(cx.err(Some("sweep"), "settings", format!("entry {}: dt {} with {} steps is listed twice", i + 1, p.dt, p.steps)));
                }
                v.push((p, format!("dt{}n{}/", p.dt, p.steps)));
            }
            v
        }
    };
    for (params, label) in &settings {
        if paper {
            sweep_setting(&g, &list, &symmetries, *params, label, cx, jobs)?;
        } else {
            let policies = s.policies.unwrap_or(gsweep::default_policies(&g));
            let label = format!("{label}n{}k{}w{}/", model.sensors, model.environments(), model.weights());
            for &d in &list {
                let spec = JobSpec::GeneralSweep(GeneralSweepSpec { design: d, grid: g, params: *params, model: model.clone(), policies });
                jobs.push(job(cx, "sweep", format!("sweep/s{}w{}/{label}design={d}", g.sensor_points, g.weight_points), spec)?);
                if jobs.len() > MAX_JOBS {
                    return Err(cx.whole(format!("expands to more than {MAX_JOBS} jobs")));
                }
            }
        }
    }
    // Jobs are leased in submission order: scramble the designs (a fixed hash of the
    // identity) so that a partly finished sweep is an even sample of the design space.
    jobs[first..].sort_by_key(|j| crate::rng::stable_hash(j.identity.as_bytes()));
    Ok(g.sensor_points)
}

/// The sweep's jobs under one setting of the simulation.
fn sweep_setting(g: &Grid, list: &[usize], symmetries: &[Symmetry], params: SimParams, label: &str, cx: &Ctx, jobs: &mut Vec<JobDef>) -> Result<(), CampaignError> {
    let g = *g;
    for &d in list {
        // The other designs of d's orbit that are on the list; the smallest design of
        // the orbit on the list sweeps, and delivers the others.
        let partners: Vec<(Symmetry, usize)> = g.orbit(d, symmetries).into_iter().filter(|(_, m)| list.binary_search(m).is_ok()).collect();
        if partners.iter().any(|&(_, m)| m < d) {
            continue; // delivered by the job of a smaller design of its orbit
        }
        let spec = JobSpec::Sweep { design: d, grid: g, params, symmetric: partners.into_iter().map(|(s, _)| s).collect() };
        jobs.push(job(cx, "sweep", format!("sweep/s{}w{}/{label}design={d}", g.sensor_points, g.weight_points), spec)?);
    }
    Ok(())
}

/// The training jobs: design × method × seed.
fn training_jobs(t: &TrainingSection, params: SimParams, model: &Model, sweep_points: Option<usize>, cx: &Ctx, jobs: &mut Vec<JobDef>) -> Result<(), CampaignError> {
    if t.methods.is_empty() {
        return Err(cx.err(Some("training"), "methods", "needs at least one method"));
    }
    let mut methods = Vec::new();
    for m in &t.methods {
        let method = Method::parse(m).map_err(|e| cx.err(Some("training"), "methods", e.to_string()))?;
        if !method.is_single_objective() {
            return Err(cx.err(Some("training"), "methods", format!("{method} is multi-objective; use [coopt]")));
        }
        methods.push(method);
    }
    let points = t.sensor_points.or(sweep_points).unwrap_or(Grid::paper().sensor_points);
    let g = grid(cx, "training", points, 2)?;
    let b = budget(cx, "training", t.max_steps, t.max_evals, Budget::default())?;
    let seed_list = seeds(cx, "training", &t.seeds)?;
    if !model.is_paper(&params) {
        let label = format!("n{}k{}w{}/s{points}", model.sensors, model.environments(), model.weights());
        for d in designs(cx, "training", gsweep::designs(&g, model.sensors), &t.designs)? {
            for &method in &methods {
                for &seed in &seed_list {
                    let spec = GeneralTrainingSpec {
                        model: model.clone(),
                        design: d,
                        sensor_points: points,
                        method,
                        budget: b,
                        params,
                        stop_at_success: t.stop_at_success.unwrap_or(true),
                    };
                    jobs.push(job(cx, "training", format!("training/{label}/design={d}/{method}/seed={seed}"), JobSpec::GeneralTraining { seed, spec })?);
                    if jobs.len() > MAX_JOBS {
                        return Err(cx.whole(format!("expands to more than {MAX_JOBS} jobs")));
                    }
                }
            }
        }
        return Ok(());
    }
    for d in designs(cx, "training", g.designs(), &t.designs)? {
        let design = g.design(d).expect("validated index");
        for &method in &methods {
            for &seed in &seed_list {
                let spec = TrainingSpec { budget: b, params, stop_at_success: t.stop_at_success.unwrap_or(true), ..TrainingSpec::new(design, method) };
                let identity = training::identity(&design, method, seed);
                jobs.push(job(cx, "training", identity, JobSpec::Training { design_index: d, sensor_points: points, seed, spec })?);
            }
        }
    }
    Ok(())
}

/// The co-optimization jobs: variant × seed.
fn coopt_jobs(c: &CooptSection, params: SimParams, model: &Model, cx: &Ctx, jobs: &mut Vec<JobDef>) -> Result<(), CampaignError> {
    if c.variants.is_empty() {
        return Err(cx.err(Some("coopt"), "variants", "needs at least one variant"));
    }
    let b = budget(cx, "coopt", None, c.max_evals, Budget::evals(500))?;
    let seed_list = seeds(cx, "coopt", &c.seeds)?;
    let paper = model.is_paper(&params);
    if paper && c.baseline.is_some() {
        return Err(cx.err(Some("coopt"), "baseline", "the paper's model co-optimizes against the paper's baseline body; a baseline is set only with [body] or [world]"));
    }
    for v in &c.variants {
        let variant = Variant::parse(v).map_err(|e| cx.err(Some("coopt"), "variants", e.to_string()))?;
        if !paper {
            let label = format!("n{}k{}w{}", model.sensors, model.environments(), model.weights());
            for &seed in &seed_list {
                let mut spec = GeneralCooptSpec::new(model.clone(), variant);
                if let Some(body) = &c.baseline {
                    spec.baseline = body.clone();
                } else if variant == Variant::Baseline && model.sensors != 2 {
                    return Err(cx.err(Some("coopt"), "variants", format!("the baseline variant needs a fixed body of {} sensors: set [coopt] baseline = [[x, y], ...]", model.sensors)));
                }
                spec.params = params;
                spec.borg.budget = b;
                spec.borg.fix_transient_slot = c.fix_transient_slot.unwrap_or(false);
                spec.dtw = c.dtw.unwrap_or(true);
                spec.dtw_stride = c.dtw_stride.unwrap_or(1);
                spec.validate().map_err(|e| match e {
                    SpecError::Invalid { name, reason } if name == "baseline" || name == "dtw" => cx.err(Some("coopt"), &name, reason),
                    other => cx.spec_err("coopt", other),
                })?;
                jobs.push(job(cx, "coopt", format!("coopt/{label}/{variant}/seed={seed}"), JobSpec::GeneralCoopt { seed, spec })?);
            }
            continue;
        }
        for &seed in &seed_list {
            let mut spec = CooptSpec::new(variant);
            spec.params = params;
            spec.borg.budget = b;
            spec.borg.fix_transient_slot = c.fix_transient_slot.unwrap_or(false);
            spec.dtw = c.dtw.unwrap_or(true);
            spec.dtw_stride = c.dtw_stride.unwrap_or(1);
            jobs.push(job(cx, "coopt", coopt::identity(variant, seed), JobSpec::Coopt { seed, spec })?);
        }
    }
    Ok(())
}

/// The noop jobs (load tests and fault fixtures).
fn noop_jobs(n: &NoopSection, cx: &Ctx, jobs: &mut Vec<JobDef>) -> Result<(), CampaignError> {
    for i in 0..n.count {
        jobs.push(job(cx, "noop", format!("noop/{i}"), JobSpec::Noop {
                millis: n.millis,
                fail: n.fail.unwrap_or(false),
                panic: n.panic.unwrap_or(false),
                alloc_mb: n.alloc_mb.unwrap_or(0),
            })?);
        if jobs.len() > MAX_JOBS {
            break;
        }
    }
    Ok(())
}
