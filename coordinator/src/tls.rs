//! TLS for the HTTP listeners (the dashboard; gRPC has tonic's own): the coordinator's
//! `--tls-cert`/`--tls-key` made into a rustls configuration with the ring provider,
//! the one tonic is built with. The dashboard's login sends the token in its body, so
//! off loopback it goes over TLS unless the operator says `--insecure-http`
//! (issue 28, finding 5).

use std::sync::Arc;

pub use rustls::ServerConfig as TlsConfig;
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};

/// A TLS server configuration from a PEM certificate chain and private key; the error
/// names which of the two is wrong.
pub fn server_config(cert_pem: &[u8], key_pem: &[u8]) -> Result<Arc<rustls::ServerConfig>, String> {
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(cert_pem)
        .collect::<Result<_, _>>()
        .map_err(|e| format!("--tls-cert: not a PEM certificate chain ({e})"))?;
    if certs.is_empty() {
        return Err("--tls-cert: no certificate in the file".into());
    }
    let key = PrivateKeyDer::from_pem_slice(key_pem)
        .map_err(|e| format!("--tls-key: not a PEM private key ({e})"))?;
    // The one provider built in (ring, as tonic's TLS is built).
    let mut config = rustls::ServerConfig::builder()
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .map_err(|e| format!("--tls-cert/--tls-key do not make a TLS identity: {e}"))?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Arc::new(config))
}
