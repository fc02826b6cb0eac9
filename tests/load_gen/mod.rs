//! A load generator in the spirit of ghz (which needs the Go module proxy, out of reach here),
//! against a `tworotor serve` process, shared by the benchmark that BENCHMARKS.md quotes
//! (`benches/serve_load.rs`, full counts) and its bounded smoke test in the test command
//! (`tests/server/serve_load.rs`, small counts). Four phases, each flying the same step sequence:
//!
//! 1. idle (no load): the baseline;
//! 2. `streams` telemetry subscribers at loop rate, each on its own connection, and `pollers`
//!    clients calling GetStatus back to back, each on its own connection (issue 25, item 4);
//! 3. ghz's two runs at once: GetStatus `status_calls` times at concurrency `status_concurrency`
//!    on one connection, and from half-way EmergencyStop `estop_calls` times at concurrency
//!    `estop_concurrency` on another (issue 26); the first stop cuts the sequence;
//! 4. idle again: the baseline after.
//!
//! Each phase ends with `fresh_estops` e-stops, each from a fresh connection (a GetStatus opens
//! it, the EmergencyStop is timed), under the phase's load. They run on this process's runtime,
//! beside its load tasks, so under load their times include the client's own queueing. Per phase it reports the loop's late
//! periods (`Status.late_periods` before and after), its lateness (an observer stream), every
//! call's latency and errors, the telemetry delivered and dropped, e-stop replies that did not
//! show the stop, and the server process's CPU and RSS from /proc.

#![allow(dead_code)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use tokio::task::JoinHandle;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Request};
use tworotor_server::pb;

use pb::session_client::SessionClient;
use pb::telemetry_client::TelemetryClient;

/// What to run.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sequence every phase flies: (theta_ref deg, hold s of rig time).
    pub steps: Vec<(f64, f64)>,
    pub streams: usize,
    pub pollers: usize,
    pub status_calls: usize,
    pub status_concurrency: usize,
    pub estop_calls: usize,
    pub estop_concurrency: usize,
    pub fresh_estops: usize,
}

/// The calls of one kind in a phase.
#[derive(Debug, Clone, Default)]
pub struct Calls {
    pub latency_us: Vec<f64>,
    pub errors: usize,
    /// The first few errors, for the failure message.
    pub first_errors: Vec<String>,
    /// Wall time from the first call's start to the last one's end.
    pub span: Duration,
}

impl Calls {
    fn merge(&mut self, o: Calls) {
        self.latency_us.extend(o.latency_us);
        self.errors += o.errors;
        self.first_errors.extend(o.first_errors);
        self.first_errors.truncate(5);
        self.span = self.span.max(o.span);
    }

    fn error(&mut self, e: String) {
        self.errors += 1;
        if self.first_errors.len() < 5 {
            self.first_errors.push(e);
        }
    }

    pub fn n(&self) -> usize {
        self.latency_us.len() + self.errors
    }

    /// Calls per second over the span.
    pub fn rate(&self) -> f64 {
        self.n() as f64 / self.span.as_secs_f64().max(1e-9)
    }
}

/// How a phase's sequence ended.
#[derive(Debug, Clone, PartialEq)]
pub enum SequenceEnd {
    Done,
    /// Cut, with the status code and message.
    Cut(Code, String),
}

/// One phase's figures.
#[derive(Debug, Clone)]
pub struct Phase {
    pub name: String,
    pub wall: Duration,
    pub periods: u64,
    pub late_periods: u64,
    pub overruns: u64,
    /// loop_late_us of every period the observer saw.
    pub lateness_us: Vec<f64>,
    pub status: Calls,
    pub estop: Calls,
    pub fresh_estop: Calls,
    /// E-stop replies whose status did not show the stop latched.
    pub stale_estop_replies: usize,
    pub delivered: u64,
    pub dropped: u64,
    pub stream_errors: usize,
    pub sequence: SequenceEnd,
    /// The status after the phase.
    pub after: pb::Status,
    pub cpu_pct: Option<f64>,
    pub rss_mib: Option<f64>,
    pub peak_rss_mib: Option<f64>,
}

impl Phase {
    /// Every failed call of the phase, of every kind.
    pub fn errors(&self) -> usize {
        self.status.errors + self.estop.errors + self.fresh_estop.errors + self.stream_errors
    }
}

/// The value at quantile `q` of `v` (nearest rank); NaN when empty.
pub fn pct(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// CPU time (user + system) of process `pid` so far, from /proc.
fn cpu_time(pid: u32) -> Option<Duration> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may hold spaces: the fields start after its closing parenthesis.
    let f: Vec<&str> = s.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf only reads a configuration value.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Some(Duration::from_secs_f64(ticks as f64 / hz))
}

/// A `/proc/PID/status` field in MiB (VmRSS, VmHWM).
fn mem_mib(pid: u32, field: &str) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let l = s.lines().find(|l| l.starts_with(field))?;
    let kib: f64 = l.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

async fn connect(url: &str) -> Channel {
    let ep = Endpoint::from_shared(url.to_string()).expect("url");
    match tokio::time::timeout(Duration::from_secs(5), ep.connect()).await {
        Ok(Ok(c)) => c,
        other => panic!("connect {url}: {other:?}"),
    }
}

fn leased<T>(m: T, lease: &str) -> Request<T> {
    let mut r = Request::new(m);
    r.metadata_mut()
        .insert("tworotor-lease", lease.parse().expect("ascii lease"));
    r
}

/// The lease holder: its channel, lease and heartbeat task.
pub struct Pilot {
    url: String,
    pid: Option<u32>,
    ch: Channel,
    lease: String,
    heartbeat: JoinHandle<()>,
}

impl Drop for Pilot {
    fn drop(&mut self) {
        self.heartbeat.abort();
    }
}

impl Pilot {
    /// Takes the lease on `url` and keeps it alive from its own connection.
    pub async fn new(url: &str, pid: Option<u32>) -> Pilot {
        let ch = connect(url).await;
        let lease = SessionClient::new(ch.clone())
            .acquire_control(pb::AcquireControlRequest {
                client_name: "load".into(),
                takeover: true,
            })
            .await
            .expect("acquire")
            .into_inner()
            .lease_id;
        let hb_ch = connect(url).await;
        let id = lease.clone();
        let heartbeat = tokio::spawn(async move {
            let beats = tokio_stream::StreamExt::map(
                tokio_stream::wrappers::IntervalStream::new(tokio::time::interval(
                    Duration::from_millis(50),
                )),
                move |_| pb::HeartbeatRequest {
                    lease_id: id.clone(),
                },
            );
            if let Ok(r) = SessionClient::new(hb_ch).heartbeat(beats).await {
                let mut r = r.into_inner();
                while let Ok(Some(_)) = r.message().await {}
            }
        });
        Pilot {
            url: url.to_string(),
            pid,
            ch,
            lease,
            heartbeat,
        }
    }

    fn session(&self) -> SessionClient<Channel> {
        SessionClient::new(self.ch.clone())
    }

    pub async fn status(&self) -> pb::Status {
        self.session()
            .get_status(pb::Empty {})
            .await
            .expect("status")
            .into_inner()
    }

    /// Clears a latched e-stop and arms (retrying while the estimator settles, for 10 s).
    async fn arm(&self) {
        let mut s = self.session();
        if self.status().await.estop_latched {
            s.clear_emergency_stop(leased(pb::Empty {}, &self.lease))
                .await
                .expect("clear the e-stop");
        }
        let t0 = Instant::now();
        loop {
            match s.arm(leased(pb::Empty {}, &self.lease)).await {
                Ok(_) => return,
                Err(e) if t0.elapsed() < Duration::from_secs(10) => {
                    assert_eq!(e.code(), Code::FailedPrecondition, "arm: {e:?}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
                Err(e) => panic!("arm: {e:?}"),
            }
        }
    }

    /// Flies `steps` to its end (or its cut).
    async fn fly(&self, steps: &[(f64, f64)]) -> SequenceEnd {
        let mut a = pb::attitude_client::AttitudeClient::new(self.ch.clone());
        let req = pb::SequenceRequest {
            paper: false,
            steps: steps
                .iter()
                .map(|&(theta_ref_deg, hold_s)| pb::SequenceStep {
                    theta_ref_deg,
                    hold_s,
                })
                .collect(),
            progress_rate_hz: 5.0,
        };
        let mut s = a
            .run_sequence(leased(req, &self.lease))
            .await
            .expect("sequence")
            .into_inner();
        loop {
            match s.message().await {
                Ok(Some(p)) if p.done => return SequenceEnd::Done,
                Ok(Some(_)) => {}
                Ok(None) => return SequenceEnd::Cut(Code::Ok, "ended without done".into()),
                Err(e) => return SequenceEnd::Cut(e.code(), e.message().to_string()),
            }
        }
    }

    /// Runs one phase: arms, starts the phase's load, flies the sequence, ends with the fresh
    /// e-stops, stops the load.
    pub async fn phase(&self, name: &str, plan: &Plan, kind: Load) -> Phase {
        self.arm().await;
        let before = self.status().await;
        let cpu0 = self.pid.and_then(cpu_time);
        let t0 = Instant::now();
        let stop = Arc::new(AtomicBool::new(false));
        let observer = tokio::spawn(observe(self.url.clone(), stop.clone()));
        let mut streams = Vec::new();
        let mut pollers = Vec::new();
        if kind == Load::StreamsAndPollers {
            for _ in 0..plan.streams {
                streams.push(tokio::spawn(observe(self.url.clone(), stop.clone())));
            }
            for _ in 0..plan.pollers {
                pollers.push(tokio::spawn(poll(connect(&self.url).await, stop.clone())));
            }
        }
        let mut ghz = None;
        if kind == Load::Ghz {
            let half = Arc::new(AtomicUsize::new(0));
            let status = tokio::spawn(status_load(
                connect(&self.url).await,
                plan.status_calls,
                plan.status_concurrency,
                half.clone(),
            ));
            let estop = tokio::spawn(estop_load(
                connect(&self.url).await,
                plan.estop_calls,
                plan.estop_concurrency,
                half,
                plan.status_calls / 2,
            ));
            ghz = Some((status, estop));
        }
        let sequence = self.fly(&plan.steps).await;
        let (mut status, mut estop, mut stale) = (Calls::default(), Calls::default(), 0);
        if let Some((s, e)) = ghz {
            status = s.await.expect("status load");
            let (c, st) = e.await.expect("e-stop load");
            estop = c;
            stale += st;
        }
        let (fresh_estop, st) = fresh_estops(&self.url, plan.fresh_estops).await;
        stale += st;
        stop.store(true, Ordering::SeqCst);
        let mut stream_errors = 0;
        let (mut delivered, mut dropped) = (0, 0);
        for s in streams {
            let o = s.await.expect("stream task");
            delivered += o.delivered;
            dropped += o.dropped;
            stream_errors += o.errors;
        }
        for p in pollers {
            status.merge(p.await.expect("poller task"));
        }
        let obs = observer.await.expect("observer");
        stream_errors += obs.errors;
        let wall = t0.elapsed();
        let cpu1 = self.pid.and_then(cpu_time);
        let after = self.status().await;
        Phase {
            name: name.to_string(),
            wall,
            periods: after.seq - before.seq,
            late_periods: after.late_periods - before.late_periods,
            overruns: after.overruns - before.overruns,
            lateness_us: obs.lateness_us,
            status,
            estop,
            fresh_estop,
            stale_estop_replies: stale,
            delivered,
            dropped,
            stream_errors,
            sequence,
            after,
            cpu_pct: cpu0
                .zip(cpu1)
                .map(|(a, b)| (b - a).as_secs_f64() / wall.as_secs_f64() * 100.0),
            rss_mib: self.pid.and_then(|p| mem_mib(p, "VmRSS:")),
            peak_rss_mib: self.pid.and_then(|p| mem_mib(p, "VmHWM:")),
        }
    }
}

/// The load of a phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Load {
    Idle,
    StreamsAndPollers,
    Ghz,
}

/// The four phases of the module's doc.
pub async fn run(url: &str, pid: Option<u32>, plan: &Plan) -> Vec<Phase> {
    let p = Pilot::new(url, pid).await;
    let streams = format!(
        "{} telemetry streams + {} GetStatus pollers",
        plan.streams, plan.pollers
    );
    let ghz = format!(
        "GetStatus x{} at concurrency {}, EmergencyStop x{} at concurrency {}",
        plan.status_calls, plan.status_concurrency, plan.estop_calls, plan.estop_concurrency
    );
    vec![
        p.phase("idle (before)", plan, Load::Idle).await,
        p.phase(&streams, plan, Load::StreamsAndPollers).await,
        p.phase(&ghz, plan, Load::Ghz).await,
        p.phase("idle (after)", plan, Load::Idle).await,
    ]
}

/// What a telemetry stream saw.
#[derive(Debug, Default)]
struct Observed {
    lateness_us: Vec<f64>,
    delivered: u64,
    dropped: u64,
    errors: usize,
}

/// A telemetry subscriber at loop rate on its own connection, until `stop`.
async fn observe(url: String, stop: Arc<AtomicBool>) -> Observed {
    let mut o = Observed::default();
    let mut t = TelemetryClient::new(connect(&url).await);
    let mut s = match t
        .subscribe(pb::SubscribeRequest {
            rate_hz: 0.0,
            max_lag_ms: None,
        })
        .await
    {
        Ok(s) => s.into_inner(),
        Err(_) => {
            o.errors += 1;
            return o;
        }
    };
    while !stop.load(Ordering::SeqCst) {
        match tokio::time::timeout(Duration::from_secs(2), s.message()).await {
            Ok(Ok(Some(m))) => {
                o.lateness_us.push(m.loop_late_us);
                o.delivered += 1;
                o.dropped = m.dropped;
            }
            Ok(Ok(None)) | Ok(Err(_)) | Err(_) => {
                o.errors += 1;
                break;
            }
        }
    }
    o
}

/// GetStatus back to back on its own connection, until `stop`.
async fn poll(ch: Channel, stop: Arc<AtomicBool>) -> Calls {
    let mut c = Calls::default();
    let mut s = SessionClient::new(ch);
    let t0 = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        let t = Instant::now();
        match s.get_status(pb::Empty {}).await {
            Ok(_) => c.latency_us.push(t.elapsed().as_secs_f64() * 1e6),
            Err(e) => c.error(format!("GetStatus: {e:?}")),
        }
    }
    c.span = t0.elapsed();
    c
}

/// `total` GetStatus calls by `workers` concurrent workers on one connection (ghz -n -c);
/// `done` counts the finished ones.
async fn status_load(ch: Channel, total: usize, workers: usize, done: Arc<AtomicUsize>) -> Calls {
    let next = Arc::new(AtomicUsize::new(0));
    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..workers {
        let (ch, next, done) = (ch.clone(), next.clone(), done.clone());
        tasks.push(tokio::spawn(async move {
            let mut c = Calls::default();
            let mut s = SessionClient::new(ch);
            while next.fetch_add(1, Ordering::SeqCst) < total {
                let t = Instant::now();
                match s.get_status(pb::Empty {}).await {
                    Ok(_) => c.latency_us.push(t.elapsed().as_secs_f64() * 1e6),
                    Err(e) => c.error(format!("GetStatus: {e:?}")),
                }
                done.fetch_add(1, Ordering::SeqCst);
            }
            c
        }));
    }
    let mut all = Calls::default();
    for t in tasks {
        all.merge(t.await.expect("worker"));
    }
    all.span = t0.elapsed();
    all
}

/// Checks an e-stop's reply: it must show the stop latched.
fn latched(st: &pb::Status) -> bool {
    st.estop_latched && st.safety == pb::SafetyState::Estop as i32
}

/// `total` EmergencyStop calls by `workers` on one connection, starting once `done` reaches
/// `after`; returns the calls and the replies that did not show the stop.
async fn estop_load(
    ch: Channel,
    total: usize,
    workers: usize,
    done: Arc<AtomicUsize>,
    after: usize,
) -> (Calls, usize) {
    let t_wait = Instant::now();
    while done.load(Ordering::SeqCst) < after && t_wait.elapsed() < Duration::from_secs(60) {
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let next = Arc::new(AtomicUsize::new(0));
    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..workers {
        let (ch, next) = (ch.clone(), next.clone());
        tasks.push(tokio::spawn(async move {
            let (mut c, mut stale) = (Calls::default(), 0);
            let mut s = SessionClient::new(ch);
            loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                if k >= total {
                    break;
                }
                let t = Instant::now();
                let r = s
                    .emergency_stop(pb::EmergencyStopRequest {
                        reason: format!("ghz {k}"),
                    })
                    .await;
                match r {
                    Ok(st) => {
                        c.latency_us.push(t.elapsed().as_secs_f64() * 1e6);
                        stale += usize::from(!latched(st.get_ref()));
                    }
                    Err(e) => c.error(format!("EmergencyStop: {e:?}")),
                }
            }
            (c, stale)
        }));
    }
    let (mut all, mut stale) = (Calls::default(), 0);
    for t in tasks {
        let (c, s) = t.await.expect("worker");
        all.merge(c);
        stale += s;
    }
    all.span = t0.elapsed();
    (all, stale)
}

/// `n` e-stops, each from a fresh connection: a GetStatus opens it, the EmergencyStop (the
/// second call) is timed. Returns the calls and the replies that did not show the stop.
async fn fresh_estops(url: &str, n: usize) -> (Calls, usize) {
    let (mut c, mut stale) = (Calls::default(), 0);
    let t0 = Instant::now();
    for k in 0..n {
        let mut s = SessionClient::new(connect(url).await);
        if let Err(e) = s.get_status(pb::Empty {}).await {
            c.error(format!("GetStatus before the e-stop: {e:?}"));
            continue;
        }
        let t = Instant::now();
        match s
            .emergency_stop(pb::EmergencyStopRequest {
                reason: format!("fresh {k}"),
            })
            .await
        {
            Ok(st) => {
                c.latency_us.push(t.elapsed().as_secs_f64() * 1e6);
                stale += usize::from(!latched(st.get_ref()));
            }
            Err(e) => c.error(format!("EmergencyStop: {e:?}")),
        }
    }
    c.span = t0.elapsed();
    (c, stale)
}

fn ms(v: &[f64], q: f64) -> String {
    let x = pct(v, q) / 1e3;
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.2}")
    }
}

fn calls_cell(c: &Calls) -> String {
    if c.n() == 0 {
        return "-".into();
    }
    format!(
        "{} ({:.0}/s), {} errors, {} / {} ms",
        c.n(),
        c.rate(),
        c.errors,
        ms(&c.latency_us, 0.5),
        ms(&c.latency_us, 0.99)
    )
}

/// The phases as the two Markdown tables of BENCHMARKS.md.
pub fn markdown(phases: &[Phase]) -> String {
    let mut s = String::from(
        "| phase (each flies the same sequence) | periods | late periods | loop lateness p50 / p99 / max | server CPU | server RSS (peak) |\n|---|---|---|---|---|---|\n",
    );
    for p in phases {
        s += &format!(
            "| {} | {} | **{}** | {:.0} / {:.0} / {:.0} us | {} | {} |\n",
            p.name,
            p.periods,
            p.late_periods,
            pct(&p.lateness_us, 0.5),
            pct(&p.lateness_us, 0.99),
            pct(&p.lateness_us, 1.0),
            p.cpu_pct
                .map_or("-".into(), |c| format!("{c:.0} % of a core")),
            p.rss_mib
                .zip(p.peak_rss_mib)
                .map_or("-".into(), |(r, h)| format!("{r:.1} MiB ({h:.1})")),
        );
    }
    s += "\n| phase | GetStatus: calls (rate), errors, p50 / p99 | EmergencyStop (concurrent) | e-stop from a fresh connection: n, p50 / p99 / max | replies not showing the stop | telemetry delivered / dropped |\n|---|---|---|---|---|---|\n";
    for p in phases {
        s += &format!(
            "| {} | {} | {} | {}, {} / {} / {} ms | {} | {} |\n",
            p.name,
            calls_cell(&p.status),
            calls_cell(&p.estop),
            p.fresh_estop.n(),
            ms(&p.fresh_estop.latency_us, 0.5),
            ms(&p.fresh_estop.latency_us, 0.99),
            ms(&p.fresh_estop.latency_us, 1.0),
            p.stale_estop_replies,
            if p.delivered + p.dropped == 0 {
                "-".into()
            } else {
                format!("{} / {}", p.delivered, p.dropped)
            },
        );
    }
    s
}
