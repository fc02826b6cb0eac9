//! `serve --rig fmu:PATH`: the control loop drives our plant FMU (FMI 2 and FMI 3) through the
//! native importer, and the closed loop tracks a setpoint as on the simulated rig.
//! Needs `cargo fmu` first (scripts/test.sh runs it before the tests).

use crate::support::*;
use std::path::PathBuf;
use std::time::Duration;
use tworotor_rig::FmuMapping;
use tworotor_server::pb;
use tworotor_server::{RigSpec, ServeOptions};

fn plant(version: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("target/fmu/{version}/TwoRotorPlant.fmu"));
    assert!(
        p.is_file(),
        "{} is missing: run `cargo fmu` first",
        p.display()
    );
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_loop_flies_the_plant_fmu() {
    let _serial = shared().await;
    for version in ["fmi2", "fmi3"] {
        let srv = Srv::start(ServeOptions {
            rig: RigSpec::Fmu(plant(version), FmuMapping::default()),
            lease_timeout: Duration::from_secs(5),
            ..opts(20.0)
        })
        .await;
        let mut s = srv.session();
        let status = s
            .get_status(pb::Empty {})
            .await
            .expect("status")
            .into_inner();
        assert!(status.rig.starts_with("fmu:"), "{}", status.rig);
        let (id, hb) = acquire(&srv, "t").await;
        tokio::time::sleep(Duration::from_millis(200)).await;
        s.arm(with_lease(pb::Empty {}, &id)).await.expect("arm");
        let mut att = srv.attitude();
        att.set_setpoint(with_lease(
            pb::SetpointRequest {
                theta_ref_deg: 10.0,
                ttl_ms: 0,
            },
            &id,
        ))
        .await
        .expect("setpoint");
        // 15 s of rig time at 20x: the paper's gains have a slow pole pair (about 0.2 rad/s), so
        // the bar overshoots towards ~14 deg and comes back above 8 deg.
        let mut tel = srv.telemetry();
        let mut st = tel
            .subscribe(pb::SubscribeRequest {
                rate_hz: 0.0,
                max_lag_ms: None,
            })
            .await
            .expect("sub")
            .into_inner();
        let mut peak = f64::NEG_INFINITY;
        let t0 = s
            .get_status(pb::Empty {})
            .await
            .expect("status")
            .into_inner()
            .time_s;
        loop {
            let m = tokio::time::timeout(Duration::from_secs(5), st.message())
                .await
                .expect("in time")
                .expect("stream")
                .expect("sample");
            assert_eq!(
                m.safety,
                pb::SafetyState::Armed as i32,
                "{version}: still armed"
            );
            peak = peak.max(m.theta_deg);
            if m.t_s > t0 + 15.0 {
                break;
            }
        }
        assert!(peak > 11.0 && peak < 16.0, "{version}: peak {peak}");
        drop(hb);
        srv.stop().await;
    }
}
