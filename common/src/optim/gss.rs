//! Generating set search with compass directions (`optimizers.md` §5).

use serde::{Deserialize, Serialize};

use super::evaluator::Evaluator;

/// `InitialStepSizeFactor`.
const INITIAL_STEP_FACTOR: f64 = 0.5;
/// `StepSizeGamma` (after a success).
const GAMMA: f64 = 2.0;
/// `StepSizePhi` (after a failure).
const PHI: f64 = 0.5;
/// `StepSizeMax`.
const STEP_MAX: f64 = f64::MAX;
/// `DeltaTolerance`: below this step size the search restarts.
const DELTA_TOLERANCE: f64 = 1e-10;

/// The state of a generating set search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Gss {
    x: Vec<f64>,
    fx: f64,
    step: f64,
    initial_step: f64,
    /// Steps taken (`k` of the reference).
    k: u64,
    /// Restarts so far.
    restarts: u64,
}

impl Gss {
    /// The constructor evaluates its uniform starting point (a counted evaluation).
    pub(super) fn new(ev: &mut Evaluator<'_>) -> Self {
        let x = ev.space.uniform_point(ev.rng);
        let fx = ev.eval(&x);
        let initial_step = INITIAL_STEP_FACTOR * ev.space.min_width();
        Self {
            x,
            fx,
            step: initial_step,
            initial_step,
            k: 0,
            restarts: 0,
        }
    }

    pub(super) fn step(&mut self, ev: &mut Evaluator<'_>) {
        if self.step < DELTA_TOLERANCE {
            self.x = ev.space.uniform_point(ev.rng);
            self.fx = ev.eval(&self.x);
            self.step = self.initial_step;
            self.restarts += 1;
        }
        self.k += 1;
        let d = ev.space.dims();
        // Compass directions: +e_1..+e_d, then -e_1..-e_d, polled in random order.
        let mut order: Vec<usize> = (0..2 * d).collect();
        ev.rng.shuffle(&mut order);
        let mut improved = None;
        for dir in order {
            let (i, sign) = if dir < d { (dir, 1.0) } else { (dir - d, -1.0) };
            let mut c = self.x.clone();
            c[i] += self.step * sign;
            ev.space.random_bound(&mut c, &self.x, ev.rng);
            let fc = ev.eval(&c);
            if fc < self.fx {
                improved = Some((c, fc));
                break;
            }
        }
        match improved {
            Some((c, fc)) => {
                self.x = c;
                self.fx = fc;
                self.step *= GAMMA;
            }
            None => self.step *= PHI,
        }
        self.step = self.step.min(STEP_MAX);
    }
}
