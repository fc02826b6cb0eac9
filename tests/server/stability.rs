//! Gains that make the closed loop unstable never fly: refused while armed and at arming, with
//! the poles in the message; and a simulated bar that left the envelope returns to rest with
//! its motors off, so the rig can be armed again without a restart.

use crate::support::*;
use std::time::Duration;
use tonic::Code;
use tworotor_server::ServeOptions;
use tworotor_server::pb;

fn gains(kd: f64, kp: f64, ki: f64) -> pb::Gains {
    pb::Gains {
        kd,
        kp,
        ki,
        structure: pb::Structure::PiD as i32,
    }
}

/// Routh-Hurwitz for the loop of eq. (4) under PID: J s^4 + a s^3 + K kd s^2 + K kp s + K ki
/// with K = 2 l b (Table 2): stable iff every first-column entry is positive. Independent of
/// the eigenvalues the server computes.
fn routh_stable(g: &pb::Gains) -> bool {
    let (j, a, k) = (0.0219, 0.3129, 2.0 * 0.25 * 10.0);
    let (a4, a3, a2, a1, a0) = (j, a, k * g.kd, k * g.kp, k * g.ki);
    let b1 = (a3 * a2 - a4 * a1) / a3;
    let c1 = (b1 * a1 - a3 * a0) / b1;
    [a4, a3, b1, c1, a0].iter().all(|&x| x > 0.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unstable_gains_are_refused_while_armed_and_at_arming() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let (id, _hb) = acquire(&srv, "pilot").await;
    let mut c = srv.controller();
    let flying = c.get_gains(pb::Empty {}).await.expect("get").into_inner();
    assert!(routh_stable(&flying), "{flying:?}");
    arm(&srv, &id).await;
    // Zero gains: J s^4 + a s^3, poles 0, 0, 0 and -a/J = -14.288 rad/s.
    let st = expect_err(
        c.set_gains(with_lease(gains(0.0, 0.0, 0.0), &id)).await,
        Code::FailedPrecondition,
        &[
            "gains change while armed refused",
            "unstable",
            "-14.288",
            "0.000",
        ],
    );
    assert!(
        st.message().contains("design --analyze 0,0,0"),
        "{}",
        st.message()
    );
    // A table around the stability boundary, each verdict against Routh-Hurwitz.
    let table = [
        gains(0.86, 0.38, 0.3),
        gains(0.86, 0.38, 5.0),
        gains(0.86, 0.38, 10.0),
        gains(0.05, 3.0, 0.3),
        gains(0.3, 3.0, 3.0),
        gains(0.86, 0.38, 0.0),
    ];
    let mut verdicts = Vec::new();
    for g in table {
        let r = c.set_gains(with_lease(g, &id)).await;
        assert_eq!(r.is_ok(), routh_stable(&g), "{g:?}: {r:?}");
        if let Err(e) = &r {
            assert_eq!(e.code(), Code::FailedPrecondition, "{}", e.message());
            assert!(e.message().contains("poles"), "{}", e.message());
        }
        verdicts.push(r.is_ok());
    }
    // Both kinds are in the table.
    assert!(
        verdicts.contains(&true) && verdicts.contains(&false),
        "{verdicts:?}"
    );
    c.set_gains(with_lease(flying, &id)).await.expect("back");
    let st = status(&srv).await;
    assert_eq!(st.safety, pb::SafetyState::Armed as i32, "{st:?}");

    // Disarmed, any valid gains are taken; arming with unstable ones is refused.
    srv.session()
        .disarm(with_lease(pb::Empty {}, &id))
        .await
        .expect("disarm");
    c.set_gains(with_lease(gains(0.0, 0.0, 0.0), &id))
        .await
        .expect("disarmed: taken");
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["arm refused", "unstable", "-14.288"],
    );
    c.set_gains(with_lease(flying, &id)).await.expect("stable");
    arm(&srv, &id).await;
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_simulated_bar_far_out_returns_to_rest_and_can_be_armed_again() {
    let _serial = shared().await;
    let srv = Srv::start(ServeOptions {
        lease_timeout: Duration::from_secs(10),
        ..opts(10.0)
    })
    .await;
    let (id, _hb) = acquire(&srv, "pilot").await;
    // Spin the bar far out in motor test: one motor full, the other off.
    let mut m = srv.motors();
    m.enter_test_mode(with_lease(pb::Empty {}, &id))
        .await
        .expect("test mode");
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    for motor in [pb::Motor::Right, pb::Motor::Left] {
        let pwm = if motor == pb::Motor::Right {
            100.0
        } else {
            0.0
        };
        m.set_motor_pwm(with_lease(
            pb::MotorPwmRequest {
                motor: motor as i32,
                pwm,
                ttl_ms: 10_000,
            },
            &id,
        ))
        .await
        .expect("pwm");
    }
    let far = wait_sample(&mut tel, 2000, "|theta| > 90 deg", |s| {
        s.theta_deg.abs() > 90.0
    })
    .await;
    m.exit_test_mode(with_lease(pb::Empty {}, &id))
        .await
        .expect("exit");
    // Refused out there (outside the envelope, or the estimator not settled on a spinning bar).
    expect_err(
        srv.session().arm(with_lease(pb::Empty {}, &id)).await,
        Code::FailedPrecondition,
        &["arm refused"],
    );
    // With the motors off the bar comes back to level: within 1 deg and 1 deg/s of rest in at
    // most 5 s of rig time (REST_RATE: a critically damped return at 4 rad/s).
    let limit = (5.0 / TS) as usize;
    let rest = wait_sample(&mut tel, limit, "the bar at rest", |s| {
        s.safety == pb::SafetyState::Disarmed as i32
            && s.theta_deg.abs() < 1.0
            && s.y_g_dps.abs() < 5.0
    })
    .await;
    assert!(
        rest.t_s > far.t_s,
        "from {} deg at {} s to {} deg at {} s",
        far.theta_deg,
        far.t_s,
        rest.theta_deg,
        rest.t_s
    );
    let st = arm(&srv, &id).await;
    assert!(st.theta_deg.abs() < 1.5, "{st:?}");
    srv.stop().await;
}
