//! `coordctl design`: one design's sweep — its `g` counts, `M_L`, `M_CI` — and
//! optionally its overlap matrix as CSV or a picture.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use clap::Args;
use goodbody_common::kernel::choice::{self, Choice};
use goodbody_common::sim::Vec2;
use goodbody_common::sweep::{sweep_batch, sweep_design_in, DesignSweep, Grid};
use serde::Serialize;

use crate::args::{BodyArgs, EngineArgs, SimArgs};
use crate::output::Output;

/// Arguments of `coordctl design`.
#[derive(Debug, Args)]
pub struct DesignArgs {
    /// Where the sensors sit (`--l1`, `--l2`, or a general body's sensors).
    #[command(flatten)]
    pub body: BodyArgs,
    /// Values per weight on the policy grid (121 in the paper).
    #[arg(long, default_value_t = 121)]
    pub weights: usize,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// Write the overlap matrix (environments solved per policy) to this file: a picture
    /// for .png or .svg, CSV otherwise.
    #[arg(long)]
    pub matrix: Option<std::path::PathBuf>,
    /// The simulator.
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Time the kernel's builds on this CPU first (about a second, as a worker does at
    /// its start) and run the sweep on the fastest at its batch shape; the JSON then
    /// shows the timings and the choice (`choice`). Not with `--isa` or a scalar engine.
    #[arg(long)]
    pub calibrate: bool,
}

/// The JSON printed by `coordctl design --json`.
#[derive(Debug, Serialize)]
pub struct DesignReport {
    /// Sensor 1 offset.
    #[serde(with = "goodbody_common::sim::pair")]
    pub l1: Vec2,
    /// Sensor 2 offset.
    #[serde(with = "goodbody_common::sim::pair")]
    pub l2: Vec2,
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
    /// With `--calibrate`: the builds timed and the one each batch shape runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub choice: Option<Choice>,
}

/// Runs `coordctl design`.
pub fn run(args: &DesignArgs, out: &mut Output) -> Result<()> {
    let design = args.body.design()?;
    let params = args.sim.params()?;
    let grid = Grid::new(Grid::paper().sensor_points, args.weights)
        .map_err(|e| anyhow::anyhow!("--weights: {e}"))?;
    let engine = args.engine.engine;
    let mut isa = args.engine.isa()?;
    let choice = if args.calibrate {
        anyhow::ensure!(
            args.engine.isa.is_none() && !engine.is_scalar(),
            "--calibrate chooses the kernel's build: not with --isa or a scalar engine"
        );
        let c = goodbody_worker::calibration::install(
            None,
            &[choice::shape_of(sweep_batch(&grid))],
            goodbody_worker::calibration::BUDGET / 4,
        );
        if let Some((chosen, _)) = c.for_batch(sweep_batch(&grid)) {
            isa = chosen;
        }
        Some(c.clone())
    } else {
        None
    };
    let build = (!engine.is_scalar()).then_some(isa);
    let r = sweep_design_in(engine.arithmetic(), build, &design, &grid, &params);
    if let Some(path) = &args.matrix {
        match path.extension().and_then(|e| e.to_str()) {
            Some("png" | "svg") => {
                let title = format!(
                    "l1=({}, {}) l2=({}, {}): environments solved (red 0 .. blue 4)",
                    design.l1.x, design.l1.y, design.l2.x, design.l2.y
                );
                goodbody_report::figures::overlap_figure(
                    path,
                    &title,
                    grid.weight_points,
                    &r.overlap,
                )
            }
            _ => write_matrix(path, &grid, &r),
        }
        .with_context(|| format!("writing --matrix {}", path.display()))?;
    }
    let report = DesignReport {
        l1: design.l1,
        l2: design.l2,
        design: Grid::paper().design_index(&design),
        g: r.g,
        m_l: r.m_l,
        m_ci: r.m_ci,
        steps_executed: r.steps_executed,
        weight_points: grid.weight_points,
        dt: params.dt,
        steps: params.steps,
        engine: args.engine.engine.name(),
        isa: isa.name(),
        choice,
    };
    out.print(&report, |w, r| {
        let index = r
            .design
            .map(|i| format!(" (design {i})"))
            .unwrap_or_default();
        writeln!(
            w,
            "design l1=({}, {}) l2=({}, {}){index}",
            r.l1.x, r.l1.y, r.l2.x, r.l2.y
        )?;
        writeln!(w, "policies     {} x {}", r.weight_points, r.weight_points)?;
        writeln!(w, "g0..g4       {:?}", r.g)?;
        writeln!(w, "M_L          {:.6}", r.m_l)?;
        writeln!(w, "M_CI         {:.6}", r.m_ci)?;
        writeln!(w, "Euler steps  {}", r.steps_executed)?;
        match &r.choice {
            Some(c) => {
                let timed: Vec<String> = c
                    .timings
                    .iter()
                    .map(|t| format!("{}x{} {:.2}", t.isa.name(), t.lanes, t.ns_per_lane_step))
                    .collect();
                writeln!(
                    w,
                    "kernel       {} (ns per lane-step: {})",
                    r.isa,
                    timed.join(", ")
                )
            }
            None => Ok(()),
        }
    })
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
