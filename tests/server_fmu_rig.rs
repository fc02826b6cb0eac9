//! `serve --rig fmu:PATH`: the control loop drives our plant FMU (FMI 2 and FMI 3) through the
//! native importer, and the closed loop tracks a setpoint as on the simulated rig.
//! Needs `cargo fmu` first (scripts/test.sh runs it before the tests).

use std::path::PathBuf;
use std::time::Duration;
use tonic::Request;
use tworotor::rig::FmuMapping;
use tworotor::server::pb;
use tworotor::server::{RigSpec, ServeOptions, start};

fn with_lease<T>(msg: T, lease: &str) -> Request<T> {
    let mut r = Request::new(msg);
    r.metadata_mut()
        .insert("tworotor-lease", lease.parse().expect("ascii"));
    r
}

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
    for version in ["fmi2", "fmi3"] {
        let opts = ServeOptions {
            listen: "127.0.0.1:0".parse().expect("addr"),
            rig: RigSpec::Fmu(plant(version), FmuMapping::default()),
            time_scale: 20.0,
            lease_timeout: Duration::from_secs(5),
            ..Default::default()
        };
        let running = start(opts).await.expect("start");
        let url = format!("http://{}", running.addr);
        let mut s = pb::session_client::SessionClient::connect(url.clone())
            .await
            .expect("connect");
        let status = s
            .get_status(pb::Empty {})
            .await
            .expect("status")
            .into_inner();
        assert!(status.rig.starts_with("fmu:"), "{}", status.rig);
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
        s.arm(with_lease(pb::Empty {}, &id)).await.expect("arm");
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
        // 15 s of rig time at 20x: the paper's gains have a slow pole pair (about 0.2 rad/s), so
        // the bar overshoots towards ~14 deg and comes back above 8 deg.
        let mut tel = pb::telemetry_client::TelemetryClient::connect(url)
            .await
            .expect("connect");
        let mut st = tel
            .subscribe(pb::SubscribeRequest { rate_hz: 0.0 })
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
        running
            .shutdown(Duration::from_secs(2))
            .await
            .expect("shutdown");
    }
}
