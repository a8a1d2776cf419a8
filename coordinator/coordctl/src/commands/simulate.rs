//! `coordctl simulate`: one policy of one design in the four environments, with its
//! trajectories on request.

use std::io::Write;

use anyhow::{Context, Result};
use clap::Args;
use goodbody_common::sim::{self, Policy, Stop};
use serde::Serialize;

use crate::args::{parse_finite, BodyArgs, SimArgs};
use crate::output::Output;

/// Arguments of `coordctl simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Where the sensors sit (`--l1`, `--l2`, or a general body's sensors).
    #[command(flatten)]
    pub body: BodyArgs,
    /// Weight from sensor 2 to motor 1, in [-1, 1].
    #[arg(long, value_parser = parse_finite, allow_hyphen_values = true)]
    pub w1: f64,
    /// Weight from sensor 1 to motor 2, in [-1, 1].
    #[arg(long, value_parser = parse_finite, allow_hyphen_values = true)]
    pub w2: f64,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// Write every kept state with its sensor readings to this CSV file.
    #[arg(long)]
    pub trace: Option<std::path::PathBuf>,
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

/// One environment's kept states: time, position, heading and both sensor readings per
/// Euler step kept, in the order simulated (what `--trace` writes, and what
/// `goodbody.simulate` hands Python as arrays).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Time of each kept state.
    pub t: Vec<f64>,
    /// Position, x.
    pub x: Vec<f64>,
    /// Position, y.
    pub y: Vec<f64>,
    /// Heading.
    pub a: Vec<f64>,
    /// Sensor 1's reading.
    pub s1: Vec<f64>,
    /// Sensor 2's reading.
    pub s2: Vec<f64>,
}

/// Simulates the policy the flags name in the four environments: the report and each
/// environment's trace.
pub fn simulate(args: &SimulateArgs) -> Result<(SimulateReport, Vec<Trace>)> {
    let design = args.body.design()?;
    let policy = Policy::new(args.w1, args.w2);
    policy
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid policy (--w1/--w2): {e}"))?;
    let params = args.sim.params()?;
    let mut report = SimulateReport {
        scores: [0.0; 4],
        success: [false; 4],
        steps_executed: [0; 4],
    };
    let mut traces = Vec::new();
    for (k, start) in params.start_states().into_iter().enumerate() {
        let (o, points) = sim::trace(&design, &policy, start, &params, Stop::Exact);
        report.scores[k] = o.min_distance;
        report.success[k] = o.success;
        report.steps_executed[k] = o.steps_executed;
        let mut t = Trace::default();
        for (n, p) in points.iter().enumerate() {
            t.t.push(n as f64 * params.dt);
            t.x.push(p.state.x);
            t.y.push(p.state.y);
            t.a.push(p.state.a);
            t.s1.push(p.sensors[0]);
            t.s2.push(p.sensors[1]);
        }
        traces.push(t);
    }
    Ok((report, traces))
}

/// Runs `coordctl simulate`.
pub fn run(args: &SimulateArgs, out: &mut Output) -> Result<()> {
    let (report, traces) = simulate(args)?;
    if let Some(path) = &args.trace {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("creating --trace {}", path.display()))?,
        );
        writeln!(f, "env,step,t,x,y,a,s1,s2")?;
        for (k, t) in traces.iter().enumerate() {
            for n in 0..t.t.len() {
                writeln!(
                    f,
                    "{k},{n},{},{},{},{},{},{}",
                    t.t[n], t.x[n], t.y[n], t.a[n], t.s1[n], t.s2[n]
                )?;
            }
        }
        f.flush().context("writing --trace")?;
    }
    out.print(&report, |w, r| {
        for k in 0..4 {
            writeln!(
                w,
                "environment {k}: min distance {:.6} {}",
                r.scores[k],
                if r.success[k] { "solved" } else { "not solved" }
            )?;
        }
        Ok(())
    })
}
