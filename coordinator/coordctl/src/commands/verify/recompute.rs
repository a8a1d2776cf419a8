//! Jobs run again on this machine from the folder's campaign files (`campaigns/*.toml`)
//! and compared with their stored results bit for bit: the whole output and side-car
//! for a result stored whole, the table's columns for a training table's row.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use anyhow::{anyhow, bail, Context};
use goodbody_common::campaign::JobDef;
use goodbody_common::job::{JobState, Phase};
use goodbody_coordinator::records::ResultRecord;
use rayon::prelude::*;
use serde_json::Value;

use goodbody_report::tables::{self, What};

/// Which jobs to recompute.
#[derive(Debug, Clone, Copy)]
pub enum Pick {
    /// Every one.
    All,
    /// This many, spread over the phases and methods present.
    Total(usize),
    /// This many of each phase and method present.
    PerGroup(usize),
}

/// A job as its campaign file defines it.
struct Defined {
    seed: u64,
    def: JobDef,
}

/// Every job the folder's campaign files define, by key (`campaign:identity`).
fn campaigns(dir: &Path) -> anyhow::Result<HashMap<String, Defined>> {
    let folder = dir.join("campaigns");
    let mut names: Vec<_> = std::fs::read_dir(&folder)
        .with_context(|| {
            format!(
                "{} holds no campaign files to recompute from",
                folder.display()
            )
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    anyhow::ensure!(
        !names.is_empty(),
        "{} holds no campaign files",
        folder.display()
    );
    let mut jobs = HashMap::new();
    for path in names {
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let shown = path
            .strip_prefix(dir)
            .unwrap_or(&path)
            .display()
            .to_string();
        let c = goodbody_common::campaign::parse(&text, &shown).map_err(|e| anyhow!("{e}"))?;
        for def in c.jobs {
            let key = format!("{}:{}", c.name, def.identity);
            if let Some(old) = jobs.get(&key) {
                let old: &Defined = old;
                if old.def.spec != def.spec || old.seed != c.seed {
                    bail!("{shown}: job {key} differs from the same job in another campaign file");
                }
                continue;
            }
            jobs.insert(key, Defined { seed: c.seed, def });
        }
    }
    Ok(jobs)
}

/// A small deterministic generator for the sample (SplitMix64).
struct Draw(u64);

impl Draw {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// `items` in a random order.
    fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = (self.next() % (i as u64 + 1)) as usize;
            items.swap(i, j);
        }
    }
}

/// The first place two JSON values differ, as a path.
fn first_difference(path: &str, a: &Value, b: &Value) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => x
            .iter()
            .find_map(|(k, v)| match y.get(k) {
                Some(w) => first_difference(&format!("{path}.{k}"), v, w),
                None => Some(format!("{path}.{k}")),
            })
            .or_else(|| {
                y.keys()
                    .find(|k| !x.contains_key(*k))
                    .map(|k| format!("{path}.{k}"))
            }),
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (v, w))| first_difference(&format!("{path}[{i}]"), v, w)),
        _ => (a != b).then(|| format!("{path}: stored {a}, recomputed {b}")),
    }
}

/// Recomputes one job; `Err` names how it differs.
fn check(job: &Defined, stored: &ResultRecord, partial: bool) -> Result<(), String> {
    let key = &stored.job_key;
    let mut state = JobState::start(&job.def.spec, job.seed, &job.def.identity)
        .map_err(|e| format!("job {key}: cannot start: {e}"))?;
    while !(state.is_done() || state.step()) {}
    let output = state
        .output()
        .ok_or_else(|| format!("job {key}: ended without an output"))?;
    let json = serde_json::to_string(&output).map_err(|e| e.to_string())?;
    if partial {
        // A training table keeps the columns people read: compare those.
        let fresh = ResultRecord {
            result_json: json,
            ..stored.clone()
        };
        let what = match stored.phase {
            Phase::Training => What::Training,
            _ => {
                return Err(format!(
                    "job {key}: only training rows are read from tables"
                ))
            }
        };
        let a =
            tables::table(what, std::slice::from_ref(stored), false).map_err(|e| e.to_string())?;
        let b = tables::table(what, &[fresh], false).map_err(|e| e.to_string())?;
        if a.rows != b.rows {
            let col = a
                .header
                .iter()
                .zip(a.rows[0].iter().zip(&b.rows[0]))
                .find(|(_, (x, y))| x != y);
            return Err(match col {
                Some((h, (x, y))) => format!("job {key}: {h} stored {x}, recomputed {y}"),
                None => format!("job {key}: its row differs"),
            });
        }
        return Ok(());
    }
    if json != stored.result_json {
        let a: Value = serde_json::from_str(&stored.result_json)
            .map_err(|e| format!("job {key}: stored result unreadable: {e}"))?;
        let b: Value = serde_json::from_str(&json).map_err(|e| e.to_string())?;
        return Err(format!(
            "job {key}: {}",
            first_difference("result", &a, &b)
                .unwrap_or_else(|| "its output's text differs".into())
        ));
    }
    if output.blob() != stored.blob {
        return Err(format!(
            "job {key}: its binary side-car (the packed overlap matrix) differs"
        ));
    }
    Ok(())
}

/// Picks, recomputes and compares; the verdict's detail, or the first disagreement.
pub async fn recompute(
    dir: &Path,
    records: Vec<ResultRecord>,
    partial: BTreeSet<String>,
    pick: Pick,
    seed: u64,
    threads: Option<usize>,
) -> anyhow::Result<String> {
    let dir = dir.to_path_buf();
    tokio::task::spawn_blocking(move || -> anyhow::Result<String> {
        let jobs = campaigns(&dir)?;
        let mut groups: BTreeMap<(Phase, &'static str), Vec<usize>> = BTreeMap::new();
        for (i, r) in records.iter().enumerate() {
            let job = jobs.get(&r.job_key).ok_or_else(|| {
                anyhow!(
                    "job {}: no campaign file in campaigns/ defines it",
                    r.job_key
                )
            })?;
            groups
                .entry((r.phase, job.def.spec.labels().method))
                .or_default()
                .push(i);
        }
        let mut draw = Draw(seed);
        for g in groups.values_mut() {
            draw.shuffle(g);
        }
        let picked: Vec<usize> = match pick {
            Pick::All => groups.values().flatten().copied().collect(),
            Pick::PerGroup(n) => groups
                .values()
                .flat_map(|g| g.iter().take(n).copied())
                .collect(),
            Pick::Total(n) => {
                // Round robin over the groups in a random order.
                let mut order: Vec<&Vec<usize>> = groups.values().collect();
                draw.shuffle(&mut order);
                let mut out = Vec::new();
                let mut round = 0;
                while out.len() < n && order.iter().any(|g| g.len() > round) {
                    for g in &order {
                        if out.len() < n {
                            if let Some(&i) = g.get(round) {
                                out.push(i);
                            }
                        }
                    }
                    round += 1;
                }
                out
            }
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.unwrap_or(0))
            .build()?;
        let t0 = std::time::Instant::now();
        let outcomes: Vec<Result<(), String>> = pool.install(|| {
            picked
                .par_iter()
                .map(|&i| {
                    let r = &records[i];
                    check(&jobs[&r.job_key], r, partial.contains(&r.job_key))
                })
                .collect()
        });
        if let Some(Err(e)) = outcomes.into_iter().find(Result::is_err) {
            bail!(e);
        }
        let mut per: BTreeMap<String, usize> = BTreeMap::new();
        for &i in &picked {
            let r = &records[i];
            *per.entry(format!(
                "{} {}",
                r.phase,
                jobs[&r.job_key].def.spec.labels().method
            ))
            .or_default() += 1;
        }
        let spread: Vec<String> = per.iter().map(|(g, n)| format!("{g}: {n}")).collect();
        Ok(format!(
            "{} of {} jobs recomputed in {:.1} s ({}), each identical to its stored result",
            picked.len(),
            records.len(),
            t0.elapsed().as_secs_f64(),
            spread.join(", ")
        ))
    })
    .await?
}
