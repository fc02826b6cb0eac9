//! Telemetry fan-out under a slow subscriber, and the MCAP recording.

use crate::support::*;
use std::time::{Duration, Instant};
use tonic::transport::Endpoint;
use tworotor_server::pb;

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
    let _serial = exclusive().await;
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

/// A subscriber on its own connection with a small HTTP/2 stream window (`window` bytes), so
/// that what the client library may buffer unseen by the server is known.
async fn small_window_subscriber(
    srv: &Srv,
    window: u32,
    max_lag_ms: Option<u32>,
) -> tonic::Streaming<pb::TelemetrySample> {
    let ch = within(
        D2,
        "connect",
        Endpoint::from_shared(srv.url.clone())
            .expect("url")
            .initial_stream_window_size(window)
            .connect(),
    )
    .await
    .expect("connect");
    within(
        D2,
        "subscribe",
        pb::telemetry_client::TelemetryClient::new(ch).subscribe(pb::SubscribeRequest {
            rate_hz: 0.0,
            max_lag_ms,
        }),
    )
    .await
    .expect("subscribe")
    .into_inner()
}

/// Reads for `d` after a stall; each sample with its age (ms) when it was read.
async fn read_for(
    s: &mut tonic::Streaming<pb::TelemetrySample>,
    d: Duration,
) -> Vec<(pb::TelemetrySample, f64)> {
    let t0 = Instant::now();
    let mut v = Vec::new();
    while t0.elapsed() < d {
        let x = next(s, D2).await;
        let age = unix_ns().saturating_sub(x.wall_time_unix_ns) as f64 / 1e6;
        v.push((x, age));
    }
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_subscriber_resumes_at_live_data_within_its_lag_bound() {
    let _serial = exclusive().await;
    let srv = Srv::start(opts(10.0)).await;
    const WINDOW: u32 = 8 * 1024;
    const MAX_LAG_MS: u32 = 100;
    let mut sub = small_window_subscriber(&srv, WINDOW, Some(MAX_LAG_MS)).await;
    let first = next(&mut sub, D2).await;
    // What may sit beyond the server's sight: the stream window's worth of samples (5 bytes
    // of gRPC framing each), one in the server's slot, one being decoded.
    let per_sample = prost::Message::encoded_len(&first) + 5;
    let unseen = WINDOW as usize / per_sample + 2;
    let st0 = status(&srv).await;
    tokio::time::sleep(Duration::from_millis(2000)).await; // the reader stalls
    let st1 = status(&srv).await;
    let got = read_for(&mut sub, Duration::from_millis(1000)).await;
    let samples: Vec<_> = got.iter().map(|(x, _)| *x).collect();
    check_gaps(&samples);

    // At most what was already on its way is stale; then the reader is live.
    let stale = got
        .iter()
        .filter(|(_, age)| *age > 2.0 * MAX_LAG_MS as f64)
        .count();
    assert!(
        stale <= unseen,
        "{stale} samples over {} ms old after the stall, but at most {unseen} ({WINDOW} B window \
         / {per_sample} B + 2) can have been on their way; the server held the rest back",
        2 * MAX_LAG_MS
    );
    let tail = &got[got.len() * 3 / 4..];
    let worst = tail.iter().map(|(_, a)| *a).fold(0.0, f64::max);
    assert!(
        worst < 2.0 * MAX_LAG_MS as f64,
        "live again: the last quarter's oldest was {worst:.0} ms"
    );
    // The stall's samples were skipped and counted: about the stall less what was on its way.
    let stalled = (st1.seq - st0.seq) as usize;
    let lost = (samples.last().expect("samples").dropped - first.dropped) as usize;
    assert!(
        lost + unseen + 2 * srv.wall_rate() as usize / 10 >= stalled,
        "dropped grew by {lost} over a stall of {stalled} periods"
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscription_without_a_lag_bound_gets_every_sample_after_a_stall() {
    let _serial = exclusive().await;
    let srv = Srv::start(opts(10.0)).await;
    let mut sub = small_window_subscriber(&srv, 8 * 1024, Some(0)).await;
    let first = next(&mut sub, D2).await;
    // A 1 s stall is about 410 periods, well inside the server's ring of 4,096.
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let got = read_for(&mut sub, Duration::from_millis(1500)).await;
    let mut samples = vec![first];
    samples.extend(got.into_iter().map(|(x, _)| x));
    for w in samples.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "no bound: no gaps");
    }
    assert_eq!(samples.last().expect("samples").dropped, 0);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lag_bound_out_of_range_is_refused_naming_the_field() {
    let _shared = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    let r = srv
        .telemetry()
        .subscribe(pb::SubscribeRequest {
            rate_hz: 0.0,
            max_lag_ms: Some(600_001),
        })
        .await;
    expect_err(
        r,
        tonic::Code::InvalidArgument,
        &["max_lag_ms = 600001", "at most 600000"],
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recording_has_every_sample_and_exports_csv() {
    let _serial = exclusive().await;
    use tworotor_server::record;

    let wall = unix_ns;
    let started_ns = wall();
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
        .set_setpoint(with_lease(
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
    let ended_ns = wall();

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
    // One set of columns with the client's CSV: every TelemetrySample field by its proto name
    // (read from the .proto here, independently of the exporter), enums as names.
    let header: Vec<&str> = lines[0].split(',').collect();
    let proto = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/proto/tworotor/v1/telemetry.proto"
    ))
    .expect("telemetry.proto");
    let body = proto
        .split("message TelemetrySample {")
        .nth(1)
        .and_then(|b| b.split('}').next())
        .expect("TelemetrySample");
    let mut fields: Vec<&str> = body
        .lines()
        .map(str::trim)
        .filter(|l| !l.starts_with("//") && l.contains('='))
        .filter_map(|l| l.split_whitespace().nth(1))
        .collect();
    let mut got = header.clone();
    fields.sort_unstable();
    got.sort_unstable();
    assert_eq!(got, fields, "the CSV has every TelemetrySample field, once");
    assert_eq!(
        header[..4],
        ["t_s", "seq", "theta_ref_deg", "theta_deg"],
        "the client's column order"
    );
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (c_seq, c_theta, c_safety, c_filter, c_wall, c_healthy, c_dropped) = (
        col("seq"),
        col("theta_deg"),
        col("safety"),
        col("filter"),
        col("wall_time_unix_ns"),
        col("rig_healthy"),
        col("dropped"),
    );
    for (i, l) in lines[1..].iter().enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), header.len(), "line {}: {l}", i + 2);
        let s = &samples[i];
        assert_eq!(f[c_seq].parse::<u64>().expect("seq"), s.seq);
        assert_eq!(f[c_theta].parse::<f64>().expect("theta"), s.theta_deg);
        assert_eq!(f[c_wall].parse::<u64>().expect("wall"), s.wall_time_unix_ns);
        assert_eq!(f[c_healthy], "true");
        assert_eq!(f[c_dropped], "0");
        assert_eq!(f[c_filter], "COMPLEMENTARY");
        let safety = if s.safety == ARMED {
            "ARMED"
        } else {
            "DISARMED"
        };
        assert_eq!(f[c_safety], safety, "line {}", i + 2);
    }

    // MCAP log and publish times are the wall clock of each sample (ns since the epoch), within
    // this test's run; rig time stays in the message.
    let bytes = std::fs::read(&path).expect("mcap");
    let mut k = 0;
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        // The audit trail has its own channel (tests/server/audit.rs reads it).
        if m.channel.topic != "/telemetry" {
            continue;
        }
        let s = &samples[k];
        assert_eq!(
            (m.log_time, m.publish_time),
            (s.wall_time_unix_ns, s.wall_time_unix_ns)
        );
        assert!(
            (started_ns..ended_ns).contains(&m.log_time),
            "log_time {} outside the run [{started_ns}, {ended_ns})",
            m.log_time
        );
        k += 1;
    }
    assert_eq!(k, n);
}
