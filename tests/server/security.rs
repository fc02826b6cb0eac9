//! Bearer tokens, health without a token, TLS (and client certificates), and the refusal to
//! listen beyond loopback without protection.

use crate::support::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use tonic::Code;
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity};
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tworotor_server::{ServeOptions, TlsFiles, pb, start};

const D2: Duration = Duration::from_secs(2);
const TOKEN: &str = "s3cret-T0ken";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bearer_token_is_required_except_for_health() {
    let _serial = shared().await;
    let mut o = opts(10.0);
    o.token = Some(TOKEN.into());
    let srv = Srv::start(o).await;
    let mut s = srv.session();
    expect_err(
        s.get_status(pb::Empty {}).await,
        Code::Unauthenticated,
        &["missing authorization", "Bearer"],
    );
    for bad in [
        "Bearer wrong".to_string(),
        format!("Bearer {TOKEN}x"),
        format!("Bearer {}", &TOKEN[..TOKEN.len() - 1]),
        format!("bearer {}", TOKEN.to_uppercase()),
        "Bearer ".to_string(),
    ] {
        expect_err(
            s.get_status(with_auth(pb::Empty {}, &bad)).await,
            Code::Unauthenticated,
            &["invalid bearer token"],
        );
    }
    // A wrong scheme is named as the problem (RFC 7235), not the token; a word that is not a
    // registered scheme is not echoed (it may be the secret itself).
    for (bad, parts) in [
        (
            format!("Basic {TOKEN}"),
            &["scheme 'Basic'", "Bearer <token>"][..],
        ),
        (
            format!("{TOKEN} {TOKEN}"),
            &["scheme is not Bearer", "Bearer <token>"],
        ),
        (TOKEN.to_string(), &["no scheme", "Bearer <token>"]),
    ] {
        let st = expect_err(
            s.get_status(with_auth(pb::Empty {}, &bad)).await,
            Code::Unauthenticated,
            parts,
        );
        assert!(
            !st.message().contains("invalid bearer token"),
            "{}",
            st.message()
        );
        assert!(!st.message().contains(TOKEN), "{}", st.message());
    }
    // The scheme in any letter case, and more than one space before the token.
    for good in [
        format!("Bearer {TOKEN}"),
        format!("bearer {TOKEN}"),
        format!("BEARER {TOKEN}"),
        format!("bEaReR   {TOKEN}"),
    ] {
        let st = s
            .get_status(with_auth(pb::Empty {}, &good))
            .await
            .unwrap_or_else(|e| panic!("{good:?}: {e:?}"))
            .into_inner();
        assert_eq!(st.rig, "sim");
    }

    // Every service is behind the token, streams and the e-stop included.
    expect_err(
        s.acquire_control(pb::AcquireControlRequest {
            client_name: "x".into(),
            takeover: false,
        })
        .await,
        Code::Unauthenticated,
        &[],
    );
    expect_err(
        s.emergency_stop(pb::EmergencyStopRequest {
            reason: "no token".into(),
        })
        .await,
        Code::Unauthenticated,
        &[],
    );
    expect_err(
        srv.telemetry()
            .subscribe(pb::SubscribeRequest {
                rate_hz: 0.0,
                max_lag_ms: None,
            })
            .await
            .map(|_| ()),
        Code::Unauthenticated,
        &[],
    );
    expect_err(
        srv.estimator().get_filter(pb::Empty {}).await,
        Code::Unauthenticated,
        &[],
    );
    expect_err(
        srv.controller().get_gains(pb::Empty {}).await,
        Code::Unauthenticated,
        &[],
    );
    expect_err(
        srv.motors().get_motor_state(pb::Empty {}).await,
        Code::Unauthenticated,
        &[],
    );
    expect_err(
        srv.attitude().cancel_sequence(pb::Empty {}).await,
        Code::Unauthenticated,
        &[],
    );
    let st = s
        .get_status(bearer(tonic::Request::new(pb::Empty {}), TOKEN))
        .await
        .expect("status")
        .into_inner();
    assert!(!st.estop_latched, "an unauthenticated e-stop did nothing");
    // The heartbeat stream needs the token as well. (Asked before a lease is held: past the
    // throttle's burst of failures, each failure's answer waits its turn, longer than a lease.)
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tx.send(pb::HeartbeatRequest {
        lease_id: "any".into(),
    })
    .await
    .expect("queue");
    expect_err(
        s.heartbeat(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
            .map(|_| ()),
        Code::Unauthenticated,
        &[],
    );

    // With the token: lease, arm, telemetry.
    let lease = s
        .acquire_control(bearer(
            tonic::Request::new(pb::AcquireControlRequest {
                client_name: "tok".into(),
                takeover: false,
            }),
            TOKEN,
        ))
        .await
        .expect("acquire")
        .into_inner();
    let mut tel = srv
        .telemetry()
        .subscribe(bearer(
            tonic::Request::new(pb::SubscribeRequest {
                rate_hz: 0.0,
                max_lag_ms: None,
            }),
            TOKEN,
        ))
        .await
        .expect("subscribe")
        .into_inner();
    next(&mut tel, D2).await;
    let st = s
        .emergency_stop(bearer(
            tonic::Request::new(pb::EmergencyStopRequest {
                reason: "with token".into(),
            }),
            TOKEN,
        ))
        .await;
    assert!(st.is_ok(), "{st:?}");
    // Health answers without a token, and tells the truth: while the e-stop is latched the
    // rig's services and the overall name are NOT_SERVING (within the health task's poll),
    // telemetry still serves; once an admin clears it (the cause with it), all serve again.
    let mut h = HealthClient::new(srv.new_channel().await);
    let rig_names = ["", "tworotor.v1.Session", "tworotor.v1.Motors"];
    wait_health(&mut h, &rig_names, ServingStatus::NotServing).await;
    wait_health(&mut h, &["tworotor.v1.Telemetry"], ServingStatus::Serving).await;
    let clear = s
        .clear_emergency_stop(bearer(with_lease(pb::Empty {}, &lease.lease_id), TOKEN))
        .await
        .expect("clear with token and lease")
        .into_inner();
    assert!(
        !clear.estop_latched && clear.latched_cause.is_empty(),
        "{clear:?}"
    );
    wait_health(&mut h, &rig_names, ServingStatus::Serving).await;
    expect_err(
        h.check(HealthCheckRequest {
            service: "no.such.Service".into(),
        })
        .await,
        Code::NotFound,
        &[],
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_without_a_token_configured() {
    let _serial = shared().await;
    let srv = Srv::start(opts(5.0)).await;
    let mut h = HealthClient::new(srv.ch.clone());
    let r = h
        .check(HealthCheckRequest {
            service: "tworotor.v1.Attitude".into(),
        })
        .await
        .expect("health")
        .into_inner();
    assert_eq!(r.status, ServingStatus::Serving as i32);
    // No token configured: calls need no authorization, and any is ignored.
    srv.session()
        .get_status(with_auth(pb::Empty {}, "Bearer whatever"))
        .await
        .expect("no token configured");
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// TLS

struct Pki {
    _dir: TempDir,
    ca: PathBuf,
    server_cert: PathBuf,
    server_key: PathBuf,
    client_cert: PathBuf,
    client_key: PathBuf,
}

fn openssl(dir: &Path, args: &[&str]) {
    let out = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the openssl CLI is needed to make test certificates (not found)");
    assert!(
        out.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A throw-away CA, a server certificate for localhost/127.0.0.1 and a client certificate.
fn pki() -> Pki {
    let dir = TempDir::new("pki");
    let d = dir.0.clone();
    let ec = [
        "-newkey",
        "ec",
        "-pkeyopt",
        "ec_paramgen_curve:prime256v1",
        "-nodes",
    ];
    let mut a = vec!["req", "-x509"];
    a.extend(ec);
    a.extend([
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=tworotor test CA",
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign,cRLSign",
    ]);
    openssl(&d, &a);
    std::fs::write(
        d.join("server.ext"),
        "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth\nsubjectAltName=DNS:localhost,IP:127.0.0.1\n",
    )
    .expect("ext");
    std::fs::write(
        d.join("client.ext"),
        "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=clientAuth\n",
    )
    .expect("ext");
    for who in ["server", "client"] {
        let key = format!("{who}.key");
        let csr = format!("{who}.csr");
        let pem = format!("{who}.pem");
        let ext = format!("{who}.ext");
        let subj = format!(
            "/CN={}",
            if who == "server" {
                "localhost"
            } else {
                "tworotor-client"
            }
        );
        let mut a = vec!["req"];
        a.extend(ec);
        a.extend(["-keyout", &key, "-out", &csr, "-subj", &subj]);
        openssl(&d, &a);
        openssl(
            &d,
            &[
                "x509",
                "-req",
                "-in",
                &csr,
                "-CA",
                "ca.pem",
                "-CAkey",
                "ca.key",
                "-CAcreateserial",
                "-out",
                &pem,
                "-days",
                "2",
                "-extfile",
                &ext,
            ],
        );
    }
    Pki {
        ca: d.join("ca.pem"),
        server_cert: d.join("server.pem"),
        server_key: d.join("server.key"),
        client_cert: d.join("client.pem"),
        client_key: d.join("client.key"),
        _dir: dir,
    }
}

async fn tls_channel(
    addr: std::net::SocketAddr,
    tls: ClientTlsConfig,
) -> Result<tonic::transport::Channel, String> {
    let ep = Endpoint::from_shared(format!("https://127.0.0.1:{}", addr.port()))
        .map_err(|e| e.to_string())?
        .tls_config(tls)
        .map_err(|e| e.to_string())?
        .connect_timeout(D2);
    match tokio::time::timeout(Duration::from_secs(4), ep.connect()).await {
        Ok(r) => r.map_err(|e| format!("{e:?}")),
        Err(_) => Err("timeout".into()),
    }
}

async fn status_over(ch: tonic::transport::Channel) -> Result<pb::Status, tonic::Status> {
    within(
        Duration::from_secs(4),
        "GetStatus over TLS",
        SessionClient::new(ch).get_status(pb::Empty {}),
    )
    .await
    .map(|r| r.into_inner())
}

/// Connects (TLS or not) and asks for the status; any failure along the way is an Err.
async fn try_status(
    addr: std::net::SocketAddr,
    tls: Option<ClientTlsConfig>,
) -> Result<pb::Status, String> {
    let ch = match tls {
        Some(t) => tls_channel(addr, t).await?,
        None => {
            let ep = Endpoint::from_shared(format!("http://{addr}")).map_err(|e| e.to_string())?;
            match tokio::time::timeout(Duration::from_secs(4), ep.connect()).await {
                Ok(r) => r.map_err(|e| e.to_string())?,
                Err(_) => return Err("timeout".into()),
            }
        }
    };
    status_over(ch).await.map_err(|e| format!("{e:?}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_a_self_signed_ca() {
    let _serial = shared().await;
    let p = pki();
    let ca = Certificate::from_pem(std::fs::read(&p.ca).expect("ca"));
    let mut o = opts(5.0);
    o.tls = Some(TlsFiles {
        cert: p.server_cert.clone(),
        key: p.server_key.clone(),
        client_ca: None,
    });
    let running = start(o).await.expect("TLS server starts");
    let addr = running.addr;
    let good = ClientTlsConfig::new()
        .ca_certificate(ca.clone())
        .domain_name("localhost");
    let st = try_status(addr, Some(good.clone()))
        .await
        .expect("GetStatus over TLS");
    assert_eq!(st.rig, "sim");
    // A second call on a fresh connection with the IP as the name (in the SAN) works too.
    let by_ip = ClientTlsConfig::new()
        .ca_certificate(ca.clone())
        .domain_name("127.0.0.1");
    try_status(addr, Some(by_ip)).await.expect("by IP SAN");
    // Wrong name, unknown CA, or plaintext: refused.
    let wrong_name = ClientTlsConfig::new()
        .ca_certificate(ca.clone())
        .domain_name("not-localhost.example");
    assert!(try_status(addr, Some(wrong_name)).await.is_err());
    let no_ca = ClientTlsConfig::new().domain_name("localhost");
    assert!(try_status(addr, Some(no_ca)).await.is_err());
    assert!(
        try_status(addr, None).await.is_err(),
        "plaintext to a TLS port"
    );
    // Still serving after the failed handshakes.
    try_status(addr, Some(good)).await.expect("still serving");
    within(
        Duration::from_secs(6),
        "shutdown",
        running.shutdown(Duration::from_secs(3)),
    )
    .await
    .expect("shutdown");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_client_certificates_and_token() {
    let _serial = shared().await;
    let p = pki();
    let ca_pem = std::fs::read(&p.ca).expect("ca");
    let ca = Certificate::from_pem(&ca_pem);
    let mut o = opts(5.0);
    o.token = Some(TOKEN.into());
    o.tls = Some(TlsFiles {
        cert: p.server_cert.clone(),
        key: p.server_key.clone(),
        client_ca: Some(p.ca.clone()),
    });
    let running = start(o).await.expect("mTLS server starts");
    let addr = running.addr;
    let id = Identity::from_pem(
        std::fs::read(&p.client_cert).expect("cert"),
        std::fs::read(&p.client_key).expect("key"),
    );
    let with_id = ClientTlsConfig::new()
        .ca_certificate(ca.clone())
        .domain_name("localhost")
        .identity(id);
    let ch = tls_channel(addr, with_id).await.expect("mTLS connect");
    let mut s = SessionClient::new(ch);
    expect_err(s.get_status(pb::Empty {}).await, Code::Unauthenticated, &[]);
    let st = s
        .get_status(bearer(tonic::Request::new(pb::Empty {}), TOKEN))
        .await
        .expect("mTLS + token")
        .into_inner();
    assert_eq!(st.rig, "sim");
    let without_id = ClientTlsConfig::new()
        .ca_certificate(ca)
        .domain_name("localhost");
    assert!(
        try_status(addr, Some(without_id)).await.is_err(),
        "no client certificate: refused"
    );
    within(
        Duration::from_secs(6),
        "shutdown",
        running.shutdown(Duration::from_secs(3)),
    )
    .await
    .expect("shutdown");
}

// ---------------------------------------------------------------------------------------------
// Listening beyond loopback

fn any_opts(addr: &str) -> ServeOptions {
    ServeOptions {
        listen: addr.parse().expect("addr"),
        time_scale: 5.0,
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn non_loopback_needs_token_and_tls_or_insecure() {
    let _serial = shared().await;
    for addr in ["0.0.0.0:0", "[::]:0"] {
        let e = start(any_opts(addr))
            .await
            .expect_err("refused without protection");
        let m = e.to_string();
        assert!(m.contains("--insecure"), "{m}");
        assert!(m.contains("--token-file") && m.contains("TLS"), "{m}");
    }
    // A token alone is not enough.
    let mut o = any_opts("0.0.0.0:0");
    o.token = Some(TOKEN.into());
    let e = start(o).await.expect_err("token without TLS");
    assert!(e.to_string().contains("--insecure"), "{e}");
    // TLS alone is not enough either.
    let p = pki();
    let mut o = any_opts("0.0.0.0:0");
    o.tls = Some(TlsFiles {
        cert: p.server_cert.clone(),
        key: p.server_key.clone(),
        client_ca: None,
    });
    let e = start(o.clone()).await.expect_err("TLS without token");
    assert!(e.to_string().contains("--insecure"), "{e}");
    // Token and TLS: starts.
    o.token = Some(TOKEN.into());
    let r = start(o).await.expect("token + TLS on 0.0.0.0");
    assert!(r.addr.ip().is_unspecified());
    within(
        Duration::from_secs(6),
        "shutdown",
        r.shutdown(Duration::from_secs(3)),
    )
    .await
    .expect("shutdown");
    // --insecure: starts (no traffic is sent to it).
    let mut o = any_opts("0.0.0.0:0");
    o.insecure = true;
    let r = start(o).await.expect("insecure");
    assert!(r.addr.ip().is_unspecified());
    assert_ne!(r.addr.port(), 0);
    within(
        Duration::from_secs(6),
        "shutdown",
        r.shutdown(Duration::from_secs(3)),
    )
    .await
    .expect("shutdown");
    // Loopback needs neither.
    let r = start(any_opts("127.0.0.1:0")).await.expect("loopback");
    assert!(r.addr.ip().is_loopback());
    within(
        Duration::from_secs(6),
        "shutdown",
        r.shutdown(Duration::from_secs(3)),
    )
    .await
    .expect("shutdown");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn start_rejects_bad_options_naming_the_flag() {
    let _serial = shared().await;
    let base = opts(5.0);
    let cases: Vec<(ServeOptions, &str)> = vec![
        (
            ServeOptions {
                time_scale: 0.0,
                ..base.clone()
            },
            "--time-scale",
        ),
        (
            ServeOptions {
                time_scale: f64::NAN,
                ..base.clone()
            },
            "--time-scale",
        ),
        (
            ServeOptions {
                time_scale: 1001.0,
                ..base.clone()
            },
            "--time-scale",
        ),
        (
            ServeOptions {
                ts: 0.0005,
                ..base.clone()
            },
            "--ts",
        ),
        (
            ServeOptions {
                ts: f64::INFINITY,
                ..base.clone()
            },
            "--ts",
        ),
        (
            ServeOptions {
                envelope_deg: 0.0,
                ..base.clone()
            },
            "--envelope",
        ),
        (
            ServeOptions {
                envelope_deg: 91.0,
                ..base.clone()
            },
            "--envelope",
        ),
        (
            ServeOptions {
                envelope_deg: f64::NAN,
                ..base.clone()
            },
            "--envelope",
        ),
        (
            ServeOptions {
                lease_timeout: Duration::from_millis(10),
                ..base.clone()
            },
            "--lease-timeout-ms",
        ),
        (
            ServeOptions {
                lease_timeout: Duration::from_secs(61),
                ..base.clone()
            },
            "--lease-timeout-ms",
        ),
        (
            ServeOptions {
                tls: Some(TlsFiles {
                    cert: "/nonexistent/cert.pem".into(),
                    key: "/nonexistent/key.pem".into(),
                    client_ca: None,
                }),
                ..base.clone()
            },
            "--tls-cert",
        ),
    ];
    for (o, flag) in cases {
        let e = start(o).await.expect_err(flag);
        assert!(e.to_string().contains(flag), "{flag}: {e}");
    }
}

/// Waits (at most 2 s) until grpc.health.v1 reports `want` for every name of `names`.
async fn wait_health(
    h: &mut HealthClient<tonic::transport::Channel>,
    names: &[&str],
    want: ServingStatus,
) {
    for svc in names {
        let t0 = std::time::Instant::now();
        loop {
            let r = within(
                D2,
                "health",
                h.check(HealthCheckRequest {
                    service: (*svc).into(),
                }),
            )
            .await
            .expect("health without a token")
            .into_inner();
            if r.status == want as i32 {
                break;
            }
            assert!(
                t0.elapsed() < D2,
                "{svc:?}: {} != {}",
                r.status,
                want as i32
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}
