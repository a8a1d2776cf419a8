//! Issue 28, findings 3, 6 and 14 (in part), reproduced as they were found, on a real
//! coordinator process: idle and slow ("slowloris") connections no longer hold the
//! dashboard or the gRPC port open, 300 idle connections under a 256-descriptor limit
//! no longer make `coordctl status` time out, `/metrics` needs the token and counts at
//! most once a second, and every refusal to listen comes before the database exists.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use goodbody_tests::http::get;
use goodbody_tests::*;

const TOKEN: &str = "connections-test-token-0123456789abcdef";

/// A coordinator started through `sh -c 'ulimit -n LIMIT; exec coordinator ...'`, so
/// that both its soft and hard open-files limits are `limit`. Returns it and its gRPC
/// address.
fn coordinator_with_limit(limit: u32, args: &[&str]) -> (KillOnDrop, String) {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -n {limit} && exec \"$0\" \"$@\""))
        .arg(bin("coordinator"))
        .args(args)
        .env("GOODBODY_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let addr = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("unexpected first line: {line}"))
        .to_string();
    std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
    (KillOnDrop(child), addr)
}

fn open_descriptors(child: &Child) -> usize {
    std::fs::read_dir(format!("/proc/{}/fd", child.id()))
        .map(Iterator::count)
        .unwrap_or(0)
}

/// Reads until the server closes `s` (end of stream or reset); returns how long that
/// took, or `None` if it was still open after `limit`.
fn closed_within(s: &mut TcpStream, limit: Duration) -> Option<Duration> {
    let start = Instant::now();
    s.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut buf = [0u8; 4096];
    while start.elapsed() < limit {
        match s.read(&mut buf) {
            Ok(0) => return Some(start.elapsed()),
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return Some(start.elapsed()),
        }
    }
    None
}

/// As found: five slowloris connections to the dashboard stayed open for 50 s; 300
/// idle ones under `ulimit -n 256` made `coordctl status` time out; gRPC connections
/// that never sent the HTTP/2 preface stayed open.
#[test]
fn idle_and_slow_connections_are_closed_and_cannot_starve_the_coordinator() {
    let s = Scratch::new("connections");
    let web = free_port();
    let db = s.path("c.db");
    let (coord, grpc) = coordinator_with_limit(
        256,
        &[
            "--db",
            db.to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
            "--http-listen",
            &web,
        ],
    );
    let url = format!("http://{grpc}");
    wait_for("the dashboard", Duration::from_secs(30), || {
        TcpStream::connect(&web).ok()
    });

    // 300 idle connections to the dashboard, opened and held by an attacker thread
    // (beyond the kernel's backlog a connect waits, so the flood goes on while the
    // checks run).
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let (web, stop) = (web.clone(), stop.clone());
        std::thread::spawn(move || {
            let addr: std::net::SocketAddr = web.parse().unwrap();
            let mut held = Vec::new();
            for _ in 0..300 {
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    break;
                }
                if let Ok(c) = TcpStream::connect_timeout(&addr, Duration::from_secs(2)) {
                    held.push(c);
                }
            }
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
            }
            held.len()
        })
    };
    std::thread::sleep(Duration::from_secs(2));
    let fds = open_descriptors(&coord.0);
    assert!(
        fds < 200,
        "the dashboard's cap keeps descriptors free: {fds} open of 256"
    );
    let start = Instant::now();
    status(&url);
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "coordctl status answered while 300 connections sat on the dashboard ({:?})",
        start.elapsed()
    );
    let fds = open_descriptors(&coord.0);
    assert!(fds < 200, "{fds} descriptors open of 256");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let held = flood.join().unwrap();
    assert!(held > 100, "the flood held {held} connections");

    // gRPC connections that send nothing at all.
    let mut silent: Vec<TcpStream> = (0..5).map(|_| TcpStream::connect(&grpc).unwrap()).collect();
    // Five slowloris connections: a request line, then one header byte a second.
    let mut slow: Vec<TcpStream> = Vec::new();
    std::thread::sleep(Duration::from_secs(1));
    for _ in 0..5 {
        let mut c = TcpStream::connect(&web).unwrap();
        c.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            .unwrap();
        slow.push(c);
    }
    let trickle = {
        let mut writers: Vec<TcpStream> = slow.iter().map(|c| c.try_clone().unwrap()).collect();
        std::thread::spawn(move || {
            for i in 0..60 {
                std::thread::sleep(Duration::from_secs(1));
                for w in &mut writers {
                    let _ = w.write_all(if i % 2 == 0 { b"X" } else { b"y" });
                }
            }
        })
    };
    for c in &mut slow {
        let t = closed_within(c, Duration::from_secs(40))
            .expect("a slowloris connection is closed by the header-read timeout");
        assert!(t < Duration::from_secs(25), "closed after {t:?}");
    }
    for c in &mut silent {
        let t = closed_within(c, Duration::from_secs(30))
            .expect("a gRPC connection that never sends the preface is closed");
        assert!(t < Duration::from_secs(20), "closed after {t:?}");
    }
    drop(trickle);

    // The dashboard itself still answers, and gRPC still works.
    let page = get(&web, "/", &[]);
    assert_eq!(page.status, 200, "{}", page.body);
    status(&url);
}

fn metrics(addr: &str, bearer: Option<&str>) -> (u16, String) {
    let auth = bearer.map(|t| format!("Bearer {t}"));
    let headers: Vec<(&str, &str)> = auth
        .as_deref()
        .map(|a| vec![("Authorization", a)])
        .unwrap_or_default();
    let a = get(addr, "/metrics", &headers);
    (a.status, a.body)
}

fn pending_jobs(text: &str) -> u64 {
    text.lines()
        .filter(|l| l.starts_with("goodbody_jobs{") && l.contains("state=\"pending\""))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<u64>().ok())
        .sum()
}

/// As found: `/metrics` had no token, and every scrape ran an uncached status query on
/// the writer's connection.
#[test]
fn metrics_need_the_token_and_count_at_most_once_a_second() {
    let s = Scratch::new("metrics-token");
    let token = s.write_secret("token", &format!("{TOKEN}\n"));
    let metrics_addr = free_port();
    let coord = Coordinator::start(
        &s.path("c.db"),
        &[
            "--token-file",
            token.to_str().unwrap(),
            "--metrics-listen",
            &metrics_addr,
        ],
    );
    wait_for("metrics", Duration::from_secs(30), || {
        TcpStream::connect(&metrics_addr).ok()
    });
    let (code, body) = metrics(&metrics_addr, None);
    assert_eq!(code, 401, "{body}");
    assert!(!body.contains("goodbody_jobs"), "{body}");
    let (code, _) = metrics(&metrics_addr, Some("not-the-token"));
    assert_eq!(code, 401);

    let campaign = s.write("c.toml", "name = \"m\"\n[noop]\ncount = 7\nmillis = 10\n");
    let submit = |c: &std::path::Path| {
        let out = Command::new(bin("coordctl"))
            .args(["submit", c.to_str().unwrap(), "--coordinator", &coord.url()])
            .env("GOODBODY_TOKEN", TOKEN)
            .env("GOODBODY_LOG", "warn")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    submit(&campaign);
    let (code, body) = metrics(&metrics_addr, Some(TOKEN));
    assert_eq!(code, 200, "{body}");
    assert_eq!(pending_jobs(&body), 7, "{body}");
    // Jobs submitted now are not counted by a scrape within the second...
    let more = s.write("d.toml", "name = \"n\"\n[noop]\ncount = 5\nmillis = 10\n");
    let before = Instant::now();
    submit(&more);
    let (_, body) = metrics(&metrics_addr, Some(TOKEN));
    if before.elapsed() < Duration::from_millis(800) {
        assert_eq!(
            pending_jobs(&body),
            7,
            "counted at most once a second: {body}"
        );
    }
    // ...and are, once it has passed.
    std::thread::sleep(Duration::from_millis(1100));
    let (_, body) = metrics(&metrics_addr, Some(TOKEN));
    assert_eq!(pending_jobs(&body), 12, "{body}");
}

/// As found: two refusals to listen off loopback came only after the database was
/// created. Now none of the three (gRPC, dashboard, metrics) creates anything.
#[test]
fn refusals_to_listen_come_before_the_database_is_created() {
    let s = Scratch::new("late-refusals");
    for (flag, addr) in [
        ("--listen", "0.0.0.0:0"),
        ("--http-listen", "0.0.0.0:0"),
        ("--metrics-listen", "0.0.0.0:0"),
    ] {
        let db = s.path(&format!("{}.db", flag.trim_start_matches('-')));
        let mut args = vec!["--db", db.to_str().unwrap()];
        if flag != "--listen" {
            args.extend(["--listen", "127.0.0.1:0"]);
        }
        args.extend([flag, addr]);
        let out = Command::new(bin("coordinator"))
            .args(&args)
            .env_remove("GOODBODY_TOKEN")
            .env_remove("GOODBODY_TOKEN_FILE")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flag} {addr}: {err}");
        assert!(
            err.contains("non-loopback") && err.contains("without a token"),
            "{err}"
        );
        assert!(!db.exists(), "{flag}: {} was created", db.display());
    }
    let campaign = s.write("c.toml", "name = \"late\"\n[noop]\ncount = 1\n");
    let out_dir = s.path("out");
    let out = Command::new(bin("coordctl"))
        .args([
            "run",
            campaign.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
            "--http-listen",
            "0.0.0.0:0",
        ])
        .env_remove("GOODBODY_TOKEN")
        .env_remove("GOODBODY_TOKEN_FILE")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        !out_dir.exists(),
        "coordctl run created {}",
        out_dir.display()
    );
}
