//! The connections each listener accepts: how many at once, and how long one may stay
//! silent. A coordinator's descriptors are shared by every worker of a campaign, the
//! dashboard's browsers and the metrics scraper; without bounds, a few hundred idle or
//! slow ("slowloris") connections to one listener used up the process's descriptors
//! and made `coordctl status` time out (issue 28, finding 3). So:
//! - **each listener has a cap** ([`Limits::max`]): beyond it the listener stops
//!   accepting, and new connections wait in the kernel's backlog without holding a
//!   descriptor of ours, so one listener's flood never starves another's;
//! - **a connection that sends nothing is closed**: its first byte must come within
//!   [`Limits::first_byte`] (a gRPC client that never sends the HTTP/2 preface, a TCP
//!   connection opened and left), and later silences are bounded by [`Limits::idle`].
//!   On gRPC the server's HTTP/2 keepalive pings (`server.rs`) make a live worker's
//!   connection answer well within it; on HTTP, hyper's header-read timeout
//!   (`http.rs`) closes one that trickles its headers.
//!
//! The caps come from the open-files limit (`limits.rs` raises it first): most of it for
//! gRPC, small shares for the dashboard and metrics, and a reserve for the database.

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::{Instant, Sleep};

/// Descriptors kept back for the database, its WAL and logs.
const RESERVED_DESCRIPTORS: usize = 64;

/// Bounds on one listener's connections.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Connections open at once.
    pub max: usize,
    /// How long after accepting the first byte must arrive.
    pub first_byte: Duration,
    /// How long a connection may go without sending a byte once it has sent one.
    pub idle: Duration,
}

impl Limits {
    /// The gRPC listener's bounds: three quarters of the descriptors, at most 16,384;
    /// a minute of silence (the keepalive pings every 20 s).
    pub fn grpc(open_files: u64) -> Self {
        Self {
            max: share(open_files, 3, 4).min(16_384),
            first_byte: Duration::from_secs(10),
            idle: Duration::from_secs(60),
        }
    }

    /// The dashboard's bounds: an eighth of the descriptors, at most 128. Between
    /// requests hyper's 10 s head timeout (`http.rs`) closes a kept-alive connection;
    /// the minute of silence here is only the backstop, longer than any page takes to
    /// draw (the client sends nothing while it waits for its answer).
    pub fn http(open_files: u64) -> Self {
        Self {
            max: share(open_files, 1, 8).min(128),
            first_byte: Duration::from_secs(10),
            idle: Duration::from_secs(60),
        }
    }

    /// The metrics endpoint's bounds: a sixty-fourth of the descriptors, at most 16.
    pub fn metrics(open_files: u64) -> Self {
        Self {
            max: share(open_files, 1, 64).min(16),
            ..Self::http(open_files)
        }
    }
}

fn share(open_files: u64, num: usize, den: usize) -> usize {
    let usable = usize::try_from(open_files)
        .unwrap_or(usize::MAX)
        .saturating_sub(RESERVED_DESCRIPTORS);
    (usable / den * num).max(4)
}

/// A listener that accepts at most [`Limits::max`] connections at once.
pub struct Capped {
    listener: TcpListener,
    permits: Arc<Semaphore>,
    limits: Limits,
}

impl Capped {
    /// Caps `listener` by `limits`.
    pub fn new(listener: TcpListener, limits: Limits) -> Self {
        Self {
            listener,
            permits: Arc::new(Semaphore::new(limits.max)),
            limits,
        }
    }

    /// The next connection, once one of the cap's places is free. Accept errors (a
    /// descriptor shortage, a connection reset before it was taken) are logged and
    /// retried after a pause, never returned: they end no server.
    pub async fn accept(&self) -> Guarded {
        let permit = self
            .permits
            .clone()
            .acquire_owned()
            .await
            .expect("the semaphore is never closed");
        loop {
            match self.listener.accept().await {
                Ok((io, _)) => {
                    let _ = io.set_nodelay(true);
                    return Guarded::new(io, permit, self.limits);
                }
                Err(e) => {
                    tracing::warn!(error = %e, "accept failed; pausing");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        }
    }

    /// The accepted connections as a stream, for tonic's `serve_with_incoming`.
    pub fn into_stream(self) -> impl futures_util::Stream<Item = io::Result<Guarded>> {
        futures_util::stream::unfold(self, |capped| async move {
            let conn = capped.accept().await;
            Some((Ok(conn), capped))
        })
    }
}

/// An accepted connection that holds one of its listener's places until dropped, and
/// fails its reads once it has been silent too long (which closes it).
pub struct Guarded {
    io: TcpStream,
    _place: OwnedSemaphorePermit,
    limits: Limits,
    heard: bool,
    deadline: Pin<Box<Sleep>>,
}

impl Guarded {
    /// The address of the connection's other end.
    pub fn peer_addr(&self) -> Option<std::net::SocketAddr> {
        self.io.peer_addr().ok()
    }

    fn new(io: TcpStream, place: OwnedSemaphorePermit, limits: Limits) -> Self {
        Self {
            io,
            _place: place,
            limits,
            heard: false,
            deadline: Box::pin(tokio::time::sleep(limits.first_byte)),
        }
    }
}

impl AsyncRead for Guarded {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.io).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                if buf.filled().len() > before {
                    self.heard = true;
                    let next = Instant::now() + self.limits.idle;
                    self.deadline.as_mut().reset(next);
                }
                Poll::Ready(Ok(()))
            }
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => match self.deadline.as_mut().poll(cx) {
                Poll::Ready(()) => Poll::Ready(Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    if self.heard {
                        "the connection was silent too long"
                    } else {
                        "the connection sent nothing"
                    },
                ))),
                Poll::Pending => Poll::Pending,
            },
        }
    }
}

impl AsyncWrite for Guarded {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

impl tonic::transport::server::Connected for Guarded {
    type ConnectInfo = tonic::transport::server::TcpConnectInfo;

    fn connect_info(&self) -> Self::ConnectInfo {
        self.io.connect_info()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_leave_the_reserve_and_never_reach_zero() {
        assert_eq!(Limits::grpc(1_048_576).max, 16_384);
        assert_eq!(Limits::http(1_048_576).max, 128);
        assert_eq!(Limits::metrics(1_048_576).max, 16);
        // A login shell's 256: 192 usable.
        assert_eq!(Limits::grpc(256).max, 144);
        assert_eq!(Limits::http(256).max, 24);
        assert_eq!(Limits::metrics(256).max, 4);
        assert_eq!(Limits::grpc(10).max, 4);
    }
}
