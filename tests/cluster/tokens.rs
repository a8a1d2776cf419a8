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

fn curl(args: &[&str]) -> (bool, String) {
    let out = Command::new("curl")
        .args(["-s", "-i", "--max-time", "10"])
        .args(args)
        .output()
        .expect("curl");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

/// As found (finding 5): the login sent the token in clear text, the cookie had no
/// `Secure`, and viewers needed the admin token. Now the dashboard serves over the
/// coordinator's TLS with a `Secure` cookie, plain HTTP off loopback needs
/// `--insecure-http`, and the dashboard's own token opens the dashboard and no RPC.
#[test]
fn the_dashboard_speaks_tls_and_its_own_token_opens_no_rpc() {
    let s = Scratch::new("dashboard-tls");
    let rcgen::CertifiedKey { cert, key_pair } =
        rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
    let cert_path = s.write("cert.pem", &cert.pem());
    let key_path = s.write("key.pem", &key_pair.serialize_pem());
    let token = s.write_secret("token", &format!("{TOKEN}\n"));
    let viewer = "viewer-token-0a1b2c3d4e5f6a7b8c9d";
    let viewer_file = s.write_secret("viewer", &format!("{viewer}\n"));
    let web = free_port();
    let port = web.rsplit(':').next().unwrap().to_string();
    let coord = Coordinator::start(
        &s.path("c.db"),
        &[
            "--tls-cert",
            cert_path.to_str().unwrap(),
            "--tls-key",
            key_path.to_str().unwrap(),
            "--token-file",
            token.to_str().unwrap(),
            "--dashboard-token-file",
            viewer_file.to_str().unwrap(),
            "--http-listen",
            &web,
        ],
    );
    wait_for("the dashboard", Duration::from_secs(30), || {
        std::net::TcpStream::connect(&web).ok()
    });
    let https = format!("https://localhost:{port}");
    let ca = cert_path.to_str().unwrap();
    // Plain HTTP gets no page from a TLS dashboard.
    let (_, plain) = curl(&[&format!("http://localhost:{port}/login")]);
    assert!(!plain.contains("<form"), "{plain}");
    // Over TLS: the viewer's token logs in, and the cookie is Secure.
    let (ok, answer) = curl(&[
        "--cacert",
        ca,
        "--data-urlencode",
        &format!("token={viewer}"),
        &format!("{https}/login"),
    ]);
    assert!(ok, "{answer}");
    let cookie = answer
        .lines()
        .find(|l| l.to_ascii_lowercase().starts_with("set-cookie:"))
        .unwrap_or_else(|| panic!("no cookie: {answer}"));
    assert!(cookie.contains("; Secure"), "{cookie}");
    assert!(cookie.contains("HttpOnly"), "{cookie}");
    let (ok, api) = curl(&[
        "--cacert",
        ca,
        "-H",
        &format!("Authorization: Bearer {viewer}"),
        &format!("{https}/api/status"),
    ]);
    assert!(ok && api.starts_with("HTTP/1.1 200"), "{api}");
    // The viewer's token opens no RPC; the campaign's does.
    let grpc = format!(
        "https://localhost:{}",
        coord.addr.rsplit(':').next().unwrap()
    );
    let out = Command::new(bin("coordctl"))
        .args(["status", "--coordinator", &grpc, "--tls-ca", ca])
        .env("GOODBODY_TOKEN", viewer)
        .env_remove("GOODBODY_TOKEN_FILE")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("token"), "{err}");
    coordctl_ok(&[
        "status",
        "--coordinator",
        &grpc,
        "--tls-ca",
        ca,
        "--token-file",
        token.to_str().unwrap(),
    ]);

    // Off loopback over plain HTTP: refused unless --insecure-http, before any file.
    let db = s.path("plain.db");
    let args = |extra: &[&'static str]| {
        let mut a = vec![
            "--db".to_string(),
            db.display().to_string(),
            "--listen".into(),
            "127.0.0.1:0".into(),
            "--token-file".into(),
            token.display().to_string(),
            "--http-listen".into(),
            "0.0.0.0:0".into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let out = Command::new(bin("coordinator"))
        .args(args(&[]))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--insecure-http"),
        "{err}"
    );
    assert!(!db.exists());
    let insecure = Coordinator::start(
        &db,
        &[
            "--token-file",
            token.to_str().unwrap(),
            "--http-listen",
            "0.0.0.0:0",
            "--insecure-http",
        ],
    );
    drop(insecure);
}

/// Issue 28, finding 7, as it was found: with the campaign token, a forged `Fail` for
/// another worker's `worker_id` and `lease_id` (small sequential numbers) failed its job,
/// and `Complete` worked the same way. Now each registration has a secret that every
/// lease RPC must carry: a token holder who guesses the numbers, with no secret or with
/// the secret of a registration of its own, is refused, and the real worker's jobs finish.
#[test]
fn a_token_holder_cannot_fail_or_complete_another_workers_lease() {
    use goodbody_proto::channel::BearerToken;
    use goodbody_proto::v1 as pb;
    use goodbody_proto::v1::worker_client::WorkerClient;
    let s = Scratch::new("forged-leases");
    let token = s.write_secret("token", &format!("{TOKEN}\n"));
    let tf = token.to_str().unwrap();
    let coord = Coordinator::start(&s.path("c.db"), &["--token-file", tf]);
    let url = coord.url();
    let campaign = s.write(
        "c.toml",
        "name = \"forged\"\n[noop]\ncount = 2\nmillis = 4000\n",
    );
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tf,
    ]);
    let status = || -> serde_json::Value {
        serde_json::from_str(&coordctl_ok(&[
            "status",
            "--coordinator",
            &url,
            "--token-file",
            tf,
            "--json",
        ]))
        .unwrap()
    };
    let mut real = worker(&url, &["--exit-when-idle", "--token-file", tf]);
    wait_for(
        "the real worker to hold a job",
        Duration::from_secs(60),
        || (status()["jobs"]["leased"] == 1).then_some(()),
    );
    let refused: Vec<(String, tonic::Code)> = rt().block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(url.clone())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut c = WorkerClient::with_interceptor(channel, BearerToken::new(Some(TOKEN)).unwrap());
        // The attacker's own registration: a valid token and a valid secret, not theirs.
        let mine = c
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                host: "attacker".into(),
                pid: 1,
                threads: 1,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let mut refused = Vec::new();
        for worker_id in 1..mine.worker_id {
            for lease_id in 1..=4 {
                for secret in [String::new(), mine.worker_secret.clone(), "0".repeat(64)] {
                    let fail = c
                        .fail(pb::FailRequest {
                            worker_id,
                            lease_id,
                            error: "forged".into(),
                            reason: pb::Reason::AppError as i32,
                            worker_secret: secret.clone(),
                        })
                        .await;
                    let complete = c
                        .complete(pb::CompleteRequest {
                            worker_id,
                            lease_id,
                            result_json: serde_json::to_string(
                                &goodbody_common::job::JobOutput::Noop,
                            )
                            .unwrap(),
                            worker_secret: secret.clone(),
                            ..Default::default()
                        })
                        .await;
                    let release = c
                        .release(pb::ReleaseRequest {
                            worker_id,
                            lease_ids: vec![lease_id],
                            reason: pb::ReleaseReason::Preempted as i32,
                            worker_secret: secret.clone(),
                        })
                        .await;
                    let heartbeat = c
                        .heartbeat(pb::HeartbeatRequest {
                            worker_id,
                            lease_ids: vec![lease_id],
                            worker_secret: secret.clone(),
                        })
                        .await;
                    for (what, r) in [
                        ("fail", fail.map(drop)),
                        ("complete", complete.map(drop)),
                        ("release", release.map(drop)),
                        ("heartbeat", heartbeat.map(drop)),
                    ] {
                        let e = r.expect_err(&format!(
                            "a forged {what} of worker {worker_id} lease {lease_id} was accepted"
                        ));
                        refused.push((what.to_string(), e.code()));
                    }
                }
            }
        }
        refused
    });
    assert!(
        !refused.is_empty(),
        "the real worker registered before the attacker"
    );
    assert!(
        refused
            .iter()
            .all(|(_, c)| *c == tonic::Code::Unauthenticated),
        "every forged lease RPC is refused as unauthenticated: {refused:?}"
    );
    assert!(wait_exit(&mut real, Duration::from_secs(60)).success());
    let st = status();
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(2), Some(0), Some(0)),
        "the real worker's jobs finished untouched: {st}"
    );
}
