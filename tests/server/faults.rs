//! Fault timing: a controlling client killed (SIGKILL) or frozen (SIGSTOP) while armed must see
//! the motors safe within the lease timeout plus two loop periods; an e-stop within one period;
//! SIGTERM stops `tworotor serve` gracefully with its recording finished; SIGKILL of the server
//! leaves a recording readable up to its last flush.
//!
//! The controlling client is this test binary re-executed as a child process (`child_client`,
//! ignored in normal runs), so that it can really be killed.

use crate::support::*;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tworotor_server::pb;
use tworotor_server::{ServeOptions, start};

const TS: f64 = 0.0243;
const LEASE_MS: u64 = 300;

/// Run only as a child: holds the lease, arms, heartbeats every 50 ms, prints ARMED.
#[test]
#[ignore = "run as a child process by the fault tests"]
fn child_client() {
    let Ok(addr) = std::env::var("TWOROTOR_CHILD_ADDR") else {
        return;
    };
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async move {
        let url = format!("http://{addr}");
        let ch = connect(&url).await;
        let mut s = SessionClient::new(ch.clone());
        let (id, _, _hb) = acquire_on(&ch, "child").await;
        // Let the estimator settle, then arm.
        loop {
            tokio::time::sleep(Duration::from_millis(100)).await;
            if s.arm(with_lease(pb::Empty {}, &id)).await.is_ok() {
                break;
            }
        }
        println!("ARMED");
        loop {
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    });
}

fn spawn_child(addr: &str) -> Child {
    let exe = std::env::current_exe().expect("exe");
    let mut c = Command::new(exe)
        .args([
            "--ignored",
            "--exact",
            "faults::child_client",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env("TWOROTOR_CHILD_ADDR", addr)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    let out = c.stdout.take().expect("stdout");
    let mut lines = BufReader::new(out).lines();
    let t0 = Instant::now();
    loop {
        match lines.next() {
            Some(Ok(l)) if l.contains("ARMED") => break,
            Some(Ok(_)) => {}
            _ => panic!("child ended before arming"),
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "child did not arm");
    }
    c
}

/// Waits for the first telemetry sample with motors safe and not armed; returns the time from
/// `t_fault_ns` to the loop's production of that sample (telemetry delivery is not counted),
/// and the sample.
async fn time_to_safe(
    stream: &mut tonic::Streaming<pb::TelemetrySample>,
    t_fault_ns: u64,
) -> (Duration, pb::TelemetrySample) {
    loop {
        let s = tokio::time::timeout(Duration::from_secs(5), stream.message())
            .await
            .expect("telemetry within 5 s")
            .expect("stream")
            .expect("sample");
        if s.safety != pb::SafetyState::Armed as i32 && s.u_r == 0.0 && s.u_l == 0.0 {
            return (
                Duration::from_nanos(s.wall_time_unix_ns.saturating_sub(t_fault_ns)),
                s,
            );
        }
    }
}

async fn fault_case(stop_signal: &str) -> Duration {
    let opts = ServeOptions {
        listen: "127.0.0.1:0".parse().expect("addr"),
        lease_timeout: Duration::from_millis(LEASE_MS),
        ..Default::default()
    };
    let running = start(opts).await.expect("start");
    let addr = running.addr.to_string();
    let mut stream = subscribe(connect(&format!("http://{addr}")).await, 0.0).await;
    let mut child = spawn_child(&addr);
    // Drain telemetry up to now, and make sure the rig is armed.
    let mut armed = false;
    for _ in 0..200 {
        let s = stream.message().await.expect("stream").expect("sample");
        if s.safety == pb::SafetyState::Armed as i32 {
            armed = true;
            break;
        }
    }
    assert!(armed, "the rig never showed ARMED");
    let t_fault = unix_ns();
    let pid = child.id().to_string();
    let st = Command::new("kill")
        .args([stop_signal, &pid])
        .status()
        .expect("kill");
    assert!(st.success());
    let (dt, safe) = time_to_safe(&mut stream, t_fault).await;
    // The bound is the loop's schedule; a period that the OS woke late (the loop measures its own
    // lateness) does not count against it, so a loaded machine does not fail the test.
    let late = Duration::from_secs_f64((safe.loop_late_us + safe.loop_work_us).max(0.0) * 1e-6);
    if late > Duration::from_millis(1) {
        eprintln!(
            "{stop_signal}: the safe period ran {:.1} ms behind its schedule",
            late.as_secs_f64() * 1e3
        );
    }
    let dt = dt.saturating_sub(late);
    let mut s = pb::session_client::SessionClient::connect(format!("http://{addr}"))
        .await
        .expect("connect");
    let status = s
        .get_status(pb::Empty {})
        .await
        .expect("status")
        .into_inner();
    assert_eq!(status.safety, pb::SafetyState::Disarmed as i32);
    assert!(
        status.latched_cause.contains("lease"),
        "cause: {}",
        status.latched_cause
    );
    let _ = Command::new("kill").args(["-KILL", &pid]).status();
    let _ = child.wait();
    running
        .shutdown(Duration::from_secs(2))
        .await
        .expect("shutdown");
    dt
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_or_frozen_client_motors_safe_within_lease_plus_two_periods() {
    let _serial = exclusive().await;
    let bound = Duration::from_millis(LEASE_MS) + Duration::from_secs_f64(2.0 * TS);
    for sig in ["-KILL", "-STOP"] {
        let dt = fault_case(sig).await;
        eprintln!(
            "{sig}: motors safe {:.1} ms after the fault (bound {:.1} ms)",
            dt.as_secs_f64() * 1e3,
            bound.as_secs_f64() * 1e3
        );
        assert!(dt <= bound, "{sig}: {dt:?} > {bound:?}");
        // And not trivially early: the lease had up to 300 ms left at the fault.
        assert!(
            dt >= Duration::from_millis(LEASE_MS - 80),
            "{sig}: safe after only {dt:?}: the lease was not what stopped it"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn emergency_stop_makes_motors_safe_within_one_period() {
    let _serial = exclusive().await;
    let running = start(ServeOptions {
        listen: "127.0.0.1:0".parse().expect("addr"),
        ..Default::default()
    })
    .await
    .expect("start");
    let addr = running.addr.to_string();
    let mut stream = subscribe(connect(&format!("http://{addr}")).await, 0.0).await;
    let mut child = spawn_child(&addr);
    for _ in 0..200 {
        let s = stream.message().await.expect("stream").expect("sample");
        if s.safety == pb::SafetyState::Armed as i32 {
            break;
        }
    }
    // Any client may stop the rig, without the lease.
    let mut s = pb::session_client::SessionClient::connect(format!("http://{addr}"))
        .await
        .expect("connect");
    let t0 = unix_ns();
    let reply = s
        .emergency_stop(pb::EmergencyStopRequest {
            reason: "fault test".into(),
        })
        .await
        .expect("estop")
        .into_inner();
    let t1 = unix_ns();
    // The reply comes once the loop has latched the stop, and the status it carries says so.
    assert_eq!(reply.safety, pb::SafetyState::Estop as i32);
    // Every period the loop ran after latching the stop holds the motors safe; at most the one
    // period that was already running when the call came can still be armed. Counting periods
    // (seq), not milliseconds, keeps this exact on a loaded machine where the loop thread wakes
    // late.
    let mut first_after_call: Option<u64> = None;
    let safe = loop {
        let x = tokio::time::timeout(Duration::from_secs(5), stream.message())
            .await
            .expect("telemetry within 5 s")
            .expect("stream")
            .expect("sample");
        if x.wall_time_unix_ns < t0 {
            continue;
        }
        first_after_call.get_or_insert(x.seq);
        let is_safe = x.safety == pb::SafetyState::Estop as i32 && x.u_r == 0.0 && x.u_l == 0.0;
        if x.wall_time_unix_ns >= t1 {
            assert!(
                is_safe,
                "a period after the latched e-stop drove the motors: {x:?}"
            );
        }
        if is_safe {
            break x;
        }
    };
    let first = first_after_call.expect("a sample after the call");
    assert!(
        safe.seq <= first + 1,
        "the e-stop took {} periods to reach the motors",
        safe.seq - first
    );
    eprintln!(
        "e-stop: latched {:.2} ms after the call; first safe period {:.1} ms after it (period {:.1} ms), {} period(s) after the call's first",
        (t1 - t0) as f64 / 1e6,
        safe.wall_time_unix_ns.saturating_sub(t0) as f64 / 1e6,
        TS * 1e3,
        safe.seq - first
    );
    let st = s
        .get_status(pb::Empty {})
        .await
        .expect("status")
        .into_inner();
    assert_eq!(st.safety, pb::SafetyState::Estop as i32);
    assert!(st.estop_latched && st.latched_cause.contains("fault test"));
    let _ = child.kill();
    let _ = child.wait();
    running
        .shutdown(Duration::from_secs(2))
        .await
        .expect("shutdown");
}

fn serve_process(dir: &std::path::Path) -> (crate::support::ServeChild, String) {
    crate::support::serve_process(&[
        std::ffi::OsStr::new("--time-scale"),
        std::ffi::OsStr::new("5"),
        std::ffi::OsStr::new("--record"),
        dir.as_os_str(),
    ])
}

fn recording_in(dir: &std::path::Path) -> std::path::PathBuf {
    std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("an .mcap file")
}

fn assert_no_gaps(samples: &[pb::TelemetrySample]) {
    assert!(samples.len() > 20, "only {} samples", samples.len());
    for w in samples.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "gap in the recording");
    }
}

#[test]
fn sigterm_stops_gracefully_and_finishes_the_recording() {
    let _serial = exclusive_blocking();
    let dir = std::env::temp_dir().join(format!("tworotor-term-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut c, _addr) = serve_process(&dir);
    std::thread::sleep(Duration::from_millis(800));
    let t0 = Instant::now();
    assert!(
        Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status()
            .expect("kill")
            .success()
    );
    let code = loop {
        if let Some(s) = c.try_wait().expect("wait") {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "serve did not stop within 5 s of SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(code.success(), "exit status {code:?}");
    let (samples, complete) = tworotor_server::record::read(&recording_in(&dir)).expect("read");
    assert!(complete, "a graceful stop finishes the MCAP file");
    assert_no_gaps(&samples);
    eprintln!(
        "SIGTERM: graceful stop, recording complete with {} samples, no gaps",
        samples.len()
    );
    // The last recorded sample has the motors safe.
    let last = samples.last().expect("last");
    assert_eq!((last.u_r, last.u_l), (0.0, 0.0));
}

#[test]
fn sigkill_of_the_server_keeps_the_recording_up_to_its_last_flush() {
    let _serial = exclusive_blocking();
    let dir = std::env::temp_dir().join(format!("tworotor-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut c, _addr) = serve_process(&dir);
    std::thread::sleep(Duration::from_millis(1500));
    c.kill().expect("SIGKILL");
    let _ = c.wait();
    let (samples, complete) =
        tworotor_server::record::read(&recording_in(&dir)).expect("read a cut-short file");
    assert!(!complete, "a killed server leaves no summary");
    assert_no_gaps(&samples);
    // 1.5 s at 5x: about 300 samples were produced; flushed at least every 200 ms, so at most
    // ~45 samples (plus start-up) can be missing.
    assert!(samples.len() > 150, "{} samples survived", samples.len());
    eprintln!(
        "server SIGKILL mid-recording: {} samples intact up to the last flush, no gaps",
        samples.len()
    );
    let csv = dir.join("out.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(["log", "export"])
        .arg(recording_in(&dir))
        .arg("--csv")
        .arg(&csv)
        .output()
        .expect("export");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).expect("csv");
    assert_eq!(text.lines().count(), samples.len() + 1);
}

/// Starts `serve ARGS` (lease 5 s, so that the stall rule is what acts), arms, stops the
/// process with SIGSTOP for `stall` (as a VM stall would), and returns the status before and
/// after (after: once it left Armed, or 1 s after the stall) and the late-period count of a
/// telemetry sample taken after the status.
async fn stall_while_armed(args: &[&str], stall: Duration) -> (pb::Status, pb::Status, u64) {
    let mut all = vec!["--lease-timeout-ms", "5000"];
    all.extend_from_slice(args);
    let (mut c, addr) = crate::support::serve_process(&all);
    let ch = crate::support::connect(&format!("http://{addr}")).await;
    let mut s = SessionClient::new(ch.clone());
    let (id, _, hb) = acquire_on(&ch, "stall").await;
    let t0 = Instant::now();
    loop {
        match s.arm(with_lease(pb::Empty {}, &id)).await {
            Ok(_) => break,
            Err(e) if e.message().contains("settled") && t0.elapsed() < Duration::from_secs(5) => {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(e) => panic!("arm: {e:?}"),
        }
    }
    let before = s
        .get_status(pb::Empty {})
        .await
        .expect("status")
        .into_inner();
    assert_eq!(before.safety, pb::SafetyState::Armed as i32);
    let pid = c.id().to_string();
    let sig = |s: &str| {
        assert!(
            Command::new("kill")
                .args([s, &pid])
                .status()
                .expect("kill")
                .success()
        )
    };
    sig("-STOP");
    std::thread::sleep(stall);
    sig("-CONT");
    let t1 = Instant::now();
    let after = loop {
        let st = s
            .get_status(pb::Empty {})
            .await
            .expect("status")
            .into_inner();
        if st.safety != pb::SafetyState::Armed as i32 || t1.elapsed() > Duration::from_secs(1) {
            break st;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    let mut tel = subscribe(ch.clone(), 0.0).await;
    let sample = next(&mut tel, Duration::from_secs(2)).await;
    let _ = hb.stop().await;
    let _ = c.kill();
    let _ = c.wait();
    (before, after, sample.late_periods)
}

/// A stall beyond `--max-stall-periods` (10 x 10 ms here) while armed disarms with the cause
/// latched, naming the unit; the late period is counted in Status and telemetry.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stall_beyond_the_limit_while_armed_disarms_and_counts_late_periods() {
    let _serial = exclusive().await;
    let args = ["--ts", "0.01", "--max-stall-periods", "10"];
    let (before, after, tel) = stall_while_armed(&args, Duration::from_millis(400)).await;
    assert_eq!(after.safety, pb::SafetyState::Disarmed as i32, "{after:?}");
    assert!(
        after.latched_cause.contains("the loop stalled")
            && after
                .latched_cause
                .contains("wall-clock periods of 10.000 ms")
            && after.latched_cause.contains("limit 10 periods = 100 ms"),
        "{after:?}"
    );
    assert_late_counted(&before, &after, tel);
    eprintln!(
        "stall of 400 ms while armed: disarmed ({}), late periods {} -> {} (telemetry {tel})",
        after.latched_cause, before.late_periods, after.late_periods
    );
}

/// The stall was counted as late periods, in Status and in the telemetry (`tel`: the last
/// sample's `late_periods`).
fn assert_late_counted(before: &pb::Status, after: &pb::Status, tel: u64) {
    assert!(
        after.late_periods > before.late_periods,
        "late periods {} -> {}",
        before.late_periods,
        after.late_periods
    );
    assert!(
        tel >= after.late_periods,
        "telemetry {tel}, status {after:?}"
    );
}

/// A stall under the limit (300 ms against 100 x 10 ms) leaves the rig armed; the late period
/// is still counted, in Status and in `TelemetrySample.late_periods`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stall_under_the_limit_stays_armed_and_counts_late_periods() {
    let _serial = exclusive().await;
    let args = ["--ts", "0.01", "--max-stall-periods", "100"];
    let (before, after, tel) = stall_while_armed(&args, Duration::from_millis(300)).await;
    assert_eq!(after.safety, pb::SafetyState::Armed as i32, "{after:?}");
    assert_eq!(after.latched_cause, "", "{after:?}");
    assert_late_counted(&before, &after, tel);
}

/// At time scale K a period is Ts / K of wall-clock time, for the counter and the stall rule
/// alike: 100 periods of 10 ms / 10 = 100 ms, so a 400 ms stall disarms (counted as N x Ts, the
/// limit would be 1 s and the rig would stay armed).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stall_limit_counts_wall_clock_periods_at_a_time_scale() {
    let _serial = exclusive().await;
    let args = [
        "--ts",
        "0.01",
        "--time-scale",
        "10",
        "--max-stall-periods",
        "100",
    ];
    let (before, after, _) = stall_while_armed(&args, Duration::from_millis(400)).await;
    assert_eq!(after.safety, pb::SafetyState::Disarmed as i32, "{after:?}");
    assert!(
        after
            .latched_cause
            .contains("wall-clock periods of 1.000 ms")
            && after.latched_cause.contains("limit 100 periods = 100 ms"),
        "{after:?}"
    );
    assert!(after.late_periods > before.late_periods, "{after:?}");
}
