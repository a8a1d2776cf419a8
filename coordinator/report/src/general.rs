//! Sweeps of other bodies and worlds (issue 19): per model, the designs swept, the best
//! designs by `M_L` and `M_CI`, their correlation, how many policy–design pairs solve
//! each number of environments, and the cost measured and projected to the whole grid.

use std::collections::BTreeMap;

use goodbody_common::general::Model;
use goodbody_common::job::{
    CooptOutput, GeneralCooptOutput, GeneralSweepOutput, GeneralTrainingOutput,
};
use goodbody_common::stats::{self, Correlation};
use serde::Serialize;

use goodbody_common::analysis::{coopt_report, method_report, CooptReport, MethodReport};

/// One design of a general sweep, as the report shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneralDesign {
    /// Design index.
    pub design: usize,
    /// Sensor offsets `[x, y]`.
    pub sensors: Vec<[f64; 2]>,
    /// `g_0..g_K`.
    pub g: Vec<u64>,
    /// Learnability.
    pub m_l: f64,
    /// Resistance to catastrophic interference.
    pub m_ci: f64,
}

/// One model's sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneralSweepReport {
    /// Sensors per body.
    pub sensors: usize,
    /// Environments `K`.
    pub environments: usize,
    /// The synapses, `sensor→motor`, 1-based.
    pub wiring: Vec<String>,
    /// The start states `[x, y, heading]`.
    pub starts: Vec<[f64; 3]>,
    /// Euler time step.
    pub dt: f64,
    /// Euler steps.
    pub steps: u32,
    /// Sensor grid size.
    pub sensor_points: usize,
    /// Weight grid size.
    pub weight_points: usize,
    /// Policies per design.
    pub policies: usize,
    /// Whether the policies are a sample of the weight grid (more than two weights).
    pub sampled: bool,
    /// Designs swept.
    pub designs: usize,
    /// Designs of the whole grid for this sensor count.
    pub grid_designs: usize,
    /// Designs with some policy solving every environment (`M_L > 0`).
    pub designs_solving_all: usize,
    /// Mean `M_L` over the designs swept.
    pub mean_ml: f64,
    /// The design with the highest `M_L` (lowest index on ties).
    pub best_ml: GeneralDesign,
    /// The design with the highest `M_CI`.
    pub best_mci: GeneralDesign,
    /// `M_L` against `M_CI` over the designs swept.
    pub corr_ml_mci: Option<Correlation>,
    /// `g_0..g_K` summed over the designs swept.
    pub g_total: Vec<u64>,
    /// Euler steps executed.
    pub euler_steps: u64,
    /// CPU-seconds the designs took (the workers' own measure).
    pub cpu_seconds: f64,
    /// CPU-hours for every design of the grid at the measured mean per design.
    pub projected_cpu_hours: f64,
    /// CPU-hours at the paper's grids (9 points per sensor coordinate, so `81^N` designs,
    /// and 14,641 policies each), the measured cost per policy scaled linearly.
    pub paper_scale_cpu_hours: f64,
    /// `(M_L, M_CI)` of every design, for the scatter.
    #[serde(skip)]
    pub points: Vec<(f64, f64)>,
}

fn summary(s: &GeneralSweepOutput) -> GeneralDesign {
    GeneralDesign {
        design: s.design,
        sensors: s.sensors.clone(),
        g: s.g.clone(),
        m_l: s.m_l,
        m_ci: s.m_ci,
    }
}

fn best_by(
    v: &[(GeneralSweepOutput, f64)],
    f: impl Fn(&GeneralSweepOutput) -> f64,
) -> &GeneralSweepOutput {
    let mut best = &v[0].0;
    for (s, _) in v {
        if f(s) > f(best) || (f(s) == f(best) && s.design < best.design) {
            best = s;
        }
    }
    best
}

/// The sections of general sweeps (with each result's CPU-seconds), one per model,
/// simulation setting, grid and policy count, in the order first seen.
pub fn reports(results: Vec<(GeneralSweepOutput, f64)>) -> Vec<GeneralSweepReport> {
    type Key = (Model, u64, u32, usize, usize, usize);
    let mut groups: Vec<(Key, Vec<(GeneralSweepOutput, f64)>)> = Vec::new();
    for (s, cpu) in results {
        let key = (
            s.model.clone(),
            s.params.dt.to_bits(),
            s.params.steps,
            s.sensor_points,
            s.weight_points,
            s.policies,
        );
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push((s, cpu)),
            None => groups.push((key, vec![(s, cpu)])),
        }
    }
    groups
        .into_iter()
        .map(|(_, mut v)| {
            v.sort_by_key(|(s, _)| s.design);
            // Merged sources may deliver a design twice.
            v.dedup_by_key(|(s, _)| s.design);
            let first = &v[0].0;
            let model = &first.model;
            let k = model.environments();
            let mut g_total = vec![0u64; k + 1];
            for (s, _) in &v {
                for (t, g) in g_total.iter_mut().zip(&s.g) {
                    *t += g;
                }
            }
            let x: Vec<f64> = v.iter().map(|(s, _)| s.m_l).collect();
            let y: Vec<f64> = v.iter().map(|(s, _)| s.m_ci).collect();
            let cpu_seconds: f64 = v.iter().map(|(_, c)| c).sum();
            let grid_designs =
                (first.sensor_points * first.sensor_points).pow(model.sensors as u32);
            GeneralSweepReport {
                sensors: model.sensors,
                environments: k,
                wiring: model
                    .wiring
                    .iter()
                    .map(|s| format!("{}→{}", s.sensor + 1, s.motor + 1))
                    .collect(),
                starts: model.starts.iter().map(|s| [s.x, s.y, s.a]).collect(),
                dt: first.params.dt,
                steps: first.params.steps,
                sensor_points: first.sensor_points,
                weight_points: first.weight_points,
                policies: first.policies,
                sampled: model.weights() != 2,
                designs: v.len(),
                grid_designs,
                designs_solving_all: v.iter().filter(|(s, _)| s.m_l > 0.0).count(),
                mean_ml: x.iter().sum::<f64>() / x.len() as f64,
                best_ml: summary(best_by(&v, |s| s.m_l)),
                best_mci: summary(best_by(&v, |s| s.m_ci)),
                corr_ml_mci: stats::pearson(&x, &y),
                g_total,
                euler_steps: v.iter().map(|(s, _)| s.steps_executed).sum(),
                cpu_seconds,
                projected_cpu_hours: cpu_seconds / v.len() as f64 * grid_designs as f64 / 3600.0,
                paper_scale_cpu_hours: cpu_seconds / (v.len() * first.policies) as f64
                    * 14_641.0
                    * 81f64.powi(model.sensors as i32)
                    / 3600.0,
                points: x.into_iter().zip(y).collect(),
            }
        })
        .collect()
}

/// Training of other bodies and worlds: one section per model and sensor grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneralTrainingReport {
    /// Sensors per body.
    pub sensors: usize,
    /// Environments `K`.
    pub environments: usize,
    /// The synapses, `sensor→motor`, 1-based.
    pub wiring: Vec<String>,
    /// Sensor grid size of the designs.
    pub sensor_points: usize,
    /// Per method: runs, censored runs, and the correlation of the per-design mean
    /// evaluations to success with the same model's sweep metrics.
    pub methods: BTreeMap<String, MethodReport>,
}

/// A design's key: its sensors' coordinates, bit for bit.
fn sensor_key(sensors: &[[f64; 2]]) -> Vec<u64> {
    sensors
        .iter()
        .flat_map(|[x, y]| [x.to_bits(), y.to_bits()])
        .collect()
}

/// The training sections, each joined to the sweep results of the same model and grid.
pub fn training_reports(
    runs: &[GeneralTrainingOutput],
    sweeps: &[(GeneralSweepOutput, f64)],
) -> Vec<GeneralTrainingReport> {
    let mut groups: Vec<((Model, usize), Vec<&GeneralTrainingOutput>)> = Vec::new();
    for t in runs {
        // The sensor grid is not in the output; the sensors' values identify the design.
        let key = (t.model.clone(), t.sensors.len());
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(t),
            None => groups.push((key, vec![t])),
        }
    }
    groups
        .into_iter()
        .map(|((model, _), runs)| {
            let of_model = || sweeps.iter().filter(|(s, _)| s.model == model);
            let metrics: BTreeMap<Vec<u64>, (f64, f64)> = of_model()
                .map(|(s, _)| (sensor_key(&s.sensors), (s.m_l, s.m_ci)))
                .collect();
            let sensor_points = of_model().next().map_or(0, |(s, _)| s.sensor_points);
            let mut methods = BTreeMap::new();
            let mut names: Vec<_> = runs.iter().map(|t| t.method).collect();
            names.sort();
            names.dedup();
            for method in names {
                let of: Vec<(Vec<u64>, f64, bool)> = runs
                    .iter()
                    .filter(|t| t.method == method)
                    .map(|t| {
                        (
                            sensor_key(&t.sensors),
                            t.result.evals_or_cap(),
                            t.result.censored,
                        )
                    })
                    .collect();
                methods.insert(method.name().to_string(), method_report(&of, &metrics));
            }
            GeneralTrainingReport {
                sensors: model.sensors,
                environments: model.environments(),
                wiring: model
                    .wiring
                    .iter()
                    .map(|s| format!("{}→{}", s.sensor + 1, s.motor + 1))
                    .collect(),
                sensor_points,
                methods,
            }
        })
        .collect()
}

/// Co-optimization of other bodies and worlds: one section per model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneralCooptReport {
    /// Sensors per body.
    pub sensors: usize,
    /// Environments `K`.
    pub environments: usize,
    /// The synapses, `sensor→motor`, 1-based.
    pub wiring: Vec<String>,
    /// The paper's co-optimization section, computed for this model.
    pub report: CooptReport,
}

/// The co-optimization sections, one per model, in the order first seen.
pub fn coopt_reports(runs: Vec<GeneralCooptOutput>) -> Vec<GeneralCooptReport> {
    let mut groups: Vec<(Model, Vec<CooptOutput>)> = Vec::new();
    for c in runs {
        let out = CooptOutput {
            variant: c.variant,
            seed: c.seed,
            result: c.result,
            final_body: None,
        };
        match groups.iter_mut().find(|(m, _)| *m == c.model) {
            Some((_, v)) => v.push(out),
            None => groups.push((c.model, vec![out])),
        }
    }
    groups
        .into_iter()
        .map(|(model, runs)| GeneralCooptReport {
            sensors: model.sensors,
            environments: model.environments(),
            wiring: model
                .wiring
                .iter()
                .map(|s| format!("{}→{}", s.sensor + 1, s.motor + 1))
                .collect(),
            report: coopt_report(&runs, model.environments()),
        })
        .collect()
}
