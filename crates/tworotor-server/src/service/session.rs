//! `tworotor.v1.Session`: the control lease and its heartbeat, status, arming, the emergency
//! stop, the standstill calibration, and who the caller is.

use crate::api::{Api, Stream2};
use crate::auth::Caller;
use crate::control_loop::{Cmd, Cut};
use crate::error::ServerError;
use crate::pb;
use crate::roles;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tworotor_core::Shortest;

#[tonic::async_trait]
impl pb::session_server::Session for Api {
    async fn acquire_control(
        &self,
        req: Request<pb::AcquireControlRequest>,
    ) -> Result<Response<pb::Lease>, Status> {
        let caller = Caller::of(&req);
        let r = req.into_inner();
        let before = self.inner.lease.holder_name();
        let name = caller.holder_name(&r.client_name);
        let id = self
            .inner
            .lease
            .acquire(&caller, name.clone(), r.takeover)?;
        if !before.is_empty() {
            // Taken from a live holder: its running sequence ends, told why (the rig stays
            // armed, holding the reference, for the new holder). A full queue leaves it
            // running; the lease is granted either way.
            let _ = self.tell(Cmd::CancelSequence(Cut::Aborted(format!(
                "the control lease was taken over by '{name}' from '{before}'"
            ))));
        }
        Ok(Response::new(pb::Lease {
            lease_id: id,
            lease_timeout_ms: self.inner.lease.timeout().as_millis() as u32,
            heartbeat_interval_ms: self.inner.lease.heartbeat_interval().as_millis() as u32,
        }))
    }

    async fn release_control(
        &self,
        req: Request<pb::ReleaseControlRequest>,
    ) -> Result<Response<pb::Empty>, Status> {
        let caller = Caller::of(&req);
        self.inner
            .lease
            .is_current(&req.into_inner().lease_id, &caller)?;
        let who = self.inner.lease.holder_name();
        self.ask(|r| Cmd::Disarm(format!("the control lease was released by '{who}'"), r))
            .await?;
        self.inner.lease.release()?;
        Ok(Response::new(pb::Empty {}))
    }

    type HeartbeatStream = Stream2<pb::LeaseStatus>;

    async fn heartbeat(
        &self,
        req: Request<Streaming<pb::HeartbeatRequest>>,
    ) -> Result<Response<Self::HeartbeatStream>, Status> {
        let caller = Caller::of(&req);
        let mut inbound = req.into_inner();
        let (tx, rx) = mpsc::channel(16);
        let api = self.clone();
        let mut shutdown = self.inner.shutdown.clone();
        // A task per heartbeat stream: it renews the lease on every message and answers; the
        // loop itself only reads the lease deadline.
        tokio::spawn(async move {
            loop {
                let msg = tokio::select! {
                    m = inbound.next() => m,
                    _ = shutdown.changed() => break,
                };
                let Some(Ok(m)) = msg else { break };
                let reply = match api.inner.lease.heartbeat(&m.lease_id, &caller) {
                    Ok(rem) => Ok(pb::LeaseStatus {
                        valid: true,
                        remaining_ms: rem.as_millis() as u32,
                    }),
                    Err(e) => Err(Status::from(e)),
                };
                let last = reply.is_err();
                if tx.send(reply).await.is_err() || last {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn get_status(&self, _req: Request<pb::Empty>) -> Result<Response<pb::Status>, Status> {
        Ok(Response::new(self.status_pb()))
    }

    async fn arm(&self, req: Request<pb::Empty>) -> Result<Response<pb::Status>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::Arm).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn disarm(&self, req: Request<pb::Empty>) -> Result<Response<pb::Status>, Status> {
        self.holder(&req)?;
        let who = self.inner.lease.holder_name();
        self.ask(|r| Cmd::Disarm(format!("disarmed by client '{who}'"), r))
            .await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn emergency_stop(
        &self,
        req: Request<pb::EmergencyStopRequest>,
    ) -> Result<Response<pb::Status>, Status> {
        let reason = req.into_inner().reason;
        let reason = if reason.is_empty() {
            "requested by a client".to_string()
        } else {
            reason
        };
        // Answered once the loop has latched the stop (within one period).
        self.ask(|r| Cmd::EStop(reason, r)).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn clear_emergency_stop(
        &self,
        req: Request<pb::Empty>,
    ) -> Result<Response<pb::Status>, Status> {
        self.holder(&req)?;
        self.ask(Cmd::ClearEStop).await?;
        Ok(Response::new(self.status_pb()))
    }

    async fn who_am_i(&self, req: Request<pb::Empty>) -> Result<Response<pb::Identity>, Status> {
        let c = Caller::of(&req);
        Ok(Response::new(pb::Identity {
            name: c.name,
            role: c.role.pb() as i32,
            credential: c.credential.name().into(),
            peer: c.peer.map(|p| p.to_string()).unwrap_or_default(),
            methods: roles::RULES
                .iter()
                .map(|r| pb::MethodRole {
                    method: r.path.into(),
                    role: r.role.pb() as i32,
                })
                .collect(),
        }))
    }

    async fn calibrate(
        &self,
        req: Request<pb::CalibrateRequest>,
    ) -> Result<Response<pb::CalibrateReply>, Status> {
        self.holder(&req)?;
        let r = req.into_inner();
        let d = if r.duration_s == 0.0 {
            2.0
        } else {
            r.duration_s
        };
        if !(0.25..=60.0).contains(&d) {
            return Err(ServerError::InvalidArgument(format!(
                "duration_s = {}: must be 0 (2 s) or in [0.25, 60]",
                Shortest(r.duration_s)
            ))
            .into());
        }
        let file = self.inner.opts.rig.calibration_file().cloned();
        if r.write && file.is_none() {
            return Err(ServerError::FailedPrecondition(
                "write refused: the server has no calibration file (serve --calibration FILE)"
                    .into(),
            )
            .into());
        }
        let frames = (d / self.inner.opts.ts).ceil() as u32;
        let wall = Duration::from_secs_f64(d / self.inner.opts.time_scale) + Duration::from_secs(3);
        let c = self
            .ask_within(wall, |reply| Cmd::Calibrate(frames, reply))
            .await?;
        let mut written_to = String::new();
        if r.write
            && let Some(path) = file
        {
            c.new
                .save(&path)
                .map_err(|e| ServerError::Unavailable(e.to_string()))?;
            written_to = path.display().to_string();
        }
        Ok(Response::new(pb::CalibrateReply {
            frames: c.frames,
            gyro_offset: c.new.gyro.offset,
            accel_offset_x: c.new.accelerometer.offset_x,
            accel_offset_z: c.new.accelerometer.offset_z,
            old_gyro_offset: c.old.gyro.offset,
            old_accel_offset_x: c.old.accelerometer.offset_x,
            old_accel_offset_z: c.old.accelerometer.offset_z,
            written_to,
        }))
    }
}
