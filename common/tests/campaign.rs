//! Campaign files: the shipped ones parse to the documented job counts; bad ones are
//! refused with the key and line at fault.

use goodbody_common::campaign::{parse, CampaignError};
use goodbody_common::job::training::Protocol;
use goodbody_common::job::{JobSpec, JobState, Phase};
use goodbody_common::optim::Budget;

fn read(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../campaigns/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn count(c: &goodbody_common::campaign::Campaign, p: Phase) -> usize {
    c.jobs.iter().filter(|j| j.phase == p).count()
}

#[test]
fn shipped_campaigns_expand_to_the_documented_jobs() {
    let paper = parse(&read("paper.toml"), "paper.toml").unwrap();
    // One sweep job per orbit of the group of four (identity, mirror, negation, both);
    // by Burnside's lemma (6561 + 81 + 81 + 81) / 4, each symmetry fixing 81 designs.
    assert_eq!(count(&paper, Phase::Sweep), 1701);
    // The reference protocol: four methods (DE/rand/2/bin among them), ten seeds, every
    // design, 500 evaluations.
    assert_eq!(count(&paper, Phase::Training), 4 * 6561 * 10);
    for j in paper.jobs.iter().filter(|j| j.phase == Phase::Training) {
        let JobSpec::Training { spec, seed, .. } = &j.spec else {
            panic!("{j:?}")
        };
        assert_eq!(spec.protocol, Protocol::Reference, "{}", j.identity);
        assert_eq!(spec.budget, Budget::evals(500), "{}", j.identity);
        assert!((1..=10).contains(seed), "{}", j.identity);
        assert!(j.identity.ends_with("/reference"), "{}", j.identity);
    }
    assert!(paper
        .jobs
        .iter()
        .any(|j| j.identity.contains("/de_rand_2_bin/")));
    assert!(!paper
        .jobs
        .iter()
        .any(|j| j.identity.contains("/de_rand_1_bin/")));
    assert_eq!(count(&paper, Phase::Coopt), 60);
    let quick = parse(&read("quick.toml"), "quick.toml").unwrap();
    assert_eq!(count(&quick, Phase::Sweep), (81 + 9 + 9 + 9) / 4);
    assert_eq!(count(&quick, Phase::Training), 81 * 4 * 2);
    assert_eq!(count(&quick, Phase::Coopt), 6);
    let sweep = parse(&read("sweep.toml"), "sweep.toml").unwrap();
    assert_eq!(sweep.jobs.len(), 1701);
    let with = |keys: &str| {
        parse(
            &read("sweep.toml").replace(
                "weight_points = 121",
                &format!("weight_points = 121\n{keys}"),
            ),
            "s",
        )
        .unwrap()
    };
    // One job per mirror pair: (6561 - 81) / 2 pairs + 81 self-mirror designs.
    assert_eq!(with("negation = false").jobs.len(), 3321);
    assert_eq!(with("mirror = false").jobs.len(), 3321);
    assert_eq!(with("mirror = false\nnegation = false").jobs.len(), 6561);
    // The homeostasis example: three variants of 30 seeds, DTW at stride 10.
    let h = parse(&read("homeostasis.toml"), "homeostasis.toml").unwrap();
    assert_eq!(count(&h, Phase::Coopt), 90);
    for j in &h.jobs {
        let goodbody_common::job::JobSpec::Coopt { spec, .. } = &j.spec else {
            panic!("{j:?}")
        };
        assert_eq!(spec.dtw_stride, 10, "{}", j.identity);
    }
    assert!(h
        .jobs
        .iter()
        .any(|j| j.identity.starts_with("coopt/coopt_homeostasis/")));
    let mut ids: Vec<&str> = paper.jobs.iter().map(|j| j.identity.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), paper.jobs.len(), "job identities are unique");
}

/// The parts in `campaigns/paper-parts/` are `paper.toml`, job for job: the same
/// identities with the same specs, each job in exactly one part.
#[test]
fn the_paper_parts_are_the_paper_campaign_job_for_job() {
    let paper = parse(&read("paper.toml"), "paper.toml").unwrap();
    let dir = format!("{}/../campaigns/paper-parts", env!("CARGO_MANIFEST_DIR"));
    let mut parts: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    parts.sort();
    assert_eq!(parts.len(), 9, "sweep-coopt and eight training parts");
    let mut jobs = Vec::new();
    for p in &parts {
        let c = parse(&std::fs::read_to_string(p).unwrap(), "part").unwrap();
        assert_eq!((c.name.as_str(), c.seed), (paper.name.as_str(), paper.seed));
        jobs.extend(
            c.jobs
                .into_iter()
                .map(|j| (j.identity, serde_json::to_string(&j.spec).unwrap())),
        );
    }
    let mut want: Vec<_> = paper
        .jobs
        .iter()
        .map(|j| (j.identity.clone(), serde_json::to_string(&j.spec).unwrap()))
        .collect();
    jobs.sort();
    want.sort();
    assert_eq!(jobs.len(), want.len());
    assert!(jobs == want, "the parts' jobs are the paper campaign's");
}

#[test]
fn the_ablation_sweeps_one_sample_under_each_setting_naming_it_in_the_identity() {
    use goodbody_common::sim::SimParams;
    let a = parse(&read("ablation-prose.toml"), "ablation-prose.toml").unwrap();
    // 144 designs in 37 orbits of the two symmetries, under ten settings.
    assert_eq!(count(&a, Phase::Sweep), 10 * 37);
    let mut per_setting: Vec<(SimParams, usize, usize)> = Vec::new();
    for j in &a.jobs {
        let JobSpec::Sweep {
            params, symmetric, ..
        } = &j.spec
        else {
            panic!("{j:?}")
        };
        assert!(
            j.identity.starts_with(&format!(
                "sweep/s9w121/dt{}n{}/design=",
                params.dt, params.steps
            )),
            "{}",
            j.identity
        );
        match per_setting.iter_mut().find(|(p, _, _)| p == params) {
            Some((_, jobs, designs)) => {
                *jobs += 1;
                *designs += 1 + symmetric.len();
            }
            None => per_setting.push((*params, 1, 1 + symmetric.len())),
        }
    }
    per_setting.sort_by(|a, b| a.0.dt.total_cmp(&b.0.dt).then(a.0.steps.cmp(&b.0.steps)));
    let settings: Vec<(f64, u32, usize, usize)> = per_setting
        .iter()
        .map(|(p, j, d)| (p.dt, p.steps, *j, *d))
        .collect();
    assert_eq!(
        settings,
        vec![
            (0.05, 10_000, 37, 144),
            (0.05, 12_000, 37, 144),
            (0.05, 14_000, 37, 144),
            (0.05, 16_000, 37, 144),
            (0.05, 20_000, 37, 144),
            (0.05, 40_000, 37, 144),
            (0.05, 100_000, 37, 144),
            (0.1, 5_000, 37, 144),
            (0.1, 10_000, 37, 144),
            (0.1, 100_000, 37, 144)
        ]
    );
    // The baseline and the code's best-M_L orbit are in the sample.
    let delivered = |j: &goodbody_common::campaign::JobDef| -> Vec<usize> {
        let JobSpec::Sweep { design, .. } = &j.spec else {
            return Vec::new();
        };
        std::iter::once(*design)
            .chain(j.spec.sweep_partners().into_iter().map(|(_, m)| m))
            .collect()
    };
    for d in [6552, 648, 79, 161, 5839, 5921, 702] {
        assert_eq!(
            a.jobs.iter().filter(|j| delivered(j).contains(&d)).count(),
            10,
            "design {d}: once per setting"
        );
    }
    // Without the key, identities are as they always were.
    let plain = parse(&read("sweep.toml"), "sweep.toml").unwrap();
    assert!(plain
        .jobs
        .iter()
        .all(|j| j.identity.starts_with("sweep/s9w121/design=")));
    let bad = |settings: &str| {
        err(&format!(
            "name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\nsettings = {settings}\n"
        ))
    };
    let e = bad("[{ dt = -1.0 }]");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("sweep.settings"), Some(5)),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("entry 1: dt must be a finite number > 0"),
        "{e}"
    );
    let e = bad("[{ preset = \"reference\" }, { preset = \"fast\" }]");
    assert!(
        e.to_string().contains("entry 2: preset") && e.to_string().contains("fast"),
        "{e}"
    );
    let e = bad("[{ preset = \"reference\" }, { dt = 0.05 }]");
    assert!(
        e.to_string()
            .contains("entry 2: dt 0.05 with 10000 steps is listed twice"),
        "{e}"
    );
    let e = bad("[]");
    assert!(e.to_string().contains("is empty"), "{e}");
    let e = bad("[{ dt = 0.1, colour = 1 }]");
    assert!(
        e.to_string().contains("unknown field `colour`") && e.line == Some(5),
        "{e}"
    );
}

#[test]
fn other_bodies_and_worlds_expand_to_general_sweeps_and_refuse_what_is_not_proved() {
    use goodbody_common::general::{full_wiring, CONTRALATERAL};
    let e = parse(&read("eight-environments.toml"), "eight-environments.toml").unwrap();
    assert_eq!(
        count(&e, Phase::Sweep),
        625,
        "no symmetry: every design is its own job"
    );
    assert_eq!(
        (count(&e, Phase::Training), count(&e, Phase::Coopt)),
        (21 * 2 * 3, 20)
    );
    for j in e.jobs.iter().filter(|j| j.phase == Phase::Sweep) {
        let JobSpec::GeneralSweep(spec) = &j.spec else {
            panic!("{j:?}")
        };
        assert_eq!(
            (spec.model.environments(), spec.model.sensors, spec.policies),
            (8, 2, 41 * 41)
        );
        assert_eq!(spec.model.wiring, CONTRALATERAL);
        assert!(
            j.identity.starts_with("sweep/s5w41/n2k8w2/design="),
            "{}",
            j.identity
        );
        // The ring passes through the paper's diagonal starts, to rounding.
        let paper = spec.params.start_states()[0];
        assert!(
            (spec.model.starts[0].x - paper.x).abs() < 1e-12
                && (spec.model.starts[0].y - paper.y).abs() < 1e-12
        );
    }
    let t = parse(&read("three-sensors.toml"), "three-sensors.toml").unwrap();
    assert_eq!(count(&t, Phase::Sweep), 729);
    assert_eq!(
        (count(&t, Phase::Training), count(&t, Phase::Coopt)),
        (21 * 2 * 3, 20)
    );
    let Some(JobSpec::GeneralSweep(spec)) = t
        .jobs
        .iter()
        .map(|j| &j.spec)
        .find(|s| s.phase() == Phase::Sweep)
    else {
        panic!()
    };
    assert_eq!(
        (spec.model.sensors, spec.model.weights(), spec.policies),
        (3, 6, 2000)
    );
    assert_eq!(spec.model.wiring, full_wiring(3));
    // The paper's model written out in full is the paper's sweep, symmetries and all.
    let same = parse("name = \"x\"\n[body]\nsensors = 2\nwiring = \"contralateral\"\n[sweep]\nsensor_points = 3\nweight_points = 5\n", "x").unwrap();
    assert!(same
        .jobs
        .iter()
        .all(|j| matches!(j.spec, JobSpec::Sweep { .. })));
    assert_eq!(same.jobs.len(), (81 + 9 + 9 + 9) / 4);
    let e = err("name = \"x\"\n[world]\nring = { count = 8, radius = 4.0 }\n[sweep]\nsensor_points = 3\nweight_points = 5\nmirror = true\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("sweep.mirror"), Some(7)),
        "{e}"
    );
    assert!(
        e.to_string().contains("proved only for the paper's model"),
        "{e}"
    );
    let e = err("name = \"x\"\n[world]\nring = { count = 16, radius = 4.0 }\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("world.ring"), Some(3)),
        "{e}"
    );
    let e = err("name = \"x\"\n[world]\nring = { count = 8, radius = -4.0 }\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert!(e.to_string().contains("radius must be"), "{e}");
    let e = err("name = \"x\"\n[world]\nstarts = [{ x = 0.0, y = 0.0 }]\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert!(
        e.to_string().contains("off the light") && e.key.as_deref() == Some("world"),
        "{e}"
    );
    let e =
        err("name = \"x\"\n[body]\nsensors = 5\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("body.sensors"), Some(3)),
        "{e}"
    );
    let e =
        err("name = \"x\"\n[body]\nsensors = 3\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert!(e.to_string().contains("needs a wiring"), "{e}");
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = \"contralateral\"\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("body.wiring"), Some(4)),
        "{e}"
    );
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = [{ sensor = 4, motor = 1 }]\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert!(e.to_string().contains("synapse 1 joins sensor 4"), "{e}");
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = [{ sensor = 1, motor = 1 }, { sensor = 1, motor = 1 }]\n[sweep]\nsensor_points = 3\nweight_points = 5\n");
    assert!(e.to_string().contains("twice"), "{e}");
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[sweep]\nsensor_points = 3\nweight_points = 5\npolicies = 0\n");
    assert_eq!(e.key.as_deref(), Some("sweep.policies"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\npolicies = 10\n");
    assert!(e.to_string().contains("whole grid"), "{e}");
    let e = err("name = \"x\"\n[body]\nsensors = 4\nwiring = \"full\"\n[sweep]\nsensor_points = 9\nweight_points = 5\n");
    assert!(e.to_string().contains("43046721 designs"), "{e}");
    // Co-optimization of other bodies: general co-optimization jobs; the baseline
    // variant needs a body of the model's sensor count.
    let c = parse("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[coopt]\nvariants = [\"coopt\", \"coopt_homeostasis\"]\nseeds = 2\n", "x").unwrap();
    assert_eq!(c.jobs.len(), 4);
    assert!(c
        .jobs
        .iter()
        .any(|j| j.identity == "coopt/n3k4w6/coopt_homeostasis/seed=2"));
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[coopt]\nvariants = [\"baseline\"]\nseeds = 1\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("coopt.variants"), Some(6)),
        "{e}"
    );
    assert!(e.to_string().contains("fixed body of 3 sensors"), "{e}");
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[coopt]\nvariants = [\"baseline\"]\nseeds = 1\nbaseline = [[0.5, 0.5], [0.5, 0.7], [0.5, -0.5]]\n");
    assert_eq!(e.key.as_deref(), Some("coopt.baseline"), "{e}");
    assert!(e.to_string().contains("l2.y"), "{e}");
    let ok = parse("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[coopt]\nvariants = [\"baseline\"]\nseeds = 1\nbaseline = [[0.5, 0.5], [0.5, 0.0], [0.5, -0.5]]\n", "x").unwrap();
    assert!(
        matches!(&ok.jobs[0].spec, JobSpec::GeneralCoopt { spec, .. } if spec.baseline.len() == 3)
    );
    let e = err("name = \"x\"\n[world]\nstarts = [{ x = 3.0, y = 0.0 }]\n[coopt]\nvariants = [\"coopt\"]\nseeds = 1\n");
    assert_eq!(e.key.as_deref(), Some("coopt.dtw"), "{e}");
    let e = err("name = \"x\"\n[coopt]\nvariants = [\"coopt\"]\nseeds = 1\nbaseline = [[0.5, 0.5], [0.5, -0.5]]\n");
    assert_eq!(e.key.as_deref(), Some("coopt.baseline"), "{e}");
    // Training of other bodies: general training jobs, one per design × method × seed.
    let t = parse("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[training]\nmethods = [\"random_search\", \"de_rand_1_bin\"]\nseeds = 2\nsensor_points = 3\ndesigns = [5, 700]\n", "x").unwrap();
    assert_eq!(t.jobs.len(), 2 * 2 * 2);
    assert!(t.jobs.iter().all(
        |j| matches!(&j.spec, JobSpec::GeneralTraining { spec, .. } if spec.model.weights() == 6)
    ));
    assert!(
        t.jobs
            .iter()
            .any(|j| j.identity == "training/n3k4w6/s3/design=700/de_rand_1_bin/seed=2"),
        "{:?}",
        t.jobs[0].identity
    );
    let e = err("name = \"x\"\n[body]\nsensors = 3\nwiring = \"full\"\n[training]\nmethods = [\"random_search\"]\nseeds = 1\nsensor_points = 3\ndesigns = [729]\n");
    assert_eq!(e.key.as_deref(), Some("training.designs"), "{e}");
}

fn err(src: &str) -> CampaignError {
    parse(src, "bad.toml").unwrap_err()
}

/// Phases too large are refused by their size, counted before any job is built (issue
/// 28's first finding: `seeds = 4000000000` aborted the process allocating 32 GB).
#[test]
fn oversized_phases_are_refused_before_anything_is_built() {
    let e = err("name = \"x\"\n[coopt]\nvariants = [\"coopt\"]\nseeds = 4000000000\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("coopt.seeds"), Some(4)),
        "{e}"
    );
    let e = err("name = \"x\"\n[training]\nmethods = [\"random_search\"]\nseeds = 4000000000\n");
    assert_eq!(e.key.as_deref(), Some("training.seeds"), "{e}");
    let e = err("name = \"x\"\n[noop]\ncount = 1000000000\nmillis = 1\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("noop.count"), Some(3)),
        "{e}"
    );
    // 6561 designs × 4 methods × 100 seeds: each factor fine, the product not.
    let e = err("name = \"x\"\n[training]\nmethods = [\"random_search\", \"separable_nes\", \"generating_set_search\", \"de_rand_2_bin\"]\nseeds = 100\n");
    assert!(e.to_string().contains("2624400 jobs"), "{e}");
}

/// A job that would run for ever, or hold more than a design's bounded overlap matrix,
/// is refused at its key (issue 28, findings 1 and 4: `steps = 4294967295` and
/// `max_evals = 18446744073709551615` were accepted; `weight_points = 100001` made
/// every worker that leased it allocate 10 GB and abort).
#[test]
fn jobs_that_would_run_for_ever_or_exhaust_memory_are_refused_at_their_key() {
    let e = err("name = \"x\"\n[training]\nmethods = [\"random_search\"]\nseeds = 1\nmax_evals = 18446744073709551615\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("training.max_evals"), Some(5)),
        "{e}"
    );
    assert!(e.to_string().contains("robot-steps"), "{e}");
    let e = err("name = \"x\"\n[training]\nmethods = [\"separable_nes\"]\nseeds = 1\nprotocol = \"prose\"\nmax_steps = 4000000000\n");
    assert_eq!(e.key.as_deref(), Some("training.max_steps"), "{e}");
    let e = err("name = \"x\"\n[sim]\nsteps = 4294967295\n[sweep]\nsensor_points = 9\nweight_points = 121\n");
    assert_eq!(e.key.as_deref(), Some("sweep.weight_points"), "{e}");
    assert!(e.to_string().contains("4294967295 steps"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 9\nweight_points = 100001\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("sweep.weight_points"), Some(4)),
        "{e}"
    );
    assert!(e.to_string().contains("policies per design"), "{e}");
    let e = err(
        "name = \"x\"\n[coopt]\nvariants = [\"coopt\"]\nseeds = 1\nmax_evals = 1000000000000\n",
    );
    assert_eq!(e.key.as_deref(), Some("coopt.max_evals"), "{e}");
    // The same final-body sweep bound holds for the co-optimization phase's grid.
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 9\nweight_points = 4000\ndesigns = [0]\n[coopt]\nvariants = [\"coopt\"]\nseeds = 1\nsweep_final_body = true\n");
    assert_eq!(e.key.as_deref(), Some("sweep.weight_points"), "{e}");
    // The paper's own settings stay well inside: the prose protocol's 10,000 steps, the
    // homeostasis variant's per-evaluation DTW at full resolution.
    parse("name = \"x\"\n[training]\nmethods = [\"generating_set_search\"]\nseeds = 1\nprotocol = \"prose\"\ndesigns = [79]\n", "ok.toml").unwrap();
    parse(
        "name = \"x\"\n[coopt]\nvariants = [\"coopt_homeostasis\"]\nseeds = 1\ndtw_stride = 1\n",
        "ok.toml",
    )
    .unwrap();
}

#[test]
fn bad_campaigns_name_the_key_and_line() {
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 1\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("sweep.weight_points"), Some(4)),
        "{e}"
    );
    let e = err("name = \"x\"\n[training]\nmethods = [\"annealing\"]\nseeds = 1\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("training.methods"), Some(3)),
        "{e}"
    );
    assert!(
        e.to_string().contains("annealing") && e.to_string().contains("line 3"),
        "{e}"
    );
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ncolour = 1\n");
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.to_string().contains("colour"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = \"three\"\nweight_points = 5\n");
    assert_eq!(e.line, Some(3), "{e}");
    let e = err("name = \"x\"\n[coopt]\nvariants = [\"coopt\"]\nseeds = 2\ndtw_stride = 0\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("coopt.dtw_stride"), Some(5)),
        "{e}"
    );
    let e = err("name = \"x\"\n[sim]\ndt = -0.1\n[noop]\ncount = 1\nmillis = 1\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("sim.dt"), Some(3)), "{e}");
    let e = err("name = \"x y\"\n[noop]\ncount = 1\nmillis = 1\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("name"), Some(1)), "{e}");
    let e = err("name = \"x\"\n");
    assert!(e.to_string().contains("no jobs"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [81]\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("sweep.designs"), Some(5)),
        "{e}"
    );
    let e = err("this is not toml");
    assert_eq!(e.line, Some(1), "{e}");
    let e = err("name = \"x\"\n[training]\nmethods = [\"borg_moea\"]\nseeds = 1\n");
    assert!(e.to_string().contains("coopt"), "{e}");
}

#[test]
fn a_sweep_job_resumes_from_its_checkpoint_to_the_same_output() {
    let c = parse(
        "name = \"t\"\n[sweep]\nsensor_points = 3\nweight_points = 9\n[sim]\nsteps = 3000\n",
        "t",
    )
    .unwrap();
    // The job of design 78's orbit (it delivers 78 and its symmetric designs).
    let job = c
        .jobs
        .iter()
        .find(|j| j.spec.sweep_partners().iter().any(|&(_, m)| m == 78))
        .unwrap();
    let mut a = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
    while !a.step() {}
    let want = a.output().unwrap();
    let mut b = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
    b.step();
    let mut resumed = JobState::resume(&job.spec, &b.checkpoint()).unwrap();
    while !resumed.step() {}
    assert_eq!(resumed.output().unwrap(), want);
    // A checkpoint of another job is refused.
    let other = &c.jobs[3];
    assert!(JobState::resume(&other.spec, &b.checkpoint()).is_err());
}

#[test]
fn a_sweep_job_delivers_its_symmetric_designs_exactly() {
    use goodbody_common::sim::SimParams;
    use goodbody_common::sweep::{self, sweep_design, Grid};
    let c = parse(
        "name = \"t\"\n[sweep]\nsensor_points = 3\nweight_points = 7\n[sim]\nsteps = 2500\n",
        "t",
    )
    .unwrap();
    let grid = Grid::new(3, 7).unwrap();
    let params = SimParams {
        steps: 2500,
        ..SimParams::reference()
    };
    let mut delivered = Vec::new();
    for job in c.jobs.iter().filter(|j| j.phase == Phase::Sweep) {
        let mut s = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
        while !s.step() {}
        let out = match s.output().unwrap() {
            goodbody_common::job::JobOutput::Sweep(o) => o,
            other => panic!("{other:?}"),
        };
        delivered.extend(out.expand());
    }
    delivered.sort_by_key(|o| o.design);
    assert_eq!(
        delivered.iter().map(|o| o.design).collect::<Vec<_>>(),
        (0..81).collect::<Vec<_>>(),
        "every design once"
    );
    let mut derived = 0;
    for o in &delivered {
        let direct = sweep_design(&grid.design(o.design).unwrap(), &grid, &params);
        assert_eq!(o.g, direct.g, "design {}", o.design);
        assert_eq!(
            sweep::unpack_overlap(&o.overlap_packed, 49).unwrap(),
            direct.overlap,
            "design {}",
            o.design
        );
        derived += o.derived_from.is_some() as usize;
    }
    assert_eq!(derived, 81 - 27);
}

#[test]
fn a_partial_design_list_delivers_each_listed_design_once_and_no_other() {
    use goodbody_common::job::JobOutput;
    // Designs 0..40 of the 3-point grid: some orbits lie wholly inside, some are cut.
    let list: Vec<String> = (0..40).map(|d| d.to_string()).collect();
    let src = format!("name = \"t\"\n[sim]\nsteps = 300\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [{}]\n", list.join(", "));
    let c = parse(&src, "t").unwrap();
    // The same part as a half-open range.
    let range = parse("name = \"t\"\n[sim]\nsteps = 300\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = { start = 0, end = 40 }\n", "t").unwrap();
    assert_eq!(range.jobs, c.jobs);
    let e = err("name = \"t\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = { start = 40, end = 82 }\n");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("sweep.designs"), Some(5)),
        "{e}"
    );
    let mut delivered = Vec::new();
    for job in &c.jobs {
        let mut s = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
        while !s.step() {}
        let JobOutput::Sweep(out) = s.output().unwrap() else {
            panic!()
        };
        delivered.extend(out.expand().into_iter().map(|o| o.design));
    }
    delivered.sort_unstable();
    assert_eq!(delivered, (0..40).collect::<Vec<_>>());
    // One job per orbit's part on the list: the part's smallest design.
    let grid = goodbody_common::sweep::Grid::new(3, 5).unwrap();
    let group = goodbody_common::sweep::Symmetry::group(true, true);
    let parts = (0..40usize)
        .filter(|&d| grid.orbit(d, &group).iter().all(|&(_, m)| m > d || m >= 40))
        .count();
    assert_eq!(c.jobs.len(), parts);
    assert!(
        parts < 30,
        "orbits on the list are swept once: {parts} jobs for 40 designs"
    );
}

#[test]
fn a_sweep_spec_listing_a_symmetry_that_fixes_its_design_is_refused() {
    use goodbody_common::sim::SimParams;
    use goodbody_common::sweep::{Grid, Symmetry};
    let grid = Grid::new(3, 5).unwrap();
    // Design 0 is ((-0.5, -0.5), (-0.5, -0.5)): its mirror is design 20, its negation 80.
    // Design 2 is ((-0.5, -0.5), (-0.5, 0.5)), its own mirror image.
    let self_mirror = 2;
    assert_eq!(grid.mirror_index(self_mirror), Some(self_mirror));
    let spec = JobSpec::Sweep {
        design: self_mirror,
        grid,
        params: SimParams::reference(),
        symmetric: vec![Symmetry::Mirror],
    };
    assert!(spec.validate().is_err());
    let twice = JobSpec::Sweep {
        design: 0,
        grid,
        params: SimParams::reference(),
        symmetric: vec![Symmetry::Mirror, Symmetry::Mirror],
    };
    assert!(twice.validate().is_err());
    let fine = JobSpec::Sweep {
        design: 0,
        grid,
        params: SimParams::reference(),
        symmetric: vec![Symmetry::Mirror, Symmetry::Negation],
    };
    assert!(fine.validate().is_ok());
}

#[test]
fn every_kind_of_malformed_campaign_names_key_line_and_column_and_shows_the_line() {
    // (file, key, line, column, words the message must contain)
    let table: &[(&str, Option<&str>, usize, usize, &str)] = &[
        // wrong type
        (
            "name = \"x\"\n[sim]\ndt = \"fast\"\n",
            Some("sim.dt"),
            3,
            6,
            "expected f64",
        ),
        (
            "name = \"x\"\n[training]\nmethods = [\"random_search\", 3]\nseeds = 1\n",
            Some("training.methods"),
            3,
            29,
            "expected a string",
        ),
        (
            "name = \"x\"\n[sweep]\nsensor_points = \"three\"\nweight_points = 5\n",
            Some("sweep.sensor_points"),
            3,
            17,
            "invalid type",
        ),
        // unknown key in a known section
        (
            "name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ncolour = 1\n",
            Some("sweep.colour"),
            5,
            1,
            "unknown field `colour`",
        ),
        // unknown section
        (
            "name = \"x\"\n[sweeps]\nsensor_points = 3\n",
            Some("sweeps"),
            2,
            2,
            "unknown field `sweeps`",
        ),
        // missing required key, in a section and at top level
        (
            "name = \"x\"\n[sweep]\nsensor_points = 3\n",
            Some("sweep.weight_points"),
            2,
            1,
            "missing field",
        ),
        (
            "[noop]\ncount = 1\nmillis = 1\n",
            Some("name"),
            1,
            1,
            "missing field `name`",
        ),
        // out-of-range values
        (
            "name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 1\n",
            Some("sweep.weight_points"),
            4,
            17,
            "between 2 and",
        ),
        (
            "name = \"x\"\n[sim]\ndt = -0.1\n[noop]\ncount = 1\nmillis = 1\n",
            Some("sim.dt"),
            3,
            6,
            "> 0",
        ),
        (
            "name = \"x\"\n[coopt]\nvariants = [\"coopt\"]\nseeds = 2\ndtw_stride = 0\n",
            Some("coopt.dtw_stride"),
            5,
            14,
            "at least 1",
        ),
        (
            "name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [81]\n",
            Some("sweep.designs"),
            5,
            11,
            "beyond",
        ),
        (
            "name = \"x\"\n[training]\nmethods = [\"annealing\"]\nseeds = 1\n",
            Some("training.methods"),
            3,
            11,
            "annealing",
        ),
        (
            "name = \"x\"\n[noop]\ncount = 1\nmillis = 1\n[jobs]\nmax_oom = 0\n",
            Some("jobs.max_oom"),
            6,
            11,
            "at least 1",
        ),
        (
            "name = \"x\"\n[noop]\ncount = 1\nmillis = 1\n[jobs]\nmax_lost = -1\n",
            Some("jobs.max_lost"),
            6,
            12,
            "invalid value",
        ),
        // duplicate keys and tables
        (
            "name = \"x\"\n[sim]\ndt = 0.1\ndt = 0.2\n",
            Some("sim.dt"),
            4,
            1,
            "duplicate key",
        ),
        (
            "name = \"x\"\nname = \"y\"\n",
            Some("name"),
            2,
            1,
            "duplicate key",
        ),
        (
            "name = \"x\"\n[sim]\n[sim]\n",
            Some("sim"),
            3,
            2,
            "duplicate key",
        ),
        // invalid syntax
        (
            "name = \"x\"\n[sim]\ndt = 0.1.2\n",
            Some("sim.dt"),
            3,
            9,
            "invalid float",
        ),
        (
            "name = \"x\"\n[sim]\ndt = \"abc\n",
            Some("sim.dt"),
            3,
            10,
            "string",
        ),
        (
            "name = \"x\"\n[sweep]\nsensor_points = [1, 2\n",
            Some("sweep.sensor_points"),
            3,
            22,
            "unclosed array",
        ),
        (
            "name = \"x\"\n[sim\ndt = 0.1\n",
            None,
            2,
            5,
            "unclosed table",
        ),
    ];
    for &(src, key, line, column, words) in table {
        let e = err(src);
        let text = e.to_string();
        assert_eq!(
            (e.key.as_deref(), e.line, e.column),
            (key, Some(line), Some(column)),
            "{src:?}\n{text}"
        );
        assert!(text.contains(words), "{src:?}\n{text}");
        assert!(
            text.contains(&format!("line {line}, column {column}")),
            "{text}"
        );
        if let Some(k) = key {
            assert!(text.contains(&format!("key '{k}'")), "{text}");
        }
        // The offending line is shown under the message, with a caret at the column.
        let shown = src.lines().nth(line - 1).unwrap();
        assert!(text.contains(&format!("{line} | {shown}")), "{text}");
        let caret = text.lines().last().unwrap();
        assert_eq!(
            caret.find('^').unwrap() - caret.find('|').unwrap() - 2,
            column - 1,
            "{text}"
        );
    }
}

#[test]
fn results_stored_with_the_old_mirror_field_still_expand_to_both_designs() {
    use goodbody_common::job::SweepOutput;
    use goodbody_common::sweep;
    // A result as stored before `symmetric`: design 1 of the 3-point grid with its mirror 9.
    let json = r#"{"design":1,"l1":[-0.5,-0.5],"l2":[-0.5,0.0],"g":[3,1,0,0,0],"m_l":0.0,"m_ci":0.0,
        "steps_executed":10,"weight_points":2,"sensor_points":3,"mirror":{"design":9,"l1":[-0.5,0.0],"l2":[-0.5,0.5]}}"#;
    let mut out: SweepOutput = serde_json::from_str(json).unwrap();
    out.overlap_packed = sweep::pack_overlap(&[0, 1, 0, 0]);
    let both = out.expand();
    assert_eq!(
        both.iter().map(|o| o.design).collect::<Vec<_>>(),
        vec![1, 9]
    );
    assert_eq!(both[1].derived_from, Some(1));
    // The mirror's overlap is the transpose: entry (0, 1) moves to (1, 0).
    assert_eq!(
        sweep::unpack_overlap(&both[1].overlap_packed, 4).unwrap(),
        vec![0, 0, 1, 0]
    );
}

#[test]
fn specs_stored_with_the_old_mirror_flag_read_as_the_mirror_symmetry() {
    use goodbody_common::sim::SimParams;
    use goodbody_common::sweep::{Grid, Symmetry};
    let current = JobSpec::Sweep {
        design: 1,
        grid: Grid::new(3, 2).unwrap(),
        params: SimParams::reference(),
        symmetric: vec![Symmetry::Mirror],
    };
    let mut old = serde_json::to_value(&current).unwrap();
    let doc = old.as_object_mut().unwrap();
    doc.remove("symmetric");
    doc.insert("mirror".into(), true.into());
    let read: JobSpec = serde_json::from_value(old.clone()).unwrap();
    assert_eq!(read, current);
    assert_eq!(read.sweep_partners(), current.sweep_partners());
    old["mirror"] = false.into();
    let none: JobSpec = serde_json::from_value(old).unwrap();
    assert!(none.sweep_partners().is_empty());
    // What is written is the current form only.
    let written = serde_json::to_value(&read).unwrap();
    assert!(written.get("mirror").is_none(), "{written}");
    assert_eq!(written["symmetric"], serde_json::json!(["mirror"]));
}
