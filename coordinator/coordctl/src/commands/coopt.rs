//! `coordctl coopt`: one co-optimization job (model.md §5, with the DTW progression of
//! §6) on this machine.

use std::io::Write;

use anyhow::{Context, Result};
use clap::Args;
use goodbody_common::job::coopt::{self, CooptJob, CooptSpec, Variant};
use goodbody_common::job::scoring::Scoring;
use goodbody_common::optim::Budget;
use goodbody_common::rng::Rng;
use goodbody_common::sweep::Grid;

use crate::args::{flag_error, EngineArgs, SimArgs};
use crate::output::Output;

/// Arguments of `coordctl coopt`.
#[derive(Debug, Args)]
pub struct CooptArgs {
    /// `coopt` (body and policy, 6 parameters), `baseline` (policy on the baseline body) or
    /// `coopt_homeostasis` (as `coopt`, with the homeostasis score a fifth objective).
    #[arg(long, value_enum)]
    pub variant: Variant,
    /// The run's seed (the paper uses 1..30).
    #[arg(long)]
    pub seed: u64,
    /// The campaign seed the job's random stream is derived from.
    #[arg(long, default_value_t = 1)]
    pub campaign_seed: u64,
    /// Evaluation budget (MaxFuncEvals; the paper uses 500).
    #[arg(long, default_value_t = 500)]
    pub max_evals: u64,
    /// Use every N-th kept state in the DTW signals (1 = every state, as the reference),
    /// those of `coopt_homeostasis`'s fifth objective too.
    #[arg(long, default_value_t = 1)]
    pub dtw_stride: usize,
    /// Skip the DTW homeostasis progression.
    #[arg(long)]
    pub no_dtw: bool,
    /// Write the reference's fix of Borg's population-slot defect (see optimizers.md pitfall 6).
    #[arg(long)]
    pub fix_transient_slot: bool,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// The simulator that scores candidates (every engine with the same sine/cosine gives
    /// the same run; DTW signals always come from the scalar reference's traces).
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Sweep the final body over the paper's weight grid (14,641 policies) when the run
    /// ends, as `[coopt] sweep_final_body` does: its `M_L`, `M_CI` and `g`.
    #[arg(long)]
    pub sweep_final_body: bool,
    /// Write the per-step trace to this CSV file.
    #[arg(long)]
    pub trace: Option<std::path::PathBuf>,
}
/// Runs `coordctl coopt`: one co-optimization job, locally.
pub fn run(args: &CooptArgs, out: &mut Output) -> Result<()> {
    let variant = args.variant;
    let mut spec = CooptSpec::new(variant);
    spec.params = args.sim.params()?;
    spec.borg.budget =
        Budget::from_limits(None, Some(args.max_evals), Budget::evals(500)).map_err(flag_error)?;
    spec.borg.fix_transient_slot = args.fix_transient_slot;
    spec.dtw = !args.no_dtw;
    spec.dtw_stride = args.dtw_stride;
    let key = coopt::identity(variant, args.seed);
    // The spec checks itself (dtw_stride and all), as a campaign's jobs do.
    spec.validate().map_err(flag_error)?;
    let scoring = Scoring {
        engine: args.engine.engine,
        isa: args.engine.isa()?,
        ..Scoring::default()
    };
    let mut job = CooptJob::scored(spec, Rng::for_job(args.campaign_seed, &key), scoring)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let r = job.run_to_end();
    let final_body = if args.sweep_final_body {
        job.sweep_final_body(&Grid::paper())
    } else {
        None
    };
    if let Some(path) = &args.trace {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("creating --trace {}", path.display()))?,
        );
        writeln!(f, "evaluation,mean,best,worst,solved")?;
        for t in &r.trace {
            writeln!(
                f,
                "{},{},{},{},{}",
                t.evaluation, t.mean, t.best, t.worst, t.solved
            )?;
        }
        f.flush().context("writing --trace")?;
    }
    let mut v = serde_json::to_value(&r)?;
    v["variant"] = variant.name().into();
    v["seed"] = args.seed.into();
    v["identity"] = key.into();
    if let Some(b) = &final_body {
        v["final_body"] = serde_json::to_value(b)?;
    }
    v["engine"] = args.engine.engine.name().into();
    v["scoring"] = serde_json::json!({ "isa": scoring.isa.name() });
    out.print(&v, |w, _| {
        writeln!(w, "{variant} seed {}", args.seed)?;
        writeln!(w, "evaluations       {} ({} steps)", r.evaluations, r.steps)?;
        match (r.best_candidate_success(4), r.evals_to_success) {
            (Some(n), Some(f)) => writeln!(
                w,
                "evals to success  {n} (best candidate; first candidate {f})"
            )?,
            (None, Some(f)) => writeln!(
                w,
                "evals to success  censored (best candidate; first candidate {f})"
            )?,
            (_, None) => writeln!(w, "evals to success  censored")?,
        }
        writeln!(w, "best genome       {:?}", r.best_genome)?;
        writeln!(w, "best objectives   {:?}", r.best_objectives)?;
        if let (Some(first), Some(last)) = (r.dtw.first(), r.dtw.last()) {
            writeln!(
                w,
                "DTW score         {:.6} -> {:.6} over {} best changes",
                first.score,
                last.score,
                r.dtw.len()
            )?;
        }
        if let Some(b) = &final_body {
            writeln!(
                w,
                "final body        M_L {:.6}, M_CI {:.6}, g {:?}",
                b.m_l, b.m_ci, b.g
            )?;
        }
        Ok(())
    })
}
