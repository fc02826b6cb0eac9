//! The control loop keeps the rig's operating point and PWM range through controller changes.

use crate::support::*;
use std::time::Duration;
use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains};
use tworotor_core::plant::RigParams;
use tworotor_core::sensors::SensorParams;
use tworotor_rig::SimRig;
use tworotor_server::control_loop::{self, Cmd, LoopConfig};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_controller_change_keeps_the_rigs_limits() {
    let _shared = shared().await;
    let params = RigParams {
        u_nom: 42.0,
        ..Default::default()
    };
    let rig = SimRig::new(params, SensorParams::default(), TS, 7).expect("sim rig");
    let cfg = LoopConfig {
        ts: TS,
        time_scale: 10.0,
        envelope_deg: 60.0,
        slew_pwm_per_s: tworotor_server::SLEW,
        max_overruns: 5,
        max_stall_periods: 25,
    };
    let h = control_loop::spawn(cfg, Box::new(rig), LawConfig::default(), None).expect("spawn");
    // A gains request built from the core's default config, as a handler does before the
    // loop's first published status: its limits say u_nom = 50.
    let mut c = ControllerConfig::default();
    assert_eq!(c.limits.u_nom, 50.0);
    c.gains = Gains {
        kp: 0.4,
        ki: 0.1,
        kd: 0.2,
    };
    let (tx, rx) = tokio::sync::oneshot::channel();
    h.cmd.send(Cmd::SetController(c, tx)).expect("send");
    let applied = within(Duration::from_secs(2), "reply", rx)
        .await
        .expect("reply")
        .expect("applied");
    assert_eq!(applied.gains.kp, 0.4);
    assert_eq!(applied.limits.u_nom, 42.0, "{applied:?}");
    let (tx, rx) = tokio::sync::oneshot::channel();
    h.cmd.send(Cmd::Shutdown(Some(tx))).expect("send");
    let _ = within(Duration::from_secs(2), "shutdown", rx).await;
}
