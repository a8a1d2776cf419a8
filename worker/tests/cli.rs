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
    // A cohort outside 1–256 is refused by name.
    for bad in ["0", "257", "many"] {
        let out = Command::new(w)
            .args(["--coordinator", "http://127.0.0.1:1", "--cohort", bad])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--cohort") && err.contains(bad), "{err}");
    }
}

#[test]
fn a_sigterm_while_the_kernel_is_being_timed_ends_the_worker_cleanly() {
    // The calibration takes about a second at start; a preemption then has nothing to
    // hand back and must still be a clean exit, not a death by the signal.
    let mut w = Command::new(env!("CARGO_BIN_EXE_worker"))
        .args(["--coordinator", "http://127.0.0.1:1"])
        .env("GOODBODY_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: a signal to the child this test started and has not reaped.
    assert_eq!(unsafe { libc::kill(w.id() as i32, libc::SIGTERM) }, 0);
    let status = w.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut w.stderr.take().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{status:?}\n{err}");
    assert!(
        !err.contains("kernel build chosen"),
        "stopped before the choice was made:\n{err}"
    );
}
