//! The model generalised (issue 19): `K` environments and 2 to 4 sensors wired to the two
//! motors by an explicit list of synapses, as a scalar reference; [`kernel`] runs it in
//! SIMD lanes, [`sweep`] sweeps a design's policies under it.
//!
//! A [`Model`] names the body's sensor count, its wiring and the world's start states. A
//! design is one offset per sensor; a policy is one weight per synapse. Motor `j` sums
//! `w · s_sensor` over the synapses into it, in the wiring's order, starting from its
//! first term (a motor without synapses is 0). With the paper's two sensors wired
//! contralaterally (`w1`: sensor 2 → motor 1, `w2`: sensor 1 → motor 2) every motor is
//! one product, `m1 = w1 s2`, `m2 = w2 s1`, and every operation is the one
//! [`crate::sim::derivative`] performs, in the same order: the paper's model is this one's
//! special case bit for bit (`common/tests/general.rs` checks it against [`crate::sim`]
//! and the paper's own sweep).

pub mod kernel;
pub mod sweep;

use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::sim::{Outcome, SimParams, State, Stop, Vec2, SENSOR_LIMIT};
use crate::trig;

/// Fewest sensors a body has.
pub const MIN_SENSORS: usize = 2;
/// Most sensors a body has.
pub const MAX_SENSORS: usize = 4;
/// Most synapses (every sensor to both motors).
pub const MAX_SYNAPSES: usize = 2 * MAX_SENSORS;
/// Most environments (an overlap entry, 0..K, packs into half a byte).
pub const MAX_ENVIRONMENTS: usize = 15;

/// One synapse: a sensor's reading, weighted, drives a motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Synapse {
    /// The sensor (0-based).
    pub sensor: u8,
    /// The motor: 0 (motor 1) or 1 (motor 2).
    pub motor: u8,
}

/// The paper's wiring of two sensors: `w1` from sensor 2 to motor 1, `w2` from sensor 1
/// to motor 2.
pub const CONTRALATERAL: [Synapse; 2] = [
    Synapse {
        sensor: 1,
        motor: 0,
    },
    Synapse {
        sensor: 0,
        motor: 1,
    },
];

/// Every sensor to both motors: motor 1's `N` synapses (sensors in order), then motor 2's.
pub fn full_wiring(sensors: usize) -> Vec<Synapse> {
    (0..2u8)
        .flat_map(|motor| (0..sensors as u8).map(move |sensor| Synapse { sensor, motor }))
        .collect()
}

/// A body plan and a world: what every design and policy of a generalised campaign shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Sensors per body (2..=4).
    pub sensors: usize,
    /// The synapses, in the order of a policy's weights.
    pub wiring: Vec<Synapse>,
    /// The environments: the robot's start states (the light is at the origin).
    pub starts: Vec<State>,
}

impl Model {
    /// The paper's model: two contralateral sensors, the four start states of `params`.
    pub fn paper(params: &SimParams) -> Self {
        Self {
            sensors: 2,
            wiring: CONTRALATERAL.to_vec(),
            starts: params.start_states().to_vec(),
        }
    }

    /// Whether this is the paper's model under `params` (the same bits).
    pub fn is_paper(&self, params: &SimParams) -> bool {
        let same = |a: &State, b: &State| {
            a.x.to_bits() == b.x.to_bits()
                && a.y.to_bits() == b.y.to_bits()
                && a.a.to_bits() == b.a.to_bits()
        };
        self.sensors == 2
            && self.wiring == CONTRALATERAL
            && self.starts.len() == 4
            && self
                .starts
                .iter()
                .zip(params.start_states().iter())
                .all(|(a, b)| same(a, b))
    }

    /// Weights per policy (one per synapse).
    pub fn weights(&self) -> usize {
        self.wiring.len()
    }

    /// Environments `K`.
    pub fn environments(&self) -> usize {
        self.starts.len()
    }

    /// Checks the model: sensor count, wiring (each synapse once, on a sensor of the body
    /// and a motor), environments (1..=15, finite, not on the light).
    pub fn validate(&self) -> Result<(), SpecError> {
        let bad = |name: &str, reason: String| {
            Err(SpecError::Invalid {
                name: name.into(),
                reason,
            })
        };
        if !(MIN_SENSORS..=MAX_SENSORS).contains(&self.sensors) {
            return bad(
                "sensors",
                format!(
                    "must be between {MIN_SENSORS} and {MAX_SENSORS}, got {}",
                    self.sensors
                ),
            );
        }
        if self.wiring.is_empty() {
            return bad("wiring", "needs at least one synapse".into());
        }
        for (i, s) in self.wiring.iter().enumerate() {
            if s.sensor as usize >= self.sensors || s.motor > 1 {
                return bad("wiring", format!("synapse {} joins sensor {} to motor {}: the body has sensors 1..={} and motors 1 and 2", i + 1, s.sensor as usize + 1, s.motor as usize + 1, self.sensors));
            }
            if self.wiring[..i].contains(s) {
                return bad(
                    "wiring",
                    format!(
                        "synapse {} (sensor {} to motor {}) is listed twice",
                        i + 1,
                        s.sensor as usize + 1,
                        s.motor as usize + 1
                    ),
                );
            }
        }
        if self.starts.is_empty() || self.starts.len() > MAX_ENVIRONMENTS {
            return bad(
                "environments",
                format!(
                    "must number between 1 and {MAX_ENVIRONMENTS}, got {}",
                    self.starts.len()
                ),
            );
        }
        for (k, s) in self.starts.iter().enumerate() {
            if !s.is_finite() || s.distance() == 0.0 {
                return bad("environments", format!("environment {} starts at ({}, {}) heading {}: must be finite and off the light", k + 1, s.x, s.y, s.a));
            }
        }
        Ok(())
    }

    /// Checks a design against the model: one offset per sensor, each coordinate in
    /// `[-0.5, 0.5]`.
    pub fn check_design(&self, design: &[Vec2]) -> Result<(), SpecError> {
        if design.len() != self.sensors {
            return Err(SpecError::Invalid {
                name: "design".into(),
                reason: format!("has {} sensors, the model {}", design.len(), self.sensors),
            });
        }
        for (i, l) in design.iter().enumerate() {
            for (axis, v) in [("x", l.x), ("y", l.y)] {
                if !(v.is_finite() && v.abs() <= SENSOR_LIMIT) {
                    return Err(SpecError::OutOfRange {
                        name: format!("l{}.{axis}", i + 1),
                        value: v,
                        lo: -SENSOR_LIMIT,
                        hi: SENSOR_LIMIT,
                    });
                }
            }
        }
        Ok(())
    }
}

/// `K` start states on a ring about the light: environment `k` (0-based) at angle
/// `first_angle + 2πk/K` (counter-clockwise from +x) and distance `radius`, every one
/// with the same `heading`. Angles are reduced to `(-π, π]` before the sine and cosine.
pub fn ring(count: usize, radius: f64, first_angle: f64, heading: f64) -> Vec<State> {
    (0..count)
        .map(|k| {
            let mut t = first_angle + std::f64::consts::TAU * k as f64 / count as f64;
            while t > std::f64::consts::PI {
                t -= std::f64::consts::TAU;
            }
            let (sin, cos) = trig::sin_cos(t);
            State {
                x: radius * cos,
                y: radius * sin,
                a: heading,
            }
        })
        .collect()
}

/// The time derivative `f(u)` of the state under `model` (see the module's doc).
pub fn derivative(model: &Model, design: &[Vec2], weights: &[f64], s: &State) -> State {
    let (sin, cos) = trig::sin_cos(s.a);
    let mut readings = [0.0; MAX_SENSORS];
    for (r, l) in readings.iter_mut().zip(design) {
        let px = s.x + cos * l.x - sin * l.y;
        let py = s.y + sin * l.x + cos * l.y;
        *r = 1.0 / (px * px + py * py);
    }
    let mut motors: [Option<f64>; 2] = [None, None];
    for (syn, &w) in model.wiring.iter().zip(weights) {
        let term = w * readings[syn.sensor as usize];
        let m = &mut motors[syn.motor as usize];
        *m = Some(match *m {
            None => term,
            Some(acc) => acc + term,
        });
    }
    let (m1, m2) = (motors[0].unwrap_or(0.0), motors[1].unwrap_or(0.0));
    let v = (m1 + m2) / 2.0;
    State {
        x: v * cos,
        y: v * sin,
        a: m2 - m1,
    }
}

/// Runs one trajectory from `start` and returns its score, exactly as
/// [`crate::sim::simulate`] does for the paper's model.
pub fn simulate(
    model: &Model,
    design: &[Vec2],
    weights: &[f64],
    start: State,
    params: &SimParams,
    stop: Stop,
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
        let f = derivative(model, design, weights, &s);
        s = State {
            x: s.x + params.dt * f.x,
            y: s.y + params.dt * f.y,
            a: s.a + params.dt * f.a,
        };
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

/// Scores a policy in every environment of the model, one after the other.
pub fn simulate_all(
    model: &Model,
    design: &[Vec2],
    weights: &[f64],
    params: &SimParams,
    stop: Stop,
) -> Vec<Outcome> {
    model
        .starts
        .iter()
        .map(|&start| simulate(model, design, weights, start, params, stop))
        .collect()
}

/// Runs one trajectory and records every sensor's reading at every kept state (the
/// initial one included), as [`crate::sim::trace`] does for the paper's model: the
/// readings `[sensor][state]`, and the outcome.
pub fn trace_sensors(
    model: &Model,
    design: &[Vec2],
    weights: &[f64],
    start: State,
    params: &SimParams,
    stop: Stop,
) -> (Outcome, Vec<Vec<f64>>) {
    let mut readings = vec![Vec::with_capacity(params.steps as usize + 1); design.len()];
    let mut s = start;
    let mut best = f64::INFINITY;
    let mut executed = 0;
    loop {
        let (sin, cos) = trig::sin_cos(s.a);
        for (r, l) in readings.iter_mut().zip(design) {
            let px = s.x + cos * l.x - sin * l.y;
            let py = s.y + sin * l.x + cos * l.y;
            r.push(1.0 / (px * px + py * py));
        }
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
        let f = derivative(model, design, weights, &s);
        s = State {
            x: s.x + params.dt * f.x,
            y: s.y + params.dt * f.y,
            a: s.a + params.dt * f.a,
        };
        executed += 1;
    }
    (
        Outcome {
            min_distance: best,
            success: best < params.success_radius,
            steps_executed: executed,
        },
        readings,
    )
}

/// The homeostasis score of model.md §6 for `N` sensors and `K ≥ 2` environments: for
/// each sensor, the mean normalised DTW distance over the `K(K−1)/2` pairs of
/// environments (in the order `(1,2), (1,3), …`); then the mean over sensors. For two
/// sensors and four environments these are [`crate::dtw::homeostasis_score`]'s operations.
///
/// `signals[k][s]` is sensor `s`'s reading over time in environment `k`; each signal ends
/// at its first non-finite reading (a sensor on the light).
pub fn homeostasis_score(signals: &[Vec<Vec<f64>>]) -> f64 {
    let k = signals.len();
    let sensors = signals.first().map_or(0, Vec::len);
    let pairs = (k * (k - 1) / 2) as f64;
    let mut total = 0.0;
    for s in 0..sensors {
        let mut sum = 0.0;
        for a in 0..k {
            for b in a + 1..k {
                sum += crate::dtw::dtw_normalized(&signals[a][s], &signals[b][s]);
            }
        }
        total += sum / pairs;
    }
    total / sensors as f64
}

/// The homeostasis score of one body and policy under `model`, on every `stride`-th kept
/// state of each environment's whole trajectory.
pub fn design_dtw(
    model: &Model,
    design: &[Vec2],
    weights: &[f64],
    params: &SimParams,
    stride: usize,
) -> f64 {
    use rayon::prelude::*;
    let signals: Vec<Vec<Vec<f64>>> = model
        .starts
        .par_iter()
        .map(|&start| {
            let (_, readings) = trace_sensors(model, design, weights, start, params, Stop::Exact);
            let states = readings.first().map_or(0, Vec::len);
            // Every sensor's signal ends at the first state where any reading is not finite.
            let end = (0..states)
                .step_by(stride)
                .take_while(|&i| readings.iter().all(|r| r[i].is_finite()))
                .count();
            readings
                .iter()
                .map(|r| r.iter().step_by(stride).take(end).copied().collect())
                .collect()
        })
        .collect();
    homeostasis_score(&signals)
}
