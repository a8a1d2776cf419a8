//! `coordctl verify-kernel`: the fast kernel's sweeps against the scalar reference's
//! on sampled designs, as an agreement table with the fidelity criteria of issue #6
//! (≥ 99.9% of policies agree, every `g_k` within 2, the baseline exact). Against
//! `reference` (same sine/cosine) agreement is exact by construction and anything less is
//! a bug; `--against reference-libm` measures the model's sensitivity to the last bit of
//! sin/cos instead; `--against reference-julia-order` checks the kernel in the reference
//! code's order of operations (`julia-order`) against its scalar form, exact too.

use std::time::Instant;

use anyhow::{bail, Result};
use clap::Args;
use goodbody_common::engine::Engine;
use goodbody_common::kernel::choice::{Choice, SHAPES};
use goodbody_common::kernel::Isa;
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, Vec2};
use goodbody_common::sweep::{sweep_batch, sweep_design_with, GCounts, Grid};
use serde::Serialize;

use crate::args::SimArgs;
use crate::output::Output;

/// Arguments of `coordctl verify-kernel`.
#[derive(Debug, Args)]
pub struct VerifyKernelArgs {
    /// Designs to compare: the baseline plus this many minus one drawn at random.
    #[arg(long, default_value_t = 20)]
    pub designs: usize,
    /// Seed of the design sample.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Values per weight on the policy grid (121 in the paper).
    #[arg(long, default_value_t = 121)]
    pub weights: usize,
    /// The engine the fast kernel is compared with: `reference` (the scalar oracle, same
    /// sine/cosine: must agree exactly) or `reference-libm` (the scalar model on the
    /// platform's libm: shows how much a last-bit change of sin/cos moves the results), or
    /// `reference-julia-order` (then the kernel runs in the reference code's order of
    /// operations, `julia-order`, and must agree exactly).
    #[arg(long, value_enum, default_value = "reference")]
    pub against: Engine,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
}

/// Smallest share of policies whose overlap value must agree.
pub const MIN_AGREEMENT: f64 = 0.999;
/// Largest allowed difference of any `g_k`.
pub const MAX_G_DIFFERENCE: u64 = 2;

/// One compared design.
#[derive(Debug, Serialize)]
pub struct DesignCheck {
    /// Design index on the grid.
    pub design: usize,
    /// Sensor 1 offset.
    #[serde(with = "goodbody_common::sim::pair")]
    pub l1: Vec2,
    /// Sensor 2 offset.
    #[serde(with = "goodbody_common::sim::pair")]
    pub l2: Vec2,
    /// Share of policies with the same overlap value.
    pub agreement: f64,
    /// Policies whose overlap value differs.
    pub differing: usize,
    /// `g` of the fast kernel.
    pub g_fast: GCounts,
    /// `g` of the reference.
    pub g_reference: GCounts,
    /// `max_k |g_fast[k] - g_reference[k]|`.
    pub max_g_difference: u64,
    /// Wall seconds of the fast sweep.
    pub fast_seconds: f64,
    /// Wall seconds of the reference sweep.
    pub reference_seconds: f64,
}

/// The whole comparison.
#[derive(Debug, Serialize)]
pub struct Verification {
    /// Instruction set of the fast kernel (the one measured fastest for a batch of the
    /// sweep, `sweep_batch`: `choice`).
    pub isa: &'static str,
    /// The kernel's builds timed on this CPU at each batch shape, and the one each
    /// shape runs, as a worker chooses them at its start (the sweeps here run them).
    pub choice: Choice,
    /// The kernel engine (`fast`, or `julia-order` against its scalar form).
    pub kernel: &'static str,
    /// The engine compared with.
    pub against: &'static str,
    /// Every compared design.
    pub designs: Vec<DesignCheck>,
    /// Smallest agreement over the designs.
    pub min_agreement: f64,
    /// Largest `g` difference over the designs.
    pub max_g_difference: u64,
    /// Whether the baseline's `g` is identical.
    pub baseline_exact: bool,
    /// Whether every criterion holds.
    pub passed: bool,
}

/// The baseline and `n - 1` other distinct designs drawn with `seed`.
fn sample(grid: &Grid, n: usize, seed: u64) -> Vec<usize> {
    let baseline = grid.design_index(&Design::baseline());
    let mut out: Vec<usize> = baseline.into_iter().collect();
    let mut rng = Rng::seed(seed);
    while out.len() < n.min(grid.designs()) {
        let d = rng.below(grid.designs());
        if !out.contains(&d) {
            out.push(d);
        }
    }
    out.truncate(n);
    out
}

/// Runs `coordctl verify-kernel`. Fails (non-zero exit) when a criterion does not hold.
pub fn run(args: &VerifyKernelArgs, out: &mut Output) -> Result<()> {
    if args.designs == 0 {
        bail!("--designs must be at least 1");
    }
    let kernel = match args.against {
        Engine::Reference | Engine::ReferenceLibm => Engine::Fast,
        Engine::ReferenceJuliaOrder => Engine::JuliaOrder,
        other => bail!(
            "--against must be reference, reference-libm or reference-julia-order, not {}",
            other.name()
        ),
    };
    let params = args.sim.params()?;
    let grid = Grid::new(Grid::paper().sensor_points, args.weights)
        .map_err(|e| anyhow::anyhow!("--weights: {e}"))?;
    let choice =
        goodbody_worker::calibration::install(None, &SHAPES, goodbody_worker::calibration::BUDGET);
    let isa = choice
        .for_batch(sweep_batch(&grid))
        .map_or(Isa::detect(), |(isa, _)| isa);
    let baseline = grid.design_index(&Design::baseline());
    let mut designs = Vec::new();
    for d in sample(&grid, args.designs, args.seed) {
        let design = grid.design(d)?;
        let t = Instant::now();
        let fast = sweep_design_with(kernel, &design, &grid, &params);
        let fast_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let slow = sweep_design_with(args.against, &design, &grid, &params);
        let reference_seconds = t.elapsed().as_secs_f64();
        let differing = fast
            .overlap
            .iter()
            .zip(&slow.overlap)
            .filter(|(a, b)| a != b)
            .count();
        let max_g_difference = (0..5)
            .map(|k| fast.g[k].abs_diff(slow.g[k]))
            .max()
            .unwrap_or(0);
        let c = DesignCheck {
            design: d,
            l1: design.l1,
            l2: design.l2,
            agreement: 1.0 - differing as f64 / grid.policies() as f64,
            differing,
            g_fast: fast.g,
            g_reference: slow.g,
            max_g_difference,
            fast_seconds,
            reference_seconds,
        };
        designs.push(c);
    }
    let min_agreement = designs.iter().map(|c| c.agreement).fold(1.0, f64::min);
    let max_g_difference = designs
        .iter()
        .map(|c| c.max_g_difference)
        .max()
        .unwrap_or(0);
    let baseline_exact = designs
        .iter()
        .filter(|c| Some(c.design) == baseline)
        .all(|c| c.g_fast == c.g_reference);
    let passed =
        min_agreement >= MIN_AGREEMENT && max_g_difference <= MAX_G_DIFFERENCE && baseline_exact;
    let v = Verification {
        isa: isa.name(),
        choice: choice.clone(),
        kernel: kernel.name(),
        against: args.against.name(),
        designs,
        min_agreement,
        max_g_difference,
        baseline_exact,
        passed,
    };
    out.print(&v, |out, v| {
        write_choice(out, &v.choice)?;
        writeln!(out, "{} kernel ({}) against {}, {}x{} policies", v.kernel, v.isa, v.against, grid.weight_points, grid.weight_points)?;
        writeln!(out, "{:>6}  {:>16} {:>16}  {:>9} {:>5}  {:>32}  {:>32}  {:>4}  {:>7} {:>7}", "design", "l1", "l2", "agree", "diff", "g fast", "g reference", "|dg|", "fast s", "ref s")?;
        for c in &v.designs {
            writeln!(
                out,
                "{:>6}  {:>16} {:>16}  {:>8.4}% {:>5}  {:>32}  {:>32}  {:>4}  {:>7.2} {:>7.2}",
                c.design,
                format!("({}, {})", c.l1.x, c.l1.y),
                format!("({}, {})", c.l2.x, c.l2.y),
                100.0 * c.agreement,
                c.differing,
                format!("{:?}", c.g_fast),
                format!("{:?}", c.g_reference),
                c.max_g_difference,
                c.fast_seconds,
                c.reference_seconds
            )?;
        }
        let speedup: f64 = v.designs.iter().map(|c| c.reference_seconds).sum::<f64>() / v.designs.iter().map(|c| c.fast_seconds).sum::<f64>();
        writeln!(
            out,
            "min agreement {:.4}% (need >= {:.1}%), max |dg| {} (need <= {}), baseline exact: {}, wall speed-up {:.1}x: {}",
            100.0 * v.min_agreement,
            100.0 * MIN_AGREEMENT,
            v.max_g_difference,
            MAX_G_DIFFERENCE,
            v.baseline_exact,
            speedup,
            if v.passed { "PASS" } else { "FAIL" }
        )
    })?;
    if !v.passed {
        bail!("the fast kernel does not meet the fidelity criteria");
    }
    Ok(())
}

/// The measured choice: per batch shape, the build and width chosen, then every timing.
fn write_choice(out: &mut dyn std::io::Write, c: &Choice) -> std::io::Result<()> {
    if let Some(isa) = c.forced {
        return writeln!(out, "kernel build forced: {}", isa.name());
    }
    writeln!(
        out,
        "kernel builds by measurement, ns per lane-step (the chosen first):"
    )?;
    for chosen in c.chosen() {
        let others: Vec<String> = c
            .timings
            .iter()
            .filter(|t| t.trajectories == chosen.trajectories && **t != chosen)
            .map(|t| format!("{}x{} {:.2}", t.isa.name(), t.lanes, t.ns_per_lane_step))
            .collect();
        writeln!(
            out,
            "  {:>3} trajectories: {}x{} {:.2}   ({})",
            chosen.trajectories,
            chosen.isa.name(),
            chosen.lanes,
            chosen.ns_per_lane_step,
            others.join(", ")
        )?;
    }
    Ok(())
}
