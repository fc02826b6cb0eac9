//! The loop's side of each command: check (with the rules of `rules`), act, answer. Served
//! between periods and before each step, never waiting on the sender. `handle` is the table;
//! each command with more than a line to it has its own method.

use super::Loop;
use super::calibration::CalRun;
use super::messages::{Calibrated, Cmd, Cut, LoopError, MotorId, Progress, Reply, Safety};
use super::rules::{self, Gate};
use std::time::Duration;
use tworotor_core::controller::ControllerConfig;
use tworotor_core::estimator::{Estimator, FilterConfig};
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
        self.publish_last();
        let _ = r.send(res);
    }

    /// Publishes the status of the last period.
    fn publish_last(&self) {
        let last = self.last;
        self.publish_status(&last);
    }

    /// Handles one command; when it took the rig out of a driving state, halts the motors now.
    /// Returns false when the loop must end (after publishing its last status).
    pub(super) fn serve(&mut self, c: Cmd, t: f64) -> bool {
        let driving = self.safe.safety.driving();
        if !self.handle(c, t) {
            let last = super::LoopSample {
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
            self.publish_last();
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
            Cmd::Disarm(who, r) => self.disarm(who, r),
            Cmd::EStop(reason, r) => self.estop(reason, r),
            Cmd::ClearEStop(r) => self.clear_estop(r),
            Cmd::Setpoint { deg, ttl } => self.setpoint(deg, ttl),
            Cmd::Sequence {
                steps,
                every,
                progress,
                reply,
            } => self.sequence(steps, every, t, progress, reply),
            Cmd::CancelSequence(why) => self.cancel_sequence(why),
            Cmd::SetFilter(f, r) => self.set_filter(f, r),
            Cmd::SetController(c, r) => self.set_controller(c, r),
            Cmd::EnterTest(r) => self.enter_test(r),
            Cmd::ExitTest(r) => self.exit_test(r),
            Cmd::SetPwm {
                motor,
                pwm,
                ttl,
                reply,
            } => self.set_pwm(motor, pwm, ttl, reply),
            Cmd::ThrustTest {
                motor,
                base,
                step,
                duration,
                out,
                reply,
            } => {
                let res = rules::thrust_test(self.safe.safety, self.motors.thrust_running());
                if res.is_ok() {
                    self.motors
                        .start_thrust(motor, base, step, duration, t, out);
                }
                self.reply(reply, res);
            }
            Cmd::Calibrate(n, r) => self.calibrate(n, r),
            Cmd::Shutdown(r) => {
                self.shutdown(r);
                return false;
            }
        }
        true
    }

    fn disarm(&mut self, who: String, r: Reply<()>) {
        if self.safe.safety.driving() {
            self.safe.safety = Safety::Disarmed;
            self.end_runs(Cut::Aborted(who));
        }
        self.reply(r, Ok(()));
    }

    fn estop(&mut self, reason: String, r: Reply<()>) {
        self.safe.estop(&reason);
        self.end_runs(Cut::Aborted(format!("emergency stop: {reason}")));
        self.reply(r, Ok(()));
    }

    fn clear_estop(&mut self, r: Reply<()>) {
        let res = rules::clear_estop(self.safe.safety);
        if res.is_ok() {
            self.safe.safety = Safety::Disarmed;
            self.safe.estop = false;
            self.safe.clear_cause();
        }
        self.reply(r, res);
    }

    fn setpoint(&mut self, deg: f64, ttl: Option<Duration>) {
        // The handler answered with the same rule; a setpoint that lost a race with a disarm or
        // a sequence start is dropped here.
        if rules::setpoint(self.safe.safety, self.reference.run.is_some()).is_ok() {
            self.reference.set(deg, ttl);
        }
        self.publish_last();
    }

    fn sequence(
        &mut self,
        steps: Vec<(f64, f64)>,
        every: u32,
        t: f64,
        progress: tokio::sync::mpsc::UnboundedSender<Progress>,
        reply: Reply<()>,
    ) {
        let res = rules::sequence(self.safe.safety, self.reference.run.is_some());
        if res.is_ok() {
            self.reference.start(steps, every, t, progress);
        }
        self.reply(reply, res);
    }

    fn cancel_sequence(&mut self, why: Cut) {
        // Published before the stream hears why, so that a status read after the stream's end
        // shows no sequence running.
        let run = self.reference.end();
        self.publish_last();
        if let Some(r) = run {
            r.cut(why);
        }
    }

    fn set_filter(&mut self, f: FilterConfig, r: Reply<FilterConfig>) {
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

    fn set_controller(&mut self, mut c: ControllerConfig, r: Reply<ControllerConfig>) {
        // Gains and structure come from the client; the limits are the rig's (set at spawn),
        // also when the request was built from a default before the first published status.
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

    fn enter_test(&mut self, r: Reply<()>) {
        let res = self.gate().motor_test();
        if res.is_ok() {
            self.motors.reset(self.rig.safe_pwm());
            self.safe.safety = Safety::MotorTest;
            self.safe.clear_cause();
        }
        self.reply(r, res);
    }

    fn exit_test(&mut self, r: Reply<()>) {
        let res = rules::exit_test(self.safe.safety);
        if res.is_ok() {
            self.end_runs(Cut::Aborted("the motor test ended".into()));
            self.safe.safety = Safety::Disarmed;
        }
        self.reply(r, res);
    }

    fn set_pwm(&mut self, motor: MotorId, pwm: f64, ttl: Duration, reply: Reply<()>) {
        let res = rules::direct_pwm(self.safe.safety, self.motors.thrust_running());
        if res.is_ok() {
            self.motors.set_target(motor, pwm, ttl);
        }
        self.reply(reply, res);
    }

    fn calibrate(&mut self, n: u32, r: Reply<Calibrated>) {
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

    fn shutdown(&mut self, r: Option<Reply<()>>) {
        self.end_runs(Cut::Unavailable("the server is shutting down".into()));
        if self.safe.safety != Safety::EStop {
            self.safe.safety = Safety::Disarmed;
        }
        let s = self.rig.safe_pwm();
        let _ = self.rig.command(s, s);
        match r {
            Some(r) => self.reply(r, Ok(())),
            None => self.publish_last(),
        }
    }

    /// Arming: the gate, a settled estimator, a valid lease, the bar inside the envelope.
    fn arm(&mut self) -> Result<(), LoopError> {
        self.gate().arm()?;
        self.settle.arm(self.cfg.ts)?;
        rules::arm_lease(self.shared.lease_remaining())?;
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
            self.publish_last();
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
