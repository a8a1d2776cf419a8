//! Campaign files: the shipped ones parse to the documented job counts; bad ones are
//! refused with the key and line at fault.

use goodbody_common::campaign::{parse, CampaignError};
use goodbody_common::job::{JobSpec, JobState, Phase};

fn read(name: &str) -> String {
    std::fs::read_to_string(format!("{}/../campaigns/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn count(c: &goodbody_common::campaign::Campaign, p: Phase) -> usize {
    c.jobs.iter().filter(|j| j.phase == p).count()
}

#[test]
fn shipped_campaigns_expand_to_the_documented_jobs() {
    let paper = parse(&read("paper.toml"), "paper.toml").unwrap();
    // One sweep job per mirror pair: (6561 - 81) / 2 pairs + 81 self-mirror designs.
    assert_eq!(count(&paper, Phase::Sweep), 3321);
    assert_eq!(count(&paper, Phase::Training), 4 * 6561 * 5);
    assert_eq!(count(&paper, Phase::Coopt), 60);
    let quick = parse(&read("quick.toml"), "quick.toml").unwrap();
    assert_eq!(count(&quick, Phase::Sweep), (81 - 9) / 2 + 9);
    assert_eq!(count(&quick, Phase::Training), 81 * 5 * 2);
    assert_eq!(count(&quick, Phase::Coopt), 6);
    let sweep = parse(&read("sweep.toml"), "sweep.toml").unwrap();
    assert_eq!(sweep.jobs.len(), 3321);
    let all = parse(&read("sweep.toml").replace("weight_points = 121", "weight_points = 121\nmirror = false"), "s").unwrap();
    assert_eq!(all.jobs.len(), 6561);
    let mut ids: Vec<&str> = paper.jobs.iter().map(|j| j.identity.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), paper.jobs.len(), "job identities are unique");
}

fn err(src: &str) -> CampaignError {
    parse(src, "bad.toml").unwrap_err()
}

#[test]
fn bad_campaigns_name_the_key_and_line() {
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 1\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("sweep.weight_points"), Some(4)), "{e}");
    let e = err("name = \"x\"\n[training]\nmethods = [\"annealing\"]\nseeds = 1\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("training.methods"), Some(3)), "{e}");
    assert!(e.to_string().contains("annealing") && e.to_string().contains("line 3"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ncolour = 1\n");
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.to_string().contains("colour"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = \"three\"\nweight_points = 5\n");
    assert_eq!(e.line, Some(3), "{e}");
    let e = err("name = \"x\"\n[coopt]\nvariants = [\"coopt\"]\nseeds = 2\ndtw_stride = 0\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("coopt.dtw_stride"), Some(5)), "{e}");
    let e = err("name = \"x\"\n[sim]\ndt = -0.1\n[noop]\ncount = 1\nmillis = 1\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("sim.dt"), Some(3)), "{e}");
    let e = err("name = \"x y\"\n[noop]\ncount = 1\nmillis = 1\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("name"), Some(1)), "{e}");
    let e = err("name = \"x\"\n");
    assert!(e.to_string().contains("no jobs"), "{e}");
    let e = err("name = \"x\"\n[sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [81]\n");
    assert_eq!((e.key.as_deref(), e.line), (Some("sweep.designs"), Some(5)), "{e}");
    let e = err("this is not toml");
    assert_eq!(e.line, Some(1), "{e}");
    let e = err("name = \"x\"\n[training]\nmethods = [\"borg_moea\"]\nseeds = 1\n");
    assert!(e.to_string().contains("coopt"), "{e}");
}

#[test]
fn a_sweep_job_resumes_from_its_checkpoint_to_the_same_output() {
    let c = parse("name = \"t\"\n[sweep]\nsensor_points = 3\nweight_points = 9\n[sim]\nsteps = 3000\n", "t").unwrap();
    let job = c.jobs.iter().find(|j| matches!(j.spec, JobSpec::Sweep { design: 78, .. })).unwrap();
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
fn a_sweep_job_delivers_its_mirror_design_exactly() {
    use goodbody_common::sim::SimParams;
    use goodbody_common::sweep::{self, sweep_design, Grid};
    let c = parse("name = \"t\"\n[sweep]\nsensor_points = 3\nweight_points = 7\n[sim]\nsteps = 2500\n", "t").unwrap();
    let grid = Grid::new(3, 7).unwrap();
    let params = SimParams { steps: 2500, ..SimParams::reference() };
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
    assert_eq!(delivered.iter().map(|o| o.design).collect::<Vec<_>>(), (0..81).collect::<Vec<_>>(), "every design once");
    let mut derived = 0;
    for o in &delivered {
        let direct = sweep_design(&grid.design(o.design).unwrap(), &grid, &params);
        assert_eq!(o.g, direct.g, "design {}", o.design);
        assert_eq!(sweep::unpack_overlap(&o.overlap_packed, 49).unwrap(), direct.overlap, "design {}", o.design);
        derived += o.derived_from.is_some() as usize;
    }
    assert_eq!(derived, 36);
}
