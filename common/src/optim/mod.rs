//! The optimizers of `optimizers.md`, faithful to BlackBoxOptim.jl: defaults, step
//! semantics, evaluation counting and stop rules, quirks included.
//!
//! Every optimizer is a plain value whose whole state — population, archive, step
//! sizes, counters and the RNG — serialises with serde, so a run can be checkpointed
//! after any step and resumed bit-identically. The objective is passed to each call
//! rather than stored, because closures do not serialise.
//!
//! Differences from the reference that cannot be avoided are listed in
//! [`REFERENCE_DIFFERENCES`].

pub mod borg;
mod de;
mod evaluator;
mod gss;
pub mod single;
mod snes;
pub mod space;
pub mod toplist;

use serde::{Deserialize, Serialize};

use crate::error::SpecError;

pub use borg::{BorgOptions, BorgRun};
pub use single::{SingleOptions, SingleRun};
pub use space::SearchSpace;

/// What is knowingly different from BlackBoxOptim.jl, and why.
pub const REFERENCE_DIFFERENCES: &str = "\
Random numbers come from goodbody's own xoshiro256++ stream seeded from (campaign seed, job key), \
not Julia's global MersenneTwister/Xoshiro, so individual runs are not bit-identical to Julia's; \
the sequence of draws follows optimizers.md §7 (initialisation uses the same stream as the run). \
The setup validation call draws its D uniforms but does not call the objective (it is uncounted and \
unarchived, so its result has no observable effect). A NaN objective value is treated as +infinity. \
Borg's rand_front_elem picks uniformly over the frontier; the reference walks an R-tree, which is \
uniform only while the frontier fits one leaf (10 elements).";

/// The optimizers, by the names used everywhere (CLI, campaign files, exports).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Method {
    /// One uniform point per step.
    #[serde(rename = "random_search")]
    RandomSearch,
    /// Compass generating set search with step-size adaptation and restarts.
    #[serde(rename = "generating_set_search")]
    GeneratingSetSearch,
    /// Separable natural evolution strategies.
    #[serde(rename = "separable_nes")]
    SeparableNes,
    /// Differential evolution DE/rand/1/bin with fixed F and CR.
    #[serde(rename = "de_rand_1_bin")]
    DeRand1Bin,
    /// Adaptive DE/rand/1/bin with radius-limited selection (BlackBoxOptim's default method).
    #[serde(rename = "adaptive_de_rand_1_bin_radiuslimited")]
    AdaptiveDeRand1BinRadiuslimited,
    /// Borg MOEA (multi-objective).
    #[serde(rename = "borg_moea")]
    BorgMoea,
    /// Differential evolution DE/rand/2/bin with fixed F and CR: the paper's reference
    /// code's DE (`optimizers.md` §3).
    #[serde(rename = "de_rand_2_bin")]
    DeRand2Bin,
}

impl Method {
    /// Every method, in a fixed order.
    pub const ALL: [Method; 7] = [
        Method::RandomSearch,
        Method::GeneratingSetSearch,
        Method::SeparableNes,
        Method::DeRand1Bin,
        Method::AdaptiveDeRand1BinRadiuslimited,
        Method::BorgMoea,
        Method::DeRand2Bin,
    ];

    /// The four single-objective methods the paper's reference code trained every body
    /// with (model.md §4: its DE is DE/rand/2/bin).
    pub const REFERENCE_TRAINING: [Method; 4] = [
        Method::RandomSearch,
        Method::GeneratingSetSearch,
        Method::SeparableNes,
        Method::DeRand2Bin,
    ];

    /// The four single-objective methods the paper's prose names (its DE read as
    /// DE/rand/1/bin): the prose protocol's.
    pub const TRAINING: [Method; 4] = [
        Method::RandomSearch,
        Method::GeneratingSetSearch,
        Method::SeparableNes,
        Method::DeRand1Bin,
    ];

    /// The method's name.
    pub fn name(self) -> &'static str {
        match self {
            Method::RandomSearch => "random_search",
            Method::GeneratingSetSearch => "generating_set_search",
            Method::SeparableNes => "separable_nes",
            Method::DeRand1Bin => "de_rand_1_bin",
            Method::AdaptiveDeRand1BinRadiuslimited => "adaptive_de_rand_1_bin_radiuslimited",
            Method::BorgMoea => "borg_moea",
            Method::DeRand2Bin => "de_rand_2_bin",
        }
    }

    /// Parses a method name.
    pub fn parse(name: &str) -> Result<Self, SpecError> {
        <Self as crate::names::Named>::parse(name)
    }

    /// Whether the method optimises a single scalar objective.
    pub fn is_single_objective(self) -> bool {
        self != Method::BorgMoea
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The run-length limits of `optimizers.md` §1.1 and §1.5 (`MaxSteps`, `MaxFuncEvals`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Budget {
    /// Stop once more than this many steps have run (0: no step limit).
    pub max_steps: u64,
    /// Stop once more than this many evaluations have been made (0: no limit).
    pub max_evals: u64,
}

impl Default for Budget {
    fn default() -> Self {
        Self {
            max_steps: 10_000,
            max_evals: 0,
        }
    }
}

impl Budget {
    /// A step budget (`MaxSteps = n`), the reference default being 10,000.
    pub fn steps(n: u64) -> Self {
        Self {
            max_steps: n,
            max_evals: 0,
        }
    }

    /// An evaluation budget (`MaxFuncEvals = n`), which, as in `check_valid!`, disables the step limit.
    pub fn evals(n: u64) -> Self {
        Self {
            max_steps: 0,
            max_evals: n,
        }
    }

    /// The budget a user's limits ask for: a step limit or an evaluation limit, each at
    /// least 1, never both (the reference would silently let the evaluation limit win);
    /// `default` when neither is given. The one check behind campaign files and flags;
    /// its error names the limit (`max_steps` or `max_evals`).
    pub fn from_limits(
        max_steps: Option<u64>,
        max_evals: Option<u64>,
        default: Budget,
    ) -> Result<Self, SpecError> {
        let invalid = |name: &str, reason: &str| {
            Err(SpecError::Invalid {
                name: name.into(),
                reason: reason.into(),
            })
        };
        match (max_steps, max_evals) {
            (Some(_), Some(_)) => invalid("max_evals", "set max_steps or max_evals, not both"),
            (Some(0), _) => invalid("max_steps", "must be at least 1"),
            (_, Some(0)) => invalid("max_evals", "must be at least 1"),
            (Some(n), None) => Ok(Budget::steps(n)),
            (None, Some(n)) => Ok(Budget::evals(n)),
            (None, None) => Ok(default),
        }
    }

    /// The evaluation budget a run without success counts as, if there is one.
    pub fn cap(&self) -> Option<u64> {
        (self.max_evals > 0).then_some(self.max_evals)
    }

    /// Applies `check_valid!`: a positive evaluation budget sets the step budget to 0.
    pub fn normalised(self) -> Self {
        if self.max_evals > 0 {
            Self {
                max_steps: 0,
                ..self
            }
        } else {
            self
        }
    }

    /// Checks that at least one limit is set.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.max_steps == 0 && self.max_evals == 0 {
            return Err(SpecError::Invalid {
                name: "budget".into(),
                reason: "set max_steps or max_evals above 0, or the run never ends".into(),
            });
        }
        Ok(())
    }

    /// The strict `>` tests of the reference's `check_stop_condition`.
    pub fn exhausted(&self, steps: u64, evals: u64) -> Option<StopReason> {
        if self.max_evals > 0 && evals > self.max_evals {
            Some(StopReason::MaxEvaluations)
        } else if self.max_steps > 0 && steps > self.max_steps {
            Some(StopReason::MaxSteps)
        } else {
            None
        }
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// More than `MaxFuncEvals` evaluations.
    MaxEvaluations,
    /// More than `MaxSteps` steps.
    MaxSteps,
    /// More than 100 consecutive steps without an evaluation.
    NoEvaluations,
    /// The best fitness improved by less than `MinDeltaFitnessTolerance` (1e-50).
    DeltaFitness,
    /// Borg: no ε-progress for more than `MaxStepsWithoutProgress` evaluations.
    NoProgress,
    /// Borg: the archive stayed over `MaxArchiveSize` for 10 consecutive inserts.
    ArchiveFull,
    /// The caller's goal was met (e.g. a policy solved all four environments).
    GoalReached,
}

/// `MaxNumStepsWithoutFuncEvals` of the reference.
pub const MAX_STEPS_WITHOUT_EVALS: u64 = 100;

/// Replaces a NaN objective value by +infinity so that comparisons are total.
pub(crate) fn sanitize(v: f64) -> f64 {
    if v.is_nan() {
        f64::INFINITY
    } else {
        v
    }
}

crate::names::named!(Method, "method");
