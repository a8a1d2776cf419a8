//! Which build of the kernel runs a batch, chosen by measurement (issue 33).
//!
//! Every build gives the same bits, so the choice can be made by speed alone, and the
//! fastest is not always the widest: on an Intel Xeon a lone candidate's four
//! trajectories ran faster on the AVX2 build than on the AVX-512 build (BENCHMARKS.md),
//! and CPUs differ. So a process that runs the kernel for long (a worker, `coordctl run`,
//! `train`, `coopt`, `design`) times each build it can run at each lane width on the
//! batch shapes the job kinds make ([`SHAPES`]), and installs the result as its
//! [`Choice`] before any job runs. From then on, every batch of the paper kernel that
//! does not force a lane width runs the build and width fastest at its shape.
//!
//! The timing itself lives with the processes that measure (the worker's
//! `calibration`): this module is the table and the rule, pure. A process given
//! `--isa` installs [`Choice::forced`] or nothing, and the kernel then runs as asked.
//! Without an installed choice (tests, benches, the library), the kernel runs the
//! widest build with the width of [`super::lane_group`], as it always did.

use std::sync::OnceLock;

use serde::Serialize;

use super::{lane_group, Isa};

/// The batch shapes timed, in trajectories: one candidate (four environments), a poll
/// of four candidates, a separable NES generation of six, sixteen candidates scored
/// ahead (training's default batch), and a long batch (a sweep's rows, a whole
/// random-search lookahead). A batch takes the choice of the largest shape not above
/// its size (a smaller one that of the first).
pub const SHAPES: [usize; 5] = [4, 16, 24, 64, 480];

/// One build timed at one shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Timing {
    /// Trajectories per batch.
    pub trajectories: usize,
    /// The build.
    #[serde(serialize_with = "isa_name")]
    pub isa: Isa,
    /// Lanes per group.
    pub lanes: usize,
    /// Nanoseconds per lane-step (one Euler step of one trajectory), as measured.
    pub ns_per_lane_step: f64,
}

fn isa_name<S: serde::Serializer>(isa: &Isa, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(isa.name())
}

fn forced_name<S: serde::Serializer>(isa: &Option<Isa>, s: S) -> Result<S::Ok, S::Error> {
    match isa {
        Some(isa) => s.serialize_str(isa.name()),
        None => s.serialize_none(),
    }
}

/// The build and width each batch shape runs with, and the timings behind it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Choice {
    /// The build `--isa` forced, if it did (then there are no timings).
    #[serde(serialize_with = "forced_name")]
    pub forced: Option<Isa>,
    /// Every build and width timed, by shape.
    pub timings: Vec<Timing>,
}

impl Choice {
    /// The choice these timings make.
    pub fn measured(timings: Vec<Timing>) -> Self {
        Self {
            forced: None,
            timings,
        }
    }

    /// Every batch on `isa`, with the width [`lane_group`] takes for its size.
    pub fn forced(isa: Isa) -> Self {
        Self {
            forced: Some(isa),
            timings: Vec::new(),
        }
    }

    /// The build and lane width for a batch of `n` trajectories: the fastest timed at
    /// its shape (ties to the first timed, the widest build), or for a forced choice the
    /// forced build at [`lane_group`]'s width. `None` when nothing was timed at it.
    pub fn for_batch(&self, n: usize) -> Option<(Isa, usize)> {
        if let Some(isa) = self.forced {
            return Some((isa, lane_group(isa, n)));
        }
        let shape = shape_of(n);
        self.fastest(shape).map(|t| (t.isa, t.lanes))
    }

    /// The fastest timing at `shape`.
    fn fastest(&self, shape: usize) -> Option<&Timing> {
        self.timings
            .iter()
            .filter(|t| t.trajectories == shape && t.ns_per_lane_step.is_finite())
            .fold(None, |best: Option<&Timing>, t| match best {
                Some(b) if b.ns_per_lane_step <= t.ns_per_lane_step => Some(b),
                _ => Some(t),
            })
    }

    /// Per shape, the timing chosen (shapes with no timing left out).
    pub fn chosen(&self) -> Vec<Timing> {
        SHAPES
            .iter()
            .filter_map(|&shape| self.fastest(shape).copied())
            .collect()
    }

    /// The builds chosen for any shape, widest first, joined by `+` (`avx512`,
    /// `avx512+avx2`): what a result's provenance records as its instruction set.
    pub fn summary(&self) -> String {
        if let Some(isa) = self.forced {
            return isa.name().to_string();
        }
        let chosen = self.chosen();
        let names: Vec<&str> = Isa::ALL
            .iter()
            .filter(|isa| chosen.iter().any(|t| t.isa == **isa))
            .map(|isa| isa.name())
            .collect();
        if names.is_empty() {
            Isa::detect().name().to_string()
        } else {
            names.join("+")
        }
    }
}

/// The shape a batch of `n` trajectories takes its choice from.
pub fn shape_of(n: usize) -> usize {
    SHAPES
        .iter()
        .rev()
        .copied()
        .find(|&s| s <= n)
        .unwrap_or(SHAPES[0])
}

/// What to time for `shapes`: at each, every build this CPU runs (widest first) at every
/// width of it that the shape fills at least once.
pub fn candidates(shapes: &[usize]) -> Vec<(usize, Isa, usize)> {
    let mut out = Vec::new();
    for &shape in shapes {
        for isa in Isa::ALL.into_iter().filter(|isa| isa.available()) {
            for &(lanes, _) in isa.lane_widths() {
                if lanes <= shape.max(4) {
                    out.push((shape, isa, lanes));
                }
            }
        }
    }
    out
}

static INSTALLED: OnceLock<Choice> = OnceLock::new();

/// Makes `choice` this process's, once: the first call wins, a later one is refused
/// (and gets its choice back), so a process cannot change builds halfway.
pub fn install(choice: Choice) -> Result<(), Choice> {
    INSTALLED.set(choice)
}

/// This process's choice, if one was installed.
pub fn installed() -> Option<&'static Choice> {
    INSTALLED.get()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(trajectories: usize, isa: Isa, lanes: usize, ns: f64) -> Timing {
        Timing {
            trajectories,
            isa,
            lanes,
            ns_per_lane_step: ns,
        }
    }

    #[test]
    fn each_shape_takes_its_fastest_timing_and_a_batch_the_largest_shape_below_it() {
        let c = Choice::measured(vec![
            t(4, Isa::Avx512, 4, 12.2),
            t(4, Isa::Avx2, 4, 9.1),
            t(16, Isa::Avx512, 16, 6.0),
            t(16, Isa::Avx2, 16, 5.9),
            t(64, Isa::Avx512, 32, 4.9),
            t(64, Isa::Avx2, 16, 5.9),
            t(480, Isa::Avx512, 32, 4.6),
            t(480, Isa::Avx512, 16, f64::NAN),
        ]);
        assert_eq!(c.for_batch(1), Some((Isa::Avx2, 4)));
        assert_eq!(c.for_batch(4), Some((Isa::Avx2, 4)));
        assert_eq!(c.for_batch(15), Some((Isa::Avx2, 4)));
        assert_eq!(c.for_batch(16), Some((Isa::Avx2, 16)));
        // Nothing timed at 24: no choice there (the kernel falls back to its own).
        assert_eq!(c.for_batch(24), None);
        assert_eq!(c.for_batch(100), Some((Isa::Avx512, 32)));
        assert_eq!(c.for_batch(10_000), Some((Isa::Avx512, 32)));
        assert_eq!(c.summary(), "avx512+avx2");
        assert_eq!(c.chosen().len(), 4);
    }

    #[test]
    fn a_tie_goes_to_the_first_timed_and_a_forced_build_takes_lane_group_widths() {
        let c = Choice::measured(vec![t(4, Isa::Avx512, 4, 7.0), t(4, Isa::Avx2, 4, 7.0)]);
        assert_eq!(c.for_batch(4), Some((Isa::Avx512, 4)));
        assert_eq!(c.summary(), "avx512");
        let f = Choice::forced(Isa::Baseline);
        assert_eq!(
            f.for_batch(64),
            Some((Isa::Baseline, lane_group(Isa::Baseline, 64)))
        );
        assert_eq!(f.summary(), "baseline");
    }

    #[test]
    fn candidates_are_the_widths_each_shape_fills() {
        let c = candidates(&[4, 480]);
        assert!(c
            .iter()
            .all(|&(shape, isa, lanes)| isa.available() && lanes <= shape));
        assert!(c.contains(&(4, Isa::Baseline, 4)));
        let widths_at_4 = c.iter().filter(|x| x.0 == 4).count();
        let available = Isa::ALL.iter().filter(|i| i.available()).count();
        assert_eq!(
            widths_at_4, available,
            "only 4-lane groups fit four trajectories"
        );
    }
}
