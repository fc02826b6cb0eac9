//! What the loop publishes for the handlers: the status snapshot (refreshed every period without
//! blocking) and the lease deadline, in one [`Shared`].

use super::messages::Safety;
use super::{Loop, LoopSample};
use std::sync::Mutex;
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
    pub(super) status: Mutex<StatusSnap>,
}

impl Shared {
    pub(super) fn new() -> Self {
        Shared {
            epoch: Instant::now(),
            lease_deadline_ns: AtomicU64::new(0),
            status: Mutex::new(StatusSnap::default()),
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
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

impl Loop {
    /// Publishes the status with `last` as the latest sample (skipped if a reader holds the
    /// lock: the loop never waits; the next period publishes again).
    pub(super) fn publish_status(&self, last: &LoopSample) {
        if let Ok(mut s) = self.shared.status.try_lock() {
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
        }
    }

    /// Publishes the rig's fixed facts once, before the first period.
    pub(super) fn publish_rig(&self) {
        if let Ok(mut s) = self.shared.status.lock() {
            s.rig = self.rig.name();
            s.u_nom = self.rig.u_nom();
            s.pwm_range = self.rig.pwm_range();
        }
    }
}
