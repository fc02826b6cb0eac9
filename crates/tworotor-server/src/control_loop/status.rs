//! What the loop publishes for the handlers: the status snapshot (refreshed every period without
//! blocking) and the lease deadline, in one [`Shared`].
//!
//! The snapshot is swapped in whole (`arc_swap`): a reader never holds up the loop and the loop
//! never skips a publication because a reader was in the middle of one, so what a command's
//! reply reports (the latched e-stop of an EmergencyStop) is the state the loop just reached.

use super::messages::Safety;
use super::{Loop, LoopSample};
use arc_swap::ArcSwap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tworotor_core::controller::ControllerConfig;
use tworotor_core::estimator::FilterConfig;

/// The loop's state as others may read it (updated every period without blocking).
#[derive(Debug, Clone, Default)]
pub struct StatusSnap {
    pub safety: Safety,
    pub latched_cause: String,
    pub later_estops: u32,
    pub last_estop_reason: String,
    pub estop: bool,
    pub rig: String,
    pub rig_healthy: bool,
    pub last: LoopSample,
    pub settled: bool,
    pub overruns: u64,
    pub late_periods: u64,
    pub sequence_running: bool,
    pub filter: Option<FilterConfig>,
    pub controller: Option<ControllerConfig>,
    pub pwm_cmd: [f64; 2],
    pub pwm_target: [f64; 2],
    pub u_nom: f64,
    pub pwm_range: (f64, f64),
    pub realtime: bool,
    pub link: Option<tworotor_rig::serial::LinkStats>,
}

/// State shared between the loop and the handlers.
#[derive(Debug)]
pub struct Shared {
    epoch: Instant,
    /// Lease deadline in ns since `epoch`; 0 when nobody holds the lease.
    lease_deadline_ns: AtomicU64,
    pub(super) status: ArcSwap<StatusSnap>,
}

impl Shared {
    pub(super) fn new() -> Self {
        Shared {
            epoch: Instant::now(),
            lease_deadline_ns: AtomicU64::new(0),
            status: ArcSwap::from_pointee(StatusSnap::default()),
        }
    }

    fn now_ns(&self) -> u64 {
        self.epoch.elapsed().as_nanos() as u64
    }

    /// Extends (or grants) the lease until `timeout` from now.
    pub fn renew_lease(&self, timeout: Duration) {
        let d = self.now_ns() + timeout.as_nanos() as u64;
        self.lease_deadline_ns.store(d.max(1), Ordering::SeqCst);
    }

    /// Ends the lease at once.
    pub fn revoke_lease(&self) {
        self.lease_deadline_ns.store(0, Ordering::SeqCst);
    }

    /// Time left on the lease; `None` if none or expired.
    pub fn lease_remaining(&self) -> Option<Duration> {
        let d = self.lease_deadline_ns.load(Ordering::SeqCst);
        let now = self.now_ns();
        (d > now).then(|| Duration::from_nanos(d - now))
    }

    /// A copy of the latest status.
    pub fn status(&self) -> StatusSnap {
        StatusSnap::clone(&self.status.load())
    }
}

impl Loop {
    /// Publishes the status with `last` as the latest sample.
    pub(super) fn publish_status(&self, last: &LoopSample) {
        let mut s = StatusSnap::clone(&self.shared.status.load());
        s.safety = self.safe.safety;
        s.latched_cause.clone_from(&self.safe.cause);
        s.later_estops = self.safe.later_estops;
        s.last_estop_reason.clone_from(&self.safe.last_estop_reason);
        s.estop = self.safe.estop;
        s.rig_healthy = self.health.healthy;
        s.last = *last;
        s.settled = self.settle.settled(self.cfg.ts);
        s.overruns = self.timing.overruns;
        s.late_periods = self.timing.late_periods;
        s.sequence_running = self.reference.run.is_some();
        s.filter = Some(self.law.config().filter);
        s.controller = Some(self.law.config().controller);
        s.pwm_cmd = self.motors.cmd;
        s.pwm_target = self.motors.target;
        s.realtime = self.timing.realtime;
        s.link.clone_from(&self.health.link);
        self.shared.status.store(Arc::new(s));
    }

    /// Publishes the rig's fixed facts once, before the first period.
    pub(super) fn publish_rig(&self) {
        let mut s = StatusSnap::clone(&self.shared.status.load());
        s.rig = self.rig.name();
        s.u_nom = self.rig.u_nom();
        s.pwm_range = self.rig.pwm_range();
        self.shared.status.store(Arc::new(s));
    }
}
