//! The web dashboard: a campaign's progress, its workers and its failures in a browser.
//! The coordinator serves it (`--http-listen`), so do `coordctl run --http-listen` and,
//! offline from a database file, `coordctl dashboard`; all three assemble it here.
//!
//! Why it is built this way:
//! - **It never slows the campaign.** It reads through a store of its own
//!   ([`Reader::open`]: read-only connections, never the writer's), and every page
//!   is a bounded query — lists are pages, aggregates are counts over an index
//!   (`store/views.rs`) — so a page costs the same at the paper's size as at a hundred
//!   jobs, and a dashboard left open for days cannot lock the database. What pages count
//!   is computed at most once a second however often they are fetched (`fresh.rs`), and
//!   the results page reads each result once (`results.rs`).
//! - **Nothing from the internet, no build step.** Server-rendered HTML; the one style
//!   sheet and the few lines of plain JavaScript that refresh a page are compiled into the
//!   binary (`assets/`). Cluster networks are often offline.
//! - **Read-only.** Only `GET` reaches the campaign's pages; the one `POST` is the login.
//! - **Browsers are told how to treat it** (`headers.rs`): a content security policy,
//!   no framing, no caching; a token-less dashboard answers only for loopback names, so
//!   DNS rebinding cannot read it.
//! - **The token guards it** whenever the campaign has one (`auth.rs`): a login form that
//!   sets an HttpOnly, SameSite=Strict session cookie, or a bearer header for scripts;
//!   the token is never put in a URL and never logged.

mod auth;
mod charts;
mod figures;
mod fresh;
mod headers;
mod html;
mod pages;
mod results;

use std::future::Future;
use std::sync::Arc;

use axum::routing::{get, post};
use axum::Router;
use tokio::net::TcpListener;

use crate::connections::{Capped, Limits};
use crate::lease::Clock;
use crate::millis::Millis;
use crate::store::Reader;

pub use self::auth::may_serve;
pub(crate) use self::fresh::Slot;

/// What the dashboard serves from.
pub struct Dashboard {
    store: Reader,
    clock: Arc<dyn Clock>,
    alive_within_ms: Millis,
    gate: auth::Gate,
    fresh: fresh::Fresh,
    live: results::Live,
    tls: Option<Arc<rustls::ServerConfig>>,
}

impl Dashboard {
    /// A dashboard over `store` (open it with [`Reader::open`]); `token` guards
    /// every page when set; workers count as alive when seen within `alive_within_ms`.
    pub fn new(
        store: Reader,
        token: Option<String>,
        clock: Arc<dyn Clock>,
        alive_within_ms: Millis,
    ) -> Self {
        Self {
            store,
            clock,
            alive_within_ms,
            gate: auth::Gate::new(token),
            fresh: fresh::Fresh::new(),
            live: results::Live::new(),
            tls: None,
        }
    }

    /// Wrong tokens counted in `guesses`, shared with the rest of a coordinator
    /// (`token::Guesses`); a dashboard on its own has its own.
    pub fn with_guesses(mut self, guesses: Arc<crate::token::Guesses>) -> Self {
        self.gate.set_guesses(guesses);
        self
    }

    /// Serves over TLS with `tls` (`crate::tls::server_config`); the session cookie is
    /// then `Secure`.
    pub fn with_tls(mut self, tls: Option<Arc<rustls::ServerConfig>>) -> Self {
        self.gate.secure = tls.is_some();
        self.tls = tls;
        self
    }

    /// Also admits `token`, the dashboard's own (`--dashboard-token-file`): viewers
    /// who hold it see every page and act on nothing, since nothing here acts.
    pub fn with_dashboard_token(mut self, token: Option<String>) -> Self {
        self.gate.set_viewer(token);
        self
    }
}

/// Every route: the pages and the API behind the gate, the login in front of it.
fn router(d: Arc<Dashboard>) -> Router {
    let guarded = Router::new()
        .route("/", get(pages::overview))
        .route("/workers", get(pages::workers))
        .route("/failures", get(pages::failures))
        .route("/results", get(results::results))
        .route("/jobs/{id}", get(pages::job))
        .route("/api/status", get(pages::api_status))
        .route_layer(axum::middleware::from_fn_with_state(
            d.clone(),
            auth::require,
        ));
    Router::new()
        .merge(guarded)
        .route("/login", get(auth::form).post(auth::login))
        .route("/logout", post(auth::logout))
        .route("/assets/dashboard.css", get(html::css))
        .route("/assets/dashboard.js", get(html::js))
        .fallback(html::not_found)
        .layer(axum::middleware::from_fn_with_state(
            d.clone(),
            headers::protect,
        ))
        .with_state(d)
}

/// Serves the dashboard on `listener` until `shutdown` resolves, with the HTTP
/// listener's connection cap and timeouts (`connections.rs`, `http.rs`).
pub async fn serve(
    listener: TcpListener,
    dashboard: Dashboard,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let listener = Capped::new(listener, Limits::http(crate::limits::open_files()));
    let tls = dashboard.tls.clone();
    crate::http::serve(listener, router(Arc::new(dashboard)), tls, shutdown).await;
    Ok(())
}
