//! `tworotor.v1.Attitude`: setpoints and step sequences (with per-step summaries).

use crate::api::{Api, Stream2};
use crate::control_loop::{Cmd, Cut, rules};
use crate::convert;
use crate::error::ServerError;
use crate::pb;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};
use tworotor_core::Shortest;

impl Api {
    /// The steps of a sequence request, each checked.
    fn steps(&self, r: &pb::SequenceRequest) -> Result<Vec<(f64, f64)>, ServerError> {
        if r.paper {
            return Ok(tworotor_core::scenario::PAPER_STEPS.to_vec());
        }
        if r.steps.is_empty() || r.steps.len() > 1000 {
            return Err(ServerError::InvalidArgument(format!(
                "steps: {} given, need 1 to 1000 (or set paper)",
                r.steps.len()
            )));
        }
        let mut v = Vec::with_capacity(r.steps.len());
        for (i, s) in r.steps.iter().enumerate() {
            let deg = self.envelope(&format!("steps[{i}].theta_ref_deg"), s.theta_ref_deg)?;
            if !s.hold_s.is_finite() || s.hold_s <= 0.0 || s.hold_s > 3600.0 {
                return Err(ServerError::InvalidArgument(format!(
                    "steps[{i}].hold_s = {}: must be in (0, 3600] s",
                    Shortest(s.hold_s)
                )));
            }
            v.push((deg, s.hold_s));
        }
        Ok(v)
    }
}

#[tonic::async_trait]
impl pb::attitude_server::Attitude for Api {
    async fn set_setpoint(
        &self,
        req: Request<pb::SetpointRequest>,
    ) -> Result<Response<pb::Empty>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let deg = self.envelope("theta_ref_deg", r.theta_ref_deg)?;
        if r.ttl_ms > 3_600_000 {
            return Err(ServerError::InvalidArgument(format!(
                "ttl_ms = {}: must be at most 3600000 (0 for none)",
                r.ttl_ms
            ))
            .into());
        }
        let ttl = (r.ttl_ms > 0).then(|| Duration::from_millis(r.ttl_ms as u64));
        // Checked against the loop's published state and queued without waiting for the next
        // period, so a setpoint costs a round trip, not a loop period. The loop checks the same
        // rule when it applies it (a setpoint that loses a race with a disarm is dropped).
        let st = self.inner.shared.status();
        rules::setpoint(st.safety, st.sequence_running).map_err(ServerError::from)?;
        self.tell(Cmd::Setpoint { deg, ttl })?;
        Ok(Response::new(pb::Empty {}))
    }

    type RunSequenceStream = Stream2<pb::SequenceProgress>;

    async fn run_sequence(
        &self,
        req: Request<pb::SequenceRequest>,
    ) -> Result<Response<Self::RunSequenceStream>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let steps = self.steps(&r)?;
        let rate = convert::rate("progress_rate_hz", r.progress_rate_hz)?;
        // Messages per wall-clock second, as for telemetry.
        let every = convert::decimation(rate, self.inner.opts.loop_rate_hz()) as u32;
        let (ptx, mut prx) = mpsc::unbounded_channel();
        self.ask(|reply| Cmd::Sequence {
            steps,
            every,
            progress: ptx,
            reply,
        })
        .await?;
        let (tx, rx) = mpsc::channel(64);
        tokio::spawn(async move {
            while let Some(p) = prx.recv().await {
                if let Some(why) = p.cut {
                    // Cut short: the stream ends with a status that says why.
                    let e = ServerError::sequence_cut(p.step, why);
                    let _ = tx.send(Err(e.into())).await;
                    break;
                }
                let s = p.sample;
                let msg = pb::SequenceProgress {
                    step: p.step,
                    t_s: s.t,
                    theta_ref_deg: s.theta_ref,
                    theta_deg: s.theta,
                    theta_hat_deg: s.theta_hat,
                    tracking_error_deg: s.theta_ref - s.theta,
                    summary: p.summary.map(|m| convert::step_summary_pb(p.step, &m)),
                    done: p.done,
                };
                if tx.send(Ok(msg)).await.is_err() || p.done {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn cancel_sequence(
        &self,
        req: Request<pb::Empty>,
    ) -> Result<Response<pb::Empty>, Status> {
        self.holder(&req)?;
        let who = self.inner.lease.holder_name();
        self.tell(Cmd::CancelSequence(Cut::Cancelled(format!(
            "cancelled by its client '{who}'"
        ))))?;
        Ok(Response::new(pb::Empty {}))
    }

    async fn get_paper_steps(
        &self,
        _req: Request<pb::Empty>,
    ) -> Result<Response<pb::PaperSteps>, Status> {
        let steps = tworotor_core::scenario::PAPER_STEPS
            .iter()
            .map(|&(theta_ref_deg, hold_s)| pb::SequenceStep {
                theta_ref_deg,
                hold_s,
            })
            .collect();
        Ok(Response::new(pb::PaperSteps { steps }))
    }
}
