//! The arithmetic of a trajectory, chosen per run: goodbody's model with its own or the
//! platform's sine/cosine (`sim`), or the reference code's order of operations with
//! Julia's (`julia_order`). Its own module above both, so that neither engine imports
//! the other: `julia_order` is built on `sim`'s types, and `sim` knows nothing of it.

use crate::sim::{simulate_with, Design, Outcome, Policy, SimParams, State, Stop};
use crate::trig::Trig;

/// The arithmetic of an Euler step: goodbody's order of operations with its own or the
/// platform's sine/cosine, or the reference code's order with Julia's
/// ([`crate::julia_order`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Arithmetic {
    /// goodbody's model with goodbody's sine/cosine (the default).
    #[default]
    Goodbody,
    /// goodbody's model with the platform's libm.
    Libm,
    /// The reference code's operations, with these fusions.
    Julia(crate::julia_order::Fusion),
}

impl Arithmetic {
    /// Runs one trajectory with the scalar engine of this arithmetic.
    pub fn simulate(
        self,
        design: &Design,
        policy: &Policy,
        start: State,
        params: &SimParams,
        stop: Stop,
    ) -> Outcome {
        match self {
            Arithmetic::Goodbody => {
                simulate_with(Trig::Goodbody, design, policy, start, params, stop)
            }
            Arithmetic::Libm => simulate_with(Trig::Libm, design, policy, start, params, stop),
            Arithmetic::Julia(f) => {
                crate::julia_order::simulate(f, design, policy, start, params, stop)
            }
        }
    }
}
