//! The fast kernel of the general model: the paper kernel's lane groups, refills, early
//! stops and provable bound ([`crate::kernel`]), with up to four sensor readings per step
//! and each motor summed over its synapses. Every lane repeats [`super::simulate`]'s IEEE
//! operations in the same order, so outcomes are the scalar reference's bit for bit on
//! every instruction set and lane width (`common/tests/general.rs`).
//!
//! The wiring is the batch's (one model, one design per batch); each trajectory carries
//! its own weights. The bound of [`crate::kernel::bound`] holds with `L` the largest
//! sensor offset and `c` half the sum of the weights' magnitudes: each reading is at most
//! `1 / (r − L)²` and `|v| = |m1 + m2| / 2 ≤ c / (r − L)²`.

use super::{Model, MAX_SENSORS, MAX_SYNAPSES};
use crate::kernel::bound::Reach;
use crate::kernel::{lane_group, Isa};
use crate::lanes::F;
use crate::sim::{Outcome, SimParams, State, Stop, Vec2};
use crate::trig;

/// Steps between checks for finished, non-finite and hopeless lanes (as the paper kernel).
const CHECK_INTERVAL: u32 = 64;

/// One trajectory: a policy (its first `model.weights()` entries) from a start state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    /// The weights, one per synapse; entries past the wiring's are ignored.
    pub weights: [f64; MAX_SYNAPSES],
    /// The start state.
    pub start: State,
}

/// Runs every trajectory of `items` for `design` under `model` on `isa` (the best
/// available when the CPU lacks it) and writes outcome `i` to `out[i]`.
///
/// # Panics
/// If `out` is shorter than `items` or the design has more sensors than
/// [`MAX_SENSORS`] (programming errors: specs are validated before they run).
pub fn simulate_batch(
    isa: Isa,
    model: &Model,
    design: &[Vec2],
    params: &SimParams,
    stop: Stop,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    simulate_batch_lanes(isa, 0, model, design, params, stop, items, out);
}

/// The instruction set the general model's jobs run this kernel on: its AVX2 build where
/// the CPU has AVX2, even on an AVX-512 CPU, where the AVX2 build measured 1.6–1.8× faster
/// than the AVX-512 build (BENCHMARKS.md, issue 19; unlike the paper kernel, whose
/// AVX-512 build is the fastest); else the best the CPU has. Every build gives the same bits.
pub fn default_isa() -> Isa {
    if Isa::Avx2.available() {
        Isa::Avx2
    } else {
        Isa::detect()
    }
}

/// [`simulate_batch`] with lane groups of `lanes` (0: chosen for the batch; a width the
/// instruction set lacks is treated as 0). For measurements: every width gives the same bits.
#[allow(clippy::too_many_arguments)]
pub fn simulate_batch_lanes(
    isa: Isa,
    lanes: usize,
    model: &Model,
    design: &[Vec2],
    params: &SimParams,
    stop: Stop,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    assert!(out.len() >= items.len(), "one outcome slot per trajectory");
    assert!(design.len() <= MAX_SENSORS && model.wiring.len() <= MAX_SYNAPSES);
    if stop == Stop::Never {
        for (o, t) in out.iter_mut().zip(items) {
            *o = super::simulate(
                model,
                design,
                &t.weights[..model.weights()],
                t.start,
                params,
                stop,
            );
        }
        return;
    }
    let isa = if isa.available() { isa } else { Isa::detect() };
    let job = Job::new(model, design, params, stop);
    let lanes = if isa.lane_widths().iter().any(|&(w, _)| w == lanes) {
        lanes
    } else {
        lane_group(isa, items.len())
    };
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports AVX-512F (checked by `available`/`detect`).
        Isa::Avx512 => unsafe { run_avx512(&job, lanes, items, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports AVX2 (checked by `available`/`detect`).
        Isa::Avx2 => unsafe { run_avx2(&job, lanes, items, out) },
        _ => run_lanes::<4, false>(&job, items, out),
    }
}

crate::kernel::isa_builds!(Job, Trajectory, run_lanes, run_avx512, run_avx2);

/// What every trajectory of a batch shares.
struct Job {
    sensors: [Vec2; MAX_SENSORS],
    n_sensors: usize,
    /// `(sensor, motor)` of each synapse.
    wiring: [(usize, usize); MAX_SYNAPSES],
    n_synapses: usize,
    params: SimParams,
    early: bool,
    /// `q < success_q` ⇔ `sqrt(q) < success_radius`.
    success_q: f64,
    /// The largest sensor offset.
    reach_l: f64,
}

impl Job {
    fn new(model: &Model, design: &[Vec2], params: &SimParams, stop: Stop) -> Self {
        let mut sensors = [Vec2::new(0.0, 0.0); MAX_SENSORS];
        sensors[..design.len()].copy_from_slice(design);
        let mut wiring = [(0, 0); MAX_SYNAPSES];
        for (w, s) in wiring.iter_mut().zip(&model.wiring) {
            *w = (s.sensor as usize, s.motor as usize);
        }
        // The paper kernel's `Reach::new(|l1|, |l2|, ..)` takes the larger of the two.
        let reach_l = design.iter().map(|l| l.x.hypot(l.y)).fold(0.0, f64::max);
        Self {
            sensors,
            n_sensors: design.len(),
            wiring,
            n_synapses: model.wiring.len(),
            params: *params,
            early: stop == Stop::Early,
            success_q: crate::kernel::squared_threshold(params.success_radius),
            reach_l,
        }
    }

    /// The bound of one trajectory's weights.
    fn reach(&self, weights: &[f64; MAX_SYNAPSES]) -> Reach {
        // Summed in order; for two weights this is `Reach::new`'s `|w1| + |w2|`.
        let c = weights[..self.n_synapses]
            .iter()
            .map(|w| w.abs())
            .fold(None, |acc: Option<f64>, w| Some(acc.map_or(w, |a| a + w)))
            .unwrap_or(0.0);
        Reach {
            l: self.reach_l,
            h: self.params.dt * c * 0.5 * (1.0 + 1e-6),
        }
    }
}

/// The state of `N` lanes.
struct Lanes<const N: usize> {
    x: F<N>,
    y: F<N>,
    a: F<N>,
    w: [F<N>; MAX_SYNAPSES],
    qmin: F<N>,
    item: [usize; N],
    done: [u32; N],
    succeeded: [bool; N],
    reach: [Reach; N],
}

/// An idle lane's harmless state: far from the light, not moving.
const IDLE: State = State {
    x: 3.0,
    y: 3.0,
    a: 0.0,
};

#[inline(always)]
fn run_lanes<const N: usize, const UNMASKED: bool>(
    job: &Job,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    let mut lanes = Lanes::<N> {
        x: F::splat(IDLE.x),
        y: F::splat(IDLE.y),
        a: F::splat(IDLE.a),
        w: [F::splat(0.0); MAX_SYNAPSES],
        qmin: F::splat(f64::INFINITY),
        item: [usize::MAX; N],
        done: [0; N],
        succeeded: [false; N],
        reach: [Reach { l: 0.0, h: 0.0 }; N],
    };
    let mut next = 0;
    loop {
        let mut active = 0;
        for i in 0..N {
            while lanes.item[i] == usize::MAX && next < items.len() {
                let t = &items[next];
                lanes.item[i] = next;
                lanes.x.0[i] = t.start.x;
                lanes.y.0[i] = t.start.y;
                lanes.a.0[i] = t.start.a;
                for (k, w) in lanes.w.iter_mut().enumerate() {
                    w.0[i] = t.weights[k];
                }
                let q = t.start.x * t.start.x + t.start.y * t.start.y;
                lanes.qmin.0[i] = if q < f64::INFINITY { q } else { f64::INFINITY };
                lanes.done[i] = 0;
                lanes.succeeded[i] = q < job.success_q;
                lanes.reach[i] = job.reach(&t.weights);
                next += 1;
                retire_lane(job, &mut lanes, i, out);
            }
            active += (lanes.item[i] != usize::MAX) as usize;
        }
        if active == 0 {
            return;
        }
        advance::<N, UNMASKED>(job, &mut lanes);
        for i in 0..N {
            if lanes.item[i] != usize::MAX {
                retire_lane(job, &mut lanes, i, out);
            }
        }
    }
}

/// One chunk of `CHECK_INTERVAL` steps on every lane (see the paper kernel's `advance`).
#[inline(always)]
fn advance<const N: usize, const UNMASKED: bool>(job: &Job, lanes: &mut Lanes<N>) {
    let p = &job.params;
    let thr = F::<N>::splat(job.success_q);
    let (mut x, mut y, mut a, mut qmin) = (lanes.x, lanes.y, lanes.a, lanes.qmin);
    let w = lanes.w;
    let mut budget = F::<N>::splat(0.0);
    for i in 0..N {
        if lanes.item[i] != usize::MAX && !(job.early && lanes.succeeded[i]) {
            budget.0[i] = (p.steps - lanes.done[i]).min(CHECK_INTERVAL) as f64;
        }
    }
    let mut counted = budget;
    let mut live = F::<N>::splat(0.0).lt(budget);
    // The shared steps without masks in the AVX-512 build, then the masked ones (the
    // paper kernel's `advance_with` says why this is exact).
    let shared = crate::kernel::shared_steps::<N, UNMASKED>(&budget);
    let mut k = 0.0;
    while k < shared {
        (x, y, a) = step(job, (x, y, a), &w);
        let q = x * x + y * y;
        qmin = q.lt(qmin).select(q, qmin);
        k += 1.0;
        if job.early && qmin.lt(thr).and(live).any() {
            break;
        }
    }
    if job.early {
        let hit = qmin.lt(thr).and(live);
        counted = hit.select(F::splat(k), counted);
        live = live.and_not(hit);
    }
    live = live.and(F::splat(k).lt(budget));
    while k < CHECK_INTERVAL as f64 && live.any() {
        (x, y, a) = step(job, (x, y, a), &w);
        let q = x * x + y * y;
        qmin = q.lt(qmin).and(live).select(q, qmin);
        k += 1.0;
        if job.early {
            let hit = qmin.lt(thr).and(live);
            counted = hit.select(F::splat(k), counted);
            live = live.and_not(hit);
        }
        live = live.and(F::splat(k).lt(budget));
    }
    for i in 0..N {
        if lanes.item[i] != usize::MAX {
            lanes.done[i] += counted.0[i] as u32;
            lanes.succeeded[i] |= qmin.0[i] < job.success_q;
        }
    }
    lanes.x = x;
    lanes.y = y;
    lanes.a = a;
    lanes.qmin = qmin;
}

/// One Euler step on every lane.
#[inline(always)]
fn step<const N: usize>(
    job: &Job,
    (x, y, a): (F<N>, F<N>, F<N>),
    w: &[F<N>; MAX_SYNAPSES],
) -> (F<N>, F<N>, F<N>) {
    let dt = job.params.dt;
    let (sin, cos) = trig::sin_cos_any(a);
    let mut s = [F::<N>::splat(0.0); MAX_SENSORS];
    for (r, l) in s.iter_mut().zip(&job.sensors[..job.n_sensors]) {
        let px = x + cos * l.x - sin * l.y;
        let py = y + sin * l.x + cos * l.y;
        *r = F::splat(1.0) / (px * px + py * py);
    }
    let mut m: [Option<F<N>>; 2] = [None, None];
    for (&(sensor, motor), wk) in job.wiring[..job.n_synapses].iter().zip(w) {
        let term = *wk * s[sensor];
        m[motor] = Some(match m[motor] {
            None => term,
            Some(acc) => acc + term,
        });
    }
    let (m1, m2) = (m[0].unwrap_or(F::splat(0.0)), m[1].unwrap_or(F::splat(0.0)));
    let v = (m1 + m2) * 0.5;
    (x + (v * cos) * dt, y + (v * sin) * dt, a + (m2 - m1) * dt)
}

/// Writes lane `i`'s outcome and idles it if its trajectory is over.
#[inline(always)]
fn retire_lane<const N: usize>(job: &Job, lanes: &mut Lanes<N>, i: usize, out: &mut [Outcome]) {
    let qmin = lanes.qmin.0[i];
    let success = lanes.succeeded[i];
    let (x, y, a) = (lanes.x.0[i], lanes.y.0[i], lanes.a.0[i]);
    let left = job.params.steps - lanes.done[i];
    let finished = left == 0
        || (job.early && success)
        || !(x.is_finite() && y.is_finite() && a.is_finite())
        || lanes.reach[i].unreachable((x * x + y * y).sqrt(), left as u64, qmin.sqrt());
    if finished {
        out[lanes.item[i]] = Outcome {
            min_distance: qmin.sqrt(),
            success,
            steps_executed: lanes.done[i],
        };
        lanes.item[i] = usize::MAX;
        lanes.x.0[i] = IDLE.x;
        lanes.y.0[i] = IDLE.y;
        lanes.a.0[i] = IDLE.a;
        for w in &mut lanes.w {
            w.0[i] = 0.0;
        }
        lanes.qmin.0[i] = f64::INFINITY;
    }
}
