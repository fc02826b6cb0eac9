//! The compiled Cortex-M firmware (firmware/qemu, the firmware core on QEMU's lm3s6965evb with
//! the rig simulated on the MCU) end to end, as `bash scripts/firmware.sh qemu LINK` runs it:
//! `tworotor calibrate` and the server fly the paper's steps over it close to the simulated rig;
//! the firmware's watchdog cuts the motors after the server is SIGKILLed; injected corrupt frames
//! are refused and counted by the firmware; a firmware panic leaves both ESC outputs off.
//! Needs `bash scripts/firmware.sh build` and qemu-system-arm first (scripts/test.sh does both).

use crate::firmware_support::*;
use crate::support::*;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tworotor_rig::wire::{self, HostMsg, fault};
use tworotor_server::RigSpec;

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
    assert_flight_like_sim("qemu", &fw, &base);

    // 3. The server SIGKILLed while armed: the firmware's watchdog (100 ms) cuts the motors.
    let trips = q.stat("watchdog_trips");
    let (mut server, _hb) = serve_armed(&link, &cal).await;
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
