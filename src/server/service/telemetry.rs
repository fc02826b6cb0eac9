//! `tworotor.v1.Telemetry`: the live sample stream, decimated to the subscriber's rate.

use crate::server::api::{Api, Stream2};
use crate::server::convert;
use crate::server::pb;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

#[tonic::async_trait]
impl pb::telemetry_server::Telemetry for Api {
    type SubscribeStream = Stream2<pb::TelemetrySample>;

    async fn subscribe(
        &self,
        req: Request<pb::SubscribeRequest>,
    ) -> Result<Response<Self::SubscribeStream>, Status> {
        let rate = convert::rate("rate_hz", req.get_ref().rate_hz)?;
        let every = convert::decimation(rate, self.inner.opts.loop_rate_hz());
        let mut sub = self.inner.telemetry.subscribe();
        let (tx, rx) = mpsc::channel(256);
        let mut shutdown = self.inner.shutdown.clone();
        // Each subscriber has its own task and bounded queue: when the client is slow, its
        // samples are dropped and counted here; the loop and other subscribers never wait.
        tokio::spawn(async move {
            // Drops are counted from the gaps between the samples actually delivered: a sample
            // lost to a full queue or to lagging behind the ring shows up as a gap.
            let mut dropped = 0u64;
            let mut last_sent: Option<u64> = None;
            loop {
                let s = tokio::select! {
                    s = sub.recv() => s,
                    _ = shutdown.changed() => break,
                };
                match s {
                    Ok(s) => {
                        if s.seq % every != 0 {
                            continue;
                        }
                        let lost = last_sent.map_or(0, |l| ((s.seq - l) / every).saturating_sub(1));
                        match tx.try_send(Ok(convert::sample_pb(&s, dropped + lost))) {
                            Ok(()) => {
                                dropped += lost;
                                last_sent = Some(s.seq);
                            }
                            Err(mpsc::error::TrySendError::Full(_)) => {}
                            Err(mpsc::error::TrySendError::Closed(_)) => break,
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}
