//! What every dashboard response carries, and which hosts a token-less dashboard answers
//! (issue 28, finding 10).
//!
//! Why: a browser treats a page by its headers. Without a content security policy an
//! injected script would run; without `frame-ancestors` another site could frame the
//! pages (clickjacking); without `nosniff` a browser may guess a type; without
//! `no-store` a shared machine keeps a campaign's pages in its cache. And a token-less
//! dashboard on loopback is reachable from any web page by DNS rebinding (a name the
//! attacker controls re-pointed at 127.0.0.1): only the `Host` header tells, so such a
//! dashboard answers loopback names only.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::Dashboard;

/// The policy: scripts, styles and forms from the dashboard itself only (inline styles
/// are allowed for the figures' SVG), never framed.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Whether `host` (a `Host` header: a name or address, maybe with a port) names this
/// machine's loopback interface.
pub(super) fn is_loopback_host(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        // [::1]:8080
        rest.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map_or(host, |(n, _)| n)
    };
    name.eq_ignore_ascii_case("localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Refuses a token-less dashboard's requests for other hosts, and adds the security
/// headers to every response.
pub(super) async fn protect(State(d): State<Arc<Dashboard>>, req: Request, next: Next) -> Response {
    if d.gate.is_open() {
        let host = req
            .headers()
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        if !is_loopback_host(host) {
            let mut r = (
                StatusCode::MISDIRECTED_REQUEST,
                "this dashboard has no token and answers only for localhost / 127.0.0.1\n",
            )
                .into_response();
            add_headers(&mut r);
            return r;
        }
    }
    let mut r = next.run(req).await;
    add_headers(&mut r);
    r
}

fn add_headers(r: &mut Response) {
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
}

#[cfg(test)]
mod tests {
    use super::is_loopback_host;

    #[test]
    fn loopback_hosts_are_told_from_others() {
        for h in [
            "localhost",
            "localhost:8080",
            "127.0.0.1:9",
            "127.5.0.1",
            "[::1]:80",
            "LOCALHOST",
        ] {
            assert!(is_loopback_host(h), "{h}");
        }
        for h in [
            "attacker.example",
            "attacker.example:8080",
            "10.0.0.1:80",
            "",
            "[::2]:1",
            "localhost.attacker.example",
        ] {
            assert!(!is_loopback_host(h), "{h}");
        }
    }
}
