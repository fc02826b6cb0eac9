//! The audit trail in the recording: every mutating call, every refusal of one and every failed
//! authentication is on the MCAP file's `/audit` channel with its user, role, peer, method,
//! request fields and result; reads are not; `tworotor log export --audit` writes the same
//! records as JSON Lines.

use crate::support::*;
use std::time::Duration;
use tonic::Code;
use tworotor_server::pb;
use tworotor_server::record;
use tworotor_server::roles::Role;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutating_calls_refusals_and_failed_logins_are_recorded_with_their_fields() {
    let _serial = shared().await;
    let dir = TempDir::new("audit");
    let (users, t) = users_file(
        &dir.0,
        &[("olga", Role::Observer), ("oscar", Role::Operator)],
    );
    let rec = dir.0.join("rec");
    let mut o = opts(5.0);
    o.users = Some(users);
    o.record = Some(rec.clone());
    let srv = Srv::start(o).await;
    let file = srv
        .running
        .as_ref()
        .and_then(|r| r.recording.clone())
        .expect("recording");
    let mut s = srv.session();
    // Reads: not recorded.
    for _ in 0..5 {
        s.get_status(as_user(pb::Empty {}, &t["olga"]))
            .await
            .expect("status");
    }
    // A refusal for the role, a failed authentication, an e-stop, a lease and a setpoint
    // refused by the loop (not armed).
    expect_err(
        s.arm(as_user(pb::Empty {}, &t["olga"])).await,
        Code::PermissionDenied,
        &["role"],
    );
    expect_err(
        s.get_status(as_user(pb::Empty {}, "tr1_wrong")).await,
        Code::Unauthenticated,
        &[],
    );
    s.emergency_stop(as_user(
        pb::EmergencyStopRequest {
            reason: "olga saw smoke".into(),
        },
        &t["olga"],
    ))
    .await
    .expect("an observer may stop the rig");
    let lease = s
        .acquire_control(as_user(
            pb::AcquireControlRequest {
                client_name: "bench".into(),
                takeover: false,
            },
            &t["oscar"],
        ))
        .await
        .expect("acquire")
        .into_inner();
    let mut r = as_user(
        pb::SetpointRequest {
            theta_ref_deg: 7.5,
            ttl_ms: 250,
        },
        &t["oscar"],
    );
    r.metadata_mut()
        .insert("tworotor-lease", lease.lease_id.parse().expect("ascii"));
    expect_err(
        srv.attitude().set_setpoint(r).await,
        Code::FailedPrecondition,
        &["not Armed"],
    );
    // The recorder flushes every 200 ms; stopping finishes the file.
    tokio::time::sleep(Duration::from_millis(300)).await;
    srv.stop().await;

    let (records, complete) = record::read_audit(&file).expect("audit channel");
    assert!(complete);
    let methods: Vec<(&str, &str, &str)> = records
        .iter()
        .map(|r| (r.method.as_str(), r.user.as_str(), r.result.as_str()))
        .collect();
    assert_eq!(
        methods,
        [
            ("/tworotor.v1.Session/Arm", "olga", "PERMISSION_DENIED"),
            ("/tworotor.v1.Session/GetStatus", "", "UNAUTHENTICATED"),
            ("/tworotor.v1.Session/EmergencyStop", "olga", "OK"),
            ("/tworotor.v1.Session/AcquireControl", "oscar", "OK"),
            (
                "/tworotor.v1.Attitude/SetSetpoint",
                "oscar",
                "FAILED_PRECONDITION"
            ),
        ],
        "{records:#?}"
    );
    let [refused, failed, estop, acquire, setpoint] = &records[..] else {
        panic!("{records:?}")
    };
    assert_eq!(refused.role, "observer");
    assert!(
        refused.message.contains("needs the role operator"),
        "{refused:?}"
    );
    assert_eq!(
        (failed.role.as_str(), failed.credential.as_str()),
        ("", "token")
    );
    assert_eq!(failed.message, "invalid bearer token");
    assert_eq!(estop.request["reason"], "olga saw smoke");
    assert_eq!(acquire.request["client_name"], "bench");
    assert_eq!(setpoint.request["theta_ref_deg"], 7.5);
    assert_eq!(setpoint.request["ttl_ms"], 250);
    assert!(setpoint.message.contains("not Armed"), "{setpoint:?}");
    for r in &records {
        assert!(r.peer.starts_with("127.0.0.1:"), "{r:?}");
        let age = unix_ns().saturating_sub(r.wall_time_unix_ns);
        assert!(age < 60_000_000_000, "wall time {r:?}");
        // No credential is ever recorded.
        let text = serde_json::to_string(r).expect("json");
        assert!(!text.contains(&t["olga"]) && !text.contains(&t["oscar"]));
        assert!(!text.contains(&lease.lease_id), "the lease id is shortened");
    }
    // Times in order of the answers.
    assert!(
        records
            .windows(2)
            .all(|w| w[0].wall_time_unix_ns <= w[1].wall_time_unix_ns)
    );

    // `tworotor log export --audit` writes the same records, one JSON object a line.
    let out = dir.0.join("audit.jsonl");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(["log", "export"])
        .arg(&file)
        .arg("--audit")
        .arg(&out)
        .output()
        .expect("run");
    assert!(st.status.success(), "{st:?}");
    assert!(String::from_utf8_lossy(&st.stderr).contains("wrote 5 audit records"));
    let lines: Vec<tworotor_server::audit::AuditRecord> = std::fs::read_to_string(&out)
        .expect("read")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a record"))
        .collect();
    assert_eq!(lines, records);
}
