//! Serving an axum router over HTTP/1.1 on a capped listener, for the dashboard and
//! the metrics endpoint. `axum::serve` sets no timer, so hyper's header-read timeout
//! never ran and a client that trickled its request one byte at a time held its
//! connection for as long as it liked (issue 28, finding 3). Here every connection gets
//! hyper's timer: the request head must arrive within [`HEAD_TIMEOUT`], which also
//! bounds how long a kept-alive connection waits for its next request, and the capped
//! listener (`connections.rs`) bounds how many there are and how long one may be
//! silent.
//!
//! Shutdown: when `shutdown` resolves, accepting stops and every open connection is
//! asked to finish its request in flight and close; `serve` returns when all have.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ConnectInfo;
use axum::Router;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::net::SocketAddr;
use tokio::sync::watch;
use tokio::task::JoinSet;

use crate::connections::Capped;

/// How long a request's head (request line and headers) may take to arrive.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

/// Serves one connection with hyper's timer until it ends or the server stops.
async fn serve_one<I>(
    io: I,
    service: TowerToHyperService<WithPeer>,
    mut stopping: watch::Receiver<bool>,
) where
    I: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let mut builder = http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(HEAD_TIMEOUT)
        .keep_alive(true);
    let served = builder.serve_connection(TokioIo::new(io), service);
    tokio::pin!(served);
    let stopped = tokio::select! {
        _ = served.as_mut() => false,
        _ = stopping.wait_for(|s| *s) => true,
    };
    if stopped {
        served.as_mut().graceful_shutdown();
        let _ = served.await;
    }
}

/// The router, with each request told its connection's peer address (axum's
/// `ConnectInfo`, which the token checks' guess brake keys on).
#[derive(Clone)]
struct WithPeer {
    router: Router,
    peer: Option<SocketAddr>,
}

impl<B> tower_service::Service<axum::http::Request<B>> for WithPeer
where
    Router: tower_service::Service<axum::http::Request<B>>,
{
    type Response = <Router as tower_service::Service<axum::http::Request<B>>>::Response;
    type Error = <Router as tower_service::Service<axum::http::Request<B>>>::Error;
    type Future = <Router as tower_service::Service<axum::http::Request<B>>>::Future;

    fn poll_ready(
        &mut self,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<(), Self::Error>> {
        tower_service::Service::<axum::http::Request<B>>::poll_ready(&mut self.router, cx)
    }

    fn call(&mut self, mut req: axum::http::Request<B>) -> Self::Future {
        if let Some(peer) = self.peer {
            req.extensions_mut().insert(ConnectInfo(peer));
        }
        self.router.call(req)
    }
}

/// Serves `router` on `listener`, over TLS when `tls` is given, until `shutdown`
/// resolves. A TLS handshake must finish within [`HEAD_TIMEOUT`].
pub async fn serve(
    listener: Capped,
    router: Router,
    tls: Option<Arc<rustls::ServerConfig>>,
    shutdown: impl Future<Output = ()>,
) {
    let tls = tls.map(tokio_rustls::TlsAcceptor::from);
    let (stop, stopping) = watch::channel(false);
    let mut open = JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        let conn = tokio::select! {
            conn = listener.accept() => conn,
            () = &mut shutdown => break,
        };
        let service = TowerToHyperService::new(WithPeer {
            router: router.clone(),
            peer: conn.peer_addr(),
        });
        let stopping = stopping.clone();
        let tls = tls.clone();
        open.spawn(async move {
            match tls {
                None => serve_one(conn, service, stopping).await,
                Some(acceptor) => {
                    match tokio::time::timeout(HEAD_TIMEOUT, acceptor.accept(conn)).await {
                        Ok(Ok(conn)) => serve_one(conn, service, stopping).await,
                        Ok(Err(e)) => tracing::debug!(error = %e, "TLS handshake failed"),
                        Err(_) => tracing::debug!("TLS handshake too slow"),
                    }
                }
            }
        });
        // Forget the connections that have ended, so the set holds only open ones.
        while open.try_join_next().is_some() {}
    }
    let _ = stop.send(true);
    while open.join_next().await.is_some() {}
}
