//! `tworotor.v1.Telemetry`: the live sample stream, decimated to the subscriber's rate and
//! bounded in lag behind the loop.

use crate::server::api::{Api, Stream2};
use crate::server::control_loop::{self, Sample};
use crate::server::convert;
use crate::server::pb;
use tokio::sync::{broadcast, mpsc};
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
        let max_lag_ns = convert::max_lag_ns(req.get_ref().max_lag_ms)?;
        let every = convert::decimation(rate, self.inner.opts.loop_rate_hz());
        let sub = self.inner.telemetry.subscribe();
        // One slot: a sample is taken from the loop's ring only when the stream has room for
        // it (the client library and HTTP/2 flow control have taken the one before), so what
        // is sent is the newest sample within the lag bound, not a queue of old ones.
        let (tx, rx) = mpsc::channel(1);
        let shutdown = self.inner.shutdown.clone();
        tokio::spawn(feed(sub, tx, shutdown, every, max_lag_ns));
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

/// One subscriber's task: the loop and the other subscribers never wait on it.
async fn feed(
    mut sub: broadcast::Receiver<Sample>,
    tx: mpsc::Sender<Result<pb::TelemetrySample, Status>>,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
    every: u64,
    max_lag_ns: Option<u64>,
) {
    // Drops are counted from the gaps between the samples actually delivered: a sample skipped
    // for its age, or lost to lagging behind the ring, shows up as a gap.
    let mut dropped = 0u64;
    let mut last_sent: Option<u64> = None;
    loop {
        let permit = tokio::select! {
            p = tx.reserve() => match p {
                Ok(p) => p,
                Err(_) => return, // the client went away
            },
            _ = shutdown.changed() => return,
        };
        let s = loop {
            let s = tokio::select! {
                s = sub.recv() => s,
                _ = shutdown.changed() => return,
            };
            match s {
                Ok(s) if s.seq % every == 0 && fresh(&s, max_lag_ns) => break s,
                Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            }
        };
        dropped += last_sent.map_or(0, |l| ((s.seq - l) / every).saturating_sub(1));
        last_sent = Some(s.seq);
        permit.send(Ok(convert::sample_pb(&s, dropped)));
    }
}

/// Whether a sample is within the subscription's lag bound of the wall clock now.
fn fresh(s: &Sample, max_lag_ns: Option<u64>) -> bool {
    max_lag_ns.is_none_or(|max| control_loop::wall_ns().saturating_sub(s.wall_ns) <= max)
}
