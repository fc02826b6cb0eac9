//! Floods against a `tworotor serve` process with users on, bounded in count and time: 1,100
//! TCP connections that never send the HTTP/2 preface, held open against a server started under
//! a soft limit of 1,024 open files (and, second, a hard limit of 1,024 too, which it cannot
//! raise), and the ordinary load of 64 telemetry streams and 16 clients polling GetStatus back
//! to back. In each an EmergencyStop from a new client must succeed within a second; the idle
//! connections are closed (at the cap to make room, the rest at the handshake timeout), and the
//! server's descriptors stay below its limit. Each test takes `support::SERIAL` exclusively.

use crate::support::*;
use std::io::Read;
use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};
use tworotor_server::pb;
use tworotor_server::roles::Role;

const IDLE: usize = 1100;

/// Raises this test process's soft open-file limit to its hard one (it holds the flood's
/// sockets).
fn raise_own_nofile() -> u64 {
    let mut l = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit on a valid rlimit on our stack.
    unsafe {
        assert_eq!(libc::getrlimit(libc::RLIMIT_NOFILE, &mut l), 0);
        l.rlim_cur = l.rlim_max;
        assert_eq!(libc::setrlimit(libc::RLIMIT_NOFILE, &l), 0);
    }
    l.rlim_cur
}

fn open_fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// The soft and hard "Max open files" of a process.
fn nofile_of(pid: u32) -> (u64, u64) {
    let text = std::fs::read_to_string(format!("/proc/{pid}/limits")).expect("limits");
    let line = text
        .lines()
        .find(|l| l.starts_with("Max open files"))
        .expect("a Max open files line");
    let v: Vec<u64> = line
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    (v[0], v[1])
}

/// An EmergencyStop from a new connection, with a deadline of one second for all of it
/// (connect included); returns how long it took.
async fn estop_from_new_client(url: &str, token: &str, why: &str) -> Duration {
    let t0 = Instant::now();
    let r = tokio::time::timeout(Duration::from_secs(1), async {
        let ch = tonic::transport::Endpoint::from_shared(url.to_string())
            .expect("url")
            .connect()
            .await
            .map_err(|e| format!("connect: {e}"))?;
        SessionClient::new(ch)
            .emergency_stop(as_user(
                pb::EmergencyStopRequest {
                    reason: why.to_string(),
                },
                token,
            ))
            .await
            .map_err(|e| format!("{e:?}"))
    })
    .await;
    let st = match r {
        Ok(Ok(s)) => s.into_inner(),
        Ok(Err(e)) => panic!("the e-stop failed: {e}"),
        Err(_) => panic!("the e-stop did not get through within 1 s"),
    };
    // The first e-stop's cause stays latched; a later one is its last reason.
    assert!(
        st.estop_latched && (st.latched_cause.contains(why) || st.last_estop_reason == why),
        "{st:?}"
    );
    t0.elapsed()
}

/// Reads each socket until the server closes it (EOF or reset); returns how many it closed
/// within `d`.
fn closed_within(socks: &mut [TcpStream], d: Duration) -> usize {
    let end = Instant::now() + d;
    let mut closed = vec![false; socks.len()];
    let mut buf = [0u8; 256];
    while Instant::now() < end && closed.iter().any(|c| !c) {
        for (s, c) in socks
            .iter_mut()
            .zip(closed.iter_mut())
            .filter(|(_, c)| !**c)
        {
            let _ = s.set_read_timeout(Some(Duration::from_millis(1)));
            match s.read(&mut buf) {
                Ok(0) => *c = true,
                Ok(_) => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(_) => *c = true,
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    closed.iter().filter(|c| **c).count()
}

fn observer_file(dir: &Path) -> (std::path::PathBuf, String) {
    let (p, t) = users_file(dir, &[("olga", Role::Observer)]);
    (p, t["olga"].clone())
}

/// The flood and its checks, against a server under the limits `nofile`.
///
/// `handshake_ms` must outlast the connects (1,100 overflow the kernel's accept backlog of
/// 1,024, so the last wait for a SYN retransmission, ~1 s) for the cap to be what closes them.
async fn idle_flood(tag: &str, nofile: (u64, u64), handshake_ms: u64, extra: &[&str]) -> String {
    assert!(
        raise_own_nofile() > IDLE as u64 + 200,
        "this test needs to hold {IDLE} sockets"
    );
    let dir = TempDir::new(tag);
    let (users, token) = observer_file(&dir.0);
    let log = dir.0.join("serve.log");
    let hs = handshake_ms.to_string();
    let mut args = vec![
        "--users",
        users.to_str().expect("utf8"),
        "--handshake-timeout-ms",
        &hs,
    ];
    args.extend_from_slice(extra);
    let (mut child, addr) = serve_limited(&args, &log, nofile);
    let pid = child.id();
    let url = format!("http://{addr}");
    let (soft, hard) = nofile_of(pid);
    assert_eq!(hard, nofile.1);
    assert_eq!(soft, nofile.1, "the soft limit was raised to the hard one");
    let before = open_fds(pid);
    let t_flood = Instant::now();
    let mut idle: Vec<TcpStream> = (0..IDLE)
        .map(|i| TcpStream::connect(&addr).unwrap_or_else(|e| panic!("idle connection {i}: {e}")))
        .collect();
    let connect_s = t_flood.elapsed().as_secs_f64();
    // While they are all held open, an e-stop from a new client.
    let took = estop_from_new_client(&url, &token, "flood").await;
    let during = open_fds(pid);
    assert!(
        (during as u64) < soft,
        "{during} descriptors open, limit {soft}"
    );
    // Every idle connection is closed by the handshake timeout (some earlier, to make room).
    let closed = closed_within(
        &mut idle,
        Duration::from_millis(handshake_ms) + Duration::from_secs(3),
    );
    assert_eq!(closed, IDLE, "idle connections closed by the server");
    let flood_s = t_flood.elapsed().as_secs_f64();
    drop(idle);
    // The server is back to its baseline, and serves.
    let t0 = Instant::now();
    while open_fds(pid) > before + 16 && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let after = open_fds(pid);
    assert!(
        after <= before + 16,
        "{before} descriptors before, {after} after"
    );
    let again = estop_from_new_client(&url, &token, "after").await;
    let _ = child.kill();
    let _ = child.wait();
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        text.contains("connection cap reached"),
        "the cap was reached and said so (connects took {connect_s:.2} s, {during} descriptors during): {text}"
    );
    format!(
        "{tag}: {IDLE} idle connections, soft/hard {nofile:?} -> {soft}/{hard}; server descriptors {before} before, {during} during, {after} after; e-stop {:.1} ms during the flood, {:.1} ms after; all closed within {flood_s:.1} s",
        took.as_secs_f64() * 1e3,
        again.as_secs_f64() * 1e3
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_flood_under_a_soft_limit_of_1024_files_cannot_keep_out_an_e_stop() {
    let _serial = exclusive().await;
    // The hard limit this process has (raised to it first); the server starts at 1,024.
    let hard = raise_own_nofile();
    // The handshake timeout outlasts the connects on a loaded machine too (they took 6.2 s once
    // in the test command, beside the RP2040 emulator: with 2 s the earliest were closed before
    // the cap was reached).
    let msg = idle_flood("flood-soft", (1024, hard), 10_000, &[]).await;
    println!("{msg}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_flood_under_a_hard_limit_of_1024_files_is_capped_below_it() {
    let _serial = exclusive().await;
    // Cannot be raised: the cap (1,024 - 64 kept free) decides, above --max-connections.
    let msg = idle_flood(
        "flood-hard",
        (1024, 1024),
        6000,
        &["--max-connections", "5000"],
    )
    .await;
    println!("{msg}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_e_stop_gets_through_64_streams_and_16_pollers() {
    let _serial = exclusive().await;
    let dir = TempDir::new("load");
    let (users, token) = observer_file(&dir.0);
    let log = dir.0.join("serve.log");
    let (mut child, addr) = serve_logged(&["--users", users.to_str().expect("utf8")], &log);
    let url = format!("http://{addr}");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut tasks = Vec::new();
    for _ in 0..64 {
        let ch = connect(&url).await;
        let token = token.clone();
        let stop = stop.clone();
        tasks.push(tokio::spawn(async move {
            let mut s = TelemetryClient::new(ch)
                .subscribe(as_user(
                    pb::SubscribeRequest {
                        rate_hz: 0.0,
                        max_lag_ms: None,
                    },
                    &token,
                ))
                .await
                .expect("subscribe")
                .into_inner();
            let mut n = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                match tokio::time::timeout(Duration::from_secs(2), s.message()).await {
                    Ok(Ok(Some(_))) => n += 1,
                    other => panic!("a telemetry stream failed: {other:?}"),
                }
            }
            n
        }));
    }
    for _ in 0..16 {
        let ch = connect(&url).await;
        let token = token.clone();
        let stop = stop.clone();
        tasks.push(tokio::spawn(async move {
            let mut s = SessionClient::new(ch);
            let mut n = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                s.get_status(as_user(pb::Empty {}, &token))
                    .await
                    .expect("GetStatus under load");
                n += 1;
            }
            n
        }));
    }
    let admin = connect(&url).await;
    let status = |ch: tonic::transport::Channel| {
        let t = token.clone();
        async move {
            SessionClient::new(ch)
                .get_status(as_user(pb::Empty {}, &t))
                .await
                .expect("status")
                .into_inner()
        }
    };
    tokio::time::sleep(Duration::from_millis(500)).await;
    let s0 = status(admin.clone()).await;
    let mut rtt = Vec::new();
    for k in 0..30 {
        rtt.push(estop_from_new_client(&url, &token, &format!("load {k}")).await);
    }
    let s1 = status(admin.clone()).await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let mut counts = Vec::new();
    for t in tasks {
        counts.push(
            within(Duration::from_secs(5), "load task", t)
                .await
                .expect("task"),
        );
    }
    assert!(
        counts.iter().all(|&n| n > 0),
        "every stream and poller ran: {counts:?}"
    );
    rtt.sort();
    println!(
        "e-stop from new clients under 64 streams + 16 pollers (users on): p50 {:.2} ms, max {:.2} ms of {}; late periods {} over {} periods; GetStatus calls {}",
        rtt[rtt.len() / 2].as_secs_f64() * 1e3,
        rtt[rtt.len() - 1].as_secs_f64() * 1e3,
        rtt.len(),
        s1.late_periods - s0.late_periods,
        s1.seq - s0.seq,
        counts[64..].iter().sum::<u64>()
    );
    let _ = child.kill();
    let _ = child.wait();
}
