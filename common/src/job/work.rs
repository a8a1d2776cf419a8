//! How much simulation a job can ask for, bounded before it runs (issue 28): a spec is
//! refused when the most it could simulate exceeds [`MAX_JOB_WORK`], so no campaign
//! file or RPC payload holds a lease for ever (`steps = 4294967295`, `max_evals =
//! 18446744073709551615`).
//!
//! Work is counted in simulated robot-steps (one environment, one candidate, one Euler
//! step), plus one per DTW cell where the job computes homeostasis scores. The counts
//! are upper bounds computed arithmetically from the spec, never by building anything:
//! evaluations from the budget and the most a method's step can evaluate.

use crate::error::SpecError;
use crate::general::sweep::MAX_POLICIES;
use crate::optim::{BorgOptions, Budget};
use crate::sim::SimParams;

/// The most work one job may ask for: 10^13 robot-steps, about a day of one core on the
/// slowest kernel build measured (BENCHMARKS.md). The paper's largest job, a prose-protocol
/// training run of 10,000 steps, is bounded here by 9.6·10^9.
pub const MAX_JOB_WORK: u128 = 10_000_000_000_000;

/// The most candidates a single-objective method's initial population holds (DE's 50,
/// with room for any option).
const INITIAL_EVALUATIONS: u128 = 1_000;

/// A bound on the evaluations one step of a single-objective method makes over `dims`
/// parameters: one
/// for random search and DE, the `2·dims` compass directions of generating set search,
/// sNES's `4 + ⌊3 ln dims⌋` samples — all below `4·dims + 16`.
fn per_step(dims: usize) -> u128 {
    4 * dims as u128 + 16
}

/// A bound on the evaluations a run of the single-objective `method` makes under
/// `budget` over `dims` parameters.
pub fn evaluations(dims: usize, budget: &Budget) -> u128 {
    let b = budget.normalised();
    let (steps, evals) = (u128::from(b.max_steps), u128::from(b.max_evals));
    if evals > 0 {
        evals.max(INITIAL_EVALUATIONS) + per_step(dims)
    } else {
        INITIAL_EVALUATIONS + (steps + 1) * per_step(dims)
    }
}

/// A bound on the evaluations of a Borg run, or an error naming the budget key when there
/// is none. A restart evaluates up to `max(population, (γ − 1)·archive + 1)` candidates at
/// once, the archive never holding more than the evaluations made, so a run stopped after
/// `max_evals` stays below `(⌈γ⌉ + 1)·(max_evals + population) + 2`; under a step budget
/// the restarts compound, and no bound exists.
pub fn borg_evaluations(options: &BorgOptions) -> Result<u128, SpecError> {
    let evals = u128::from(options.budget.normalised().max_evals);
    if evals == 0 {
        return Err(SpecError::Invalid {
            name: "max_steps".into(),
            reason: "Borg MOEA needs an evaluation budget (max_evals): its restarts make the evaluations of a step budget unbounded".into(),
        });
    }
    // γ is checked finite and at most MAX_GAMMA by BorgOptions::validate.
    let gamma = options.gamma.ceil().clamp(1.0, 1e6) as u128;
    Ok((gamma + 1) * (evals + options.population_size as u128) + 2)
}

/// Robot-steps of one evaluation: every environment, the whole trajectory.
pub fn per_evaluation(environments: usize, params: &SimParams) -> u128 {
    environments as u128 * (u128::from(params.steps) + 1)
}

/// Work of one homeostasis score: the trajectories, and the DTW cells of the
/// environment pairs of each sensor's signals at `stride`.
pub fn per_dtw(environments: usize, sensors: usize, params: &SimParams, stride: usize) -> u128 {
    let n = u128::from(params.steps) / stride.max(1) as u128 + 1;
    let pairs = (environments * environments.saturating_sub(1) / 2) as u128;
    per_evaluation(environments, params) + pairs * sensors as u128 * n * n
}

/// The key of a budget's limit, for errors: `max_evals` or `max_steps`.
pub fn budget_key(budget: &Budget) -> &'static str {
    if budget.normalised().max_evals > 0 {
        "max_evals"
    } else {
        "max_steps"
    }
}

/// Checks a training run: `dims` weights, `environments` environments.
pub fn check_training(
    dims: usize,
    environments: usize,
    budget: &Budget,
    params: &SimParams,
) -> Result<(), SpecError> {
    let n = evaluations(dims, budget);
    check(
        n * per_evaluation(environments, params),
        budget_key(budget),
        || {
            format!(
                "{n} evaluations × {environments} environments × {} steps",
                params.steps
            )
        },
    )
}

/// Checks a Borg run: its evaluations, each run over `environments`, and the
/// homeostasis scores of `sensors` sensors at `dtw_stride` (one per evaluation with
/// `per_evaluation_dtw`, one per best candidate with `progression`).
pub fn check_borg(
    options: &BorgOptions,
    environments: usize,
    sensors: usize,
    params: &SimParams,
    dtw_stride: usize,
    per_evaluation_dtw: bool,
    progression: bool,
) -> Result<(), SpecError> {
    let n = borg_evaluations(options)?;
    let dtw = per_dtw(environments, sensors, params, dtw_stride);
    let scores = u128::from(per_evaluation_dtw) + u128::from(progression);
    check(
        n * per_evaluation(environments, params) + scores * n * dtw,
        "max_evals",
        || {
            format!(
                "{n} evaluations × {environments} environments × {} steps, and {scores} DTW score(s) per evaluation at dtw_stride {dtw_stride}",
                params.steps
            )
        },
    )
}

/// Checks a sweep of `policies` policies over `environments`.
pub fn check_sweep(
    policies: usize,
    environments: usize,
    params: &SimParams,
    key: &str,
) -> Result<(), SpecError> {
    // The overlap matrix is held whole: one byte per policy.
    if policies > MAX_POLICIES {
        return Err(SpecError::Invalid {
            name: key.into(),
            reason: format!(
                "{policies} policies per design: more than a job's {MAX_POLICIES} (a weight grid of 2048 points per axis)"
            ),
        });
    }
    check(
        policies as u128 * per_evaluation(environments, params),
        key,
        || {
            format!(
                "{policies} policies × {environments} environments × {} steps",
                params.steps
            )
        },
    )
}

/// Refuses `work` above [`MAX_JOB_WORK`], naming `key` and what it is made of.
pub fn check(work: u128, key: &str, what: impl FnOnce() -> String) -> Result<(), SpecError> {
    if work > MAX_JOB_WORK {
        return Err(SpecError::Invalid {
            name: key.into(),
            reason: format!(
                "a job would simulate up to {work:.1e} robot-steps ({}), more than a job's limit of {:.0e}; lower it or the simulation's steps",
                what(),
                MAX_JOB_WORK as f64,
                work = work as f64
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_jobs_are_far_below_the_limit_and_unbounded_budgets_are_not() {
        let p = SimParams::reference();
        let prose = evaluations(2, &Budget::steps(10_000));
        assert!(prose * per_evaluation(4, &p) < 10_000_000_000);
        let huge = evaluations(2, &Budget::evals(u64::MAX));
        assert!(check(huge * per_evaluation(4, &p), "max_evals", String::new).is_err());
        let mut borg = BorgOptions {
            budget: Budget::steps(10),
            ..BorgOptions::default()
        };
        assert!(
            matches!(borg_evaluations(&borg), Err(SpecError::Invalid { name, .. }) if name == "max_steps")
        );
        // The paper's homeostasis variant at full resolution: 500 evaluations, each and
        // each best candidate with a DTW score.
        borg.budget = Budget::evals(500);
        let h = borg_evaluations(&borg).unwrap();
        assert_eq!(h, 5 * 550 + 2);
        assert!(2 * h * per_dtw(4, 2, &p, 1) < MAX_JOB_WORK);
    }
}
