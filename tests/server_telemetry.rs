//! Telemetry fan-out under a slow subscriber, and the MCAP recording.

mod server_common;

use server_common::*;
use std::time::{Duration, Instant};
use tonic::transport::Endpoint;
use tworotor::server::pb;

const D2: Duration = Duration::from_secs(2);
const ARMED: i32 = pb::SafetyState::Armed as i32;

/// Checks the invariants of one subscriber's stream: seq increases, and every gap in seq is
/// exactly the growth of `dropped`.
fn check_gaps(v: &[pb::TelemetrySample]) {
    for w in v.windows(2) {
        assert!(
            w[1].seq > w[0].seq,
            "seq goes up: {} -> {}",
            w[0].seq,
            w[1].seq
        );
        assert!(w[1].dropped >= w[0].dropped, "dropped never decreases");
        assert_eq!(
            w[1].seq - w[0].seq - 1,
            w[1].dropped - w[0].dropped,
            "the gap {} -> {} is what `dropped` counts ({} -> {})",
            w[0].seq,
            w[1].seq,
            w[0].dropped,
            w[1].dropped
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_subscriber_loses_samples_without_slowing_the_loop_or_others() {
    let srv = Srv::start(opts(20.0)).await;
    // The slow subscriber has a small HTTP/2 stream window so that back-pressure reaches the
    // server within the test's time. (Its connection window stays large: with a small one, the
    // client's h2 treats the many small buffered DATA frames as abuse and sends GOAWAY
    // ENHANCE_YOUR_CALM "too_many_data_frames".)
    let slow_ch = within(
        D2,
        "connect slow",
        Endpoint::from_shared(srv.url.clone())
            .expect("url")
            .initial_stream_window_size(65_535)
            .connect(),
    )
    .await
    .expect("connect");
    let mut slow = subscribe(slow_ch, 0.0).await;
    let mut got = vec![next(&mut slow, D2).await];
    assert_eq!(got[0].dropped, 0);

    let fast_ch = srv.new_channel().await;
    let fast = tokio::spawn(async move {
        let mut fast = subscribe(fast_ch, 0.0).await;
        let mut v = Vec::with_capacity(4000);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(1800) {
            v.push(next(&mut fast, D2).await);
        }
        v
    });
    let st0 = status(&srv).await;
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_millis(2000)).await;
    let st1 = status(&srv).await;
    let el = t0.elapsed().as_secs_f64();
    let fast = within(Duration::from_secs(4), "fast subscriber", fast)
        .await
        .expect("fast task");

    // The loop kept its pace.
    let rate = (st1.seq - st0.seq) as f64 / el;
    let want = srv.wall_rate();
    assert!(
        rate > 0.8 * want && rate < 1.1 * want,
        "loop rate {rate:.0}/s, expected {want:.0}/s"
    );
    // The fast subscriber saw every sample.
    assert!(
        fast.len() as f64 > 0.7 * 1.8 * want,
        "fast subscriber got {} samples",
        fast.len()
    );
    for w in fast.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "fast subscriber: no gaps");
    }
    assert!(fast.iter().all(|s| s.dropped == 0));

    // The slow one lost samples, counted in `dropped`, and carries on.
    let live = st1.seq;
    loop {
        let s = next(&mut slow, D2).await;
        let caught_up = s.seq >= live + 50;
        got.push(s);
        if caught_up {
            break;
        }
        assert!(got.len() < 20_000, "never caught up");
    }
    check_gaps(&got);
    let d1 = got.last().expect("samples").dropped;
    assert!(d1 > 0, "the slow subscriber lost samples");
    // Pause again: more losses.
    tokio::time::sleep(Duration::from_millis(2000)).await;
    let live = status(&srv).await.seq;
    let start = got.len();
    loop {
        let s = next(&mut slow, D2).await;
        let caught_up = s.seq >= live + 50;
        got.push(s);
        if caught_up {
            break;
        }
        assert!(got.len() < 40_000, "never caught up");
    }
    check_gaps(&got[start - 1..]);
    let d2 = got.last().expect("samples").dropped;
    assert!(d2 > d1, "dropped keeps increasing: {d1} -> {d2}");
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recording_has_every_sample_and_exports_csv() {
    use tworotor::server::record;

    let dir = TempDir::new("rec");
    let mut o = opts(10.0);
    o.record = Some(dir.0.clone());
    let srv = Srv::start(o).await;
    let path = srv
        .running
        .as_ref()
        .expect("running")
        .recording
        .clone()
        .expect("a recording path");
    assert!(path.starts_with(&dir.0), "{path:?}");
    assert_eq!(path.extension().and_then(|e| e.to_str()), Some("mcap"));
    let t0 = Instant::now();
    let (id, _hb) = acquire(&srv, "rec").await;
    arm(&srv, &id).await;
    srv.attitude()
        .set_setpoint(meta(
            pb::SetpointRequest {
                theta_ref_deg: 5.0,
                ttl_ms: 0,
            },
            &id,
        ))
        .await
        .expect("setpoint");
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let mut live = Vec::new();
    for _ in 0..200 {
        live.push(next(&mut tel, D2).await);
    }
    drop(tel);
    let rest = Duration::from_secs(2).saturating_sub(t0.elapsed());
    tokio::time::sleep(rest).await;
    let last_seq = status(&srv).await.seq;
    let el = t0.elapsed().as_secs_f64();
    let rate = srv.wall_rate();
    srv.stop().await;

    let (samples, complete) = record::read(&path).expect("read recording");
    assert!(complete, "a clean shutdown finishes the file");
    assert_eq!(
        samples[0].seq, 0,
        "the recording starts with the first sample"
    );
    for w in samples.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "no gaps");
        assert!((w[1].t_s - w[0].t_s - TS).abs() < 1e-9);
    }
    let n = samples.len();
    assert!(
        samples[n - 1].seq >= last_seq,
        "recorded up to the end: {} < {last_seq}",
        samples[n - 1].seq
    );
    assert!(n as f64 > 0.7 * el * rate, "{n} samples in {el:.2} s");
    assert!(samples.iter().any(|s| s.safety == ARMED));
    // What subscribers saw is what was recorded.
    for l in &live {
        let r = &samples[l.seq as usize];
        assert_eq!(r.seq, l.seq);
        assert_eq!(
            (
                r.theta_deg,
                r.theta_hat_deg,
                r.u_r,
                r.u_l,
                r.theta_ref_deg,
                r.safety
            ),
            (
                l.theta_deg,
                l.theta_hat_deg,
                l.u_r,
                l.u_l,
                l.theta_ref_deg,
                l.safety
            )
        );
    }
    assert!(live.iter().any(|l| l.theta_ref_deg == 5.0));

    let csv = dir.0.join("out.csv");
    let (m, ok) = record::export_csv(&path, &csv).expect("export");
    assert_eq!((m, ok), (n, true));
    let text = std::fs::read_to_string(&csv).expect("csv");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), n + 1, "header + one line per sample");
    assert!(
        lines[0].starts_with("t,seq,theta_ref,theta,"),
        "{}",
        lines[0]
    );
    let cols = lines[0].split(',').count();
    for (i, l) in lines[1..].iter().enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), cols, "line {}: {l}", i + 2);
        assert_eq!(f[1].parse::<u64>().expect("seq"), samples[i].seq);
        assert_eq!(f[3].parse::<f64>().expect("theta"), samples[i].theta_deg);
    }
}
