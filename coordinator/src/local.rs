//! The local science commands of `coordctl` (`design`, `simulate`): one computation,
//! run in this process, printed as text or JSON.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use goodbody_common::sim::{self, Design, Policy, Stop};
use goodbody_common::kernel::Isa;
use goodbody_common::sweep::{sweep_design_with, DesignSweep, Grid};
use serde::Serialize;

use goodbody_common::coopt::{self, CooptJob, CooptSpec, Variant};
use goodbody_common::optim::{Budget, Method};
use goodbody_common::rng::Rng;
use goodbody_common::training::{self, TrainingJob, TrainingSpec};

use crate::cli::{CooptArgs, DesignArgs, SimulateArgs, TrainArgs};

fn design_of(l1: sim::Vec2, l2: sim::Vec2) -> Result<Design> {
    let d = Design::new(l1, l2);
    d.validate().map_err(|e| anyhow::anyhow!("invalid design (--l1/--l2): {e}"))?;
    Ok(d)
}

/// The JSON printed by `coordctl design --json`.
#[derive(Debug, Serialize)]
pub struct DesignReport {
    /// Sensor 1 offset.
    pub l1: [f64; 2],
    /// Sensor 2 offset.
    pub l2: [f64; 2],
    /// The design's index on the paper's 9-point sensor grid, when it lies on it.
    pub design: Option<usize>,
    /// `g_0..g_4`.
    pub g: [u64; 5],
    /// Learnability.
    pub m_l: f64,
    /// Resistance to catastrophic interference.
    pub m_ci: f64,
    /// Euler steps executed over all trajectories.
    pub steps_executed: u64,
    /// Weight grid size.
    pub weight_points: usize,
    /// Euler time step.
    pub dt: f64,
    /// Maximum Euler steps per trajectory.
    pub steps: u32,
    /// The simulator (`fast` or `reference`).
    pub engine: &'static str,
    /// The instruction set the fast kernel ran with.
    pub isa: &'static str,
}

/// Runs `coordctl design`.
pub fn design(args: &DesignArgs, out: &mut dyn Write) -> Result<()> {
    let design = design_of(args.body.l1, args.body.l2)?;
    let params = args.sim.params()?;
    let grid = Grid::new(Grid::paper().sensor_points, args.weights).map_err(|e| anyhow::anyhow!("--weights: {e}"))?;
    let r = sweep_design_with(args.engine, &design, &grid, &params);
    if let Some(path) = &args.matrix {
        match path.extension().and_then(|e| e.to_str()) {
            Some("png") | Some("svg") => {
                let title = format!("l1=({}, {}) l2=({}, {}): environments solved (red 0 .. blue 4)", design.l1.x, design.l1.y, design.l2.x, design.l2.y);
                crate::report::figures::overlap_figure(path, &title, grid.weight_points, &r.overlap)
            }
            _ => write_matrix(path, &grid, &r),
        }
        .with_context(|| format!("writing --matrix {}", path.display()))?;
    }
    let report = DesignReport {
        l1: [design.l1.x, design.l1.y],
        l2: [design.l2.x, design.l2.y],
        design: Grid::paper().design_index(&design),
        g: r.g,
        m_l: r.m_l,
        m_ci: r.m_ci,
        steps_executed: r.steps_executed,
        weight_points: grid.weight_points,
        dt: params.dt,
        steps: params.steps,
        engine: args.engine.name(),
        isa: Isa::detect().name(),
    };
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        let index = report.design.map(|i| format!(" (design {i})")).unwrap_or_default();
        writeln!(out, "design l1=({}, {}) l2=({}, {}){index}", report.l1[0], report.l1[1], report.l2[0], report.l2[1])?;
        writeln!(out, "policies     {} x {}", grid.weight_points, grid.weight_points)?;
        writeln!(out, "g0..g4       {:?}", report.g)?;
        writeln!(out, "M_L          {:.6}", report.m_l)?;
        writeln!(out, "M_CI         {:.6}", report.m_ci)?;
        writeln!(out, "Euler steps  {}", report.steps_executed)?;
    }
    Ok(())
}

fn write_matrix(path: &Path, grid: &Grid, r: &DesignSweep) -> Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(f, "w1\\w2")?;
    for j in 0..grid.weight_points {
        write!(f, ",{}", grid.weight_value(j))?;
    }
    writeln!(f)?;
    for i in 0..grid.weight_points {
        write!(f, "{}", grid.weight_value(i))?;
        for j in 0..grid.weight_points {
            write!(f, ",{}", r.overlap_at(i, j))?;
        }
        writeln!(f)?;
    }
    f.flush()?;
    Ok(())
}

/// The JSON printed by `coordctl simulate --json`.
#[derive(Debug, Serialize)]
pub struct SimulateReport {
    /// Minimum distance from the light per environment.
    pub scores: [f64; 4],
    /// Whether each environment was solved.
    pub success: [bool; 4],
    /// Euler steps executed per environment.
    pub steps_executed: [u32; 4],
}

/// Runs `coordctl simulate`.
pub fn simulate(args: &SimulateArgs, out: &mut dyn Write) -> Result<()> {
    let design = design_of(args.body.l1, args.body.l2)?;
    let policy = Policy::new(args.w1, args.w2);
    policy.validate().map_err(|e| anyhow::anyhow!("invalid policy (--w1/--w2): {e}"))?;
    let params = args.sim.params()?;
    let mut trace_file = match &args.trace {
        Some(path) => {
            let mut f = std::io::BufWriter::new(
                std::fs::File::create(path).with_context(|| format!("creating --trace {}", path.display()))?,
            );
            writeln!(f, "env,step,t,x,y,a,s1,s2")?;
            Some(f)
        }
        None => None,
    };
    let mut report = SimulateReport { scores: [0.0; 4], success: [false; 4], steps_executed: [0; 4] };
    for (k, start) in params.start_states().into_iter().enumerate() {
        let (o, points) = sim::trace(&design, &policy, start, &params, Stop::Exact);
        report.scores[k] = o.min_distance;
        report.success[k] = o.success;
        report.steps_executed[k] = o.steps_executed;
        if let Some(f) = trace_file.as_mut() {
            for (n, p) in points.iter().enumerate() {
                let s = p.state;
                writeln!(f, "{k},{n},{},{},{},{},{},{}", n as f64 * params.dt, s.x, s.y, s.a, p.sensors[0], p.sensors[1])?;
            }
        }
    }
    if let Some(mut f) = trace_file {
        f.flush().context("writing --trace")?;
    }
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        for k in 0..4 {
            writeln!(
                out,
                "environment {k}: min distance {:.6} {}",
                report.scores[k],
                if report.success[k] { "solved" } else { "not solved" }
            )?;
        }
    }
    Ok(())
}

/// Runs `coordctl train`: one training job, locally.
pub fn train(args: &TrainArgs, out: &mut dyn Write) -> Result<()> {
    let design = design_of(args.body.l1, args.body.l2)?;
    let method = Method::parse(&args.method).map_err(|e| anyhow::anyhow!("--method: {e}"))?;
    if !method.is_single_objective() {
        anyhow::bail!("--method: {method} is multi-objective; use `coordctl coopt`");
    }
    let mut spec = TrainingSpec::new(design, method);
    spec.params = args.sim.params()?;
    spec.stop_at_success = !args.no_stop_at_success;
    spec.budget = match (args.max_steps, args.max_evals) {
        (_, Some(0)) => anyhow::bail!("--max-evals must be at least 1"),
        (Some(0), _) => anyhow::bail!("--max-steps must be at least 1"),
        (_, Some(n)) => Budget::evals(n),
        (Some(n), None) => Budget::steps(n),
        (None, None) => Budget::default(),
    };
    let key = training::job_key(&design, method, args.seed);
    let mut job = TrainingJob::new(spec, Rng::for_job(args.campaign_seed, &key)).map_err(|e| anyhow::anyhow!("{e}"))?;
    let r = job.run_to_end();
    if args.json {
        let mut v = serde_json::to_value(&r)?;
        v["method"] = method.name().into();
        v["seed"] = args.seed.into();
        v["job_key"] = key.into();
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        writeln!(out, "{method} seed {} on l1=({}, {}) l2=({}, {})", args.seed, design.l1.x, design.l1.y, design.l2.x, design.l2.y)?;
        writeln!(out, "evaluations       {} ({} steps, stopped: {:?})", r.evaluations, r.steps, r.stop_reason)?;
        match r.evals_to_success {
            Some(n) => writeln!(out, "evals to success  {n}")?,
            None => writeln!(out, "evals to success  censored (no candidate solved all four)")?,
        }
        writeln!(out, "best loss         {:.6} at w1={:.6} w2={:.6}", r.best_loss, r.best_weights[0], r.best_weights[1])?;
    }
    Ok(())
}

/// Runs `coordctl coopt`: one co-optimization job, locally.
pub fn coopt(args: &CooptArgs, out: &mut dyn Write) -> Result<()> {
    let variant = Variant::parse(&args.variant).map_err(|e| anyhow::anyhow!("--variant: {e}"))?;
    if args.max_evals == 0 {
        anyhow::bail!("--max-evals must be at least 1");
    }
    if args.dtw_stride == 0 {
        anyhow::bail!("--dtw-stride must be at least 1");
    }
    let mut spec = CooptSpec::new(variant);
    spec.params = args.sim.params()?;
    spec.borg.budget = Budget::evals(args.max_evals);
    spec.borg.fix_transient_slot = args.fix_transient_slot;
    spec.dtw = !args.no_dtw;
    spec.dtw_stride = args.dtw_stride;
    let key = coopt::job_key(variant, args.seed);
    let mut job = CooptJob::new(spec, Rng::for_job(args.campaign_seed, &key)).map_err(|e| anyhow::anyhow!("{e}"))?;
    let r = job.run_to_end();
    if let Some(path) = &args.trace {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating --trace {}", path.display()))?,
        );
        writeln!(f, "evaluation,mean,best,worst,solved")?;
        for t in &r.trace {
            writeln!(f, "{},{},{},{},{}", t.evaluation, t.mean, t.best, t.worst, t.solved)?;
        }
        f.flush().context("writing --trace")?;
    }
    if args.json {
        let mut v = serde_json::to_value(&r)?;
        v["variant"] = variant.name().into();
        v["seed"] = args.seed.into();
        v["job_key"] = key.into();
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        writeln!(out, "{variant} seed {}", args.seed)?;
        writeln!(out, "evaluations       {} ({} steps)", r.evaluations, r.steps)?;
        match r.evals_to_success {
            Some(n) => writeln!(out, "evals to success  {n}")?,
            None => writeln!(out, "evals to success  censored")?,
        }
        writeln!(out, "best genome       {:?}", r.best_genome)?;
        writeln!(out, "best objectives   {:?}", r.best_objectives)?;
        if let (Some(first), Some(last)) = (r.dtw.first(), r.dtw.last()) {
            writeln!(out, "DTW score         {:.6} -> {:.6} over {} best changes", first.score, last.score, r.dtw.len())?;
        }
    }
    Ok(())
}
