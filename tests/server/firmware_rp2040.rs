//! The RP2040 image that a lab flashes (firmware/rp2040's UF2), end to end in rp2040js, an emulator
//! of its own chip, as `bash scripts/firmware.sh rp2040-sim LINK` runs it (firmware/rp2040/sim):
//! `tworotor calibrate` over its USB CDC port finds the simulated MPU-6050's offsets and names the
//! firmware; the server flies the paper's steps over it close to the simulated rig; after the
//! server is SIGKILLed the firmware's watchdog puts both ESC pins on 1000 µs pulses within its
//! deadline and the LED shows the latched trip; corrupt frames are refused and counted by the
//! firmware (its counters read out of the emulated RAM, as a debug probe reads them); an MPU-6050
//! that stops answering is a sensor fault, not a hang. Every wait is bounded: a harness that halts
//! (a watchdog reset, an emulator hang) ends the test with the harness's reason.
//! Needs `bash scripts/firmware.sh build` (the image and the plant's .wasm) and `npm ci` in
//! firmware/rp2040/sim (scripts/test.sh does both).

use crate::firmware_support::*;
use crate::support::*;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tworotor_rig::calib::Calibration;
use tworotor_rig::wire::{self, HostMsg, fault};
use tworotor_server::RigSpec;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Emulated seconds per wall second, for the harness and the flight's server alike. The plant
/// beside the chip moves on the emulated clock, so a harness that falls behind the wall clock
/// (rp2040js runs the image at about twice real time on this shared two-core machine, and less
/// when other tests load it) changes the plant's time per control period and with it the flight;
/// at half speed it has four times the headroom. Every figure below is on the MCU's clock or
/// scaled to the wall clock by this.
const SCALE: f64 = 0.5;

/// `scripts/firmware.sh rp2040-sim LINK`, with its events collected.
struct Rp2040Sim {
    child: Child,
    stdin: ChildStdin,
    events: Arc<Mutex<Vec<(Instant, Value)>>>,
}

impl Rp2040Sim {
    fn spawn(link: &Path) -> Rp2040Sim {
        let uf2 = root()
            .join("target/firmware-rp2040/thumbv6m-none-eabi/release/tworotor-firmware-rp2040.uf2");
        assert!(
            uf2.exists(),
            "{} missing: run `bash scripts/firmware.sh build` first",
            uf2.display()
        );
        let plant = root().join("target/wasm32-unknown-unknown/release/tworotor_plant_wasm.wasm");
        assert!(
            plant.exists(),
            "{} missing: run `bash scripts/firmware.sh build` first",
            plant.display()
        );
        let rp2040js = root().join("firmware/rp2040/sim/node_modules/rp2040js");
        assert!(
            rp2040js.exists(),
            "{} missing: run `npm ci` in firmware/rp2040/sim first",
            rp2040js.display()
        );
        let mut child = Command::new("bash")
            .arg(root().join("scripts/firmware.sh"))
            .arg("rp2040-sim")
            .arg(link)
            .args(["--time-scale", &SCALE.to_string()])
            .env("TWOROTOR", env!("CARGO_BIN_EXE_tworotor"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn firmware.sh rp2040-sim");
        let stdin = child.stdin.take().expect("stdin");
        let out = child.stdout.take().expect("stdout");
        let events = Arc::new(Mutex::new(Vec::new()));
        let e = events.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let Ok(v) = serde_json::from_str::<Value>(&line) else {
                    eprintln!("rp2040-sim said: {line}");
                    continue;
                };
                if !matches!(v["event"].as_str(), Some("esc" | "led" | "stats")) {
                    eprintln!("rp2040-sim: {line}");
                }
                e.lock().expect("events").push((Instant::now(), v));
            }
        });
        Rp2040Sim {
            child,
            stdin,
            events,
        }
    }

    /// The first event named `what` after `after` for which `pred` holds, and when it came. The
    /// harness's `end` (it halted) fails the wait at once, with its reason.
    fn wait_event(
        &self,
        what: &str,
        after: Instant,
        d: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> (Instant, Value) {
        let t_end = Instant::now() + d;
        loop {
            {
                let ev = self.events.lock().expect("events");
                if let Some(e) = ev
                    .iter()
                    .find(|(t, v)| *t >= after && v["event"] == what && pred(v))
                {
                    return e.clone();
                }
                if let Some((_, end)) = ev.iter().find(|(_, v)| v["event"] == "end") {
                    panic!("the RP2040 harness ended: {}", end["reason"]);
                }
            }
            if Instant::now() >= t_end {
                // Say what did come, so that a failure shows where the image got to.
                let ev = self.events.lock().expect("events");
                let seen: Vec<&Value> = ev
                    .iter()
                    .filter(|(t, v)| *t >= after && v["event"] == what)
                    .map(|(_, v)| v)
                    .collect();
                let last = &seen[seen.len().saturating_sub(5)..];
                panic!(
                    "no matching '{what}' event within {d:?}: {} such events since, the last {last:?}",
                    seen.len()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Every event named `what` whose emulated time `t_us` lies in `[from_us, to_us)`.
    fn events_between(&self, what: &str, from_us: f64, to_us: f64) -> Vec<Value> {
        self.events
            .lock()
            .expect("events")
            .iter()
            .map(|(_, v)| v)
            .filter(|v| v["event"] == what)
            .filter(|v| {
                v["t_us"]
                    .as_f64()
                    .is_some_and(|t| t >= from_us && t < to_us)
            })
            .cloned()
            .collect()
    }

    fn command(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").expect("harness stdin");
    }

    /// The harness's `stats` now (emulated time, instructions, the firmware's counters, ...).
    fn stats(&mut self) -> Value {
        let t = Instant::now();
        self.command("stats");
        self.wait_event("stats", t, Duration::from_secs(5), |_| true)
            .1
    }

    /// One of the firmware's own counters (firmware/rp2040/src/stats.rs), read out of its RAM.
    fn counter(&mut self, name: &str) -> u64 {
        let s = self.stats();
        s["counters"][name]
            .as_u64()
            .unwrap_or_else(|| panic!("no counter {name} in {s}"))
    }
}

impl Drop for Rp2040Sim {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

/// The ESC pulse widths (right, left) of an `esc` event.
fn esc_us(v: &Value) -> (f64, f64) {
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("no {k} in {v}"));
    (f("right_us"), f("left_us"))
}

/// The LED's rising edges and how long each stayed lit (µs of emulated time), from `led` events.
fn led_pulses(ev: &[Value]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut rise = None;
    for e in ev {
        let t = e["t_us"].as_f64().expect("t_us");
        match (e["on"].as_bool(), rise) {
            (Some(true), _) => rise = Some(t),
            (Some(false), Some(r)) => {
                out.push((r, t - r));
                rise = None;
            }
            _ => {}
        }
    }
    out
}

/// The MPU-6050's scales (±2 g, ±250 deg/s, as the board configures it) in a nominal calibration:
/// what docs/firmware.md's first power-on checklist has an operator set before calibrating.
fn mpu6050_calibration(path: &Path) {
    let mut c = Calibration::default();
    c.accelerometer.scale_x = 16384.0;
    c.accelerometer.scale_z = 16384.0;
    c.gyro.scale = 250.0 / 32768.0;
    c.save(path).expect("write calibration");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rp2040_image_in_its_emulator_flies_trips_refuses_and_reports_a_missing_imu() {
    let _serial = exclusive().await;
    let dir = TempDir::new("firmware-rp2040");
    let link = dir.0.join("ttyPICO");
    let mut sim = Rp2040Sim::spawn(&link);
    let t0 = Instant::now() - Duration::from_secs(60);
    let (_, linked) = sim.wait_event("linked", t0, Duration::from_secs(30), |_| true);
    sim.wait_event("usb", t0, Duration::from_secs(20), |v| {
        v["state"] == "configured"
    });
    assert!(
        std::fs::read_link(&link).is_ok(),
        "no link {}",
        link.display()
    );

    // 1. `tworotor calibrate` over the emulated USB port, as an operator runs it (the scales set
    // first): it names the firmware from its Hello and finds the simulated part's offsets. Here
    // and in the flight, a 200 ms reply timeout and a 400 ms watchdog, as for the QEMU board: the
    // emulator shares this loaded machine's two cores.
    let cal = dir.0.join("rig.toml");
    mpu6050_calibration(&cal);
    let out = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(["calibrate", "--device"])
        .arg(&link)
        .arg("--calibration")
        .arg(&cal)
        .args(["--write", "--seconds", "8"])
        .args(["--reply-timeout-ms", "200", "--watchdog-ms", "400"])
        .output()
        .expect("calibrate");
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "calibrate failed: {said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("calibrate: {said}");
    assert!(said.contains("firmware: tworotor-fw rp2040 "), "{said}");
    let c = Calibration::load(&cal).expect("calibrated file");
    let off = |axis: &str, i: usize| linked["imu_offsets"][axis][i].as_f64().expect("offset");
    // 4 s at 41 Hz is 165 frames. Per frame the gyro's noise is 1.1 deg/s, 145 counts at
    // ±250 deg/s, the accelerometer's 1.85 deg, 529 counts along the bar: their means are good to
    // 11 and 41 counts (1 sigma); the bounds are 4 sigma. Normal to the bar the noise is of
    // second order, but biased: E[cos v] = exp(-R_a / 2) takes 8.5 counts off 1 g.
    assert!((c.gyro.offset - off("gyro", 1)).abs() < 50.0, "{c:?}");
    assert!(
        (c.accelerometer.offset_x - off("accel", 0)).abs() < 170.0,
        "{c:?}"
    );
    assert!(
        (c.accelerometer.offset_z - (off("accel", 2) - 8.5)).abs() < 10.0,
        "{c:?}"
    );

    // 2. The paper's steps over the image, against the simulated rig in this run. The server's
    // loop at the harness's pace (`SCALE`): one period is 24.3 ms of the plant's time (the QEMU
    // board's plant steps once per Pwm frame instead, so its flight may run at any pace).
    let before = sim.stats();
    let mut o = opts(SCALE);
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
    let (lease, hb) = acquire(&srv, "rp2040-fly").await;
    let fw = fly_paper(&srv, &lease).await;
    let l = status(&srv).await.link.expect("link");
    let after = sim.stats();
    eprintln!(
        "rp2040 link: firmware {:?}, rtt p50 {:.0} us, max {:.0} us, {} frames, {} lost, {} corrupt, {} timeouts",
        l.firmware,
        l.rtt_p50_us,
        l.rtt_max_us,
        l.frames_rx,
        l.frames_lost,
        l.corrupt_frames,
        l.timeouts
    );
    let num = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("no {k} in {v}"));
    let periods = (num(&after, "t_us") - num(&before, "t_us")) / (TS * 1e6);
    eprintln!(
        "rp2040 image: {:.0} instructions, {:.0} cycles per control period over {periods:.0} periods; emulator at {:.2}x real time (run at {SCALE}x), {} stalls, lagged the wall clock by {:.0} ms at most",
        (num(&after, "instructions") - num(&before, "instructions")) / periods,
        (num(&after, "cycles") - num(&before, "cycles")) / periods,
        num(&after, "speed"),
        after["stalls"],
        num(&after, "max_lag_ms")
    );
    assert!(l.firmware.starts_with("tworotor-fw rp2040 "), "{l:?}");
    assert_eq!((l.frames_lost, l.corrupt_frames), (0, 0), "{l:?}");
    // A harness that fell far behind the wall clock flew another plant (fewer seconds of it per
    // control period, then more): say so rather than compare the flights.
    assert!(
        num(&after, "max_lag_ms") < 250.0,
        "the emulator lagged the wall clock by {} ms during the flight: this machine is too loaded for SCALE = {SCALE}",
        after["max_lag_ms"]
    );
    // The encoder turned with the bar: the flight's steps are 15 deg, 171 counts of 4096.
    assert!(num(&after, "encoder_edges") > 4.0 * 171.0, "{after}");
    drop(hb);
    srv.stop().await;
    let base = {
        // At real time, not faster: on this shared machine a faster loop overruns its period.
        let sim_srv = Srv::start(opts(1.0)).await;
        let (lease, hb) = acquire(&sim_srv, "sim-fly").await;
        let base = fly_paper(&sim_srv, &lease).await;
        drop(hb);
        sim_srv.stop().await;
        base
    };
    assert_flight_like_sim("rp2040", &fw, &base);

    // 3. The server SIGKILLed while armed: the firmware's watchdog (100 ms, the defaults) puts
    // both ESCs on the motors-off pulse, measured on the pins.
    let trips = sim.counter("watchdog_trips");
    // (The ESCs have been on the off pulse since the flight's server went: its Disarm.)
    let t_serve = Instant::now();
    let (mut server, _hb) = serve_armed(&link, &cal).await;
    // Armed: the ESCs leave the off pulse (u_nom is 50 %: about 1500 µs, one side perhaps at its
    // limit while the loop brings the bar back from where it came to rest), perhaps before the
    // Arm's answer came back.
    sim.wait_event("esc", t_serve, Duration::from_secs(3), |v| {
        let (r, l) = esc_us(v);
        r.max(l) > 1300.0
    });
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
    let (t_off, off_ev) = sim.wait_event("esc", t_kill, Duration::from_secs(3), |v| {
        let (r, l) = esc_us(v);
        (r - 1000.0).abs() < 0.5 && (l - 1000.0).abs() < 0.5
    });
    let since_us = num(&off_ev, "since_rx_us");
    let wall_ms = (t_off - t_kill).as_secs_f64() * 1e3;
    eprintln!(
        "server SIGKILL: both ESCs on 1000 us pulses {since_us:.0} us (emulated) after the host's last frame, {wall_ms:.1} ms after the kill"
    );
    // On the chip's clock (the end of the first 1000 µs pulse on the later pin): not before the
    // deadline; after it, at most the 1 ms tick that checks it, one 2.5 ms PWM period for the
    // new compare value to load, and the 1 ms pulse itself.
    assert!(
        (100_000.0..=104_500.0).contains(&since_us),
        "{since_us} us after the last frame"
    );
    // On the wall clock: the deadline at the harness's pace; the last Pwm left at most one
    // period before the kill; slack for a loaded machine.
    assert!(wall_ms <= 100.0 / SCALE + 24.3 + 200.0, "{wall_ms} ms");
    assert_eq!(sim.counter("watchdog_trips"), trips + 1);
    // The LED shows the latched trip: 100 ms on, 100 ms off (5 Hz), on the chip's clock.
    let t_trip_us = num(&off_ev, "t_us");
    tokio::time::sleep(Duration::from_secs_f64(1.3 / SCALE)).await;
    let blink = led_pulses(&sim.events_between("led", t_trip_us, t_trip_us + 1.1e6));
    eprintln!("LED after the trip (rise us, lit us): {blink:?}");
    assert!(blink.len() >= 4, "{blink:?}");
    for w in blink.windows(2) {
        assert!((w[1].0 - w[0].0 - 200_000.0).abs() < 1500.0, "{blink:?}");
    }
    for (_, lit) in &blink {
        assert!((lit - 100_000.0).abs() < 1500.0, "{blink:?}");
    }

    // 4. Corrupt frames are refused and counted by the firmware.
    let corrupt = sim.counter("corrupt");
    let mut h = RawHost::open(&link);
    let name = h.hello();
    assert!(name.starts_with("tworotor-fw rp2040 "), "{name}");
    let pwm0 = |seq: u16| {
        wire::encode(
            seq,
            &HostMsg::Pwm {
                right: 0,
                left: 0,
                watchdog_ms: 100,
            },
        )
    };
    for seq in 1..=3u16 {
        let mut f = pwm0(seq);
        let k = f.len() / 2;
        f[k] = if f[k] == 0x01 { 0x03 } else { f[k] ^ 0x01 };
        h.send(&f);
    }
    assert!(
        h.frames(Duration::from_millis(300)).is_empty(),
        "a corrupt frame was answered"
    );
    h.send(&pwm0(4));
    let s = h.reply(4, Duration::from_secs(2));
    assert_eq!(s.faults, fault::RX_CORRUPT | fault::RX_SEQ_GAP, "{s:?}");
    assert_eq!(sim.counter("corrupt"), corrupt + 3);

    // 5. The MPU-6050 stops answering (every transfer NACKed): the firmware goes on answering,
    // every sample flagged out of range, and the LED shows two flashes a second; back, and the
    // board configures it again.
    let imu_errors = sim.counter("imu_errors");
    let t_missing = Instant::now();
    sim.command("imu missing");
    let (_, gone) = sim.wait_event("imu", t_missing, Duration::from_secs(2), |v| {
        v["present"] == false
    });
    h.send(&pwm0(5));
    let s = h.reply(5, Duration::from_secs(2));
    assert_eq!(s.faults, fault::ACCEL_RANGE | fault::GYRO_RANGE, "{s:?}");
    assert!(sim.counter("imu_errors") > imu_errors);
    tokio::time::sleep(Duration::from_secs_f64(1.3 / SCALE)).await;
    let gone_us = num(&gone, "t_us");
    let flashes = led_pulses(&sim.events_between("led", gone_us + 50_000.0, gone_us + 1.25e6));
    eprintln!("LED without the IMU (rise us, lit us): {flashes:?}");
    assert!(flashes.len() >= 2, "{flashes:?}");
    for (_, lit) in &flashes {
        assert!((lit - 100_000.0).abs() < 1500.0, "{flashes:?}");
    }
    let gaps: Vec<f64> = flashes.windows(2).map(|w| w[1].0 - w[0].0).collect();
    assert!(
        gaps.iter()
            .all(|g| (g - 200_000.0).abs() < 1500.0 || (g - 800_000.0).abs() < 1500.0),
        "two flashes each second: {flashes:?}"
    );
    sim.command("imu present");
    sim.wait_event("imu", t_missing, Duration::from_secs(2), |v| {
        v["present"] == true
    });
    h.send(&pwm0(6));
    let s = h.reply(6, Duration::from_secs(2));
    assert_eq!(s.faults, 0, "{s:?}");
    assert!(
        (f64::from(s.gyro) - off("gyro", 1)).abs() < 1000.0,
        "a configured part at rest reads about its offset: {s:?}"
    );
}
