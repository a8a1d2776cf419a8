//! The dashboard in a real browser: headless Chromium (Debian's, driven by ChromeDriver)
//! against a real `coordctl run --http-listen` of a small campaign with a token. Without
//! the token every page sends the browser to the login form and shows no number; after
//! logging in through the form, every page loads, and the numbers the browser shows —
//! after the page's own script has refreshed them — equal `coordctl status --json` read
//! from the database at that moment; the overview changes by itself as jobs complete.
//! The results page draws the report's figures of every result once it has caught up.
//! A screenshot of each page is kept under `target/screenshots/browser/`.
//!
//! Skipped with a message where Chromium is not installed, unless
//! `GOODBODY_REQUIRE_BROWSER=1` (which `.ci/run` sets, after installing it).

use std::io::BufRead;
use std::path::Path;
use std::time::{Duration, Instant};

use goodbody_tests::webdriver::{screenshot_dir, unavailable, Browser};
use goodbody_tests::*;
use serde_json::Value;

const TOKEN: &str = "browser-secret-51c9-0a1b2c3d4e5f";

/// A sweep of two designs and noop jobs slow enough (one worker, 40 × 0.75 s) for the
/// overview to be seen changing.
const CAMPAIGN: &str =
    "name = \"browse\"\nseed = 3\n[sim]\nsteps = 1500\n[noop]\ncount = 40\nmillis = 750\n\
                        [sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [0, 13]\n";

/// `coordctl status --json` of the run's database file.
fn status(db: &Path) -> Value {
    serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap()
}

/// The value at a dotted path of the status JSON as the dashboard prints it.
fn shown(st: &Value, path: &str) -> Option<String> {
    let mut v = st;
    for k in path.split('.') {
        v = match (k, v) {
            // `reasons.R`: the attempts of the entry whose reason is R.
            (_, Value::Array(items)) => &items.iter().find(|r| r["reason"] == k)?["attempts"],
            _ => v.get(k)?,
        };
    }
    v.as_u64().map(|n| n.to_string())
}

/// The numbers on the page (those that are whole numbers in the status JSON) that differ
/// from `st`, as (field, on the page, in the status).
fn differences(page: &[(String, String)], st: &Value) -> Vec<(String, String, Option<String>)> {
    page.iter()
        .filter(|(k, _)| {
            k.starts_with("jobs.")
                || k.starts_with("reasons.")
                || ["workers_alive", "preemptions", "expirations", "attempts"].contains(&k.as_str())
        })
        .filter_map(|(k, v)| {
            let want = shown(st, k);
            (want.as_deref() != Some(v.as_str())).then(|| (k.clone(), v.clone(), want))
        })
        .collect()
}

/// Waits until the page in `b` shows what the status says at that moment: the status is
/// read before and after the page, and the three must agree (the run goes on meanwhile).
fn agrees(b: &Browser, db: &Path, what: &str) -> Vec<(String, String)> {
    let started = Instant::now();
    loop {
        let before = status(db);
        let page = b.fields();
        let after = status(db);
        let diff = differences(&page, &after);
        if before["jobs"] == after["jobs"]
            && before["workers_alive"] == after["workers_alive"]
            && diff.is_empty()
        {
            return page;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "{what}: the browser shows {diff:?} against coordctl status"
        );
        std::thread::sleep(Duration::from_millis(700));
    }
}

fn done(page: &[(String, String)]) -> u64 {
    page.iter()
        .find(|(k, _)| k == "jobs.done")
        .and_then(|(_, v)| v.parse().ok())
        .expect("the overview shows jobs.done")
}

#[test]
fn every_page_in_a_real_browser_shows_what_status_shows_and_needs_the_token() {
    if let Some(why) = unavailable() {
        assert!(
            std::env::var("GOODBODY_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "GOODBODY_REQUIRE_BROWSER=1 but {why}"
        );
        eprintln!("browser test skipped: {why}");
        return;
    }
    let s = Scratch::new("browser");
    let shots = screenshot_dir("browser");
    let token = s.write_secret("token", &format!("{TOKEN}\n"));
    let campaign = s.write("browse.toml", CAMPAIGN);
    let web = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    // The browser is up before the campaign starts, and the refusals are checked after
    // it ends, so that how long Chromium takes to start never eats the running campaign.
    let b = Browser::start(&s.path("profile"), 1280, 1400);
    let (child, said, err) = coordctl_until(
        &[
            "run",
            campaign.to_str().unwrap(),
            "--out",
            s.path("out").to_str().unwrap(),
            "--workers",
            "1",
            "--quiet",
            "--http-listen",
            &web,
            "--token-file",
            token.to_str().unwrap(),
        ],
        "dashboard on http://",
        Duration::from_secs(60),
    );
    let mut run = KillOnDrop(child);
    let serving = Instant::now();
    let lines = std::thread::spawn(move || err.lines().map_while(Result::ok).collect::<Vec<_>>());
    let db = s.path("out/campaign.db");
    let base = format!("http://{web}");

    // Without a session the overview sends the browser to the login form; the right
    // token, through the form, lands on the overview.
    b.goto(&format!("{base}/"));
    assert!(
        b.url().ends_with("/login"),
        "/ without the token lands on the login form: {}",
        b.url()
    );
    b.type_into("input[type=password]", TOKEN);
    b.click("button[type=submit]");
    wait_for(
        "the login to land on the overview",
        Duration::from_secs(20),
        || (b.url() == format!("{base}/")).then_some(()),
    );
    let cookie = b.run("return document.cookie;");
    assert_eq!(
        cookie.as_str(),
        Some(""),
        "the session cookie is HttpOnly: no script sees it"
    );

    // The overview while the campaign runs: what status says, and changing by itself.
    let first = agrees(&b, &db, "the overview while running");
    b.screenshot(&shots.join("overview-running.png"));
    let done_then = done(&first);
    eprintln!(
        "the overview read {:.1} s after the dashboard started: {done_then} done",
        serving.elapsed().as_secs_f64()
    );
    let total: u64 = status(&db)["jobs"]
        .as_object()
        .unwrap()
        .values()
        .filter_map(Value::as_u64)
        .sum();
    assert!(
        done_then < total,
        "the campaign is still running ({done_then} of {total} done {:.1} s after the \
         dashboard started): lengthen it",
        serving.elapsed().as_secs_f64()
    );
    wait_for(
        "the overview to change without a reload",
        Duration::from_secs(60),
        || (done(&b.fields()) > done_then).then_some(()),
    );
    assert_eq!(
        b.url(),
        format!("{base}/"),
        "the page refreshed itself in place"
    );

    // Every page loads, shows no error, and agrees with the status of the moment.
    for (path, name) in [
        ("/workers", "workers"),
        ("/failures", "failures"),
        ("/results", "results-running"),
    ] {
        b.goto(&format!("{base}{path}"));
        assert_eq!(
            b.run("return document.querySelectorAll('.error').length;")
                .as_u64(),
            Some(0),
            "{path}: {}",
            b.text()
        );
        agrees(&b, &db, path);
        b.screenshot(&shots.join(format!("{name}.png")));
        if path == "/workers" {
            let rows = b.run("return document.querySelectorAll('[data-worker]').length;");
            assert_eq!(rows.as_u64(), Some(1), "one local worker");
        }
    }
    // One job's attempts (its numbers are the job's own, not the campaign's).
    b.goto(&format!("{base}/jobs/1"));
    assert_eq!(
        b.run("return document.querySelectorAll('.error').length;")
            .as_u64(),
        Some(0),
        "/jobs/1: {}",
        b.text()
    );
    let attempts =
        b.run("return document.querySelectorAll('table[data-table=attempts] tbody tr').length;");
    assert!(
        attempts.as_u64() >= Some(1),
        "job 1's attempts are listed: {}",
        b.text()
    );
    b.screenshot(&shots.join("job.png"));

    // After the campaign: the finished numbers, and the API in the browser as status.
    wait_for("the campaign to finish", Duration::from_secs(120), || {
        (status(&db)["jobs"]["pending"] == 0 && status(&db)["jobs"]["leased"] == 0).then_some(())
    });
    b.goto(&format!("{base}/jobs/1"));
    assert!(
        b.fields()
            .contains(&("state".to_string(), "done".to_string())),
        "job 1 is done: {}",
        b.text()
    );
    b.goto(&format!("{base}/"));
    let last = agrees(&b, &db, "the overview after the campaign");
    assert_eq!(done(&last), total, "all done");
    b.screenshot(&shots.join("overview-done.png"));
    // The results page: the report's figures of every result, once caught up.
    b.goto(&format!("{base}/results"));
    wait_for(
        "the results page to draw every result",
        Duration::from_secs(30),
        || {
            let drawn = b
                .fields()
                .into_iter()
                .find(|(k, _)| k == "results.drawn")?
                .1;
            (drawn == total.to_string()).then_some(())
        },
    );
    let svgs = b
        .run("return document.querySelectorAll('figure svg').length;")
        .as_u64()
        .unwrap_or(0);
    assert!(
        svgs >= 2,
        "the sweep's map and its scatter are drawn: {}",
        b.text()
    );
    let text = b.text();
    assert!(
        text.contains("M_L and M_CI over the sensor positions") && text.contains("designs swept"),
        "{text}"
    );
    b.screenshot(&shots.join("results.png"));
    b.goto(&format!("{base}/api/status"));
    let api: Value = serde_json::from_str(&b.text())
        .unwrap_or_else(|e| panic!("/api/status in the browser ({e}): {}", b.text()));
    let st = status(&db);
    assert_eq!(api["jobs"], st["jobs"], "/api/status in the browser");
    assert_eq!(api["reasons"], st["reasons"]);

    // Logging out through the page's button ends the session.
    b.goto(&format!("{base}/"));
    b.click("header form button[type=submit]");
    wait_for(
        "the logout to land on the login form",
        Duration::from_secs(20),
        || b.url().ends_with("/login").then_some(()),
    );
    // Without the token (after logging out): every page and the API are refused, and
    // nothing is shown.
    for path in ["/", "/workers", "/failures", "/jobs/1"] {
        b.goto(&format!("{base}{path}"));
        assert!(
            b.url().ends_with("/login"),
            "{path} without the token lands on the login form: {}",
            b.url()
        );
        assert!(b.fields().is_empty(), "{path}: no number without the token");
    }
    b.screenshot(&shots.join("login.png"));
    b.goto(&format!("{base}/api/status"));
    let refused = b.text();
    assert!(
        !refused.contains("\"jobs\"") && !refused.contains("workers_alive"),
        "/api/status without the token: {refused}"
    );
    // A wrong token: still the form, with the refusal said.
    b.goto(&format!("{base}/login"));
    b.type_into("input[type=password]", "not-the-token");
    b.click("button[type=submit]");
    assert!(
        b.fields().is_empty() && b.text().contains("Log in"),
        "a wrong token: {}",
        b.text()
    );
    drop(b);

    signal(&run.0, libc::SIGINT);
    assert!(
        wait_exit(&mut run.0, Duration::from_secs(30)).success(),
        "Ctrl-C ends coordctl run"
    );
    let said: Vec<String> = said.into_iter().chain(lines.join().unwrap()).collect();
    assert!(
        !said.iter().any(|l| l.contains(TOKEN)),
        "the token is never printed: {said:?}"
    );
    eprintln!("screenshots in {}", shots.display());
}
