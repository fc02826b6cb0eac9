//! A first end-to-end run: start the server on 127.0.0.1:0, take the lease, arm, step, read
//! telemetry, disarm.

use std::time::Duration;
use tonic::Request;
use tworotor::server::pb;
use tworotor::server::{ServeOptions, start};

fn with_lease<T>(msg: T, lease: &str) -> Request<T> {
    let mut r = Request::new(msg);
    r.metadata_mut()
        .insert("tworotor-lease", lease.parse().expect("ascii"));
    r
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arm_step_and_watch_telemetry() {
    let opts = ServeOptions {
        listen: "127.0.0.1:0".parse().expect("addr"),
        time_scale: 10.0,
        ..Default::default()
    };
    let running = start(opts).await.expect("start");
    let url = format!("http://{}", running.addr);
    let mut session = pb::session_client::SessionClient::connect(url.clone())
        .await
        .expect("connect");
    let lease = session
        .acquire_control(pb::AcquireControlRequest {
            client_name: "smoke".into(),
            takeover: false,
        })
        .await
        .expect("lease")
        .into_inner();
    let id = lease.lease_id.clone();
    // Heartbeats in the background.
    let hb_id = id.clone();
    let mut hb_client = session.clone();
    let hb = tokio::spawn(async move {
        let s = async_stream_of(hb_id);
        let mut resp = hb_client
            .heartbeat(s)
            .await
            .expect("heartbeat")
            .into_inner();
        while let Ok(Some(_)) = resp.message().await {}
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let st = session
        .arm(with_lease(pb::Empty {}, &id))
        .await
        .expect("arm")
        .into_inner();
    assert_eq!(st.safety, pb::SafetyState::Armed as i32);
    let mut att = pb::attitude_client::AttitudeClient::connect(url.clone())
        .await
        .expect("connect");
    att.set_setpoint(with_lease(
        pb::SetpointRequest {
            theta_ref_deg: 10.0,
            ttl_ms: 0,
        },
        &id,
    ))
    .await
    .expect("setpoint");
    let mut tel = pb::telemetry_client::TelemetryClient::connect(url)
        .await
        .expect("connect");
    let mut stream = tel
        .subscribe(pb::SubscribeRequest { rate_hz: 0.0 })
        .await
        .expect("sub")
        .into_inner();
    let mut last = None;
    for _ in 0..300 {
        let s = stream.message().await.expect("msg").expect("sample");
        last = Some(s);
    }
    let s = last.expect("sample");
    assert_eq!(s.theta_ref_deg, 10.0);
    assert!(
        s.theta_deg > 3.0,
        "the bar moved towards 10 deg: {}",
        s.theta_deg
    );
    session
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");
    hb.abort();
    running
        .shutdown(Duration::from_secs(2))
        .await
        .expect("shutdown");
}

fn async_stream_of(id: String) -> impl tokio_stream::Stream<Item = pb::HeartbeatRequest> {
    let iv = tokio::time::interval(Duration::from_millis(50));
    tokio_stream::StreamExt::map(tokio_stream::wrappers::IntervalStream::new(iv), move |_| {
        pb::HeartbeatRequest {
            lease_id: id.clone(),
        }
    })
}
