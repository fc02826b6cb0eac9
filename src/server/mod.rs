//! `tworotor serve`: the gRPC control service (tonic) in front of the real-time loop.
//!
//! Architecture Invariant: only this module knows gRPC. Handlers validate requests, check
//! authority, and talk to the loop thread through its command channel (never blocking it); one
//! `impl From<ServerError> for Status` decides the status codes.

pub mod control_loop;
pub mod pb;
pub mod record;
pub mod web;

use crate::core::control::LawConfig;
use crate::core::controller::{ControllerConfig, Gains, Structure};
use crate::core::cra::{self, Mode};
use crate::core::estimator::{FilterConfig, FilterKind, FilterParams};
use crate::core::plant::RigParams;
use crate::core::sensors::SensorParams;
use crate::rig::{Rig, SimRig};
use control_loop::{Cmd, LoopConfig, LoopError, LoopHandle, MotorId, Safety};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot, watch};
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

/// A refused request; each maps to one gRPC status code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServerError {
    #[error("{0}")]
    InvalidArgument(String),
    #[error("{0}")]
    FailedPrecondition(String),
    #[error("{0}")]
    PermissionDenied(String),
    #[error("{0}")]
    Unauthenticated(String),
    #[error("{0}")]
    Unavailable(String),
    #[error("{0}")]
    Aborted(String),
    #[error("{0}")]
    Startup(String),
}

impl From<ServerError> for Status {
    fn from(e: ServerError) -> Status {
        match e {
            ServerError::InvalidArgument(m) => Status::invalid_argument(m),
            ServerError::FailedPrecondition(m) => Status::failed_precondition(m),
            ServerError::PermissionDenied(m) => Status::permission_denied(m),
            ServerError::Unauthenticated(m) => Status::unauthenticated(m),
            ServerError::Unavailable(m) => Status::unavailable(m),
            ServerError::Aborted(m) => Status::aborted(m),
            ServerError::Startup(m) => Status::internal(m),
        }
    }
}

impl From<LoopError> for ServerError {
    fn from(e: LoopError) -> Self {
        match e {
            LoopError::Precondition(m) => ServerError::FailedPrecondition(m),
            LoopError::Invalid(m) => ServerError::InvalidArgument(m),
            LoopError::Unavailable(m) => ServerError::Unavailable(m),
        }
    }
}

/// TLS material.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub cert: PathBuf,
    pub key: PathBuf,
    pub client_ca: Option<PathBuf>,
}

/// Which rig to drive.
#[derive(Debug, Clone)]
pub enum RigSpec {
    /// The built-in simulated rig.
    Sim,
    /// A plant FMU with inputs u_R, u_L and outputs y_a, y_g, theta (or a mapping).
    Fmu(PathBuf, crate::rig::FmuMapping),
    /// The hardware over its serial link (docs/hardware-protocol.md), with a calibration file
    /// (None: the nominal calibration, and `Calibrate` cannot write back).
    Serial {
        device: PathBuf,
        calibration: Option<PathBuf>,
        link: crate::rig::serial::LinkConfig,
    },
}

/// Everything `serve` needs.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    pub listen: SocketAddr,
    pub rig: RigSpec,
    pub ts: f64,
    pub time_scale: f64,
    pub lease_timeout: Duration,
    pub envelope_deg: f64,
    pub token: Option<String>,
    pub tls: Option<TlsFiles>,
    pub insecure: bool,
    pub record: Option<PathBuf>,
    pub seed: u64,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            listen: SocketAddr::from(([127, 0, 0, 1], 50051)),
            rig: RigSpec::Sim,
            ts: crate::core::TS_PAPER,
            time_scale: 1.0,
            lease_timeout: Duration::from_millis(300),
            envelope_deg: 30.0,
            token: None,
            tls: None,
            insecure: false,
            record: None,
            seed: 1,
        }
    }
}

pub(crate) fn safety_pb(s: Safety) -> pb::SafetyState {
    match s {
        Safety::Disarmed => pb::SafetyState::Disarmed,
        Safety::Armed => pb::SafetyState::Armed,
        Safety::MotorTest => pb::SafetyState::MotorTest,
        Safety::EStop => pb::SafetyState::Estop,
    }
}

pub(crate) fn filter_kind_pb(k: FilterKind) -> pb::FilterKind {
    match k {
        FilterKind::Cf => pb::FilterKind::Complementary,
        FilterKind::Kf => pb::FilterKind::Kalman,
        FilterKind::Ikf => pb::FilterKind::IndirectKalman,
        FilterKind::Bkf => pb::FilterKind::BiasKalman,
    }
}

fn structure_pb(s: Structure) -> pb::Structure {
    match s {
        Structure::PiD => pb::Structure::PiD,
        Structure::IPd => pb::Structure::IPd,
    }
}

fn structure_core(v: i32, field: &str) -> Result<Structure, ServerError> {
    match pb::Structure::try_from(v) {
        Ok(pb::Structure::PiD) => Ok(Structure::PiD),
        Ok(pb::Structure::IPd) => Ok(Structure::IPd),
        _ => Err(ServerError::InvalidArgument(format!(
            "{field} = {v}: must be PI_D (1) or I_PD (2)"
        ))),
    }
}

fn finite(name: &str, v: f64) -> Result<f64, ServerError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ServerError::InvalidArgument(format!(
            "{name} = {v}: must be a finite number"
        )))
    }
}

struct LeaseState {
    current: Option<(String, String)>,
    revoked: VecDeque<(String, String)>,
    counter: u64,
}

struct Inner {
    cmd: std::sync::mpsc::SyncSender<Cmd>,
    telemetry: tokio::sync::broadcast::Sender<control_loop::Sample>,
    shared: Arc<control_loop::Shared>,
    lease: Mutex<LeaseState>,
    opts: ServeOptions,
    shutdown: watch::Receiver<bool>,
    /// One CRA design at a time (each can take a fifth of a second of CPU), off the async workers.
    design: tokio::sync::Semaphore,
}

/// The service: one struct behind all six gRPC services.
#[derive(Clone)]
pub struct Api {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Api {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Api")
    }
}

const LEASE_HEADER: &str = "tworotor-lease";

impl Api {
    async fn ask<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<Result<T, LoopError>>) -> Cmd,
    ) -> Result<T, ServerError> {
        self.ask_within(Duration::from_secs(2), make).await
    }

    async fn ask_within<T>(
        &self,
        within: Duration,
        make: impl FnOnce(oneshot::Sender<Result<T, LoopError>>) -> Cmd,
    ) -> Result<T, ServerError> {
        let (tx, rx) = oneshot::channel();
        self.inner.cmd.try_send(make(tx)).map_err(|_| {
            ServerError::Unavailable(
                "the control loop is not accepting commands (busy or stopped)".into(),
            )
        })?;
        match tokio::time::timeout(within, rx).await {
            Ok(Ok(r)) => r.map_err(ServerError::from),
            _ => Err(ServerError::Unavailable(format!(
                "the control loop did not answer within {:.1} s",
                within.as_secs_f64()
            ))),
        }
    }

    fn tell(&self, c: Cmd) -> Result<(), ServerError> {
        self.inner.cmd.try_send(c).map_err(|_| {
            ServerError::Unavailable(
                "the control loop is not accepting commands (busy or stopped)".into(),
            )
        })
    }

    /// Checks that the caller holds the valid lease.
    fn holder<T>(&self, req: &Request<T>) -> Result<(), ServerError> {
        let id = req
            .metadata()
            .get(LEASE_HEADER)
            .and_then(|v| v.to_str().ok())
            .ok_or_else(|| {
                ServerError::PermissionDenied(format!(
                    "this call needs the control lease: call Session.AcquireControl and send its lease_id in the {LEASE_HEADER} metadata"
                ))
            })?;
        let l = self
            .inner
            .lease
            .lock()
            .map_err(|_| ServerError::Unavailable("lease table poisoned".into()))?;
        if let Some((cur, _)) = &l.current
            && cur == id
        {
            return if self.inner.shared.lease_remaining().is_some() {
                Ok(())
            } else {
                Err(ServerError::Aborted(format!(
                    "the control lease expired (no heartbeat within {} ms); acquire it again",
                    self.inner.opts.lease_timeout.as_millis()
                )))
            };
        }
        if let Some((_, why)) = l.revoked.iter().find(|(r, _)| r == id) {
            return Err(ServerError::Aborted(format!(
                "the control lease was lost: {why}"
            )));
        }
        Err(ServerError::PermissionDenied(format!(
            "{LEASE_HEADER} does not name the current control lease"
        )))
    }

    fn status_pb(&self) -> pb::Status {
        let s = self.inner.shared.status();
        let holder = self
            .inner
            .lease
            .lock()
            .ok()
            .and_then(|l| l.current.as_ref().map(|c| c.1.clone()))
            .filter(|_| self.inner.shared.lease_remaining().is_some())
            .unwrap_or_default();
        pb::Status {
            safety: safety_pb(s.safety) as i32,
            latched_cause: s.latched_cause,
            estop_latched: s.estop,
            lease_holder: holder,
            rig_healthy: s.rig_healthy,
            rig: s.rig,
            time_s: s.last.t,
            seq: s.last.seq,
            theta_ref_deg: s.last.theta_ref,
            theta_deg: s.last.theta,
            theta_hat_deg: s.last.theta_hat,
            estimator_settled: s.settled,
            loop_period_s: self.inner.opts.ts,
            overruns: s.overruns,
            sequence_running: s.sequence_running,
            envelope_deg: self.inner.opts.envelope_deg,
            realtime: s.realtime,
            link: s.link.map(|l| pb::LinkStatus {
                connected: l.connected,
                down_cause: l.down_cause,
                reconnects: l.reconnects,
                frames_tx: l.frames_tx,
                frames_rx: l.frames_rx,
                frames_lost: l.frames_lost,
                corrupt_frames: l.corrupt,
                timeouts: l.timeouts,
                rtt_last_us: l.rtt_last_us,
                rtt_p50_us: l.rtt_p50_us,
                rtt_max_us: l.rtt_max_us,
                mcu_state: l.mcu_state.map(|m| format!("{m:?}")).unwrap_or_default(),
                firmware: l.firmware,
            }),
        }
    }

    fn envelope(&self, name: &str, v: f64) -> Result<f64, ServerError> {
        let e = self.inner.opts.envelope_deg;
        if !v.is_finite() || v.abs() > e {
            return Err(ServerError::InvalidArgument(format!(
                "{name} = {v}: must be finite and within +-{e} deg (the envelope)"
            )));
        }
        Ok(v)
    }
}

type Stream2<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl pb::session_server::Session for Api {
    async fn acquire_control(
        &self,
        req: Request<pb::AcquireControlRequest>,
    ) -> Result<Response<pb::Lease>, Status> {
        let r = req.into_inner();
        let mut l = self
            .inner
            .lease
            .lock()
            .map_err(|_| Status::unavailable("lease table poisoned"))?;
        let alive = self.inner.shared.lease_remaining().is_some();
        if let Some((id, who)) = l.current.clone() {
            if alive && !r.takeover {
                return Err(ServerError::FailedPrecondition(format!(
                    "the control lease is held by '{who}'; set takeover to take it"
                ))
                .into());
            }
            let why = if alive {
                format!("taken over by '{}'", r.client_name)
            } else {
                "it expired (no heartbeat within the lease timeout)".to_string()
            };
            l.revoked.push_back((id, why));
            if l.revoked.len() > 32 {
                l.revoked.pop_front();
            }
        }
        l.counter += 1;
        let nonce = crate::core::rng::Rng::new(
            l.counter
                ^ std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as u64),
        )
        .next_u64();
        let id = format!("{:016x}{:08x}", nonce, l.counter);
        l.current = Some((id.clone(), r.client_name));
        self.inner.shared.renew_lease(self.inner.opts.lease_timeout);
        Ok(Response::new(pb::Lease {
            lease_id: id,
            lease_timeout_ms: self.inner.opts.lease_timeout.as_millis() as u32,
        }))
    }

    async fn release_control(
        &self,
        req: Request<pb::ReleaseControlRequest>,
    ) -> Result<Response<pb::Empty>, Status> {
        let id = req.into_inner().lease_id;
        {
            let l = self
                .inner
                .lease
                .lock()
                .map_err(|_| Status::unavailable("lease table poisoned"))?;
            if l.current.as_ref().map(|c| &c.0) != Some(&id) {
                return Err(ServerError::PermissionDenied(
                    "lease_id does not name the current control lease".into(),
                )
                .into());
            }
        }
        self.ask(Cmd::Disarm).await?;
        let mut l = self
            .inner
            .lease
            .lock()
            .map_err(|_| Status::unavailable("lease table poisoned"))?;
        if let Some(c) = l.current.take() {
            l.revoked.push_back((c.0, "it was released".into()));
        }
        self.inner.shared.revoke_lease();
        Ok(Response::new(pb::Empty {}))
    }

    type HeartbeatStream = Stream2<pb::LeaseStatus>;

    async fn heartbeat(
        &self,
        req: Request<Streaming<pb::HeartbeatRequest>>,
    ) -> Result<Response<Self::HeartbeatStream>, Status> {
        let mut inbound = req.into_inner();
        let (tx, rx) = mpsc::channel(16);
        let api = self.clone();
        let mut shutdown = self.inner.shutdown.clone();
        // A task per heartbeat stream: it renews the lease on every message and answers; the
        // loop itself only reads the lease deadline.
        tokio::spawn(async move {
            loop {
                let msg = tokio::select! {
                    m = inbound.next() => m,
                    _ = shutdown.changed() => break,
                };
                let Some(Ok(m)) = msg else { break };
                let ok = {
                    let l = api.inner.lease.lock();
                    matches!(
                        l.as_ref()
                            .map(|l| l.current.as_ref().map(|c| c.0 == m.lease_id)),
                        Ok(Some(true))
                    )
                } && api.inner.shared.lease_remaining().is_some();
                if !ok {
                    let why = api.holder(&{
                        let mut r = Request::new(());
                        if let Ok(v) = m.lease_id.parse() {
                            r.metadata_mut().insert(LEASE_HEADER, v);
                        }
                        r
                    });
                    let st = match why {
                        Err(e) => Status::from(e),
                        Ok(()) => Status::aborted("the control lease is no longer valid"),
                    };
                    let _ = tx.send(Err(st)).await;
                    break;
                }
                api.inner.shared.renew_lease(api.inner.opts.lease_timeout);
                let rem = api
                    .inner
                    .shared
                    .lease_remaining()
                    .map_or(0, |d| d.as_millis() as u32);
                if tx
                    .send(Ok(pb::LeaseStatus {
                        valid: true,
                        remaining_ms: rem,
                    }))
                    .await
                    .is_err()
                {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn get_status(&self, _req: Request<pb::Empty>) -> Result<Response<pb::Status>, Status> {
        Ok(Response::new(self.status_pb()))
    }

    async fn arm(&self, req: Request<pb::Empty>) -> Result<Response<pb::Status>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::Arm).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn disarm(&self, req: Request<pb::Empty>) -> Result<Response<pb::Status>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::Disarm).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn emergency_stop(
        &self,
        req: Request<pb::EmergencyStopRequest>,
    ) -> Result<Response<pb::Status>, Status> {
        let reason = req.into_inner().reason;
        let reason = if reason.is_empty() {
            "requested by a client".to_string()
        } else {
            reason
        };
        // Answered once the loop has latched the stop (within one period).
        self.ask(|r| Cmd::EStop(reason, r)).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn clear_emergency_stop(
        &self,
        req: Request<pb::Empty>,
    ) -> Result<Response<pb::Status>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::ClearEStop).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn calibrate(
        &self,
        req: Request<pb::CalibrateRequest>,
    ) -> Result<Response<pb::CalibrateReply>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let d = if r.duration_s == 0.0 {
            2.0
        } else {
            r.duration_s
        };
        if !(0.25..=60.0).contains(&d) {
            return Err(ServerError::InvalidArgument(format!(
                "duration_s = {}: must be 0 (2 s) or in [0.25, 60]",
                r.duration_s
            ))
            .into());
        }
        let file = match &self.inner.opts.rig {
            RigSpec::Serial { calibration, .. } => calibration.clone(),
            _ => None,
        };
        if r.write && file.is_none() {
            return Err(ServerError::FailedPrecondition(
                "write refused: the server has no calibration file (serve --calibration FILE)"
                    .into(),
            )
            .into());
        }
        let frames = (d / self.inner.opts.ts).ceil() as u32;
        let wall = Duration::from_secs_f64(d / self.inner.opts.time_scale) + Duration::from_secs(3);
        let c = self
            .ask_within(wall, |reply| Cmd::Calibrate(frames, reply))
            .await?;
        let mut written_to = String::new();
        if r.write
            && let Some(path) = file
        {
            c.new
                .save(&path)
                .map_err(|e| ServerError::Unavailable(e.to_string()))?;
            written_to = path.display().to_string();
        }
        Ok(Response::new(pb::CalibrateReply {
            frames: c.frames,
            gyro_offset: c.new.gyro.offset,
            accel_offset_x: c.new.accelerometer.offset_x,
            accel_offset_z: c.new.accelerometer.offset_z,
            old_gyro_offset: c.old.gyro.offset,
            old_accel_offset_x: c.old.accelerometer.offset_x,
            old_accel_offset_z: c.old.accelerometer.offset_z,
            written_to,
        }))
    }
}

#[tonic::async_trait]
impl pb::attitude_server::Attitude for Api {
    async fn set_setpoint(
        &self,
        req: Request<pb::SetpointRequest>,
    ) -> Result<Response<pb::Empty>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let deg = self.envelope("theta_ref_deg", r.theta_ref_deg)?;
        if r.ttl_ms > 3_600_000 {
            return Err(ServerError::InvalidArgument(format!(
                "ttl_ms = {}: must be at most 3600000 (0 for none)",
                r.ttl_ms
            ))
            .into());
        }
        let ttl = (r.ttl_ms > 0).then(|| Duration::from_millis(r.ttl_ms as u64));
        // Checked against the loop's published state and queued without waiting for the next
        // period, so a setpoint costs a round trip, not a loop period. The loop checks again
        // when it applies it (a setpoint that loses a race with a disarm is dropped).
        let st = self.inner.shared.status();
        if st.safety != Safety::Armed {
            return Err(ServerError::FailedPrecondition(format!(
                "setpoint refused: the rig is {:?}, not Armed",
                st.safety
            ))
            .into());
        }
        if st.sequence_running {
            return Err(ServerError::FailedPrecondition(
                "setpoint refused: a sequence is running (cancel it first)".into(),
            )
            .into());
        }
        let (reply, _) = oneshot::channel();
        self.tell(Cmd::Setpoint { deg, ttl, reply })?;
        Ok(Response::new(pb::Empty {}))
    }

    type RunSequenceStream = Stream2<pb::SequenceProgress>;

    async fn run_sequence(
        &self,
        req: Request<pb::SequenceRequest>,
    ) -> Result<Response<Self::RunSequenceStream>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let steps: Vec<(f64, f64)> = if r.paper {
            [0.0, -15.0, 0.0, 15.0, 0.0]
                .iter()
                .map(|&v| (v, 10.0))
                .collect()
        } else {
            if r.steps.is_empty() || r.steps.len() > 1000 {
                return Err(ServerError::InvalidArgument(format!(
                    "steps: {} given, need 1 to 1000 (or set paper)",
                    r.steps.len()
                ))
                .into());
            }
            let mut v = Vec::new();
            for (i, s) in r.steps.iter().enumerate() {
                let deg = self.envelope(&format!("steps[{i}].theta_ref_deg"), s.theta_ref_deg)?;
                if !s.hold_s.is_finite() || s.hold_s <= 0.0 || s.hold_s > 3600.0 {
                    return Err(ServerError::InvalidArgument(format!(
                        "steps[{i}].hold_s = {}: must be in (0, 3600] s",
                        s.hold_s
                    ))
                    .into());
                }
                v.push((deg, s.hold_s));
            }
            v
        };
        let rate = finite("progress_rate_hz", r.progress_rate_hz)?;
        if rate < 0.0 {
            return Err(ServerError::InvalidArgument(format!(
                "progress_rate_hz = {rate}: must be >= 0"
            ))
            .into());
        }
        // Messages per wall-clock second, as for telemetry.
        let loop_rate = self.inner.opts.time_scale / self.inner.opts.ts;
        let every = if rate <= 0.0 || rate >= loop_rate {
            1
        } else {
            (loop_rate / rate).round() as u32
        };
        let (ptx, mut prx) = mpsc::unbounded_channel();
        self.ask(|reply| Cmd::Sequence {
            steps,
            every,
            progress: ptx,
            reply,
        })
        .await?;
        let (tx, rx) = mpsc::channel(64);
        tokio::spawn(async move {
            while let Some(p) = prx.recv().await {
                let s = p.sample;
                let msg = pb::SequenceProgress {
                    step: p.step,
                    t_s: s.t,
                    theta_ref_deg: s.theta_ref,
                    theta_deg: s.theta,
                    theta_hat_deg: s.theta_hat,
                    tracking_error_deg: s.theta_ref - s.theta,
                    summary: p.summary.map(|m| pb::StepSummary {
                        step: p.step,
                        from_deg: m.from,
                        to_deg: m.to,
                        overshoot_pct: m.overshoot_pct,
                        settling_time_s: m.settling_time.unwrap_or(-1.0),
                        steady_state_error_deg: m.steady_state_error,
                        iae: m.iae,
                    }),
                    done: p.done,
                };
                if tx.send(Ok(msg)).await.is_err() || p.done {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn cancel_sequence(
        &self,
        req: Request<pb::Empty>,
    ) -> Result<Response<pb::Empty>, Status> {
        self.holder(&req)?;
        self.tell(Cmd::CancelSequence)?;
        Ok(Response::new(pb::Empty {}))
    }
}

fn filter_pb(c: &FilterConfig) -> pb::FilterConfig {
    pb::FilterConfig {
        kind: filter_kind_pb(c.kind) as i32,
        a_c: Some(c.params.a_c),
        q: Some(c.params.q),
        r_a: Some(c.params.r_a),
        r_g: Some(c.params.r_g),
        q_bias: Some(c.params.q_bias()),
    }
}

fn filter_core(p: &pb::FilterConfig) -> Result<FilterConfig, ServerError> {
    let kind = match pb::FilterKind::try_from(p.kind) {
        Ok(pb::FilterKind::Complementary) => FilterKind::Cf,
        Ok(pb::FilterKind::Kalman) => FilterKind::Kf,
        Ok(pb::FilterKind::IndirectKalman) => FilterKind::Ikf,
        Ok(pb::FilterKind::BiasKalman) => FilterKind::Bkf,
        _ => {
            return Err(ServerError::InvalidArgument(format!(
                "kind = {}: must be COMPLEMENTARY, KALMAN, INDIRECT_KALMAN or BIAS_KALMAN",
                p.kind
            )));
        }
    };
    let d = FilterParams::default();
    let c = FilterConfig {
        kind,
        params: FilterParams {
            a_c: p.a_c.unwrap_or(d.a_c),
            q: p.q.unwrap_or(d.q),
            r_a: p.r_a.unwrap_or(d.r_a),
            r_g: p.r_g.unwrap_or(d.r_g),
            q_bias: p.q_bias,
            bias_p0: d.bias_p0,
        },
    };
    // Every field given must be valid, also those this kind does not use (they are stored and
    // read back), so the parameters are checked against every kind.
    for k in FilterKind::ALL {
        FilterConfig {
            kind: k,
            params: c.params,
        }
        .validate()
        .map_err(|e| ServerError::InvalidArgument(e.to_string()))?;
    }
    Ok(c)
}

#[tonic::async_trait]
impl pb::estimator_server::Estimator for Api {
    async fn set_filter(
        &self,
        req: Request<pb::FilterConfig>,
    ) -> Result<Response<pb::FilterConfig>, Status> {
        self.holder(&req)?;
        let c = filter_core(req.get_ref())?;
        let c = self.ask(|r| Cmd::SetFilter(c, r)).await?;
        Ok(Response::new(filter_pb(&c)))
    }

    async fn get_filter(
        &self,
        _req: Request<pb::Empty>,
    ) -> Result<Response<pb::FilterConfig>, Status> {
        let s = self.inner.shared.status();
        let c = s
            .filter
            .unwrap_or(FilterConfig::default_for(FilterKind::Cf));
        Ok(Response::new(filter_pb(&c)))
    }
}

fn gains_pb(c: &ControllerConfig) -> pb::Gains {
    pb::Gains {
        kd: c.gains.kd,
        kp: c.gains.kp,
        ki: c.gains.ki,
        structure: structure_pb(c.structure) as i32,
    }
}

#[tonic::async_trait]
impl pb::controller_server::Controller for Api {
    async fn set_gains(&self, req: Request<pb::Gains>) -> Result<Response<pb::Gains>, Status> {
        self.holder(&req)?;
        let g = req.into_inner();
        let structure = structure_core(g.structure, "structure")?;
        let gains = Gains {
            kp: g.kp,
            ki: g.ki,
            kd: g.kd,
        };
        gains
            .validate()
            .map_err(|e| ServerError::InvalidArgument(e.to_string()))?;
        let mut c = self.inner.shared.status().controller.unwrap_or_default();
        c.gains = gains;
        c.structure = structure;
        let c = self.ask(|r| Cmd::SetController(c, r)).await?;
        Ok(Response::new(gains_pb(&c)))
    }

    async fn get_gains(&self, _req: Request<pb::Empty>) -> Result<Response<pb::Gains>, Status> {
        Ok(Response::new(gains_pb(
            &self.inner.shared.status().controller.unwrap_or_default(),
        )))
    }

    async fn design_gains(
        &self,
        req: Request<pb::DesignRequest>,
    ) -> Result<Response<pb::DesignReply>, Status> {
        if req.get_ref().apply {
            self.holder(&req)?;
        }
        let r = req.into_inner();
        let alpha1 = finite("alpha1", r.alpha1)?;
        let mode = match r.tau {
            Some(t) => Mode::Tau(finite("tau", t)?),
            None => Mode::Ratios,
        };
        // The design samples a predicted step response: CPU work that must not hold up the
        // async workers (an EmergencyStop must get through), and one at a time.
        let _permit = self.inner.design.try_acquire().map_err(|_| {
            ServerError::Unavailable("another gain design is running; try again".into())
        })?;
        let d =
            tokio::task::spawn_blocking(move || cra::design(&RigParams::default(), alpha1, mode))
                .await
                .map_err(|_| ServerError::Unavailable("the gain design failed".into()))?
                .map_err(|e| ServerError::InvalidArgument(e.to_string()))?;
        let a = &d.analysis;
        let structure = if r.structure == 0 {
            Structure::PiD
        } else {
            structure_core(r.structure, "structure")?
        };
        let mut c = self.inner.shared.status().controller.unwrap_or_default();
        c.gains = a.gains;
        c.structure = structure;
        let mut applied = false;
        if r.apply {
            self.ask(|rp| Cmd::SetController(c, rp)).await?;
            applied = true;
        }
        let os =
            |m: &Option<crate::core::metrics::StepMetrics>| m.map_or(f64::NAN, |m| m.overshoot_pct);
        let st = |m: &Option<crate::core::metrics::StepMetrics>| {
            m.and_then(|m| m.settling_time).unwrap_or(-1.0)
        };
        Ok(Response::new(pb::DesignReply {
            gains: Some(gains_pb(&c)),
            tau: a.tau,
            alphas: a.alphas.clone(),
            stable: a.stable,
            overshoot_fig4_pct: os(&a.fig4),
            overshoot_ipd_pct: os(&a.ipd),
            settling_fig4_s: st(&a.fig4),
            settling_ipd_s: st(&a.ipd),
            poles_re: a.poles.iter().map(|p| p[0]).collect(),
            poles_im: a.poles.iter().map(|p| p[1]).collect(),
            applied,
        }))
    }
}

fn motor(v: i32) -> Result<MotorId, ServerError> {
    match pb::Motor::try_from(v) {
        Ok(pb::Motor::Right) => Ok(MotorId::Right),
        Ok(pb::Motor::Left) => Ok(MotorId::Left),
        _ => Err(ServerError::InvalidArgument(format!(
            "motor = {v}: must be RIGHT (1) or LEFT (2)"
        ))),
    }
}

impl Api {
    fn motor_states(&self) -> pb::MotorStates {
        let s = self.inner.shared.status();
        pb::MotorStates {
            motors: vec![
                pb::MotorState {
                    motor: pb::Motor::Right as i32,
                    pwm_command: s.pwm_cmd[0],
                    pwm_target: s.pwm_target[0],
                },
                pb::MotorState {
                    motor: pb::Motor::Left as i32,
                    pwm_command: s.pwm_cmd[1],
                    pwm_target: s.pwm_target[1],
                },
            ],
            safety: safety_pb(s.safety) as i32,
            slew_rate_pwm_per_s: SLEW,
        }
    }

    fn pwm_in_range(&self, name: &str, v: f64) -> Result<f64, ServerError> {
        let (lo, hi) = self.inner.shared.status().pwm_range;
        if !v.is_finite() || v < lo || v > hi {
            return Err(ServerError::InvalidArgument(format!(
                "{name} = {v}: must be within the PWM range [{lo}, {hi}]"
            )));
        }
        Ok(v)
    }
}

/// Slew limit of direct PWM (per rig second).
pub const SLEW: f64 = 100.0;

#[tonic::async_trait]
impl pb::motors_server::Motors for Api {
    async fn get_motor_state(
        &self,
        _req: Request<pb::Empty>,
    ) -> Result<Response<pb::MotorStates>, Status> {
        Ok(Response::new(self.motor_states()))
    }

    async fn enter_test_mode(
        &self,
        req: Request<pb::Empty>,
    ) -> Result<Response<pb::MotorStates>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::EnterTest).await?;
        Ok(Response::new(self.motor_states()))
    }

    async fn exit_test_mode(
        &self,
        req: Request<pb::Empty>,
    ) -> Result<Response<pb::MotorStates>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::ExitTest).await?;
        Ok(Response::new(self.motor_states()))
    }

    async fn set_motor_pwm(
        &self,
        req: Request<pb::MotorPwmRequest>,
    ) -> Result<Response<pb::MotorStates>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let m = motor(r.motor)?;
        let pwm = self.pwm_in_range("pwm", r.pwm)?;
        if r.ttl_ms == 0 || r.ttl_ms > 10_000 {
            return Err(ServerError::InvalidArgument(format!(
                "ttl_ms = {}: must be in 1..=10000",
                r.ttl_ms
            ))
            .into());
        }
        let ttl = Duration::from_millis(r.ttl_ms as u64);
        self.ask(|reply| Cmd::SetPwm {
            motor: m,
            pwm,
            ttl,
            reply,
        })
        .await?;
        Ok(Response::new(self.motor_states()))
    }

    type RunThrustTestStream = Stream2<pb::ThrustSample>;

    async fn run_thrust_test(
        &self,
        req: Request<pb::ThrustTestRequest>,
    ) -> Result<Response<Self::RunThrustTestStream>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let m = motor(r.motor)?;
        let base = self.pwm_in_range("base_pwm", r.base_pwm)?;
        self.pwm_in_range("base_pwm + step_pwm", r.base_pwm + r.step_pwm)?;
        let d = finite("duration_s", r.duration_s)?;
        if d <= 0.0 || d > 60.0 {
            return Err(ServerError::InvalidArgument(format!(
                "duration_s = {d}: must be in (0, 60]"
            ))
            .into());
        }
        let (otx, mut orx) = mpsc::unbounded_channel();
        self.ask(|reply| Cmd::ThrustTest {
            motor: m,
            base,
            step: r.step_pwm,
            duration: d,
            out: otx,
            reply,
        })
        .await?;
        let (tx, rx) = mpsc::channel(64);
        tokio::spawn(async move {
            while let Some(p) = orx.recv().await {
                if p.done {
                    break;
                }
                let s = pb::ThrustSample {
                    t_s: p.t,
                    pwm_r: p.pwm[0],
                    pwm_l: p.pwm[1],
                    theta_deg: p.theta,
                    y_g_dps: p.y_g,
                };
                if tx.send(Ok(s)).await.is_err() {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

#[tonic::async_trait]
impl pb::telemetry_server::Telemetry for Api {
    type SubscribeStream = Stream2<pb::TelemetrySample>;

    async fn subscribe(
        &self,
        req: Request<pb::SubscribeRequest>,
    ) -> Result<Response<Self::SubscribeStream>, Status> {
        let rate = finite("rate_hz", req.get_ref().rate_hz)?;
        if rate < 0.0 {
            return Err(
                ServerError::InvalidArgument(format!("rate_hz = {rate}: must be >= 0")).into(),
            );
        }
        let loop_rate = 1.0 / self.inner.opts.ts * self.inner.opts.time_scale;
        let every = if rate <= 0.0 || rate >= loop_rate {
            1
        } else {
            (loop_rate / rate).round().max(1.0) as u64
        };
        let mut sub = self.inner.telemetry.subscribe();
        let (tx, rx) = mpsc::channel(256);
        let mut shutdown = self.inner.shutdown.clone();
        // Each subscriber has its own task and bounded queue: when the client is slow, its
        // samples are dropped and counted here; the loop and other subscribers never wait.
        tokio::spawn(async move {
            // Drops are counted from the gaps between the samples actually delivered: a sample
            // lost to a full queue or to lagging behind the ring shows up as a gap.
            let mut dropped = 0u64;
            let mut last_sent: Option<u64> = None;
            loop {
                let s = tokio::select! {
                    s = sub.recv() => s,
                    _ = shutdown.changed() => break,
                };
                match s {
                    Ok(s) => {
                        if s.seq % every != 0 {
                            continue;
                        }
                        let lost = last_sent.map_or(0, |l| ((s.seq - l) / every).saturating_sub(1));
                        match tx.try_send(Ok(record::to_pb(&s, dropped + lost))) {
                            Ok(()) => {
                                dropped += lost;
                                last_sent = Some(s.seq);
                            }
                            Err(mpsc::error::TrySendError::Full(_)) => {}
                            Err(mpsc::error::TrySendError::Closed(_)) => break,
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

/// Compares two byte strings in time that depends only on their lengths.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn auth(token: Option<Arc<String>>) -> impl Fn(Request<()>) -> Result<Request<()>, Status> + Clone {
    move |req: Request<()>| {
        let Some(t) = &token else { return Ok(req) };
        let got = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        let presented = got.strip_prefix("Bearer ").unwrap_or("");
        if constant_time_eq(presented.as_bytes(), t.as_bytes()) {
            Ok(req)
        } else if got.is_empty() {
            Err(Status::unauthenticated(
                "missing authorization metadata: send 'authorization: Bearer <token>'",
            ))
        } else {
            Err(Status::unauthenticated("invalid bearer token"))
        }
    }
}

/// The server's simulated rig: the paper's plant with light viscous friction (0.3 /s), so that a
/// disarmed bar comes to rest as a real one does instead of coasting for ever.
pub const SIM_RIG: RigParams = RigParams {
    a: 0.3129,
    b: 10.0,
    l: 0.25,
    j: 0.0219,
    u_nom: 50.0,
    pwm_min: 0.0,
    pwm_max: 100.0,
    saturation: false,
    dead_band: 0.0,
    viscous: 0.3,
    coulomb: 0.0,
    pendulum: 0.0,
};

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
            let _ = h.cmd.try_send(Cmd::Shutdown(tx));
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

/// Starts the loop and the gRPC server; returns once the socket is bound.
pub async fn start(opts: ServeOptions) -> Result<Running, ServerError> {
    let bad = |m: String| ServerError::Startup(m);
    if !(opts.time_scale.is_finite() && opts.time_scale > 0.0 && opts.time_scale <= 1000.0) {
        return Err(bad(format!(
            "--time-scale {}: must be in (0, 1000]",
            opts.time_scale
        )));
    }
    if !(opts.ts.is_finite() && (0.001..=1.0).contains(&opts.ts)) {
        return Err(bad(format!(
            "--ts {}: must be in [0.001, 1] s (up to 1 kHz)",
            opts.ts
        )));
    }
    if !(opts.envelope_deg.is_finite() && opts.envelope_deg > 0.0 && opts.envelope_deg <= 90.0) {
        return Err(bad(format!(
            "--envelope {}: must be in (0, 90] deg",
            opts.envelope_deg
        )));
    }
    if opts.lease_timeout < Duration::from_millis(20)
        || opts.lease_timeout > Duration::from_secs(60)
    {
        return Err(bad(format!(
            "--lease-timeout-ms {}: must be in [20, 60000]",
            opts.lease_timeout.as_millis()
        )));
    }
    let protected = opts.token.is_some() && opts.tls.is_some();
    if !(opts.listen.ip().is_loopback() || protected || opts.insecure) {
        return Err(bad(format!(
            "refusing to listen on {} without both --token-file and TLS (--tls-cert/--tls-key); pass --insecure to override",
            opts.listen
        )));
    }
    let rig: Box<dyn Rig> = match &opts.rig {
        RigSpec::Sim => Box::new(
            SimRig::new(SIM_RIG, SensorParams::default(), opts.ts, opts.seed)
                .map_err(|e| bad(e.to_string()))?,
        ),
        RigSpec::Fmu(path, map) => {
            let p = RigParams::default();
            Box::new(
                crate::rig::FmuRig::new(path, map, opts.ts, p.u_nom, (p.pwm_min, p.pwm_max))
                    .map_err(|e| bad(e.to_string()))?,
            )
        }
        RigSpec::Serial {
            device,
            calibration,
            link,
        } => {
            let cal = match calibration {
                Some(p) => {
                    crate::rig::calib::Calibration::load(p).map_err(|e| bad(e.to_string()))?
                }
                None => {
                    tracing::warn!(
                        "serial rig without --calibration: using the nominal calibration"
                    );
                    crate::rig::calib::Calibration::default()
                }
            };
            let link = crate::rig::serial::LinkConfig {
                ts: opts.ts,
                ..*link
            };
            // The link keeps retrying in the background: the server starts even if the rig is
            // not connected yet (status says why), and arming waits for a healthy link.
            Box::new(
                crate::rig::serial::SerialRig::open(device, cal, link, Duration::from_secs(2))
                    .map_err(|e| bad(e.to_string()))?,
            )
        }
    };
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
    };
    let lh = control_loop::spawn(lcfg, rig, law, rec_tx).map_err(|e| bad(e.to_string()))?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let api = Api {
        inner: Arc::new(Inner {
            cmd: lh.cmd.clone(),
            telemetry: lh.telemetry.clone(),
            shared: lh.shared.clone(),
            lease: Mutex::new(LeaseState {
                current: None,
                revoked: VecDeque::new(),
                counter: 0,
            }),
            opts: opts.clone(),
            shutdown: stop_rx.clone(),
            design: tokio::sync::Semaphore::new(1),
        }),
    };
    let listener = tokio::net::TcpListener::bind(opts.listen)
        .await
        .map_err(|e| bad(format!("cannot listen on {}: {e}", opts.listen)))?;
    let addr = listener.local_addr().map_err(|e| bad(e.to_string()))?;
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
    let token = opts.token.clone().map(Arc::new);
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
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::DESCRIPTOR)
        .build_v1()
        .map_err(|e| bad(format!("reflection: {e}")))?;
    let a = auth(token);
    let router = web::builder(builder)
        .add_service(health)
        .add_service(tonic::service::interceptor::InterceptedService::new(
            reflection,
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
    let incoming = tokio_stream::wrappers::TcpListenerStream::new(listener);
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
