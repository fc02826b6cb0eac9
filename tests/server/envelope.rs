//! The envelope holds while flying: an armed bar that swings more than 15 deg beyond the
//! envelope disarms with the cause latched, and the motors go to their safe PWM; the simulated
//! bar then returns to rest and the rig arms again.

use crate::support::*;
use std::time::Duration;
use tworotor_server::ServeOptions;
use tworotor_server::pb;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn leaving_the_envelope_while_armed_disarms() {
    let _serial = shared().await;
    let srv = Srv::start(ServeOptions {
        lease_timeout: Duration::from_secs(10),
        ..opts(10.0)
    })
    .await;
    let (id, hb) = acquire(&srv, "t").await;
    let mut s = srv.session();
    tokio::time::sleep(Duration::from_millis(200)).await;
    // Badly damped but stable gains: a 30 deg step overshoots far beyond 30 + 15 deg (`tworotor
    // design --analyze 0.3,3,3` predicts 93 % overshoot for the Fig. 4 structure, a 58 deg peak).
    let mut ctl = srv.controller();
    ctl.set_gains(with_lease(
        pb::Gains {
            kd: 0.3,
            kp: 3.0,
            ki: 3.0,
            structure: pb::Structure::PiD as i32,
        },
        &id,
    ))
    .await
    .expect("gains");
    s.arm(with_lease(pb::Empty {}, &id)).await.expect("arm");
    let mut tel = srv.telemetry();
    let mut st = tel
        .subscribe(pb::SubscribeRequest {
            rate_hz: 0.0,
            max_lag_ms: None,
        })
        .await
        .expect("sub")
        .into_inner();
    let mut att = srv.attitude();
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
    // The simulated bar, motors off, returns to rest (tworotor_core::sim::REST_RATE), and the rig
    // arms again without a restart.
    wait_sample(&mut st, (5.0 / TS) as usize, "the bar back at rest", |m| {
        m.theta_deg.abs() < 1.0
    })
    .await;
    arm(&srv, &id).await;
    drop(hb);
    srv.stop().await;
}
