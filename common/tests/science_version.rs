//! Golden results, one small job of every kind, held against the kind's science version
//! (`job::content::SCIENCE_VERSIONS`): a change that alters a result without bumping its
//! kind's version would let a reused result differ from a recomputed one, so it fails
//! here, naming the kind. After a deliberate change, bump the version and record the new
//! digest below.

use goodbody_common::campaign;
use goodbody_common::job::{JobSpec, JobState};

/// Each kind's golden: the science version it was recorded at and the FNV-1a digest of
/// the job's output JSON and side-car.
const GOLDEN: [(&str, u32, u64); 6] = [
    ("sweep", 1, 0x8eb8_5538_1bd9_c1a0),
    ("training", 1, 0xd265_d88d_32a2_a109),
    ("coopt", 1, 0x038f_f3f1_3b4d_bc9d),
    ("general_sweep", 1, 0xe586_402f_1f74_9eca),
    ("general_training", 1, 0xe76d_3e9a_0de2_21b7),
    ("general_coopt", 1, 0xdb58_6a4b_8834_269d),
];

const PAPER: &str = r#"
name = "golden"
seed = 5
[sim]
preset = "reference"
steps = 2000
[sweep]
sensor_points = 3
weight_points = 5
[training]
protocol = "reference"
methods = ["de_rand_2_bin"]
seeds = 1
max_evals = 60
[coopt]
variants = ["coopt"]
seeds = 1
max_evals = 60
dtw_stride = 20
"#;

const GENERAL: &str = r#"
name = "golden-general"
seed = 5
[sim]
steps = 1500
[world]
ring = { count = 3, radius = 3.0, first_angle = 0.5 }
[body]
sensors = 3
wiring = "full"
[sweep]
sensor_points = 2
weight_points = 5
policies = 50
designs = { start = 0, end = 2 }
[training]
methods = ["random_search"]
seeds = 1
designs = [1]
max_evals = 40
[coopt]
variants = ["coopt"]
seeds = 1
max_evals = 40
dtw_stride = 20
"#;

fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The digest of the first job of `kind` in `campaign`.
fn digest(campaign: &campaign::Campaign, kind: &str) -> (u32, u64) {
    let job = campaign
        .jobs
        .iter()
        .find(|j| j.spec.kind() == kind)
        .unwrap_or_else(|| panic!("no {kind} job"));
    let mut state = JobState::start(&job.spec, campaign.seed, &job.identity).unwrap();
    while !(state.is_done() || state.step()) {}
    let out = state.output().unwrap();
    let json = serde_json::to_string(&out).unwrap();
    let h = fnv1a(json.as_bytes(), 0xcbf2_9ce4_8422_2325);
    (job.spec.science_version(), fnv1a(&out.blob(), h))
}

#[test]
fn no_kind_changes_its_results_without_a_new_science_version() {
    let paper = campaign::parse(PAPER, "golden.toml").unwrap();
    let general = campaign::parse(GENERAL, "golden-general.toml").unwrap();
    let mut stale = Vec::new();
    for (kind, version, golden) in GOLDEN {
        let c = if kind.starts_with("general") {
            &general
        } else {
            &paper
        };
        let (now_version, now) = digest(c, kind);
        if now != golden {
            if now_version == version {
                stale.push(format!(
                    "{kind}: results changed (digest {now:#018x}, golden {golden:#018x}) at the same science version {version}: bump it in job::content::SCIENCE_VERSIONS and record the new golden"
                ));
            } else {
                stale.push(format!(
                    "{kind}: science version {now_version} (golden recorded at {version}): record the new golden {now:#018x}"
                ));
            }
        }
    }
    assert!(stale.is_empty(), "{}", stale.join("\n"));
}

#[test]
fn every_kind_with_a_version_has_a_golden() {
    for (kind, _) in goodbody_common::job::content::SCIENCE_VERSIONS {
        if kind != "noop" {
            assert!(
                GOLDEN.iter().any(|(k, _, _)| *k == kind),
                "{kind} has no golden"
            );
        }
    }
    // The noop fixture never computes science; its version only keeps the table whole.
    assert!(!JobSpec::Noop {
        millis: 0,
        fail: false,
        panic: false,
        alloc_mb: 0
    }
    .draws_random_numbers());
}
