//! The documents cannot drift from the binaries: every command line in the shell blocks
//! of README.md and deploy/slurm/README.md is run, in order, with the environment those
//! documents export, against real processes.
//!
//! Each document runs in its own scratch folder (with `campaigns/` and `deploy/` linked
//! in, `HOME` pointing there, the workspace's binaries first on `PATH`). Only what cannot
//! run on one machine is rewritten, and the rewrites are listed in [`rewrite`]: host names
//! and fixed ports become a free loopback port (and `hostname` says `localhost`; the
//! dashboards' ports become port 0),
//! `/local/` becomes the scratch folder, `cargo run --release --bin coordctl --` becomes
//! the binary it builds, and `sbatch SCRIPT` runs the script with bash (its `#SBATCH`
//! lines are comments; `tests/slurm/slurm.rs` submits it to a real SLURM). Every line must match
//! one rule of [`rule`]; a new kind of command in a document fails this test until it
//! gets one.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use goodbody_tests::*;

/// How a document's command line is checked.
#[derive(Debug, PartialEq)]
enum Rule {
    /// `export A=B ...`: evaluated by bash, the variables kept for the lines after it.
    Export,
    /// Must exit 0.
    Run,
    /// A server: started, must print `listening on ADDR`, stopped when the document ends.
    Server,
    /// Long-running (it runs until a campaign or the allocation ends): it must still be
    /// running, or have exited 0, after the given time; then it gets the signal and must
    /// exit with the given code (a clean drain or interruption), or, for `None`, be ended
    /// by that signal (a command with no Ctrl-C handler of its own).
    Briefly {
        secs: u64,
        signal: i32,
        code: Option<i32>,
    },
    /// Runs until it says `said` on its standard error (within two minutes), then gets
    /// the signal and must exit with the code: a campaign that keeps its dashboard up.
    UntilSaid {
        said: &'static str,
        signal: i32,
        code: i32,
    },
    /// Not run here, for the reason given.
    Skip(&'static str),
}

fn rule(line: &str) -> Rule {
    let words: Vec<&str> = line.split_whitespace().collect();
    match words.as_slice() {
        ["export", ..] => Rule::Export,
        ["cargo", "build", ..] => Rule::Skip("builds the workspace, whose binaries this test runs"),
        ["cargo", "test", ..] => Rule::Skip("the test suite this test is part of"),
        ["pip", "install", ..] => {
            Rule::Skip("builds the Python package: tests/cli/python.rs installs it in a virtualenv")
        }
        ["python", ..] => Rule::Skip(
            "the installed package: tests/cli/python.rs runs this line after pip install",
        ),
        ["coordinator", ..] => Rule::Server,
        ["bash", script, ..] if script.ends_with("coordinator.sbatch") => Rule::Server,
        // Workers drain on SIGTERM: checkpoint, release, exit 0.
        ["worker", ..] => Rule::Briefly {
            secs: 3,
            signal: libc::SIGTERM,
            code: Some(0),
        },
        ["bash", script, ..] if script.ends_with("workers.sbatch") => Rule::Briefly {
            secs: 3,
            signal: libc::SIGTERM,
            code: Some(0),
        },
        // Watches until the campaign is done; Ctrl-C ends it.
        ["coordctl", "status", rest @ ..] if rest.contains(&"--watch") => Rule::Briefly {
            secs: 2,
            signal: libc::SIGINT,
            code: None,
        },
        // The quick campaign runs to the end; the paper-scale campaigns (the sweep, the
        // reproduction's; minutes to hours) are interrupted with Ctrl-C, which `coordctl
        // run` turns into a clean stop (exit 130) that a rerun resumes.
        ["coordctl", "run", campaign, ..] if !campaign.ends_with("quick.toml") => Rule::Briefly {
            secs: 4,
            signal: libc::SIGINT,
            code: Some(130),
        },
        // With its dashboard, the quick campaign runs to the end and then keeps serving
        // until Ctrl-C, which ends it cleanly.
        ["coordctl", "run", _, rest @ ..] if rest.contains(&"--http-listen") => Rule::UntilSaid {
            said: "keeps serving",
            signal: libc::SIGINT,
            code: 0,
        },
        // Allocates until the campaign is done (here without SLURM: every sbatch fails and
        // it backs off, which must not end it); Ctrl-C stops it cleanly.
        ["coordctl", "alloc", ..] => Rule::Briefly {
            secs: 3,
            signal: libc::SIGINT,
            code: Some(130),
        },
        // Serves until Ctrl-C, then exits cleanly.
        ["coordctl", "dashboard", ..] => Rule::Briefly {
            secs: 2,
            signal: libc::SIGINT,
            code: Some(0),
        },
        // 20 designs on the scalar reference take minutes: it must be working, not refused.
        ["coordctl", "verify-kernel", ..] => Rule::Briefly {
            secs: 4,
            signal: libc::SIGINT,
            code: None,
        },
        ["coordctl" | "head", ..] => Rule::Run,
        _ => panic!(
            "no rule for the documented command line `{line}`: add one to tests/docs/docs.rs"
        ),
    }
}

/// What one machine needs instead of a cluster, applied to every line.
fn rewrite(line: &str, scratch: &Path, port: u16) -> String {
    let local = format!("{}/local/", scratch.display());
    let line = line
        .replace("cargo run --release --bin coordctl -- ", "coordctl ")
        .replace("service-node:50051", &format!("127.0.0.1:{port}"))
        .replace("0.0.0.0:50051", &format!("127.0.0.1:{port}"))
        // Dashboards: any free port.
        .replace("0.0.0.0:8080", "127.0.0.1:0")
        .replace("127.0.0.1:8081", "127.0.0.1:0")
        .replace("127.0.0.1:8080", "127.0.0.1:0")
        .replace("/local/", &local);
    match line.strip_prefix("sbatch ") {
        // The script is the last word; the options before it are SLURM's.
        Some(rest) => format!(
            "bash {}",
            rest.split_whitespace().last().unwrap_or_default()
        ),
        None => line,
    }
}

/// The command lines of a Markdown document's ```sh blocks, comments removed.
fn command_lines(markdown: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in markdown.lines() {
        let t = line.trim();
        if t.starts_with("```") {
            inside = !inside && t == "```sh";
            continue;
        }
        if !inside {
            continue;
        }
        // A comment starts at a '#' that follows whitespace (or starts the line).
        let code = match t
            .char_indices()
            .find(|&(i, c)| c == '#' && (i == 0 || t[..i].ends_with(char::is_whitespace)))
        {
            Some((i, _)) => t[..i].trim_end(),
            None => t,
        };
        if !code.is_empty() {
            out.push(code.to_string());
        }
    }
    out
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// One document's run: its scratch folder, environment and servers.
struct Session {
    scratch: Scratch,
    env: BTreeMap<String, String>,
    servers: Vec<Child>,
    port: u16,
    log: Vec<String>,
}

impl Session {
    fn new(name: &str) -> Self {
        let scratch = Scratch::new(name);
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .to_path_buf();
        for dir in ["campaigns", "deploy"] {
            std::os::unix::fs::symlink(root.join(dir), scratch.path(dir)).unwrap();
        }
        let bins: PathBuf = bin("coordctl").parent().unwrap().to_path_buf();
        // `$HOME/goodbody/target/release/worker`, as deploy/slurm/README.md exports it.
        let release = scratch.path("goodbody/target/release");
        std::fs::create_dir_all(&release).unwrap();
        std::os::unix::fs::symlink(bin("worker"), release.join("worker")).unwrap();
        // The node's name is `localhost` (coordinator.sbatch publishes http://$(hostname):PORT,
        // and a test machine's own name need not resolve).
        let shims = scratch.path("shims");
        std::fs::create_dir_all(&shims).unwrap();
        std::fs::write(shims.join("hostname"), "#!/bin/sh\necho localhost\n").unwrap();
        std::fs::set_permissions(
            shims.join("hostname"),
            std::os::unix::fs::PermissionsExt::from_mode(0o755),
        )
        .unwrap();
        let mut env = BTreeMap::new();
        env.insert(
            "PATH".into(),
            format!(
                "{}:{}:{}",
                shims.display(),
                bins.display(),
                std::env::var("PATH").unwrap_or_default()
            ),
        );
        env.insert("HOME".into(), scratch.0.display().to_string());
        env.insert("USER".into(), "goodbody".into());
        env.insert("GOODBODY_LOG".into(), "warn".into());
        let port = free_port();
        // coordinator.sbatch listens on GOODBODY_PORT (50051 by default).
        env.insert("GOODBODY_PORT".into(), port.to_string());
        Self {
            scratch,
            env,
            servers: Vec::new(),
            port,
            log: Vec::new(),
        }
    }

    fn command(&self, line: &str) -> Command {
        use std::os::unix::process::CommandExt;
        let mut c = Command::new("bash");
        c.args(["-c", &format!("exec {line}")])
            .current_dir(&self.scratch.0)
            .env_clear()
            .envs(&self.env);
        // A user's Ctrl-C reaches the command with its default action, even when this
        // test runs in the background, whose shell ignores SIGINT for everything it
        // starts (an ignored signal stays ignored across exec).
        // SAFETY: signal(2) is async-signal-safe and touches only the child's own state.
        unsafe {
            c.pre_exec(|| {
                libc::signal(libc::SIGINT, libc::SIG_DFL);
                // Its own process group, so that a server that is a script with children
                // (coordinator.sbatch waits on its coordinator) is stopped whole.
                libc::setpgid(0, 0);
                Ok(())
            });
        }
        c
    }

    fn export(&mut self, line: &str) {
        let out = self
            .command(&format!("bash -c '{line} && env -0'"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "`{line}` failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        for pair in out.stdout.split(|&b| b == 0) {
            let pair = String::from_utf8_lossy(pair);
            if let Some((k, v)) = pair.split_once('=') {
                if k.starts_with("GOODBODY_") {
                    self.env.insert(k.to_string(), v.to_string());
                }
            }
        }
    }

    fn run(&mut self, doc_line: &str) {
        let line = rewrite(doc_line, &self.scratch.0, self.port);
        let r = rule(&line);
        self.log.push(format!("{r:?}: {line}"));
        let started = std::time::Instant::now();
        self.check(doc_line, &line, r);
        eprintln!("{:>6.1} s  {line}", started.elapsed().as_secs_f64());
    }

    fn check(&mut self, doc_line: &str, line: &str, r: Rule) {
        match r {
            Rule::Export => self.export(line),
            Rule::Skip(_) => {}
            Rule::Run => {
                let out = self.command(line).output().unwrap();
                assert!(
                    out.status.success(),
                    "documented command `{doc_line}` (run as `{line}`) failed with {}:\n{}{}",
                    out.status,
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            Rule::Server => {
                let mut child = self
                    .command(line)
                    .stdout(Stdio::piped())
                    .stderr(Stdio::inherit())
                    .spawn()
                    .unwrap();
                let mut reader = BufReader::new(child.stdout.take().unwrap());
                let mut seen = Vec::new();
                loop {
                    let mut l = String::new();
                    assert!(
                        reader.read_line(&mut l).unwrap() != 0,
                        "`{line}` ended before listening: {seen:?} ({:?})",
                        child.wait()
                    );
                    if l.starts_with("listening on ") {
                        break;
                    }
                    seen.push(l);
                }
                // Keep draining its output so it never blocks on a full pipe.
                std::thread::spawn(move || for _ in reader.lines() {});
                self.servers.push(child);
            }
            Rule::UntilSaid {
                said,
                signal: sig,
                code,
            } => {
                let mut child = self
                    .command(line)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap();
                let mut err = BufReader::new(child.stderr.take().unwrap());
                let mut seen = Vec::new();
                wait_for(
                    &format!("`{line}` to say {said:?}"),
                    Duration::from_secs(120),
                    || {
                        let mut l = String::new();
                        assert!(
                            err.read_line(&mut l).unwrap_or(0) != 0,
                            "`{line}` ended before saying {said:?}: {seen:?} ({:?})",
                            child.try_wait()
                        );
                        seen.push(l.clone());
                        l.contains(said).then_some(())
                    },
                );
                assert!(
                    seen.iter()
                        .any(|l| l.contains("dashboard on http://127.0.0.1:")),
                    "`{line}` printed its dashboard's URL: {seen:?}"
                );
                std::thread::spawn(move || for _ in err.lines() {});
                signal(&child, sig);
                let s = wait_exit(&mut child, Duration::from_secs(60));
                assert_eq!(s.code(), Some(code), "`{line}` after signal {sig}: {s}");
            }
            Rule::Briefly {
                secs,
                signal: sig,
                code,
            } => {
                let mut child = self
                    .command(line)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap();
                std::thread::sleep(Duration::from_secs(secs));
                if let Some(s) = child.try_wait().unwrap() {
                    let mut err = String::new();
                    let _ = std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err);
                    assert!(
                        s.success(),
                        "documented command `{doc_line}` (run as `{line}`) failed with {s}: {err}"
                    );
                    return;
                }
                signal(&child, sig);
                let s = wait_exit(&mut child, Duration::from_secs(60));
                let mut err = String::new();
                let _ = std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err);
                use std::os::unix::process::ExitStatusExt;
                match code {
                    Some(c) => {
                        assert_eq!(s.code(), Some(c), "`{line}` after signal {sig}: {s}\n{err}");
                    }
                    None => assert_eq!(
                        s.signal(),
                        Some(sig),
                        "`{line}` after signal {sig}: {s}\n{err}"
                    ),
                }
            }
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        for c in &mut self.servers {
            // SAFETY: kill(2) on the process group the child leads (set in `command`).
            unsafe {
                libc::kill(-(c.id() as i32), libc::SIGKILL);
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn run_document(relative: &str, name: &str) -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let text = std::fs::read_to_string(root.join(relative)).unwrap();
    let lines = command_lines(&text);
    assert!(lines.len() >= 5, "{relative} shows commands");
    let mut s = Session::new(name);
    for l in &lines {
        s.run(l);
    }
    std::mem::take(&mut s.log)
}

#[test]
fn every_command_line_of_the_readme_runs() {
    let log = run_document("README.md", "docs-readme");
    // The quick campaign, the offline `--db` status with GOODBODY_COORDINATOR exported, and
    // the cluster walk-through all ran.
    for want in [
        "Run: coordctl run campaigns/quick.toml",
        "status --db",
        "Server: coordinator --db",
        "Export: export GOODBODY_COORDINATOR",
    ] {
        assert!(
            log.iter().any(|l| l.contains(want)),
            "{want} missing from {log:#?}"
        );
    }
    // Only the test command itself and the Python package's two lines (which
    // tests/cli/python.rs runs in a virtualenv) are skipped.
    let skipped: Vec<&String> = log.iter().filter(|l| l.starts_with("Skip")).collect();
    assert_eq!(
        skipped.len(),
        3,
        "only the test command and the Python lines are skipped: {skipped:?}"
    );
    assert!(
        skipped.iter().any(|l| l.contains("pip install ./python")),
        "{skipped:?}"
    );
}

#[test]
fn every_command_line_of_the_slurm_guide_runs() {
    let log = run_document("deploy/slurm/README.md", "docs-slurm");
    for want in [
        "Server: bash deploy/slurm/coordinator.sbatch",
        "bash deploy/slurm/workers.sbatch",
        "status --db",
        "report --out",
    ] {
        assert!(
            log.iter().any(|l| l.contains(want)),
            "{want} missing from {log:#?}"
        );
    }
}

#[test]
fn command_lines_are_read_from_sh_blocks_without_comments() {
    let md = "text\n```sh\n# a comment\ncoordctl status --watch   # live\nexport A=$(cat f)\n```\n```toml\nname = 1\n```\n";
    assert_eq!(
        command_lines(md),
        vec!["coordctl status --watch", "export A=$(cat f)"]
    );
}
