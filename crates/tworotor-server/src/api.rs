//! The state behind every service ([`Api`]) and what the handlers share: asking the loop,
//! checking the lease, and the value checks that depend on the running server (envelope, PWM
//! range).

use super::auth::Caller;
use super::control_loop::{self, Cmd, LoopError};
use super::convert;
use super::error::ServerError;
use super::lease::{LEASE_HEADER, Leases};
use super::options::ServeOptions;
use super::pb;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{oneshot, watch};
use tokio_stream::Stream;
use tonic::{Request, Status};
use tworotor_core::Shortest;

/// Slew limit of direct PWM (per rig second).
pub const SLEW: f64 = 100.0;

/// How long a handler waits for the loop's answer to a command.
const ASK_TIMEOUT: Duration = Duration::from_secs(2);

/// A server stream as tonic takes it.
pub type Stream2<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

pub(super) struct Inner {
    pub cmd: std::sync::mpsc::SyncSender<Cmd>,
    pub telemetry: tokio::sync::broadcast::Sender<control_loop::LoopSample>,
    pub shared: Arc<control_loop::Shared>,
    pub lease: Leases,
    pub opts: ServeOptions,
    pub shutdown: watch::Receiver<bool>,
    /// One CRA design at a time (each can take a fifth of a second of CPU), off the async workers.
    pub design: tokio::sync::Semaphore,
}

/// The service: one struct behind all six gRPC services (one file each).
#[derive(Clone)]
pub struct Api {
    pub(super) inner: Arc<Inner>,
}

impl std::fmt::Debug for Api {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Api")
    }
}

impl Api {
    /// Sends a command and waits (up to 2 s) for the loop's answer.
    pub(super) async fn ask<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<Result<T, LoopError>>) -> Cmd,
    ) -> Result<T, ServerError> {
        self.ask_within(ASK_TIMEOUT, make).await
    }

    pub(super) async fn ask_within<T>(
        &self,
        within: Duration,
        make: impl FnOnce(oneshot::Sender<Result<T, LoopError>>) -> Cmd,
    ) -> Result<T, ServerError> {
        let (tx, rx) = oneshot::channel();
        self.tell(make(tx))?;
        match tokio::time::timeout(within, rx).await {
            Ok(Ok(r)) => r.map_err(ServerError::from),
            _ => Err(ServerError::Unavailable(format!(
                "the control loop did not answer within {:.1} s",
                within.as_secs_f64()
            ))),
        }
    }

    /// Sends a command that has no answer.
    pub(super) fn tell(&self, c: Cmd) -> Result<(), ServerError> {
        self.inner.cmd.try_send(c).map_err(|_| {
            ServerError::Unavailable(
                "the control loop is not accepting commands (busy or stopped)".into(),
            )
        })
    }

    /// Checks that the caller holds the valid lease.
    pub(super) fn holder<T>(&self, req: &Request<T>) -> Result<(), ServerError> {
        let id = req
            .metadata()
            .get(LEASE_HEADER)
            .and_then(|v| v.to_str().ok());
        self.inner.lease.check(id, &Caller::of(req))
    }

    pub(super) fn status_pb(&self) -> pb::Status {
        convert::status_pb(
            self.inner.shared.status(),
            self.inner.lease.holder_name(),
            self.inner.opts.ts,
            self.inner.opts.envelope_deg,
        )
    }

    /// An angle field within the envelope.
    pub(super) fn envelope(&self, name: &str, v: f64) -> Result<f64, ServerError> {
        let e = self.inner.opts.envelope_deg;
        if !v.is_finite() || v.abs() > e {
            return Err(ServerError::InvalidArgument(format!(
                "{name} = {}: must be finite and within +-{e} deg (the envelope)",
                Shortest(v)
            )));
        }
        Ok(v)
    }

    /// A PWM field within the rig's range.
    pub(super) fn pwm_in_range(&self, name: &str, v: f64) -> Result<f64, ServerError> {
        let (lo, hi) = self.inner.shared.status().pwm_range;
        if !v.is_finite() || v < lo || v > hi {
            return Err(ServerError::InvalidArgument(format!(
                "{name} = {}: must be within the PWM range [{lo}, {hi}]",
                Shortest(v)
            )));
        }
        Ok(v)
    }

    pub(super) fn motor_states(&self) -> pb::MotorStates {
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
            safety: convert::safety_pb(s.safety) as i32,
            slew_rate_pwm_per_s: SLEW,
        }
    }
}
