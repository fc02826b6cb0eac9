//! TLS of `serve --tls-cert/--tls-key [--tls-client-ca]`, terminated by the server itself
//! (rustls, the ring provider tonic uses) rather than by tonic, so that `conn` can bound the
//! handshake in time and read the client certificate's subject once per connection.

use super::error::ServerError;
use super::options::TlsFiles;
use std::path::Path;
use std::sync::Arc;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};
use tokio_rustls::rustls::{self, RootCertStore, ServerConfig};

fn read(path: &Path, flag: &str) -> Result<Vec<u8>, ServerError> {
    std::fs::read(path).map_err(|e| ServerError::Startup(format!("{flag} {}: {e}", path.display())))
}

fn certs(path: &Path, flag: &str) -> Result<Vec<CertificateDer<'static>>, ServerError> {
    let bad = |m: String| ServerError::Startup(format!("{flag} {}: {m}", path.display()));
    let pem = read(path, flag)?;
    let certs = CertificateDer::pem_slice_iter(&pem)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(e.to_string()))?;
    if certs.is_empty() {
        return Err(bad("no PEM certificate in the file".into()));
    }
    Ok(certs)
}

/// The acceptor for the server's certificate and key, requiring a client certificate that
/// chains to `client_ca` when one is given. ALPN offers h2 (gRPC) and http/1.1 (gRPC-Web from a
/// browser).
pub fn acceptor(t: &TlsFiles) -> Result<TlsAcceptor, ServerError> {
    let bad = |m: String| ServerError::Startup(format!("TLS configuration: {m}"));
    let chain = certs(&t.cert, "--tls-cert")?;
    let key = PrivateKeyDer::from_pem_slice(&read(&t.key, "--tls-key")?)
        .map_err(|e| ServerError::Startup(format!("--tls-key {}: {e}", t.key.display())))?;
    // ring, the provider tonic's `tls-ring` builds already; rustls deprecates it for lacking
    // post-quantum key exchange, which aws-lc-rs (a C and cmake build) would add.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let builder = ServerConfig::builder_with_provider(provider.clone())
        .with_safe_default_protocol_versions()
        .map_err(|e| bad(e.to_string()))?;
    let builder = match &t.client_ca {
        Some(ca) => {
            let mut roots = RootCertStore::empty();
            for c in certs(ca, "--tls-client-ca")? {
                roots.add(c).map_err(|e| {
                    ServerError::Startup(format!("--tls-client-ca {}: {e}", ca.display()))
                })?;
            }
            let v = rustls::server::WebPkiClientVerifier::builder_with_provider(
                Arc::new(roots),
                provider,
            )
            .build()
            .map_err(|e| bad(e.to_string()))?;
            builder.with_client_cert_verifier(v)
        }
        None => builder.with_no_client_auth(),
    };
    let mut cfg = builder
        .with_single_cert(chain, key)
        .map_err(|e| bad(format!("--tls-cert and --tls-key: {e}")))?;
    cfg.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
    Ok(TlsAcceptor::from(Arc::new(cfg)))
}
