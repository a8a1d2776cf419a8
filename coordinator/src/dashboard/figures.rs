//! The results page's figures, drawn from results as they arrive: the sweep's `M_L`
//! and `M_CI` over the sensor positions as it fills, `M_L` against `M_CI`, mean
//! evaluations to success against `M_L` per method, and the co-optimization curves —
//! the report's reductions (`goodbody_common::analysis`) drawn by the dashboard's own
//! charts (`charts.rs`).
//!
//! What each result gives is kept per job (a few numbers; a co-optimization run whole,
//! there are 60 at the paper's size), so a result stored again replaces its earlier one
//! and nothing is read twice.

use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;

use goodbody_common::analysis::{coopt_report, correlation_text, key, Curve};
use goodbody_common::job::{CooptOutput, JobOutput};
use goodbody_common::sim::Vec2;
use goodbody_common::stats;
use goodbody_common::sweep::Grid;

use super::charts::{band, scatter, sensor_maps};
use crate::records::ResultRecord;

/// One drawn figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// What it shows.
    pub title: String,
    /// The figure as inline SVG (empty when there is nothing to draw yet).
    pub svg: String,
}

/// One design's sweep numbers.
#[derive(Debug, Clone, Copy)]
struct Swept {
    l1: Vec2,
    l2: Vec2,
    m_l: f64,
    m_ci: f64,
    sensor_points: usize,
}

/// What the results taken so far give, per job.
#[derive(Debug, Default)]
struct Taken {
    /// A sweep job's design and the symmetric designs it delivers (same `M_L`, `M_CI`).
    sweep: HashMap<u64, Vec<Swept>>,
    /// A training run: method, design and evaluations to success (censored runs at their
    /// evaluations, as the report counts them).
    training: HashMap<u64, (String, [u64; 4], f64)>,
    coopt: HashMap<u64, CooptOutput>,
    unreadable: u64,
}

/// The results page's figures.
#[derive(Debug, Default)]
pub struct LiveFigures {
    taken: Mutex<Taken>,
}

impl LiveFigures {
    /// Figures of nothing yet.
    pub fn new() -> Self {
        Self::default()
    }
}

fn note(title: &str, why: &str) -> Figure {
    Figure {
        title: format!("{title}: {why}"),
        svg: String::new(),
    }
}

impl LiveFigures {
    /// Takes results stored since the last call, in the order stored; a job that comes
    /// again (its result stored anew) replaces what it gave before.
    pub fn add(&self, results: &[ResultRecord]) {
        let Ok(mut t) = self.taken.lock() else { return };
        for r in results {
            match JobOutput::from_json(&r.result_json) {
                Ok(JobOutput::Sweep(s)) => {
                    let own = Swept {
                        l1: s.l1,
                        l2: s.l2,
                        m_l: s.m_l,
                        m_ci: s.m_ci,
                        sensor_points: s.sensor_points,
                    };
                    let mut designs = vec![own];
                    designs.extend(s.symmetric.iter().map(|p| Swept {
                        l1: p.l1,
                        l2: p.l2,
                        ..own
                    }));
                    t.sweep.insert(r.job_id.get(), designs);
                }
                Ok(JobOutput::Training(o)) => {
                    let evals = o.result.evals_or_cap();
                    t.training.insert(
                        r.job_id.get(),
                        (o.method.name().to_string(), key(o.l1, o.l2), evals),
                    );
                }
                Ok(JobOutput::Coopt(c)) => {
                    t.coopt.insert(r.job_id.get(), c);
                }
                // The live maps are over the paper's two-sensor grid.
                Ok(
                    JobOutput::Noop
                    | JobOutput::GeneralSweep(_)
                    | JobOutput::GeneralTraining(_)
                    | JobOutput::GeneralCoopt(_),
                ) => {}
                Err(_) => t.unreadable += 1,
            }
        }
    }

    /// The figures of everything taken so far, with a line for each that has no data yet.
    pub fn draw(&self) -> Vec<Figure> {
        let Ok(t) = self.taken.lock() else {
            return Vec::new();
        };
        let mut out = Vec::new();
        // Every design swept so far, once.
        let mut designs: BTreeMap<[u64; 4], Swept> = BTreeMap::new();
        for d in t.sweep.values().flatten() {
            designs.insert(key(d.l1, d.l2), *d);
        }
        out.append(&mut sweep_figures(&designs));
        // Mean evaluations to success per method and design, against the design's M_L.
        let mut runs: BTreeMap<&str, BTreeMap<[u64; 4], Vec<f64>>> = BTreeMap::new();
        for (method, k, evals) in t.training.values() {
            runs.entry(method.as_str())
                .or_default()
                .entry(*k)
                .or_default()
                .push(*evals);
        }
        if runs.is_empty() {
            out.push(note(
                "evaluations to success against M_L",
                "no training result yet",
            ));
        }
        for (method, per_design) in &runs {
            let pts: Vec<(f64, f64)> = per_design
                .iter()
                .filter_map(|(k, e)| {
                    Some((designs.get(k)?.m_l, e.iter().sum::<f64>() / e.len() as f64))
                })
                .collect();
            let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
            let title = format!(
                "{method}: {}",
                correlation_text(stats::pearson(&x, &y).as_ref())
            );
            out.push(Figure {
                title: format!(
                    "{method}: mean evaluations to success against M_L ({} designs trained, {} with M_L known)",
                    per_design.len(),
                    pts.len()
                ),
                svg: scatter(&title, "M_L", "mean evaluations to success", &pts),
            });
        }
        // Co-optimization, as the report draws it.
        let coopt: Vec<CooptOutput> = t.coopt.values().cloned().collect();
        if coopt.is_empty() {
            out.push(note("co-optimization", "no run finished yet"));
        } else {
            let c = coopt_report(&coopt, 4);
            let solved: Vec<(&str, &Curve)> = c
                .variants
                .iter()
                .map(|(k, v)| (k.as_str(), &v.solved))
                .collect();
            let title = format!(
                "co-optimization against the fixed baseline body ({} runs)",
                coopt.len()
            );
            let svg = band(
                &title,
                "environments solved by the best candidate",
                &solved,
                (0.0, 4.0),
            );
            out.push(Figure { title, svg });
            let dtw: Vec<(&str, &Curve)> = c
                .variants
                .iter()
                .filter(|(_, v)| !v.dtw.values.is_empty())
                .map(|(k, v)| (k.as_str(), &v.dtw))
                .collect();
            if !dtw.is_empty() {
                let title = "sensor homeostasis: DTW between environments".to_string();
                let svg = band(
                    &title,
                    "mean normalised DTW distance (sensor units)",
                    &dtw,
                    (0.0, f64::INFINITY),
                );
                out.push(Figure { title, svg });
            }
        }
        if t.unreadable > 0 {
            out.push(note(
                "unreadable results",
                &format!(
                    "{} stored results could not be read and are left out",
                    t.unreadable
                ),
            ));
        }
        out
    }
}

/// The maps over the sensor positions and `M_L` against `M_CI`.
fn sweep_figures(designs: &BTreeMap<[u64; 4], Swept>) -> Vec<Figure> {
    let Some(first) = designs.values().next() else {
        return vec![note("the sweep", "no design swept yet")];
    };
    let grid = Grid {
        sensor_points: first.sensor_points.max(1),
        weight_points: 2,
    };
    let on_grid: Vec<&Swept> = designs
        .values()
        .filter(|d| d.sensor_points == grid.sensor_points)
        .collect();
    // Per position of one sensor, the best value over the other sensor's positions.
    let best = |sensor: fn(&Swept) -> Vec2, value: fn(&Swept) -> f64| {
        let mut v: Vec<Option<f64>> = vec![None; grid.positions()];
        for d in &on_grid {
            if let Some(i) = grid.position_index(sensor(d)) {
                v[i] = Some(v[i].map_or(value(d), |b: f64| b.max(value(d))));
            }
        }
        v
    };
    let maps = [
        (
            "M_L, best over sensor 2, at sensor 1's position",
            best(|d| d.l1, |d| d.m_l),
        ),
        (
            "M_L, best over sensor 1, at sensor 2's position",
            best(|d| d.l2, |d| d.m_l),
        ),
        (
            "M_CI, best over sensor 2, at sensor 1's position",
            best(|d| d.l1, |d| d.m_ci),
        ),
        (
            "M_CI, best over sensor 1, at sensor 2's position",
            best(|d| d.l2, |d| d.m_ci),
        ),
    ];
    let title = format!(
        "M_L and M_CI over the sensor positions: {} of {} designs swept (grey: none yet)",
        on_grid.len(),
        grid.designs()
    );
    let map_svg = sensor_maps(&title, &grid, &maps);
    let pts: Vec<(f64, f64)> = on_grid.iter().map(|d| (d.m_l, d.m_ci)).collect();
    let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
    let scatter_title = format!(
        "M_L against M_CI over {} designs: {}",
        pts.len(),
        correlation_text(stats::pearson(&x, &y).as_ref())
    );
    let scatter_svg = scatter(
        &scatter_title,
        "M_L (fraction of policies solving all 4)",
        "M_CI (g4 / (g1+g2+g3+g4))",
        &pts,
    );
    vec![
        Figure {
            title,
            svg: map_svg,
        },
        Figure {
            title: "M_L against M_CI".into(),
            svg: scatter_svg,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use goodbody_common::job::JobState;

    const CAMPAIGN: &str = "name = \"live\"\nseed = 2\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [8, 13, 40]\n\
        [training]\nmethods = [\"random_search\", \"separable_nes\"]\nseeds = 2\ndesigns = [8, 13, 40]\nmax_steps = 8\n\
        [coopt]\nvariants = [\"coopt\", \"baseline\"]\nseeds = 2\nmax_evals = 80\ndtw_stride = 20\n";

    /// Every job of the campaign run to its end, its result as stored.
    fn records() -> Vec<ResultRecord> {
        let c = goodbody_common::campaign::parse(CAMPAIGN, "live.toml").unwrap();
        c.jobs
            .iter()
            .enumerate()
            .map(|(i, j)| {
                let mut state = JobState::start(&j.spec, c.seed, &j.identity).unwrap();
                while !state.step() {}
                let output = state.output().expect("a finished job's output");
                let (result_json, blob) = (serde_json::to_string(&output).unwrap(), output.blob());
                ResultRecord {
                    job_id: (i as u64 + 1).try_into().unwrap(),
                    job_key: format!("live:{}", j.identity),
                    phase: j.phase,
                    result_json,
                    blob,
                    attempt: 1,
                    worker_id: 1.try_into().unwrap(),
                    provenance: Default::default(),
                    stored_ms: 0,
                    origin: String::new(),
                }
            })
            .collect()
    }

    fn titles(f: &[Figure]) -> Vec<&str> {
        f.iter().map(|f| f.title.as_str()).collect()
    }

    #[test]
    fn figures_grow_with_the_results_and_a_result_stored_again_replaces_its_first() {
        let figures = LiveFigures::new();
        let empty = figures.draw();
        assert!(
            empty.iter().all(|f| f.svg.is_empty()),
            "nothing drawn without results: {:?}",
            titles(&empty)
        );
        assert!(titles(&empty)
            .iter()
            .any(|t| t.contains("no design swept yet")));

        let all = records();
        let sweeps: Vec<ResultRecord> = all
            .iter()
            .filter(|r| r.phase.name() == "sweep")
            .cloned()
            .collect();
        figures.add(&sweeps[..1]);
        let one = figures.draw();
        let map = one
            .iter()
            .find(|f| f.title.contains("over the sensor positions"))
            .expect("the map");
        let partners = 1 + synthetic_partners(&sweeps[0]);
        assert!(
            map.title
                .contains(&format!("{partners} of 81 designs swept")),
            "{}",
            map.title
        );
        assert!(
            map.svg.starts_with("<svg") || map.svg.contains("<svg"),
            "an SVG document"
        );

        figures.add(&all);
        figures.add(&all[..5]);
        let f = figures.draw();
        let t = titles(&f);
        for want in [
            "M_L against M_CI",
            "random_search: mean evaluations to success against M_L (3 designs",
            "separable_nes: mean evaluations to success against M_L (3 designs",
        ] {
            assert!(t.iter().any(|t| t.starts_with(want)), "{want} in {t:?}");
        }
        assert!(
            t.iter()
                .any(|t| t.starts_with("co-optimization against the fixed baseline body (4 runs)")),
            "{t:?}"
        );
        assert!(
            t.iter().any(|t| t.starts_with("sensor homeostasis")),
            "{t:?}"
        );
        assert!(f
            .iter()
            .filter(|f| !f.title.contains(':') || f.title.contains("mean evaluations"))
            .all(|f| f.svg.contains("<svg")));
        // Results taken twice count once.
        let taken = figures.taken.lock().unwrap();
        assert_eq!(
            taken.training.len() + taken.sweep.len() + taken.coopt.len(),
            all.len()
        );
        assert_eq!(taken.unreadable, 0);
    }

    fn synthetic_partners(r: &ResultRecord) -> usize {
        match serde_json::from_str::<JobOutput>(&r.result_json).unwrap() {
            JobOutput::Sweep(s) => s.symmetric.len(),
            _ => 0,
        }
    }
}
