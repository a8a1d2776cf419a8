//! The training table reads each stored text through its row view (the columns' fields
//! alone, the trace and best log skipped) when the text starts with the training tag,
//! and whole otherwise: both give the same rows, for real runs of both protocols, with a
//! general model's training beside them left to its own table.

use goodbody_common::campaign;
use goodbody_common::job::{JobOutput, JobState, Phase};
use goodbody_coordinator::records::ResultRecord;
use goodbody_report::tables::{table, What};

const CAMPAIGN: &str = r#"
name = "rows"
seed = 3
[sim]
preset = "reference"
steps = 1000
[training]
protocol = "PROTOCOL"
methods = ["de_rand_2_bin", "random_search"]
seeds = 2
designs = [3, 40]
max_evals = 40
"#;

const GENERAL: &str = r#"
name = "rows-general"
seed = 3
[sim]
steps = 800
[world]
ring = { count = 3, radius = 3.0, first_angle = 0.5 }
[body]
sensors = 3
wiring = "full"
[training]
protocol = "prose"
methods = ["random_search"]
seeds = 1
designs = [1]
max_evals = 40
"#;

/// The stored texts of every training job of `text`, run to the end.
fn outputs(text: &str) -> Vec<String> {
    let c = campaign::parse(text, "rows.toml").unwrap();
    c.jobs
        .iter()
        .filter(|j| j.phase == Phase::Training)
        .map(|job| {
            let mut state = JobState::start(&job.spec, c.seed, &job.identity).unwrap();
            while !state.is_done() {
                state.step();
            }
            serde_json::to_string(&state.output().unwrap()).unwrap()
        })
        .collect()
}

fn record(n: usize, text: String) -> ResultRecord {
    ResultRecord {
        job_id: (n as u64 + 1).try_into().unwrap(),
        job_key: format!("rows:{n}"),
        phase: Phase::Training,
        result_json: text,
        blob: Vec::new(),
        attempt: 1,
        worker_id: 1u64.try_into().unwrap(),
        provenance: Default::default(),
        stored_ms: 0,
        origin: String::new(),
    }
}

#[test]
fn training_rows_read_through_the_view_are_the_whole_outputs_rows() {
    let mut texts = outputs(&CAMPAIGN.replace("PROTOCOL", "reference"));
    texts.extend(outputs(&CAMPAIGN.replace("PROTOCOL", "prose")));
    let paper = texts.len();
    texts.extend(outputs(GENERAL));
    assert_eq!(paper, 16);
    assert!(
        texts.len() > paper,
        "a general model's training run is among them"
    );
    // As stored, every text starts with its tag: the view reads the paper's.
    assert!(texts.iter().all(|t| JobOutput::tag(t).is_some()));
    let stored: Vec<ResultRecord> = texts
        .iter()
        .cloned()
        .enumerate()
        .map(|(n, t)| record(n, t))
        .collect();
    // The keys sorted, the tag is no longer first: every text is read whole.
    let whole: Vec<ResultRecord> = texts
        .iter()
        .map(|t| {
            serde_json::from_str::<serde_json::Value>(t)
                .unwrap()
                .to_string()
        })
        .enumerate()
        .map(|(n, t)| record(n, t))
        .collect();
    assert!(whole
        .iter()
        .filter(|r| r.result_json.contains("\"training\""))
        .all(|r| JobOutput::tag(&r.result_json).is_none()));
    for provenance in [false, true] {
        let fast = table(What::Training, &stored, provenance).unwrap();
        let slow = table(What::Training, &whole, provenance).unwrap();
        assert_eq!(fast.rows.len(), paper);
        assert_eq!(fast, slow);
    }
    // Both protocols' own columns are filled where they apply.
    let t = table(What::Training, &stored, false).unwrap();
    let col = |name: &str| t.header.iter().position(|h| h == name).unwrap();
    let filled = |c: usize| t.rows.iter().filter(|r| !r[c].is_null()).count();
    assert_eq!(filled(col("censored_as")), 8, "the reference runs' cap");
    assert_eq!(filled(col("stop_reason")), paper);
}

#[test]
fn a_training_text_the_view_cannot_read_is_read_whole_or_refused_as_before() {
    let text = outputs(&CAMPAIGN.replace("PROTOCOL", "prose")).remove(0);
    // A field of the columns broken: the view fails, the whole read names the job.
    let broken = text.replacen("\"seed\":", "\"seed\":\"x\",\"was\":", 1);
    let e = table(What::Training, &[record(6, broken)], false).unwrap_err();
    assert!(
        e.to_string()
            .contains("stored result of job 7 is unreadable"),
        "{e}"
    );
    // Another phase's output under the training phase is refused as before.
    let noop = "{\"kind\":\"noop\"}".to_string();
    let e = table(What::Training, &[record(0, noop)], false).unwrap_err();
    assert!(
        e.to_string()
            .contains("job 1 of phase training holds a Noop result"),
        "{e}"
    );
}
