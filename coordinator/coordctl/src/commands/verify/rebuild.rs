//! The report written again from the folder's own sources and compared with the
//! committed one, and every other table in the folder compared with the same table made
//! from those sources.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use clap::ValueEnum;
use goodbody_coordinator::records::ResultRecord;
use serde_json::Value;

use crate::gather;
use crate::source::Source;
use goodbody_report::tables::{self, What};
use goodbody_report::{self as report, MergedTable};

/// What the rebuild found.
pub struct Rebuilt {
    /// What was compared (the report matched).
    pub report: String,
    /// The other tables' verdict.
    pub tables: anyhow::Result<String>,
    /// Every result the sources hold, merged as the report merged them.
    pub records: Vec<ResultRecord>,
    /// Keys of the jobs whose stored form is a training table's row, not their whole
    /// output (a recomputation is compared on those columns).
    pub partial: BTreeSet<String>,
}

/// The one file below `dir` named `name`.
fn find(files: &[String], dir: &Path, name: &str) -> anyhow::Result<PathBuf> {
    let hits: Vec<&String> = files
        .iter()
        .filter(|f| f.rsplit('/').next() == Some(name))
        .collect();
    match hits.as_slice() {
        [one] => Ok(dir.join(one)),
        [] => bail!("report.json names the source {name}, which is not in the folder"),
        _ => bail!(
            "report.json names the source {name}, found {} times in the folder",
            hits.len()
        ),
    }
}

/// The first place two JSON documents differ, as `path: committed A, rebuilt B`; the
/// number of values compared otherwise.
fn compare(path: &str, a: &Value, b: &Value, n: &mut usize) -> Result<(), String> {
    let short = |v: &Value| {
        let s = v.to_string();
        if s.len() > 80 {
            format!(
                "{}…",
                &s[..s.char_indices().nth(80).map_or(s.len(), |(i, _)| i)]
            )
        } else {
            s
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                let p = format!("{path}.{k}");
                match y.get(k) {
                    Some(vb) => compare(&p, va, vb, n)?,
                    None => {
                        return Err(format!(
                            "{p}: committed {}, missing from the rebuild",
                            short(va)
                        ))
                    }
                }
            }
            if let Some(k) = y.keys().find(|k| !x.contains_key(*k)) {
                return Err(format!("{path}.{k}: missing from the committed report"));
            }
            Ok(())
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Err(format!(
                    "{path}: committed {} entries, rebuilt {}",
                    x.len(),
                    y.len()
                ));
            }
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                compare(&format!("{path}[{i}]"), va, vb, n)?;
            }
            Ok(())
        }
        _ if a == b => {
            *n += 1;
            Ok(())
        }
        _ => Err(format!(
            "{path}: committed {}, rebuilt {}",
            short(a),
            short(b)
        )),
    }
}

/// Reads `dir/report.json`, its sources, and writes the report again beside a
/// temporary folder to compare.
pub async fn rebuild(dir: &Path) -> anyhow::Result<Rebuilt> {
    let committed_path = dir.join("report.json");
    let text = std::fs::read_to_string(&committed_path)
        .with_context(|| format!("reading {}", committed_path.display()))?;
    let committed: Value = serde_json::from_str(&text)
        .map_err(|e| anyhow!("report.json line {}, column {}: {e}", e.line(), e.column()))?;
    let sources = committed
        .pointer("/provenance/sources")
        .and_then(Value::as_array)
        .ok_or_else(|| anyhow!("report.json names no sources (provenance.sources): it cannot be rebuilt; write it again with coordctl report"))?;
    let files = crate::manifest::files(dir)?;
    let mut tables = Vec::new();
    let mut databases = Vec::new();
    let mut partial = BTreeSet::new();
    let mut source_files = BTreeSet::new();
    for s in sources {
        let name = s["source"].as_str().unwrap_or_default();
        let path = find(&files, dir, name)?;
        source_files.insert(path.clone());
        match s["kind"].as_str() {
            Some("table") => {
                let table = tables::read::from_parquet(&path)?;
                let archive = table.header.iter().any(|h| h == "payload");
                let (records, status) = tables::read::records(&table)
                    .map_err(|e| anyhow!("{name}: {e:#}"))?;
                if !archive {
                    partial.extend(records.iter().map(|r| r.job_key.clone()));
                }
                tables.push(MergedTable {
                    name: name.to_string(),
                    records,
                    status,
                });
            }
            Some("database") => databases.push(Source::read_only(&path).await?),
            other => bail!(
                "report.json's source {name} is a {}: only a report of tables or database files can be rebuilt",
                other.unwrap_or("source of no kind")
            ),
        }
    }
    let tables_read = tables.len();
    let gathered = gather::gather(&mut databases, tables).await?;
    let records = gathered.records.clone();
    let scratch = tempdir()?;
    let result = async {
        report::write_gathered(gathered, tables_read, &scratch).await?;
        let report = compare_report(dir, &scratch, &committed)?;
        Ok::<_, anyhow::Error>(report)
    }
    .await;
    let _ = std::fs::remove_dir_all(&scratch);
    let report = result?;
    let others: Vec<PathBuf> = files
        .iter()
        .map(|f| dir.join(f))
        .filter(|p| p.extension().is_some_and(|e| e == "parquet") && !source_files.contains(p))
        .collect();
    let tables = compare_tables(dir, &others, &records);
    Ok(Rebuilt {
        report,
        tables,
        records,
        partial,
    })
}

/// A fresh folder under the system's temporary directory.
fn tempdir() -> anyhow::Result<PathBuf> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let p = std::env::temp_dir().join(format!("goodbody-verify-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&p).with_context(|| format!("creating {}", p.display()))?;
    Ok(p)
}

fn compare_report(dir: &Path, rebuilt: &Path, committed: &Value) -> anyhow::Result<String> {
    let mut fresh: Value =
        serde_json::from_str(&std::fs::read_to_string(rebuilt.join("report.json"))?)?;
    let mut committed = committed.clone();
    // The writer and the date are the two things a rebuild cannot repeat.
    for v in [&mut fresh, &mut committed] {
        if let Some(p) = v.get_mut("provenance").and_then(Value::as_object_mut) {
            p.remove("written");
        }
    }
    let mut numbers = 0;
    compare("report.json", &committed, &fresh, &mut numbers).map_err(|e| anyhow!(e))?;
    let md = std::fs::read_to_string(dir.join("report.md")).context("reading report.md")?;
    let fresh_md = std::fs::read_to_string(rebuilt.join("report.md"))?;
    let keep = |text: &str| -> Vec<String> {
        text.lines()
            .filter(|l| !l.starts_with(report::markdown::WRITTEN_BY))
            .map(str::to_string)
            .collect()
    };
    let (a, b) = (keep(&md), keep(&fresh_md));
    if let Some(i) = (0..a.len().max(b.len())).find(|&i| a.get(i) != b.get(i)) {
        bail!(
            "report.md: line {} is {:?}, rebuilt {:?}",
            i + 1,
            a.get(i).map_or("(the end)", String::as_str),
            b.get(i).map_or("(the end)", String::as_str)
        );
    }
    let figure_names = |d: &Path| -> anyhow::Result<Vec<String>> {
        Ok(if d.is_dir() {
            crate::manifest::files(d)?
        } else {
            Vec::new()
        })
    };
    let (have, want) = (
        figure_names(&dir.join("figures"))?,
        figure_names(&rebuilt.join("figures"))?,
    );
    if let Some(extra) = have.iter().find(|f| !want.contains(f)) {
        bail!("figures/{extra}: not a figure of this report");
    }
    if let Some(missing) = want.iter().find(|f| !have.contains(f)) {
        bail!("figures/{missing}: missing");
    }
    for f in &want {
        if std::fs::read(dir.join("figures").join(f))?
            != std::fs::read(rebuilt.join("figures").join(f))?
        {
            bail!("figures/{f}: differs from the figure its results draw");
        }
    }
    Ok(format!(
        "report.json ({numbers} values), report.md and {} figures equal the ones its sources give",
        want.len()
    ))
}

/// Which table a file holds, by its columns (with or without provenance).
fn kind_of(header: &[String]) -> Option<(What, bool)> {
    What::value_variants().iter().copied().find_map(|w| {
        [true, false].into_iter().find_map(|prov| {
            let t = tables::table(w, &[], prov).ok()?;
            (t.header == header).then_some((w, prov))
        })
    })
}

/// Each row's cells as one string, to compare rows as a multiset.
fn keyed(rows: &[Vec<Value>]) -> Vec<String> {
    let mut k: Vec<String> = rows
        .iter()
        .map(|r| Value::Array(r.clone()).to_string())
        .collect();
    k.sort();
    k
}

fn compare_tables(
    dir: &Path,
    files: &[PathBuf],
    records: &[ResultRecord],
) -> anyhow::Result<String> {
    for path in files {
        let name = path.strip_prefix(dir).unwrap_or(path).display().to_string();
        let table = tables::read::from_parquet(path)?;
        let (what, prov) = kind_of(&table.header)
            .ok_or_else(|| anyhow!("{name}: its columns are no table coordctl export writes"))?;
        let fresh = tables::table(what, records, prov)?;
        if table.rows.len() != fresh.rows.len() {
            bail!(
                "{name}: {} rows, its results give {}",
                table.rows.len(),
                fresh.rows.len()
            );
        }
        let (have, want) = (keyed(&table.rows), keyed(&fresh.rows));
        if let Some(i) = table.rows.iter().position(|r| {
            want.binary_search(&Value::Array(r.clone()).to_string())
                .is_err()
        }) {
            let row: Vec<String> = table
                .header
                .iter()
                .zip(&table.rows[i])
                .take(6)
                .map(|(h, v)| format!("{h}={v}"))
                .collect();
            bail!(
                "{name}: row {} ({}, …) is not what its results give",
                i + 1,
                row.join(", ")
            );
        }
        if have != want {
            bail!("{name}: its rows repeat some of what its results give and leave out others");
        }
    }
    Ok(format!(
        "{} more tables equal the ones their results give, row for row",
        files.len()
    ))
}
