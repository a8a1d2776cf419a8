//! A real browser for the dashboard tests: Debian's Chromium, headless, driven through
//! ChromeDriver's W3C WebDriver protocol (JSON over HTTP, spoken here with the plain
//! client of [`crate::http`]). The page is what Chromium made of it — scripts run,
//! `<main>` refreshed in place — not the HTML the server sent.
//!
//! Chromium starts with a fresh profile and every background connection off (the
//! machines' network is closed; without those flags it keeps trying to reach Google).

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::http::send;

/// The W3C name of an element reference in a WebDriver answer.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

/// Where Debian puts the browser and its driver (packages chromium, chromium-driver).
pub const CHROMIUM: &str = "/usr/bin/chromium";
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// Why the browser tests cannot run here, if they cannot: the packages are missing.
pub fn unavailable() -> Option<String> {
    [CHROMIUM, CHROMEDRIVER]
        .iter()
        .find(|p| !Path::new(p).exists())
        .map(|p| format!("{p} is missing (apt-get install chromium chromium-driver; .ci/run does)"))
}

/// One headless Chromium session; the driver and the browser end when it is dropped.
pub struct Browser {
    driver: Child,
    addr: String,
    session: String,
    _profile: PathBuf,
}

impl Browser {
    /// Starts ChromeDriver on a free port and opens a session of a `width`×`height`
    /// window, the profile in `profile` (a fresh folder).
    pub fn start(profile: &Path, width: u32, height: u32) -> Browser {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let mut driver = Command::new(CHROMEDRIVER)
            .args([format!("--port={port}"), "--allowed-ips=127.0.0.1".into()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{CHROMEDRIVER}: {e}"));
        let mut out = BufReader::new(driver.stdout.take().unwrap());
        let mut line = String::new();
        let started = Instant::now();
        while !line.contains("started successfully") {
            line.clear();
            if out.read_line(&mut line).unwrap_or(0) == 0
                || started.elapsed() > Duration::from_secs(30)
            {
                let _ = driver.kill();
                panic!("chromedriver did not start: {line}");
            }
        }
        // Its later output is not read: let a thread drain it.
        std::thread::spawn(move || for _ in out.lines() {});
        let addr = format!("127.0.0.1:{port}");
        let args = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-extensions",
            "--hide-scrollbars",
        ]
        .iter()
        .map(|a| a.to_string())
        .chain([
            format!("--window-size={width},{height}"),
            format!("--user-data-dir={}", profile.display()),
        ])
        .collect::<Vec<_>>();
        let caps = json!({"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {"binary": CHROMIUM, "args": args}}}});
        let mut b = Browser {
            driver,
            addr,
            session: String::new(),
            _profile: profile.to_path_buf(),
        };
        let v = b.call("POST", "/session", Some(caps));
        b.session = v["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {v}"))
            .to_string();
        b
    }

    /// One WebDriver command; its `value`, or a panic naming the driver's error.
    fn call(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        self.try_call(method, path, body)
            .unwrap_or_else(|e| panic!("chromedriver {method} {path}: {e}"))
    }

    /// One WebDriver command; its `value`, or the driver's error.
    fn try_call(&self, method: &str, path: &str, body: Option<Value>) -> Result<Value, String> {
        let text = body.map(|b| b.to_string());
        let a = send(
            &self.addr,
            method,
            path,
            &[],
            text.as_deref().map(|t| ("application/json", t)),
        );
        let v: Value =
            serde_json::from_str(&a.body).map_err(|e| format!("{} ({e}): {}", a.status, a.body))?;
        if a.status != 200 {
            return Err(format!(
                "{} {}: {}",
                a.status, v["value"]["error"], v["value"]["message"]
            ));
        }
        Ok(v["value"].clone())
    }

    /// Does `act` to the element matching `selector`, looked up again while the page is
    /// being replaced (a form just submitted: the element found may belong to the page
    /// that is going away).
    fn on_element(&self, selector: &str, act: impl Fn(&str) -> Result<Value, String>) -> Value {
        let started = Instant::now();
        loop {
            let found = self.try_call(
                "POST",
                &self.at("/element"),
                Some(json!({"using": "css selector", "value": selector})),
            );
            let done = found
                .and_then(|v| {
                    v[ELEMENT]
                        .as_str()
                        .map(str::to_string)
                        .ok_or_else(|| format!("no element in {v}"))
                })
                .and_then(|e| act(&e));
            match done {
                Ok(v) => return v,
                Err(e) if started.elapsed() > Duration::from_secs(20) => panic!("{selector}: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
    }

    fn at(&self, rest: &str) -> String {
        format!("/session/{}{rest}", self.session)
    }

    /// Loads `url` and waits for the document to load.
    pub fn goto(&self, url: &str) {
        self.call("POST", &self.at("/url"), Some(json!({ "url": url })));
    }

    /// The address the browser is on (after redirects).
    pub fn url(&self) -> String {
        self.call("GET", &self.at("/url"), None)
            .as_str()
            .unwrap_or_default()
            .to_string()
    }

    /// Runs `script` (a function body; `return` gives the value) in the page.
    pub fn run(&self, script: &str) -> Value {
        self.call(
            "POST",
            &self.at("/execute/sync"),
            Some(json!({ "script": script, "args": [] })),
        )
    }

    /// The page's text as the browser renders it.
    pub fn text(&self) -> String {
        self.run("return document.body ? document.body.innerText : '';")
            .as_str()
            .unwrap_or_default()
            .to_string()
    }

    /// Every `data-field` element of the page as rendered now: (name, text).
    pub fn fields(&self) -> Vec<(String, String)> {
        let v = self.run("return Array.from(document.querySelectorAll('[data-field]')).map(e => [e.getAttribute('data-field'), e.textContent]);");
        v.as_array()
            .map(|a| {
                a.iter()
                    .map(|p| {
                        (
                            p[0].as_str().unwrap_or_default().to_string(),
                            p[1].as_str().unwrap_or_default().to_string(),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Types `text` into the element matching `selector`.
    pub fn type_into(&self, selector: &str, text: &str) {
        self.on_element(selector, |e| {
            self.try_call(
                "POST",
                &self.at(&format!("/element/{e}/value")),
                Some(json!({ "text": text })),
            )
        });
    }

    /// Clicks the element matching `selector`.
    pub fn click(&self, selector: &str) {
        self.on_element(selector, |e| {
            self.try_call(
                "POST",
                &self.at(&format!("/element/{e}/click")),
                Some(json!({})),
            )
        });
    }

    /// Writes a PNG of the window to `path`.
    pub fn screenshot(&self, path: &Path) {
        let v = self.call("GET", &self.at("/screenshot"), None);
        let png = base64(v.as_str().expect("a base64 screenshot"));
        assert!(png.starts_with(b"\x89PNG"), "the screenshot is a PNG");
        std::fs::write(path, png).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !self.session.is_empty() && TcpStream::connect(&self.addr).is_ok() {
            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                send(&self.addr, "DELETE", &self.at(""), &[], None)
            }));
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Standard base64 (with padding) decoded.
fn base64(text: &str) -> Vec<u8> {
    let digit = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for d in text.bytes().filter_map(digit) {
        acc = (acc << 6) | d;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    out
}

/// Where a test keeps its screenshots: `target/screenshots/NAME/` beside the test
/// executables (build output, never committed), emptied first.
pub fn screenshot_dir(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let target = exe
        .ancestors()
        .find(|d| d.file_name().is_some_and(|n| n == "target"))
        .map(Path::to_path_buf);
    let dir = target
        .unwrap_or_else(std::env::temp_dir)
        .join("screenshots")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_decodes() {
        assert_eq!(super::base64("aGVsbG8gd29ybGQ="), b"hello world");
        assert_eq!(super::base64("iVBORw=="), b"\x89PNG");
    }
}
