//! Command-line definitions of `coordctl` and the parsing of its values.

use clap::{Args, Parser, Subcommand};
use goodbody_common::sim::{SimParams, Vec2};
use goodbody_common::sweep::Engine;

/// goodbody's control tool: run science locally, drive and inspect campaigns.
#[derive(Debug, Parser)]
#[command(name = "coordctl", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `coordctl`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Sweep every policy of one design: its g counts, M_L and M_CI.
    Design(DesignArgs),
    /// Simulate one policy of one design in the four environments.
    Simulate(SimulateArgs),
    /// Train a policy for one fixed design with one optimizer and seed (one training job).
    Train(TrainArgs),
    /// Co-optimize body and policy with Borg MOEA (one co-optimization job).
    Coopt(CooptArgs),
    /// Validate a campaign file and submit its jobs (submitting twice adds nothing).
    Submit(SubmitArgs),
    /// Job counts per phase, workers, throughput, CPU time and ETA.
    Status(StatusArgs),
    /// Return jobs to pending (failed ones, given ids, or a whole phase).
    Resubmit(ResubmitArgs),
    /// Cancel jobs that have not finished.
    Cancel(CancelArgs),
    /// Write one phase's results as CSV or JSON.
    Export(ExportArgs),
    /// List registered workers.
    Workers(WorkersArgs),
    /// Run a whole campaign on this machine: embedded coordinator and local workers.
    Run(RunArgs),
    /// Write the report (report.md, report.json, figures) of a campaign's results.
    Report(ReportArgs),
    /// Write a consistent snapshot of a campaign database (safe while the coordinator runs).
    Backup(BackupArgs),
    /// Load-test the coordinator with noop jobs through real gRPC and a real SQLite file.
    Bench(BenchArgs),
    /// Compare the fast kernel's sweeps with the scalar reference's on sampled designs.
    VerifyKernel(VerifyKernelArgs),
}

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
    /// platform's libm: shows how much a last-bit change of sin/cos moves the results).
    #[arg(long, default_value = "reference", value_parser = parse_engine)]
    pub against: Engine,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Noop jobs to push through.
    #[arg(long, default_value_t = 20_000)]
    pub jobs: u64,
    /// Concurrent simulated workers (each with its own connection).
    #[arg(long, default_value_t = 64)]
    pub workers: usize,
    /// Leases per acquire and results per completion request.
    #[arg(long, default_value_t = 4)]
    pub batch: u32,
    /// Offered load in completions per second over all workers, each worker pacing its
    /// acquire/complete cycles on a fixed schedule (open loop). 0: every worker runs
    /// flat out (closed loop), which measures the most the coordinator can take.
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl backup`.
#[derive(Debug, Args)]
pub struct BackupArgs {
    /// The campaign database.
    #[arg(long)]
    pub db: std::path::PathBuf,
    /// The snapshot file to create (must not exist).
    #[arg(long)]
    pub out: std::path::PathBuf,
}

/// Arguments of `coordctl report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Where to read.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Output folder.
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Also read these campaign databases and merge their results into one report: a
    /// campaign split into parts (each its own database), or the sweep, training and
    /// co-optimization campaigns of one reproduction. Repeatable; a job (campaign and
    /// identity) found twice counts once.
    #[arg(long, value_name = "DB")]
    pub merge: Vec<std::path::PathBuf>,
}

/// How to reach a coordinator.
#[derive(Debug, Args, Clone)]
pub struct ConnArgs {
    /// Coordinator URL, e.g. http://127.0.0.1:50051 [env: GOODBODY_COORDINATOR, used only
    /// when neither --coordinator nor --db is given].
    #[arg(long)]
    pub coordinator: Option<String>,
    /// File holding the shared token (else GOODBODY_TOKEN_FILE, else GOODBODY_TOKEN).
    #[arg(long)]
    pub token_file: Option<std::path::PathBuf>,
    /// PEM CA certificate to trust when the coordinator uses TLS.
    #[arg(long)]
    pub tls_ca: Option<std::path::PathBuf>,
}

impl ConnArgs {
    /// The coordinator's URL: `--coordinator`, else `GOODBODY_COORDINATOR`.
    ///
    /// The environment is read here and not by clap, so that it is only a default: a
    /// flag on the command line (`--coordinator`, or `--db` instead) always wins.
    pub fn url(&self) -> Option<String> {
        self.coordinator.clone().or_else(|| std::env::var("GOODBODY_COORDINATOR").ok().filter(|u| !u.is_empty()))
    }
}

/// A coordinator, or a database file read directly.
#[derive(Debug, Args, Clone)]
pub struct SourceArgs {
    /// Connection to a running coordinator.
    #[command(flatten)]
    pub conn: ConnArgs,
    /// Read this campaign database directly instead (no server needed).
    #[arg(long, conflicts_with = "coordinator")]
    pub db: Option<std::path::PathBuf>,
}

/// Arguments of `coordctl submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The campaign file.
    pub campaign: std::path::PathBuf,
    /// Where to submit.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Where to look.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Group by phase, method or design.
    #[arg(long, default_value = "phase")]
    pub by: String,
    /// Keep showing live progress bars until every job is finished.
    #[arg(long)]
    pub watch: bool,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl resubmit`.
#[derive(Debug, Args)]
pub struct ResubmitArgs {
    /// Where.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Every failed job.
    #[arg(long, conflicts_with_all = ["job", "phase"])]
    pub failed: bool,
    /// These job ids.
    #[arg(long, num_args = 1.., conflicts_with = "phase")]
    pub job: Vec<u64>,
    /// Every job of this phase (sweep, training, coopt, noop).
    #[arg(long)]
    pub phase: Option<String>,
    /// Only list the jobs that would be resubmitted.
    #[arg(long)]
    pub dry_run: bool,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl cancel`.
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// Where.
    #[command(flatten)]
    pub source: SourceArgs,
    /// These job ids.
    #[arg(long, num_args = 1.., conflicts_with = "phase")]
    pub job: Vec<u64>,
    /// Every unfinished job of this phase.
    #[arg(long)]
    pub phase: Option<String>,
}

/// Arguments of `coordctl export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Where to read.
    #[command(flatten)]
    pub source: SourceArgs,
    /// sweep, training, coopt or dtw.
    #[arg(long)]
    pub what: String,
    /// csv or json.
    #[arg(long, default_value = "csv")]
    pub format: String,
    /// Output file ("-" for standard output).
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Leave out the provenance columns (worker, host, attempt, timings, SLURM ids).
    #[arg(long)]
    pub no_provenance: bool,
}

/// Arguments of `coordctl workers`.
#[derive(Debug, Args)]
pub struct WorkersArgs {
    /// Where to look.
    #[command(flatten)]
    pub source: SourceArgs,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The campaign file.
    pub campaign: std::path::PathBuf,
    /// The campaign database (default: OUT/campaign.db).
    #[arg(long)]
    pub db: Option<std::path::PathBuf>,
    /// Local workers (default: the number of cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Output folder for the database and the report (default: out/NAME).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Checkpoint running jobs this often.
    #[arg(long, value_parser = goodbody_worker::flags::parse_duration, default_value = "30s")]
    pub checkpoint_every: std::time::Duration,
    /// Do not show progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Simulation parameters shared by the local science commands.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Named parameter preset: `reference` (dt 0.05, 10,000 steps) or `prose` (dt 0.1, 100,000 steps).
    #[arg(long, default_value = "reference")]
    pub preset: String,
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
        let mut p = SimParams::preset(&self.preset).map_err(|e| anyhow::anyhow!("--preset: {e}"))?;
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

/// Arguments of `coordctl design`.
#[derive(Debug, Args)]
pub struct DesignArgs {
    /// The body.
    #[command(flatten)]
    pub body: BodyArgs,
    /// Values per weight on the policy grid (121 in the paper).
    #[arg(long, default_value_t = 121)]
    pub weights: usize,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the overlap matrix (environments solved per policy) to this file: a picture
    /// for .png or .svg, CSV otherwise.
    #[arg(long)]
    pub matrix: Option<std::path::PathBuf>,
    /// Simulator: `fast` (the SIMD kernel), `reference` (the scalar oracle), or
    /// `fast-libm` / `reference-libm` (the same on the platform's libm sine/cosine).
    #[arg(long, default_value = "fast", value_parser = parse_engine)]
    pub engine: Engine,
}

/// Parses an engine name.
pub fn parse_engine(s: &str) -> Result<Engine, String> {
    Engine::parse(s).map_err(|e| e.to_string())
}

/// Arguments of `coordctl simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The body.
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
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
    /// Write every kept state with its sensor readings to this CSV file.
    #[arg(long)]
    pub trace: Option<std::path::PathBuf>,
}

/// Parses a finite number.
pub fn parse_finite(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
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
        return Err(format!("expected X,Y (two numbers separated by a comma), got '{s}'"));
    }
    Ok(Vec2::new(parse_finite(parts[0])?, parse_finite(parts[1])?))
}

/// Arguments of `coordctl train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The body.
    #[command(flatten)]
    pub body: BodyArgs,
    /// Optimizer: random_search, generating_set_search, separable_nes, de_rand_1_bin,
    /// adaptive_de_rand_1_bin_radiuslimited.
    #[arg(long)]
    pub method: String,
    /// The run's seed (the paper uses 1..5).
    #[arg(long)]
    pub seed: u64,
    /// The campaign seed the job's random stream is derived from.
    #[arg(long, default_value_t = 1)]
    pub campaign_seed: u64,
    /// Step budget (MaxSteps; the reference default is 10,000).
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Evaluation budget (MaxFuncEvals; disables the step budget).
    #[arg(long)]
    pub max_evals: Option<u64>,
    /// Keep optimizing after the first candidate that solves all four environments.
    #[arg(long)]
    pub no_stop_at_success: bool,
    /// Simulation parameters.
    #[command(flatten)]
    pub sim: SimArgs,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `coordctl coopt`.
#[derive(Debug, Args)]
pub struct CooptArgs {
    /// `coopt` (body and policy, 6 parameters) or `baseline` (policy on the baseline body).
    #[arg(long)]
    pub variant: String,
    /// The run's seed (the paper uses 1..30).
    #[arg(long)]
    pub seed: u64,
    /// The campaign seed the job's random stream is derived from.
    #[arg(long, default_value_t = 1)]
    pub campaign_seed: u64,
    /// Evaluation budget (MaxFuncEvals; the paper uses 500).
    #[arg(long, default_value_t = 500)]
    pub max_evals: u64,
    /// Use every N-th kept state in the DTW signals (1 = every state, as the reference).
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
    /// Print machine-readable JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the per-step trace to this CSV file.
    #[arg(long)]
    pub trace: Option<std::path::PathBuf>,
}
