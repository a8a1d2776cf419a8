//! Fencing, authentication, bad input and retries, against a real coordinator.

use std::time::Duration;

use goodbody_proto::v1 as pb;
use goodbody_proto::v1::worker_client::WorkerClient;
use goodbody_tests::*;

#[test]
fn completions_with_expired_or_replaced_leases_are_refused_and_not_stored() {
    let s = Scratch::new("fencing");
    let campaign = s.write("c.toml", "name = \"f\"\n[noop]\ncount = 1\nmillis = 10\n");
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    rt().block_on(async {
        let mut c = WorkerClient::connect(coord.url()).await.unwrap();
        let e = c
            .register(pb::RegisterRequest {
                protocol_version: 99,
                threads: 1,
                ..Default::default()
            })
            .await
            .unwrap_err();
        assert_eq!(
            e.code(),
            tonic::Code::FailedPrecondition,
            "another protocol version is refused at registration"
        );
        assert!(e.message().contains("protocol version 99"), "{e:?}");
        let reg = c
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                host: "t".into(),
                pid: 1,
                threads: 1,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let w = reg.worker_id;
        let secret = reg.worker_secret.clone();
        let old = c
            .acquire(pb::AcquireRequest {
                worker_id: w,
                max_leases: 1,
                remaining_seconds: 0,
                worker_secret: secret.clone(),
            })
            .await
            .unwrap()
            .into_inner()
            .leases;
        assert_eq!(old.len(), 1);
        let old = old[0].lease_id;
        // Let the lease expire (TTL 2 s) and be reaped, then lease the job again.
        tokio::time::sleep(Duration::from_millis(3000)).await;
        let new = c
            .acquire(pb::AcquireRequest {
                worker_id: w,
                max_leases: 1,
                remaining_seconds: 0,
                worker_secret: secret.clone(),
            })
            .await
            .unwrap()
            .into_inner()
            .leases;
        assert_eq!(new.len(), 1, "the expired job was leased again");
        let new = new[0].lease_id;
        assert_ne!(old, new);
        let complete = |lease_id| pb::CompleteRequest {
            worker_id: w,
            lease_id,
            result_json: noop_output(),
            blob: vec![],
            provenance: None,
            worker_secret: secret.clone(),
        };
        let e = c.complete(complete(old)).await.unwrap_err();
        assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
        let e = c
            .heartbeat(pb::HeartbeatRequest {
                worker_id: w,
                lease_ids: vec![old],
                worker_secret: secret.clone(),
            })
            .await
            .unwrap()
            .into_inner();
        assert!(!e.leases[0].valid);
        let e = c
            .put_checkpoint(pb::PutCheckpointRequest {
                worker_id: w,
                lease_id: old,
                version: 1,
                data: vec![1],
                cpu_seconds: 0.0,
                worker_secret: secret.clone(),
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::FailedPrecondition);
        // Another worker cannot complete this worker's lease: not under an id that was
        // never registered, not under its own id and secret (fencing), and not under
        // this worker's id without this registration's secret.
        let e = c
            .complete(pb::CompleteRequest {
                worker_id: w + 100,
                ..complete(new)
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::NotFound, "{e:?}");
        let other = c
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                host: "t2".into(),
                pid: 2,
                threads: 1,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let e = c
            .complete(pb::CompleteRequest {
                worker_id: other.worker_id,
                worker_secret: other.worker_secret.clone(),
                ..complete(new)
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
        for forged in [String::new(), other.worker_secret.clone()] {
            let e = c
                .complete(pb::CompleteRequest {
                    worker_secret: forged,
                    ..complete(new)
                })
                .await
                .unwrap_err();
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
        }
        // NaN and garbage results are refused with a clear status.
        let nan = pb::CompleteRequest {
            result_json: "{\"kind\":\"sweep\",\"m_l\":NaN}".into(),
            ..complete(new)
        };
        assert_eq!(
            c.complete(nan).await.unwrap_err().code(),
            tonic::Code::InvalidArgument
        );
        let ok = c.complete(complete(new)).await.unwrap().into_inner();
        assert!(!ok.duplicate);
        let again = c.complete(complete(new)).await.unwrap().into_inner();
        assert!(
            again.duplicate,
            "completing twice with the same lease is harmless"
        );
        let e = c.complete(complete(old)).await.unwrap_err();
        assert_eq!(
            e.code(),
            tonic::Code::FailedPrecondition,
            "the stale lease is still refused"
        );
    });
    let st = status(&coord.url());
    assert_eq!(st["jobs"]["done"], 1);
    drop(coord);
    let rows = rt().block_on(async {
        goodbody_coordinator::store::Store::open_existing(&db)
            .await
            .unwrap()
            .export(None)
            .await
            .unwrap()
    });
    assert_eq!(rows.len(), 1, "exactly one stored result");
}

#[test]
fn missing_or_wrong_tokens_are_unauthenticated() {
    let s = Scratch::new("auth");
    let token = s.write_secret("token", "s3cret-token-0a1b2c3d4e5f\n");
    let wrong = s.write_secret("wrong", "not-the-token\n");
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &["--token-file", token.to_str().unwrap()]);
    let url = coord.url();
    let out = coordctl(&["status", "--coordinator", &url]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("Unauthenticated"), "{err}");
    assert!(!err.contains("s3cret"), "the token never appears in output");
    let out = coordctl(&[
        "status",
        "--coordinator",
        &url,
        "--token-file",
        wrong.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("Unauthenticated"));
    coordctl_ok(&[
        "status",
        "--coordinator",
        &url,
        "--token-file",
        token.to_str().unwrap(),
    ]);
    rt().block_on(async {
        let mut c = WorkerClient::connect(url.clone()).await.unwrap();
        let e = c
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                threads: 1,
                ..Default::default()
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::Unauthenticated);
    });
    let mut w = worker(&url, &["--token-file", wrong.to_str().unwrap()]);
    let code = wait_exit(&mut w, Duration::from_secs(20));
    assert!(
        !code.success(),
        "a worker with a wrong token exits non-zero"
    );
    // A non-loopback address without a token is refused.
    let out = std::process::Command::new(bin("coordinator"))
        .args([
            "--db",
            s.path("x.db").to_str().unwrap(),
            "--listen",
            "0.0.0.0:0",
        ])
        .env_remove("GOODBODY_TOKEN")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("without a token"));
}

#[test]
fn malformed_campaign_files_fail_naming_the_key_and_line() {
    let s = Scratch::new("bad-campaign");
    let bad = s.write(
        "bad.toml",
        "name = \"b\"\n\n[training]\nmethods = [\"random_search\"]\nseeds = 0\n",
    );
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    let out = coordctl(&[
        "submit",
        bad.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("training.seeds") && err.contains("line 5"),
        "{err}"
    );
    let typo = s.write(
        "typo.toml",
        "name = \"b\"\n[sweep]\nsensor_points = 3\nweight_point = 5\n",
    );
    let err = String::from_utf8_lossy(
        &coordctl(&[
            "submit",
            typo.to_str().unwrap(),
            "--coordinator",
            &coord.url(),
        ])
        .stderr,
    )
    .to_string();
    assert!(
        err.contains("weight_point") && err.contains("line 4"),
        "{err}"
    );
    assert_eq!(
        status(&coord.url())["jobs"]["pending"],
        0,
        "nothing was stored"
    );
}

#[test]
fn a_job_that_always_fails_is_retried_to_its_cap_then_resubmitted() {
    let s = Scratch::new("retries");
    let campaign = s.write("c.toml", "name = \"r\"\n[noop]\ncount = 1\nmillis = 10\nfail = true\n[jobs]\nmax_attempts = 3\nretry_backoff_ms = 50\n");
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    let mut w = worker(&coord.url(), &["--exit-when-idle"]);
    assert!(wait_exit(&mut w, Duration::from_secs(60)).success());
    let st = status(&coord.url());
    assert_eq!(st["jobs"]["failed"], 1);
    assert_eq!(st["attempts"], 3, "three attempts were charged");
    let summary = rt().block_on(async {
        let store = goodbody_coordinator::store::Store::open_existing(&db)
            .await
            .unwrap();
        store.job_summary(1.try_into().unwrap()).await.unwrap()
    });
    assert_eq!(summary.0.name(), "failed");
    assert!(
        summary.4.unwrap().contains("configured to fail"),
        "the error is kept"
    );
    let dry = coordctl_ok(&[
        "resubmit",
        "--failed",
        "--dry-run",
        "--coordinator",
        &coord.url(),
        "--json",
    ]);
    let dry: serde_json::Value = serde_json::from_str(&dry).expect("resubmit --json prints JSON");
    assert_eq!(dry["job_ids"], serde_json::json!([1]), "{dry}");
    assert_eq!(dry["dry_run"], true, "{dry}");
    assert_eq!(
        status(&coord.url())["jobs"]["failed"],
        1,
        "a dry run changes nothing"
    );
    coordctl_ok(&["resubmit", "--failed", "--coordinator", &coord.url()]);
    let st = status(&coord.url());
    assert_eq!(
        (
            st["jobs"]["pending"].as_u64(),
            st["jobs"]["failed"].as_u64()
        ),
        (Some(1), Some(0))
    );
}

#[test]
fn tls_round_trip_with_a_certificate_made_here() {
    let s = Scratch::new("tls");
    let rcgen::CertifiedKey { cert, key_pair } =
        rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
    let cert_path = s.write("cert.pem", &cert.pem());
    let key_path = s.write("key.pem", &key_pair.serialize_pem());
    let token = s.write_secret("token", "tls-token-0a1b2c3d4e5f6a7b8c\n");
    let db = s.path("c.db");
    let coord = Coordinator::start(
        &db,
        &[
            "--tls-cert",
            cert_path.to_str().unwrap(),
            "--tls-key",
            key_path.to_str().unwrap(),
            "--token-file",
            token.to_str().unwrap(),
        ],
    );
    let port = coord.addr.rsplit(':').next().unwrap().to_string();
    let url = format!("https://localhost:{port}");
    let campaign = s.write("c.toml", "name = \"tls\"\n[noop]\ncount = 2\nmillis = 10\n");
    let tok = token.to_str().unwrap();
    let ca = cert_path.to_str().unwrap();
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &url,
        "--tls-ca",
        ca,
        "--token-file",
        tok,
    ]);
    let mut w = worker(
        &url,
        &["--tls-ca", ca, "--token-file", tok, "--exit-when-idle"],
    );
    assert!(wait_exit(&mut w, Duration::from_secs(60)).success());
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--coordinator",
        &url,
        "--tls-ca",
        ca,
        "--token-file",
        tok,
        "--json",
    ]))
    .unwrap();
    assert_eq!(st["jobs"]["done"], 2, "jobs completed over TLS");
    // Plain text to a TLS port fails.
    let out = coordctl(&["status", "--coordinator", &coord.url(), "--token-file", tok]);
    assert!(!out.status.success());
}

#[test]
fn backup_snapshots_a_live_database() {
    let s = Scratch::new("backup");
    let campaign = s.write("c.toml", "name = \"b\"\n[noop]\ncount = 20\nmillis = 10\n");
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &coord.url(),
    ]);
    let mut w = worker(&coord.url(), &["--exit-when-idle"]);
    let copy = s.path("copy.db");
    // While the coordinator is running and the worker is completing jobs.
    let text = coordctl_ok(&[
        "backup",
        "--db",
        db.to_str().unwrap(),
        "--out",
        copy.to_str().unwrap(),
    ]);
    assert!(text.contains("integrity ok"), "{text}");
    assert!(wait_exit(&mut w, Duration::from_secs(60)).success());
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        copy.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    let j = &st["jobs"];
    let total = j["pending"].as_u64().unwrap()
        + j["leased"].as_u64().unwrap()
        + j["done"].as_u64().unwrap();
    assert_eq!(total, 20, "the snapshot holds the whole campaign");
    let again = coordctl(&[
        "backup",
        "--db",
        db.to_str().unwrap(),
        "--out",
        copy.to_str().unwrap(),
    ]);
    assert!(
        !again.status.success(),
        "an existing snapshot is never overwritten"
    );
}

#[test]
fn prometheus_metrics_show_jobs_leases_and_rpc_latencies() {
    use std::io::{BufRead, Read, Write};
    let s = Scratch::new("metrics");
    let mut child = std::process::Command::new(bin("coordinator"))
        .args([
            "--db",
            s.path("c.db").to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
            "--metrics-listen",
            "127.0.0.1:0",
        ])
        .env("GOODBODY_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let url = format!(
        "http://{}",
        lines
            .next()
            .unwrap()
            .unwrap()
            .strip_prefix("listening on ")
            .unwrap()
    );
    let metrics_addr = lines
        .next()
        .unwrap()
        .unwrap()
        .strip_prefix("metrics on ")
        .unwrap()
        .to_string();
    let campaign = s.write("c.toml", "name = \"m\"\n[noop]\ncount = 3\nmillis = 5\n");
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let mut w = worker(&url, &["--exit-when-idle"]);
    assert!(wait_exit(&mut w, Duration::from_secs(60)).success());
    rt().block_on(async {
        let mut c = WorkerClient::connect(url.clone()).await.unwrap();
        let r = c
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                threads: 1,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        c.heartbeat(pb::HeartbeatRequest {
            worker_id: r.worker_id,
            lease_ids: vec![999],
            worker_secret: r.worker_secret,
        })
        .await
        .unwrap();
    });
    let mut sock = std::net::TcpStream::connect(&metrics_addr).unwrap();
    sock.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n")
        .unwrap();
    let mut body = String::new();
    sock.read_to_string(&mut body).unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(body.starts_with("HTTP/1.1 200 OK"), "{body}");
    assert!(
        body.contains("goodbody_jobs{phase=\"noop\",state=\"done\"} 3"),
        "{body}"
    );
    assert!(body.contains("goodbody_leases_granted_total 3"), "{body}");
    assert!(
        body.contains("goodbody_fenced_total 1"),
        "the bogus heartbeat was fenced: {body}"
    );
    assert!(
        body.contains("goodbody_rpc_duration_seconds_count{method=\"acquire\"}"),
        "{body}"
    );
    assert!(body.contains("goodbody_workers_alive"), "{body}");
    let groups = body
        .lines()
        .find_map(|l| l.strip_prefix("goodbody_store_groups_total "))
        .and_then(|v| v.parse::<u64>().ok());
    assert!(
        groups.is_some_and(|g| g >= 1),
        "acquires and completions went through the group writer: {body}"
    );
}

#[test]
fn status_watch_and_json_export_work_offline() {
    let s = Scratch::new("watch");
    let campaign = s.write("c.toml", "name = \"wj\"\n[sim]\nsteps = 500\n[sweep]\nsensor_points = 3\nweight_points = 3\ndesigns = [8, 78]\n");
    let out = s.path("run");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "1",
        "--quiet",
    ]);
    let db = out.join("campaign.db");
    // --watch returns once nothing is pending or running.
    let t = std::time::Instant::now();
    let w = coordctl(&["status", "--watch", "--db", db.to_str().unwrap()]);
    assert!(w.status.success() && t.elapsed() < Duration::from_secs(10));
    let text = coordctl_ok(&["status", "--db", db.to_str().unwrap(), "--by", "design"]);
    assert!(text.contains("total") && text.contains("78"), "{text}");
    let json: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "sweep",
        "--format",
        "json",
        "--out",
        "-",
    ]))
    .unwrap();
    let rows = json.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1]["design"], 78);
    assert!(rows[0]["m_l"].is_number() && rows[0]["worker"].is_number());
    let bad = coordctl(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "everything",
        "--out",
        "-",
    ]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--what"));
    let missing = coordctl(&["status", "--db", s.path("nope.db").to_str().unwrap()]);
    assert!(
        !missing.status.success() && String::from_utf8_lossy(&missing.stderr).contains("nope.db")
    );
}
