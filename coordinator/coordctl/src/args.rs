//! Flag groups several subcommands share: where campaign data comes from, the
//! simulation parameters, a body; and the parsers of their values. Each subcommand's
//! own flags sit next to its handler in `commands/`.

use std::path::PathBuf;

use clap::Args;
use goodbody_common::engine::Engine;
use goodbody_common::kernel::Isa;
use goodbody_common::sim::{Design, Preset, SimParams, Vec2};
use goodbody_process::flags::ConnArgs;

/// A coordinator, or a database file read directly.
#[derive(Debug, Args, Clone)]
pub struct SourceArgs {
    /// Connection to a running coordinator.
    #[command(flatten)]
    pub conn: ConnArgs,
    /// Read this campaign database directly instead (no server needed).
    #[arg(long, conflicts_with = "coordinator")]
    pub db: Option<PathBuf>,
}

/// Simulation parameters shared by the local science commands.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Named parameter preset: `reference` (dt 0.05, 10,000 steps) or `prose` (dt 0.1, 100,000 steps).
    #[arg(long, value_enum, default_value = "reference")]
    pub preset: Preset,
    /// Euler time step (overrides the preset).
    #[arg(long, value_parser = parse_finite, allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Number of Euler steps (overrides the preset).
    #[arg(long)]
    pub steps: Option<u32>,
}

impl SimArgs {
    /// The validated simulation parameters these flags describe.
    pub fn params(&self) -> anyhow::Result<SimParams> {
        let mut p = SimParams::preset(self.preset);
        if let Some(dt) = self.dt {
            p.dt = dt;
        }
        if let Some(steps) = self.steps {
            p.steps = steps;
        }
        p.validate().map_err(|e| anyhow::anyhow!("--{}", e))?;
        Ok(p)
    }
}

/// A body's two sensor offsets.
#[derive(Debug, Args)]
pub struct BodyArgs {
    /// Offset of sensor 1 in the body frame, as X,Y (each in [-0.5, 0.5]).
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub l1: Vec2,
    /// Offset of sensor 2 in the body frame, as X,Y (each in [-0.5, 0.5]).
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub l2: Vec2,
}

impl BodyArgs {
    /// The validated design.
    pub fn design(&self) -> anyhow::Result<Design> {
        let d = Design::new(self.l1, self.l2);
        d.validate()
            .map_err(|e| anyhow::anyhow!("invalid design (--l1/--l2): {e}"))?;
        Ok(d)
    }
}

/// Parses a finite number.
pub fn parse_finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("'{s}' is not a finite number"))
    }
}

/// Parses `X,Y` into a point.
pub fn parse_point(s: &str) -> Result<Vec2, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 2 {
        return Err(format!(
            "expected X,Y (two numbers separated by a comma), got '{s}'"
        ));
    }
    Ok(Vec2::new(parse_finite(parts[0])?, parse_finite(parts[1])?))
}

/// The simulator a command runs on.
#[derive(Debug, Args)]
pub struct EngineArgs {
    /// Simulator: `fast` (the SIMD kernel), `reference` (the scalar oracle), or
    /// `fast-libm` / `reference-libm` (the same on the platform's libm sine/cosine), or
    /// `julia-order` / `reference-julia-order` (the paper's reference code's order of
    /// operations with Julia's sine/cosine, an attempt at the reference's own bits).
    #[arg(long, value_enum, default_value = "fast")]
    pub engine: Engine,
    /// The kernel's instruction set (`avx512`, `avx2`, `baseline`; default: the best this
    /// CPU has). Every one gives the same bits; one the CPU lacks is refused.
    #[arg(long, value_enum)]
    pub isa: Option<Isa>,
}

impl EngineArgs {
    /// The instruction set asked for, if this CPU has it, else the best it has.
    pub fn isa(&self) -> anyhow::Result<Isa> {
        match self.isa {
            None => Ok(Isa::detect()),
            Some(isa) if isa.available() => Ok(isa),
            Some(isa) => anyhow::bail!(
                "--isa: this CPU cannot run the {} build (it has {})",
                isa.name(),
                Isa::detect().name()
            ),
        }
    }
}

/// A spec's error as the flag that set the value: `max_evals` reads `--max-evals`.
pub fn flag_error(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("--{}", e.to_string().replace('_', "-"))
}
