//! Who may see the dashboard. With a token (always, off a loopback address) every page
//! and the API need either a session cookie — set by the login form, HttpOnly so that no
//! script reads it, SameSite=Strict so that no other site's page sends it — or an
//! `Authorization: Bearer` header. A session is a random id kept in memory, never the
//! token itself: the token travels once, in the login form's body, and is never put in
//! a URL, a cookie or a log. Without a token (a local campaign on loopback) the gate is
//! open.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::Form;

use super::{html, Dashboard};
use crate::token::constant_time_eq;

/// The session cookie's name.
const COOKIE: &str = "goodbody_session";
/// Sessions kept; the oldest is forgotten beyond this.
const MAX_SESSIONS: usize = 1024;
/// How long a wrong token is answered after (a brake on guessing).
const WRONG_TOKEN_DELAY: Duration = Duration::from_millis(250);

/// Whether a dashboard may listen on `addr`: off a loopback address only with a token.
pub fn may_serve(addr: SocketAddr, token: Option<&str>) -> Result<(), String> {
    if token.is_none() && !addr.ip().is_loopback() {
        return Err(format!(
            "refusing to serve the dashboard on non-loopback address {addr} without a token (--token-file or GOODBODY_TOKEN)"
        ));
    }
    Ok(())
}

/// The token and the sessions it opened.
pub(super) struct Gate {
    token: Option<Vec<u8>>,
    sessions: Mutex<VecDeque<String>>,
}

impl Gate {
    pub(super) fn new(token: Option<String>) -> Self {
        Self {
            token: token.map(String::into_bytes),
            sessions: Mutex::new(VecDeque::new()),
        }
    }

    pub(super) fn is_open(&self) -> bool {
        self.token.is_none()
    }

    fn token_is(&self, given: &[u8]) -> bool {
        self.token
            .as_deref()
            .is_some_and(|t| constant_time_eq(t, given))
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

    /// Whether a request carries the token (bearer) or a live session.
    fn admits(&self, headers: &HeaderMap) -> bool {
        if self.is_open() {
            return true;
        }
        if let Some(bearer) = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
        {
            return self.token_is(bearer.as_bytes());
        }
        match Self::session_of(headers) {
            Some(id) => self
                .sessions
                .lock()
                .expect("sessions lock")
                .iter()
                .any(|s| constant_time_eq(s.as_bytes(), id.as_bytes())),
            None => false,
        }
    }

    fn new_session(&self) -> std::io::Result<String> {
        let id = crate::token::random_secret()?;
        let mut sessions = self.sessions.lock().expect("sessions lock");
        if sessions.len() >= MAX_SESSIONS {
            sessions.pop_front();
        }
        sessions.push_back(id.clone());
        Ok(id)
    }

    fn end_session(&self, headers: &HeaderMap) {
        if let Some(id) = Self::session_of(headers) {
            self.sessions
                .lock()
                .expect("sessions lock")
                .retain(|s| *s != id);
        }
    }
}

/// The gate in front of every page and the API: pages send a visitor without a session
/// to the login form, the API answers 401.
pub(super) async fn require(State(d): State<Arc<Dashboard>>, req: Request, next: Next) -> Response {
    if d.gate.admits(req.headers()) {
        return next.run(req).await;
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
pub(super) async fn login(State(d): State<Arc<Dashboard>>, Form(login): Form<Login>) -> Response {
    if d.gate.is_open() {
        return Redirect::to("/").into_response();
    }
    if !d.gate.token_is(login.token.trim().as_bytes()) {
        tokio::time::sleep(WRONG_TOKEN_DELAY).await;
        return (
            StatusCode::UNAUTHORIZED,
            Html(html::login_page(Some("That is not the campaign's token."))),
        )
            .into_response();
    }
    match d.gate.new_session() {
        Ok(id) => {
            let cookie = format!("{COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/");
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
