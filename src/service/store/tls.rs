//! TLS to PostgreSQL, as libpq's `sslmode` and `sslrootcert` say (rustls).
//!
//! | `sslmode` | encrypted | certificate checked |
//! |---|---|---|
//! | `disable` | never | — |
//! | `allow`, `prefer` (default) | when the server offers TLS | no (with `sslrootcert`: its chain) |
//! | `require` | always | no (with `sslrootcert`: its chain) |
//! | `verify-ca` | always | its chain, to `sslrootcert` or the system's roots |
//! | `verify-full` | always | its chain and that it names the host |
//!
//! `sslrootcert` is a PEM file of CA certificates, or `system` for the system's roots. The
//! `postgres` client knows only `disable`, `prefer` and `require`, so the URL it sees has
//! `sslmode` mapped to those and no `sslrootcert`; the checks are rustls'.

use rustls::DigitallySignedStruct;
use rustls::client::WebPkiServerVerifier;
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use std::sync::Arc;
use tokio_postgres_rustls::MakeRustlsConnect;

/// How the server's certificate is checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verify {
    /// Encrypted, unchecked (libpq's `prefer` and `require`).
    Nothing,
    /// The chain to a trusted root, any name (`verify-ca`).
    Chain,
    /// The chain and the host name (`verify-full`).
    Full,
}

/// A URL for the `postgres` client, and the TLS it connects with.
pub struct Tls {
    pub url: String,
    pub connector: MakeRustlsConnect,
    pub verify: Verify,
}

/// Splits `sslmode`/`sslrootcert` off a `postgres://` URL (the key=value form passes
/// unchanged, with TLS as `prefer` and no check). Errors name the parameter.
pub fn parse(url: &str) -> Result<Tls, String> {
    if !(url.starts_with("postgres://") || url.starts_with("postgresql://")) {
        // key=value form: passed on as it is.
        return Ok(Tls {
            url: url.to_string(),
            connector: connector(Verify::Nothing, None)?,
            verify: Verify::Nothing,
        });
    }
    // The raw query, piece by piece: the client percent-decodes the rest itself (a form
    // serializer would turn `%20` into `+`, which it takes literally).
    let (base, query) = url.split_once('?').unwrap_or((url, ""));
    let decode = |v: &str| {
        url::form_urlencoded::parse(format!("v={v}").as_bytes())
            .next()
            .map_or_else(String::new, |(_, v)| v.into_owned())
    };
    let mut mode = "prefer".to_string();
    let mut root = None;
    let mut rest = Vec::new();
    for piece in query.split('&').filter(|p| !p.is_empty()) {
        match piece.split_once('=') {
            Some(("sslmode", v)) => mode = decode(v),
            Some(("sslrootcert", v)) => root = Some(decode(v)),
            _ => rest.push(piece.to_string()),
        }
    }
    let (client_mode, verify) = match mode.as_str() {
        "disable" => ("disable", Verify::Nothing),
        "allow" | "prefer" if root.is_some() => ("prefer", Verify::Chain),
        "allow" | "prefer" => ("prefer", Verify::Nothing),
        "require" if root.is_some() => ("require", Verify::Chain),
        "require" => ("require", Verify::Nothing),
        "verify-ca" => ("require", Verify::Chain),
        "verify-full" => ("require", Verify::Full),
        other => {
            return Err(format!(
                "sslmode `{other}` is not one of disable, allow, prefer, require, verify-ca, \
                 verify-full"
            ));
        }
    };
    rest.push(format!("sslmode={client_mode}"));
    Ok(Tls {
        url: format!("{base}?{}", rest.join("&")),
        connector: connector(verify, root.as_deref())?,
        verify,
    })
}

fn provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::aws_lc_rs::default_provider())
}

fn roots(file: Option<&str>) -> Result<rustls::RootCertStore, String> {
    let mut store = rustls::RootCertStore::empty();
    match file {
        None | Some("system") => {
            let found = rustls_native_certs::load_native_certs();
            for cert in found.certs {
                let _ = store.add(cert);
            }
            if store.is_empty() {
                return Err("sslrootcert: the system has no CA certificates (install \
                            ca-certificates, or give sslrootcert=FILE)"
                    .into());
            }
        }
        Some(path) => {
            use rustls::pki_types::pem::PemObject;
            let certs: Vec<CertificateDer> = CertificateDer::pem_file_iter(path)
                .map_err(|e| format!("sslrootcert {path}: {e}"))?
                .collect::<Result<_, _>>()
                .map_err(|e| format!("sslrootcert {path}: {e}"))?;
            if certs.is_empty() {
                return Err(format!("sslrootcert {path}: no PEM certificate in it"));
            }
            for cert in certs {
                store
                    .add(cert)
                    .map_err(|e| format!("sslrootcert {path}: {e}"))?;
            }
        }
    }
    Ok(store)
}

fn connector(verify: Verify, root: Option<&str>) -> Result<MakeRustlsConnect, String> {
    let builder = rustls::ClientConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("TLS: {e}"))?;
    let chain = match verify {
        Verify::Nothing => None,
        Verify::Chain | Verify::Full => Some(
            WebPkiServerVerifier::builder_with_provider(Arc::new(roots(root)?), provider())
                .build()
                .map_err(|e| format!("TLS: {e}"))?,
        ),
    };
    let config = match chain {
        Some(webpki) if verify == Verify::Full => {
            builder.with_webpki_verifier(webpki).with_no_client_auth()
        }
        chain => builder
            .dangerous()
            .with_custom_certificate_verifier(Arc::new(Lenient {
                chain,
                provider: provider(),
            }))
            .with_no_client_auth(),
    };
    Ok(MakeRustlsConnect::new(config))
}

/// libpq's `require` (no `chain`: the certificate taken as it comes) and `verify-ca` (the
/// chain must lead to a trusted root; the name is not checked). Either way the server's
/// signature on the handshake is checked.
#[derive(Debug)]
struct Lenient {
    chain: Option<Arc<WebPkiServerVerifier>>,
    provider: Arc<rustls::crypto::CryptoProvider>,
}

impl ServerCertVerifier for Lenient {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        intermediates: &[CertificateDer<'_>],
        server_name: &ServerName<'_>,
        ocsp: &[u8],
        now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        use rustls::{CertificateError, Error};
        let Some(chain) = &self.chain else {
            return Ok(ServerCertVerified::assertion());
        };
        match chain.verify_server_cert(end_entity, intermediates, server_name, ocsp, now) {
            Err(Error::InvalidCertificate(
                CertificateError::NotValidForName | CertificateError::NotValidForNameContext { .. },
            )) => Ok(ServerCertVerified::assertion()),
            other => other,
        }
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        let algorithms = &self.provider.signature_verification_algorithms;
        rustls::crypto::verify_tls12_signature(message, cert, dss, algorithms)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        let algorithms = &self.provider.signature_verification_algorithms;
        rustls::crypto::verify_tls13_signature(message, cert, dss, algorithms)
    }

    fn supported_verify_schemes(&self) -> Vec<rustls::SignatureScheme> {
        self.provider
            .signature_verification_algorithms
            .supported_schemes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sslmode_maps_to_the_clients_and_a_check() {
        let cases = [
            ("postgres://u@h/db", "prefer", Verify::Nothing),
            (
                "postgres://u@h/db?sslmode=disable",
                "disable",
                Verify::Nothing,
            ),
            (
                "postgres://u@h/db?sslmode=require",
                "require",
                Verify::Nothing,
            ),
            (
                "postgres://u@h/db?sslmode=verify-full",
                "require",
                Verify::Full,
            ),
            (
                "postgres://u@h/db?sslmode=verify-ca",
                "require",
                Verify::Chain,
            ),
        ];
        for (url, mode, verify) in cases {
            let t = parse(url).unwrap();
            assert!(
                t.url.contains(&format!("sslmode={mode}")),
                "{url}: {}",
                t.url
            );
            assert_eq!(t.verify, verify, "{url}");
        }
        // Other parameters stay as they are written.
        let t = parse("postgres://u@h/db?options=-c%20search_path%3Dx&sslmode=require").unwrap();
        assert_eq!(
            t.url,
            "postgres://u@h/db?options=-c%20search_path%3Dx&sslmode=require"
        );
        // sslrootcert goes (a file that is not there is named).
        let err =
            parse("postgres://u@h/db?application_name=x&sslmode=require&sslrootcert=/no/such.pem")
                .err()
                .unwrap();
        assert!(err.contains("sslrootcert /no/such.pem"), "{err}");
        let err = parse("postgres://u@h/db?sslmode=sometimes").err().unwrap();
        assert!(err.contains("sslmode `sometimes`"), "{err}");
    }
}
