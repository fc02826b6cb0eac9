//! The envelope holds while flying: an armed bar that swings more than 15 deg beyond the
//! envelope disarms with the cause latched, and the motors go to their safe PWM.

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
async fn leaving_the_envelope_while_armed_disarms() {
    let running = start(ServeOptions {
        listen: "127.0.0.1:0".parse().expect("addr"),
        time_scale: 10.0,
        lease_timeout: Duration::from_secs(10),
        ..Default::default()
    })
    .await
    .expect("start");
    let url = format!("http://{}", running.addr);
    let mut s = pb::session_client::SessionClient::connect(url.clone())
        .await
        .expect("connect");
    let id = s
        .acquire_control(pb::AcquireControlRequest {
            client_name: "t".into(),
            takeover: false,
        })
        .await
        .expect("lease")
        .into_inner()
        .lease_id;
    tokio::time::sleep(Duration::from_millis(200)).await;
    // Badly damped gains: a 30 deg step overshoots far beyond 30 + 15 deg (the core predicts a
    // peak above 100 deg for these).
    let mut ctl = pb::controller_client::ControllerClient::connect(url.clone())
        .await
        .expect("connect");
    ctl.set_gains(with_lease(
        pb::Gains {
            kd: 0.05,
            kp: 3.0,
            ki: 0.3,
            structure: pb::Structure::PiD as i32,
        },
        &id,
    ))
    .await
    .expect("gains");
    s.arm(with_lease(pb::Empty {}, &id)).await.expect("arm");
    let mut tel = pb::telemetry_client::TelemetryClient::connect(url.clone())
        .await
        .expect("connect");
    let mut st = tel
        .subscribe(pb::SubscribeRequest { rate_hz: 0.0 })
        .await
        .expect("sub")
        .into_inner();
    let mut att = pb::attitude_client::AttitudeClient::connect(url)
        .await
        .expect("connect");
    att.set_setpoint(with_lease(
        pb::SetpointRequest {
            theta_ref_deg: 30.0,
            ttl_ms: 0,
        },
        &id,
    ))
    .await
    .expect("setpoint");
    let mut max_armed = f64::NEG_INFINITY;
    let safe = loop {
        let m = tokio::time::timeout(Duration::from_secs(5), st.message())
            .await
            .expect("in time")
            .expect("stream")
            .expect("sample");
        if m.safety == pb::SafetyState::Armed as i32 {
            max_armed = max_armed.max(m.theta_deg.abs());
        } else if max_armed > 0.0 {
            break m;
        }
    };
    // Disarmed within one period of crossing 45 deg: the last armed sample is at most one
    // period's travel beyond the limit, and the motors are at their safe PWM.
    assert!(
        max_armed > 40.0 && max_armed < 60.0,
        "last armed |theta| {max_armed}"
    );
    assert_eq!((safe.u_r, safe.u_l), (0.0, 0.0));
    let status = s
        .get_status(pb::Empty {})
        .await
        .expect("status")
        .into_inner();
    assert_eq!(status.safety, pb::SafetyState::Disarmed as i32);
    assert!(
        status.latched_cause.contains("left the envelope"),
        "{}",
        status.latched_cause
    );
    // Arming again is refused while the bar is outside the envelope.
    let e = s
        .arm(with_lease(pb::Empty {}, &id))
        .await
        .expect_err("refused");
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{}", e.message());
    running
        .shutdown(Duration::from_secs(2))
        .await
        .expect("shutdown");
}
