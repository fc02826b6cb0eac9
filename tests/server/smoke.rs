//! A first end-to-end run: start the server on 127.0.0.1:0, take the lease, arm, step, read
//! telemetry, disarm.

use crate::support::*;
use std::time::Duration;
use tworotor_server::pb;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arm_step_and_watch_telemetry() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, hb) = acquire(&srv, "smoke").await;
    arm(&srv, &id).await;
    srv.attitude()
        .set_setpoint(with_lease(
            pb::SetpointRequest {
                theta_ref_deg: 10.0,
                ttl_ms: 0,
            },
            &id,
        ))
        .await
        .expect("setpoint");
    let mut stream = subscribe(srv.new_channel().await, 0.0).await;
    let mut last = None;
    for _ in 0..300 {
        last = Some(next(&mut stream, Duration::from_secs(2)).await);
    }
    let s = last.expect("sample");
    assert_eq!(s.theta_ref_deg, 10.0);
    assert!(
        s.theta_deg > 3.0,
        "the bar moved towards 10 deg: {}",
        s.theta_deg
    );
    srv.session()
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");
    drop(hb);
    srv.stop().await;
}
