//! Motor test: direct PWM per motor (slew-limited, each target with a time to live) and the
//! thrust test (a hold at a base PWM, then a step on one motor).

use super::messages::{MotorId, ThrustPoint};
use std::time::{Duration, Instant};

/// Settling time of the hold phase before a thrust test's step (rig seconds).
const THRUST_PRE_S: f64 = 1.0;

/// A thrust test in progress.
#[derive(Debug)]
struct ThrustRun {
    motor: usize,
    base: f64,
    step: f64,
    t0: f64,
    duration: f64,
    out: tokio::sync::mpsc::UnboundedSender<ThrustPoint>,
}

/// The motors' commanded PWM (in every state) and the motor test's targets.
#[derive(Debug)]
pub(super) struct MotorCommands {
    /// The PWM pair commanded this period.
    pub cmd: [f64; 2],
    /// Direct-PWM targets that `cmd` slews to.
    pub target: [f64; 2],
    expires: [Option<Instant>; 2],
    thrust: Option<ThrustRun>,
}

impl MotorCommands {
    pub fn new(safe: f64) -> Self {
        MotorCommands {
            cmd: [safe; 2],
            target: [safe; 2],
            expires: [None; 2],
            thrust: None,
        }
    }

    /// Entering motor test: both motors at the safe PWM, no targets.
    pub fn reset(&mut self, safe: f64) {
        self.cmd = [safe; 2];
        self.target = [safe; 2];
        self.expires = [None; 2];
    }

    pub fn thrust_running(&self) -> bool {
        self.thrust.is_some()
    }

    /// Sets a direct-PWM target for `ttl`.
    pub fn set_target(&mut self, motor: MotorId, pwm: f64, ttl: Duration) {
        let i = motor.index();
        self.target[i] = pwm;
        self.expires[i] = Some(Instant::now() + ttl);
    }

    /// Starts a thrust test at rig time `t`.
    pub fn start_thrust(
        &mut self,
        motor: MotorId,
        base: f64,
        step: f64,
        duration: f64,
        t: f64,
        out: tokio::sync::mpsc::UnboundedSender<ThrustPoint>,
    ) {
        self.thrust = Some(ThrustRun {
            motor: motor.index(),
            base,
            step,
            t0: t,
            duration,
            out,
        });
    }

    /// Ends a running thrust test, telling its stream it is done.
    pub fn end_thrust(&mut self) {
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

    /// Sends this period's point to a running thrust test.
    pub fn report(&self, p: ThrustPoint) {
        if let Some(tr) = &self.thrust {
            let _ = tr.out.send(p);
        }
    }

    /// This period's PWM pair in motor test at rig time `t`: the thrust test's profile, or
    /// the targets approached at `slew` PWM per period (an expired target falls back to safe).
    pub fn pwm(&mut self, t: f64, safe: f64, (lo, hi): (f64, f64), slew: f64) -> [f64; 2] {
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
                self.target = [safe; 2];
                self.cmd = [safe; 2];
                return self.cmd;
            }
            let p = [p[0].clamp(lo, hi), p[1].clamp(lo, hi)];
            self.cmd = p;
            return p;
        }
        let now = Instant::now();
        for i in 0..2 {
            if let Some(e) = self.expires[i]
                && now >= e
            {
                self.target[i] = safe;
                self.expires[i] = None;
            }
            let d = (self.target[i] - self.cmd[i]).clamp(-slew, slew);
            self.cmd[i] = (self.cmd[i] + d).clamp(lo, hi);
        }
        self.cmd
    }
}
