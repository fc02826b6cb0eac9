//! `tworotor serve` under the ghz-like load of `load_gen` (issue 26; issue 25, item 4), bounded
//! in counts and time, against a server process at the paper's Ts and time scale 1: every call
//! answers without error and every e-stop reply shows the stop; the sequence flies to its end
//! under telemetry streams and pollers, and the concurrent e-stops cut it ABORTED naming the
//! first, which stays the latched cause (the rest counted in `later_estops`); and each loaded
//! phase's late periods stay at the idle baseline measured in the same run (a count: at most
//! the larger of the idle phases before and after). The figures are in BENCHMARKS.md, from
//! `cargo bench --bench serve_load` (the same code, full counts).

use crate::load_gen::{self, Plan, SequenceEnd};
use crate::support::*;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_under_load_answers_everything_and_keeps_its_periods() {
    let _serial = exclusive().await;
    // A long lease: the load may starve this test's own heartbeat task of CPU for a moment,
    // which is the client's problem, not the loop's.
    let (mut child, addr) = serve_process(&["--lease-timeout-ms", "3000"]);
    let plan = Plan {
        steps: vec![(0.0, 0.5), (5.0, 1.0), (0.0, 1.0)],
        streams: 16,
        pollers: 4,
        status_calls: 2_000,
        status_concurrency: 50,
        estop_calls: 200,
        estop_concurrency: 10,
        fresh_estops: 10,
    };
    let phases = within(
        std::time::Duration::from_secs(120),
        "the load run",
        load_gen::run(&format!("http://{addr}"), Some(child.id()), &plan),
    )
    .await;
    let _ = child.kill();
    let _ = child.wait();
    eprintln!("{}", load_gen::markdown(&phases));
    let [idle0, streams, ghz, idle1] = &phases[..] else {
        panic!("four phases")
    };
    for p in &phases {
        assert_eq!(
            p.errors(),
            0,
            "{}: {:?}",
            p.name,
            (
                &p.status.first_errors,
                &p.estop.first_errors,
                &p.fresh_estop.first_errors
            )
        );
        assert_eq!(p.stale_estop_replies, 0, "{}", p.name);
        assert_eq!(
            p.fresh_estop.latency_us.len(),
            plan.fresh_estops,
            "{}",
            p.name
        );
        assert_eq!(p.overruns, 0, "{}", p.name);
    }
    for p in [idle0, streams, idle1] {
        assert_eq!(p.sequence, SequenceEnd::Done, "{}", p.name);
        assert_eq!(
            p.after.latched_cause, "emergency stop: fresh 0",
            "{}",
            p.name
        );
        assert_eq!(
            p.after.later_estops as usize,
            plan.fresh_estops - 1,
            "{}",
            p.name
        );
    }
    assert!(
        streams.status.latency_us.len() > 100,
        "{}",
        streams.status.n()
    );
    assert!(
        streams.delivered > (plan.streams as u64) * 10,
        "{}",
        streams.delivered
    );
    assert_eq!(ghz.status.latency_us.len(), plan.status_calls);
    assert_eq!(ghz.estop.latency_us.len(), plan.estop_calls);
    match &ghz.sequence {
        SequenceEnd::Cut(Code::Aborted, m) => assert!(m.contains("emergency stop: ghz "), "{m}"),
        other => panic!("the e-stops did not cut the sequence: {other:?}"),
    }
    assert!(
        ghz.after.latched_cause.starts_with("emergency stop: ghz "),
        "{:?}",
        ghz.after
    );
    assert_eq!(
        ghz.after.later_estops as usize,
        plan.estop_calls + plan.fresh_estops - 1,
        "{:?}",
        ghz.after
    );
    let baseline = idle0.late_periods.max(idle1.late_periods);
    for p in [streams, ghz] {
        assert!(
            p.late_periods <= baseline,
            "{}: {} late periods, idle {} before and {} after",
            p.name,
            p.late_periods,
            idle0.late_periods,
            idle1.late_periods
        );
    }
}
