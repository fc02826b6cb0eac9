//! Every RPC of the control service, its success path and its documented errors: the lease,
//! arming, the e-stop, setpoints, sequences, filter, gains, motors and telemetry.

use crate::support::*;
use std::time::{Duration, Instant};
use tonic::{Code, Request};
use tworotor_server::pb;

const D2: Duration = Duration::from_secs(2);

fn acq(name: &str, takeover: bool) -> pb::AcquireControlRequest {
    pb::AcquireControlRequest {
        client_name: name.into(),
        takeover,
    }
}

fn sp(deg: f64, ttl_ms: u32) -> pb::SetpointRequest {
    pb::SetpointRequest {
        theta_ref_deg: deg,
        ttl_ms,
    }
}

fn step(deg: f64, hold: f64) -> pb::SequenceStep {
    pb::SequenceStep {
        theta_ref_deg: deg,
        hold_s: hold,
    }
}

fn seq(steps: Vec<pb::SequenceStep>, rate: f64) -> pb::SequenceRequest {
    pb::SequenceRequest {
        paper: false,
        steps,
        progress_rate_hz: rate,
    }
}

fn unit<T>(r: Result<T, tonic::Status>) -> Result<(), tonic::Status> {
    r.map(|_| ())
}

fn req<T>(msg: T, lease: Option<&str>) -> Request<T> {
    match lease {
        Some(l) => with_lease(msg, l),
        None => Request::new(msg),
    }
}

const ARMED: i32 = pb::SafetyState::Armed as i32;
const DISARMED: i32 = pb::SafetyState::Disarmed as i32;
const ESTOP: i32 = pb::SafetyState::Estop as i32;
const MOTOR_TEST: i32 = pb::SafetyState::MotorTest as i32;

// ---------------------------------------------------------------------------------------------
// Session

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_acquire_takeover_arm_release() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let st = status(&srv).await;
    assert_eq!(st.lease_holder, "");
    assert_eq!(st.safety, DISARMED);
    assert_eq!(st.rig, "sim");
    assert!((st.loop_period_s - TS).abs() < 1e-12);
    assert_eq!(st.envelope_deg, 30.0);

    let (a_id, a_hb) = acquire(&srv, "alice").await;
    assert_eq!(status(&srv).await.lease_holder, "alice");

    // Another client, without takeover: refused, naming the holder.
    let ch_b = srv.new_channel().await;
    let mut sb = SessionClient::new(ch_b.clone());
    let e = expect_err(
        sb.acquire_control(acq("bob", false)).await,
        Code::FailedPrecondition,
        &[
            "another client holds the control lease ('alice')",
            "takeover = true",
        ],
    );
    assert!(!e.message().contains("set takeover"), "{e:?}");
    // The holder also comes as a structured trailer, for clients to word their own hint.
    let holder = e
        .metadata()
        .get_bin("tworotor-lease-holder-bin")
        .map(|v| v.to_bytes().expect("bytes"));
    assert_eq!(holder.as_deref(), Some(&b"alice"[..]), "{e:?}");
    assert_eq!(status(&srv).await.lease_holder, "alice");

    // Arm; arming twice is a wrong-state error.
    let armed = arm(&srv, &a_id).await;
    assert_eq!(armed.safety, ARMED);
    assert_eq!(armed.lease_holder, "alice");
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &a_id)).await,
        Code::FailedPrecondition,
        &["arm refused", "Armed"],
    );

    // Takeover: bob gets a new lease; alice's calls and heartbeats are ABORTED.
    let b = sb
        .acquire_control(acq("bob", true))
        .await
        .expect("takeover")
        .into_inner();
    assert_ne!(b.lease_id, a_id);
    assert_eq!(b.lease_timeout_ms, 300);
    // The server says how often to heartbeat: a quarter of the lease timeout.
    assert_eq!(b.heartbeat_interval_ms, 75);
    let b_hb = Heartbeat::spawn(ch_b.clone(), b.lease_id.clone(), Duration::from_millis(40));
    assert_eq!(status(&srv).await.lease_holder, "bob");
    expect_err(
        srv.session().disarm(with_lease(pb::Empty {}, &a_id)).await,
        Code::Aborted,
        &["taken over by 'bob'"],
    );
    let a_end = a_hb.join().await;
    let e = a_end
        .error
        .expect("alice's heartbeat stream ends with an error");
    assert_eq!(e.code(), Code::Aborted, "{e:?}");
    assert!(e.message().contains("bob"), "{e:?}");
    assert!(!a_end.replies.is_empty());

    // Bob is in charge now.
    let st = sb
        .disarm(with_lease(pb::Empty {}, &b.lease_id))
        .await
        .expect("disarm")
        .into_inner();
    assert_eq!(st.safety, DISARMED);

    // ReleaseControl with a wrong id is refused; with the right one it disarms first.
    expect_err(
        sb.release_control(pb::ReleaseControlRequest {
            lease_id: a_id.clone(),
        })
        .await,
        Code::PermissionDenied,
        &["lease_id"],
    );
    arm(&srv, &b.lease_id).await;
    sb.release_control(pb::ReleaseControlRequest {
        lease_id: b.lease_id.clone(),
    })
    .await
    .expect("release");
    let st = status(&srv).await;
    assert_eq!(st.safety, DISARMED, "released: disarmed first");
    assert_eq!(st.lease_holder, "");
    expect_err(
        sb.arm(with_lease(pb::Empty {}, &b.lease_id)).await,
        Code::Aborted,
        &["released"],
    );
    let b_end = b_hb.join().await;
    assert_eq!(
        b_end.error.as_ref().map(|e| e.code()),
        Some(Code::Aborted),
        "{b_end:?}"
    );
    assert!(!b_end.replies.is_empty(), "{b_end:?}");
    for r in &b_end.replies {
        assert!(r.valid);
        assert!(r.remaining_ms > 0 && r.remaining_ms <= 300, "{r:?}");
    }

    // The lease is free: a new client gets it without takeover.
    let c = srv
        .session()
        .acquire_control(acq("carol", false))
        .await
        .expect("free lease")
        .into_inner();
    assert_eq!(status(&srv).await.lease_holder, "carol");
    assert_ne!(c.lease_id, b.lease_id);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lease_expiry_aborts_old_holder() {
    let _serial = shared().await;
    let mut o = opts(10.0);
    o.lease_timeout = Duration::from_millis(150);
    let srv = Srv::start(o).await;
    let lease = srv
        .session()
        .acquire_control(acq("dave", false))
        .await
        .expect("acquire")
        .into_inner();
    assert_eq!(lease.lease_timeout_ms, 150);
    assert_eq!(lease.heartbeat_interval_ms, 37, "150 ms / 4, whole ms");
    // No heartbeat at all: the lease dies after 150 ms.
    tokio::time::sleep(Duration::from_millis(250)).await;
    let st = status(&srv).await;
    assert_eq!(st.lease_holder, "", "expired lease is not reported as held");
    expect_err(
        srv.session()
            .arm(with_lease(pb::Empty {}, &lease.lease_id))
            .await,
        Code::Aborted,
        &["expired"],
    );
    // A heartbeat can not revive it.
    let hb = Heartbeat::spawn(
        srv.ch.clone(),
        lease.lease_id.clone(),
        Duration::from_millis(20),
    );
    let end = hb.join().await;
    assert_eq!(
        end.error.as_ref().map(|e| e.code()),
        Some(Code::Aborted),
        "{end:?}"
    );
    assert!(end.replies.is_empty(), "{end:?}");
    // Someone else may take it without takeover; the old one stays ABORTED.
    let (id2, _hb2) = acquire(&srv, "erin").await;
    expect_err(
        srv.session()
            .arm(with_lease(pb::Empty {}, &lease.lease_id))
            .await,
        Code::Aborted,
        &["expired"],
    );
    arm(&srv, &id2).await;
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lease_loss_while_armed_goes_safe() {
    let _serial = shared().await;
    let mut o = opts(10.0);
    o.lease_timeout = Duration::from_millis(200);
    let srv = Srv::start(o).await;
    let (id, hb) = acquire(&srv, "frank").await;
    arm(&srv, &id).await;
    srv.attitude()
        .set_setpoint(with_lease(sp(5.0, 0), &id))
        .await
        .expect("setpoint");
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let s = next(&mut tel, D2).await;
    assert_eq!(s.safety, ARMED);
    assert!(s.u_r > 1.0 && s.u_l > 1.0, "armed motors run: {s:?}");

    let t_stop = Instant::now();
    let end = hb.stop().await;
    assert!(end.error.is_none(), "{end:?}");
    let st = wait_status(&srv, D2, "disarmed", |s| s.safety == DISARMED).await;
    let el = t_stop.elapsed();
    // The last heartbeat was at most 40 ms before the stop; the loop checks every 2.4 ms.
    assert!(
        el >= Duration::from_millis(130),
        "disarmed too early: {el:?}"
    );
    assert!(
        el <= Duration::from_millis(450),
        "disarmed too late: {el:?}"
    );
    assert!(st.latched_cause.contains("lease"), "{st:?}");
    assert!(!st.estop_latched);
    assert_eq!(st.lease_holder, "");

    // Telemetry: from the first disarmed sample on, both motors at the safe PWM (0).
    let mut armed_before = 0;
    let mut first = None;
    for _ in 0..2000 {
        let s = next(&mut tel, D2).await;
        if s.safety == ARMED {
            armed_before += 1;
            assert!(s.u_r > 1.0 && s.u_l > 1.0);
            continue;
        }
        first = Some(s);
        break;
    }
    let first = first.expect("a disarmed sample");
    assert!(armed_before > 10, "{armed_before}");
    assert_eq!(first.safety, DISARMED);
    assert_eq!(
        (first.u_r, first.u_l, first.u),
        (0.0, 0.0, 0.0),
        "{first:?}"
    );
    for _ in 0..5 {
        let s = next(&mut tel, D2).await;
        assert_eq!((s.u_r, s.u_l, s.safety), (0.0, 0.0, DISARMED), "{s:?}");
        assert!(s.seq > first.seq);
    }
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &id)).await,
        Code::Aborted,
        &["expired"],
    );
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Emergency stop

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_latches_goes_safe_and_only_holder_clears() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "gina").await;
    arm(&srv, &id).await;
    srv.attitude()
        .set_setpoint(with_lease(sp(5.0, 0), &id))
        .await
        .expect("setpoint");
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let s = next(&mut tel, D2).await;
    assert!(s.safety == ARMED && s.u_r > 1.0, "{s:?}");

    // An observer without the lease may stop the rig.
    let mut observer = SessionClient::new(srv.new_channel().await);
    observer
        .emergency_stop(pb::EmergencyStopRequest {
            reason: "red button 42".into(),
        })
        .await
        .expect("anyone may e-stop");
    let st = wait_status(&srv, D2, "estop", |s| s.estop_latched).await;
    assert_eq!(st.safety, ESTOP);
    assert_eq!(st.latched_cause, "emergency stop: red button 42", "{st:?}");
    assert_eq!((st.later_estops, st.last_estop_reason.as_str()), (0, ""));
    // Later stops do not replace the latched cause: they are counted, the newest one named.
    for (k, why) in ["second button", "third button"].into_iter().enumerate() {
        let st = SessionClient::new(srv.new_channel().await)
            .emergency_stop(pb::EmergencyStopRequest { reason: why.into() })
            .await
            .expect("a later e-stop")
            .into_inner();
        assert_eq!(st.latched_cause, "emergency stop: red button 42", "{st:?}");
        assert_eq!(st.later_estops, k as u32 + 1, "{st:?}");
        assert_eq!(st.last_estop_reason, why, "{st:?}");
    }

    // Telemetry: the first sample that is not ARMED is ESTOP with the motors off.
    let mut first = None;
    for _ in 0..3000 {
        let s = next(&mut tel, D2).await;
        if s.safety != ARMED {
            first = Some(s);
            break;
        }
        assert!(s.u_r > 1.0 && s.u_l > 1.0);
    }
    let first = first.expect("an e-stop sample");
    assert_eq!(first.safety, ESTOP);
    assert_eq!((first.u_r, first.u_l), (0.0, 0.0), "{first:?}");
    for _ in 0..3 {
        let s = next(&mut tel, D2).await;
        assert_eq!((s.safety, s.u_r, s.u_l), (ESTOP, 0.0, 0.0), "{s:?}");
    }

    // While latched: no arm, no motor test, no setpoint.
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["emergency stop"],
    );
    expect_err(
        srv.motors()
            .enter_test_mode(with_lease(pb::Empty {}, &id))
            .await,
        Code::FailedPrecondition,
        &["emergency stop"],
    );
    expect_err(
        srv.attitude()
            .set_setpoint(with_lease(sp(0.0, 0), &id))
            .await,
        Code::FailedPrecondition,
        &["setpoint refused"],
    );
    // Only the lease holder clears it.
    expect_err(
        observer.clear_emergency_stop(pb::Empty {}).await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    expect_err(
        observer
            .clear_emergency_stop(with_lease(pb::Empty {}, "00000000deadbeef00000077"))
            .await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    assert!(status(&srv).await.estop_latched);
    let st = srv
        .session()
        .clear_emergency_stop(with_lease(pb::Empty {}, &id))
        .await
        .expect("clear")
        .into_inner();
    assert_eq!(st.safety, DISARMED);
    assert!(!st.estop_latched);
    assert_eq!(
        (
            st.latched_cause.as_str(),
            st.later_estops,
            st.last_estop_reason.as_str()
        ),
        ("", 0, ""),
        "clearing the stop clears what it latched: {st:?}"
    );
    expect_err(
        srv.session()
            .clear_emergency_stop(with_lease(pb::Empty {}, &id))
            .await,
        Code::FailedPrecondition,
        &["no emergency stop"],
    );
    let st = arm(&srv, &id).await;
    assert_eq!(st.latched_cause, "");

    // An e-stop while disarmed latches too, with a default reason.
    srv.session()
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");
    observer
        .emergency_stop(pb::EmergencyStopRequest { reason: "".into() })
        .await
        .expect("estop");
    let st = wait_status(&srv, D2, "estop", |s| s.estop_latched).await;
    assert_eq!(st.safety, ESTOP);
    assert!(st.latched_cause.contains("requested by a client"), "{st:?}");
    srv.stop().await;
}

/// The Status answered by EmergencyStop describes the rig after the stop.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_reply_reports_the_latched_stop() {
    let _serial = shared().await;
    let srv = Srv::start(opts(1.0)).await;
    let st = srv
        .session()
        .emergency_stop(pb::EmergencyStopRequest {
            reason: "reply check".into(),
        })
        .await
        .expect("estop")
        .into_inner();
    assert!(st.estop_latched, "reply: {st:?}");
    assert_eq!(st.safety, ESTOP, "reply: {st:?}");
    assert!(st.latched_cause.contains("reply check"), "reply: {st:?}");
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Attitude

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn setpoint_envelope_and_ttl() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "hank").await;
    let mut att = srv.attitude();
    expect_err(
        att.set_setpoint(with_lease(sp(5.0, 0), &id)).await,
        Code::FailedPrecondition,
        &["setpoint refused", "Disarmed"],
    );
    arm(&srv, &id).await;
    for v in [30.5, -30.01, 45.0, 1e9] {
        expect_err(
            att.set_setpoint(with_lease(sp(v, 0), &id)).await,
            Code::InvalidArgument,
            &["theta_ref_deg", "envelope", "30"],
        );
    }
    expect_err(
        att.set_setpoint(with_lease(sp(5.0, 3_600_001), &id)).await,
        Code::InvalidArgument,
        &["ttl_ms"],
    );
    // The edge of the envelope is allowed.
    att.set_setpoint(with_lease(sp(-30.0, 0), &id))
        .await
        .expect("edge");
    att.set_setpoint(with_lease(sp(2.0, 0), &id))
        .await
        .expect("2 deg");

    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    wait_sample(&mut tel, 50, "theta_ref 2", |s| s.theta_ref_deg == 2.0).await;
    att.set_setpoint(with_lease(sp(10.0, 400), &id))
        .await
        .expect("ttl setpoint");
    let t0 = Instant::now();
    let mut saw_ten = None;
    let mut back = None;
    while t0.elapsed() < Duration::from_secs(3) {
        let s = next(&mut tel, D2).await;
        if s.theta_ref_deg == 10.0 && saw_ten.is_none() {
            saw_ten = Some(t0.elapsed());
        }
        if saw_ten.is_some() && s.theta_ref_deg == 0.0 {
            back = Some((t0.elapsed(), s));
            break;
        }
        if saw_ten.is_some() {
            assert_eq!(s.theta_ref_deg, 10.0, "{s:?}");
        }
    }
    let ten = saw_ten.expect("the setpoint took effect");
    assert!(ten < Duration::from_millis(200), "{ten:?}");
    let (t_back, s_back) = back.expect("the setpoint returned to 0");
    assert!(
        t_back >= Duration::from_millis(330) && t_back <= Duration::from_millis(900),
        "TTL 400 ms ran out after {t_back:?}"
    );
    for _ in 0..20 {
        let s = next(&mut tel, D2).await;
        assert_eq!(s.theta_ref_deg, 0.0, "{s:?}");
        assert!(s.seq > s_back.seq);
    }
    assert_eq!(status(&srv).await.theta_ref_deg, 0.0);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn custom_envelope_applies_to_setpoints_and_sequences() {
    let _serial = shared().await;
    let mut o = opts(10.0);
    o.envelope_deg = 20.0;
    let srv = Srv::start(o).await;
    assert_eq!(status(&srv).await.envelope_deg, 20.0);
    let (id, _hb) = acquire(&srv, "ivy").await;
    arm(&srv, &id).await;
    let mut att = srv.attitude();
    expect_err(
        att.set_setpoint(with_lease(sp(25.0, 0), &id)).await,
        Code::InvalidArgument,
        &["theta_ref_deg", "envelope", "20"],
    );
    att.set_setpoint(with_lease(sp(20.0, 0), &id))
        .await
        .expect("edge");
    expect_err(
        unit(
            att.run_sequence(with_lease(
                seq(vec![step(5.0, 1.0), step(-21.0, 1.0)], 0.0),
                &id,
            ))
            .await,
        ),
        Code::InvalidArgument,
        &["steps[1].theta_ref_deg", "envelope", "20"],
    );
    assert!(!status(&srv).await.sequence_running);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sequence_progress_matches_core_simulation() {
    let _serial = shared().await;
    use tworotor_core::scenario::Scenario;
    use tworotor_core::sim::{SimConfig, scenario_metrics, simulate};

    let srv = Srv::start(opts(20.0)).await;
    let (id, _hb) = acquire(&srv, "jack").await;
    let mut att = srv.attitude();
    expect_err(
        unit(
            att.run_sequence(with_lease(seq(vec![step(10.0, 4.0)], 0.0), &id))
                .await,
        ),
        Code::FailedPrecondition,
        &["sequence refused", "Disarmed"],
    );
    arm(&srv, &id).await;
    // Let the loop hold 0 deg for ~1 s of rig time, like the simulation before its step.
    tokio::time::sleep(Duration::from_millis(60)).await;
    let mut stream = att
        .run_sequence(with_lease(
            seq(vec![step(10.0, 4.0), step(0.0, 4.0)], 0.0),
            &id,
        ))
        .await
        .expect("sequence")
        .into_inner();
    let mut msgs = Vec::new();
    let t0 = Instant::now();
    loop {
        let m = next(&mut stream, D2).await;
        if msgs.is_empty() {
            assert!(status(&srv).await.sequence_running);
        }
        let done = m.done;
        msgs.push(m);
        if done {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(6), "sequence too slow");
    }
    // The stream ends after done.
    let after = within(D2, "end of sequence stream", stream.message()).await;
    assert!(matches!(after, Ok(None)), "{after:?}");

    let plain: Vec<_> = msgs.iter().filter(|m| m.summary.is_none()).collect();
    let summaries: Vec<_> = msgs.iter().filter_map(|m| m.summary).collect();
    assert_eq!(summaries.len(), 2, "a summary per step: {summaries:?}");
    let n0 = plain.iter().filter(|m| m.step == 0).count();
    let n1 = plain.iter().filter(|m| m.step == 1).count();
    let per_step = 4.0 / TS;
    assert!((n0 as f64 - per_step).abs() <= 2.0, "step 0: {n0} samples");
    assert!((n1 as f64 - per_step).abs() <= 2.0, "step 1: {n1} samples");
    for w in plain.windows(2) {
        assert!(w[1].step >= w[0].step);
        assert!(
            (w[1].t_s - w[0].t_s - TS).abs() < 1e-6,
            "one message per loop sample: {} -> {}",
            w[0].t_s,
            w[1].t_s
        );
    }
    for m in &plain {
        let want = if m.step == 0 { 10.0 } else { 0.0 };
        assert_eq!(m.theta_ref_deg, want, "{m:?}");
        assert_eq!(m.tracking_error_deg, m.theta_ref_deg - m.theta_deg);
        assert!(!m.done);
    }
    let last = msgs.last().expect("messages");
    assert!(last.done);
    assert_eq!(last.step, 1);
    let s0 = summaries[0];
    let s1 = summaries[1];
    assert_eq!((s0.step, s1.step), (0, 1));
    assert!(s0.from_deg.abs() < 1.0, "{s0:?}");
    assert_eq!(s0.to_deg, 10.0);
    assert_eq!((s1.from_deg, s1.to_deg), (10.0, 0.0));
    assert!(s0.iae > 0.0 && s1.iae > 0.0);

    // The core's simulation of the same step (defaults: complementary filter, paper gains,
    // noise on). The noise realization alone moves the overshoot by several points (seeds 1..8
    // give about 35..43 %), and the server's run has its own realization and starts wherever
    // the bar is, so it must fall inside the simulated spread plus 3 points.
    let mut sims = Vec::new();
    for seed in 1..=8 {
        let cfg = SimConfig {
            scenario: Scenario::Step {
                amplitude: 10.0,
                t_step: 1.0,
            },
            duration: Some(5.0),
            seed,
            ..Default::default()
        };
        let samples = simulate(&cfg).expect("simulate");
        sims.push(scenario_metrics(&cfg.scenario, &samples)[0].overshoot_pct);
    }
    let lo = sims.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = sims.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = sims.iter().sum::<f64>() / sims.len() as f64;
    assert!(lo > 1.0, "the simulated step overshoots: {sims:?}");
    let os = s0.overshoot_pct;
    assert!(
        os > lo - 3.0 && os < hi + 3.0 && (os - mean).abs() < 7.0,
        "server overshoot {os:.1} %, core simulation {sims:?} (seed 1: {:.1} %)",
        sims[0]
    );
    let st = status(&srv).await;
    assert!(!st.sequence_running);
    assert_eq!(st.theta_ref_deg, 0.0);
    // The rig is free for setpoints again.
    att.set_setpoint(with_lease(sp(1.0, 0), &id))
        .await
        .expect("setpoint after the sequence");
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_sequence_ends_the_stream_and_holds_the_reference() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "kim").await;
    let mut att = srv.attitude();
    // Argument errors are checked before the state.
    expect_err(
        unit(att.run_sequence(with_lease(seq(vec![], 0.0), &id)).await),
        Code::InvalidArgument,
        &["steps"],
    );
    expect_err(
        unit(
            att.run_sequence(with_lease(seq(vec![step(1.0, 0.0)], 0.0), &id))
                .await,
        ),
        Code::InvalidArgument,
        &["steps[0].hold_s"],
    );
    expect_err(
        unit(
            att.run_sequence(with_lease(seq(vec![step(1.0, 1.0)], -1.0), &id))
                .await,
        ),
        Code::InvalidArgument,
        &["progress_rate_hz"],
    );
    arm(&srv, &id).await;
    let mut stream = att
        .run_sequence(with_lease(seq(vec![step(5.0, 100.0)], 0.0), &id))
        .await
        .expect("sequence")
        .into_inner();
    for _ in 0..10 {
        let m = next(&mut stream, D2).await;
        assert_eq!((m.step, m.theta_ref_deg, m.done), (0, 5.0, false));
    }
    assert!(status(&srv).await.sequence_running);
    expect_err(
        att.set_setpoint(with_lease(sp(1.0, 0), &id)).await,
        Code::FailedPrecondition,
        &["sequence is running"],
    );
    expect_err(
        unit(
            att.run_sequence(with_lease(seq(vec![step(1.0, 1.0)], 0.0), &id))
                .await,
        ),
        Code::FailedPrecondition,
        &["another sequence"],
    );
    expect_err(
        att.cancel_sequence(pb::Empty {}).await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    att.cancel_sequence(with_lease(pb::Empty {}, &id))
        .await
        .expect("cancel");
    let end = cut_status(&mut stream).await;
    assert_eq!(end.code(), Code::Cancelled, "{end:?}");
    assert!(
        end.message().contains("cancelled by its client 'kim'"),
        "{end:?}"
    );
    let st = status(&srv).await;
    assert!(!st.sequence_running);
    assert_eq!(st.safety, ARMED);
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    for _ in 0..5 {
        assert_eq!(next(&mut tel, D2).await.theta_ref_deg, 5.0, "held");
    }

    // The paper's sequence, as the server serves it to clients (which keep no copy of it):
    // Fig. 13's 0, -15, 0, 15, 0 deg for 10 s each, and open to observers.
    let paper = pb::attitude_client::AttitudeClient::new(srv.new_channel().await)
        .get_paper_steps(pb::Empty {})
        .await
        .expect("paper steps")
        .into_inner()
        .steps;
    let listed: Vec<(f64, f64)> = paper.iter().map(|s| (s.theta_ref_deg, s.hold_s)).collect();
    assert_eq!(
        listed,
        [
            (0.0, 10.0),
            (-15.0, 10.0),
            (0.0, 10.0),
            (15.0, 10.0),
            (0.0, 10.0)
        ]
    );
    // It ignores `steps`; a disarm (here from another connection with the same lease) ends it
    // ABORTED, naming who disarmed.
    let mut stream = att
        .run_sequence(with_lease(
            pb::SequenceRequest {
                paper: true,
                steps: vec![],
                progress_rate_hz: 0.0,
            },
            &id,
        ))
        .await
        .expect("paper sequence")
        .into_inner();
    let m = next(&mut stream, D2).await;
    assert_eq!(m.theta_ref_deg, 0.0, "paper sequence starts at 0 deg");
    pb::session_client::SessionClient::new(srv.new_channel().await)
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");
    let end = cut_status(&mut stream).await;
    assert_eq!(end.code(), Code::Aborted, "{end:?}");
    assert!(
        end.message().contains("disarmed by client 'kim'"),
        "{end:?}"
    );
    assert!(!status(&srv).await.sequence_running);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sequence_cut_by_another_clients_estop_ends_aborted_naming_it() {
    let _serial = shared().await;
    let srv = Srv::start(opts(5.0)).await;
    let (id, _hb) = acquire(&srv, "ada").await;
    arm(&srv, &id).await;
    let mut stream = srv
        .attitude()
        .run_sequence(with_lease(seq(vec![step(5.0, 100.0)], 0.0), &id))
        .await
        .expect("sequence")
        .into_inner();
    assert!(!next(&mut stream, D2).await.done);
    // Another client, on its own connection and without the lease.
    let mut other = pb::session_client::SessionClient::new(srv.new_channel().await);
    other
        .emergency_stop(pb::EmergencyStopRequest {
            reason: "operator on the bench".into(),
        })
        .await
        .expect("e-stop");
    let st = cut_status(&mut stream).await;
    assert_eq!(st.code(), Code::Aborted, "{st:?}");
    assert!(
        st.message()
            .contains("emergency stop: operator on the bench"),
        "{st:?}"
    );
    assert!(!status(&srv).await.sequence_running);
    srv.stop().await;
}

/// The status a cut sequence stream ends with (it must not end as `done` nor without one).
async fn cut_status(stream: &mut tonic::Streaming<pb::SequenceProgress>) -> tonic::Status {
    let end = within(D2 * 5, "the sequence's last word", async {
        loop {
            match stream.message().await {
                Ok(Some(m)) => assert!(!m.done, "a cut sequence must not end as done"),
                other => return other,
            }
        }
    })
    .await;
    end.expect_err("a cut sequence ends with an error status")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sequence_cut_by_a_takeover_ends_aborted_naming_the_new_holder() {
    let _serial = shared().await;
    let srv = Srv::start(opts(5.0)).await;
    let (id, _hb) = acquire(&srv, "ada").await;
    arm(&srv, &id).await;
    let mut stream = srv
        .attitude()
        .run_sequence(with_lease(seq(vec![step(5.0, 100.0)], 0.0), &id))
        .await
        .expect("sequence")
        .into_inner();
    assert!(!next(&mut stream, D2).await.done);
    srv.session()
        .acquire_control(pb::AcquireControlRequest {
            client_name: "bob".into(),
            takeover: true,
        })
        .await
        .expect("takeover");
    let st = cut_status(&mut stream).await;
    assert_eq!(st.code(), Code::Aborted, "{st:?}");
    assert!(
        st.message()
            .contains("the control lease was taken over by 'bob' from 'ada'"),
        "{st:?}"
    );
    let s = status(&srv).await;
    assert!(!s.sequence_running);
    assert_eq!(
        s.safety, ARMED,
        "a takeover leaves the rig armed for the new holder"
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sequence_cut_by_a_server_shutdown_ends_unavailable_naming_it() {
    let _serial = shared().await;
    let srv = Srv::start(opts(5.0)).await;
    let (id, _hb) = acquire(&srv, "ada").await;
    arm(&srv, &id).await;
    let mut stream = srv
        .attitude()
        .run_sequence(with_lease(seq(vec![step(5.0, 100.0)], 0.0), &id))
        .await
        .expect("sequence")
        .into_inner();
    assert!(!next(&mut stream, D2).await.done);
    let reader = tokio::spawn(async move { cut_status(&mut stream).await });
    srv.stop().await;
    let st = within(D2, "the reader", reader).await.expect("reader");
    assert_eq!(st.code(), Code::Unavailable, "{st:?}");
    assert!(
        st.message().contains("the server is shutting down"),
        "{st:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// Estimator

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estimator_get_and_set_filter() {
    let _serial = shared().await;
    let srv = Srv::start(opts(5.0)).await;
    let mut est = srv.estimator();
    let f = est
        .get_filter(pb::Empty {})
        .await
        .expect("get")
        .into_inner();
    assert_eq!(f.kind, pb::FilterKind::Complementary as i32);
    assert_eq!(f.a_c, Some(5.3));
    assert_eq!(f.q, Some(50_000.0));
    assert_eq!(f.r_a, Some(3.42));
    assert_eq!(f.r_g, Some(1.22));
    assert!((f.q_bias.expect("q_bias") - 0.0122).abs() < 1e-12);

    let (id, _hb) = acquire(&srv, "leo").await;
    let kf = pb::FilterConfig {
        kind: pb::FilterKind::Kalman as i32,
        q: Some(20_000.0),
        ..Default::default()
    };
    expect_err(
        est.set_filter(kf).await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    let r = est
        .set_filter(with_lease(kf, &id))
        .await
        .expect("set")
        .into_inner();
    assert_eq!(r.kind, pb::FilterKind::Kalman as i32);
    assert_eq!(r.q, Some(20_000.0));
    assert_eq!(r.a_c, Some(5.3), "unset fields keep their defaults");
    // The new filter must settle before arming.
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["settled"],
    );
    let g = est
        .get_filter(pb::Empty {})
        .await
        .expect("get")
        .into_inner();
    assert_eq!(g, r);
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    assert_eq!(
        next(&mut tel, D2).await.filter,
        pb::FilterKind::Kalman as i32
    );
    arm(&srv, &id).await;
    // Switching while armed stays armed.
    let r = est
        .set_filter(with_lease(
            pb::FilterConfig {
                kind: pb::FilterKind::BiasKalman as i32,
                q_bias: Some(0.05),
                ..Default::default()
            },
            &id,
        ))
        .await
        .expect("bkf")
        .into_inner();
    assert_eq!(r.kind, pb::FilterKind::BiasKalman as i32);
    assert_eq!(r.q_bias, Some(0.05));
    assert_eq!(status(&srv).await.safety, ARMED);
    for (cfg, field) in [
        (
            pb::FilterConfig {
                kind: 0,
                ..Default::default()
            },
            "kind",
        ),
        (
            pb::FilterConfig {
                kind: 9,
                ..Default::default()
            },
            "kind",
        ),
        (
            pb::FilterConfig {
                kind: pb::FilterKind::Complementary as i32,
                a_c: Some(0.0),
                ..Default::default()
            },
            "a_c",
        ),
        (
            pb::FilterConfig {
                kind: pb::FilterKind::Kalman as i32,
                r_a: Some(-1.0),
                ..Default::default()
            },
            "r_a",
        ),
        (
            pb::FilterConfig {
                kind: pb::FilterKind::IndirectKalman as i32,
                r_g: Some(0.0),
                ..Default::default()
            },
            "r_g",
        ),
        (
            pb::FilterConfig {
                kind: pb::FilterKind::BiasKalman as i32,
                q_bias: Some(-1.0),
                ..Default::default()
            },
            "q_bias",
        ),
    ] {
        expect_err(
            est.set_filter(with_lease(cfg, &id)).await,
            Code::InvalidArgument,
            &[field],
        );
    }
    let g = est
        .get_filter(pb::Empty {})
        .await
        .expect("get")
        .into_inner();
    assert_eq!(
        g.kind,
        pb::FilterKind::BiasKalman as i32,
        "refused calls change nothing"
    );
    assert_eq!(g.q_bias, Some(0.05));
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Controller

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn controller_gains_and_design() {
    let _serial = shared().await;
    use tworotor_core::cra::{Mode, design};
    use tworotor_core::plant::RigParams;

    let srv = Srv::start(opts(10.0)).await;
    let mut c = srv.controller();
    let g = c.get_gains(pb::Empty {}).await.expect("get").into_inner();
    assert_eq!((g.kd, g.kp, g.ki), (0.86, 0.38, 0.3));
    assert_eq!(g.structure, pb::Structure::PiD as i32);

    let (id, _hb) = acquire(&srv, "mia").await;
    let want = pb::Gains {
        kd: 1.0,
        kp: 0.5,
        ki: 0.2,
        structure: pb::Structure::IPd as i32,
    };
    expect_err(
        c.set_gains(want).await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    arm(&srv, &id).await;
    let r = c
        .set_gains(with_lease(want, &id))
        .await
        .expect("set")
        .into_inner();
    assert_eq!(r, want);
    assert_eq!(
        c.get_gains(pb::Empty {}).await.expect("get").into_inner(),
        want
    );
    assert_eq!(status(&srv).await.safety, ARMED, "bumpless: still armed");
    for (g, field) in [
        (
            pb::Gains {
                structure: 0,
                ..want
            },
            "structure",
        ),
        (
            pb::Gains {
                structure: 7,
                ..want
            },
            "structure",
        ),
        (pb::Gains { kp: -1.0, ..want }, "kp"),
        (pb::Gains { ki: 2e6, ..want }, "ki"),
        (pb::Gains { kd: -0.1, ..want }, "kd"),
    ] {
        expect_err(
            c.set_gains(with_lease(g, &id)).await,
            Code::InvalidArgument,
            &[field],
        );
    }
    // A huge value is printed in its shortest round-trip form, not as 301 digits.
    let st = expect_err(
        c.set_gains(with_lease(pb::Gains { kp: 1e300, ..want }, &id))
            .await,
        Code::InvalidArgument,
        &["kp = 1e300 is out of range"],
    );
    assert!(st.message().len() < 80, "{}", st.message());
    assert_eq!(
        c.get_gains(pb::Empty {}).await.expect("get").into_inner(),
        want
    );

    // Design without applying: no lease needed, nothing changes.
    let d = design(&RigParams::default(), 2.5, Mode::Ratios).expect("core design");
    let r = c
        .design_gains(pb::DesignRequest {
            alpha1: 2.5,
            tau: None,
            apply: false,
            structure: 0,
            model_toml: None,
        })
        .await
        .expect("design")
        .into_inner();
    let rg = r.gains.expect("gains");
    assert!((rg.kd - d.analysis.gains.kd).abs() < 1e-12, "{rg:?}");
    assert!((rg.kp - d.analysis.gains.kp).abs() < 1e-12, "{rg:?}");
    assert!((rg.ki - d.analysis.gains.ki).abs() < 1e-12, "{rg:?}");
    assert_eq!(rg.structure, pb::Structure::PiD as i32);
    assert!(!r.applied);
    assert_eq!(r.stable, d.analysis.stable);
    assert_eq!(r.alphas, d.analysis.alphas);
    assert!((r.tau - d.analysis.tau).abs() < 1e-12);
    assert_eq!(r.poles_re.len(), d.analysis.poles.len());
    assert_eq!(r.poles_im.len(), d.analysis.poles.len());
    assert_eq!(
        c.get_gains(pb::Empty {}).await.expect("get").into_inner(),
        want
    );

    // Applying needs the lease.
    let apply = pb::DesignRequest {
        alpha1: 2.5,
        tau: None,
        apply: true,
        structure: pb::Structure::PiD as i32,
        model_toml: None,
    };
    expect_err(
        c.design_gains(apply.clone()).await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    let r = c
        .design_gains(with_lease(apply, &id))
        .await
        .expect("apply")
        .into_inner();
    assert!(r.applied);
    let now = c.get_gains(pb::Empty {}).await.expect("get").into_inner();
    assert_eq!(Some(now), r.gains);
    assert_eq!(now.structure, pb::Structure::PiD as i32);
    assert!((now.kp - d.analysis.gains.kp).abs() < 1e-12);

    // Imposed tau.
    let d2 = design(&RigParams::default(), 2.5, Mode::Tau(1.5)).expect("core tau design");
    let r = c
        .design_gains(pb::DesignRequest {
            alpha1: 2.5,
            tau: Some(1.5),
            apply: false,
            structure: 0,
            model_toml: None,
        })
        .await
        .expect("tau design")
        .into_inner();
    let rg = r.gains.expect("gains");
    assert!((rg.ki - d2.analysis.gains.ki).abs() < 1e-12);
    assert!((r.tau - d2.analysis.tau).abs() < 1e-9);
    assert!(
        (rg.ki - d.analysis.gains.ki).abs() > 1e-9,
        "tau changes the design"
    );

    for (dr, field) in [
        (
            pb::DesignRequest {
                alpha1: 1.0,
                ..Default::default()
            },
            "alpha1",
        ),
        (
            pb::DesignRequest {
                alpha1: 2.5,
                tau: Some(-1.0),
                ..Default::default()
            },
            "tau",
        ),
        (
            pb::DesignRequest {
                alpha1: 2.5,
                structure: 9,
                ..Default::default()
            },
            "structure",
        ),
    ] {
        expect_err(c.design_gains(dr).await, Code::InvalidArgument, &[field]);
    }
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Motors

fn pwm(motor: pb::Motor, pwm: f64, ttl_ms: u32) -> pb::MotorPwmRequest {
    pb::MotorPwmRequest {
        motor: motor as i32,
        pwm,
        ttl_ms,
    }
}

fn thrust(motor: pb::Motor, base: f64, step: f64, dur: f64) -> pb::ThrustTestRequest {
    pb::ThrustTestRequest {
        motor: motor as i32,
        base_pwm: base,
        step_pwm: step,
        duration_s: dur,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motors_test_mode_pwm_and_thrust_test() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let mut m = srv.motors();
    let ms = m
        .get_motor_state(pb::Empty {})
        .await
        .expect("state")
        .into_inner();
    assert_eq!(ms.safety, DISARMED);
    assert_eq!(ms.motors.len(), 2);
    assert_eq!(ms.motors[0].motor, pb::Motor::Right as i32);
    assert_eq!(ms.motors[1].motor, pb::Motor::Left as i32);
    assert_eq!(
        (ms.motors[0].pwm_command, ms.motors[1].pwm_command),
        (0.0, 0.0)
    );
    assert_eq!(ms.slew_rate_pwm_per_s, 100.0);

    let (id, _hb) = acquire(&srv, "ned").await;
    expect_err(
        m.enter_test_mode(pb::Empty {}).await,
        Code::PermissionDenied,
        &["tworotor-lease"],
    );
    expect_err(
        m.set_motor_pwm(with_lease(pwm(pb::Motor::Right, 20.0, 1000), &id))
            .await,
        Code::FailedPrecondition,
        &["MotorTest"],
    );
    expect_err(
        unit(
            m.run_thrust_test(with_lease(thrust(pb::Motor::Right, 30.0, 10.0, 1.0), &id))
                .await,
        ),
        Code::FailedPrecondition,
        &["MotorTest"],
    );
    expect_err(
        m.exit_test_mode(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["not in motor test"],
    );
    // No motor test while armed.
    arm(&srv, &id).await;
    expect_err(
        m.enter_test_mode(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["motor test refused", "Armed"],
    );
    srv.session()
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");

    let ms = m
        .enter_test_mode(with_lease(pb::Empty {}, &id))
        .await
        .expect("enter")
        .into_inner();
    assert_eq!(ms.safety, MOTOR_TEST);
    assert_eq!(
        (ms.motors[0].pwm_command, ms.motors[1].pwm_command),
        (0.0, 0.0)
    );
    assert_eq!(status(&srv).await.safety, MOTOR_TEST);
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["MotorTest"],
    );

    for (r, parts) in [
        (pwm(pb::Motor::Unspecified, 20.0, 1000), vec!["motor"]),
        (pwm(pb::Motor::Right, 150.0, 1000), vec!["pwm", "[0, 100]"]),
        (pwm(pb::Motor::Left, -1.0, 1000), vec!["pwm", "[0, 100]"]),
        (pwm(pb::Motor::Right, 20.0, 0), vec!["ttl_ms"]),
        (pwm(pb::Motor::Right, 20.0, 10_001), vec!["ttl_ms"]),
    ] {
        expect_err(
            m.set_motor_pwm(with_lease(r, &id)).await,
            Code::InvalidArgument,
            &parts,
        );
    }

    // Direct PWM follows at 100 PWM per rig second (2.43 per sample).
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let s = next(&mut tel, D2).await;
    assert_eq!((s.safety, s.u_r, s.u_l), (MOTOR_TEST, 0.0, 0.0));
    let ms = m
        .set_motor_pwm(with_lease(pwm(pb::Motor::Right, 20.0, 5000), &id))
        .await
        .expect("pwm")
        .into_inner();
    assert_eq!(
        (ms.motors[0].pwm_target, ms.motors[1].pwm_target),
        (20.0, 0.0)
    );
    let mut prev = 0.0;
    let mut steps = 0;
    loop {
        let s = next(&mut tel, D2).await;
        let d = s.u_r - prev;
        assert!(
            (-1e-9..=100.0 * TS + 1e-9).contains(&d),
            "slew: {prev} -> {}",
            s.u_r
        );
        assert_eq!(s.u_l, 0.0);
        if d > 0.0 {
            steps += 1;
        }
        prev = s.u_r;
        if s.u_r == 20.0 {
            break;
        }
        assert!(steps < 100, "never reached 20");
    }
    assert!(
        (8..=10).contains(&steps),
        "20 PWM in {steps} slew-limited samples"
    );

    // The TTL (wall clock) brings the target back to the safe PWM.
    let t0 = Instant::now();
    m.set_motor_pwm(with_lease(pwm(pb::Motor::Left, 10.0, 200), &id))
        .await
        .expect("pwm left");
    let mut left_back = None;
    while t0.elapsed() < Duration::from_secs(2) {
        let ms = m
            .get_motor_state(pb::Empty {})
            .await
            .expect("state")
            .into_inner();
        if ms.motors[1].pwm_target == 0.0 {
            left_back = Some(t0.elapsed());
            break;
        }
        assert_eq!(ms.motors[1].pwm_target, 10.0);
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let lb = left_back.expect("left target returned to 0");
    assert!(lb >= Duration::from_millis(170), "{lb:?}");
    drop(tel);

    // Thrust test: 1 s at base, then the step for duration_s.
    for (r, field) in [
        (thrust(pb::Motor::Unspecified, 30.0, 10.0, 1.0), "motor"),
        (thrust(pb::Motor::Right, 101.0, 0.0, 1.0), "base_pwm"),
        (
            thrust(pb::Motor::Right, 95.0, 10.0, 1.0),
            "base_pwm + step_pwm",
        ),
        (thrust(pb::Motor::Right, 30.0, 10.0, 0.0), "duration_s"),
        (thrust(pb::Motor::Right, 30.0, 10.0, 61.0), "duration_s"),
    ] {
        expect_err(
            unit(m.run_thrust_test(with_lease(r, &id)).await),
            Code::InvalidArgument,
            &[field],
        );
    }
    let mut st = m
        .run_thrust_test(with_lease(thrust(pb::Motor::Left, 30.0, 10.0, 1.0), &id))
        .await
        .expect("thrust")
        .into_inner();
    let mut samples = Vec::new();
    let t0 = Instant::now();
    while let Some(s) = within(D2, "thrust sample", st.message())
        .await
        .expect("thrust stream")
    {
        if samples.len() == 3 {
            expect_err(
                m.set_motor_pwm(with_lease(pwm(pb::Motor::Right, 5.0, 100), &id))
                    .await,
                Code::FailedPrecondition,
                &["thrust test is running"],
            );
        }
        samples.push(s);
        assert!(t0.elapsed() < Duration::from_secs(5));
    }
    let n = samples.len() as f64;
    assert!((n - 2.0 / TS).abs() <= 3.0, "{n} samples for 2 s");
    for w in samples.windows(2) {
        assert!((w[1].t_s - w[0].t_s - TS).abs() < 1e-6);
    }
    let t_first = samples[0].t_s;
    for s in &samples {
        let rel = s.t_s - t_first;
        assert_eq!(s.pwm_r, 30.0, "{s:?}");
        if rel < 1.0 - 2.0 * TS {
            assert_eq!(s.pwm_l, 30.0, "{s:?}");
        } else if rel > 1.0 + 2.0 * TS {
            assert_eq!(s.pwm_l, 40.0, "{s:?}");
        }
        assert!(s.theta_deg.is_finite() && s.y_g_dps.is_finite());
    }
    let ms = m
        .get_motor_state(pb::Empty {})
        .await
        .expect("state")
        .into_inner();
    assert_eq!(ms.safety, MOTOR_TEST);
    assert_eq!(
        (ms.motors[0].pwm_command, ms.motors[1].pwm_command),
        (0.0, 0.0)
    );

    let ms = m
        .exit_test_mode(with_lease(pb::Empty {}, &id))
        .await
        .expect("exit")
        .into_inner();
    assert_eq!(ms.safety, DISARMED);
    expect_err(
        m.exit_test_mode(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["not in motor test"],
    );
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Telemetry

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_every_sample_and_decimated() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let mut prev: Option<pb::TelemetrySample> = None;
    for _ in 0..100 {
        let s = next(&mut tel, D2).await;
        assert_eq!(s.safety, DISARMED);
        assert_eq!(s.filter, pb::FilterKind::Complementary as i32);
        assert_eq!((s.u_r, s.u_l, s.dropped), (0.0, 0.0, 0));
        assert!(s.theta_deg.is_finite() && s.theta_hat_deg.is_finite());
        if let Some(p) = &prev {
            assert_eq!(s.seq, p.seq + 1);
            assert!((s.t_s - p.t_s - TS).abs() < 1e-9);
        }
        prev = Some(s);
    }
    drop(tel);
    // Decimated: rate_hz per wall-clock second.
    let mut tel = subscribe(srv.new_channel().await, 10.0).await;
    let every = (srv.wall_rate() / 10.0).round() as u64;
    let first = next(&mut tel, D2).await;
    let t0 = Instant::now();
    let mut last = first;
    for _ in 0..5 {
        let s = next(&mut tel, D2).await;
        assert_eq!(s.seq - last.seq, every, "{} -> {}", last.seq, s.seq);
        last = s;
    }
    let el = t0.elapsed();
    assert!(
        el >= Duration::from_millis(350) && el <= Duration::from_millis(900),
        "5 messages at 10 Hz took {el:?}"
    );
    drop(tel);
    // Above the loop rate: every sample.
    let mut tel = subscribe(srv.new_channel().await, 1e6).await;
    let a = next(&mut tel, D2).await;
    let b = next(&mut tel, D2).await;
    assert_eq!(b.seq, a.seq + 1);
    for r in [-1.0, -1e-9] {
        expect_err(
            unit(
                srv.telemetry()
                    .subscribe(pb::SubscribeRequest {
                        rate_hz: r,
                        max_lag_ms: None,
                    })
                    .await,
            ),
            Code::InvalidArgument,
            &["rate_hz"],
        );
    }
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Authority

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lease_calls_are_denied_without_or_with_a_wrong_lease() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "olga").await;
    let bogus = "00000000deadbeef00000099";
    let ch = srv.new_channel().await;
    let mut s = SessionClient::new(ch.clone());
    let mut a = AttitudeClient::new(ch.clone());
    let mut e = EstimatorClient::new(ch.clone());
    let mut c = ControllerClient::new(ch.clone());
    let mut m = MotorsClient::new(ch.clone());
    for lease in [None, Some(bogus)] {
        let pd = Code::PermissionDenied;
        let h = &["tworotor-lease"];
        expect_err(s.arm(req(pb::Empty {}, lease)).await, pd, h);
        expect_err(s.disarm(req(pb::Empty {}, lease)).await, pd, h);
        expect_err(
            s.clear_emergency_stop(req(pb::Empty {}, lease)).await,
            pd,
            h,
        );
        expect_err(a.set_setpoint(req(sp(1.0, 0), lease)).await, pd, h);
        expect_err(
            unit(
                a.run_sequence(req(seq(vec![step(1.0, 1.0)], 0.0), lease))
                    .await,
            ),
            pd,
            h,
        );
        expect_err(a.cancel_sequence(req(pb::Empty {}, lease)).await, pd, h);
        expect_err(
            e.set_filter(req(
                pb::FilterConfig {
                    kind: pb::FilterKind::Kalman as i32,
                    ..Default::default()
                },
                lease,
            ))
            .await,
            pd,
            h,
        );
        expect_err(
            c.set_gains(req(
                pb::Gains {
                    kd: 1.0,
                    kp: 1.0,
                    ki: 1.0,
                    structure: pb::Structure::IPd as i32,
                },
                lease,
            ))
            .await,
            pd,
            h,
        );
        expect_err(
            c.design_gains(req(
                pb::DesignRequest {
                    alpha1: 2.5,
                    tau: None,
                    apply: true,
                    structure: 0,
                    model_toml: None,
                },
                lease,
            ))
            .await,
            pd,
            h,
        );
        expect_err(m.enter_test_mode(req(pb::Empty {}, lease)).await, pd, h);
        expect_err(m.exit_test_mode(req(pb::Empty {}, lease)).await, pd, h);
        expect_err(
            m.set_motor_pwm(req(pwm(pb::Motor::Right, 1.0, 100), lease))
                .await,
            pd,
            h,
        );
        expect_err(
            unit(
                m.run_thrust_test(req(thrust(pb::Motor::Right, 10.0, 1.0, 1.0), lease))
                    .await,
            ),
            pd,
            h,
        );
    }
    // Nothing changed.
    let st = status(&srv).await;
    assert_eq!(st.safety, DISARMED);
    assert_eq!(st.lease_holder, "olga");
    let g = c.get_gains(pb::Empty {}).await.expect("gains").into_inner();
    assert_eq!((g.kd, g.kp, g.ki), (0.86, 0.38, 0.3));
    let f = e
        .get_filter(pb::Empty {})
        .await
        .expect("filter")
        .into_inner();
    assert_eq!(f.kind, pb::FilterKind::Complementary as i32);
    // Observers may read.
    assert_eq!(
        m.get_motor_state(pb::Empty {})
            .await
            .expect("motors")
            .into_inner()
            .safety,
        DISARMED
    );
    let d = c
        .design_gains(pb::DesignRequest {
            alpha1: 2.5,
            tau: None,
            apply: false,
            structure: 0,
            model_toml: None,
        })
        .await
        .expect("design without lease")
        .into_inner();
    assert!(!d.applied);
    let mut tel = subscribe(ch.clone(), 0.0).await;
    next(&mut tel, D2).await;
    // The holder's calls still work.
    arm(&srv, &id).await;
    srv.stop().await;
}

// ---------------------------------------------------------------------------------------------
// Non-finite numbers

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_and_inf_are_invalid_in_every_float_field() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "pia").await;
    let ia = Code::InvalidArgument;
    let mut a = srv.attitude();
    let mut e = srv.estimator();
    let mut c = srv.controller();
    let mut m = srv.motors();
    let mut t = srv.telemetry();
    let fc = |kind: pb::FilterKind| pb::FilterConfig {
        kind: kind as i32,
        ..Default::default()
    };
    let g0 = pb::Gains {
        kd: 0.86,
        kp: 0.38,
        ki: 0.3,
        structure: pb::Structure::PiD as i32,
    };
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        // Attitude
        expect_err(
            a.set_setpoint(with_lease(sp(v, 0), &id)).await,
            ia,
            &["theta_ref_deg"],
        );
        expect_err(
            unit(
                a.run_sequence(with_lease(seq(vec![step(v, 1.0)], 0.0), &id))
                    .await,
            ),
            ia,
            &["steps[0].theta_ref_deg"],
        );
        expect_err(
            unit(
                a.run_sequence(with_lease(
                    seq(vec![step(1.0, 1.0), step(2.0, v)], 0.0),
                    &id,
                ))
                .await,
            ),
            ia,
            &["steps[1].hold_s"],
        );
        expect_err(
            unit(
                a.run_sequence(with_lease(seq(vec![step(1.0, 1.0)], v), &id))
                    .await,
            ),
            ia,
            &["progress_rate_hz"],
        );
        // Estimator, each field with a kind that uses it
        let cases = [
            (
                pb::FilterConfig {
                    a_c: Some(v),
                    ..fc(pb::FilterKind::Complementary)
                },
                "a_c",
            ),
            (
                pb::FilterConfig {
                    q: Some(v),
                    ..fc(pb::FilterKind::Kalman)
                },
                "q",
            ),
            (
                pb::FilterConfig {
                    r_a: Some(v),
                    ..fc(pb::FilterKind::Kalman)
                },
                "r_a",
            ),
            (
                pb::FilterConfig {
                    r_g: Some(v),
                    ..fc(pb::FilterKind::IndirectKalman)
                },
                "r_g",
            ),
            (
                pb::FilterConfig {
                    q_bias: Some(v),
                    ..fc(pb::FilterKind::BiasKalman)
                },
                "q_bias",
            ),
        ];
        for (f, field) in cases {
            expect_err(e.set_filter(with_lease(f, &id)).await, ia, &[field]);
        }
        // Controller
        expect_err(
            c.set_gains(with_lease(pb::Gains { kd: v, ..g0 }, &id))
                .await,
            ia,
            &["kd"],
        );
        expect_err(
            c.set_gains(with_lease(pb::Gains { kp: v, ..g0 }, &id))
                .await,
            ia,
            &["kp"],
        );
        expect_err(
            c.set_gains(with_lease(pb::Gains { ki: v, ..g0 }, &id))
                .await,
            ia,
            &["ki"],
        );
        for apply in [false, true] {
            expect_err(
                c.design_gains(with_lease(
                    pb::DesignRequest {
                        alpha1: v,
                        tau: None,
                        apply,
                        structure: 0,
                        model_toml: None,
                    },
                    &id,
                ))
                .await,
                ia,
                &["alpha1"],
            );
            expect_err(
                c.design_gains(with_lease(
                    pb::DesignRequest {
                        alpha1: 2.5,
                        tau: Some(v),
                        apply,
                        structure: 0,
                        model_toml: None,
                    },
                    &id,
                ))
                .await,
                ia,
                &["tau"],
            );
        }
        // Motors
        expect_err(
            m.set_motor_pwm(with_lease(pwm(pb::Motor::Right, v, 100), &id))
                .await,
            ia,
            &["pwm"],
        );
        expect_err(
            unit(
                m.run_thrust_test(with_lease(thrust(pb::Motor::Right, v, 1.0, 1.0), &id))
                    .await,
            ),
            ia,
            &["base_pwm"],
        );
        expect_err(
            unit(
                m.run_thrust_test(with_lease(thrust(pb::Motor::Right, 10.0, v, 1.0), &id))
                    .await,
            ),
            ia,
            &["step_pwm"],
        );
        expect_err(
            unit(
                m.run_thrust_test(with_lease(thrust(pb::Motor::Right, 10.0, 1.0, v), &id))
                    .await,
            ),
            ia,
            &["duration_s"],
        );
        // Telemetry
        expect_err(
            unit(
                t.subscribe(pb::SubscribeRequest {
                    rate_hz: v,
                    max_lag_ms: None,
                })
                .await,
            ),
            ia,
            &["rate_hz"],
        );
    }
    // Also while armed, and with the rig in motor test.
    arm(&srv, &id).await;
    for v in [f64::NAN, f64::INFINITY] {
        expect_err(
            a.set_setpoint(with_lease(sp(v, 500), &id)).await,
            ia,
            &["theta_ref_deg"],
        );
    }
    let st = status(&srv).await;
    assert_eq!(st.safety, ARMED);
    assert!(
        st.theta_ref_deg.is_finite() && st.theta_ref_deg.abs() < 5.0,
        "{st:?}"
    );
    srv.session()
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");
    m.enter_test_mode(with_lease(pb::Empty {}, &id))
        .await
        .expect("test mode");
    for v in [f64::NAN, f64::NEG_INFINITY] {
        expect_err(
            m.set_motor_pwm(with_lease(pwm(pb::Motor::Left, v, 100), &id))
                .await,
            ia,
            &["pwm"],
        );
    }
    let ms = m
        .get_motor_state(pb::Empty {})
        .await
        .expect("state")
        .into_inner();
    assert_eq!(
        (ms.motors[0].pwm_target, ms.motors[1].pwm_target),
        (0.0, 0.0)
    );
    m.exit_test_mode(with_lease(pb::Empty {}, &id))
        .await
        .expect("exit");

    // Nothing was changed and the server still works.
    let f = e
        .get_filter(pb::Empty {})
        .await
        .expect("filter")
        .into_inner();
    assert_eq!(f.kind, pb::FilterKind::Complementary as i32);
    assert_eq!(
        (f.a_c, f.q, f.r_a, f.r_g),
        (Some(5.3), Some(50_000.0), Some(3.42), Some(1.22))
    );
    assert_eq!(
        c.get_gains(pb::Empty {}).await.expect("gains").into_inner(),
        g0
    );
    let s1 = status(&srv).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let s2 = status(&srv).await;
    assert!(
        s2.seq > s1.seq + 20,
        "the loop runs: {} -> {}",
        s1.seq,
        s2.seq
    );
    assert!(s2.theta_deg.is_finite() && s2.theta_hat_deg.is_finite());
    arm(&srv, &id).await;
    a.set_setpoint(with_lease(sp(3.0, 0), &id))
        .await
        .expect("setpoint");
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let s = wait_sample(&mut tel, 50, "theta_ref 3", |s| s.theta_ref_deg == 3.0).await;
    assert!(s.u.is_finite() && s.u_r.is_finite() && s.u_l.is_finite());
    srv.stop().await;
}

/// A non-finite value in a filter parameter that the chosen kind does not use is still a
/// non-finite value in the request: it must be refused, not stored and echoed back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_in_filter_fields_the_kind_does_not_use_is_invalid() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "quinn").await;
    let mut e = srv.estimator();
    let fc = |kind: pb::FilterKind| pb::FilterConfig {
        kind: kind as i32,
        ..Default::default()
    };
    let mut accepted = Vec::new();
    for v in [f64::NAN, f64::INFINITY] {
        let cases = [
            (
                pb::FilterConfig {
                    q: Some(v),
                    ..fc(pb::FilterKind::Complementary)
                },
                "q",
            ),
            (
                pb::FilterConfig {
                    r_a: Some(v),
                    ..fc(pb::FilterKind::Complementary)
                },
                "r_a",
            ),
            (
                pb::FilterConfig {
                    r_g: Some(v),
                    ..fc(pb::FilterKind::Complementary)
                },
                "r_g",
            ),
            (
                pb::FilterConfig {
                    q_bias: Some(v),
                    ..fc(pb::FilterKind::Kalman)
                },
                "q_bias",
            ),
            (
                pb::FilterConfig {
                    a_c: Some(v),
                    ..fc(pb::FilterKind::BiasKalman)
                },
                "a_c",
            ),
        ];
        for (f, field) in cases {
            match e.set_filter(with_lease(f, &id)).await {
                Err(s) if s.code() == Code::InvalidArgument && s.message().contains(field) => {}
                other => accepted.push(format!("{field} = {v}: {other:?}")),
            }
        }
    }
    assert!(
        accepted.is_empty(),
        "accepted non-finite values:\n{}",
        accepted.join("\n")
    );
    srv.stop().await;
}
