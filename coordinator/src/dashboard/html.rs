//! The dashboard's HTML: the page frame every page shares, escaping, the login page,
//! and the embedded style sheet and script.

use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};

const CSS: &str = include_str!("assets/dashboard.css");
const JS: &str = include_str!("assets/dashboard.js");

/// Text made safe for HTML element content and attribute values.
pub(super) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// The pages of the navigation bar: path and title.
const NAV: [(&str, &str); 4] = [
    ("/", "Overview"),
    ("/workers", "Workers"),
    ("/failures", "Failures"),
    ("/results", "Results"),
];

/// A whole page: `body` inside the frame, `current` marking its navigation entry. The
/// script refreshes `<main>` every few seconds.
pub(super) fn page(title: &str, current: &str, body: &str) -> Html<String> {
    let nav: String = NAV
        .iter()
        .map(|(path, name)| {
            let here = if *path == current {
                " aria-current=\"page\""
            } else {
                ""
            };
            format!("<a href=\"{path}\"{here}>{name}</a>")
        })
        .collect();
    Html(format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t} · goodbody</title>\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <link rel=\"stylesheet\" href=\"/assets/dashboard.css\"><script src=\"/assets/dashboard.js\" defer></script></head>\
         <body><header><strong>goodbody</strong><nav>{nav}</nav>\
         <form method=\"post\" action=\"/logout\"><button type=\"submit\">Log out</button></form></header>\
         <main data-refresh=\"3000\"><h1>{t}</h1>{body}</main></body></html>\n",
        t = escape(title)
    ))
}

/// The login page, with an error line when a token was refused.
pub(super) fn login_page(error: Option<&str>) -> String {
    let error = error
        .map(|e| format!("<p class=\"error\" role=\"alert\">{}</p>", escape(e)))
        .unwrap_or_default();
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Log in · goodbody</title>\
         <link rel=\"stylesheet\" href=\"/assets/dashboard.css\"></head><body><main class=\"login\"><h1>goodbody</h1>\
         <p>This campaign's dashboard needs its token (the coordinator's <code>--token-file</code>).</p>{error}\
         <form method=\"post\" action=\"/login\"><label>Token <input type=\"password\" name=\"token\" autocomplete=\"current-password\" required autofocus></label>\
         <button type=\"submit\">Log in</button></form></main></body></html>\n"
    )
}

/// `GET /assets/dashboard.css`.
pub(super) async fn css() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/css; charset=utf-8"),
            (header::CACHE_CONTROL, "max-age=300"),
        ],
        CSS,
    )
        .into_response()
}

/// `GET /assets/dashboard.js`.
pub(super) async fn js() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            (header::CACHE_CONTROL, "max-age=300"),
        ],
        JS,
    )
        .into_response()
}

/// Anything else.
pub(super) async fn not_found() -> Response {
    (StatusCode::NOT_FOUND, Html("<!doctype html><title>Not found</title><p>No such page. <a href=\"/\">Overview</a></p>\n")).into_response()
}
