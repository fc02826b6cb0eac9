//! `tworotor serve`: the gRPC control service (tonic) in front of the real-time loop.
//!
//! Architecture Invariant: only this module knows gRPC. Handlers validate requests, check
//! authority, and talk to the loop thread through its command channel (never blocking it); one
//! `impl From<ServerError> for Status` (in `error`) decides the status codes.
//!
//! One job per file: `error` (refusals and their status codes), `options` (serve options and
//! their checks), `convert` (protobuf <-> core, with the request value checks), `lease`,
//! `auth`, `api` (the state every service shares), `service/` (one file per gRPC service),
//! `control_loop/` (the real-time loop), `record` (MCAP), `web` (the console page and gRPC-Web),
//! `reflection` (the served descriptors and reflection), `routes` (unknown calls named);
//! this file starts and stops it all.

mod api;
mod auth;
pub mod control_loop;
pub mod convert;
pub mod error;
mod lease;
pub mod options;
pub mod pb;
pub mod record;
pub mod reflection;
pub mod routes;
mod service;
pub mod web;

pub use api::{Api, SLEW};
pub use auth::constant_time_eq;
pub use error::ServerError;
pub use options::{ServeOptions, TlsFiles};
pub use tworotor_rig::{RigSpec, SIM_RIG};

use api::Inner;
use control_loop::{Cmd, LoopConfig, LoopHandle};
use lease::Leases;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{oneshot, watch};
use tworotor_core::control::LawConfig;

/// A running server.
#[derive(Debug)]
pub struct Running {
    /// The bound address.
    pub addr: SocketAddr,
    /// Where the recording goes, if any.
    pub recording: Option<PathBuf>,
    stop: Option<watch::Sender<bool>>,
    task: tokio::task::JoinHandle<Result<(), String>>,
    loop_handle: Option<LoopHandle>,
    recorder: Option<std::thread::JoinHandle<Result<u64, String>>>,
}

impl Running {
    /// Graceful stop: disarms and stops the motors, ends the streams, stops serving within
    /// `timeout`, and finishes the recording.
    pub async fn shutdown(mut self, timeout: Duration) -> Result<(), String> {
        if let Some(h) = &self.loop_handle {
            let (tx, rx) = oneshot::channel();
            let _ = h.cmd.try_send(Cmd::Shutdown(Some(tx)));
            let _ = tokio::time::timeout(timeout, rx).await;
        }
        if let Some(s) = self.stop.take() {
            let _ = s.send(true);
        }
        let r = match tokio::time::timeout(timeout, &mut self.task).await {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => Err(e.to_string()),
            Err(_) => {
                self.task.abort();
                Ok(())
            }
        };
        if let Some(mut h) = self.loop_handle.take() {
            let t = h.thread.take();
            drop(h);
            if let Some(t) = t {
                let _ = tokio::task::spawn_blocking(move || t.join()).await;
            }
        }
        if let Some(rec) = self.recorder.take() {
            let _ = tokio::task::spawn_blocking(move || rec.join()).await;
        }
        r
    }
}

fn read(path: &PathBuf, what: &str) -> Result<Vec<u8>, ServerError> {
    std::fs::read(path).map_err(|e| ServerError::Startup(format!("{what} {}: {e}", path.display())))
}

/// The transport, with TLS when the options give it.
fn server_builder(opts: &ServeOptions) -> Result<tonic::transport::Server, ServerError> {
    let bad = |m: String| ServerError::Startup(m);
    let mut builder = tonic::transport::Server::builder();
    if let Some(t) = &opts.tls {
        let id = tonic::transport::Identity::from_pem(
            read(&t.cert, "--tls-cert")?,
            read(&t.key, "--tls-key")?,
        );
        let mut cfg = tonic::transport::ServerTlsConfig::new().identity(id);
        if let Some(ca) = &t.client_ca {
            cfg = cfg.client_ca_root(tonic::transport::Certificate::from_pem(read(
                ca,
                "--tls-client-ca",
            )?));
        }
        builder = builder
            .tls_config(cfg)
            .map_err(|e| bad(format!("TLS configuration: {e}")))?;
    }
    Ok(builder)
}

/// grpc.health.v1, every service SERVING.
async fn health_service()
-> tonic_health::pb::health_server::HealthServer<impl tonic_health::pb::health_server::Health> {
    let (health_reporter, health) = tonic_health::server::health_reporter();
    for name in [
        "tworotor.v1.Session",
        "tworotor.v1.Attitude",
        "tworotor.v1.Estimator",
        "tworotor.v1.Controller",
        "tworotor.v1.Motors",
        "tworotor.v1.Telemetry",
        "",
    ] {
        health_reporter
            .set_service_status(name, tonic_health::ServingStatus::Serving)
            .await;
    }
    health
}

/// Starts the loop and the gRPC server; returns once the socket is bound.
pub async fn start(opts: ServeOptions) -> Result<Running, ServerError> {
    let bad = |m: String| ServerError::Startup(m);
    opts.validate()?;
    let rig = tworotor_rig::open(&opts.rig, opts.ts, opts.seed).map_err(bad)?;
    let (rec_tx, recording, recorder) = match &opts.record {
        Some(dir) => {
            let (tx, path, h) = record::start(dir).map_err(bad)?;
            (Some(tx), Some(path), Some(h))
        }
        None => (None, None, None),
    };
    let law = LawConfig {
        ts: opts.ts,
        ..Default::default()
    };
    let lcfg = LoopConfig {
        ts: opts.ts,
        time_scale: opts.time_scale,
        envelope_deg: opts.envelope_deg,
        slew_pwm_per_s: SLEW,
        max_overruns: 5,
        max_stall_periods: opts.max_stall_periods,
    };
    let lh = control_loop::spawn(lcfg, rig, law, rec_tx).map_err(|e| bad(e.to_string()))?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let api = Api {
        inner: Arc::new(Inner {
            cmd: lh.cmd.clone(),
            telemetry: lh.telemetry.clone(),
            shared: lh.shared.clone(),
            lease: Leases::new(lh.shared.clone(), opts.lease_timeout),
            opts: opts.clone(),
            shutdown: stop_rx.clone(),
            design: tokio::sync::Semaphore::new(1),
        }),
    };
    let listener = tokio::net::TcpListener::bind(opts.listen)
        .await
        .map_err(|e| bad(format!("cannot listen on {}: {e}", opts.listen)))?;
    let addr = listener.local_addr().map_err(|e| bad(e.to_string()))?;
    let builder = server_builder(&opts)?;
    let token = opts.token.clone().map(Arc::new);
    let health = health_service().await;
    // Reflection in both versions (grpcio-reflection's client and older grpcurl speak only
    // v1alpha), listing the health service beside ours; unknown calls are named from the same
    // descriptors.
    let sets = reflection::descriptor_sets()?;
    let (reflection, reflection_v1alpha) = reflection::services(&sets)?;
    let known = routes::KnownRoutesLayer::new(reflection::Routes::of(&sets));
    let a = auth::interceptor(token);
    let router = web::builder(builder)
        .layer(known)
        .add_service(health)
        .add_service(tonic::service::interceptor::InterceptedService::new(
            reflection,
            a.clone(),
        ))
        .add_service(tonic::service::interceptor::InterceptedService::new(
            reflection_v1alpha,
            a.clone(),
        ))
        .add_service(pb::session_server::SessionServer::with_interceptor(
            api.clone(),
            a.clone(),
        ))
        .add_service(pb::attitude_server::AttitudeServer::with_interceptor(
            api.clone(),
            a.clone(),
        ))
        .add_service(pb::estimator_server::EstimatorServer::with_interceptor(
            api.clone(),
            a.clone(),
        ))
        .add_service(pb::controller_server::ControllerServer::with_interceptor(
            api.clone(),
            a.clone(),
        ))
        .add_service(pb::motors_server::MotorsServer::with_interceptor(
            api.clone(),
            a.clone(),
        ))
        .add_service(pb::telemetry_server::TelemetryServer::with_interceptor(
            api, a,
        ));
    let mut stop = stop_rx;
    // The server accepts on its own listener, so tonic's builder settings do not reach these
    // sockets: TCP_NODELAY is set here, or a small reply (an e-stop's) can wait behind a PING
    // ACK for the client's delayed ACK (~40 ms).
    let incoming = tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true));
    let task = tokio::spawn(async move {
        router
            .serve_with_incoming_shutdown(incoming, async move {
                let _ = stop.changed().await;
            })
            .await
            .map_err(|e| e.to_string())
    });
    Ok(Running {
        addr,
        recording,
        stop: Some(stop_tx),
        task,
        loop_handle: Some(lh),
        recorder,
    })
}
