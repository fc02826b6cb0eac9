//! Hostile load: several clients send about 1,000 bad requests per second in all (no lease, a
//! forged lease, NaN setpoints, invalid filters and gains, mixed with open status reads) while
//! the rig flies. Every request gets its proper error, and the control loop keeps
//! its period: no overrun, no missed periods, and its lateness stays near the idle baseline
//! measured in the same run. Bounded: 3 s of load.

use crate::support::*;
use std::time::{Duration, Instant};
use tonic::Code;
use tworotor_server::pb;

/// Loop lateness (us) and seq span over `d` of telemetry.
async fn lateness(srv: &Srv, d: Duration) -> (Vec<f64>, u64, u64) {
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let t_end = Instant::now() + d;
    let mut late = Vec::new();
    let mut first = None;
    let mut last = 0;
    let mut dropped = 0;
    while Instant::now() < t_end {
        let s = next(&mut tel, Duration::from_secs(2)).await;
        first.get_or_insert(s.seq);
        last = s.seq;
        dropped = s.dropped;
        late.push(s.loop_late_us);
    }
    late.sort_by(f64::total_cmp);
    (late, last - first.unwrap_or(last), dropped)
}

fn pct(v: &[f64], p: f64) -> f64 {
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_requests_do_not_disturb_the_loop() {
    let _serial = exclusive().await;
    let srv = Srv::start(opts(1.0)).await;
    let (lease, _hb) = acquire(&srv, "pilot").await;
    arm(&srv, &lease).await;
    let (idle, idle_span, _) = lateness(&srv, Duration::from_millis(1500)).await;

    let load = Duration::from_secs(3);
    let clients = 4;
    let per_client_hz = 250.0;
    let mut tasks = Vec::new();
    for c in 0..clients {
        let ch = srv.new_channel().await;
        tasks.push(tokio::spawn(async move {
            let mut session = pb::session_client::SessionClient::new(ch.clone());
            let mut att = pb::attitude_client::AttitudeClient::new(ch.clone());
            let mut est = pb::estimator_client::EstimatorClient::new(ch.clone());
            let mut ctl = pb::controller_client::ControllerClient::new(ch.clone());
            let mut iv = tokio::time::interval(Duration::from_secs_f64(1.0 / per_client_hz));
            let t_end = Instant::now() + load;
            let mut n = 0u64;
            let mut wrong = Vec::new();
            while Instant::now() < t_end {
                iv.tick().await;
                let k = (n + c) % 6;
                let (code, r) = match k {
                    // No lease at all.
                    0 => (
                        Code::PermissionDenied,
                        att.set_setpoint(pb::SetpointRequest {
                            theta_ref_deg: 5.0,
                            ttl_ms: 0,
                        })
                        .await
                        .map(|_| ()),
                    ),
                    // A forged lease.
                    1 => (
                        Code::PermissionDenied,
                        session
                            .disarm(with_lease(pb::Empty {}, "forged-lease"))
                            .await
                            .map(|_| ()),
                    ),
                    // NaN setpoint with a junk lease: the lease is checked first, so an
                    // unauthorized client learns nothing about validation.
                    2 => (
                        Code::PermissionDenied,
                        att.set_setpoint(with_lease(
                            pb::SetpointRequest {
                                theta_ref_deg: f64::NAN,
                                ttl_ms: 0,
                            },
                            "x",
                        ))
                        .await
                        .map(|_| ()),
                    ),
                    // An invalid filter.
                    3 => (
                        Code::PermissionDenied,
                        est.set_filter(with_lease(
                            pb::FilterConfig {
                                kind: pb::FilterKind::Complementary as i32,
                                a_c: Some(f64::INFINITY),
                                ..Default::default()
                            },
                            "x",
                        ))
                        .await
                        .map(|_| ()),
                    ),
                    // Negative and NaN gains.
                    4 => (
                        Code::PermissionDenied,
                        ctl.set_gains(with_lease(
                            pb::Gains {
                                kp: -1.0,
                                ki: f64::NAN,
                                kd: 1.0,
                                structure: 0,
                            },
                            "x",
                        ))
                        .await
                        .map(|_| ()),
                    ),
                    // Status is open to everyone: the only request that succeeds.
                    _ => (Code::Ok, session.get_status(pb::Empty {}).await.map(|_| ())),
                };
                let got = match r {
                    Ok(()) => Code::Ok,
                    Err(e) => e.code(),
                };
                if got != code {
                    wrong.push(format!("request kind {k}: expected {code:?}, got {got:?}"));
                }
                n += 1;
            }
            (n, wrong)
        }));
    }
    let (loaded, span, dropped) = lateness(&srv, load).await;
    let mut total = 0;
    for t in tasks {
        let (n, wrong) = t.await.expect("client task");
        assert!(wrong.is_empty(), "{:?}", &wrong[..wrong.len().min(5)]);
        total += n;
    }
    let rate = total as f64 / load.as_secs_f64();
    let st = status(&srv).await;
    eprintln!(
        "hostile load: {total} requests ({rate:.0}/s) from {clients} clients; loop lateness p50/p99 {:.0}/{:.0} us under load vs {:.0}/{:.0} us idle; {} periods in {:.1} s, {} telemetry drops, {} overruns",
        pct(&loaded, 0.5),
        pct(&loaded, 0.99),
        pct(&idle, 0.5),
        pct(&idle, 0.99),
        span,
        load.as_secs_f64(),
        dropped,
        st.overruns
    );
    assert!(
        rate > 700.0,
        "the clients only managed {rate:.0} requests/s"
    );
    // Still flying, on the same lease, with no overrun.
    assert_eq!(
        st.safety,
        pb::SafetyState::Armed as i32,
        "{}",
        st.latched_cause
    );
    assert_eq!(st.overruns, 0);
    // The loop kept its period: the periods counted match the wall time (the telemetry window
    // opens and closes within one period of the load), as they did idle.
    let expected = load.as_secs_f64() / TS;
    assert!(
        (span as f64) > expected * 0.9,
        "only {span} periods in {load:?} (expected ~{expected:.0})"
    );
    let idle_expected = 1.5 / TS;
    assert!((idle_span as f64) > idle_expected * 0.9);
    // Lateness: the median under load stays within 2 ms of the idle median (the loop thread is
    // real-time when allowed; on a shared machine without that, both medians move together).
    assert!(
        pct(&loaded, 0.5) < pct(&idle, 0.5) + 2000.0,
        "median lateness {:.0} us under load vs {:.0} us idle",
        pct(&loaded, 0.5),
        pct(&idle, 0.5)
    );
    srv.stop().await;
}
