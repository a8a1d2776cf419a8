//! A provable bound on how close a trajectory can still come to the light.
//!
//! # The argument
//!
//! Let `r` be the robot centre's distance from the light, `L = max(|l1|, |l2|)` the
//! larger sensor offset and `c = (|w1| + |w2|) / 2`. Each sensor is at least `r − L`
//! from the light, so while `r > L` both readings are at most `1 / (r − L)²` and the
//! speed obeys `|v| = |w1 s2 + w2 s1| / 2 ≤ c / (r − L)²`. A forward Euler step moves
//! the centre by `dt · |v|`, so with `u = r − L` and `h = dt · c`
//!
//! ```text
//! u_{n+1} ≥ φ(u_n),   φ(u) = u − h / u².
//! ```
//!
//! `φ` is increasing for `u > 0` (`φ' = 1 + 2h/u³`), so by induction `u_n ≥ ρ_n`, the
//! worst-case sequence `ρ_0 = u_0`, `ρ_{n+1} = φ(ρ_n)`, as long as `ρ_n > 0`. Cubing,
//! `φ(ρ)³ = ρ³ − 3h + 3h²/ρ³ − h³/ρ⁶ ≥ ρ³ − 3h` whenever `ρ³ ≥ h/3`. Hence if
//!
//! ```text
//! u_0³ − 3·h·m ≥ T,   T = max(((target − L)⁺)³, h/3),   u_0 > 0,
//! ```
//!
//! then for every `n ≤ m`: `ρ_n³ ≥ u_0³ − 3hn ≥ T` (each step's premise `ρ³ ≥ h/3`
//! holds), so `r_n ≥ L + ρ_n ≥ target`: within the `m` remaining steps the trajectory
//! never comes strictly closer than `target`. With `target` = the success radius this
//! proves failure; with `target` = the minimum distance so far it proves the score is
//! final. Either way stopping changes nothing.
//!
//! *Rounding*: the computed trajectory differs from exact Euler arithmetic by a few
//! ulps per step (relative error below 2⁻⁵⁰ in the speed, absolute below 2⁻⁵² · r in
//! the position). The test inflates `h` by a relative 10⁻⁶, shrinks `u_0` by a
//! relative `10⁻¹² + m · 2⁻⁵⁰`, and raises `target` by the same relative margin, each
//! orders of magnitude beyond that error over any run of up to 2³² steps.

/// What the bound needs to know about one trajectory's body and policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// Largest sensor offset `L`.
    pub l: f64,
    /// `dt · (|w1| + |w2|) / 2`, inflated for rounding.
    pub h: f64,
}

impl Reach {
    /// The bound for a body with sensor offset norms `l1`, `l2`, policy `(w1, w2)` and step `dt`.
    pub fn new(l1: f64, l2: f64, w1: f64, w2: f64, dt: f64) -> Self {
        Self {
            l: l1.max(l2),
            h: dt * (w1.abs() + w2.abs()) * 0.5 * (1.0 + 1e-6),
        }
    }

    /// True when a trajectory at centre distance `r` with `m` steps left provably
    /// never comes strictly closer than `target`. False whenever in doubt (NaN included).
    pub fn unreachable(&self, r: f64, m: u64, target: f64) -> bool {
        let slack = 1e-12 + m as f64 * f64::EPSILON * 0.5;
        let u = r * (1.0 - slack) - self.l;
        // Written negated so that a NaN is "not reachable-proof" as well.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(u > 0.0) {
            return false;
        }
        let goal = (target * (1.0 + slack) - self.l).max(0.0);
        let t = (goal * goal * goal).max(self.h / 3.0);
        u * u * u - 3.0 * self.h * m as f64 >= t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_and_slow_is_unreachable_near_and_fast_is_not() {
        let b = Reach::new(0.5, 0.7, 1.0, 1.0, 0.05);
        assert!(b.unreachable(50.0, 10_000, 0.075));
        assert!(!b.unreachable(4.0, 10_000, 0.075));
        assert!(b.unreachable(4.0, 10, 0.075));
        assert!(
            !b.unreachable(0.6, 1, 0.075),
            "inside the sensor radius nothing is provable"
        );
        assert!(!b.unreachable(f64::NAN, 1, 0.075));
        assert!(b.unreachable(f64::INFINITY, 1, 0.075));
        let still = Reach::new(0.5, 0.5, 0.0, 0.0, 0.05);
        assert!(
            still.unreachable(4.0, u32::MAX as u64, 0.075),
            "a robot without weights never moves"
        );
        assert!(
            !still.unreachable(4.0, 1, 4.5),
            "it can stay where it is, closer than 4.5"
        );
    }
}
