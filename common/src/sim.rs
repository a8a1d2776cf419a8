//! The phototaxis model of `model.md` §1, as a clear scalar reference.
//!
//! This module is the oracle: it is written to be obviously faithful to the
//! specification, not to be fast. Faster kernels must agree with it.
//!
//! A two-wheeled robot with two light sensors drives towards a point light at
//! the origin. Its state is `(x, y, a)`; sensor `i` sits at body-frame offset
//! `l_i`, reads `s_i = 1 / |p_i|^2`, and the policy `(w1, w2)` is wired
//! contralaterally: `m1 = w1 * s2`, `m2 = w2 * s1`. The dynamics
//! `v = (m1 + m2) / 2`, `dx = v cos a`, `dy = v sin a`, `da = m2 - m1` are
//! integrated by forward Euler, keeping every state including the initial one.
//!
//! Sine and cosine are goodbody's own ([`crate::trig`]): within one ulp, the same bits on
//! every machine, and the very function the SIMD kernel uses, so the two engines agree
//! exactly. `*_with(Trig::Libm, ..)` runs the same model on the platform's libm.

use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::trig::{self, Trig};

/// Number of environments (start positions) every policy is scored in.
pub const ENVIRONMENTS: usize = 4;

/// A point or offset in the plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vec2 {
    /// The x coordinate (body frame: forward).
    pub x: f64,
    /// The y coordinate (body frame: left).
    pub y: f64,
}

/// Serialises a [`Vec2`] as `[x, y]`, the form of every result document, export and
/// report (`#[serde(with = "crate::sim::pair")]`); specs keep the `{x, y}` form they
/// were stored with.
pub mod pair {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::Vec2;

    /// Writes `[x, y]`.
    pub fn serialize<S: Serializer>(v: &Vec2, s: S) -> Result<S::Ok, S::Error> {
        [v.x, v.y].serialize(s)
    }

    /// Reads `[x, y]`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec2, D::Error> {
        let [x, y] = <[f64; 2]>::deserialize(d)?;
        Ok(Vec2::new(x, y))
    }
}

impl Vec2 {
    /// Builds a vector from its two coordinates.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Mirrors the vector in the x-axis: `(x, y) -> (x, -y)`.
    pub fn mirror(self) -> Self {
        Self::new(self.x, -self.y)
    }

    /// Reflects the vector through the origin: `(x, y) -> (-x, -y)`.
    pub fn negate(self) -> Self {
        Self::new(-self.x, -self.y)
    }
}

/// A body: the two sensor offsets in the body frame, each coordinate in `[-0.5, 0.5]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// Offset of sensor 1 (its reading drives motor 2).
    pub l1: Vec2,
    /// Offset of sensor 2 (its reading drives motor 1).
    pub l2: Vec2,
}

/// Largest absolute body-frame sensor coordinate.
pub const SENSOR_LIMIT: f64 = 0.5;
/// Largest absolute synapse weight.
pub const WEIGHT_LIMIT: f64 = 1.0;

impl Design {
    /// Builds a design from its two sensor offsets.
    pub const fn new(l1: Vec2, l2: Vec2) -> Self {
        Self { l1, l2 }
    }

    /// The paper's baseline: sensors at the two front corners (design 6552 of the 9-point grid).
    pub const fn baseline() -> Self {
        Self::new(Vec2::new(0.5, 0.5), Vec2::new(0.5, -0.5))
    }

    /// Checks that every coordinate is finite and within `[-0.5, 0.5]`.
    pub fn validate(&self) -> Result<(), SpecError> {
        for (name, v) in [
            ("l1.x", self.l1.x),
            ("l1.y", self.l1.y),
            ("l2.x", self.l2.x),
            ("l2.y", self.l2.y),
        ] {
            if !(v.is_finite() && v.abs() <= SENSOR_LIMIT) {
                return Err(SpecError::OutOfRange {
                    name: name.to_string(),
                    value: v,
                    lo: -SENSOR_LIMIT,
                    hi: SENSOR_LIMIT,
                });
            }
        }
        Ok(())
    }

    /// The design seen in a world mirrored in the x-axis: `(mirror(l2), mirror(l1))`.
    ///
    /// Together with swapping `w1` and `w2` and permuting the environments
    /// (see [`mirror_environment`]) this is an exact symmetry of the model.
    pub fn mirror(&self) -> Self {
        Self::new(self.l2.mirror(), self.l1.mirror())
    }

    /// The design seen in a world turned by half a turn about the light: `(-l2, -l1)`.
    ///
    /// Together with the policy `(w1, w2) -> (-w2, -w1)` and the environments 1↔3, 2↔4
    /// (see [`negate_environment`]) this is a second exact symmetry of the model: a state
    /// `(x, y, a)` of the one is the state `(-x, -y, a)` of the other at every step, bit for
    /// bit. The proof, operation by operation of [`derivative`] and the Euler step:
    ///
    /// - sensor positions: `-x + cos a·(-l2x) - sin a·(-l2y) = -(x + cos a·l2x - sin a·l2y)`,
    ///   because IEEE negation is exact and rounding to nearest is symmetric (with or
    ///   without a fused multiply-add), so the new sensor 1 sits exactly at the negated
    ///   position of the old sensor 2 and reads the same `1 / (px² + py²)`; the readings swap;
    /// - motors: `m1' = (-w2)·s1 = -m2` and `m2' = (-w1)·s2 = -m1`, exactly;
    /// - `v' = (m1' + m2') / 2 = -(m2 + m1) / 2 = -v` (addition commutes exactly) and
    ///   `da' = m2' - m1' = m2 - m1 = da`, so the heading is the same at every step and
    ///   `x' += dt·(v'·cos a) = -(x + dt·(v·cos a))`, likewise for `y`;
    /// - distances `sqrt(x² + y²)` are equal, so are minima, successes and early stops.
    ///
    /// The sensor and weight grids are symmetric about 0 (see [`crate::sweep::Grid`]), so
    /// grid designs and policies map onto grid designs and policies.
    pub fn negate(&self) -> Self {
        Self::new(self.l2.negate(), self.l1.negate())
    }
}

/// The environment a given environment becomes under the half turn of [`Design::negate`].
///
/// Starts `(L, L), (L, -L), (-L, -L), (-L, L)` map to `(-L, -L), (-L, L), (L, L), (L, -L)`.
pub const fn negate_environment(k: usize) -> usize {
    [2, 3, 0, 1][k]
}

/// The environment a given environment becomes under the x-axis mirror.
///
/// Starts `(L, L), (L, -L), (-L, -L), (-L, L)` map to `(L, -L), (L, L), (-L, L), (-L, -L)`.
pub const fn mirror_environment(k: usize) -> usize {
    [1, 0, 3, 2][k]
}

/// A policy: the two contralateral synapse weights, each in `[-1, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    /// Weight from sensor 2 to motor 1.
    pub w1: f64,
    /// Weight from sensor 1 to motor 2.
    pub w2: f64,
}

impl Policy {
    /// Builds a policy from its two weights.
    pub const fn new(w1: f64, w2: f64) -> Self {
        Self { w1, w2 }
    }

    /// Checks that both weights are finite and within `[-1, 1]`.
    pub fn validate(&self) -> Result<(), SpecError> {
        for (name, v) in [("w1", self.w1), ("w2", self.w2)] {
            if !(v.is_finite() && v.abs() <= WEIGHT_LIMIT) {
                return Err(SpecError::OutOfRange {
                    name: name.to_string(),
                    value: v,
                    lo: -WEIGHT_LIMIT,
                    hi: WEIGHT_LIMIT,
                });
            }
        }
        Ok(())
    }
}

/// The robot's state: position and heading (radians, 0 faces +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// Heading in radians.
    pub a: f64,
}

impl State {
    /// Distance from the light at the origin.
    pub fn distance(&self) -> f64 {
        (self.x * self.x + self.y * self.y).sqrt()
    }

    /// True when every component is finite; a non-finite state can never succeed again.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.a.is_finite()
    }
}

/// A named set of simulation parameters (model.md §1: the reference code's and the
/// paper prose's integration settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// dt 0.05 × 10,000 steps, as the reference code integrates.
    #[default]
    Reference,
    /// dt 0.1 × 100,000 steps, as the paper's prose states.
    Prose,
}

impl Preset {
    /// Both presets.
    pub const ALL: [Preset; 2] = [Preset::Reference, Preset::Prose];

    /// The preset's name.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Reference => "reference",
            Preset::Prose => "prose",
        }
    }
}

crate::names::named!(Preset, "simulation preset");

/// Integration and task parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimParams {
    /// Euler time step.
    pub dt: f64,
    /// Number of Euler steps (states kept = steps + 1).
    pub steps: u32,
    /// A trajectory succeeds when its minimum distance is strictly below this.
    pub success_radius: f64,
    /// Distance of every start position from the light.
    pub start_distance: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self::reference()
    }
}

impl SimParams {
    /// The reference code's values: `dt = 0.05`, 10,000 steps (t in [0, 500]).
    ///
    /// Only these reproduce the paper's reported numbers.
    pub const fn reference() -> Self {
        Self {
            dt: 0.05,
            steps: 10_000,
            success_radius: 0.075,
            start_distance: 4.0,
        }
    }

    /// The paper's prose values: `dt = 0.1`, 100,000 steps.
    pub const fn paper_prose() -> Self {
        Self {
            dt: 0.1,
            steps: 100_000,
            ..Self::reference()
        }
    }

    /// The parameters of a named preset.
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Reference => Self::reference(),
            Preset::Prose => Self::paper_prose(),
        }
    }

    /// Checks that every parameter is usable.
    pub fn validate(&self) -> Result<(), SpecError> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(SpecError::Invalid {
                name: "dt".into(),
                reason: format!("must be a finite number > 0, got {}", self.dt),
            });
        }
        if self.steps == 0 {
            return Err(SpecError::Invalid {
                name: "steps".into(),
                reason: "must be at least 1".into(),
            });
        }
        if !(self.success_radius.is_finite() && self.success_radius > 0.0) {
            return Err(SpecError::Invalid {
                name: "success_radius".into(),
                reason: format!("must be a finite number > 0, got {}", self.success_radius),
            });
        }
        if !(self.start_distance.is_finite() && self.start_distance > 0.0) {
            return Err(SpecError::Invalid {
                name: "start_distance".into(),
                reason: format!("must be a finite number > 0, got {}", self.start_distance),
            });
        }
        Ok(())
    }

    /// The four start states: `(L, L), (L, -L), (-L, -L), (-L, L)` with `L = d / sqrt(2)`, heading 0.
    pub fn start_states(&self) -> [State; ENVIRONMENTS] {
        let l = self.start_distance / 2f64.sqrt();
        [(l, l), (l, -l), (-l, -l), (-l, l)].map(|(x, y)| State { x, y, a: 0.0 })
    }
}

/// World positions of the two sensors for a state: `p_i = (x, y) + R(a) l_i`.
pub fn sensor_positions(design: &Design, s: &State) -> [Vec2; 2] {
    let (sin, cos) = trig::sin_cos(s.a);
    sensor_positions_rotated(design, s, sin, cos)
}

fn sensor_positions_rotated(design: &Design, s: &State, sin: f64, cos: f64) -> [Vec2; 2] {
    [design.l1, design.l2]
        .map(|l| Vec2::new(s.x + cos * l.x - sin * l.y, s.y + sin * l.x + cos * l.y))
}

/// Inverse-square light intensity at a world position (infinite on the light itself).
pub fn light(p: Vec2) -> f64 {
    1.0 / (p.x * p.x + p.y * p.y)
}

/// Both sensor readings `[s1, s2]` for a state.
pub fn sensor_values(design: &Design, s: &State) -> [f64; 2] {
    sensor_positions(design, s).map(light)
}

/// The time derivative `f(u)` of the state.
pub fn derivative(design: &Design, policy: &Policy, s: &State) -> State {
    derivative_with(Trig::Goodbody, design, policy, s)
}

/// [`derivative`] with a chosen sine/cosine.
pub fn derivative_with(trig: Trig, design: &Design, policy: &Policy, s: &State) -> State {
    let (sin, cos) = trig.sin_cos(s.a);
    let [s1, s2] = sensor_positions_rotated(design, s, sin, cos).map(light);
    let m1 = policy.w1 * s2;
    let m2 = policy.w2 * s1;
    let v = (m1 + m2) / 2.0;
    State {
        x: v * cos,
        y: v * sin,
        a: m2 - m1,
    }
}

/// One forward Euler step: `u + dt * f(u)`.
pub fn euler_step(design: &Design, policy: &Policy, s: &State, dt: f64) -> State {
    euler_step_with(Trig::Goodbody, design, policy, s, dt)
}

/// [`euler_step`] with a chosen sine/cosine.
pub fn euler_step_with(trig: Trig, design: &Design, policy: &Policy, s: &State, dt: f64) -> State {
    let d = derivative_with(trig, design, policy, s);
    State {
        x: s.x + dt * d.x,
        y: s.y + dt * d.y,
        a: s.a + dt * d.a,
    }
}

/// The outcome of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Minimum distance from the light over the kept states (the score).
    pub min_distance: f64,
    /// Whether the minimum distance is below the success radius.
    pub success: bool,
    /// Euler steps actually executed (fewer than `steps` after an early stop).
    pub steps_executed: u32,
}

/// When a trajectory may end before its last step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// Stop at the first successful state (success cannot change afterwards) or at a
    /// non-finite state (it can never improve). The default for metrics.
    Early,
    /// Stop only at a non-finite state: the score is the exact minimum over the whole run.
    Exact,
    /// Run every step whatever happens.
    Never,
}

/// Runs one trajectory from `start` and returns its score.
///
/// The minimum is updated only on `d < best`, so a `NaN` distance never counts.
pub fn simulate(
    design: &Design,
    policy: &Policy,
    start: State,
    params: &SimParams,
    stop: Stop,
) -> Outcome {
    simulate_with(Trig::Goodbody, design, policy, start, params, stop)
}

/// [`simulate`] with a chosen sine/cosine ([`Trig::Libm`] for the platform's libm).
pub fn simulate_with(
    trig: Trig,
    design: &Design,
    policy: &Policy,
    start: State,
    params: &SimParams,
    stop: Stop,
) -> Outcome {
    run_steps(start, params, stop, |s| {
        euler_step_with(trig, design, policy, s, params.dt)
    })
}

/// The trajectory loop of every scalar engine: `step` advances the state by one Euler
/// step; the score is the minimum distance over the kept states, updated only on
/// `d < best` (so a `NaN` distance never counts), with [`Stop`]'s early ends.
#[inline(always)]
pub fn run_steps(
    start: State,
    params: &SimParams,
    stop: Stop,
    mut step: impl FnMut(&State) -> State,
) -> Outcome {
    let mut s = start;
    let mut best = f64::INFINITY;
    let d = s.distance();
    if d < best {
        best = d;
    }
    let mut executed = 0;
    for _ in 0..params.steps {
        if stop == Stop::Early && best < params.success_radius {
            break;
        }
        if stop != Stop::Never && !s.is_finite() {
            break;
        }
        s = step(&s);
        executed += 1;
        let d = s.distance();
        if d < best {
            best = d;
        }
    }
    Outcome {
        min_distance: best,
        success: best < params.success_radius,
        steps_executed: executed,
    }
}

/// Scores a policy in all four environments.
pub fn simulate_all(
    design: &Design,
    policy: &Policy,
    params: &SimParams,
    stop: Stop,
) -> [Outcome; ENVIRONMENTS] {
    params
        .start_states()
        .map(|start| simulate(design, policy, start, params, stop))
}

/// One kept state of a recorded trajectory, with the sensor readings at that state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// The robot's position and heading at this point.
    pub state: State,
    /// Sensor readings `[s1, s2]` at the state.
    pub sensors: [f64; 2],
}

/// Runs one trajectory and records every kept state (the initial one included).
///
/// With [`Stop::Early`] the record ends at the first successful or non-finite state.
pub fn trace(
    design: &Design,
    policy: &Policy,
    start: State,
    params: &SimParams,
    stop: Stop,
) -> (Outcome, Vec<TracePoint>) {
    let mut points = Vec::with_capacity(params.steps as usize + 1);
    let mut s = start;
    let mut best = f64::INFINITY;
    let mut executed = 0;
    loop {
        points.push(TracePoint {
            state: s,
            sensors: sensor_values(design, &s),
        });
        let d = s.distance();
        if d < best {
            best = d;
        }
        if executed == params.steps
            || (stop == Stop::Early && best < params.success_radius)
            || (stop != Stop::Never && !s.is_finite())
        {
            break;
        }
        s = euler_step(design, policy, &s, params.dt);
        executed += 1;
    }
    (
        Outcome {
            min_distance: best,
            success: best < params.success_radius,
            steps_executed: executed,
        },
        points,
    )
}

/// Scores a policy in all four environments at once, the environments in parallel on
/// the current rayon pool. The result is independent of the thread count.
pub fn score_policy(
    design: &Design,
    policy: &Policy,
    params: &SimParams,
    stop: Stop,
) -> [Outcome; ENVIRONMENTS] {
    use rayon::prelude::*;
    let starts = params.start_states();
    let mut out = [Outcome {
        min_distance: f64::INFINITY,
        success: false,
        steps_executed: 0,
    }; ENVIRONMENTS];
    out.par_iter_mut()
        .zip(starts.par_iter())
        .for_each(|(o, &s)| *o = simulate(design, policy, s, params, stop));
    out
}
