//! Every kind of job state keeps its checkpoint bytes: a checkpoint written by an older
//! build resumes in this one. The digests below were printed by the code of commit
//! e5d9a6b (before `JobState`'s variants became the `job::kinds` structs behind the
//! `Job` trait) for the first job of each kind, at its start and after two steps; a
//! change of a state's stored form fails here, naming the kind.

use goodbody_common::campaign::{self, Campaign};
use goodbody_common::job::JobState;

/// Each state's golden: the campaign (paper or general), the job's kind and protocol,
/// and the FNV-1a digests of its checkpoint at the start and after two steps.
const GOLDEN: [(&str, &str, u64, u64); 9] = [
    (
        "paper-prose",
        "sweep",
        0x849f980ac5bb031e,
        0x9284207ebd669ba0,
    ),
    (
        "paper-prose",
        "training",
        0xd6208dcd72790aa4,
        0xf3998487b3898298,
    ),
    (
        "paper-prose",
        "coopt",
        0x7373d95bfd38d433,
        0x7b550d886680501c,
    ),
    (
        "paper-reference",
        "training",
        0x5db8fbc0951becc3,
        0x2fbfbc370f0720c3,
    ),
    (
        "paper-reference",
        "coopt",
        0x3c4278c18cd34b52,
        0xb51fe526072ad203,
    ),
    (
        "general-prose",
        "general_sweep",
        0x6850be3bd2d2ceee,
        0xa102465490935069,
    ),
    (
        "general-prose",
        "general_training",
        0xd59afac06703765e,
        0xdd8f4020a0bc1c15,
    ),
    (
        "general-prose",
        "general_coopt",
        0xe05c889f583c692e,
        0xf74debdba3b630c8,
    ),
    (
        "general-reference",
        "general_training",
        0x525851ee493af9b6,
        0xd97d04d3b270157f,
    ),
];

const PAPER: &str = r#"
name = "forms"
seed = 5
[sim]
preset = "reference"
steps = 1000
[sweep]
sensor_points = 3
weight_points = 5
[training]
protocol = "prose"
methods = ["de_rand_2_bin", "random_search"]
seeds = 1
designs = [3]
max_evals = 40
[coopt]
variants = ["coopt"]
seeds = 1
max_evals = 40
dtw_stride = 20
"#;

const GENERAL: &str = r#"
name = "forms-general"
seed = 5
[sim]
steps = 800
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
protocol = "prose"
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

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The campaigns: the paper's with both protocols and co-optimization with and without
/// the final body's sweep, and a general one with both protocols.
fn campaigns() -> Vec<(&'static str, Campaign)> {
    let with = |text: &str, from: &str, to: &str| text.replace(from, to);
    vec![
        ("paper-prose", campaign::parse(PAPER, "p.toml").unwrap()),
        (
            "paper-reference",
            campaign::parse(
                &with(
                    &with(PAPER, "\"prose\"", "\"reference\""),
                    "dtw_stride = 20\n",
                    "dtw_stride = 20\nsweep_final_body = true\n",
                ),
                "r.toml",
            )
            .unwrap(),
        ),
        ("general-prose", campaign::parse(GENERAL, "g.toml").unwrap()),
        (
            "general-reference",
            campaign::parse(&with(GENERAL, "\"prose\"", "\"reference\""), "gr.toml").unwrap(),
        ),
    ]
}

/// The first job of `kind` in `c`: its checkpoint's digest at the start and after two steps.
fn digests(c: &Campaign, kind: &str) -> (u64, u64) {
    let job = c
        .jobs
        .iter()
        .find(|j| j.spec.kind() == kind)
        .unwrap_or_else(|| panic!("{}: no {kind} job", c.name));
    let mut state = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
    let first = fnv1a(&state.checkpoint());
    for _ in 0..2 {
        state.step();
    }
    let bytes = state.checkpoint();
    // The bytes resume as a state that writes them again.
    assert_eq!(
        JobState::resume(&job.spec, &bytes).unwrap().checkpoint(),
        bytes
    );
    (first, fnv1a(&bytes))
}

#[test]
fn every_state_keeps_its_checkpoint_bytes() {
    let all = campaigns();
    let mut changed = Vec::new();
    let mut seen = Vec::new();
    for (campaign, kind, start, stepped) in GOLDEN {
        let c = &all.iter().find(|(n, _)| *n == campaign).unwrap().1;
        let now = digests(c, kind);
        seen.push(format!(
            "(\"{campaign}\", \"{kind}\", {:#018x}, {:#018x}),",
            now.0, now.1
        ));
        if now != (start, stepped) {
            changed.push(format!(
                "{campaign} {kind}: {now:#x?} against {:#x?}",
                (start, stepped)
            ));
        }
    }
    assert!(
        changed.is_empty(),
        "checkpoint forms changed:\n{}\nnow:\n{}",
        changed.join("\n"),
        seen.join("\n")
    );
}

/// Every kind of output reads back through `JobOutput::from_json` as through serde's
/// tagged enum, whether its tag comes first (as this build writes it: the variant's
/// struct read directly) or later (serde's own path), and a broken text fails with
/// serde's own error.
#[test]
fn every_output_reads_back_by_its_tag_as_through_serde() {
    use goodbody_common::job::JobOutput;
    let mut kinds = Vec::new();
    for (_, c) in campaigns() {
        for kind in [
            "sweep",
            "training",
            "coopt",
            "general_sweep",
            "general_training",
        ]
        .into_iter()
        .chain(["general_coopt"])
        {
            let Some(job) = c.jobs.iter().find(|j| j.spec.kind() == kind) else {
                continue;
            };
            let mut state = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
            while !state.is_done() {
                state.step();
            }
            let output = state.output().unwrap();
            let text = serde_json::to_string(&output).unwrap();
            let serde = |t: &str| serde_json::from_str::<JobOutput>(t);
            assert!(
                text.starts_with(&format!("{{\"kind\":\"{kind}\",")),
                "{text}"
            );
            // The value serde reads back (a sweep's packed matrix travels beside its text,
            // so it is not the output itself).
            assert_eq!(
                JobOutput::from_json(&text).unwrap(),
                serde(&text).unwrap(),
                "{kind}"
            );
            // The keys sorted: the tag elsewhere than first for most kinds.
            let sorted = serde_json::from_str::<serde_json::Value>(&text)
                .unwrap()
                .to_string();
            assert_eq!(
                JobOutput::from_json(&sorted).unwrap(),
                serde(&sorted).unwrap()
            );
            for broken in [&text[..text.len() - 1], &text.replace(":[", ":[\"x\",")] {
                assert_eq!(
                    JobOutput::from_json(broken).unwrap_err().to_string(),
                    serde(broken).unwrap_err().to_string(),
                    "{kind}: {broken}"
                );
            }
            kinds.push(kind);
        }
    }
    kinds.sort();
    kinds.dedup();
    assert_eq!(kinds.len(), 6, "every kind of output was read: {kinds:?}");
}
