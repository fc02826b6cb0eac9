//! `tworotor.v1.Motors`: motor test (direct, slew-limited PWM with a time to live) and the
//! thrust test.

use crate::api::{Api, Stream2};
use crate::control_loop::Cmd;
use crate::convert::{self, finite};
use crate::error::ServerError;
use crate::pb;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};
use tworotor_core::Shortest;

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
        let m = convert::motor_core(r.motor)?;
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
        let m = convert::motor_core(r.motor)?;
        let base = self.pwm_in_range("base_pwm", r.base_pwm)?;
        finite("step_pwm", r.step_pwm)?;
        self.pwm_in_range("base_pwm + step_pwm", r.base_pwm + r.step_pwm)?;
        let d = finite("duration_s", r.duration_s)?;
        if d <= 0.0 || d > 60.0 {
            return Err(ServerError::InvalidArgument(format!(
                "duration_s = {}: must be in (0, 60]",
                Shortest(d)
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
