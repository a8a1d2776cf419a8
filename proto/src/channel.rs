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
    Ok(ep.connect_lazy())
}
