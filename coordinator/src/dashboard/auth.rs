//! Who may see the dashboard. With a token (always, off a loopback address) every page
//! and the API need either a session cookie — set by the login form, HttpOnly so that no
//! script reads it, SameSite=Strict so that no other site's page sends it — or an
//! `Authorization: Bearer` header. A session is a random id kept in memory, never the
//! token itself: the token travels once, in the login form's body, and is never put in
//! a URL, a cookie or a log. Without a token (a local campaign on loopback) the gate is
//! open.

use std::collections::VecDeque;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::Form;

use super::{html, Dashboard};
use crate::token::{constant_time_eq, Check, Guesses};

/// The session cookie's name.
const COOKIE: &str = "goodbody_session";
/// Sessions kept; the oldest is forgotten beyond this.
const MAX_SESSIONS: usize = 1024;
/// How long a wrong token is answered after (a brake on guessing).
const WRONG_TOKEN_DELAY: Duration = Duration::from_millis(250);

/// Whether a dashboard may listen on `addr`: off a loopback address only with a token,
/// and only over TLS unless `insecure_http` (the login sends the token in its body).
pub fn may_serve(
    addr: SocketAddr,
    token: Option<&str>,
    tls: bool,
    insecure_http: bool,
) -> Result<(), String> {
    if addr.ip().is_loopback() {
        return Ok(());
    }
    if token.is_none() {
        return Err(format!(
            "refusing to serve the dashboard on non-loopback address {addr} without a token (--token-file or GOODBODY_TOKEN)"
        ));
    }
    if !tls && !insecure_http {
        return Err(format!(
            "refusing to serve the dashboard on non-loopback address {addr} over plain HTTP: its login would send the token in clear text; give --tls-cert and --tls-key, or --insecure-http on a network you trust"
        ));
    }
    Ok(())
}

/// A session's whole life: a login lasts a working day at most.
pub(super) const SESSION_LIFETIME: Duration = Duration::from_secs(12 * 3600);
/// A session unused this long is forgotten (the pages refresh every 3 s while open).
pub(super) const SESSION_IDLE: Duration = Duration::from_secs(3600);

/// One login's session: its random id, when it was made and when last used.
struct Session {
    id: String,
    born: Instant,
    used: Instant,
}

/// The token, the sessions it opened, and the guess brake shared with the rest of the
/// coordinator.
pub(super) struct Gate {
    token: Option<Vec<u8>>,
    /// The dashboard's own token (`--dashboard-token-file`): opens the dashboard, which
    /// only reads, and nothing else.
    viewer: Option<Vec<u8>>,
    /// Whether the dashboard is served over TLS (its cookie is then `Secure`).
    pub(super) secure: bool,
    sessions: Mutex<VecDeque<Session>>,
    guesses: Arc<Guesses>,
}

/// What the gate says of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Verdict {
    /// Let in.
    Admitted,
    /// No token, a wrong one, or no live session.
    Refused,
    /// Too many wrong tokens from its address lately.
    TooMany,
}

impl Gate {
    pub(super) fn new(token: Option<String>) -> Self {
        Self {
            token: token.map(String::into_bytes),
            viewer: None,
            secure: false,
            sessions: Mutex::new(VecDeque::new()),
            guesses: Arc::new(Guesses::default()),
        }
    }

    pub(super) fn set_guesses(&mut self, guesses: Arc<Guesses>) {
        self.guesses = guesses;
    }

    pub(super) fn set_viewer(&mut self, viewer: Option<String>) {
        self.viewer = viewer.map(String::into_bytes);
    }

    pub(super) fn is_open(&self) -> bool {
        self.token.is_none()
    }

    fn check_token(&self, peer: Option<IpAddr>, given: &[u8], now: Instant) -> Verdict {
        let Some(token) = self.token.as_deref() else {
            return Verdict::Admitted;
        };
        let candidates: Vec<&[u8]> = std::iter::once(token)
            .chain(self.viewer.as_deref())
            .collect();
        match self.guesses.check_any(peer, given, &candidates, now) {
            Check::Right => Verdict::Admitted,
            Check::Wrong => Verdict::Refused,
            Check::TooMany => Verdict::TooMany,
        }
    }

    fn session_of(headers: &HeaderMap) -> Option<String> {
        headers
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(';'))
            .find_map(|c| {
                let (name, value) = c.trim().split_once('=')?;
                (name == COOKIE).then(|| value.to_string())
            })
    }

    /// Whether a request carries the token (bearer) or a live session, at `now`.
    pub(super) fn admits(
        &self,
        headers: &HeaderMap,
        peer: Option<IpAddr>,
        now: Instant,
    ) -> Verdict {
        if self.is_open() {
            return Verdict::Admitted;
        }
        if let Some(bearer) = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
        {
            return self.check_token(peer, bearer.as_bytes(), now);
        }
        let Some(id) = Self::session_of(headers) else {
            return Verdict::Refused;
        };
        let mut sessions = self.sessions.lock().expect("sessions lock");
        sessions.retain(|s| {
            now.saturating_duration_since(s.born) < SESSION_LIFETIME
                && now.saturating_duration_since(s.used) < SESSION_IDLE
        });
        match sessions
            .iter_mut()
            .find(|s| constant_time_eq(s.id.as_bytes(), id.as_bytes()))
        {
            Some(s) => {
                s.used = now;
                Verdict::Admitted
            }
            None => Verdict::Refused,
        }
    }

    pub(super) fn new_session(&self, now: Instant) -> std::io::Result<String> {
        let id = crate::token::random_secret()?;
        let mut sessions = self.sessions.lock().expect("sessions lock");
        if sessions.len() >= MAX_SESSIONS {
            sessions.pop_front();
        }
        sessions.push_back(Session {
            id: id.clone(),
            born: now,
            used: now,
        });
        Ok(id)
    }

    fn end_session(&self, headers: &HeaderMap) {
        if let Some(id) = Self::session_of(headers) {
            self.sessions
                .lock()
                .expect("sessions lock")
                .retain(|s| s.id != id);
        }
    }
}

/// The peer address `http.rs` puts on every request.
fn peer_in(extensions: &axum::http::Extensions) -> Option<IpAddr> {
    extensions
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip())
}

fn too_many() -> Response {
    (
        StatusCode::TOO_MANY_REQUESTS,
        [(header::RETRY_AFTER, "1")],
        "too many wrong tokens from this address; try again in a second\n",
    )
        .into_response()
}

/// The gate in front of every page and the API: pages send a visitor without a session
/// to the login form, the API answers 401.
pub(super) async fn require(State(d): State<Arc<Dashboard>>, req: Request, next: Next) -> Response {
    match d
        .gate
        .admits(req.headers(), peer_in(req.extensions()), Instant::now())
    {
        Verdict::Admitted => return next.run(req).await,
        Verdict::TooMany => return too_many(),
        Verdict::Refused => {}
    }
    if req.uri().path().starts_with("/api/") {
        let body = serde_json::json!({ "error": "the dashboard needs the campaign's token (Authorization: Bearer ...)" });
        return (
            StatusCode::UNAUTHORIZED,
            [(header::WWW_AUTHENTICATE, "Bearer")],
            axum::Json(body),
        )
            .into_response();
    }
    Redirect::to("/login").into_response()
}

/// The login form's fields.
#[derive(serde::Deserialize)]
pub(super) struct Login {
    token: String,
}

/// `GET /login`.
pub(super) async fn form(State(d): State<Arc<Dashboard>>) -> Response {
    if d.gate.is_open() {
        return Redirect::to("/").into_response();
    }
    Html(html::login_page(None)).into_response()
}

/// `POST /login`: the token from the form's body; a session cookie if it is right.
pub(super) async fn login(
    State(d): State<Arc<Dashboard>>,
    extensions: axum::http::Extensions,
    Form(login): Form<Login>,
) -> Response {
    if d.gate.is_open() {
        return Redirect::to("/").into_response();
    }
    let now = Instant::now();
    let verdict = d
        .gate
        .check_token(peer_in(&extensions), login.token.trim().as_bytes(), now);
    if verdict == Verdict::TooMany {
        return too_many();
    }
    if verdict == Verdict::Refused {
        tokio::time::sleep(WRONG_TOKEN_DELAY).await;
        return (
            StatusCode::UNAUTHORIZED,
            Html(html::login_page(Some("That is not the campaign's token."))),
        )
            .into_response();
    }
    match d.gate.new_session(now) {
        Ok(id) => {
            let cookie = format!(
                "{COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/; Max-Age={}{}",
                SESSION_LIFETIME.as_secs(),
                if d.gate.secure { "; Secure" } else { "" }
            );
            ([(header::SET_COOKIE, cookie)], Redirect::to("/")).into_response()
        }
        Err(e) => (
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("no session could be made: {e}"),
        )
            .into_response(),
    }
}

/// `POST /logout`: forgets the session and clears the cookie.
pub(super) async fn logout(State(d): State<Arc<Dashboard>>, headers: HeaderMap) -> Response {
    d.gate.end_session(&headers);
    let cookie = format!("{COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0");
    ([(header::SET_COOKIE, cookie)], Redirect::to("/login")).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cookie(id: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::COOKIE, format!("{COOKIE}={id}").parse().unwrap());
        h
    }

    #[test]
    fn sessions_end_after_an_idle_hour_or_a_working_day() {
        let gate = Gate::new(Some("a-token-of-twenty-two-chars".into()));
        let t0 = Instant::now();
        let idle = gate.new_session(t0).unwrap();
        let busy = gate.new_session(t0).unwrap();
        let half_hour = Duration::from_secs(1800);
        assert_eq!(
            gate.admits(&cookie(&idle), None, t0 + half_hour),
            Verdict::Admitted
        );
        // Used every half hour, a session lives until its twelfth hour...
        let mut t = t0;
        while t + half_hour < t0 + SESSION_LIFETIME {
            t += half_hour;
            assert_eq!(gate.admits(&cookie(&busy), None, t), Verdict::Admitted);
        }
        // ...and not past it.
        assert_eq!(
            gate.admits(&cookie(&busy), None, t0 + SESSION_LIFETIME),
            Verdict::Refused
        );
        // The other, unused since its half hour, was forgotten an hour later.
        assert_eq!(
            gate.admits(&cookie(&idle), None, t0 + half_hour + SESSION_IDLE),
            Verdict::Refused
        );
        assert_eq!(gate.admits(&cookie("forged"), None, t0), Verdict::Refused);
    }
}
