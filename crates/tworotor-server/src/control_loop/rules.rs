//! The safety rules, each written once: the refusals that a handler may check early against the
//! published status and the loop checks again when it acts, and the conditions that make the
//! loop disarm on its own (checked every period).

use super::messages::{LoopError, Safety};
use std::time::Duration;
use tworotor_core::controller::Gains;
use tworotor_core::cra;
use tworotor_core::plant::RigParams;

/// How far beyond the envelope an armed bar may swing (overshoot) before the loop disarms.
pub const ENVELOPE_MARGIN_DEG: f64 = 15.0;

/// The safety state, the latched cause of the last fail-safe and the e-stop latch.
#[derive(Debug, Default)]
pub(super) struct SafetyState {
    pub safety: Safety,
    /// The first cause since the last arm, motor test or e-stop clear; never overwritten.
    pub cause: String,
    pub estop: bool,
    /// E-stops that came while a cause was latched, and the newest one's reason.
    pub later_estops: u32,
    pub last_estop_reason: String,
}

impl SafetyState {
    /// Goes from a driving state to Disarmed with `cause` latched; true if it did.
    pub fn fail_safe(&mut self, cause: String) -> bool {
        if self.safety.driving() {
            self.safety = Safety::Disarmed;
            self.cause = cause;
            true
        } else {
            false
        }
    }

    /// A rig fault while the motors are already off: latched as the cause (with the state it
    /// came in), so that the operator sees it although nothing had to be disarmed, unless a
    /// cause is latched already (the first one since the last arm is kept, as for a fail-safe).
    /// Cleared, like every latched cause, by the next arm or motor test.
    pub fn latch_idle(&mut self, cause: &str) {
        if !self.safety.driving() && self.cause.is_empty() {
            self.cause = format!("{cause} (while {:?})", self.safety);
        }
    }

    /// An emergency stop: latched from any state. Its reason becomes the cause only if none is
    /// latched yet; a later one is counted, so that the first cause is what the status shows.
    pub fn estop(&mut self, reason: &str) {
        self.safety = Safety::EStop;
        self.estop = true;
        if self.cause.is_empty() {
            self.cause = format!("emergency stop: {reason}");
        } else {
            self.later_estops = self.later_estops.saturating_add(1);
            self.last_estop_reason = reason.to_string();
        }
    }

    /// A fresh start (arm, motor test, e-stop cleared): nothing latched any more.
    pub fn clear_cause(&mut self) {
        self.cause.clear();
        self.later_estops = 0;
        self.last_estop_reason.clear();
    }
}

/// A setpoint needs an armed rig and no sequence (which owns the reference).
pub fn setpoint(safety: Safety, sequence_running: bool) -> Result<(), LoopError> {
    if safety != Safety::Armed {
        Err(LoopError::Precondition(format!(
            "setpoint refused: the rig is {safety:?}, not Armed"
        )))
    } else if sequence_running {
        Err(LoopError::Precondition(
            "setpoint refused: a sequence is running (cancel it first)".into(),
        ))
    } else {
        Ok(())
    }
}

/// A sequence needs an armed rig and no other sequence.
pub fn sequence(safety: Safety, sequence_running: bool) -> Result<(), LoopError> {
    if safety != Safety::Armed {
        Err(LoopError::Precondition(format!(
            "sequence refused: the rig is {safety:?}, not Armed"
        )))
    } else if sequence_running {
        Err(LoopError::Precondition(
            "sequence refused: another sequence is running".into(),
        ))
    } else {
        Ok(())
    }
}

/// Clearing the e-stop needs one latched (the lease holder asks, the handler checked that).
pub fn clear_estop(safety: Safety) -> Result<(), LoopError> {
    if safety == Safety::EStop {
        Ok(())
    } else {
        Err(LoopError::Precondition(
            "no emergency stop is latched".into(),
        ))
    }
}

/// Leaving motor test needs the rig in it.
pub fn exit_test(safety: Safety) -> Result<(), LoopError> {
    if safety == Safety::MotorTest {
        Ok(())
    } else {
        Err(LoopError::Precondition(format!(
            "not in motor test (the rig is {safety:?})"
        )))
    }
}

/// A direct PWM target needs motor test and no thrust test (which owns the motors).
pub fn direct_pwm(safety: Safety, thrust_running: bool) -> Result<(), LoopError> {
    if safety != Safety::MotorTest {
        Err(LoopError::Precondition(format!(
            "direct PWM refused: the rig is {safety:?}, not MotorTest"
        )))
    } else if thrust_running {
        Err(LoopError::Precondition(
            "direct PWM refused: a thrust test is running".into(),
        ))
    } else {
        Ok(())
    }
}

/// A thrust test needs motor test and no other thrust test.
pub fn thrust_test(safety: Safety, thrust_running: bool) -> Result<(), LoopError> {
    if safety != Safety::MotorTest {
        Err(LoopError::Precondition(format!(
            "thrust test refused: the rig is {safety:?}, not MotorTest"
        )))
    } else if thrust_running {
        Err(LoopError::Precondition(
            "thrust test refused: another one is running".into(),
        ))
    } else {
        Ok(())
    }
}

/// Whether the estimator has settled since its last change: the smoothed |theta_hat - y_a|,
/// which arming needs under 3 deg after at least 1 s.
#[derive(Debug, Default)]
pub(super) struct Settle {
    pub err: f64,
    pub samples: u64,
}

impl Settle {
    pub fn settled(&self, ts: f64) -> bool {
        self.samples as f64 * ts >= 1.0 && self.err < 3.0
    }

    pub fn update(&mut self, theta_hat: f64, y_a: f64, ts: f64) {
        if y_a.is_finite() {
            let e = (theta_hat - y_a).abs();
            self.err += (e - self.err) * (ts / 0.5).min(1.0);
            self.samples += 1;
        }
    }

    /// Arming needs a settled estimator.
    pub fn arm(&self, ts: f64) -> Result<(), LoopError> {
        if self.settled(ts) {
            Ok(())
        } else {
            Err(LoopError::Precondition(format!(
                "arm refused: the estimator has not settled (mean |theta_hat - y_a| = {:.2} deg, limit 3 deg, after at least 1 s)",
                self.err
            )))
        }
    }
}

/// Arming needs a valid control lease.
pub fn arm_lease(remaining: Option<Duration>) -> Result<(), LoopError> {
    match remaining {
        Some(_) => Ok(()),
        None => Err(LoopError::Precondition(
            "arm refused: no valid control lease".into(),
        )),
    }
}

/// What arming and entering motor test need from the rig besides the lease and the estimator.
#[derive(Debug, Clone, Copy)]
pub struct Gate<'a> {
    pub safety: Safety,
    pub estop: bool,
    pub calibrating: bool,
    pub healthy: bool,
    /// The rig's last fault, named when it is unhealthy.
    pub rig_fault: &'a str,
}

impl Gate<'_> {
    /// The checks common to `what` ("arm", "motor test") that start the motors from Disarmed.
    fn start(&self, what: &str, estop_hint: &str) -> Result<(), LoopError> {
        if self.calibrating {
            Err(LoopError::Precondition(format!(
                "{what} refused: a calibration is running"
            )))
        } else if self.estop {
            Err(LoopError::Precondition(format!(
                "{what} refused: the emergency stop is latched{estop_hint}"
            )))
        } else if self.safety != Safety::Disarmed {
            Err(LoopError::Precondition(format!(
                "{what} refused: the rig is {:?}, not Disarmed",
                self.safety
            )))
        } else if !self.healthy {
            Err(LoopError::Unavailable(format!(
                "{what} refused: the rig link is down ({})",
                self.rig_fault
            )))
        } else {
            Ok(())
        }
    }

    /// Arming: the motors may start under closed loop.
    pub fn arm(&self) -> Result<(), LoopError> {
        self.start("arm", " (clear it first)")
    }

    /// Motor test: the motors may start under direct PWM.
    pub fn motor_test(&self) -> Result<(), LoopError> {
        self.start("motor test", "")
    }

    /// A standstill calibration: motors off, no other calibration, a healthy rig.
    pub fn calibrate(&self, rig: &str, has_calibration: bool) -> Result<(), LoopError> {
        if !matches!(self.safety, Safety::Disarmed | Safety::EStop) {
            Err(LoopError::Precondition(format!(
                "calibration refused: the rig is {:?}; it needs the motors off (Disarmed)",
                self.safety
            )))
        } else if self.calibrating {
            Err(LoopError::Precondition(
                "calibration refused: another one is running".into(),
            ))
        } else if !has_calibration {
            Err(LoopError::Precondition(format!(
                "calibration refused: the {rig} rig has no raw sensor readings to calibrate"
            )))
        } else if !self.healthy {
            Err(LoopError::Unavailable(format!(
                "calibration refused: the rig link is down ({})",
                self.rig_fault
            )))
        } else {
            Ok(())
        }
    }
}

/// Arming with the bar where the estimator and the encoder put it: both inside the envelope.
pub fn arm_angle(theta_hat: f64, encoder: f64, envelope_deg: f64) -> Result<(), LoopError> {
    if theta_hat.abs() > envelope_deg {
        Err(LoopError::Precondition(format!(
            "arm refused: theta_hat = {theta_hat:.2} deg is outside the envelope of +-{envelope_deg} deg"
        )))
    } else if encoder.is_finite() && encoder.abs() > envelope_deg {
        Err(LoopError::Precondition(format!(
            "arm refused: the encoder angle {encoder:.2} deg is outside the envelope of +-{envelope_deg} deg"
        )))
    } else {
        Ok(())
    }
}

/// Gains the closed loop may fly with: every pole of the linear loop in the open left half-plane,
/// by the analysis that `tworotor design --analyze` prints and DesignGains reports (the paper's
/// model of the rig, Table 2). `what` names the refused action: changing the gains while armed,
/// or arming with the gains in force, so that no unstable loop ever flies.
pub fn stable_gains(what: &str, g: &Gains) -> Result<(), LoopError> {
    let s = cra::stability(&RigParams::default(), g);
    if s.stable {
        return Ok(());
    }
    // Three decimals, and no "-0.000" for a pole at the origin that the root finder put a hair
    // to its left.
    let d3 = |x: f64| format!("{:.3}", if x.abs() < 5e-4 { 0.0 } else { x });
    let poles: Vec<String> = s
        .poles
        .iter()
        .map(|&[re, im]| match d3(im.abs()).as_str() {
            "0.000" => d3(re),
            m if im > 0.0 => format!("{}+{m}i", d3(re)),
            m => format!("{}-{m}i", d3(re)),
        })
        .collect();
    let (kd, kp, ki) = (g.kd, g.kp, g.ki);
    Err(LoopError::Precondition(format!(
        "{what} refused: kd = {kd}, kp = {kp}, ki = {ki} give an unstable closed loop, poles {} rad/s \
         (every pole needs a negative real part; see `tworotor design --analyze {kd},{kp},{ki}`)",
        poles.join(", ")
    )))
}

/// Fail-safe: a driving rig whose lease expired.
pub fn lease_expired(safety: Safety, remaining: Option<Duration>) -> Option<String> {
    (safety.driving() && remaining.is_none())
        .then(|| "control lease expired (no heartbeat within the lease timeout)".to_string())
}

/// Fail-safe: an armed bar beyond the envelope plus the margin.
pub fn left_envelope(safety: Safety, theta: f64, envelope_deg: f64) -> Option<String> {
    let lim = envelope_deg + ENVELOPE_MARGIN_DEG;
    (safety == Safety::Armed && theta.is_finite() && theta.abs() > lim).then(|| {
        format!(
            "the bar left the envelope: theta = {theta:.1} deg, limit +-{lim} deg (envelope + {ENVELOPE_MARGIN_DEG} deg)"
        )
    })
}

/// Fail-safe: a driving rig's period started `late` after its deadline, more than
/// `max_periods` wall-clock periods (`period`: Ts / K, [`super::LoopConfig::wall_period`]).
pub fn stalled(
    safety: Safety,
    late: Duration,
    period: Duration,
    max_periods: u32,
) -> Option<String> {
    let max = period * max_periods;
    (safety.driving() && late > max).then(|| {
        format!(
            "the loop stalled: a period started {:.0} ms late, {:.1} wall-clock periods of {:.3} ms (Ts / time scale); limit {max_periods} periods = {:.0} ms (--max-stall-periods)",
            late.as_secs_f64() * 1e3,
            late.as_secs_f64() / period.as_secs_f64(),
            period.as_secs_f64() * 1e3,
            max.as_secs_f64() * 1e3
        )
    })
}

/// Fail-safe: `run` overruns in a row reached `max`.
pub fn overran(run: u32, max: u32) -> Option<String> {
    (run >= max).then(|| format!("the loop overran its period {run} times in a row"))
}
