//! The real-time control loop: a dedicated thread that owns the rig and the control law and
//! runs at absolute deadlines of period Ts (divided by the time scale).
//!
//! Architecture Invariant: the loop never waits on a client. Commands arrive through a bounded
//! channel that it drains without blocking; replies go through oneshot channels; telemetry
//! leaves through a broadcast ring (a slow subscriber lags, the loop does not) and, for the
//! recorder, an unbounded channel (so that the recording has no gaps).
//!
//! Safety rules, checked every period: an armed rig (or one in motor test) whose lease has
//! expired, whose link fails, or whose loop overran five periods in a row goes to the safe state
//! (motors at their safe PWM), disarms, and latches the cause. An emergency stop does the same
//! and latches until the lease holder clears it while disarmed.

use crate::core::control::{ControlLaw, LawConfig};
use crate::core::controller::ControllerConfig;
use crate::core::estimator::{Estimator, FilterConfig, FilterKind};
use crate::core::metrics::{StepMetrics, step_metrics};
use crate::rig::Rig;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, oneshot};

/// The rig's safety state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Safety {
    /// Motors safe, closed loop off.
    #[default]
    Disarmed,
    /// Closed loop on.
    Armed,
    /// Direct PWM.
    MotorTest,
    /// Emergency stop latched.
    EStop,
}

/// Which motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorId {
    /// Right (u_R).
    Right,
    /// Left (u_L).
    Left,
}

impl MotorId {
    fn index(self) -> usize {
        match self {
            MotorId::Right => 0,
            MotorId::Left => 1,
        }
    }
}

/// One loop period, as telemetry and the recording carry it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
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
}

/// A refused command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    #[error("{0}")]
    Precondition(String),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Unavailable(String),
}

type Reply<T> = oneshot::Sender<Result<T, LoopError>>;

/// Progress of a running sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub step: u32,
    pub sample: Sample,
    pub summary: Option<StepMetrics>,
    pub done: bool,
}

/// A sample of a thrust test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustPoint {
    pub t: f64,
    pub pwm: [f64; 2],
    pub theta: f64,
    pub y_g: f64,
    pub done: bool,
}

/// Commands to the loop.
#[derive(Debug)]
pub enum Cmd {
    Arm(Reply<()>),
    Disarm(Reply<()>),
    EStop(String, Reply<()>),
    ClearEStop(Reply<()>),
    Setpoint {
        deg: f64,
        ttl: Option<Duration>,
        reply: Reply<()>,
    },
    Sequence {
        steps: Vec<(f64, f64)>,
        every: u32,
        progress: tokio::sync::mpsc::UnboundedSender<Progress>,
        reply: Reply<()>,
    },
    CancelSequence,
    SetFilter(FilterConfig, Reply<FilterConfig>),
    SetController(ControllerConfig, Reply<ControllerConfig>),
    EnterTest(Reply<()>),
    ExitTest(Reply<()>),
    SetPwm {
        motor: MotorId,
        pwm: f64,
        ttl: Duration,
        reply: Reply<()>,
    },
    ThrustTest {
        motor: MotorId,
        base: f64,
        step: f64,
        duration: f64,
        out: tokio::sync::mpsc::UnboundedSender<ThrustPoint>,
        reply: Reply<()>,
    },
    /// Standstill calibration over this many periods.
    Calibrate(u32, Reply<Calibrated>),
    Shutdown(Reply<()>),
}

/// The outcome of a standstill calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibrated {
    pub frames: u32,
    pub old: crate::rig::calib::Calibration,
    pub new: crate::rig::calib::Calibration,
}

/// A calibration in progress: frames so far and how many are wanted.
#[derive(Debug)]
struct CalRun {
    want: u32,
    frames: Vec<crate::rig::wire::SensorFrame>,
    reply: Reply<Calibrated>,
}

/// The loop's state as others may read it (updated every period without blocking).
#[derive(Debug, Clone, Default)]
pub struct StatusSnap {
    pub safety: Safety,
    pub latched_cause: String,
    pub estop: bool,
    pub rig: String,
    pub rig_healthy: bool,
    pub last: Sample,
    pub settled: bool,
    pub overruns: u64,
    pub sequence_running: bool,
    pub filter: Option<FilterConfig>,
    pub controller: Option<ControllerConfig>,
    pub pwm_cmd: [f64; 2],
    pub pwm_target: [f64; 2],
    pub u_nom: f64,
    pub pwm_range: (f64, f64),
    pub realtime: bool,
    pub link: Option<crate::rig::serial::LinkStats>,
}

/// State shared between the loop and the handlers.
#[derive(Debug)]
pub struct Shared {
    epoch: Instant,
    /// Lease deadline in ns since `epoch`; 0 when nobody holds the lease.
    lease_deadline_ns: AtomicU64,
    status: Mutex<StatusSnap>,
}

impl Shared {
    fn new() -> Self {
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

/// Handles to a running loop.
#[derive(Debug)]
pub struct LoopHandle {
    pub cmd: mpsc::SyncSender<Cmd>,
    pub telemetry: broadcast::Sender<Sample>,
    pub shared: Arc<Shared>,
    pub thread: Option<std::thread::JoinHandle<()>>,
}

struct SequenceRun {
    steps: Vec<(f64, f64)>,
    t0: f64,
    idx: usize,
    every: u32,
    n: u32,
    from: f64,
    buf_t: Vec<f64>,
    buf_y: Vec<f64>,
    progress: tokio::sync::mpsc::UnboundedSender<Progress>,
}

struct ThrustRun {
    motor: usize,
    base: f64,
    step: f64,
    t0: f64,
    duration: f64,
    out: tokio::sync::mpsc::UnboundedSender<ThrustPoint>,
}

/// Index of the step that rig time `rel` (since the sequence started) falls in;
/// `steps.len()` once the last hold has passed.
fn step_index(steps: &[(f64, f64)], rel: f64) -> usize {
    let mut end = 0.0;
    for (i, (_, hold)) in steps.iter().enumerate() {
        end += hold;
        if rel < end - 1e-9 {
            return i;
        }
    }
    steps.len()
}

/// How far beyond the envelope an armed bar may swing (overshoot) before the loop disarms.
pub const ENVELOPE_MARGIN_DEG: f64 = 15.0;

/// Steps smaller than this (deg) get no overshoot summary: a percentage of almost nothing
/// means nothing.
const MIN_STEP_DEG: f64 = 0.5;

/// Settling time of the hold phase before a thrust test's step (rig seconds).
const THRUST_PRE_S: f64 = 1.0;

struct Loop {
    cfg: LoopConfig,
    rig: Box<dyn Rig>,
    law: ControlLaw,
    shared: Arc<Shared>,
    telemetry: broadcast::Sender<Sample>,
    recorder: Option<mpsc::Sender<Sample>>,
    safety: Safety,
    cause: String,
    estop: bool,
    theta_ref: f64,
    ref_expires: Option<Instant>,
    seq: u64,
    seq_run: Option<SequenceRun>,
    thrust: Option<ThrustRun>,
    pwm_cmd: [f64; 2],
    pwm_target: [f64; 2],
    pwm_expires: [Option<Instant>; 2],
    healthy: bool,
    /// Whether the rig was last told to arm (`Rig::arm`) rather than halt.
    rig_armed: bool,
    calibrating: Option<CalRun>,
    /// The rig's last fault, for refusals while it is unhealthy.
    rig_fault: String,
    /// The rig link's measurements as of this period.
    link: Option<crate::rig::serial::LinkStats>,
    settle_err: f64,
    samples_since_filter: u64,
    overruns: u64,
    overrun_run: u32,
    last: Sample,
    realtime: bool,
}

/// Asks for SCHED_FIFO on the loop thread so that the async workers cannot delay a period.
/// Without the privilege the loop runs at normal priority (the status says which).
fn set_realtime_priority() -> bool {
    let param = libc::sched_param { sched_priority: 50 };
    // SAFETY: sched_setscheduler(0, ...) changes the calling thread's policy; `param` is a valid,
    // initialized sched_param that outlives the call.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

impl Loop {
    fn settled(&self) -> bool {
        self.samples_since_filter as f64 * self.cfg.ts >= 1.0 && self.settle_err < 3.0
    }

    fn fail_safe(&mut self, cause: String) {
        if matches!(self.safety, Safety::Armed | Safety::MotorTest) {
            self.safety = Safety::Disarmed;
            self.cause = cause;
            self.end_runs();
        }
    }

    /// Ends a running sequence, telling its stream it is done.
    fn end_sequence(&mut self) {
        if let Some(s) = self.seq_run.take() {
            let _ = s.progress.send(Progress {
                step: s.idx as u32,
                sample: Sample::default(),
                summary: None,
                done: true,
            });
        }
    }

    /// Ends a running sequence or thrust test (their streams get a final `done`).
    fn end_runs(&mut self) {
        self.end_sequence();
        if let Some(t) = self.thrust.take() {
            let _ = t.out.send(ThrustPoint {
                t: 0.0,
                pwm: [0.0; 2],
                theta: 0.0,
                y_g: 0.0,
                done: true,
            });
        }
    }

    fn handle(&mut self, c: Cmd, t: f64) -> bool {
        match c {
            Cmd::Arm(r) => {
                let res = if self.calibrating.is_some() {
                    Err(LoopError::Precondition(
                        "arm refused: a calibration is running".into(),
                    ))
                } else if self.estop {
                    Err(LoopError::Precondition(
                        "arm refused: the emergency stop is latched (clear it first)".into(),
                    ))
                } else if self.safety != Safety::Disarmed {
                    Err(LoopError::Precondition(format!(
                        "arm refused: the rig is {:?}, not Disarmed",
                        self.safety
                    )))
                } else if !self.healthy {
                    Err(LoopError::Unavailable(format!(
                        "arm refused: the rig link is down ({})",
                        self.rig_fault
                    )))
                } else if !self.settled() {
                    Err(LoopError::Precondition(format!(
                        "arm refused: the estimator has not settled (mean |theta_hat - y_a| = {:.2} deg, limit 3 deg, after at least 1 s)",
                        self.settle_err
                    )))
                } else if self.shared.lease_remaining().is_none() {
                    Err(LoopError::Precondition(
                        "arm refused: no valid control lease".into(),
                    ))
                } else {
                    let th = self.law.filter().estimate().theta;
                    if th.abs() > self.cfg.envelope_deg {
                        Err(LoopError::Precondition(format!(
                            "arm refused: theta_hat = {th:.2} deg is outside the envelope of +-{} deg",
                            self.cfg.envelope_deg
                        )))
                    } else if self.last.theta.is_finite()
                        && self.last.theta.abs() > self.cfg.envelope_deg
                    {
                        Err(LoopError::Precondition(format!(
                            "arm refused: the encoder angle {:.2} deg is outside the envelope of +-{} deg",
                            self.last.theta, self.cfg.envelope_deg
                        )))
                    } else {
                        self.law.controller_mut().reset();
                        self.theta_ref = th.clamp(-self.cfg.envelope_deg, self.cfg.envelope_deg);
                        self.ref_expires = None;
                        self.safety = Safety::Armed;
                        self.cause.clear();
                        Ok(())
                    }
                };
                self.reply(r, res);
            }
            Cmd::Disarm(r) => {
                if matches!(self.safety, Safety::Armed | Safety::MotorTest) {
                    self.safety = Safety::Disarmed;
                    self.end_runs();
                }
                self.reply(r, Ok(()));
            }
            Cmd::EStop(reason, r) => {
                self.end_runs();
                self.safety = Safety::EStop;
                self.estop = true;
                self.cause = format!("emergency stop: {reason}");
                self.reply(r, Ok(()));
            }
            Cmd::ClearEStop(r) => {
                let res = if self.safety == Safety::EStop {
                    self.safety = Safety::Disarmed;
                    self.estop = false;
                    Ok(())
                } else {
                    Err(LoopError::Precondition(
                        "no emergency stop is latched".into(),
                    ))
                };
                self.reply(r, res);
            }
            Cmd::Setpoint { deg, ttl, reply } => {
                let res = if self.safety != Safety::Armed {
                    Err(LoopError::Precondition(format!(
                        "setpoint refused: the rig is {:?}, not Armed",
                        self.safety
                    )))
                } else if self.seq_run.is_some() {
                    Err(LoopError::Precondition(
                        "setpoint refused: a sequence is running (cancel it first)".into(),
                    ))
                } else {
                    self.theta_ref = deg;
                    self.ref_expires = ttl.map(|d| Instant::now() + d);
                    Ok(())
                };
                self.reply(reply, res);
            }
            Cmd::Sequence {
                steps,
                every,
                progress,
                reply,
            } => {
                let res = if self.safety != Safety::Armed {
                    Err(LoopError::Precondition(format!(
                        "sequence refused: the rig is {:?}, not Armed",
                        self.safety
                    )))
                } else if self.seq_run.is_some() {
                    Err(LoopError::Precondition(
                        "sequence refused: another sequence is running".into(),
                    ))
                } else {
                    self.ref_expires = None;
                    self.seq_run = Some(SequenceRun {
                        steps,
                        t0: t,
                        idx: 0,
                        every: every.max(1),
                        n: 0,
                        from: self.theta_ref,
                        buf_t: Vec::new(),
                        buf_y: Vec::new(),
                        progress,
                    });
                    Ok(())
                };
                self.reply(reply, res);
            }
            Cmd::CancelSequence => self.end_sequence(),
            Cmd::SetFilter(f, r) => {
                let res = self
                    .law
                    .set_filter(f)
                    .map(|_| f)
                    .map_err(|e| LoopError::Invalid(e.to_string()));
                if res.is_ok() {
                    self.samples_since_filter = 0;
                }
                self.reply(r, res);
            }
            Cmd::SetController(c, r) => {
                let res = self
                    .law
                    .set_controller(c)
                    .map(|_| c)
                    .map_err(|e| LoopError::Invalid(e.to_string()));
                self.reply(r, res);
            }
            Cmd::EnterTest(r) => {
                let res = if self.calibrating.is_some() {
                    Err(LoopError::Precondition(
                        "motor test refused: a calibration is running".into(),
                    ))
                } else if self.estop {
                    Err(LoopError::Precondition(
                        "motor test refused: the emergency stop is latched".into(),
                    ))
                } else if self.safety != Safety::Disarmed {
                    Err(LoopError::Precondition(format!(
                        "motor test refused: the rig is {:?}, not Disarmed",
                        self.safety
                    )))
                } else if !self.healthy {
                    Err(LoopError::Unavailable(format!(
                        "motor test refused: the rig link is down ({})",
                        self.rig_fault
                    )))
                } else {
                    let s = self.rig.safe_pwm();
                    self.pwm_target = [s; 2];
                    self.pwm_cmd = [s; 2];
                    self.pwm_expires = [None; 2];
                    self.safety = Safety::MotorTest;
                    self.cause.clear();
                    Ok(())
                };
                self.reply(r, res);
            }
            Cmd::ExitTest(r) => {
                let res = if self.safety == Safety::MotorTest {
                    self.end_runs();
                    self.safety = Safety::Disarmed;
                    Ok(())
                } else {
                    Err(LoopError::Precondition(format!(
                        "not in motor test (the rig is {:?})",
                        self.safety
                    )))
                };
                self.reply(r, res);
            }
            Cmd::SetPwm {
                motor,
                pwm,
                ttl,
                reply,
            } => {
                let res = if self.safety != Safety::MotorTest {
                    Err(LoopError::Precondition(format!(
                        "direct PWM refused: the rig is {:?}, not MotorTest",
                        self.safety
                    )))
                } else if self.thrust.is_some() {
                    Err(LoopError::Precondition(
                        "direct PWM refused: a thrust test is running".into(),
                    ))
                } else {
                    let i = motor.index();
                    self.pwm_target[i] = pwm;
                    self.pwm_expires[i] = Some(Instant::now() + ttl);
                    Ok(())
                };
                self.reply(reply, res);
            }
            Cmd::ThrustTest {
                motor,
                base,
                step,
                duration,
                out,
                reply,
            } => {
                let res = if self.safety != Safety::MotorTest {
                    Err(LoopError::Precondition(format!(
                        "thrust test refused: the rig is {:?}, not MotorTest",
                        self.safety
                    )))
                } else if self.thrust.is_some() {
                    Err(LoopError::Precondition(
                        "thrust test refused: another one is running".into(),
                    ))
                } else {
                    self.thrust = Some(ThrustRun {
                        motor: motor.index(),
                        base,
                        step,
                        t0: t,
                        duration,
                        out,
                    });
                    Ok(())
                };
                self.reply(reply, res);
            }
            Cmd::Calibrate(n, r) => {
                let res = if !matches!(self.safety, Safety::Disarmed | Safety::EStop) {
                    Err(LoopError::Precondition(format!(
                        "calibration refused: the rig is {:?}; it needs the motors off (Disarmed)",
                        self.safety
                    )))
                } else if self.calibrating.is_some() {
                    Err(LoopError::Precondition(
                        "calibration refused: another one is running".into(),
                    ))
                } else if self.rig.calibration().is_none() {
                    Err(LoopError::Precondition(format!(
                        "calibration refused: the {} rig has no raw sensor readings to calibrate",
                        self.rig.name()
                    )))
                } else if !self.healthy {
                    Err(LoopError::Unavailable(format!(
                        "calibration refused: the rig link is down ({})",
                        self.rig_fault
                    )))
                } else {
                    Ok(())
                };
                match res {
                    Ok(()) => {
                        self.calibrating = Some(CalRun {
                            want: n.max(10),
                            frames: Vec::with_capacity(n as usize),
                            reply: r,
                        });
                    }
                    Err(e) => self.reply(r, Err(e)),
                }
            }
            Cmd::Shutdown(r) => {
                self.end_runs();
                if self.safety != Safety::EStop {
                    self.safety = Safety::Disarmed;
                }
                let s = self.rig.safe_pwm();
                let _ = self.rig.command(s, s);
                self.reply(r, Ok(()));
                return false;
            }
        }
        true
    }

    /// The reference for this period, advancing a running sequence.
    fn reference(&mut self, t: f64) -> f64 {
        if let Some(exp) = self.ref_expires
            && Instant::now() >= exp
        {
            self.theta_ref = 0.0;
            self.ref_expires = None;
        }
        if let Some(s) = &self.seq_run
            && let Some(&(v, _)) = s.steps.get(step_index(&s.steps, t - s.t0))
        {
            self.theta_ref = v;
        }
        self.theta_ref
    }

    fn sequence_bookkeeping(&mut self, sample: &Sample) {
        let Some(s) = &mut self.seq_run else { return };
        let idx = step_index(&s.steps, sample.t - s.t0);
        if idx != s.idx {
            // The step s.idx ended: summarize it.
            let (to, _) = s.steps[s.idx];
            let m = s.buf_t.first().and_then(|&t0| {
                if (to - s.from).abs() >= MIN_STEP_DEG {
                    step_metrics(&s.buf_t, &s.buf_y, t0, f64::INFINITY, s.from, to)
                } else {
                    // A step of almost nothing: no overshoot percentage or settling time, but
                    // the error figures still hold.
                    let last = *s.buf_y.last().unwrap_or(&to);
                    let dt = self.cfg.ts;
                    Some(StepMetrics {
                        t_step: t0,
                        from: s.from,
                        to,
                        overshoot_pct: f64::NAN,
                        peak: f64::NAN,
                        rise_time: None,
                        settling_time: None,
                        steady_state_error: to - last,
                        iae: s.buf_y.iter().map(|y| (to - y).abs() * dt).sum(),
                    })
                }
            });
            let _ = s.progress.send(Progress {
                step: s.idx as u32,
                sample: *sample,
                summary: m,
                done: idx >= s.steps.len(),
            });
            s.from = to;
            s.buf_t.clear();
            s.buf_y.clear();
            s.idx = idx;
            if idx >= s.steps.len() {
                self.seq_run = None;
                return;
            }
        }
        s.buf_t.push(sample.t);
        s.buf_y.push(sample.theta);
        s.n += 1;
        if s.n % s.every == 0 {
            let _ = s.progress.send(Progress {
                step: s.idx as u32,
                sample: *sample,
                summary: None,
                done: false,
            });
        }
    }

    fn motor_test_pwm(&mut self, t: f64) -> [f64; 2] {
        let safe = self.rig.safe_pwm();
        let (lo, hi) = self.rig.pwm_range();
        if let Some(tr) = &self.thrust {
            let rel = t - tr.t0;
            let mut p = [tr.base; 2];
            if rel >= THRUST_PRE_S {
                p[tr.motor] = tr.base + tr.step;
            }
            let done = rel >= THRUST_PRE_S + tr.duration;
            if done {
                let _ = tr.out.send(ThrustPoint {
                    t,
                    pwm: p,
                    theta: 0.0,
                    y_g: 0.0,
                    done: true,
                });
                self.thrust = None;
                self.pwm_target = [safe; 2];
                self.pwm_cmd = [safe; 2];
                return self.pwm_cmd;
            }
            let p = [p[0].clamp(lo, hi), p[1].clamp(lo, hi)];
            self.pwm_cmd = p;
            return p;
        }
        let now = Instant::now();
        let dmax = self.cfg.slew_pwm_per_s * self.cfg.ts;
        for i in 0..2 {
            if let Some(e) = self.pwm_expires[i]
                && now >= e
            {
                self.pwm_target[i] = safe;
                self.pwm_expires[i] = None;
            }
            let d = (self.pwm_target[i] - self.pwm_cmd[i]).clamp(-dmax, dmax);
            self.pwm_cmd[i] = (self.pwm_cmd[i] + d).clamp(lo, hi);
        }
        self.pwm_cmd
    }

    /// Publishes the status, then answers: a caller that reads the status after its reply sees
    /// the effect of its command.
    fn reply<T>(&self, r: Reply<T>, res: Result<T, LoopError>) {
        let last = self.last;
        self.publish_status(&last);
        let _ = r.send(res);
    }

    fn publish_status(&self, last: &Sample) {
        if let Ok(mut s) = self.shared.status.try_lock() {
            s.safety = self.safety;
            s.latched_cause.clone_from(&self.cause);
            s.estop = self.estop;
            s.rig_healthy = self.healthy;
            s.last = *last;
            s.settled = self.settled();
            s.overruns = self.overruns;
            s.sequence_running = self.seq_run.is_some();
            s.filter = Some(self.law.config().filter);
            s.controller = Some(self.law.config().controller);
            s.pwm_cmd = self.pwm_cmd;
            s.pwm_target = self.pwm_target;
            s.realtime = self.realtime;
            s.link.clone_from(&self.link);
        }
    }

    /// The command the loop acts on when every handle to it is gone: stop with the motors safe.
    fn orphaned() -> Cmd {
        let (tx, _) = oneshot::channel();
        Cmd::Shutdown(tx)
    }

    /// Handles one command; when it took the rig out of a driving state, halts the motors now.
    /// Returns false when the loop must end (after publishing its last status).
    fn serve(&mut self, c: Cmd, t: f64) -> bool {
        let driving = matches!(self.safety, Safety::Armed | Safety::MotorTest);
        if !self.handle(c, t) {
            let last = Sample {
                seq: self.seq,
                t,
                safety: self.safety,
                ..Default::default()
            };
            self.publish_status(&last);
            return false;
        }
        if driving && !matches!(self.safety, Safety::Armed | Safety::MotorTest) {
            self.sync_rig_arming();
            self.pwm_cmd = [self.rig.safe_pwm(); 2];
            let last = self.last;
            self.publish_status(&last);
        }
        true
    }

    /// Collects this period's raw frame for a running calibration, and finishes it.
    fn calibration_step(&mut self, read_ok: bool) {
        let Some(c) = self.calibrating.as_mut() else {
            return;
        };
        if !read_ok {
            let c = self.calibrating.take();
            if let Some(c) = c {
                self.reply(
                    c.reply,
                    Err(LoopError::Unavailable(format!(
                        "calibration aborted: the rig link failed after {} frames",
                        c.frames.len()
                    ))),
                );
            }
            return;
        }
        if let Some(f) = self.rig.raw() {
            c.frames.push(f);
        }
        if c.frames.len() < c.want as usize {
            return;
        }
        let Some(c) = self.calibrating.take() else {
            return;
        };
        let res = match self.rig.calibration() {
            None => Err(LoopError::Precondition(
                "the rig lost its calibration".into(),
            )),
            Some(old) => match old.standstill(&c.frames) {
                Err(e) => Err(LoopError::Precondition(format!("calibration failed: {e}"))),
                Ok(new) => self
                    .rig
                    .set_calibration(new)
                    .map(|()| Calibrated {
                        frames: c.frames.len() as u32,
                        old,
                        new,
                    })
                    .map_err(|e| LoopError::Unavailable(e.to_string())),
            },
        };
        self.reply(c.reply, res);
    }

    /// Arms the rig when the loop is about to drive the motors, halts it when it stops.
    fn sync_rig_arming(&mut self) {
        let driving = matches!(self.safety, Safety::Armed | Safety::MotorTest);
        if driving == self.rig_armed {
            return;
        }
        self.rig_armed = driving;
        let r = if driving {
            self.rig.arm()
        } else {
            self.rig.halt()
        };
        if let Err(e) = r {
            self.healthy = false;
            if driving {
                self.fail_safe(e.to_string());
                self.rig_armed = false;
                let _ = self.rig.halt();
            } else {
                self.cause = format!("{}; halting the motors failed: {e}", self.cause);
            }
        }
    }

    fn run(mut self, rx: mpsc::Receiver<Cmd>) {
        self.realtime = set_realtime_priority();
        let period = Duration::from_secs_f64(self.cfg.ts / self.cfg.time_scale);
        let mut deadline = Instant::now();
        if let Ok(mut s) = self.shared.status.lock() {
            s.rig = self.rig.name();
            s.u_nom = self.rig.u_nom();
            s.pwm_range = self.rig.pwm_range();
        }
        loop {
            // Between periods, serve commands as they arrive: an e-stop or a disarm makes the
            // motors safe at once (`Rig::halt`), not at the next period.
            loop {
                let now = Instant::now();
                if now >= deadline {
                    break;
                }
                let c = match rx.recv_timeout(deadline - now) {
                    Ok(c) => c,
                    Err(mpsc::RecvTimeoutError::Timeout) => break,
                    Err(mpsc::RecvTimeoutError::Disconnected) => Self::orphaned(),
                };
                if !self.serve(c, self.seq as f64 * self.cfg.ts) {
                    return;
                }
            }
            let start = Instant::now();
            let late = start.saturating_duration_since(deadline);
            // Commands that came in while the loop was working, before this period's step.
            let mut t_rig = self.seq as f64 * self.cfg.ts;
            loop {
                let c = match rx.try_recv() {
                    Ok(c) => c,
                    Err(mpsc::TryRecvError::Empty) => break,
                    Err(mpsc::TryRecvError::Disconnected) => Self::orphaned(),
                };
                if !self.serve(c, t_rig) {
                    return;
                }
            }
            if matches!(self.safety, Safety::Armed | Safety::MotorTest)
                && self.shared.lease_remaining().is_none()
            {
                self.fail_safe(
                    "control lease expired (no heartbeat within the lease timeout)".into(),
                );
            }
            let reading = self.rig.read();
            let read_ok = reading.is_ok();
            let (y_a, y_g, theta) = match reading {
                Ok(r) => {
                    self.healthy = true;
                    t_rig = r.t;
                    (r.y_a, r.y_g, r.theta)
                }
                Err(e) => {
                    self.healthy = false;
                    self.rig_fault = e.to_string();
                    self.fail_safe(e.to_string());
                    (f64::NAN, f64::NAN, f64::NAN)
                }
            };
            self.calibration_step(read_ok);
            // The envelope holds while flying too: leaving it by more than the margin disarms.
            if self.safety == Safety::Armed {
                let lim = self.cfg.envelope_deg + ENVELOPE_MARGIN_DEG;
                if theta.is_finite() && theta.abs() > lim {
                    self.fail_safe(format!(
                        "the bar left the envelope: theta = {theta:.1} deg, limit +-{lim} deg (envelope + {ENVELOPE_MARGIN_DEG} deg)"
                    ));
                }
            }
            let r = self.reference(t_rig);
            let o = self.law.step(r, y_a, y_g);
            if y_a.is_finite() {
                let e = (o.est.theta - y_a).abs();
                self.settle_err += (e - self.settle_err) * (self.cfg.ts / 0.5).min(1.0);
                self.samples_since_filter += 1;
            }
            self.sync_rig_arming();
            let safe = self.rig.safe_pwm();
            let (u, pwm) = match self.safety {
                Safety::Armed => (o.out.u, [o.out.u_r, o.out.u_l]),
                Safety::MotorTest => {
                    let p = self.motor_test_pwm(t_rig);
                    ((p[0] - p[1]) / 2.0, p)
                }
                Safety::Disarmed | Safety::EStop => (0.0, [safe, safe]),
            };
            if self.safety != Safety::MotorTest {
                self.pwm_cmd = pwm;
            }
            if let Err(e) = self.rig.command(pwm[0], pwm[1]) {
                self.healthy = false;
                self.fail_safe(e.to_string());
            }
            // The link's measurements, read once per period (sample and status share them).
            self.link = self.rig.link();
            let work = start.elapsed();
            let sample = Sample {
                t: t_rig,
                seq: self.seq,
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
                safety: self.safety,
                work_us: work.as_secs_f64() * 1e6,
                late_us: late.as_secs_f64() * 1e6,
                wall_ns: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as u64),
                healthy: self.healthy,
                link_rtt_us: self.link.as_ref().map_or(0.0, |l| l.rtt_last_us),
            };
            if let Some(tr) = &self.thrust {
                let _ = tr.out.send(ThrustPoint {
                    t: t_rig,
                    pwm,
                    theta,
                    y_g,
                    done: false,
                });
            }
            self.sequence_bookkeeping(&sample);
            let _ = self.telemetry.send(sample);
            if let Some(rec) = &self.recorder {
                let _ = rec.send(sample);
            }
            self.publish_status(&sample);
            self.last = sample;
            self.seq += 1;
            if work > period {
                self.overruns += 1;
                self.overrun_run += 1;
                if self.overrun_run >= self.cfg.max_overruns {
                    self.fail_safe(format!(
                        "the loop overran its period {} times in a row",
                        self.overrun_run
                    ));
                }
            } else {
                self.overrun_run = 0;
            }
            deadline += period;
            // After a long stall, restart the schedule instead of bursting to catch up.
            if Instant::now() > deadline + period * 4 {
                deadline = Instant::now();
            }
        }
    }
}

/// Starts the loop thread.
pub fn spawn(
    cfg: LoopConfig,
    rig: Box<dyn Rig>,
    law: LawConfig,
    recorder: Option<mpsc::Sender<Sample>>,
) -> Result<LoopHandle, crate::core::ConfigError> {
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
        safety: Safety::Disarmed,
        cause: String::new(),
        estop: false,
        theta_ref: 0.0,
        ref_expires: None,
        seq: 0,
        seq_run: None,
        thrust: None,
        pwm_cmd: [safe; 2],
        pwm_target: [safe; 2],
        pwm_expires: [None; 2],
        healthy: true,
        rig_armed: false,
        calibrating: None,
        rig_fault: String::new(),
        link: None,
        settle_err: 0.0,
        samples_since_filter: 0,
        overruns: 0,
        overrun_run: 0,
        last: Sample::default(),
        realtime: false,
    };
    let thread = std::thread::Builder::new()
        .name("tworotor-control".into())
        .spawn(move || lp.run(rx))
        .map_err(|e| {
            crate::core::ConfigError::Invalid(format!("cannot start the control thread: {e}"))
        })?;
    Ok(LoopHandle {
        cmd: tx,
        telemetry,
        shared,
        thread: Some(thread),
    })
}
