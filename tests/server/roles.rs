//! Roles from the outside: users of each role (and callers with no or a wrong token, the
//! single `--token-file` admin, and a server without authentication) call every RPC of the
//! protos with a real tonic client; the set each role may call is exactly the issue's, every
//! refusal is PERMISSION_DENIED naming both roles before any lease check, the lease holder is the
//! authenticated name, a lease serves only its own user, and failed authentications are
//! throttled per address without slowing a valid caller.

use crate::support::*;
use std::time::{Duration, Instant};
use tonic::Code;
use tworotor_server::pb;
use tworotor_server::roles::{PROTO_METHODS, ProtoMethod, Role};

/// What each role may call beyond the roles before it, as the issue lists it (service/method).
const OBSERVER: &[&str] = &[
    "Session/GetStatus",
    "Session/EmergencyStop",
    "Session/WhoAmI",
    // Not in the list (it came after): the paper's constant sequence, a read.
    "Attitude/GetPaperSteps",
    "Estimator/GetFilter",
    "Controller/GetGains",
    // Without `apply` (the empty request): a design changes nothing.
    "Controller/DesignGains",
    "Motors/GetMotorState",
    "Telemetry/Subscribe",
    "Telemetry/Follow",
];
const OPERATOR: &[&str] = &[
    "Session/AcquireControl",
    "Session/ReleaseControl",
    "Session/Heartbeat",
    "Session/Arm",
    "Session/Disarm",
    "Attitude/SetSetpoint",
    "Attitude/RunSequence",
    "Attitude/CancelSequence",
    "Estimator/SetFilter",
    "Controller/SetGains",
];
const ADMIN: &[&str] = &[
    "Session/ClearEmergencyStop",
    "Session/Calibrate",
    "Motors/EnterTestMode",
    "Motors/ExitTestMode",
    "Motors/SetMotorPwm",
    "Motors/RunThrustTest",
];

fn short(m: &ProtoMethod) -> &'static str {
    m.path.trim_start_matches("/tworotor.v1.")
}

/// The least role that may call `m`, by the lists above.
fn spec(m: &ProtoMethod) -> Role {
    let s = short(m);
    if OBSERVER.contains(&s) {
        Role::Observer
    } else if OPERATOR.contains(&s) {
        Role::Operator
    } else if ADMIN.contains(&s) {
        Role::Admin
    } else {
        panic!(
            "{} is in none of the lists: add it to the issue's table",
            m.path
        )
    }
}

#[test]
fn the_lists_cover_every_rpc_of_the_protos_once() {
    let listed: Vec<&str> = OBSERVER
        .iter()
        .chain(OPERATOR)
        .chain(ADMIN)
        .copied()
        .collect();
    assert_eq!(listed.len(), PROTO_METHODS.len());
    for m in PROTO_METHODS {
        spec(m);
        assert_eq!(listed.iter().filter(|s| **s == short(m)).count(), 1);
    }
}

/// Whether a call was refused for its role; a refusal must name the role needed and the
/// caller's.
fn refused_for_role(r: &Result<(), tonic::Status>, m: &ProtoMethod, have: Role) -> bool {
    match r {
        Err(s) if s.code() == Code::PermissionDenied && s.message().contains("needs the role") => {
            let need = spec(m);
            assert!(
                s.message()
                    .contains(&format!("needs the role {need}; your role is {have}")),
                "{}: {}",
                m.path,
                s.message()
            );
            true
        }
        _ => false,
    }
}

async fn users_server(dir: &TempDir) -> (Srv, std::collections::HashMap<String, String>) {
    let (path, tokens) = users_file(
        &dir.0,
        &[
            ("olga", Role::Observer),
            ("oscar", Role::Operator),
            ("ada", Role::Admin),
        ],
    );
    let mut o = opts(10.0);
    o.users = Some(path);
    (Srv::start(o).await, tokens)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_role_may_call_exactly_its_methods() {
    let _serial = shared().await;
    let dir = TempDir::new("roles");
    let (srv, tokens) = users_server(&dir).await;
    for (user, role) in [
        ("olga", Role::Observer),
        ("oscar", Role::Operator),
        ("ada", Role::Admin),
    ] {
        // A fresh connection per user: the e-stop of one does not matter to the next.
        let ch = srv.new_channel().await;
        let mut allowed = Vec::new();
        for m in PROTO_METHODS {
            let r = call_any(ch.clone(), m, Some(&tokens[user])).await;
            if !refused_for_role(&r, m, role) {
                allowed.push(m.path);
            }
            // Never refused for anything else about who is calling.
            if let Err(s) = &r {
                assert_ne!(s.code(), Code::Unauthenticated, "{user} {}: {s:?}", m.path);
            }
        }
        let want: Vec<&str> = PROTO_METHODS
            .iter()
            .filter(|m| spec(m) <= role)
            .map(|m| m.path)
            .collect();
        assert_eq!(allowed, want, "{user} ({role})");
        // Reflection is an observer's, like every read.
        let refl = ProtoMethod {
            path: "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
            client_streaming: true,
            server_streaming: true,
        };
        call_any(ch.clone(), &refl, Some(&tokens[user]))
            .await
            .expect("reflection");
    }
    // Without a token, or with a wrong one, every method is UNAUTHENTICATED; health is open.
    for token in [None, Some("tr1_not-a-token")] {
        for m in PROTO_METHODS {
            let r = call_any(srv.new_channel().await, m, token).await;
            expect_err(r, Code::Unauthenticated, &[]);
        }
    }
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_role_is_checked_before_the_lease_and_design_with_apply_needs_an_operator() {
    let _serial = shared().await;
    let dir = TempDir::new("roles-lease");
    let (srv, t) = users_server(&dir).await;
    let olga = &t["olga"];
    // An observer's Arm with a lease header that names no lease: refused for the role, not
    // for the lease.
    let mut r = as_user(pb::Empty {}, olga);
    r.metadata_mut()
        .insert("tworotor-lease", "0000".parse().expect("ascii"));
    expect_err(
        srv.session().arm(r).await,
        Code::PermissionDenied,
        &["Session.Arm needs the role operator; your role is observer (user 'olga')"],
    );
    // An operator without a lease is refused for the lease (the message has no "role").
    let e = expect_err(
        srv.session().arm(as_user(pb::Empty {}, &t["oscar"])).await,
        Code::PermissionDenied,
        &["control lease"],
    );
    assert!(!e.message().contains("role"), "{}", e.message());
    let design = |apply| pb::DesignRequest {
        alpha1: 2.6,
        tau: None,
        apply,
        structure: 0,
        model_toml: None,
    };
    let d = srv
        .controller()
        .design_gains(as_user(design(false), olga))
        .await
        .expect("an observer may design")
        .into_inner();
    assert!(!d.applied && d.stable);
    expect_err(
        srv.controller()
            .design_gains(as_user(design(true), olga))
            .await,
        Code::PermissionDenied,
        &["needs the role operator; your role is observer"],
    );
    // An operator gets past the role to the lease check.
    expect_err(
        srv.controller()
            .design_gains(as_user(design(true), &t["oscar"]))
            .await,
        Code::PermissionDenied,
        &["control lease"],
    );
    srv.stop().await;
}

async fn whoami(srv: &Srv, token: Option<&str>) -> pb::Identity {
    let r = match token {
        Some(t) => as_user(pb::Empty {}, t),
        None => tonic::Request::new(pb::Empty {}),
    };
    srv.session()
        .who_am_i(r)
        .await
        .expect("WhoAmI")
        .into_inner()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn whoami_and_the_lease_holder_are_the_authenticated_name() {
    let _serial = shared().await;
    let dir = TempDir::new("whoami");
    let (srv, t) = users_server(&dir).await;
    for (user, role) in [
        ("olga", pb::Role::Observer),
        ("oscar", pb::Role::Operator),
        ("ada", pb::Role::Admin),
    ] {
        let id = whoami(&srv, Some(&t[user])).await;
        assert_eq!(id.name, user);
        assert_eq!(id.role, role as i32);
        assert_eq!(id.credential, "token");
        assert!(id.peer.starts_with("127.0.0.1:"), "{}", id.peer);
        // The table the server checks, for every method: what the console disables.
        assert_eq!(id.methods.len(), PROTO_METHODS.len() + 2);
        for m in PROTO_METHODS {
            let e = id
                .methods
                .iter()
                .find(|x| x.method == m.path)
                .expect("listed");
            assert_eq!(e.role, spec(m).pb() as i32, "{}", m.path);
        }
    }
    // The lease holder is the user, whatever name the client gives.
    let lease = srv
        .session()
        .acquire_control(as_user(
            pb::AcquireControlRequest {
                client_name: "definitely-ada".into(),
                takeover: false,
            },
            &t["oscar"],
        ))
        .await
        .expect("acquire")
        .into_inner();
    let st = srv
        .session()
        .get_status(as_user(pb::Empty {}, &t["olga"]))
        .await
        .expect("status")
        .into_inner();
    assert_eq!(st.lease_holder, "oscar");
    // A lease serves only the user who acquired it: ada (an admin) with oscar's lease id.
    let mut r = as_user(pb::Empty {}, &t["ada"]);
    r.metadata_mut()
        .insert("tworotor-lease", lease.lease_id.parse().expect("ascii"));
    expect_err(
        srv.session().arm(r).await,
        Code::PermissionDenied,
        &["the control lease belongs to user 'oscar', not to 'ada'"],
    );
    srv.stop().await;

    // The single --token-file token is one admin named "admin".
    let mut o = opts(10.0);
    o.token = Some("desk-token".into());
    let srv = Srv::start(o).await;
    let id = whoami(&srv, Some("desk-token")).await;
    assert_eq!(
        (id.name.as_str(), id.role),
        ("admin", pb::Role::Admin as i32)
    );
    srv.stop().await;

    // Without authentication (loopback, a rig on a desk): everyone is an unnamed admin, and
    // the lease holder is the client's own name.
    let srv = Srv::start(opts(10.0)).await;
    let id = whoami(&srv, None).await;
    assert_eq!(id.name, "");
    assert_eq!(id.role, pb::Role::Admin as i32);
    assert_eq!(id.credential, "none");
    let (_lease, _hb) = acquire(&srv, "desk").await;
    assert_eq!(status(&srv).await.lease_holder, "desk");
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn failed_authentications_are_slowed_per_address_and_a_valid_caller_is_not() {
    let _serial = shared().await;
    let dir = TempDir::new("throttle");
    let (srv, t) = users_server(&dir).await;
    let bad = || async {
        let t0 = Instant::now();
        let r = srv
            .session()
            .get_status(as_user(pb::Empty {}, "tr1_guess"))
            .await;
        (r, t0.elapsed())
    };
    // The burst: answered at once.
    for _ in 0..tworotor_server::throttle::BURST as usize {
        let (r, dt) = bad().await;
        expect_err(r, Code::Unauthenticated, &["invalid bearer token"]);
        assert!(dt < Duration::from_millis(400), "within the burst: {dt:?}");
    }
    // Past it, each failure's answer waits its turn, about 500 ms after the one before.
    let (r, dt) = bad().await;
    expect_err(r, Code::Unauthenticated, &[]);
    let (r, dt2) = bad().await;
    expect_err(r, Code::Unauthenticated, &[]);
    assert!(
        dt + dt2 >= Duration::from_millis(400),
        "two failures past the burst took {dt:?} and {dt2:?}"
    );
    // A valid caller at the same address is answered at once meanwhile.
    let t0 = Instant::now();
    srv.session()
        .get_status(as_user(pb::Empty {}, &t["olga"]))
        .await
        .expect("a valid token passes");
    assert!(
        t0.elapsed() < Duration::from_millis(400),
        "{:?}",
        t0.elapsed()
    );
    // A burst of concurrent guesses fills the queue; the rest are refused unchecked.
    let guesses = (0..16).map(|_| {
        let mut s = srv.session();
        async move {
            s.get_status(as_user(pb::Empty {}, "tr1_guess"))
                .await
                .map(|_| ())
        }
    });
    let out = within(
        Duration::from_secs(15),
        "guesses",
        futures_join_all(guesses.collect()),
    )
    .await;
    let unchecked = out
        .iter()
        .filter(|r| matches!(r, Err(s) if s.code() == Code::ResourceExhausted))
        .count();
    assert!(unchecked > 0, "{out:?}");
    for r in &out {
        let c = r.as_ref().expect_err("all fail").code();
        assert!(
            matches!(c, Code::Unauthenticated | Code::ResourceExhausted),
            "{c:?}"
        );
    }
    srv.stop().await;
}

/// Runs the futures concurrently and collects their outputs in order.
async fn futures_join_all<F: std::future::Future + Send + 'static>(fs: Vec<F>) -> Vec<F::Output>
where
    F::Output: Send + 'static,
{
    let handles: Vec<_> = fs.into_iter().map(tokio::spawn).collect();
    let mut out = Vec::with_capacity(handles.len());
    for h in handles {
        out.push(h.await.expect("task"));
    }
    out
}
