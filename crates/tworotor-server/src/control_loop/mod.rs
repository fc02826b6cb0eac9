//! The real-time control loop: a dedicated thread that owns the rig and the control law and
//! runs at absolute deadlines of period Ts (divided by the time scale).
//!
//! Architecture Invariant: the loop never waits on a client. Commands arrive through a bounded
//! channel that it drains without blocking; replies go through oneshot channels; telemetry
//! leaves through a broadcast ring (a slow subscriber lags, the loop does not) and, for the
//! recorder, an unbounded channel (so that the recording has no gaps).
//!
//! Safety rules (`rules`), checked every period: an armed rig (or one in motor test) whose lease
//! has expired, whose link fails, whose loop overran five periods in a row, or whose period
//! started more than `--max-stall-periods` periods late (a stalled host) goes to the safe state
//! (motors at their safe PWM), disarms, and latches the cause. A rig fault while the motors are
//! off is latched too (`rules::SafetyState::latch_idle`), so the operator sees it. An emergency
//! stop does the same and latches until the lease holder clears it while disarmed.
//!
//! One file per concern: `messages` (the commands and what they answer), `commands` (the
//! loop's side of each), `rules`, `sequence` (the reference), `motor_test`, `calibration`,
//! `status`; this file holds the period itself.

mod calibration;
mod commands;
mod messages;
mod motor_test;
pub mod rules;
mod sequence;
mod status;

pub use messages::{
    Calibrated, Cmd, Cut, LoopError, MotorId, Progress, Reply, Safety, ThrustPoint,
};
pub use rules::ENVELOPE_MARGIN_DEG;
pub use status::{Shared, StatusSnap};

use calibration::CalRun;
use motor_test::MotorCommands;
use rules::{SafetyState, Settle};
use sequence::ReferenceState;
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;
use tworotor_core::control::{ControlLaw, LawConfig};
use tworotor_core::estimator::FilterKind;
use tworotor_rig::Rig;

/// One loop period, as telemetry and the recording carry it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopSample {
    pub t: f64,
    pub seq: u64,
    pub theta_ref: f64,
    pub theta: f64,
    pub theta_hat: f64,
    pub y_a: f64,
    pub y_g: f64,
    pub u: f64,
    pub u_r: f64,
    pub u_l: f64,
    pub bias_hat: f64,
    pub filter: Option<FilterKind>,
    pub safety: Safety,
    pub work_us: f64,
    pub late_us: f64,
    /// Periods so far that started a whole period or more late.
    pub late_periods: u64,
    /// Wall-clock production time (ns since the Unix epoch).
    pub wall_ns: u64,
    /// The rig's readings were trusted this period.
    pub healthy: bool,
    /// Round trip of the rig link's last command (us); 0 without a link.
    pub link_rtt_us: f64,
}

/// Static loop settings.
#[derive(Debug, Clone, Copy)]
pub struct LoopConfig {
    /// Control period in rig time (s).
    pub ts: f64,
    /// Rig time runs this many times faster than wall-clock.
    pub time_scale: f64,
    /// |theta_ref| and |theta_hat| allowed (deg).
    pub envelope_deg: f64,
    /// Slew limit of direct PWM in motor test (PWM per rig second).
    pub slew_pwm_per_s: f64,
    /// Overruns in a row that disarm.
    pub max_overruns: u32,
    /// A driving rig disarms when a period starts more than this many wall-clock periods
    /// ([`LoopConfig::wall_period`]) late (`--max-stall-periods`).
    pub max_stall_periods: u32,
}

impl LoopConfig {
    /// One control period in wall-clock time: Ts / K at time scale K. The unit both the
    /// late-period counter and the stall rule count in.
    pub fn wall_period(&self) -> Duration {
        Duration::from_secs_f64(self.ts / self.time_scale)
    }
}

/// Handles to a running loop.
#[derive(Debug)]
pub struct LoopHandle {
    pub cmd: mpsc::SyncSender<Cmd>,
    pub telemetry: broadcast::Sender<LoopSample>,
    pub shared: Arc<Shared>,
    pub thread: Option<std::thread::JoinHandle<()>>,
}

/// Whether the rig can be trusted, and what the loop last heard from its link.
#[derive(Debug)]
struct Health {
    /// The rig's readings (and commands) succeeded this period.
    healthy: bool,
    /// The rig's last fault, for refusals while it is unhealthy.
    fault: String,
    /// Whether the rig was last told to arm (`Rig::arm`) rather than halt.
    rig_armed: bool,
    /// The rig link's measurements as of this period.
    link: Option<tworotor_rig::serial::LinkStats>,
}

/// Period count and timing faults.
#[derive(Debug, Default)]
struct Timing {
    seq: u64,
    overruns: u64,
    overrun_run: u32,
    /// Periods that started a whole period or more after their deadline.
    late_periods: u64,
    realtime: bool,
}

struct Loop {
    cfg: LoopConfig,
    rig: Box<dyn Rig>,
    law: ControlLaw,
    shared: Arc<Shared>,
    telemetry: broadcast::Sender<LoopSample>,
    recorder: Option<mpsc::Sender<LoopSample>>,
    safe: SafetyState,
    health: Health,
    reference: ReferenceState,
    motors: MotorCommands,
    calibrating: Option<CalRun>,
    settle: Settle,
    timing: Timing,
    last: LoopSample,
}

/// The wall clock now, in ns since the Unix epoch (what `LoopSample::wall_ns` holds).
pub(crate) fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Loop {
    /// Arms the rig when the loop is about to drive the motors, halts it when it stops.
    fn sync_rig_arming(&mut self) {
        let driving = self.safe.safety.driving();
        if driving == self.health.rig_armed {
            return;
        }
        self.health.rig_armed = driving;
        let r = if driving {
            self.rig.arm()
        } else {
            self.rig.halt()
        };
        if let Err(e) = r {
            self.health.healthy = false;
            if driving {
                self.rig_fault(e.to_string());
                self.health.rig_armed = false;
                let _ = self.rig.halt();
            } else {
                self.safe.cause = format!("{}; halting the motors failed: {e}", self.safe.cause);
            }
        }
    }

    /// The loop: serve commands until the period's deadline, then run the period.
    fn run(mut self, rx: mpsc::Receiver<Cmd>) {
        // A real-time priority (SCHED_FIFO, Windows' time-critical), so that the async workers
        // cannot delay a period; without the privilege the loop runs at normal priority (the
        // status says which). On Windows, timed waits end on a 1 ms tick while the loop runs.
        self.timing.realtime = tworotor_rig::realtime::raise_current_thread().is_ok();
        let _timer = tworotor_rig::realtime::TimerResolution::one_ms();
        let period = self.cfg.wall_period();
        let mut deadline = Instant::now();
        self.publish_rig();
        loop {
            if !self.wait_for(deadline, &rx) {
                return;
            }
            let start = Instant::now();
            let late = start.saturating_duration_since(deadline);
            if late >= period {
                self.timing.late_periods += 1;
            }
            // Checked first: a stall also outlasts the lease, but the stall is the cause.
            if let Some(why) =
                rules::stalled(self.safe.safety, late, period, self.cfg.max_stall_periods)
            {
                self.fail_safe(why);
            }
            // Commands that came in while the loop was working, before this period's step.
            if !self.drain(&rx) {
                return;
            }
            let work = self.period(start, late);
            self.count_overrun(work > period);
            deadline += period;
            // After a long stall, restart the schedule instead of bursting to catch up.
            if Instant::now() > deadline + period * 4 {
                deadline = Instant::now();
            }
        }
    }

    /// The rig time of the current period.
    fn t_rig(&self) -> f64 {
        self.timing.seq as f64 * self.cfg.ts
    }

    /// Between periods, serves commands as they arrive until `deadline`: an e-stop or a disarm
    /// makes the motors safe at once (`Rig::halt`), not at the next period. False for a
    /// shutdown.
    fn wait_for(&mut self, deadline: Instant, rx: &mpsc::Receiver<Cmd>) -> bool {
        loop {
            let now = Instant::now();
            if now >= deadline {
                return true;
            }
            let c = match rx.recv_timeout(deadline - now) {
                Ok(c) => c,
                Err(mpsc::RecvTimeoutError::Timeout) => return true,
                Err(mpsc::RecvTimeoutError::Disconnected) => Cmd::Shutdown(None),
            };
            if !self.serve(c, self.t_rig()) {
                return false;
            }
        }
    }

    /// Serves the commands waiting now, without blocking. False for a shutdown.
    fn drain(&mut self, rx: &mpsc::Receiver<Cmd>) -> bool {
        loop {
            let c = match rx.try_recv() {
                Ok(c) => c,
                Err(mpsc::TryRecvError::Empty) => return true,
                Err(mpsc::TryRecvError::Disconnected) => Cmd::Shutdown(None),
            };
            if !self.serve(c, self.t_rig()) {
                return false;
            }
        }
    }

    /// The rig's reading of this period (NaN with a fault, which is handled here), and its
    /// rig time.
    fn read_rig(&mut self) -> (f64, [f64; 3]) {
        let reading = self.rig.read();
        let read_ok = reading.is_ok();
        let r = match reading {
            Ok(r) => {
                self.health.healthy = true;
                (r.t, [r.y_a, r.y_g, r.theta])
            }
            Err(e) => {
                self.health.healthy = false;
                self.health.fault = e.to_string();
                self.rig_fault(e.to_string());
                (self.t_rig(), [f64::NAN; 3])
            }
        };
        self.calibration_step(read_ok);
        r
    }

    /// The PWM pair this period commands, and u: the control law's when armed, the motor
    /// test's, or the safe PWM.
    fn outputs(&mut self, t_rig: f64, u: f64, law: [f64; 2]) -> (f64, [f64; 2]) {
        let safe = self.rig.safe_pwm();
        let (u, pwm) = match self.safe.safety {
            Safety::Armed => (u, law),
            Safety::MotorTest => {
                let slew = self.cfg.slew_pwm_per_s * self.cfg.ts;
                let p = self.motors.pwm(t_rig, safe, self.rig.pwm_range(), slew);
                ((p[0] - p[1]) / 2.0, p)
            }
            Safety::Disarmed | Safety::EStop => (0.0, [safe, safe]),
        };
        if self.safe.safety != Safety::MotorTest {
            self.motors.cmd = pwm;
        }
        (u, pwm)
    }

    /// One period: the lease rule, read, the envelope rule, the control law, command, and
    /// the sample to telemetry, the recording and the status. Returns the period's work (up to
    /// the command and the link's measurements).
    fn period(&mut self, start: Instant, late: Duration) -> Duration {
        if let Some(why) = rules::lease_expired(self.safe.safety, self.shared.lease_remaining()) {
            self.fail_safe(why);
        }
        let (t_rig, [y_a, y_g, theta]) = self.read_rig();
        // The envelope holds while flying too: leaving it by more than the margin disarms.
        if let Some(why) = rules::left_envelope(self.safe.safety, theta, self.cfg.envelope_deg) {
            self.fail_safe(why);
        }
        let r = self.reference.at(t_rig);
        let o = self.law.step(r, y_a, y_g);
        self.settle.update(o.est.theta, y_a, self.cfg.ts);
        self.sync_rig_arming();
        let (u, pwm) = self.outputs(t_rig, o.out.u, [o.out.u_r, o.out.u_l]);
        if let Err(e) = self.rig.command(pwm[0], pwm[1]) {
            self.health.healthy = false;
            self.rig_fault(e.to_string());
        }
        // The link's measurements, read once per period (sample and status share them).
        self.health.link = self.rig.diagnostics().link;
        let work = start.elapsed();
        let sample = LoopSample {
            t: t_rig,
            seq: self.timing.seq,
            theta_ref: r,
            theta,
            theta_hat: o.est.theta,
            y_a,
            y_g,
            u,
            u_r: pwm[0],
            u_l: pwm[1],
            bias_hat: o.est.bias,
            filter: Some(self.law.config().filter.kind),
            safety: self.safe.safety,
            work_us: work.as_secs_f64() * 1e6,
            late_periods: self.timing.late_periods,
            late_us: late.as_secs_f64() * 1e6,
            wall_ns: wall_ns(),
            healthy: self.health.healthy,
            link_rtt_us: self
                .health
                .link
                .as_ref()
                .map_or(0.0, |l| l.timing.rtt_last_us),
        };
        self.publish(sample, pwm);
        work
    }

    /// Hands the period's sample to the runs, telemetry, the recording and the status.
    fn publish(&mut self, sample: LoopSample, pwm: [f64; 2]) {
        self.motors.report(ThrustPoint {
            t: sample.t,
            pwm,
            theta: sample.theta,
            y_g: sample.y_g,
            done: false,
        });
        self.reference.bookkeeping(&sample, self.cfg.ts);
        let _ = self.telemetry.send(sample);
        if let Some(rec) = &self.recorder {
            let _ = rec.send(sample);
        }
        self.publish_status(&sample);
        self.last = sample;
        self.timing.seq += 1;
    }

    /// Counts an overrun (work past the period); too many in a row is a fail-safe.
    fn count_overrun(&mut self, overran: bool) {
        if !overran {
            self.timing.overrun_run = 0;
            return;
        }
        self.timing.overruns += 1;
        self.timing.overrun_run += 1;
        if let Some(why) = rules::overran(self.timing.overrun_run, self.cfg.max_overruns) {
            self.fail_safe(why);
        }
    }
}

/// Starts the loop thread.
pub fn spawn(
    cfg: LoopConfig,
    rig: Box<dyn Rig>,
    mut law: LawConfig,
    recorder: Option<mpsc::Sender<LoopSample>>,
) -> Result<LoopHandle, tworotor_core::ConfigError> {
    // The rig's operating point and PWM range, not the core's defaults: a rig calibrated at
    // u_nom = 42 flies at 42.
    law.controller.limits = rig.limits();
    let law = ControlLaw::new(law)?;
    let (tx, rx) = mpsc::sync_channel(256);
    let (telemetry, _) = broadcast::channel(4096);
    let shared = Arc::new(Shared::new());
    let safe = rig.safe_pwm();
    let lp = Loop {
        cfg,
        rig,
        law,
        shared: shared.clone(),
        telemetry: telemetry.clone(),
        recorder,
        safe: SafetyState::default(),
        health: Health {
            healthy: true,
            fault: String::new(),
            rig_armed: false,
            link: None,
        },
        reference: ReferenceState::default(),
        motors: MotorCommands::new(safe),
        calibrating: None,
        settle: Settle::default(),
        timing: Timing::default(),
        last: LoopSample::default(),
    };
    let thread = std::thread::Builder::new()
        .name("tworotor-control".into())
        .spawn(move || lp.run(rx))
        .map_err(|e| {
            tworotor_core::ConfigError::Invalid(format!("cannot start the control thread: {e}"))
        })?;
    Ok(LoopHandle {
        cmd: tx,
        telemetry,
        shared,
        thread: Some(thread),
    })
}
