//! The web dashboard over real processes and real HTTP: a coordinator with a token and
//! `--http-listen` refuses every page and the API without the token, lets a browser in
//! through the login form (an HttpOnly, SameSite=Strict session cookie that is not the
//! token) and a script through a bearer header, never logs the token, changes nothing
//! (no method but GET reaches a page), and shows what `coordctl status --json` shows —
//! the overview's numbers and `/api/status` alike — while the campaign runs and after;
//! `coordctl dashboard` serves a database file offline and refuses a token-less
//! non-loopback address; `coordctl run --http-listen` keeps serving after the campaign
//! until Ctrl-C.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use goodbody_tests::http::{field, fields, get, request};
use goodbody_tests::*;

const TOKEN: &str = "dash-secret-7f3a-0a1b2c3d4e5f";

/// A campaign with a job that fails (its error shown on the failures page) and work
/// enough to watch the overview change.
const CAMPAIGN: &str =
    "name = \"dash\"\nseed = 5\n[sim]\nsteps = 1500\n[noop]\ncount = 24\nmillis = 150\n\
                        [sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [0, 13]\n";
const FAILING: &str =
    "name = \"dash-fail\"\n[noop]\ncount = 1\nmillis = 10\nfail = true\n[jobs]\nmax_attempts = 1\n";

/// Text as the dashboard writes it into HTML.
fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

/// Waits until something answers HTTP on `addr`.
fn wait_http(addr: &str) {
    wait_for("the dashboard to answer", Duration::from_secs(30), || {
        std::net::TcpStream::connect(addr).ok().map(|_| ())
    });
}

#[test]
fn the_dashboard_needs_the_token_changes_nothing_and_shows_what_status_shows() {
    let s = Scratch::new("dashboard");
    let token = s.write_secret("token", &format!("{TOKEN}\n"));
    let tok = token.to_str().unwrap();
    let db = s.path("c.db");
    let log = s.path("coordinator.log");
    let web = free_port();
    let coord = Coordinator::start_logged(&db, &["--token-file", tok, "--http-listen", &web], &log);
    let url = coord.url();
    wait_http(&web);
    let campaign = s.write("dash.toml", CAMPAIGN);
    let submitted: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
        "--json",
    ]))
    .unwrap();
    let first: u64 = submitted["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["total"].as_u64().unwrap())
        .sum();
    let failing = s.write("fail.toml", FAILING);
    coordctl_ok(&[
        "submit",
        failing.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);
    // The failing campaign's one job comes after the first campaign's.
    let failed_job = (first + 1).to_string();

    // Without the token: pages send the browser to the login form, the API says 401.
    for path in ["/", "/workers", "/failures", "/jobs/1", "/workers?page=1"] {
        let a = get(&web, path, &[]);
        assert_eq!(
            (a.status, a.header("location")),
            (303, Some("/login")),
            "{path} without the token: {a:?}"
        );
    }
    let a = get(&web, "/api/status", &[]);
    assert_eq!(a.status, 401, "the API without the token");
    assert!(
        !a.body.contains("\"jobs\""),
        "no data without the token: {}",
        a.body
    );
    for bad in [
        "Bearer wrong-token",
        "Bearer ",
        "Basic ZGFzaDpzZWNyZXQ=",
        TOKEN,
    ] {
        assert_eq!(
            get(&web, "/api/status", &[("Authorization", bad)]).status,
            401,
            "authorization {bad:?} is refused"
        );
    }
    assert_eq!(
        get(&web, "/", &[("Cookie", "goodbody_session=0123abcd")]).status,
        303,
        "a made-up session is refused"
    );
    // The login form: a wrong token is refused and gets no cookie.
    let login = get(&web, "/login", &[]);
    assert!(
        login.status == 200 && login.body.contains("type=\"password\""),
        "{login:?}"
    );
    let wrong = request(&web, "POST", "/login", &[], Some("token=not-it"));
    assert_eq!(wrong.status, 401);
    assert!(
        wrong.header("set-cookie").is_none(),
        "no session for a wrong token"
    );
    // The right token sets a session cookie: HttpOnly, SameSite=Strict, not the token.
    let ok = request(&web, "POST", "/login", &[], Some(&format!("token={TOKEN}")));
    assert_eq!(
        (ok.status, ok.header("location")),
        (303, Some("/")),
        "{ok:?}"
    );
    let set = ok
        .header("set-cookie")
        .expect("a session cookie")
        .to_string();
    assert!(
        set.contains("HttpOnly") && set.contains("SameSite=Strict") && set.contains("Path=/"),
        "{set}"
    );
    assert!(!set.contains(TOKEN), "the cookie is not the token: {set}");
    let session = set.split(';').next().unwrap().to_string();
    let browser = [("Cookie", session.as_str())];
    let bearer = format!("Bearer {TOKEN}");
    let script = [("Authorization", bearer.as_str())];

    // Before any worker: nothing done.
    let before = get(&web, "/", &browser);
    assert_eq!(before.status, 200, "{before:?}");
    assert_eq!(field(&before.body, "jobs.done").as_deref(), Some("0"));
    assert_eq!(
        field(&before.body, "jobs.pending"),
        Some((first + 1).to_string()),
        "{:?}",
        fields(&before.body)
    );

    // Read-only: no method but GET reaches a page, with or without the token.
    for path in ["/", "/workers", "/failures", "/jobs/1", "/api/status"] {
        for method in ["POST", "PUT", "DELETE", "PATCH"] {
            let a = request(&web, method, path, &script, Some("state=cancelled"));
            assert!(
                a.status == 405 || a.status == 404,
                "{method} {path} is refused: {a:?}"
            );
        }
    }

    let mut workers: Vec<Child> = (0..2)
        .map(|_| worker(&url, &["--token-file", tok, "--exit-when-idle"]))
        .collect();
    // While it runs, the overview follows.
    wait_for(
        "the overview to show results",
        Duration::from_secs(60),
        || {
            let page = get(&web, "/", &browser);
            let done: u64 = field(&page.body, "jobs.done")?.parse().ok()?;
            (done > 0).then_some(())
        },
    );
    for w in &mut workers {
        assert!(wait_exit(w, Duration::from_secs(60)).success());
    }

    // Once finished, the page and the API say what `coordctl status --json` says.
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--coordinator",
        &url,
        "--token-file",
        tok,
        "--json",
    ]))
    .unwrap();
    let api = get(&web, "/api/status", &script);
    assert_eq!(api.status, 200);
    assert_eq!(api.header("content-type"), Some("application/json"));
    assert_eq!(api.json(), st, "/api/status is coordctl status --json");
    let page = get(&web, "/", &browser);
    let shown = fields(&page.body);
    let number = |path: &str| -> String {
        let mut v = &st;
        for k in path.split('.') {
            v = &v[k];
        }
        v.to_string()
    };
    for key in [
        "jobs.pending",
        "jobs.leased",
        "jobs.done",
        "jobs.failed",
        "workers_alive",
        "preemptions",
        "expirations",
        "attempts",
    ] {
        let on_page = shown.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone());
        assert_eq!(on_page, Some(number(key)), "the overview's {key}");
    }
    assert_eq!(
        field(&page.body, "jobs.done"),
        Some(first.to_string()),
        "all done but the failing job"
    );
    let reason = st["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["reason"] == "app_error")
        .unwrap()["attempts"]
        .to_string();
    assert_eq!(field(&page.body, "reasons.app_error"), Some(reason));
    // By phase and by method.
    assert!(
        page.body.contains("data-group=\"sweep\"") && page.body.contains("data-group=\"noop\""),
        "{}",
        page.body
    );

    // Workers: both, with their host; failures: the failed job and its error; its history.
    let w = get(&web, "/workers", &browser);
    assert_eq!(w.status, 200);
    assert_eq!(w.body.matches("data-worker=").count(), 2, "{}", w.body);
    let f = get(&web, "/failures", &browser);
    assert_eq!(f.status, 200);
    let failed: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "jobs",
        "show",
        &failed_job,
        "--coordinator",
        &url,
        "--token-file",
        tok,
        "--json",
    ]))
    .unwrap();
    assert_eq!(failed["state"], "failed", "{failed}");
    let error = failed["last_error"].as_str().unwrap();
    assert!(
        f.body.contains(&html_escape(error)),
        "the failures page shows the error {error:?}:\n{}",
        f.body
    );
    assert!(
        f.body.contains(&format!("href=\"/jobs/{failed_job}\"")),
        "and links the job"
    );
    let j = get(&web, &format!("/jobs/{failed_job}"), &browser);
    assert_eq!(j.status, 200);
    assert_eq!(field(&j.body, "state").as_deref(), Some("failed"));
    assert_eq!(
        j.body.matches("<tr><td>").count(),
        failed["history"].as_array().unwrap().len(),
        "one row per attempt"
    );
    assert_eq!(get(&web, "/jobs/999999", &browser).status, 404);
    assert_eq!(get(&web, "/jobs/not-a-number", &browser).status, 400);
    assert_eq!(get(&web, "/workers?page=-3", &browser).status, 400);
    assert_eq!(get(&web, "/no-such-page", &browser).status, 404);

    // Logging out ends the session.
    let out = request(&web, "POST", "/logout", &browser, Some(""));
    assert_eq!(out.status, 303);
    assert_eq!(
        get(&web, "/", &browser).status,
        303,
        "the old session no longer opens pages"
    );
    // Nothing changed through the dashboard, and the token never reached the log.
    let after: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--coordinator",
        &url,
        "--token-file",
        tok,
        "--json",
    ]))
    .unwrap();
    assert_eq!(after["jobs"], st["jobs"]);
    drop(coord);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        !text.contains(TOKEN),
        "the token is not in the coordinator's log"
    );
}

#[test]
fn coordctl_dashboard_serves_a_database_file_and_coordctl_run_keeps_serving_until_ctrl_c() {
    let s = Scratch::new("dashboard-offline");
    let campaign = s.write("dash.toml", CAMPAIGN);
    let web = free_port();
    // `coordctl run --http-listen`: the dashboard while it runs and after, until Ctrl-C.
    let (child, lines, _err) = coordctl_until(
        &[
            "run",
            campaign.to_str().unwrap(),
            "--out",
            s.path("out").to_str().unwrap(),
            "--workers",
            "2",
            "--quiet",
            "--http-listen",
            &web,
        ],
        "keeps serving",
        Duration::from_secs(120),
    );
    let mut run = KillOnDrop(child);
    assert!(
        lines
            .iter()
            .any(|l| l.contains(&format!("dashboard on http://{web}"))),
        "it printed the URL: {lines:?}"
    );
    let page = get(&web, "/", &[]);
    assert_eq!(
        page.status, 200,
        "a token-less local run serves without a login"
    );
    // Issue 28, finding 10: the security headers on every page, and DNS rebinding
    // (a foreign Host on loopback) refused by a token-less dashboard.
    for (name, want) in [
        ("x-content-type-options", "nosniff"),
        ("cache-control", "no-store"),
        ("x-frame-options", "DENY"),
    ] {
        assert_eq!(page.header(name), Some(want), "{name}: {:?}", page.headers);
    }
    let csp = page.header("content-security-policy").unwrap_or_default();
    assert!(
        csp.contains("frame-ancestors 'none'") && csp.contains("script-src 'self'"),
        "{csp}"
    );
    let rebound = |host: &str| -> String {
        use std::io::{Read, Write};
        let mut c = std::net::TcpStream::connect(&web).unwrap();
        write!(
            c,
            "GET /api/status HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut answer = String::new();
        c.read_to_string(&mut answer).unwrap();
        answer
    };
    let answer = rebound("attacker.example");
    assert!(answer.starts_with("HTTP/1.1 421"), "{answer}");
    assert!(
        !answer.contains("\"jobs\""),
        "no campaign data for a foreign host: {answer}"
    );
    assert!(rebound("localhost").starts_with("HTTP/1.1 200"));
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        s.path("out/campaign.db").to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        field(&page.body, "jobs.done"),
        Some(st["jobs"]["done"].to_string()),
        "the finished campaign: {:?}",
        fields(&page.body)
    );
    assert_eq!(st["jobs"]["pending"], 0);
    signal(&run.0, libc::SIGINT);
    assert!(
        wait_exit(&mut run.0, Duration::from_secs(30)).success(),
        "Ctrl-C ends it cleanly"
    );

    // `coordctl dashboard --db`: the same numbers from the file alone.
    let db = s.path("out/campaign.db");
    let offline = free_port();
    let mut dash = KillOnDrop(
        Command::new(bin("coordctl"))
            .args([
                "dashboard",
                "--db",
                db.to_str().unwrap(),
                "--http-listen",
                &offline,
            ])
            .env("GOODBODY_LOG", "warn")
            .env_remove("GOODBODY_TOKEN")
            .env_remove("GOODBODY_TOKEN_FILE")
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_http(&offline);
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    let api = get(&offline, "/api/status", &[]);
    assert_eq!(api.json()["jobs"], st["jobs"], "offline /api/status");
    assert_eq!(
        field(&get(&offline, "/", &[]).body, "jobs.done"),
        Some(st["jobs"]["done"].to_string())
    );
    signal(&dash.0, libc::SIGTERM);
    assert!(
        wait_exit(&mut dash.0, Duration::from_secs(30)).success(),
        "SIGTERM ends it cleanly"
    );

    // Off loopback without a token: refused, by name.
    let out = Command::new(bin("coordctl"))
        .args([
            "dashboard",
            "--db",
            db.to_str().unwrap(),
            "--http-listen",
            "0.0.0.0:0",
        ])
        .env("GOODBODY_LOG", "warn")
        .env_remove("GOODBODY_TOKEN")
        .env_remove("GOODBODY_TOKEN_FILE")
        .output()
        .unwrap();
    let why = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && why.contains("non-loopback") && why.contains("token"),
        "{why}"
    );
    // A file that is not there.
    let out = coordctl(&[
        "dashboard",
        "--db",
        s.path("missing.db").to_str().unwrap(),
        "--http-listen",
        "127.0.0.1:0",
    ]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("missing.db"));
}
