//! `coordctl why JOB --db DB --against OTHER`: why a job's result would or would not be
//! reused from another database — it names the job there with the same content key, or
//! the first field by which the job differs from the nearest job there (the one of its
//! kind that differs in fewest fields), comparing what a content key is made of.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{anyhow, Context};
use clap::Args;
use goodbody_coordinator::store::{JobContent, Reader};
use serde::Serialize;
use serde_json::Value;

use crate::output::Output;

/// Arguments of `coordctl why`.
#[derive(Debug, Args)]
pub struct WhyArgs {
    /// The job: its id or its key (`campaign:identity`).
    pub job: String,
    /// The job's database.
    #[arg(long)]
    pub db: PathBuf,
    /// The database it would be reused from.
    #[arg(long)]
    pub against: PathBuf,
}

/// What `coordctl why` prints.
#[derive(Debug, Serialize)]
pub struct Why {
    /// The job's key.
    pub job: String,
    /// Its content key.
    pub content_key: String,
    /// The job of the other database with the same content key, if any.
    pub matches: Option<String>,
    /// Otherwise the nearest job there, of the same kind.
    pub nearest: Option<String>,
    /// The first field (path) by which it differs, with both values.
    pub differs: Option<Difference>,
}

/// A field by which two jobs differ.
#[derive(Debug, Serialize)]
pub struct Difference {
    /// Its path in the content (`spec.params.dt`, `seed`, `identity`, `science_version`).
    pub field: String,
    /// This job's value.
    pub here: Value,
    /// The nearest job's value.
    pub there: Value,
}

/// A job's content as flat fields.
fn fields(j: &JobContent) -> BTreeMap<String, Value> {
    fn walk(prefix: &str, v: &Value, out: &mut BTreeMap<String, Value>) {
        match v {
            Value::Object(m) => m
                .iter()
                .for_each(|(k, v)| walk(&format!("{prefix}.{k}"), v, out)),
            Value::Array(a) => a
                .iter()
                .enumerate()
                .for_each(|(i, v)| walk(&format!("{prefix}[{i}]"), v, out)),
            _ => {
                out.insert(prefix.to_string(), v.clone());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(
        "spec",
        &serde_json::to_value(&j.spec).unwrap_or(Value::Null),
        &mut out,
    );
    out.insert(
        "science_version".into(),
        Value::from(j.spec.science_version()),
    );
    if j.spec.draws_random_numbers() {
        out.insert("seed".into(), Value::from(j.seed));
        out.insert("identity".into(), Value::from(j.identity.clone()));
    }
    out
}

fn differences(a: &BTreeMap<String, Value>, b: &BTreeMap<String, Value>) -> Vec<Difference> {
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| Difference {
            field: k.clone(),
            here: a.get(k).cloned().unwrap_or(Value::Null),
            there: b.get(k).cloned().unwrap_or(Value::Null),
        })
        .collect()
}

/// Runs `coordctl why`.
pub async fn run(args: &WhyArgs, out: &mut Output<'_>) -> anyhow::Result<()> {
    let open = |p: &PathBuf, flag: &str| {
        let p = p.clone();
        let flag = flag.to_string();
        async move {
            Reader::open_offline(&p)
                .await
                .map_err(|e| anyhow!("--{flag} {}: {e}", p.display()))
        }
    };
    let here = open(&args.db, "db").await?;
    let jobs = here.job_contents(false).await?;
    here.close().await;
    let job = jobs
        .iter()
        .find(|j| j.key == args.job || j.id.to_string() == args.job)
        .with_context(|| format!("{} holds no job {}", args.db.display(), args.job))?;
    let there = open(&args.against, "against").await?;
    let others = there.job_contents(false).await?;
    there.close().await;
    let mut why = Why {
        job: job.key.clone(),
        content_key: job.content_key.clone(),
        matches: others
            .iter()
            .find(|o| o.content_key == job.content_key)
            .map(|o| o.key.clone()),
        nearest: None,
        differs: None,
    };
    if why.matches.is_none() {
        let mine = fields(job);
        let nearest = others
            .iter()
            .filter(|o| o.spec.kind() == job.spec.kind())
            .map(|o| (differences(&mine, &fields(o)), o))
            .min_by_key(|(d, _)| d.len());
        if let Some((d, o)) = nearest {
            why.nearest = Some(o.key.clone());
            why.differs = d.into_iter().next();
        }
    }
    out.print(&why, |w, y| match (&y.matches, &y.nearest, &y.differs) {
        (Some(m), _, _) => writeln!(
            w,
            "{} matches {m} (content key {}): its result would be reused",
            y.job, y.content_key
        ),
        (None, Some(n), Some(d)) => writeln!(
            w,
            "{} differs from the nearest job {n} first in {}: {} here, {} there",
            y.job, d.field, d.here, d.there
        ),
        _ => writeln!(w, "{}: the other database holds no job of its kind", y.job),
    })
}
