//! The worker binary's own command line.

use std::process::Command;

#[test]
fn bad_flags_and_an_unreachable_setup_fail_clearly() {
    let w = env!("CARGO_BIN_EXE_worker");
    let out = Command::new(w)
        .args([
            "--coordinator",
            "http://127.0.0.1:1",
            "--max-runtime",
            "soon",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("max-runtime"));
    let out = Command::new(w)
        .args(["--coordinator", "not a url", "--threads", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let out = Command::new(w)
        .env_remove("GOODBODY_COORDINATOR")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--coordinator"));
    let out = Command::new(w)
        .args([
            "--coordinator",
            "http://127.0.0.1:1",
            "--token-file",
            "/nonexistent/token",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/token"));
    // A build that does not exist is refused by name, with the ones that do.
    let out = Command::new(w)
        .args(["--coordinator", "http://127.0.0.1:1", "--isa", "sse9"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--isa") && err.contains("sse9") && err.contains("avx512, avx2, baseline"),
        "{err}"
    );
}
