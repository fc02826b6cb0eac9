//! The loop's side of each command: check (with the rules of `rules`), act, answer. Served
//! between periods and before each step, never waiting on the sender.

use super::Loop;
use super::calibration::CalRun;
use super::cmd::{Cmd, Cut, LoopError, Reply, Safety};
use super::rules::{self, Gate};
use tworotor_core::estimator::Estimator;
use tworotor_rig::calib::Standstill;

impl Loop {
    fn gate(&self) -> Gate<'_> {
        Gate {
            safety: self.safe.safety,
            estop: self.safe.estop,
            calibrating: self.calibrating.is_some(),
            healthy: self.health.healthy,
            rig_fault: &self.health.fault,
        }
    }

    /// Publishes the status, then answers: a caller that reads the status after its reply sees
    /// the effect of its command.
    pub(super) fn reply<T>(&self, r: Reply<T>, res: Result<T, LoopError>) {
        let last = self.last;
        self.publish_status(&last);
        let _ = r.send(res);
    }

    /// Handles one command; when it took the rig out of a driving state, halts the motors now.
    /// Returns false when the loop must end (after publishing its last status).
    pub(super) fn serve(&mut self, c: Cmd, t: f64) -> bool {
        let driving = self.safe.safety.driving();
        if !self.handle(c, t) {
            let last = super::Sample {
                seq: self.timing.seq,
                t,
                safety: self.safe.safety,
                ..Default::default()
            };
            self.publish_status(&last);
            return false;
        }
        if driving && !self.safe.safety.driving() {
            self.sync_rig_arming();
            self.motors.cmd = [self.rig.safe_pwm(); 2];
            let last = self.last;
            self.publish_status(&last);
        }
        true
    }

    /// Acts on one command at rig time `t`; false for a shutdown.
    fn handle(&mut self, c: Cmd, t: f64) -> bool {
        match c {
            Cmd::Arm(r) => {
                let res = self.arm();
                self.reply(r, res);
            }
            Cmd::Disarm(who, r) => {
                if self.safe.safety.driving() {
                    self.safe.safety = Safety::Disarmed;
                    self.end_runs(Cut::Aborted(who));
                }
                self.reply(r, Ok(()));
            }
            Cmd::EStop(reason, r) => {
                self.safe.estop(&reason);
                self.end_runs(Cut::Aborted(format!("emergency stop: {reason}")));
                self.reply(r, Ok(()));
            }
            Cmd::ClearEStop(r) => {
                let res = if self.safe.safety == Safety::EStop {
                    self.safe.safety = Safety::Disarmed;
                    self.safe.estop = false;
                    self.safe.clear_cause();
                    Ok(())
                } else {
                    Err(LoopError::Precondition(
                        "no emergency stop is latched".into(),
                    ))
                };
                self.reply(r, res);
            }
            Cmd::Setpoint { deg, ttl } => {
                // The handler answered with the same rule; a setpoint that lost a race with a
                // disarm or a sequence start is dropped here.
                if rules::setpoint(self.safe.safety, self.reference.run.is_some()).is_ok() {
                    self.reference.set(deg, ttl);
                }
                let last = self.last;
                self.publish_status(&last);
            }
            Cmd::Sequence {
                steps,
                every,
                progress,
                reply,
            } => {
                let res = rules::sequence(self.safe.safety, self.reference.run.is_some());
                if res.is_ok() {
                    self.reference.start(steps, every, t, progress);
                }
                self.reply(reply, res);
            }
            Cmd::CancelSequence(why) => {
                // Published before the stream hears why, so that a status read after the
                // stream's end shows no sequence running.
                let run = self.reference.end();
                let last = self.last;
                self.publish_status(&last);
                if let Some(r) = run {
                    r.cut(why);
                }
            }
            Cmd::SetFilter(f, r) => {
                let res = self
                    .law
                    .set_filter(f)
                    .map(|_| f)
                    .map_err(|e| LoopError::Invalid(e.to_string()));
                if res.is_ok() {
                    self.settle.samples = 0;
                }
                self.reply(r, res);
            }
            Cmd::SetController(mut c, r) => {
                // Gains and structure come from the client; the limits are the rig's (set at
                // spawn), also when the request was built from a default before the first
                // published status.
                c.limits = self.law.config().controller.limits;
                let res = if self.safe.safety == Safety::Armed {
                    rules::stable_gains("gains change while armed", &c.gains)
                } else {
                    Ok(())
                }
                .and_then(|()| {
                    self.law
                        .set_controller(c)
                        .map(|_| c)
                        .map_err(|e| LoopError::Invalid(e.to_string()))
                });
                self.reply(r, res);
            }
            Cmd::EnterTest(r) => {
                let res = self.gate().motor_test();
                if res.is_ok() {
                    self.motors.reset(self.rig.safe_pwm());
                    self.safe.safety = Safety::MotorTest;
                    self.safe.clear_cause();
                }
                self.reply(r, res);
            }
            Cmd::ExitTest(r) => {
                let res = if self.safe.safety == Safety::MotorTest {
                    self.end_runs(Cut::Aborted("the motor test ended".into()));
                    self.safe.safety = Safety::Disarmed;
                    Ok(())
                } else {
                    Err(LoopError::Precondition(format!(
                        "not in motor test (the rig is {:?})",
                        self.safe.safety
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
                let res = if self.safe.safety != Safety::MotorTest {
                    Err(LoopError::Precondition(format!(
                        "direct PWM refused: the rig is {:?}, not MotorTest",
                        self.safe.safety
                    )))
                } else if self.motors.thrust_running() {
                    Err(LoopError::Precondition(
                        "direct PWM refused: a thrust test is running".into(),
                    ))
                } else {
                    self.motors.set_target(motor, pwm, ttl);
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
                let res = if self.safe.safety != Safety::MotorTest {
                    Err(LoopError::Precondition(format!(
                        "thrust test refused: the rig is {:?}, not MotorTest",
                        self.safe.safety
                    )))
                } else if self.motors.thrust_running() {
                    Err(LoopError::Precondition(
                        "thrust test refused: another one is running".into(),
                    ))
                } else {
                    self.motors
                        .start_thrust(motor, base, step, duration, t, out);
                    Ok(())
                };
                self.reply(reply, res);
            }
            Cmd::Calibrate(n, r) => {
                let res = self
                    .gate()
                    .calibrate(&self.rig.name(), self.rig.calibration().is_some());
                match res {
                    Ok(()) => {
                        self.calibrating = Some(CalRun {
                            run: Standstill::new(n as usize),
                            reply: r,
                        });
                    }
                    Err(e) => self.reply(r, Err(e)),
                }
            }
            Cmd::Shutdown(r) => {
                self.end_runs(Cut::Unavailable("the server is shutting down".into()));
                if self.safe.safety != Safety::EStop {
                    self.safe.safety = Safety::Disarmed;
                }
                let s = self.rig.safe_pwm();
                let _ = self.rig.command(s, s);
                if let Some(r) = r {
                    self.reply(r, Ok(()));
                } else {
                    let last = self.last;
                    self.publish_status(&last);
                }
                return false;
            }
        }
        true
    }

    /// Arming: the gate, a settled estimator, a valid lease, the bar inside the envelope.
    fn arm(&mut self) -> Result<(), LoopError> {
        self.gate().arm()?;
        if !self.settle.settled(self.cfg.ts) {
            return Err(LoopError::Precondition(format!(
                "arm refused: the estimator has not settled (mean |theta_hat - y_a| = {:.2} deg, limit 3 deg, after at least 1 s)",
                self.settle.err
            )));
        }
        if self.shared.lease_remaining().is_none() {
            return Err(LoopError::Precondition(
                "arm refused: no valid control lease".into(),
            ));
        }
        let th = self.law.filter().estimate().theta;
        rules::arm_angle(th, self.last.theta, self.cfg.envelope_deg)?;
        rules::stable_gains("arm", &self.law.config().controller.gains)?;
        self.law.controller_mut().reset();
        let env = self.cfg.envelope_deg;
        self.reference.theta_ref = th.clamp(-env, env);
        self.reference.expires = None;
        self.safe.safety = Safety::Armed;
        self.safe.clear_cause();
        Ok(())
    }

    /// Ends a running sequence or thrust test (a thrust test's stream gets a final `done`; a
    /// sequence's stream is told `why`, and ends with that status).
    pub(super) fn end_runs(&mut self, why: Cut) {
        if let Some(r) = self.reference.end() {
            let last = self.last;
            self.publish_status(&last);
            r.cut(why);
        }
        self.motors.end_thrust();
    }

    /// A rig fault (a failed read, command, arm or halt): disarms a driving rig with the cause
    /// latched, and latches it too when the motors were off already.
    pub(super) fn rig_fault(&mut self, cause: String) {
        if self.safe.safety.driving() {
            self.fail_safe(cause);
        } else {
            self.safe.latch_idle(&cause);
        }
    }

    /// Disarms from a driving state with `cause` latched, ending the runs.
    pub(super) fn fail_safe(&mut self, cause: String) {
        if self.safe.fail_safe(cause) {
            let cause = self.safe.cause.clone();
            self.end_runs(Cut::Aborted(cause));
        }
    }
}
