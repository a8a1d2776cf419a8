//! The jobs of the sweep, training and co-optimization phases: one function per phase,
//! each expanding its table into jobs whose specs validate themselves (the paper's model
//! to the paper's jobs, any other to the general model's).

use super::{
    budget, designs, grid, job, seeds, sim_params, CampaignError, CooptSection, Ctx, JobDef,
    SweepSection, TrainingSection, MAX_JOBS,
};
use crate::error::SpecError;
use crate::general::sweep as gsweep;
use crate::general::Model;
use crate::job::coopt::{self, CooptSpec, Variant};
use crate::job::training::{self, Protocol, TrainingSpec};
use crate::job::{GeneralCooptSpec, GeneralSweepSpec, GeneralTrainingSpec, JobSpec};
use crate::optim::{Budget, Method};
use crate::sim::SimParams;
use crate::sweep::{Grid, Symmetry};

/// The sweep's jobs: one per orbit of the symmetries on the design list. Returns the
/// sensor grid's size (the training grid's default).
pub(super) fn sweep_jobs(
    s: &SweepSection,
    params: SimParams,
    model: &Model,
    cx: &Ctx,
    jobs: &mut Vec<JobDef>,
) -> Result<usize, CampaignError> {
    let g = grid(cx, "sweep", s.sensor_points, s.weight_points)?;
    let paper = model.is_paper(&params);
    let list = designs(cx, "sweep", gsweep::designs(&g, model.sensors), &s.designs)?;
    // Policies per design of a general sweep (the paper's sweep takes the whole grid).
    let policies = s.policies.unwrap_or(gsweep::default_policies(&g));
    if !paper {
        // The symmetries are proved for the paper's model alone (sim.rs, on
        // `Design::mirror` and `Design::negate`): refused, not assumed, elsewhere.
        for (key, asked) in [("mirror", s.mirror), ("negation", s.negation)] {
            if asked == Some(true) {
                return Err(cx.err(Some("sweep"), key, format!("the {key} symmetry is proved only for the paper's model (two contralateral sensors, its four environments); set {key} = false or leave it out")));
            }
        }
        gsweep::check_policies(&g, model.weights(), policies)
            .map_err(|e| cx.spec_err("sweep", e))?;
    } else if s.policies.is_some_and(|p| p != g.policies()) {
        return Err(cx.err(
            Some("sweep"),
            "policies",
            format!(
                "two weights sweep the whole grid: {} policies",
                g.policies()
            ),
        ));
    }
    let symmetries = if paper {
        Symmetry::group(s.mirror.unwrap_or(true), s.negation.unwrap_or(true))
    } else {
        Vec::new()
    };
    let first = jobs.len();
    // The settings to sweep under, each with the part of the identity that names it.
    let settings: Vec<(SimParams, String)> = match &s.settings {
        None => vec![(params, String::new())],
        Some(list) if list.is_empty() => {
            return Err(cx.err(
                Some("sweep"),
                "settings",
                "is empty: leave it out to sweep under [sim]",
            ))
        }
        Some(list) => {
            let mut v: Vec<(SimParams, String)> = Vec::new();
            for (i, entry) in list.iter().enumerate() {
                let p = sim_params(
                    entry,
                    cx,
                    "sweep",
                    Some("settings"),
                    &format!("entry {}: ", i + 1),
                )?;
                if v.iter().any(|(q, _)| *q == p) {
                    return Err(cx.err(
                        Some("sweep"),
                        "settings",
                        format!(
                            "entry {}: dt {} with {} steps is listed twice",
                            i + 1,
                            p.dt,
                            p.steps
                        ),
                    ));
                }
                v.push((p, format!("dt{}n{}/", p.dt, p.steps)));
            }
            v
        }
    };
    for (params, label) in &settings {
        if paper {
            sweep_setting(&g, &list, &symmetries, *params, label, cx, jobs)?;
        } else {
            let label = format!(
                "{label}n{}k{}w{}/",
                model.sensors,
                model.environments(),
                model.weights()
            );
            for &d in &list {
                let spec = JobSpec::GeneralSweep(GeneralSweepSpec {
                    design: d,
                    grid: g,
                    params: *params,
                    model: model.clone(),
                    policies,
                });
                jobs.push(job(
                    cx,
                    "sweep",
                    format!(
                        "sweep/s{}w{}/{label}design={d}",
                        g.sensor_points, g.weight_points
                    ),
                    spec,
                )?);
                if jobs.len() > MAX_JOBS {
                    return Err(cx.whole(format!("expands to more than {MAX_JOBS} jobs")));
                }
            }
        }
    }
    // Jobs are leased in submission order: scramble the designs (a fixed hash of the
    // identity) so that a partly finished sweep is an even sample of the design space.
    jobs[first..].sort_by_key(|j| crate::rng::stable_hash(j.identity.as_bytes()));
    Ok(g.sensor_points)
}

/// The sweep's jobs under one setting of the simulation.
fn sweep_setting(
    g: &Grid,
    list: &[usize],
    symmetries: &[Symmetry],
    params: SimParams,
    label: &str,
    cx: &Ctx,
    jobs: &mut Vec<JobDef>,
) -> Result<(), CampaignError> {
    let g = *g;
    for &d in list {
        // The other designs of d's orbit that are on the list; the smallest design of
        // the orbit on the list sweeps, and delivers the others.
        let partners: Vec<(Symmetry, usize)> = g
            .orbit(d, symmetries)
            .into_iter()
            .filter(|(_, m)| list.binary_search(m).is_ok())
            .collect();
        if partners.iter().any(|&(_, m)| m < d) {
            continue; // delivered by the job of a smaller design of its orbit
        }
        let spec = JobSpec::Sweep {
            design: d,
            grid: g,
            params,
            symmetric: partners.into_iter().map(|(s, _)| s).collect(),
        };
        jobs.push(job(
            cx,
            "sweep",
            format!(
                "sweep/s{}w{}/{label}design={d}",
                g.sensor_points, g.weight_points
            ),
            spec,
        )?);
    }
    Ok(())
}

/// The training jobs: design × method × seed.
pub(super) fn training_jobs(
    t: &TrainingSection,
    params: SimParams,
    model: &Model,
    sweep_points: Option<usize>,
    cx: &Ctx,
    jobs: &mut Vec<JobDef>,
) -> Result<(), CampaignError> {
    if t.methods.is_empty() {
        return Err(cx.err(Some("training"), "methods", "needs at least one method"));
    }
    let mut methods = Vec::new();
    for m in &t.methods {
        let method =
            Method::parse(m).map_err(|e| cx.err(Some("training"), "methods", e.to_string()))?;
        if !method.is_single_objective() {
            return Err(cx.err(
                Some("training"),
                "methods",
                format!("{method} is multi-objective; use [coopt]"),
            ));
        }
        methods.push(method);
    }
    let points = t
        .sensor_points
        .or(sweep_points)
        .unwrap_or(Grid::paper().sensor_points);
    let g = grid(cx, "training", points, 2)?;
    let protocol = match &t.protocol {
        None => Protocol::Reference,
        Some(p) => <Protocol as crate::names::Named>::parse(p)
            .map_err(|e| cx.err(Some("training"), "protocol", e.to_string()))?,
    };
    let b = budget(cx, "training", t.max_steps, t.max_evals, protocol.budget())?;
    let seed_list = match &t.seeds {
        Some(s) => seeds(cx, "training", s)?,
        None => (1..=protocol.seeds()).collect(),
    };
    // The phase's size, counted before a job is built.
    let design_count = match &t.designs {
        Some(super::Designs::List(l)) => l.len(),
        Some(super::Designs::Range { start, end }) => end.saturating_sub(*start),
        None => gsweep::designs(&g, model.sensors),
    };
    let total = (design_count as u128) * (methods.len() as u128) * (seed_list.len() as u128);
    if total > MAX_JOBS as u128 {
        return Err(cx.err(
            Some("training"),
            "seeds",
            format!("{design_count} designs × {} methods × {} seeds = {total} jobs: more than a campaign's {MAX_JOBS}", methods.len(), seed_list.len()),
        ));
    }
    if !model.is_paper(&params) {
        let label = format!(
            "n{}k{}w{}/s{points}",
            model.sensors,
            model.environments(),
            model.weights()
        );
        for d in designs(
            cx,
            "training",
            gsweep::designs(&g, model.sensors),
            &t.designs,
        )? {
            for &method in &methods {
                for &seed in &seed_list {
                    let spec = GeneralTrainingSpec {
                        model: model.clone(),
                        design: d,
                        sensor_points: points,
                        method,
                        budget: b,
                        params,
                        stop_at_success: t.stop_at_success.unwrap_or(true),
                        protocol,
                    };
                    jobs.push(job(
                        cx,
                        "training",
                        format!("training/{label}/design={d}/{method}/seed={seed}"),
                        JobSpec::GeneralTraining { seed, spec },
                    )?);
                    if jobs.len() > MAX_JOBS {
                        return Err(cx.whole(format!("expands to more than {MAX_JOBS} jobs")));
                    }
                }
            }
        }
        return Ok(());
    }
    for d in designs(cx, "training", g.designs(), &t.designs)? {
        let design = g.design(d).expect("validated index");
        for &method in &methods {
            for &seed in &seed_list {
                let spec = TrainingSpec {
                    budget: b,
                    params,
                    stop_at_success: t.stop_at_success.unwrap_or(true),
                    protocol,
                    ..TrainingSpec::new(design, method)
                };
                let identity = training::identity(&design, method, seed, protocol);
                jobs.push(job(
                    cx,
                    "training",
                    identity,
                    JobSpec::Training {
                        design_index: d,
                        sensor_points: points,
                        seed,
                        spec,
                    },
                )?);
            }
        }
    }
    Ok(())
}

/// The co-optimization jobs: variant × seed.
pub(super) fn coopt_jobs(
    c: &CooptSection,
    params: SimParams,
    model: &Model,
    final_grid: Grid,
    cx: &Ctx,
    jobs: &mut Vec<JobDef>,
) -> Result<(), CampaignError> {
    if c.variants.is_empty() {
        return Err(cx.err(Some("coopt"), "variants", "needs at least one variant"));
    }
    let b = budget(cx, "coopt", None, c.max_evals, Budget::evals(500))?;
    let seed_list = seeds(cx, "coopt", &c.seeds)?;
    let paper = model.is_paper(&params);
    let sweep_final_body = c.sweep_final_body.unwrap_or(false);
    if !paper && sweep_final_body {
        return Err(cx.err(
            Some("coopt"),
            "sweep_final_body",
            "is for the paper's model only (a general model's final body is not swept)",
        ));
    }
    if paper && c.baseline.is_some() {
        return Err(cx.err(Some("coopt"), "baseline", "the paper's model co-optimizes against the paper's baseline body; a baseline is set only with [body] or [world]"));
    }
    for v in &c.variants {
        let variant =
            Variant::parse(v).map_err(|e| cx.err(Some("coopt"), "variants", e.to_string()))?;
        if !paper {
            let label = format!(
                "n{}k{}w{}",
                model.sensors,
                model.environments(),
                model.weights()
            );
            for &seed in &seed_list {
                let mut spec = GeneralCooptSpec::new(model.clone(), variant);
                if let Some(body) = &c.baseline {
                    spec.baseline = body.clone();
                } else if variant == Variant::Baseline && model.sensors != 2 {
                    return Err(cx.err(Some("coopt"), "variants", format!("the baseline variant needs a fixed body of {} sensors: set [coopt] baseline = [[x, y], ...]", model.sensors)));
                }
                spec.params = params;
                spec.borg.budget = b;
                spec.borg.fix_transient_slot = c.fix_transient_slot.unwrap_or(false);
                spec.dtw = c.dtw.unwrap_or(true);
                spec.dtw_stride = c.dtw_stride.unwrap_or(1);
                spec.validate().map_err(|e| match e {
                    SpecError::Invalid { name, reason } if name == "baseline" || name == "dtw" => {
                        cx.err(Some("coopt"), &name, reason)
                    }
                    other => cx.spec_err("coopt", other),
                })?;
                jobs.push(job(
                    cx,
                    "coopt",
                    format!("coopt/{label}/{variant}/seed={seed}"),
                    JobSpec::GeneralCoopt { seed, spec },
                )?);
            }
            continue;
        }
        for &seed in &seed_list {
            let mut spec = CooptSpec::new(variant);
            spec.params = params;
            spec.borg.budget = b;
            spec.borg.fix_transient_slot = c.fix_transient_slot.unwrap_or(false);
            spec.dtw = c.dtw.unwrap_or(true);
            spec.dtw_stride = c.dtw_stride.unwrap_or(1);
            jobs.push(job(
                cx,
                "coopt",
                coopt::identity(variant, seed),
                JobSpec::Coopt {
                    seed,
                    spec,
                    sweep_final_body: sweep_final_body.then_some(final_grid),
                },
            )?);
        }
    }
    Ok(())
}
