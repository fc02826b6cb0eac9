//! Shared support of the server test binary, each helper written once: an in-process server on
//! 127.0.0.1:0, connect, clients, lease metadata (`with_lease`), acquire with a heartbeat task
//! that can be stopped, bounded stream reads, and the lock that runs timing tests alone.

use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Request, Status, Streaming};
use tworotor_server::pb;
use tworotor_server::{Running, ServeOptions, start};

pub use pb::attitude_client::AttitudeClient;
pub use pb::controller_client::ControllerClient;
pub use pb::estimator_client::EstimatorClient;
pub use pb::motors_client::MotorsClient;
pub use pb::session_client::SessionClient;
pub use pb::telemetry_client::TelemetryClient;

/// The paper's control period (s), the server's default.
pub const TS: f64 = tworotor_core::TS_PAPER;

/// The tests of one binary run in parallel threads (the former per-file binaries ran one after
/// another). The timing-sensitive tests (fault timing, hostile load, the serial rig, telemetry
/// timing) take this lock exclusively, so they run one at a time and with no other server test
/// beside them loading the two cores; every other test takes it shared and runs in parallel.
/// A tokio lock, so it may be held across `.await`; it does not poison, so one failed test
/// does not fail the rest.
static SERIAL: tokio::sync::RwLock<()> = tokio::sync::RwLock::const_new(());

/// Runs a timing-sensitive test alone (see [`SERIAL`]).
pub async fn exclusive() -> tokio::sync::RwLockWriteGuard<'static, ()> {
    SERIAL.write().await
}

/// [`exclusive`] for a test without a runtime.
pub fn exclusive_blocking() -> tokio::sync::RwLockWriteGuard<'static, ()> {
    SERIAL.blocking_write()
}

/// Runs a test beside the other non-timing tests, never beside a timing-sensitive one.
pub async fn shared() -> tokio::sync::RwLockReadGuard<'static, ()> {
    SERIAL.read().await
}

/// Default options for a test server: loopback, ephemeral port, faster than real time.
pub fn opts(time_scale: f64) -> ServeOptions {
    ServeOptions {
        listen: "127.0.0.1:0".parse().expect("addr"),
        time_scale,
        ..Default::default()
    }
}

/// Awaits `f` for at most `d`, panicking with `what` on timeout.
pub async fn within<F: Future>(d: Duration, what: &str, f: F) -> F::Output {
    match tokio::time::timeout(d, f).await {
        Ok(v) => v,
        Err(_) => panic!("timed out after {d:?}: {what}"),
    }
}

/// A running in-process server and a channel to it.
pub struct Srv {
    pub running: Option<Running>,
    pub url: String,
    pub ch: Channel,
    pub opts: ServeOptions,
}

impl Srv {
    pub async fn start(opts: ServeOptions) -> Srv {
        let running = within(Duration::from_secs(5), "start", start(opts.clone()))
            .await
            .expect("server starts");
        let url = format!("http://{}", running.addr);
        let ch = connect(&url).await;
        Srv {
            running: Some(running),
            url,
            ch,
            opts,
        }
    }

    /// A second, independent connection.
    pub async fn new_channel(&self) -> Channel {
        connect(&self.url).await
    }

    pub fn session(&self) -> SessionClient<Channel> {
        SessionClient::new(self.ch.clone())
    }
    pub fn attitude(&self) -> AttitudeClient<Channel> {
        AttitudeClient::new(self.ch.clone())
    }
    pub fn estimator(&self) -> EstimatorClient<Channel> {
        EstimatorClient::new(self.ch.clone())
    }
    pub fn controller(&self) -> ControllerClient<Channel> {
        ControllerClient::new(self.ch.clone())
    }
    pub fn motors(&self) -> MotorsClient<Channel> {
        MotorsClient::new(self.ch.clone())
    }
    pub fn telemetry(&self) -> TelemetryClient<Channel> {
        TelemetryClient::new(self.ch.clone())
    }

    /// Loop samples per wall-clock second.
    pub fn wall_rate(&self) -> f64 {
        self.opts.time_scale / self.opts.ts
    }

    /// Graceful shutdown (bounded).
    pub async fn stop(mut self) {
        if let Some(r) = self.running.take() {
            within(
                Duration::from_secs(6),
                "shutdown",
                r.shutdown(Duration::from_secs(3)),
            )
            .await
            .expect("clean shutdown");
        }
    }
}

pub async fn connect(url: &str) -> Channel {
    within(
        Duration::from_secs(5),
        "connect",
        Endpoint::from_shared(url.to_string())
            .expect("url")
            .connect(),
    )
    .await
    .expect("connect")
}

/// A request carrying the lease in the `tworotor-lease` metadata.
pub fn with_lease<T>(msg: T, lease: &str) -> Request<T> {
    let mut r = Request::new(msg);
    r.metadata_mut()
        .insert("tworotor-lease", lease.parse().expect("ascii lease"));
    r
}

/// Adds `authorization: Bearer <token>`.
pub fn bearer<T>(mut r: Request<T>, token: &str) -> Request<T> {
    r.metadata_mut().insert(
        "authorization",
        format!("Bearer {token}").parse().expect("ascii token"),
    );
    r
}

/// A request as the user with this token.
pub fn as_user<T>(msg: T, token: &str) -> Request<T> {
    bearer(Request::new(msg), token)
}

/// A users file `users.toml` in `dir`, one user per (name, role), each with a new token (made by
/// the server's `users::add`, as `tworotor user add` makes them); returns its path and the
/// tokens by name.
pub fn users_file(
    dir: &std::path::Path,
    users: &[(&str, tworotor_server::roles::Role)],
) -> (PathBuf, std::collections::HashMap<String, String>) {
    let path = dir.join("users.toml");
    let mut tokens = std::collections::HashMap::new();
    for (name, role) in users {
        let t = tworotor_server::users::add(
            &path,
            name,
            *role,
            tworotor_server::users::NewCredential::Token,
        )
        .expect("add user")
        .expect("a token");
        tokens.insert(name.to_string(), t);
    }
    (path, tokens)
}

/// Calls any RPC by its path with an empty request (a valid encoding of every request message)
/// and reads the reply as `Empty` (its fields skipped): whether the server took the call, and
/// with what status. A streaming call counts as taken once its stream starts.
pub async fn call_any(
    ch: Channel,
    m: &tworotor_server::roles::ProtoMethod,
    token: Option<&str>,
) -> Result<(), Status> {
    let mut g = tonic::client::Grpc::new(ch);
    g.ready()
        .await
        .map_err(|e| Status::unavailable(format!("not ready: {e}")))?;
    let path = http::uri::PathAndQuery::from_static(m.path);
    let codec = tonic_prost::ProstCodec::<pb::Empty, pb::Empty>::default();
    fn req<T>(msg: T, token: Option<&str>) -> Request<T> {
        match token {
            Some(t) => bearer(Request::new(msg), t),
            None => Request::new(msg),
        }
    }
    let d = Duration::from_secs(5);
    match (m.client_streaming, m.server_streaming) {
        (false, false) => within(d, m.path, g.unary(req(pb::Empty {}, token), path, codec))
            .await
            .map(|_| ()),
        (false, true) => within(
            d,
            m.path,
            g.server_streaming(req(pb::Empty {}, token), path, codec),
        )
        .await
        .map(|_| ()),
        (true, false) => {
            let s = tokio_stream::iter([pb::Empty {}]);
            within(d, m.path, g.client_streaming(req(s, token), path, codec))
                .await
                .map(|_| ())
        }
        (true, true) => {
            let s = tokio_stream::iter([pb::Empty {}]);
            within(d, m.path, g.streaming(req(s, token), path, codec))
                .await
                .map(|_| ())
        }
    }
}

/// A request with raw `authorization` metadata.
pub fn with_auth<T>(msg: T, value: &str) -> Request<T> {
    let mut r = Request::new(msg);
    r.metadata_mut()
        .insert("authorization", value.parse().expect("ascii"));
    r
}

/// Asserts that `r` failed with `code` and that the message contains every one of `parts`.
#[track_caller]
pub fn expect_err<T: std::fmt::Debug>(r: Result<T, Status>, code: Code, parts: &[&str]) -> Status {
    let st = match r {
        Ok(v) => panic!("expected {code:?} ({parts:?}), got Ok({v:?})"),
        Err(s) => s,
    };
    assert_eq!(
        st.code(),
        code,
        "expected {code:?}, got {:?}: {}",
        st.code(),
        st.message()
    );
    for p in parts {
        assert!(
            st.message().contains(p),
            "message of {code:?} should contain {p:?}: {:?}",
            st.message()
        );
    }
    st
}

/// The next message of a stream, within `d`; panics on error or end.
pub async fn next<T>(s: &mut Streaming<T>, d: Duration) -> T {
    within(d, "stream message", s.message())
        .await
        .expect("stream error")
        .expect("stream ended")
}

/// How a heartbeat stream ended.
#[derive(Debug)]
pub struct HbEnd {
    pub replies: Vec<pb::LeaseStatus>,
    pub error: Option<Status>,
}

/// A background heartbeat stream; `stop` half-closes it and returns how it ended.
pub struct Heartbeat {
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<HbEnd>>,
}

impl Heartbeat {
    pub fn spawn(ch: Channel, lease: String, period: Duration) -> Heartbeat {
        let (stop_tx, mut stop_rx) = oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            let (tx, rx) = mpsc::channel(8);
            let msg = pb::HeartbeatRequest {
                lease_id: lease.clone(),
            };
            let _ = tx.send(msg.clone()).await;
            let mut client = SessionClient::new(ch);
            let mut stream = match client.heartbeat(ReceiverStream::new(rx)).await {
                Ok(r) => r.into_inner(),
                Err(e) => {
                    return HbEnd {
                        replies: Vec::new(),
                        error: Some(e),
                    };
                }
            };
            let mut iv = tokio::time::interval(period);
            iv.tick().await;
            let mut tx = Some(tx);
            let mut replies = Vec::new();
            loop {
                tokio::select! {
                    _ = &mut stop_rx, if tx.is_some() => { tx = None; }
                    _ = iv.tick(), if tx.is_some() => {
                        if let Some(t) = &tx {
                            let _ = t.send(msg.clone()).await;
                        }
                    }
                    m = stream.message() => match m {
                        Ok(Some(r)) => replies.push(r),
                        Ok(None) => return HbEnd { replies, error: None },
                        Err(e) => return HbEnd { replies, error: Some(e) },
                    },
                }
            }
        });
        Heartbeat {
            stop: Some(stop_tx),
            task: Some(task),
        }
    }

    /// Stops sending and waits (bounded) for the server to end the stream.
    pub async fn stop(mut self) -> HbEnd {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        self.join().await
    }

    /// Waits (bounded) for the stream to end by itself, still sending.
    pub async fn join(mut self) -> HbEnd {
        let t = self.task.take().expect("task");
        within(Duration::from_secs(3), "heartbeat end", t)
            .await
            .expect("heartbeat task")
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        if let Some(t) = self.task.take() {
            t.abort();
        }
    }
}

/// Acquires the lease as `name` on `ch` (no takeover) and keeps it alive with heartbeats every
/// 40 ms; returns the lease id, its timeout (ms) and the heartbeat.
pub async fn acquire_on(ch: &Channel, name: &str) -> (String, u32, Heartbeat) {
    let lease = within(
        Duration::from_secs(3),
        "AcquireControl",
        SessionClient::new(ch.clone()).acquire_control(pb::AcquireControlRequest {
            client_name: name.into(),
            takeover: false,
        }),
    )
    .await
    .expect("acquire")
    .into_inner();
    let hb = Heartbeat::spawn(
        ch.clone(),
        lease.lease_id.clone(),
        Duration::from_millis(40),
    );
    (lease.lease_id, lease.lease_timeout_ms, hb)
}

/// [`acquire_on`] the test server's channel, checking the lease timeout it reports.
pub async fn acquire(srv: &Srv, name: &str) -> (String, Heartbeat) {
    let (id, timeout_ms, hb) = acquire_on(&srv.ch, name).await;
    assert_eq!(timeout_ms as u128, srv.opts.lease_timeout.as_millis());
    (id, hb)
}

pub async fn status(srv: &Srv) -> pb::Status {
    within(
        Duration::from_secs(3),
        "GetStatus",
        srv.session().get_status(pb::Empty {}),
    )
    .await
    .expect("status")
    .into_inner()
}

/// Polls GetStatus every 5 ms until `pred` holds (or panics after `d`).
pub async fn wait_status(
    srv: &Srv,
    d: Duration,
    what: &str,
    pred: impl Fn(&pb::Status) -> bool,
) -> pb::Status {
    let t0 = Instant::now();
    loop {
        let s = status(srv).await;
        if pred(&s) {
            return s;
        }
        if t0.elapsed() > d {
            panic!("status never satisfied {what} within {d:?}: last {s:?}");
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Arms once the estimator has settled; retries on FAILED_PRECONDITION "settled" for up to 3 s.
pub async fn arm(srv: &Srv, lease: &str) -> pb::Status {
    let t0 = Instant::now();
    loop {
        match srv.session().arm(with_lease(pb::Empty {}, lease)).await {
            Ok(r) => {
                let s = r.into_inner();
                assert_eq!(s.safety, pb::SafetyState::Armed as i32, "{s:?}");
                return s;
            }
            Err(e)
                if e.code() == Code::FailedPrecondition
                    && e.message().contains("settled")
                    && t0.elapsed() < Duration::from_secs(3) =>
            {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            Err(e) => panic!("arm failed: {e:?}"),
        }
    }
}

/// A telemetry subscription on its own connection.
pub async fn subscribe(ch: Channel, rate_hz: f64) -> Streaming<pb::TelemetrySample> {
    within(
        Duration::from_secs(3),
        "subscribe",
        TelemetryClient::new(ch).subscribe(pb::SubscribeRequest {
            rate_hz,
            max_lag_ms: None,
        }),
    )
    .await
    .expect("subscribe")
    .into_inner()
}

/// The wall clock now, in ns since the Unix epoch (what `wall_time_unix_ns` holds).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock after 1970")
        .as_nanos() as u64
}

/// A scratch directory removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let p = std::env::temp_dir().join(format!(
            "tworotor-test-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&p).expect("mkdir temp");
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Reads samples until `pred` holds (at most `max` samples); returns that sample.
pub async fn wait_sample(
    tel: &mut Streaming<pb::TelemetrySample>,
    max: usize,
    what: &str,
    pred: impl Fn(&pb::TelemetrySample) -> bool,
) -> pb::TelemetrySample {
    for _ in 0..max {
        let s = next(tel, Duration::from_secs(2)).await;
        if pred(&s) {
            return s;
        }
    }
    panic!("no sample satisfied {what} within {max} samples");
}

/// A `tworotor serve` process that is killed (and reaped) when dropped, so a test that panics
/// leaves no server behind holding its port, its rig link or its parent's file descriptors.
#[derive(Debug)]
pub struct ServeChild(pub std::process::Child);

impl std::ops::Deref for ServeChild {
    type Target = std::process::Child;
    fn deref(&self) -> &std::process::Child {
        &self.0
    }
}

impl std::ops::DerefMut for ServeChild {
    fn deref_mut(&mut self) -> &mut std::process::Child {
        &mut self.0
    }
}

impl Drop for ServeChild {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Starts `tworotor serve --listen 127.0.0.1:0 ARGS...` as a process; returns it and the address
/// it printed. Its stdout is drained in the background so the pipe never fills.
pub fn serve_process<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> (ServeChild, String) {
    serve_process_with(args, std::process::Stdio::null(), None)
}

/// [`serve_process`] with its stderr (the audit lines, reload reports) written to `log`.
pub fn serve_logged<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    log: &std::path::Path,
) -> (ServeChild, String) {
    let f = std::fs::File::create(log).expect("log file");
    serve_process_with(args, f.into(), None)
}

/// [`serve_logged`], started under the open-file limits `(soft, hard)` (as `ulimit -Sn` /
/// `-Hn` would start it).
pub fn serve_limited<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    log: &std::path::Path,
    nofile: (u64, u64),
) -> (ServeChild, String) {
    let f = std::fs::File::create(log).expect("log file");
    serve_process_with(args, f.into(), Some(nofile))
}

fn serve_process_with<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    stderr: std::process::Stdio,
    nofile: Option<(u64, u64)>,
) -> (ServeChild, String) {
    use std::io::{BufRead, BufReader};
    use std::os::unix::process::CommandExt;
    use std::process::{Command, Stdio};
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tworotor"));
    cmd.args(["serve", "--listen", "127.0.0.1:0"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(stderr);
    if let Some((soft, hard)) = nofile {
        // SAFETY: between fork and exec the closure only calls setrlimit(2), which is
        // async-signal-safe, on a struct on its own stack.
        unsafe {
            cmd.pre_exec(move || {
                let l = libc::rlimit {
                    rlim_cur: soft,
                    rlim_max: hard,
                };
                if libc::setrlimit(libc::RLIMIT_NOFILE, &l) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
    }
    // Wrapped at once: a panic while reading the address below still kills it.
    let mut c = ServeChild(cmd.spawn().expect("spawn serve"));
    let mut lines = BufReader::new(c.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("a line").expect("utf8");
    let addr = first
        .split("listening on ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .expect("address")
        .to_string();
    std::thread::spawn(move || for _ in lines {});
    (c, addr)
}
