//! A results folder as a Workflow Run RO-Crate (researchobject.org's Workflow Run Crate
//! 0.5 profile on RO-Crate 1.1): `ro-crate-metadata.json` describes the campaign file as
//! the workflow, the run (its start and end from the report's provenance, its seed as
//! the input, its tables and report as the outputs), every file with its SHA-256 and
//! size, and goodbody as the software that orchestrated it. `coordctl manifest` writes
//! it before the `MANIFEST`, which then lists it too.

use std::path::Path;

use anyhow::{anyhow, Context};
use goodbody_coordinator::digest::sha256_hex;
use serde_json::{json, Value};

/// The crate's metadata file name.
pub const NAME: &str = "ro-crate-metadata.json";

fn encoding(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("json") => "application/json",
        Some("md") => "text/markdown",
        Some("png") => "image/png",
        Some("svg") => "image/svg+xml",
        Some("toml") => "application/toml",
        Some("parquet") => "application/vnd.apache.parquet",
        Some("xz") => "application/x-xz",
        _ => "application/octet-stream",
    }
}

fn id(v: &str) -> Value {
    json!({ "@id": v })
}

/// Writes `dir/ro-crate-metadata.json` for the folder's files, its campaign files and
/// its `report.json`.
pub fn write(dir: &Path) -> anyhow::Result<()> {
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("report.json")).context("reading report.json")?,
    )
    .context("report.json")?;
    let prov = report.get("provenance").ok_or_else(|| {
        anyhow!("report.json records no provenance: write it again with coordctl report")
    })?;
    let files: Vec<String> = crate::manifest::files(dir)?
        .into_iter()
        .filter(|f| f != NAME)
        .collect();
    let campaigns: Vec<&String> = files
        .iter()
        .filter(|f| f.starts_with("campaigns/") && f.ends_with(".toml"))
        .collect();
    let workflow = campaigns
        .first()
        .ok_or_else(|| {
            anyhow!(
                "{} has no campaigns/*.toml: the crate's workflow is its campaign file",
                dir.display()
            )
        })?
        .to_string();
    let sources = prov["sources"].as_array().cloned().unwrap_or_default();
    let times = |key: &str| {
        sources
            .iter()
            .filter_map(|s| s[key].as_str().map(str::to_string))
            .collect::<Vec<_>>()
    };
    let start = times("first_result").into_iter().min();
    let end = times("last_result").into_iter().max();
    let seeds: Vec<u64> = sources
        .iter()
        .flat_map(|s| s["campaigns"].as_array().cloned().unwrap_or_default())
        .filter_map(|c| c["seed"].as_u64())
        .collect();
    // The campaign's seed, from the campaign file itself where no source kept it.
    let seed = seeds.first().copied().or_else(|| {
        let text = std::fs::read_to_string(dir.join(&workflow)).ok()?;
        goodbody_common::campaign::parse(&text, &workflow)
            .ok()
            .map(|c| c.seed)
    });
    let build = &prov["written"]["build"];
    let outputs: Vec<&String> = files
        .iter()
        .filter(|f| f.starts_with("data/") || f.starts_with("figures/") || f.starts_with("report."))
        .collect();
    let mut graph = vec![
        json!({
            "@id": NAME,
            "@type": "CreativeWork",
            "conformsTo": id("https://w3id.org/ro/crate/1.1"),
            "about": id("./"),
        }),
        json!({
            "@id": "./",
            "@type": "Dataset",
            "name": format!("goodbody results: {}", dir.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned())),
            "description": "A campaign of goodbody run to completion: its campaign file, every job's result (data/), the report computed from them (report.md, report.json, figures/), and a MANIFEST of SHA-256 digests; `coordctl verify` checks it.",
            "datePublished": prov["written"]["date"],
            "license": [id("https://spdx.org/licenses/MIT"), id("https://spdx.org/licenses/Apache-2.0")],
            "conformsTo": [
                id("https://w3id.org/ro/wfrun/process/0.5"),
                id("https://w3id.org/ro/wfrun/workflow/0.5"),
                id("https://w3id.org/workflowhub/workflow-ro-crate/1.0"),
            ],
            "mainEntity": id(&workflow),
            "hasPart": files.iter().map(|f| id(f)).collect::<Vec<_>>(),
            "mentions": [id("#run"), id("#orchestration")],
        }),
        json!({ "@id": "https://w3id.org/ro/wfrun/process/0.5", "@type": "CreativeWork", "name": "Process Run Crate", "version": "0.5" }),
        json!({ "@id": "https://w3id.org/ro/wfrun/workflow/0.5", "@type": "CreativeWork", "name": "Workflow Run Crate", "version": "0.5" }),
        json!({ "@id": "https://w3id.org/workflowhub/workflow-ro-crate/1.0", "@type": "CreativeWork", "name": "Workflow RO-Crate", "version": "1.0" }),
        json!({ "@id": "https://spdx.org/licenses/MIT", "@type": "CreativeWork", "name": "MIT License" }),
        json!({ "@id": "https://spdx.org/licenses/Apache-2.0", "@type": "CreativeWork", "name": "Apache License 2.0" }),
        json!({
            "@id": "#goodbody-campaign",
            "@type": "ComputerLanguage",
            "name": "goodbody campaign file",
            "alternateName": "TOML",
            "url": id("https://toml.io/"),
        }),
        json!({
            "@id": "#goodbody",
            "@type": "SoftwareApplication",
            "name": "goodbody",
            "version": format!("{} (commit {}{})", build["version"].as_str().unwrap_or(""), build["commit"].as_str().unwrap_or(""), if build["dirty"] == true { ", with uncommitted changes" } else { "" }),
            "description": format!("built with {}; Cargo.lock SHA-256 {}; every job's kernel: the {} engine", build["rustc"].as_str().unwrap_or(""), build["cargo_lock_sha256"].as_str().unwrap_or(""), prov["engine"].as_str().unwrap_or("")),
        }),
        json!({
            "@id": "#param-seed",
            "@type": "FormalParameter",
            "additionalType": "Integer",
            "name": "seed",
            "description": "The campaign seed: every job's random stream is keyed by it and the job's identity.",
            "workExample": id("#seed"),
        }),
        json!({ "@id": "#seed", "@type": "PropertyValue", "name": "seed", "value": seed, "exampleOfWork": id("#param-seed") }),
        json!({
            "@id": "#param-results",
            "@type": "FormalParameter",
            "additionalType": "File",
            "name": "results",
            "description": "Every job's result, and the report computed from them.",
            "workExample": outputs.iter().map(|f| id(f)).collect::<Vec<_>>(),
        }),
        json!({
            "@id": "#run",
            "@type": "CreateAction",
            "name": format!("Run of {workflow}"),
            "instrument": id(&workflow),
            "object": [id("#seed")],
            "result": outputs.iter().map(|f| id(f)).collect::<Vec<_>>(),
            "startTime": start,
            "endTime": end,
        }),
        json!({
            "@id": "#orchestration",
            "@type": "OrganizeAction",
            "name": "goodbody's coordinator and workers running the campaign",
            "instrument": id("#goodbody"),
            "result": id("#run"),
        }),
    ];
    for f in &files {
        let path = dir.join(f);
        let mut e = json!({
            "@id": f,
            "@type": "File",
            "encodingFormat": encoding(f),
        });
        if f != crate::manifest::NAME {
            let bytes =
                std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            e["contentSize"] = json!(bytes.len().to_string());
            e["sha256"] = json!(sha256_hex(&bytes));
        }
        if f == &workflow {
            e["@type"] = json!(["File", "SoftwareSourceCode", "ComputationalWorkflow"]);
            e["name"] = json!(f);
            e["programmingLanguage"] = id("#goodbody-campaign");
            e["input"] = json!([id("#param-seed")]);
            e["output"] = json!([id("#param-results")]);
        }
        if outputs.contains(&f) {
            e["exampleOfWork"] = id("#param-results");
        }
        graph.push(e);
    }
    let doc = json!({
        "@context": "https://w3id.org/ro/crate/1.1/context",
        "@graph": graph,
    });
    let out = dir.join(NAME);
    std::fs::write(&out, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("writing {}", out.display()))
}
