//! Service benchmarks against a `tworotor serve` process on 127.0.0.1, all figures from one run:
//! unary round trip of SetSetpoint against the empty health Check on the same server, loop
//! lateness (p50/p99/max) idle and with 64 telemetry subscribers at loop rate, fan-out drops,
//! the server's RSS, and the e-stop round trip on fresh tonic channels, at Ts = 24.3 ms and at
//! 1 kHz. Run: `cargo bench --bench service`.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tonic::Request;
use tworotor_server::pb;

fn serve(ts: f64) -> (Child, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(["serve", "--listen", "127.0.0.1:0", "--ts", &ts.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn serve");
    let mut lines = BufReader::new(c.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("line").expect("utf8");
    let addr = first
        .split("listening on ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .expect("addr")
        .to_string();
    std::thread::spawn(move || for _ in lines {});
    (c, addr)
}

fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn lease<T>(m: T, id: &str) -> Request<T> {
    let mut r = Request::new(m);
    r.metadata_mut()
        .insert("tworotor-lease", id.parse().expect("ascii"));
    r
}

async fn lateness(url: &str, secs: f64) -> Vec<f64> {
    let mut t = pb::telemetry_client::TelemetryClient::connect(url.to_string())
        .await
        .expect("connect");
    let mut s = t
        .subscribe(pb::SubscribeRequest {
            rate_hz: 0.0,
            max_lag_ms: None,
        })
        .await
        .expect("sub")
        .into_inner();
    let t0 = Instant::now();
    let mut v = Vec::new();
    while t0.elapsed().as_secs_f64() < secs {
        if let Ok(Ok(Some(m))) = tokio::time::timeout(Duration::from_secs(2), s.message()).await {
            v.push(m.loop_late_us);
        }
    }
    v
}

/// E-stop round trips on fresh tonic channels: each try connects, opens the connection with a
/// GetStatus, then times the EmergencyStop (the second call), as the grpcio test does (ms).
async fn estop_fresh(url: &str, tries: usize) -> Vec<f64> {
    let mut v = Vec::with_capacity(tries);
    for k in 0..tries {
        let ch = tonic::transport::Endpoint::from_shared(url.to_string())
            .expect("url")
            .connect()
            .await
            .expect("channel");
        let mut s = pb::session_client::SessionClient::new(ch);
        s.get_status(pb::Empty {}).await.expect("status");
        let t = Instant::now();
        let st = s
            .emergency_stop(pb::EmergencyStopRequest {
                reason: format!("try {k}"),
            })
            .await
            .expect("e-stop")
            .into_inner();
        v.push(t.elapsed().as_secs_f64() * 1e3);
        assert!(st.estop_latched, "the e-stop latched");
    }
    v
}

async fn run(ts: f64) -> (String, String, String) {
    let (mut child, addr) = serve(ts);
    let url = format!("http://{addr}");
    let mut session = pb::session_client::SessionClient::connect(url.clone())
        .await
        .expect("connect");
    let l = session
        .acquire_control(pb::AcquireControlRequest {
            client_name: "bench".into(),
            takeover: false,
        })
        .await
        .expect("lease")
        .into_inner();
    let id = l.lease_id.clone();
    let hid = id.clone();
    let mut hs = session.clone();
    tokio::spawn(async move {
        let iv = tokio::time::interval(Duration::from_millis(50));
        let beats = tokio_stream::StreamExt::map(
            tokio_stream::wrappers::IntervalStream::new(iv),
            move |_| pb::HeartbeatRequest {
                lease_id: hid.clone(),
            },
        );
        let mut r = hs.heartbeat(beats).await.expect("hb").into_inner();
        while let Ok(Some(_)) = r.message().await {}
    });
    while session.arm(lease(pb::Empty {}, &id)).await.is_err() {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // Unary round trips, interleaved so both see the same machine state.
    let mut att = pb::attitude_client::AttitudeClient::connect(url.clone())
        .await
        .expect("connect");
    let channel = tonic::transport::Endpoint::from_shared(url.clone())
        .expect("url")
        .connect()
        .await
        .expect("channel");
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let (mut rt_set, mut rt_empty) = (Vec::new(), Vec::new());
    for k in 0..2000 {
        let t = Instant::now();
        att.set_setpoint(lease(
            pb::SetpointRequest {
                theta_ref_deg: (k % 10) as f64,
                ttl_ms: 0,
            },
            &id,
        ))
        .await
        .expect("setpoint");
        rt_set.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        health
            .check(tonic_health::pb::HealthCheckRequest {
                service: String::new(),
            })
            .await
            .expect("health");
        rt_empty.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let (s50, s99) = (pct(&mut rt_set, 0.5), pct(&mut rt_set, 0.99));
    let (e50, e99) = (pct(&mut rt_empty, 0.5), pct(&mut rt_empty, 0.99));
    let rtt_row = format!(
        "| {:.1} ms | {s50:.0} / {s99:.0} us | {e50:.0} / {e99:.0} us | {:.2} |",
        ts * 1e3,
        s50 / e50
    );
    println!("{rtt_row}");
    let mut idle = lateness(&url, 5.0).await;
    let n_idle = idle.len();
    let rss_idle = rss_kib(child.id());
    // 64 subscribers at loop rate, each drained by its own task.
    let mut subs = Vec::new();
    for _ in 0..64 {
        let url = url.clone();
        subs.push(tokio::spawn(async move {
            let mut t = pb::telemetry_client::TelemetryClient::connect(url)
                .await
                .expect("connect");
            let mut s = t
                .subscribe(pb::SubscribeRequest {
                    rate_hz: 0.0,
                    max_lag_ms: None,
                })
                .await
                .expect("sub")
                .into_inner();
            let t0 = Instant::now();
            let (mut n, mut dropped) = (0u64, 0u64);
            while t0.elapsed() < Duration::from_secs(6) {
                match tokio::time::timeout(Duration::from_secs(2), s.message()).await {
                    Ok(Ok(Some(m))) => {
                        n += 1;
                        dropped = m.dropped;
                    }
                    _ => break,
                }
            }
            (n, dropped)
        }));
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut load = lateness(&url, 5.0).await;
    let rss_load = rss_kib(child.id());
    let mut got = 0;
    let mut drops = 0;
    for s in subs {
        let (n, d) = s.await.expect("sub task");
        got += n;
        drops += d;
    }
    let loop_row = format!(
        "| {:.1} ms | {:.0} / {:.0} / {:.0} us ({n_idle} samples) | {:.0} / {:.0} / {:.0} us | {got} delivered, {drops} dropped | {:.1} / {:.1} MiB |",
        ts * 1e3,
        pct(&mut idle, 0.5),
        pct(&mut idle, 0.99),
        pct(&mut idle, 1.0),
        pct(&mut load, 0.5),
        pct(&mut load, 0.99),
        pct(&mut load, 1.0),
        rss_idle as f64 / 1024.0,
        rss_load as f64 / 1024.0,
    );
    println!("{loop_row}");
    // Last, since it latches the e-stop.
    let mut es = estop_fresh(&url, 60).await;
    let over = es.iter().filter(|&&x| x > 30.0).count();
    let estop_row = format!(
        "| {:.1} ms | {:.2} ms | {:.2} ms | {over} of {} |",
        ts * 1e3,
        pct(&mut es, 0.5),
        pct(&mut es, 0.99),
        es.len()
    );
    println!("{estop_row}");
    let _ = child.kill();
    let _ = child.wait();
    (rtt_row, loop_row, estop_row)
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` passes nothing useful: run briefly then.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        let a = run(0.0243).await;
        let b = run(0.001).await;
        // `scripts/bench` sets BENCH_MD: the two tables of BENCHMARKS.md's service section.
        if let Ok(path) = std::env::var("BENCH_MD") {
            let md = format!(
                "Command: `cargo bench --bench service` (a `tworotor serve` process on 127.0.0.1, the bench as its client; 2,000 interleaved round trips; 5 s windows of loop samples; 64 subscribers at loop rate for 6 s).\n\n\
                 | Ts | unary RTT p50 / p99: SetSetpoint | empty RPC (health Check) | ratio p50 |\n|---|---|---|---|\n{}\n{}\n\n\
                 | Ts | loop lateness p50 / p99 / max, idle | with 64 subscribers at loop rate | fan-out | server RSS idle / 64 subscribers |\n|---|---|---|---|---|\n{}\n{}\n\n\
                 E-stop round trip on fresh tonic channels (60 tries; each a new connection, a GetStatus, then the timed EmergencyStop):\n\n\
                 | Ts | p50 | p99 | replies over 30 ms |\n|---|---|---|---|\n{}\n{}\n",
                a.0, b.0, a.1, b.1, a.2, b.2
            );
            std::fs::write(&path, md).expect("write BENCH_MD");
        }
    });
}
