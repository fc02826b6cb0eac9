//! `tworotor serve`: the gRPC control service (tonic) in front of the real-time loop.
//!
//! Architecture Invariant: only this module knows gRPC. Handlers validate requests, check
//! authority, and talk to the loop thread through its command channel (never blocking it); one
//! `impl From<ServerError> for Status` (in `error`) decides the status codes.
//!
//! One job per file: `error` (refusals and their status codes), `options` (serve options and
//! their checks), `convert` (protobuf <-> core, with the request value checks), `lease`,
//! `users` (the users file and its directory), `roles` (the method -> role table), `auth` (the
//! layer that authenticates, authorizes and audits every call), `throttle` (failed
//! authentications per peer), `audit` (the audit trail), `reload` (SIGHUP and the file watch),
//! `limits` and `conn` (connection caps and timeouts, the accept loop), `tls`, `x509` (a client
//! certificate's subject), `health` (grpc.health.v1 fed by the loop), `api` (the state every
//! service shares), `service/` (one file per gRPC service), `control_loop/` (the real-time
//! loop), `record` (MCAP), `web` (the console page and gRPC-Web), `reflection` (the served
//! descriptors and reflection), `routes` (unknown calls named), `bearer` (the `authorization`
//! value); this file starts and stops it all.

mod api;
pub mod audit;
mod auth;
mod bearer;
mod conn;
pub mod control_loop;
pub mod convert;
pub mod error;
mod health;
mod lease;
pub mod limits;
pub mod options;
pub mod pb;
pub mod record;
pub mod reflection;
mod reload;
pub mod roles;
pub mod routes;
mod service;
pub mod throttle;
mod tls;
pub mod users;
pub mod web;
pub mod x509;

pub use api::{Api, SLEW};
pub use error::ServerError;
pub use options::{ServeOptions, TlsFiles};
pub use tworotor_rig::{RigSpec, SIM_RIG};

use api::Inner;
use auth::{AuthLayer, CallGate};
use control_loop::{Cmd, LoopConfig, LoopHandle};
use lease::Leases;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{oneshot, watch};
use tworotor_core::control::LawConfig;
use users::{Directory, Users};

/// A running server.
#[derive(Debug)]
pub struct Running {
    /// The bound address.
    pub addr: SocketAddr,
    /// Where the recording goes, if any.
    pub recording: Option<PathBuf>,
    /// The open-file limits found and set at start, and the connection cap under them.
    pub nofile: limits::NoFile,
    pub connection_cap: usize,
    stop: Option<watch::Sender<bool>>,
    task: tokio::task::JoinHandle<Result<(), String>>,
    loop_handle: Option<LoopHandle>,
    recorder: Option<std::thread::JoinHandle<Result<u64, String>>>,
    users: Arc<Directory>,
    api: Api,
}

impl Running {
    /// Re-reads the users file now, as SIGHUP does.
    pub fn reload_users(&self) -> Result<users::Reloaded, String> {
        reload::apply(&self.users, &self.api)
    }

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

/// Starts the loop and the gRPC server; returns once the socket is bound.
pub async fn start(opts: ServeOptions) -> Result<Running, ServerError> {
    let bad = |m: String| ServerError::Startup(m);
    opts.validate()?;
    let nofile = limits::raise_nofile().map_err(bad)?;
    let connection_cap = opts.limits.cap(nofile.now);
    let users = Arc::new(match (&opts.users, &opts.token) {
        (Some(p), _) => Directory::file(p).map_err(|e| bad(format!("--users: {e}")))?,
        (None, Some(t)) => Directory::fixed(Users::single_token(t)),
        (None, None) => Directory::open(),
    });
    let tls = opts.tls.as_ref().map(tls::acceptor).transpose()?;
    let rig = tworotor_rig::open(&opts.rig, opts.ts, opts.seed).map_err(bad)?;
    let (rec_tx, audit_tx, recording, recorder) = match &opts.record {
        Some(dir) => {
            let r = record::start(dir).map_err(bad)?;
            (Some(r.samples), Some(r.audit), Some(r.path), Some(r.thread))
        }
        None => (None, None, None, None),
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
    let period = lcfg.wall_period();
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
    let (health_reporter, health) = tonic_health::server::health_reporter();
    health::start(health_reporter, lh.shared.clone(), period, stop_rx.clone()).await;
    if users.path().is_some() {
        tokio::spawn(reload::watch(users.clone(), api.clone(), stop_rx.clone()));
    }
    // Reflection in both versions (grpcio-reflection's client and older grpcurl speak only
    // v1alpha), listing the health service beside ours; unknown calls are named from the same
    // descriptors.
    let sets = reflection::descriptor_sets()?;
    let (reflection, reflection_v1alpha) = reflection::services(&sets)?;
    let known = routes::KnownRoutesLayer::new(reflection::Routes::of(&sets));
    let builder = tonic::transport::Server::builder()
        .max_concurrent_streams(opts.limits.max_streams_per_connection)
        .http2_keepalive_interval(Some(limits::KEEPALIVE_INTERVAL))
        .http2_keepalive_timeout(Some(limits::KEEPALIVE_TIMEOUT));
    // Every call but health passes the auth layer (inside the gRPC-Web translation, so the
    // console's calls too).
    let gate = Arc::new(CallGate::new(users.clone(), audit::Audit::new(audit_tx)));
    let router = web::builder(builder)
        .layer(AuthLayer { gate })
        // Inside auth: an unknown method is named only to a caller who may call something.
        .layer(known)
        .add_service(health)
        .add_service(reflection)
        .add_service(reflection_v1alpha)
        .add_service(pb::session_server::SessionServer::new(api.clone()))
        .add_service(pb::attitude_server::AttitudeServer::new(api.clone()))
        .add_service(pb::estimator_server::EstimatorServer::new(api.clone()))
        .add_service(pb::controller_server::ControllerServer::new(api.clone()))
        .add_service(pb::motors_server::MotorsServer::new(api.clone()))
        .add_service(pb::telemetry_server::TelemetryServer::new(api.clone()));
    let mut stop = stop_rx;
    let incoming = conn::incoming(listener, tls, opts.limits, connection_cap);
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
        nofile,
        connection_cap,
        stop: Some(stop_tx),
        task,
        loop_handle: Some(lh),
        recorder,
        users,
        api,
    })
}
