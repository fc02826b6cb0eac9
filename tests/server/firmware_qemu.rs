//! The compiled Cortex-M firmware (firmware/qemu, the firmware core on QEMU's lm3s6965evb with
//! the rig simulated on the MCU) end to end, as `bash scripts/firmware.sh qemu LINK` runs it:
//! `tworotor calibrate` and the server fly the paper's steps over it close to the simulated rig;
//! the firmware's watchdog cuts the motors after the server is SIGKILLed; injected corrupt frames
//! are refused and counted by the firmware; a firmware panic leaves both ESC outputs off.
//! Needs `bash scripts/firmware.sh build` and qemu-system-arm first (scripts/test.sh does both).

use crate::support::*;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tworotor_rig::wire::{self, Deframer, Frame, HostMsg, McuMsg, fault};
use tworotor_server::RigSpec;
use tworotor_server::pb;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `scripts/firmware.sh qemu LINK`, with its console lines collected.
struct Qemu {
    child: Child,
    stdin: ChildStdin,
    console: Arc<Mutex<Vec<(Instant, String)>>>,
}

impl Qemu {
    fn spawn(link: &Path) -> Qemu {
        let elf =
            root().join("target/firmware-qemu/thumbv7m-none-eabi/release/tworotor-firmware-qemu");
        assert!(
            elf.exists(),
            "{} missing: run `bash scripts/firmware.sh build` first",
            elf.display()
        );
        let mut child = Command::new("bash")
            .arg(root().join("scripts/firmware.sh"))
            .arg("qemu")
            .arg(link)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn firmware.sh qemu");
        let stdin = child.stdin.take().expect("stdin");
        let out = child.stdout.take().expect("stdout");
        let console = Arc::new(Mutex::new(Vec::new()));
        let c = console.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                eprintln!("qemu console: {line}");
                c.lock().expect("console").push((Instant::now(), line));
            }
        });
        let t_end = Instant::now() + Duration::from_secs(20);
        while std::fs::read_link(link).is_err() {
            assert!(
                Instant::now() < t_end,
                "firmware.sh never made {}",
                link.display()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Qemu {
            child,
            stdin,
            console,
        }
    }

    /// The first console line after `after` containing `what`, and when it came.
    fn wait_line(&self, what: &str, after: Instant, d: Duration) -> (Instant, String) {
        let t_end = Instant::now() + d;
        loop {
            if let Some(l) = self
                .console
                .lock()
                .expect("console")
                .iter()
                .find(|(t, l)| *t >= after && l.contains(what))
            {
                return l.clone();
            }
            assert!(
                Instant::now() < t_end,
                "no console line '{what}' within {d:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// One field of the console's `stats` line (`name=value`, or `name=R,L` for the ESCs), as
    /// its comma-separated numbers.
    fn stat_values(&mut self, name: &str) -> Vec<i64> {
        let t = Instant::now();
        writeln!(self.stdin, "stats").expect("console write");
        let (_, l) = self.wait_line("stats ", t, Duration::from_secs(5));
        let v = l
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(name)?.strip_prefix('='))
            .unwrap_or_else(|| panic!("no counter {name} in {l}"));
        v.split(',')
            .map(|x| x.parse().unwrap_or_else(|_| panic!("{name}={v} in {l}")))
            .collect()
    }

    fn stat(&mut self, name: &str) -> i64 {
        match self.stat_values(name)[..] {
            [v] => v,
            ref vs => panic!("{name}: one number expected, got {vs:?}"),
        }
    }

    /// The two ESC outputs (right, left) the firmware holds now.
    fn esc(&mut self) -> [i64; 2] {
        match self.stat_values("esc")[..] {
            [r, l] => [r, l],
            ref vs => panic!("esc: two numbers expected, got {vs:?}"),
        }
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

/// Runs the paper's sequence and returns the per-step summaries.
async fn fly_paper(srv: &Srv, lease: &str) -> Vec<pb::StepSummary> {
    arm(srv, lease).await;
    let mut s = srv
        .attitude()
        .run_sequence(with_lease(
            pb::SequenceRequest {
                paper: true,
                steps: vec![],
                progress_rate_hz: 5.0,
            },
            lease,
        ))
        .await
        .expect("run_sequence")
        .into_inner();
    let mut out = Vec::new();
    while let Some(p) = within(Duration::from_secs(60), "sequence progress", s.message())
        .await
        .expect("progress")
    {
        if let Some(x) = p.summary {
            out.push(x);
        }
        if p.done {
            break;
        }
    }
    out
}

/// A raw host on the link, for what the server never sends (corrupt frames).
struct RawHost {
    f: std::fs::File,
    d: Deframer,
}

impl RawHost {
    fn open(link: &Path) -> RawHost {
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(link)
            .expect("open link");
        // SAFETY: a termios call on a descriptor we own; the struct is plain data.
        unsafe {
            use std::os::fd::AsRawFd;
            let mut t: libc::termios = std::mem::zeroed();
            assert_eq!(libc::tcgetattr(f.as_raw_fd(), &mut t), 0);
            libc::cfmakeraw(&mut t);
            t.c_cc[libc::VMIN] = 0;
            t.c_cc[libc::VTIME] = 1;
            assert_eq!(libc::tcsetattr(f.as_raw_fd(), libc::TCSANOW, &t), 0);
        }
        RawHost {
            f,
            d: Deframer::new(),
        }
    }

    fn send(&mut self, bytes: &[u8]) {
        self.f.write_all(bytes).expect("write link");
    }

    fn frames(&mut self, d: Duration) -> Vec<Frame<McuMsg>> {
        let t_end = Instant::now() + d;
        let mut out = Vec::new();
        let mut buf = [0u8; 256];
        while Instant::now() < t_end {
            let n = self.f.read(&mut buf).unwrap_or(0);
            self.d.push::<McuMsg>(&buf[..n], |r| {
                if let Ok(f) = r {
                    out.push(f);
                }
            });
        }
        out
    }

    /// The sensor frame acking `ack`, as soon as it arrives (within `d`).
    fn reply(&mut self, ack: u16, d: Duration) -> wire::SensorFrame {
        let t_end = Instant::now() + d;
        let mut buf = [0u8; 256];
        let mut got = None;
        while got.is_none() {
            assert!(
                Instant::now() < t_end,
                "no sensor frame acking {ack} within {d:?}"
            );
            let n = self.f.read(&mut buf).unwrap_or(0);
            self.d.push::<McuMsg>(&buf[..n], |r| {
                if let Ok(Frame {
                    msg: McuMsg::Sensor(s),
                    ..
                }) = r
                    && s.ack == ack
                {
                    got = Some(s);
                }
            });
        }
        got.expect("loop ends with a frame")
    }

    /// Says Hello until the firmware answers (QEMU notices a newly opened pty within ~1 s).
    fn hello(&mut self) {
        let t_end = Instant::now() + Duration::from_secs(10);
        loop {
            self.send(&[0, 0]);
            self.send(&wire::encode(0, &HostMsg::Hello { version: 1 }));
            if self
                .frames(Duration::from_millis(300))
                .iter()
                .any(|f| matches!(f.msg, McuMsg::Hello { .. }))
            {
                return;
            }
            assert!(Instant::now() < t_end, "the firmware never answered Hello");
        }
    }
}

fn sensor(f: &[Frame<McuMsg>]) -> wire::SensorFrame {
    match f.last().map(|f| &f.msg) {
        Some(McuMsg::Sensor(s)) => *s,
        other => panic!("no sensor frame: {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_firmware_under_qemu_flies_trips_refuses_and_panics_safe() {
    let _serial = exclusive().await;
    let dir = TempDir::new("firmware-qemu");
    let link = dir.0.join("ttyQEMU");
    let mut q = Qemu::spawn(&link);
    q.wait_line(
        "firmware up",
        Instant::now() - Duration::from_secs(60),
        Duration::from_secs(10),
    );

    // 1. `tworotor calibrate --init --write` over the firmware, as an operator runs it.
    // Here and in the flight: a 200 ms reply timeout and a 400 ms watchdog, not the defaults
    // (50 ms, 100 ms). QEMU emulates the MCU in a host thread, and on this loaded, shared
    // machine it answers a Pwm now and then more than 50 ms late (a timeout would disarm the
    // flight); the host refuses a watchdog not above its reply timeout and two periods, so the
    // watchdog grows with it (and stays under the firmware's 1000 ms maximum).
    let cal = dir.0.join("rig.toml");
    let st = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(["calibrate", "--device"])
        .arg(&link)
        .arg("--calibration")
        .arg(&cal)
        .args([
            "--init",
            "--write",
            "--reply-timeout-ms",
            "200",
            "--watchdog-ms",
            "400",
        ])
        .status()
        .expect("calibrate");
    assert!(st.success(), "calibrate failed");
    assert!(cal.exists());

    // 2. The paper's steps over the firmware, against the simulated rig in this run.
    let mut o = opts(2.0);
    o.rig = RigSpec::Serial {
        device: link.clone().into(),
        calibration: Some(cal.clone()),
        link: tworotor_rig::serial::SerialConfig {
            reply_timeout: Duration::from_millis(200),
            watchdog_ms: 400,
            ..Default::default()
        },
    };
    let srv = Srv::start(o).await;
    wait_status(&srv, Duration::from_secs(10), "link up", |s| {
        s.link.as_ref().is_some_and(|l| l.connected) && s.rig_healthy
    })
    .await;
    let (lease, hb) = acquire(&srv, "qemu-fly").await;
    let fw = fly_paper(&srv, &lease).await;
    let l = status(&srv).await.link.expect("link");
    eprintln!(
        "qemu link: firmware {:?}, rtt p50 {:.0} us, max {:.0} us, {} frames, {} lost, {} corrupt, {} timeouts",
        l.firmware,
        l.rtt_p50_us,
        l.rtt_max_us,
        l.frames_rx,
        l.frames_lost,
        l.corrupt_frames,
        l.timeouts
    );
    assert!(l.firmware.contains("qemu-lm3s6965"), "{l:?}");
    assert_eq!((l.frames_lost, l.corrupt_frames), (0, 0), "{l:?}");
    drop(hb);
    srv.stop().await;
    let sim = Srv::start(opts(2.0)).await;
    let (lease, hb) = acquire(&sim, "sim-fly").await;
    let base = fly_paper(&sim, &lease).await;
    drop(hb);
    sim.stop().await;
    // The settle step from wherever the bar rests, then 0, -15, 0, 15, 0 deg.
    assert_eq!(fw.len(), 5, "{fw:?}");
    assert_eq!(base.len(), 5, "{base:?}");
    for (f, b) in fw.iter().zip(&base) {
        eprintln!(
            "step {} {}->{} deg: overshoot {:.1} % (sim {:.1} %), settling {:.2} s (sim {:.2} s), steady-state error {:.2} deg (sim {:.2})",
            f.step,
            f.from_deg,
            f.to_deg,
            f.overshoot_pct,
            b.overshoot_pct,
            f.settling_time_s,
            b.settling_time_s,
            f.steady_state_error_deg,
            b.steady_state_error_deg
        );
    }
    for (f, b) in fw.iter().zip(&base).skip(1) {
        assert_eq!((f.from_deg, f.to_deg), (b.from_deg, b.to_deg));
        // The tolerance: overshoot within 12 percentage points and steady-state error within
        // 1 deg of the simulated rig's, step by step (docs/firmware.md says why).
        // The same plant and sensor model, the same estimator and controller: only the noise
        // draws differ (the MCU's xorshift vs the host's generator, and where in its stream the
        // firmware is when the sequence starts). The accelerometer's noise is 1.85 deg rms per
        // sample; over the peak of a 15 deg step it moves the overshoot by a few percentage
        // points (the runs here differed by 0 to 7.0 points) and the steady-state error by a
        // few tenths of a degree (0.1 to 0.45 deg).
        assert!(
            (f.overshoot_pct - b.overshoot_pct).abs() < 12.0,
            "overshoot {} vs {}",
            f.overshoot_pct,
            b.overshoot_pct
        );
        assert!(
            (f.steady_state_error_deg - b.steady_state_error_deg).abs() < 1.0,
            "steady-state error {} vs {}",
            f.steady_state_error_deg,
            b.steady_state_error_deg
        );
    }

    // 3. The server SIGKILLed while armed: the firmware's watchdog (100 ms) cuts the motors.
    let trips = q.stat("watchdog_trips");
    let (mut server, addr) = serve_process(&[
        "--lease-timeout-ms".to_string(),
        "1000".into(),
        "--rig".into(),
        format!("serial:{}", link.display()),
        "--calibration".into(),
        cal.display().to_string(),
    ]);
    let ch = connect(&format!("http://{addr}")).await;
    let mut session = pb::session_client::SessionClient::new(ch.clone());
    let lease = session
        .acquire_control(pb::AcquireControlRequest {
            client_name: "kill-test".into(),
            takeover: false,
        })
        .await
        .expect("lease")
        .into_inner()
        .lease_id;
    let _hb = Heartbeat::spawn(ch.clone(), lease.clone(), Duration::from_millis(40));
    let t_end = Instant::now() + Duration::from_secs(15);
    loop {
        match session.arm(with_lease(pb::Empty {}, &lease)).await {
            Ok(_) => break,
            Err(e) => {
                assert!(Instant::now() < t_end, "never armed: {e:?}");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let t_kill = Instant::now();
    assert!(
        Command::new("kill")
            .args(["-KILL", &server.id().to_string()])
            .status()
            .expect("kill")
            .success()
    );
    let _ = server.wait();
    let (t_trip, line) = q.wait_line("watchdog: motors off", t_kill, Duration::from_secs(3));
    let num = |key: &str| -> f64 {
        line.split(key)
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no '{key}' in {line}"))
    };
    let (since_us, deadline_us) = (num("motors off "), num("(deadline "));
    let wall_ms = (t_trip - t_kill).as_secs_f64() * 1e3;
    eprintln!(
        "server SIGKILL: firmware watchdog cut the motors {since_us} us after the last Pwm (deadline {deadline_us} us), {wall_ms:.1} ms after the kill"
    );
    assert_eq!(deadline_us, 100_000.0);
    // On the MCU's clock: the deadline plus at most one period (24.3 ms) of polling latency.
    assert!(since_us <= deadline_us + 24_300.0, "{since_us} us");
    // On the wall clock: the last Pwm left at most one period before the kill; slack for the
    // console pipe on a loaded machine.
    assert!(wall_ms <= 100.0 + 24.3 + 200.0, "{wall_ms} ms");
    assert_eq!(q.stat("watchdog_trips"), trips + 1);
    assert_eq!(q.esc(), [0, 0]);

    // 4. Corrupt frames are refused and counted by the firmware.
    let corrupt = q.stat("corrupt");
    let mut h = RawHost::open(&link);
    h.hello();
    for i in 0..3u8 {
        let mut f = wire::encode(
            1 + u16::from(i),
            &HostMsg::Pwm {
                right: 0,
                left: 0,
                watchdog_ms: 100,
            },
        );
        let k = f.len() / 2;
        f[k] = if f[k] == 0x01 { 0x03 } else { f[k] ^ 0x01 };
        h.send(&f);
    }
    assert!(
        h.frames(Duration::from_millis(300)).is_empty(),
        "a corrupt frame was answered"
    );
    h.send(&wire::encode(
        4,
        &HostMsg::Pwm {
            right: 0,
            left: 0,
            watchdog_ms: 100,
        },
    ));
    let s = sensor(&h.frames(Duration::from_millis(300)));
    assert_eq!(s.ack, 4);
    assert_eq!(s.faults, fault::RX_CORRUPT | fault::RX_SEQ_GAP, "{s:?}");
    assert_eq!(q.stat("corrupt"), corrupt + 3);

    // 5. A long watchdog is clamped to the firmware's maximum (1000 ms) and flagged.
    let t_arm = Instant::now();
    h.send(&wire::encode(5, &HostMsg::Arm));
    h.send(&wire::encode(
        6,
        &HostMsg::Pwm {
            right: 30000,
            left: 31000,
            watchdog_ms: 60000,
        },
    ));
    let s = sensor(&h.frames(Duration::from_millis(300)));
    assert_eq!((s.motor_r, s.motor_l), (30000, 31000));
    assert_eq!(s.faults, fault::DUTY_CLAMPED, "{s:?}");
    let (t_trip, line) = q.wait_line("watchdog: motors off", t_arm, Duration::from_secs(5));
    assert!(line.ends_with("(deadline 1000000 us)"), "{line}");
    let wall_ms = (t_trip - t_arm).as_secs_f64() * 1e3;
    eprintln!("a 60 s watchdog clamped: {line}, {wall_ms:.0} ms after the Arm");
    assert_eq!(q.esc(), [0, 0]);

    // 6. A panic while the motors run leaves both ESC outputs off. The motors run on the longest
    // deadline the firmware takes (1000 ms, refreshed just before the panic), so that the panic,
    // not the watchdog, is what must stop them: no watchdog line may come between.
    let t_drive = Instant::now();
    h.send(&wire::encode(7, &HostMsg::Arm));
    let drive = HostMsg::Pwm {
        right: 30000,
        left: 31000,
        watchdog_ms: 1000,
    };
    h.send(&wire::encode(8, &drive));
    let s = h.reply(8, Duration::from_secs(2));
    assert_eq!((s.motor_r, s.motor_l, s.faults), (30000, 31000, 0), "{s:?}");
    assert_eq!(q.esc(), [30000, 31000]);
    // The refresh, answered with the motors still running, then at once the panic.
    h.send(&wire::encode(9, &drive));
    let s = h.reply(9, Duration::from_secs(2));
    assert_eq!(
        (s.motor_r, s.motor_l, s.state),
        (30000, 31000, wire::MotorState::Armed),
        "{s:?}"
    );
    let t = Instant::now();
    writeln!(q.stdin, "panic").expect("console");
    let (t_panic, line) = q.wait_line("panic:", t, Duration::from_secs(5));
    assert!(line.ends_with("motors off (esc=0,0)"), "{line}");
    assert!(
        !q.console
            .lock()
            .expect("console")
            .iter()
            .any(|(at, l)| *at >= t_drive && *at <= t_panic && l.contains("watchdog: motors off")),
        "the watchdog, not the panic, stopped the motors"
    );
    // And it stays deaf: nothing answers a Pwm.
    h.send(&wire::encode(
        10,
        &HostMsg::Pwm {
            right: 30000,
            left: 31000,
            watchdog_ms: 100,
        },
    ));
    assert!(h.frames(Duration::from_millis(300)).is_empty());
}
