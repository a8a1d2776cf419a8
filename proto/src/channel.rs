//! The client end of a connection: a lazily connecting channel (with TLS when asked) and
//! the bearer-token interceptor. The worker and `coordctl` both connect through here.

use std::time::Duration;

use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Request, Status};

/// How long a connection attempt may take before the RPC fails as unavailable.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// The longest any RPC may wait for its answer (the worker sets shorter deadlines of its
/// own; `coordctl`'s exports of whole campaigns need the long one).
pub const RPC_TIMEOUT: Duration = Duration::from_secs(30);

/// Adds `authorization: Bearer <token>` to every request.
#[derive(Clone)]
pub struct BearerToken(Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>);

impl BearerToken {
    /// A token interceptor (no header when `None`).
    pub fn new(token: Option<&str>) -> anyhow::Result<Self> {
        match token {
            None => Ok(Self(None)),
            Some(t) => Ok(Self(Some(format!("Bearer {t}").parse().map_err(|_| {
                anyhow::anyhow!("the token contains characters not allowed in a header")
            })?))),
        }
    }
}

impl tonic::service::Interceptor for BearerToken {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert("authorization", v.clone());
        }
        Ok(req)
    }
}

/// A channel to the coordinator that connects lazily and reconnects by itself.
pub fn channel(url: &str, tls_ca: Option<&[u8]>) -> anyhow::Result<Channel> {
    Ok(endpoint(url, tls_ca)?.connect_lazy())
}

/// How often a followed channel reads its file again.
pub const FOLLOW_INTERVAL: Duration = Duration::from_millis(500);

/// A channel to whichever coordinator's URL `file` holds (as `coordinator --publish-url`
/// writes it, whole and by rename): the file is read again every [`FOLLOW_INTERVAL`],
/// and when the URL in it changes, requests go to the new one (the connection to the
/// old one is dropped). A file missing or empty for now leaves requests waiting, as for
/// a coordinator not yet up, until their deadlines. Spawns its reader on the current
/// Tokio runtime; it ends when the channel is dropped.
pub fn followed(file: &std::path::Path, tls_ca: Option<&[u8]>) -> anyhow::Result<Channel> {
    use tonic::transport::channel::Change;
    let (channel, changes) = Channel::balance_channel::<String>(4);
    let file = file.to_path_buf();
    let tls_ca = tls_ca.map(<[u8]>::to_vec);
    tokio::spawn(async move {
        let mut current: Option<String> = None;
        let mut warned = false;
        loop {
            let url = std::fs::read_to_string(&file)
                .ok()
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty());
            match url {
                Some(url) if current.as_ref() != Some(&url) => {
                    match endpoint(&url, tls_ca.as_deref()) {
                        Ok(ep) => {
                            if let Some(old) = current.take() {
                                if changes.send(Change::Remove(old)).await.is_err() {
                                    return;
                                }
                            }
                            tracing::info!(%url, file = %file.display(), "following the coordinator");
                            if changes.send(Change::Insert(url.clone(), ep)).await.is_err() {
                                return;
                            }
                            current = Some(url);
                        }
                        Err(e) if !warned => {
                            tracing::warn!(file = %file.display(), error = %e, "the coordinator file holds no usable URL");
                            warned = true;
                        }
                        Err(_) => {}
                    }
                }
                None if !warned && current.is_none() => {
                    tracing::warn!(file = %file.display(), "the coordinator file is missing or empty; waiting for it");
                    warned = true;
                }
                _ => {}
            }
            tokio::time::sleep(FOLLOW_INTERVAL).await;
            if changes.is_closed() {
                return;
            }
        }
    });
    Ok(channel)
}

/// The endpoint of a coordinator's URL, with the timeouts and TLS every channel uses.
fn endpoint(url: &str, tls_ca: Option<&[u8]>) -> anyhow::Result<Endpoint> {
    let mut ep = Endpoint::from_shared(url.to_string())
        .map_err(|e| anyhow::anyhow!("coordinator URL '{url}': {e}"))?
        .connect_timeout(CONNECT_TIMEOUT)
        .timeout(RPC_TIMEOUT)
        .tcp_nodelay(true);
    if url.starts_with("https://") || tls_ca.is_some() {
        let mut tls = ClientTlsConfig::new();
        if let Some(ca) = tls_ca {
            tls = tls.ca_certificate(Certificate::from_pem(ca));
        }
        ep = ep.tls_config(tls)?;
    }
    Ok(ep)
}
