//! The helpers every test crate of the workspace shares, written once: a runtime for
//! tests that drive async code, scratch folders removed on drop, a noop campaign, and
//! the JSON a successful command printed.

use std::path::PathBuf;
use std::process::Output;

/// A current-thread runtime with time and I/O, for one test.
pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("test runtime")
}

/// A runtime of two worker threads, for tests of many tasks at once.
pub fn rt2() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("test runtime")
}

/// A fresh scratch folder, removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A new folder named after the test.
    pub fn new(name: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let p =
            std::env::temp_dir().join(format!("goodbody-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&p).expect("create scratch folder");
        Self(p)
    }

    /// A path inside the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Writes a file and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).expect("write scratch file");
        p
    }

    /// Writes a file only its owner may read (a token file) and returns its path.
    pub fn write_secret(&self, name: &str, text: &str) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let p = self.write(name, text);
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600))
            .expect("chmod 600 scratch file");
        p
    }
}

impl Drop for Scratch {
    /// Removes the folder, unless a test failed: then it is kept for its logs.
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for a failed test: {}", self.0.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A campaign of `count` noop jobs of one millisecond each.
pub fn noop_campaign(name: &str, count: u32) -> goodbody_common::campaign::Campaign {
    goodbody_common::campaign::parse(
        &format!("name = \"{name}\"\n[noop]\ncount = {count}\nmillis = 1\n"),
        "test",
    )
    .expect("noop campaign")
}

/// The result document of a noop job.
pub fn noop_output() -> String {
    serde_json::to_string(&goodbody_common::job::JobOutput::Noop).expect("noop output")
}

/// Runs `program` with `args` to completion, capturing its output (for a crate's own
/// binaries: `run(env!("CARGO_BIN_EXE_name"), ..)`, which cargo builds before the tests).
pub fn run(program: &str, args: &[&str]) -> Output {
    std::process::Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {program}: {e}"))
}

/// The JSON a command printed on standard output, asserting that it succeeded.
pub fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON on stdout")
}
