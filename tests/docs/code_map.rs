//! ARCHITECTURE.md's code map against the tree: every source file of every crate is
//! named in its crate's section, every file the document names exists, and the list of
//! dependency arrows is the one the `Cargo.toml` files declare. A new file, a renamed
//! one or a new dependency fails here until the document says so.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the repository")
        .to_path_buf()
}

/// The document without its fenced blocks, and the fenced blocks.
fn split_fences(doc: &str) -> (String, Vec<String>) {
    let (mut prose, mut blocks, mut block) = (String::new(), Vec::new(), None::<String>);
    for line in doc.lines() {
        if line.trim_start().starts_with("```") {
            match block.take() {
                Some(b) => blocks.push(b),
                None => block = Some(String::new()),
            }
        } else if let Some(b) = block.as_mut() {
            b.push_str(line);
            b.push('\n');
        } else {
            prose.push_str(line);
            prose.push('\n');
        }
    }
    (prose, blocks)
}

/// The contents of every `code span` of a text.
fn spans(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

fn is_source(path: &str) -> bool {
    path.ends_with(".rs") || path.ends_with(".proto")
}

/// Every source file under `root`, relative to it, skipping build output and `skip`.
fn sources(root: &Path, skip: &[PathBuf]) -> Vec<String> {
    fn walk(dir: &Path, root: &Path, skip: &[PathBuf], out: &mut Vec<String>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if name != "target" && !name.starts_with('.') && !skip.contains(&p) {
                    walk(&p, root, skip, out);
                }
            } else if is_source(&name) {
                out.push(p.strip_prefix(root).unwrap().to_string_lossy().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, skip, &mut out);
    out
}

/// Whether a span names a file: the file's path itself, or a unique tail of it.
fn names(file: &str, span: &str, all: &[String]) -> bool {
    let tail = |f: &str| f == span || f.ends_with(&format!("/{span}"));
    tail(file) && (file == span || all.iter().filter(|f| tail(f)).count() == 1)
}

#[test]
fn every_source_file_is_named_in_its_crates_section_and_every_named_file_exists() {
    let repo = repo();
    let doc = std::fs::read_to_string(repo.join("ARCHITECTURE.md")).unwrap();
    let (prose, _) = split_fences(&doc);
    let sections: Vec<(String, String)> = prose
        .split("\n### ")
        .skip(1)
        .filter_map(|s| {
            let (head, body) = s.split_once('\n')?;
            let root = spans(head).into_iter().find(|t| t.ends_with('/'))?;
            repo.join(&root)
                .join("Cargo.toml")
                .exists()
                .then(|| (root, body.split("\n## ").next().unwrap().to_string()))
        })
        .collect();
    assert!(
        sections.len() >= 5,
        "the code map has a section per crate: found {:?}",
        sections.iter().map(|s| &s.0).collect::<Vec<_>>()
    );
    let roots: Vec<PathBuf> = sections
        .iter()
        .map(|(r, _)| repo.join(r.trim_end_matches('/')))
        .collect();
    let mut unnamed = Vec::new();
    for (root, body) in &sections {
        let dir = repo.join(root.trim_end_matches('/'));
        let skip: Vec<PathBuf> = roots.iter().filter(|r| **r != dir).cloned().collect();
        let files = sources(&dir, &skip);
        let named = spans(body);
        for f in &files {
            // Within a crate, `src/` is where sources live: the map names them from there.
            let rel = f.strip_prefix("src/").unwrap_or(f);
            let all: Vec<String> = files
                .iter()
                .map(|f| f.strip_prefix("src/").unwrap_or(f).to_string())
                .collect();
            if !named.iter().any(|s| names(rel, s, &all)) {
                unnamed.push(format!("{root}{f}"));
            }
        }
    }
    assert!(unnamed.is_empty(), "ARCHITECTURE.md's code map does not name these files (a bare name must be unique in its crate): {unnamed:#?}");

    let everything = sources(&repo, &[]);
    let missing: BTreeSet<String> = spans(&prose)
        .into_iter()
        .filter(|s| {
            is_source(s)
                && !s.contains(' ')
                && !everything
                    .iter()
                    .any(|f| f == s || f.ends_with(&format!("/{s}")))
        })
        .collect();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names files that do not exist: {missing:?}"
    );
}

/// The workspace dependencies of one `Cargo.toml`: (normal, dev).
fn workspace_deps(manifest: &Path) -> (BTreeSet<String>, BTreeSet<String>) {
    let text = std::fs::read_to_string(manifest).unwrap();
    let (mut deps, mut dev, mut section) = (BTreeSet::new(), BTreeSet::new(), String::new());
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line.to_string();
        } else if let Some(rest) = line.strip_prefix("goodbody-") {
            let name = rest.split(['.', ' ', '=']).next().unwrap().to_string();
            match section.as_str() {
                "[dependencies]" => deps.insert(name),
                "[dev-dependencies]" => dev.insert(name),
                other => panic!(
                    "{}: a workspace crate in {other}, which this test does not read",
                    manifest.display()
                ),
            };
        }
    }
    (deps, dev)
}

#[test]
fn the_dependency_list_is_the_one_the_manifests_declare() {
    let repo = repo();
    let doc = std::fs::read_to_string(repo.join("ARCHITECTURE.md")).unwrap();
    let (prose, blocks) = split_fences(&doc);
    let manifests: BTreeMap<&str, &str> = [
        ("python", "python"),
        ("coordctl", "coordinator/coordctl"),
        ("report", "coordinator/report"),
        ("coordinator", "coordinator"),
        ("worker", "worker"),
        ("process", "proto/process"),
        ("proto", "proto"),
        ("common", "common"),
        ("tests", "tests"),
        ("test-support", "tests/support"),
    ]
    .into_iter()
    .collect();
    let list = blocks
        .iter()
        .find(|b| {
            b.lines()
                .any(|l| l.starts_with("coordctl ") && l.contains('→'))
        })
        .expect("the dependency list");
    let mut documented = BTreeMap::new();
    for line in list.lines().filter(|l| !l.trim().is_empty()) {
        let (from, to) = line
            .split_once('→')
            .unwrap_or_else(|| panic!("not an arrow line: {line}"));
        let to: BTreeSet<String> = to
            .split(',')
            .map(|t| t.trim().to_string())
            .filter(|t| !t.is_empty())
            .collect();
        documented.insert(from.trim().to_string(), to);
    }
    let mut declared = BTreeMap::new();
    let mut dev_declared = BTreeSet::new();
    for (name, dir) in &manifests {
        let (deps, dev) = workspace_deps(&repo.join(dir).join("Cargo.toml"));
        declared.insert(name.to_string(), deps);
        dev_declared.extend(dev.into_iter().map(|d| (name.to_string(), d)));
    }
    assert_eq!(
        documented, declared,
        "ARCHITECTURE.md's dependency list against the manifests"
    );

    let line = prose
        .lines()
        .find(|l| l.starts_with("Dev-dependencies:"))
        .expect("the dev-dependencies line");
    let (from, to) = line.split_once('→').unwrap();
    let to = spans(to).into_iter().next().unwrap();
    let documented_dev: BTreeSet<(String, String)> =
        spans(from).into_iter().map(|f| (f, to.clone())).collect();
    assert_eq!(
        documented_dev, dev_declared,
        "ARCHITECTURE.md's dev-dependencies against the manifests"
    );
}

/// The house's two SQL rules, checked on the sources: only the store module writes SQL
/// (no other non-test source names sqlx's queries), and no query reads a spec's JSON —
/// what jobs are counted under is common's (`JobSpec::labels`), kept as columns.
#[test]
fn only_the_store_writes_sql_and_no_query_reads_a_specs_json() {
    let root = repo();
    let skip: Vec<PathBuf> = [
        "tests",
        "coordinator/tests",
        "coordinator/coordctl/tests",
        "common/tests",
        "worker/tests",
    ]
    .iter()
    .map(|d| root.join(d))
    .collect();
    let files = sources(&root, &skip);
    assert!(files
        .iter()
        .any(|f| f.starts_with("coordinator/src/store/")));
    for f in &files {
        let text = std::fs::read_to_string(root.join(f)).unwrap();
        if !f.starts_with("coordinator/src/store/") {
            for call in ["sqlx::query", "sqlx::raw_sql", "query_scalar(", "query_as("] {
                assert!(
                    !text.contains(call),
                    "{f} runs SQL ({call}) outside the store"
                );
            }
        }
        assert!(
            !text.contains("json_extract"),
            "{f} reads a JSON column in SQL; keep what a query needs as a column"
        );
    }
}

/// A crate's modules by path (`store::leases`), each with its file.
fn modules(src: &Path) -> BTreeMap<String, PathBuf> {
    let mut out = BTreeMap::new();
    for file in sources(src, &[]) {
        let Some(stem) = file.strip_suffix(".rs") else {
            continue;
        };
        let mut parts: Vec<&str> = stem.split('/').collect();
        if parts.last() == Some(&"mod") {
            parts.pop();
        }
        if parts.is_empty() || ["lib", "main", "bin"].contains(&parts[0]) {
            continue;
        }
        out.insert(parts.join("::"), src.join(&file));
    }
    out
}

/// The paths a module's code names (`crate::a::b`, `super::c`, and each item of a
/// `use super::{…}` group), comments and its `tests` module left out.
fn named_paths(text: &str) -> Vec<(bool, String)> {
    let code: String = text
        .split("#[cfg(test)]\nmod tests {")
        .next()
        .unwrap_or("")
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = Vec::new();
    for (prefix, from_crate) in [("crate::", true), ("super::", false)] {
        for (i, _) in code.match_indices(prefix) {
            let before = code[..i].chars().last();
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let rest = &code[i + prefix.len()..];
            if let Some(group) = rest.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                for item in group[..end].split(',') {
                    let item = item.trim();
                    if !item.is_empty() {
                        out.push((from_crate, item.to_string()));
                    }
                }
                continue;
            }
            let path: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            out.push((from_crate, path.trim_end_matches(':').to_string()));
        }
    }
    out
}

/// The import graph of a crate's modules: an edge for every module another's code names
/// (the longest module path a named path starts with), leaving out a module's own
/// ancestors and descendants (`mod` declarations and `super::` to a parent).
fn import_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules(src);
    let resolve = |path: &str| {
        let parts: Vec<&str> = path.split("::").collect();
        (1..=parts.len())
            .rev()
            .map(|n| parts[..n].join("::"))
            .find(|k| mods.contains_key(k))
    };
    let related = |a: &str, b: &str| {
        a == b || a.starts_with(&format!("{b}::")) || b.starts_with(&format!("{a}::"))
    };
    let mut graph = BTreeMap::new();
    for (name, file) in &mods {
        let text = std::fs::read_to_string(file).unwrap();
        let parent = name.rsplit_once("::").map_or("", |(p, _)| p);
        let mut edges = BTreeSet::new();
        for (from_crate, path) in named_paths(&text) {
            let full = if from_crate || parent.is_empty() {
                path
            } else {
                format!("{parent}::{path}")
            };
            if let Some(target) = resolve(&full) {
                if !related(name, &target) {
                    edges.insert(target);
                }
            }
        }
        graph.insert(name.clone(), edges);
    }
    graph
}

/// The imports of the crate at `src` that lie on a circle: `(a, b)` where `a` names `b`
/// and `b` reaches back to `a`.
fn circles(src: &Path) -> Vec<(String, String)> {
    let graph = import_graph(src);
    let reaches = |from: &str, to: &str| {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.to_string()];
        while let Some(m) = stack.pop() {
            for next in graph.get(&m).into_iter().flatten() {
                if next == to {
                    return true;
                }
                if seen.insert(next.clone()) {
                    stack.push(next.clone());
                }
            }
        }
        false
    };
    graph
        .iter()
        .flat_map(|(a, to)| to.iter().map(move |b| (a.clone(), b.clone())))
        .filter(|(a, b)| reaches(b, a))
        .collect()
}

/// No crate has an import circle between its modules (checked here by the tree's own
/// graph of `crate::`/`super::` paths; `cargo modules` is not installed on these
/// machines): each layer of a crate stands on the ones below it. The check itself finds
/// a circle through three modules, one of them named in a `use super::{…}` group.
#[test]
fn no_crate_has_an_import_circle_between_its_modules() {
    let scratch = std::env::temp_dir().join(format!("code-map-circle-{}", std::process::id()));
    std::fs::create_dir_all(scratch.join("c")).unwrap();
    std::fs::write(scratch.join("a.rs"), "use crate::c::d::Thing;\n").unwrap();
    std::fs::write(scratch.join("b.rs"), "// use crate::a;\nfn f() {}\n").unwrap();
    std::fs::write(scratch.join("c/mod.rs"), "pub mod d;\npub mod e;\n").unwrap();
    std::fs::write(scratch.join("c/d.rs"), "use super::{e, X};\n").unwrap();
    std::fs::write(scratch.join("c/e.rs"), "fn g() { crate::a::h() }\n").unwrap();
    let found = circles(&scratch);
    std::fs::remove_dir_all(&scratch).unwrap();
    assert_eq!(
        found,
        [("a", "c::d"), ("c::d", "c::e"), ("c::e", "a")]
            .map(|(x, y)| (x.to_string(), y.to_string()))
    );
    let root = repo();
    for src in [
        "common/src",
        "proto/src",
        "proto/process/src",
        "coordinator/src",
        "coordinator/coordctl/src",
        "coordinator/report/src",
        "worker/src",
        "python/src",
    ] {
        assert!(
            import_graph(&root.join(src)).len() > 2,
            "{src}: found its modules"
        );
        let found = circles(&root.join(src));
        assert!(found.is_empty(), "{src}: import circles between {found:?}");
    }
}

/// The coordinator executable's package links neither the worker nor plotting nor
/// progress bars (issue 31): its dependency tree as `cargo tree` resolves it, default
/// features on, the binary's included.
#[test]
fn the_coordinator_package_links_neither_the_worker_nor_plotting() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .current_dir(repo())
        .args([
            "tree",
            "--offline",
            "-p",
            "goodbody-coordinator",
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8(out.stdout).unwrap();
    let packages: BTreeSet<&str> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(
        packages.contains("goodbody-coordinator") && packages.contains("goodbody-common"),
        "the tree was read: {packages:?}"
    );
    for banned in [
        "goodbody-worker",
        "goodbody-coordctl",
        "plotters",
        "indicatif",
        "parquet",
        "image",
    ] {
        assert!(
            !packages.contains(banned),
            "the coordinator's package depends on {banned}"
        );
    }
}
