//! Issue 28, finding 9, reproduced as it was found on real processes: parallel wrong
//! logins were each delayed alone (20 took 0.76 s) and a wrong bearer token not at all;
//! a 1-character token and a world-readable token file were accepted. Now one brake per
//! address counts every wrong token — the login form, the bearer header and gRPC alike —
//! and a server refuses weak tokens and token files others can read.

use std::process::Command;
use std::time::{Duration, Instant};

use goodbody_tests::http::{get, request};
use goodbody_tests::*;

const TOKEN: &str = "tokens-test-token-0a1b2c3d4e5f6a7b";

fn free_port() -> String {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string()
}

#[test]
fn wrong_tokens_are_braked_per_address_across_the_form_the_bearer_and_grpc() {
    let s = Scratch::new("guesses");
    let token = s.write_secret("token", &format!("{TOKEN}\n"));
    let wrong = s.write_secret("wrong", "a-wrong-token-of-enough-length\n");
    let web = free_port();
    let coord = Coordinator::start(
        &s.path("c.db"),
        &[
            "--token-file",
            token.to_str().unwrap(),
            "--http-listen",
            &web,
        ],
    );
    wait_for("the dashboard", Duration::from_secs(30), || {
        std::net::TcpStream::connect(&web).ok()
    });
    // 20 wrong logins at once, as the review sent them.
    let start = Instant::now();
    let answers: Vec<u16> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..20)
            .map(|i| {
                let web = web.clone();
                scope.spawn(move || {
                    request(
                        &web,
                        "POST",
                        "/login",
                        &[],
                        Some(&format!("token=guess{i}")),
                    )
                    .status
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let elapsed = start.elapsed();
    let compared = answers.iter().filter(|&&c| c == 401).count();
    let braked = answers.iter().filter(|&&c| c == 429).count();
    assert_eq!(compared + braked, 20, "{answers:?}");
    // Five in the burst, and at most one more per second the guesses took.
    assert!(
        compared <= 5 + elapsed.as_secs() as usize + 1,
        "{compared} of 20 parallel guesses were compared in {elapsed:?}"
    );
    // The brake is the address's, whatever the door: a wrong bearer on the dashboard's
    // API and a wrong token over gRPC are refused unchecked now.
    let api = get(
        &web,
        "/api/status",
        &[("Authorization", "Bearer another-wrong-guess-xyz")],
    );
    assert_eq!(api.status, 429, "{}", api.body);
    let out = coordctl(&[
        "status",
        "--coordinator",
        &coord.url(),
        "--token-file",
        wrong.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("too many wrong tokens"), "{err}");
    // Once the address's allowance has refilled, the right token works.
    std::thread::sleep(Duration::from_millis(1500));
    let api = get(
        &web,
        "/api/status",
        &[("Authorization", &format!("Bearer {TOKEN}"))],
    );
    assert_eq!(api.status, 200, "{}", api.body);
    let st = coordctl(&[
        "status",
        "--coordinator",
        &coord.url(),
        "--token-file",
        token.to_str().unwrap(),
    ]);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

#[test]
fn weak_tokens_and_token_files_others_can_read_are_refused() {
    let s = Scratch::new("weak-tokens");
    let one_char = s.write_secret("one", "x\n");
    let readable = s.write("readable", &format!("{TOKEN}\n"));
    for (file, says) in [
        (&one_char, "at least 22"),
        (&readable, "can be read by its group or others"),
    ] {
        let db = s.path("c.db");
        let out = Command::new(bin("coordinator"))
            .args([
                "--db",
                db.to_str().unwrap(),
                "--listen",
                "127.0.0.1:0",
                "--token-file",
                file.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{err}");
        assert!(err.contains(says), "{err}");
        assert!(!db.exists(), "nothing is created before the refusal");
    }
    // A 1-character token in the environment is as weak.
    let out = Command::new(bin("coordinator"))
        .args([
            "--db",
            s.path("d.db").to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
        ])
        .env_remove("GOODBODY_TOKEN_FILE")
        .env("GOODBODY_TOKEN", "x")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least 22"));
    // Clients refuse to send a token from a file others can read, too.
    let out = coordctl(&[
        "status",
        "--coordinator",
        "http://127.0.0.1:9",
        "--token-file",
        readable.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("chmod 600"));
}
