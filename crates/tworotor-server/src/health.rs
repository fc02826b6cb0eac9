//! `grpc.health.v1` that tells the truth: a task feeds tonic-health's reporter from the loop's
//! published status, so a rig whose link is down, whose fault is latched, or whose loop has
//! stopped publishing reports NOT_SERVING for the services that drive it and for the overall
//! name (""); `Watch` streams each change. Telemetry keeps SERVING while the server runs (one can
//! watch a faulted rig).

use super::control_loop::{Shared, StatusSnap, wall_ns};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tonic_health::ServingStatus;
use tonic_health::server::HealthReporter;

/// The services that drive the rig, and the overall name: these follow the rig.
pub const RIG_SERVICES: [&str; 6] = [
    "",
    "tworotor.v1.Session",
    "tworotor.v1.Attitude",
    "tworotor.v1.Estimator",
    "tworotor.v1.Controller",
    "tworotor.v1.Motors",
];

/// Serving whenever the server runs.
pub const ALWAYS_SERVING: [&str; 1] = ["tworotor.v1.Telemetry"];

/// How often the status is looked at.
const POLL: Duration = Duration::from_millis(50);

/// Whether the rig is fit to serve: its link up and trusted, nothing latched, and the loop
/// publishing (its last sample younger than `stale_ns`).
pub fn rig_serving(s: &StatusSnap, now_ns: u64, stale_ns: u64) -> bool {
    let fresh = s.last.wall_ns != 0 && now_ns.saturating_sub(s.last.wall_ns) <= stale_ns;
    let link_up = s.link.as_ref().is_none_or(|l| l.connected);
    fresh && s.rig_healthy && link_up && !s.estop && s.latched_cause.is_empty()
}

/// Waits (at most 1 s) for the loop's first sample, sets every name's status, and spawns the
/// task that follows the loop until shutdown, when every name goes NOT_SERVING. `period` is the
/// loop's wall-clock period: the loop counts as stopped after 10 of them (and at least 1 s)
/// without a sample.
pub async fn start(
    reporter: HealthReporter,
    shared: Arc<Shared>,
    period: Duration,
    shutdown: watch::Receiver<bool>,
) {
    let stale_ns = (period * 10).max(Duration::from_secs(1)).as_nanos() as u64;
    let t0 = std::time::Instant::now();
    while shared.status().last.wall_ns == 0 && t0.elapsed() < Duration::from_secs(1) {
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    for name in ALWAYS_SERVING {
        reporter
            .set_service_status(name, ServingStatus::Serving)
            .await;
    }
    let now = rig_serving(&shared.status(), wall_ns(), stale_ns);
    set_rig(&reporter, now).await;
    tokio::spawn(follow(reporter, shared, stale_ns, now, shutdown));
}

async fn set_rig(reporter: &HealthReporter, serving: bool) {
    let st = if serving {
        ServingStatus::Serving
    } else {
        ServingStatus::NotServing
    };
    for name in RIG_SERVICES {
        reporter.set_service_status(name, st).await;
    }
}

async fn follow(
    reporter: HealthReporter,
    shared: Arc<Shared>,
    stale_ns: u64,
    mut last: bool,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(POLL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = shutdown.changed() => break,
        }
        let now = rig_serving(&shared.status(), wall_ns(), stale_ns);
        if now != last {
            last = now;
            set_rig(&reporter, now).await;
        }
    }
    for name in RIG_SERVICES.iter().chain(&ALWAYS_SERVING) {
        reporter
            .set_service_status(name, ServingStatus::NotServing)
            .await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rig_serves_only_when_healthy_unlatched_and_live() {
        let mut s = StatusSnap {
            rig_healthy: true,
            ..Default::default()
        };
        s.last.wall_ns = 1_000_000_000;
        let now = 1_100_000_000;
        let stale = 1_000_000_000;
        assert!(rig_serving(&s, now, stale));
        assert!(!rig_serving(&s, 2_000_000_001, stale), "the loop stopped");
        let mut down = s.clone();
        down.rig_healthy = false;
        assert!(!rig_serving(&down, now, stale));
        let mut latched = s.clone();
        latched.latched_cause = "serial link down: disconnected (while Disarmed)".into();
        assert!(!rig_serving(&latched, now, stale));
        let mut estop = s.clone();
        estop.estop = true;
        assert!(!rig_serving(&estop, now, stale));
        let never = StatusSnap {
            rig_healthy: true,
            ..Default::default()
        };
        assert!(!rig_serving(&never, now, stale), "no sample yet");
    }
}
