//! `coordctl train`: one training job (model.md §4) on this machine.

use anyhow::Result;
use clap::Args;
use goodbody_common::error::SpecError;
use goodbody_common::job::scoring::{self, Scoring};
use goodbody_common::job::training::{self, Protocol, TrainingJob, TrainingSpec};
use goodbody_common::optim::{Budget, Method};
use goodbody_common::rng::Rng;

use crate::args::{flag_error, BodyArgs, EngineArgs, SimArgs};
use crate::output::Output;

/// Arguments of `coordctl train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Where the sensors sit (`--l1`, `--l2`, or a general body's sensors).
    #[command(flatten)]
    pub body: BodyArgs,
    /// Optimizer (a single-objective one).
    #[arg(long, value_enum)]
    pub method: Method,
    /// The run's seed (the paper uses 1..5).
    #[arg(long)]
    pub seed: u64,
    /// The campaign seed the job's random stream is derived from.
    #[arg(long, default_value_t = 1)]
    pub campaign_seed: u64,
    /// The experiment: `reference` (the paper's code: 500 evaluations, success when a
    /// step's best candidate solves all four) or `prose` (10,000 steps, the first
    /// candidate that solves all four).
    #[arg(long, value_enum, default_value = "reference")]
    pub protocol: Protocol,
    /// Step budget (MaxSteps; default: the protocol's).
    #[arg(long, conflicts_with = "max_evals")]
    pub max_steps: Option<u64>,
    /// Evaluation budget (MaxFuncEvals; disables the step budget; default: the protocol's).
    #[arg(long)]
    pub max_evals: Option<u64>,
    /// Keep optimizing after the first candidate that solves all four environments.
    #[arg(long)]
    pub no_stop_at_success: bool,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// The simulator that scores candidates (every engine with the same sine/cosine gives
    /// the same run).
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Candidates scored ahead per kernel batch (1: each candidate alone, as before
    /// batching). Any value gives the same run.
    #[arg(long, default_value_t = scoring::DEFAULT_BATCH as u64, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub batch: u64,
}

/// A refused spec, named by the flag that set the refused key (`--max-evals`, not the
/// campaign file's `max_evals`).
fn budget_flag(e: SpecError) -> anyhow::Error {
    match e {
        SpecError::Invalid { name, reason } if name == "max_evals" || name == "max_steps" => {
            anyhow::anyhow!("--{} is invalid: {reason}", name.replace('_', "-"))
        }
        e => anyhow::anyhow!("{e}"),
    }
}

/// Runs `coordctl train`: one training job, locally.
pub fn run(args: &TrainArgs, out: &mut Output) -> Result<()> {
    let design = args.body.design()?;
    let method = args.method;
    if !method.is_single_objective() {
        anyhow::bail!("--method: {method} is multi-objective; use `coordctl coopt`");
    }
    let mut spec = TrainingSpec::of_protocol(design, method, args.protocol);
    spec.params = args.sim.params()?;
    spec.stop_at_success = !args.no_stop_at_success;
    spec.budget = Budget::from_limits(args.max_steps, args.max_evals, args.protocol.budget())
        .map_err(flag_error)?;
    let key = training::identity(&design, method, args.seed, args.protocol);
    let scoring = Scoring {
        engine: args.engine.engine,
        isa: args.engine.isa()?,
        batch: args.batch as usize,
    };
    let mut job = TrainingJob::scored(spec, Rng::for_job(args.campaign_seed, &key), scoring)
        .map_err(budget_flag)?;
    let r = job.run_to_end();
    let (predicted, used) = job.lookahead_use();
    let mut v = serde_json::to_value(&r)?;
    v["method"] = method.name().into();
    v["seed"] = args.seed.into();
    v["identity"] = key.into();
    v["engine"] = args.engine.engine.name().into();
    v["scoring"] = serde_json::json!({ "isa": scoring.isa.name(), "batch": scoring.batch, "scored_ahead": predicted, "used_ahead": used });
    out.print(&v, |w, _| {
        writeln!(
            w,
            "{method} seed {} on l1=({}, {}) l2=({}, {})",
            args.seed, design.l1.x, design.l1.y, design.l2.x, design.l2.y
        )?;
        writeln!(
            w,
            "evaluations       {} ({} steps, stopped: {:?})",
            r.evaluations, r.steps, r.stop_reason
        )?;
        match (r.evals_to_success, r.censored_as) {
            (Some(n), Some(_)) => writeln!(w, "evals to success  {n} (a step's best candidate)")?,
            (Some(n), None) => writeln!(w, "evals to success  {n} (the first candidate)")?,
            (None, Some(cap)) => writeln!(
                w,
                "evals to success  censored: counts as {cap} (no step's best candidate solved all four)"
            )?,
            (None, None) => writeln!(
                w,
                "evals to success  censored (no candidate solved all four)"
            )?,
        }
        if let Some(n) = r.first_candidate_success {
            writeln!(w, "first solver      evaluation {n}")?;
        }
        writeln!(
            w,
            "best loss         {:.6} at w1={:.6} w2={:.6}",
            r.best_loss, r.best_weights[0], r.best_weights[1]
        )
    })
}
