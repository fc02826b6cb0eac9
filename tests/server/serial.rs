//! The server on the serial rig, against the firmware emulator binary on a pty: calibration,
//! flying a step, link faults reported through status and telemetry with the motors safe, arming
//! refused while the link is down, reconnection, and the emulator's watchdog when the host dies.

use crate::support::*;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tonic::Code;
use tworotor_rig::calib::Calibration;
use tworotor_server::RigSpec;
use tworotor_server::pb;

/// The emulator binary with its JSON-lines events collected.
struct Emu {
    child: Child,
    events: Arc<Mutex<Vec<serde_json::Value>>>,
    control: PathBuf,
}

impl Emu {
    fn spawn(dir: &Path, hardware: Option<&Path>) -> (Emu, PathBuf) {
        let link = dir.join("ttyRIG");
        let control = dir.join("faults.txt");
        std::fs::write(&control, "").expect("control file");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_tworotor"));
        cmd.arg("firmware-emulator")
            .arg("--link")
            .arg(&link)
            .arg("--control")
            .arg(&control);
        if let Some(h) = hardware {
            cmd.arg("--hardware").arg(h);
        }
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn emulator");
        let out = child.stdout.take().expect("stdout");
        let events = Arc::new(Mutex::new(Vec::new()));
        let ev = events.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) {
                    ev.lock().expect("events").push(v);
                }
            }
        });
        let t_end = Instant::now() + Duration::from_secs(5);
        while std::fs::symlink_metadata(&link).is_err() {
            assert!(
                Instant::now() < t_end,
                "the emulator never created its link"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        (
            Emu {
                child,
                events,
                control,
            },
            link,
        )
    }

    fn inject(&self, cmd: &str) {
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.control)
            .expect("control");
        writeln!(f, "{cmd}").expect("write");
    }

    /// The wall time (unix ms) of the first event containing `what` after `after_ms`.
    async fn wait_event(&self, what: &str, after_ms: f64, d: Duration) -> f64 {
        let t_end = Instant::now() + d;
        loop {
            if let Some(t) = self.events.lock().expect("events").iter().find_map(|v| {
                let t = v["unix_ms"].as_f64()?;
                (v["event"].as_str()?.contains(what) && t >= after_ms).then_some(t)
            }) {
                return t;
            }
            assert!(
                Instant::now() < t_end,
                "no emulator event '{what}' within {d:?}: {:?}",
                self.events.lock().expect("events")
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
}

impl Drop for Emu {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

fn unix_ms() -> f64 {
    unix_ns() as f64 / 1e6
}

fn serial_opts(link: &Path, cal: &Path) -> tworotor_server::ServeOptions {
    let mut o = opts(2.0);
    o.rig = RigSpec::Serial {
        device: link.to_path_buf().into(),
        calibration: Some(cal.to_path_buf()),
        // More room than the defaults so that a loaded machine does not fake a fault.
        link: tworotor_rig::serial::SerialConfig {
            reply_timeout: Duration::from_millis(200),
            watchdog_ms: 400,
            ..Default::default()
        },
    };
    o.lease_timeout = Duration::from_millis(1000);
    o
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_on_the_emulator_calibrate_fly_fault_reconnect() {
    let _serial = exclusive().await;
    let dir = TempDir::new("serial-serve");
    // The emulated hardware's true offsets differ from the nominal file the server starts with.
    let mut truth = Calibration::default();
    truth.gyro.offset = 37.0;
    truth.accelerometer.offset_x = 55.0;
    truth.accelerometer.offset_z = -23.0;
    let hw = dir.0.join("hardware.toml");
    truth.save(&hw).expect("hardware");
    let cal = dir.0.join("rig.toml");
    Calibration::default().save(&cal).expect("cal");
    let (emu, link) = Emu::spawn(&dir.0, Some(&hw));
    let srv = Srv::start(serial_opts(&link, &cal)).await;
    let s = wait_status(&srv, Duration::from_secs(5), "link up", |s| {
        s.link.as_ref().is_some_and(|l| l.connected) && s.rig_healthy
    })
    .await;
    assert!(s.rig.starts_with("serial:"), "{}", s.rig);
    let (lease, _hb) = acquire(&srv, "serial-test").await;

    // Calibration at standstill finds the hardware's offsets and writes them back.
    let c = srv
        .session()
        .calibrate(with_lease(
            pb::CalibrateRequest {
                duration_s: 6.0,
                write: true,
            },
            &lease,
        ))
        .await
        .expect("calibrate")
        .into_inner();
    // Noise: 1.85 deg rms on the accelerometer is ~32 counts per frame and 1.1 deg/s on the gyro
    // ~22 counts; over 247 frames the means are good to ~2 and ~1.4 counts (1 sigma).
    assert!(c.frames >= 240, "{c:?}");
    assert!((c.gyro_offset - 37.0).abs() < 7.0, "{c:?}");
    assert!((c.accel_offset_x - 55.0).abs() < 10.0, "{c:?}");
    assert!((c.accel_offset_z + 23.0).abs() < 10.0, "{c:?}");
    assert_eq!(c.old_gyro_offset, 0.0);
    assert_eq!(c.written_to, cal.display().to_string());
    let back = Calibration::load(&cal).expect("written file");
    assert_eq!(back.gyro.offset, c.gyro_offset);
    // Calibrating while armed is refused.

    // Fly a step over the link.
    arm(&srv, &lease).await;
    let e = srv
        .session()
        .calibrate(with_lease(pb::CalibrateRequest::default(), &lease))
        .await;
    expect_err(e, Code::FailedPrecondition, &["Disarmed"]);
    srv.attitude()
        .set_setpoint(with_lease(
            pb::SetpointRequest {
                theta_ref_deg: 10.0,
                ttl_ms: 0,
            },
            &lease,
        ))
        .await
        .expect("setpoint");
    wait_status(&srv, Duration::from_secs(10), "theta near 10 deg", |s| {
        (s.theta_deg - 10.0).abs() < 2.0
    })
    .await;

    // A corrupt frame: disarmed with the cause, telemetry says the readings were not trusted,
    // and the emulator's motors go safe.
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    let t_fault = unix_ms();
    emu.inject("corrupt 1");
    let s = wait_status(&srv, Duration::from_secs(3), "disarmed by the fault", |s| {
        s.safety == pb::SafetyState::Disarmed as i32
    })
    .await;
    assert!(
        s.latched_cause.contains("corrupt frame"),
        "{}",
        s.latched_cause
    );
    assert!(
        s.link.as_ref().is_some_and(|l| l.corrupt_frames >= 1),
        "{s:?}"
    );
    let t_safe = emu
        .wait_event("disarmed", t_fault, Duration::from_secs(2))
        .await;
    eprintln!(
        "corrupt frame: emulator motors safe {:.1} ms after the injection",
        t_safe - t_fault
    );
    // Within the control-file poll (20 ms), one period (12 ms at time scale 2) and scheduling.
    assert!(t_safe - t_fault < 500.0, "{}", t_safe - t_fault);
    let unhealthy = within(Duration::from_secs(2), "an unhealthy sample", async {
        loop {
            let x = next(&mut tel, Duration::from_secs(2)).await;
            if !x.rig_healthy {
                break x;
            }
        }
    })
    .await;
    assert_eq!(unhealthy.safety, pb::SafetyState::Disarmed as i32);

    // Healthy again after the bad frame (and the sequence gap it leaves); re-arming is
    // explicit and works.
    wait_status(&srv, Duration::from_secs(3), "healthy again", |s| {
        s.rig_healthy
    })
    .await;
    arm(&srv, &lease).await;
    // Disconnect: the link goes down, arming answers UNAVAILABLE, and it comes back by itself.
    emu.inject("disconnect 1500");
    let s = wait_status(&srv, Duration::from_secs(3), "link down", |s| {
        s.link.as_ref().is_some_and(|l| !l.connected)
    })
    .await;
    assert_eq!(s.safety, pb::SafetyState::Disarmed as i32);
    assert!(s.latched_cause.contains("serial"), "{}", s.latched_cause);
    let e = srv.session().arm(with_lease(pb::Empty {}, &lease)).await;
    expect_err(e, Code::Unavailable, &["link"]);
    let s = wait_status(&srv, Duration::from_secs(6), "link back", |s| {
        s.link
            .as_ref()
            .is_some_and(|l| l.connected && l.reconnects == 1)
            && s.rig_healthy
    })
    .await;
    assert_eq!(
        s.safety,
        pb::SafetyState::Disarmed as i32,
        "re-arming is explicit"
    );
    arm(&srv, &lease).await;
    let l = status(&srv).await.link.expect("link");
    assert!(l.rtt_p50_us > 0.0 && l.frames_rx > 100, "{l:?}");
    eprintln!(
        "link: rtt p50 {:.0} us, max {:.0} us, {} frames, {} lost, {} corrupt, {} timeouts",
        l.rtt_p50_us, l.rtt_max_us, l.frames_rx, l.frames_lost, l.corrupt_frames, l.timeouts
    );
    srv.stop().await;
    drop(emu);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killing_the_server_trips_the_emulator_watchdog() {
    let _serial = exclusive().await;
    let dir = TempDir::new("serial-kill");
    let (emu, link) = Emu::spawn(&dir.0, None);
    // The default link: 100 ms watchdog per PWM frame.
    let (mut server, addr) = serve_process(&[
        "--lease-timeout-ms".to_string(),
        "1000".into(),
        "--rig".into(),
        format!("serial:{}", link.display()),
    ]);
    let ch = connect(&format!("http://{addr}")).await;
    let mut session = SessionClient::new(ch.clone());
    let (lease, _, _hb) = acquire_on(&ch, "kill-test").await;
    let t_end = Instant::now() + Duration::from_secs(5);
    loop {
        match session.arm(with_lease(pb::Empty {}, &lease)).await {
            Ok(_) => break,
            Err(e) => {
                assert!(Instant::now() < t_end, "never armed: {e:?}");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
    emu.wait_event("armed", 0.0, Duration::from_secs(2)).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t_kill = unix_ms();
    let st = Command::new("kill")
        .args(["-KILL", &server.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    let _ = server.wait();
    let t_trip = emu
        .wait_event(
            "watchdog: motors safe",
            t_kill - 200.0,
            Duration::from_secs(3),
        )
        .await;
    let dt = t_trip - t_kill;
    eprintln!(
        "host SIGKILL: emulator watchdog cut the motors {dt:.1} ms after the kill (watchdog 100 ms)"
    );
    // The last PWM frame left at most one period (24.3 ms) before the kill, and the watchdog
    // fires 100 ms after it; slack for scheduling on a loaded machine.
    assert!(dt >= 100.0 - 24.3 - 5.0, "watchdog too early: {dt} ms");
    assert!(dt <= 100.0 + 250.0, "watchdog too late: {dt} ms");
    drop(emu);
}

/// A calibration whose motors differ from the core's defaults (0..100 around 50).
fn off_centre_calibration(dir: &Path) -> PathBuf {
    let mut c = Calibration::default();
    c.motors.pwm_min = 10.0;
    c.motors.pwm_max = 90.0;
    c.motors.u_nom = 42.0;
    let p = dir.join("rig.toml");
    c.save(&p).expect("cal");
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_controller_flies_at_the_calibrated_u_nom() {
    let _serial = exclusive().await;
    let dir = TempDir::new("serial-unom");
    let cal = off_centre_calibration(&dir.0);
    // The emulated hardware maps duties back onto the same PWM range.
    let (emu, link) = Emu::spawn(&dir.0, Some(&cal));
    let srv = Srv::start(serial_opts(&link, &cal)).await;
    wait_status(&srv, Duration::from_secs(5), "link up", |s| {
        s.link.as_ref().is_some_and(|l| l.connected) && s.rig_healthy
    })
    .await;
    let (lease, _hb) = acquire(&srv, "unom-test").await;
    let mut tel = subscribe(srv.new_channel().await, 0.0).await;
    arm(&srv, &lease).await;
    // u_R = u_nom + u and u_L = u_nom - u: their mean is the operating point, whatever the
    // error, as long as neither motor is at its limit (|u| < 32 here).
    for _ in 0..20 {
        let s = wait_sample(&mut tel, 200, "an armed sample", |s| {
            s.safety == pb::SafetyState::Armed as i32
        })
        .await;
        let mean = (s.u_r + s.u_l) / 2.0;
        assert!(s.u.abs() < 32.0, "{s:?}");
        assert!(
            (mean - 42.0).abs() < 1e-9,
            "motors around {mean}, not 42: {s:?}"
        );
        assert!((s.u_r - 42.0 - s.u).abs() < 1e-9, "{s:?}");
    }
    // Status.link's timing from the MCU's clock: the MCU samples once per loop period (24.3 ms
    // of rig time at time scale 2: 12.15 ms of wall time), and the one-way estimates split the
    // round trip.
    let l = status(&srv).await.link.expect("link");
    eprintln!("link timing: {l:?}");
    assert!((l.mcu_period_us - 12_150.0).abs() < 2_000.0, "{l:?}");
    assert!(l.mcu_period_jitter_us.is_finite() && l.mcu_period_jitter_us >= 0.0);
    assert!(
        l.uplink_latency_us > 0.0 && l.downlink_latency_us > 0.0,
        "{l:?}"
    );
    assert!(
        l.uplink_latency_us + l.downlink_latency_us < 2.0 * l.rtt_p50_us + 1_000.0,
        "{l:?}"
    );
    assert_eq!(l.not_armed_frames, 0);
    srv.stop().await;
    drop(emu);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fault_while_disarmed_is_latched_until_the_next_arm_and_counted_once() {
    let _serial = exclusive().await;
    let dir = TempDir::new("serial-latch");
    let cal = dir.0.join("rig.toml");
    Calibration::default().save(&cal).expect("cal");
    let (emu, link) = Emu::spawn(&dir.0, None);
    let srv = Srv::start(serial_opts(&link, &cal)).await;
    wait_status(&srv, Duration::from_secs(5), "link up", |s| {
        s.link.as_ref().is_some_and(|l| l.connected) && s.rig_healthy
    })
    .await;
    let (lease, _hb) = acquire(&srv, "latch-test").await;
    let s = status(&srv).await;
    assert_eq!(s.safety, pb::SafetyState::Disarmed as i32);
    assert!(s.latched_cause.is_empty(), "{s:?}");
    emu.inject("corrupt 1");
    let s = wait_status(&srv, Duration::from_secs(3), "the fault latched", |s| {
        !s.latched_cause.is_empty()
    })
    .await;
    assert!(
        s.latched_cause.contains("corrupt frame"),
        "{}",
        s.latched_cause
    );
    // Still there many periods later, with the link healthy again and the rig still disarmed.
    tokio::time::sleep(Duration::from_millis(400)).await;
    let s = wait_status(&srv, Duration::from_secs(3), "healthy again", |s| {
        s.rig_healthy
    })
    .await;
    assert_eq!(s.safety, pb::SafetyState::Disarmed as i32);
    assert!(
        s.latched_cause.contains("corrupt frame"),
        "{}",
        s.latched_cause
    );
    // One corrupt frame counts once: as corrupt, not also as a lost frame.
    let l = s.link.expect("link");
    assert_eq!((l.corrupt_frames, l.frames_lost), (1, 0), "{l:?}");
    // Arming clears it, as it clears every latched cause.
    let s = arm(&srv, &lease).await;
    assert!(s.latched_cause.is_empty(), "{s:?}");
    srv.stop().await;
    drop(emu);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_handshake_warns_that_the_encoder_offset_assumes_the_rest_stop() {
    let _serial = exclusive().await;
    let dir = TempDir::new("serial-reset-offset");
    let mut c = Calibration::default();
    c.encoder.offset = 250.0;
    let cal = dir.0.join("rig.toml");
    c.save(&cal).expect("cal");
    let (emu, link) = Emu::spawn(&dir.0, None);
    let mut srv = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(["serve", "--listen", "127.0.0.1:0", "--rig"])
        .arg(format!("serial:{}", link.display()))
        .arg("--calibration")
        .arg(&cal)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn serve");
    let err = srv.stderr.take().expect("stderr");
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let sink = lines.clone();
    std::thread::spawn(move || {
        for l in BufReader::new(err).lines().map_while(Result::ok) {
            sink.lock().expect("lines").push(l);
        }
    });
    let warned = |lines: &Arc<Mutex<Vec<String>>>| {
        lines
            .lock()
            .expect("lines")
            .iter()
            .find(|l| l.contains("new handshake"))
            .cloned()
    };
    // The first handshake is the session the calibration was made for: no warning.
    emu.wait_event("hello", 0.0, Duration::from_secs(10)).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(warned(&lines), None);
    emu.inject("reset");
    let t_end = Instant::now() + Duration::from_secs(10);
    let line = loop {
        if let Some(l) = warned(&lines) {
            break l;
        }
        assert!(
            Instant::now() < t_end,
            "no warning after the MCU reset: {:?}",
            lines.lock().expect("lines")
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    for part in ["250 counts", "rest stop", "calibrate --level"] {
        assert!(line.contains(part), "{part:?} missing from: {line}");
    }
    let _ = srv.kill();
    let _ = srv.wait();
    drop(emu);
}
