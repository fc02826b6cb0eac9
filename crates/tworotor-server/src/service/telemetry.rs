//! `tworotor.v1.Telemetry`: the live sample stream, decimated to the subscriber's rate and
//! bounded in lag behind the loop; `Follow` adds credit-based flow control.

use crate::api::{Api, Stream2};
use crate::control_loop::{self, LoopSample};
use crate::convert;
use crate::error::ServerError;
use crate::pb;
use std::sync::Arc;
use tokio::sync::{Semaphore, broadcast, mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

/// The most credits a `Follow` client may hold.
pub const MAX_CREDITS: usize = 64;

#[tonic::async_trait]
impl pb::telemetry_server::Telemetry for Api {
    type SubscribeStream = Stream2<pb::TelemetrySample>;
    type FollowStream = Stream2<pb::TelemetrySample>;

    async fn subscribe(
        &self,
        req: Request<pb::SubscribeRequest>,
    ) -> Result<Response<Self::SubscribeStream>, Status> {
        let feed = self.feed(req.get_ref(), "", None)?;
        Ok(Response::new(feed))
    }

    async fn follow(
        &self,
        req: Request<Streaming<pb::FollowRequest>>,
    ) -> Result<Response<Self::FollowStream>, Status> {
        let mut reqs = req.into_inner();
        let first = reqs
            .message()
            .await?
            .ok_or_else(|| ServerError::InvalidArgument("Follow: no first message".into()))?;
        let sub = first.subscribe.ok_or_else(|| {
            ServerError::InvalidArgument("Follow: the first message must carry `subscribe`".into())
        })?;
        let credits = Arc::new(Semaphore::new(0));
        grant(&credits, first.credits);
        let feed = self.feed(&sub, "subscribe.", Some(credits.clone()))?;
        // The client's later messages only add credits; its end (or an error) stops the grants,
        // and a `subscribe` there is refused by closing the credits, which ends the stream.
        tokio::spawn(async move {
            while let Ok(Some(m)) = reqs.message().await {
                if m.subscribe.is_some() {
                    break;
                }
                grant(&credits, m.credits);
            }
            credits.close();
        });
        Ok(Response::new(feed))
    }
}

/// Adds `n` credits, up to [`MAX_CREDITS`] held.
fn grant(credits: &Semaphore, n: u32) {
    let room = MAX_CREDITS.saturating_sub(credits.available_permits());
    credits.add_permits((n as usize).min(room));
}

impl Api {
    /// A subscriber's stream: its own task feeds it from the loop's ring. `field` is where the
    /// request's SubscribeRequest sits (`subscribe.` in Follow), for the errors to name.
    fn feed(
        &self,
        req: &pb::SubscribeRequest,
        field: &str,
        credits: Option<Arc<Semaphore>>,
    ) -> Result<Stream2<pb::TelemetrySample>, ServerError> {
        let rate = convert::rate(&format!("{field}rate_hz"), req.rate_hz)?;
        let max_lag_ns = convert::max_lag_ns(&format!("{field}max_lag_ms"), req.max_lag_ms)?;
        let every = convert::decimation(rate, self.inner.opts.loop_rate_hz());
        let sub = self.inner.telemetry.subscribe();
        // One slot: a sample is taken from the loop's ring only when the stream has room for
        // it (the client library and HTTP/2 flow control have taken the one before), so what
        // is sent is the newest sample within the lag bound, not a queue of old ones.
        let (tx, rx) = mpsc::channel(1);
        let f = Feed {
            every,
            max_lag_ns,
            credits,
        };
        tokio::spawn(f.run(sub, tx, self.inner.shutdown.clone()));
        Ok(Box::pin(ReceiverStream::new(rx)))
    }
}

/// One subscriber's task: the loop and the other subscribers never wait on it.
struct Feed {
    every: u64,
    max_lag_ns: Option<u64>,
    /// `Follow`'s credits: a sample is taken only against one.
    credits: Option<Arc<Semaphore>>,
}

impl Feed {
    async fn run(
        self,
        mut sub: broadcast::Receiver<LoopSample>,
        tx: mpsc::Sender<Result<pb::TelemetrySample, Status>>,
        mut shutdown: watch::Receiver<bool>,
    ) {
        // Drops are counted from the gaps between the samples actually delivered: a sample
        // skipped for its age, or lost to lagging behind the ring, shows up as a gap.
        let mut dropped = 0u64;
        let mut last_sent: Option<u64> = None;
        loop {
            if let Some(c) = &self.credits {
                tokio::select! {
                    p = c.acquire() => match p {
                        Ok(p) => p.forget(),
                        Err(_) => return, // the client ended its side
                    },
                    _ = shutdown.changed() => return,
                }
            }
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
                    Ok(s) if s.seq % self.every == 0 && self.fresh(&s) => break s,
                    Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => {}
                    Err(broadcast::error::RecvError::Closed) => return,
                }
            };
            dropped += last_sent.map_or(0, |l| ((s.seq - l) / self.every).saturating_sub(1));
            last_sent = Some(s.seq);
            permit.send(Ok(convert::sample_pb(&s, dropped)));
        }
    }

    /// Whether a sample is within the subscription's lag bound of the wall clock now.
    fn fresh(&self, s: &LoopSample) -> bool {
        self.max_lag_ns
            .is_none_or(|max| control_loop::wall_ns().saturating_sub(s.wall_ns) <= max)
    }
}
