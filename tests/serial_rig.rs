//! The serial rig against the firmware emulator over a pty, in process: the same closed loop as
//! the simulated rig up to the raw readings' quantization, each injected fault reported with its
//! cause and the motors made safe, and reconnection; the closed loop and reconnection over the
//! emulator's TCP link too (the link Windows has).

use std::path::PathBuf;
use std::time::{Duration, Instant};
use tworotor_core::TS_PAPER;
use tworotor_core::control::{ControlLaw, LawConfig};
use tworotor_core::plant::RigParams;
use tworotor_core::scenario::Scenario;
use tworotor_core::sensors::SensorParams;
use tworotor_rig::calib::Calibration;
use tworotor_rig::emulator::{Emulator, EmulatorConfig, Fault, SensorKind};
use tworotor_rig::link_endpoint::Endpoint;
use tworotor_rig::serial::{SerialConfig, SerialRig};
use tworotor_rig::wire::{self, MotorState};
use tworotor_rig::{Rig, RigError, SimRig};

fn link_path(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tworotor-serial-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&d);
    d
}

/// The emulator's link on any free loopback port.
fn tcp_link() -> Endpoint {
    Endpoint::Tcp {
        host: "127.0.0.1".into(),
        port: 0,
    }
}

/// An emulator on `link` and the endpoint the host opens.
fn emulator_on(link: Endpoint, seed: u64) -> (Emulator, Endpoint) {
    let e = Emulator::start(EmulatorConfig {
        link,
        seed,
        ..Default::default()
    })
    .expect("emulator");
    let ep = e.endpoint().clone();
    (e, ep)
}

/// An emulator on a pty linked from the temp dir.
fn emulator(name: &str, seed: u64) -> (Emulator, Endpoint) {
    emulator_on(link_path(name).into(), seed)
}

fn open(link: &Endpoint, cfg: SerialConfig) -> SerialRig {
    let rig =
        SerialRig::open(link, Calibration::default(), cfg, Duration::from_secs(3)).expect("open");
    assert!(rig.stats().connected, "no handshake: {:?}", rig.stats());
    rig
}

/// Drives a rig through the paper's step sequence like the server's loop does (read, control,
/// command), returning the encoder angle per period. `quantize` applies the wire's quantization
/// to a rig that has none (the independent prediction of the serial run).
fn drive(rig: &mut dyn Rig, n: usize, quantize: bool) -> Vec<f64> {
    let cal = Calibration::default();
    // The paper's levels, held 5 s each here (a shorter run).
    let scen = Scenario::Steps(
        tworotor_core::scenario::PAPER_STEPS
            .iter()
            .enumerate()
            .map(|(i, &(v, _))| (i as f64 * 5.0, v))
            .collect(),
    );
    let mut law = ControlLaw::new(LawConfig::default()).expect("law");
    rig.arm().expect("arm");
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let r = rig.read().expect("read");
        let (y_a, y_g) = if quantize {
            let (x, z, g, _, _) = cal.raw_of(r.y_a, r.y_g, r.theta);
            (cal.inclination(x, z), cal.rate(g))
        } else {
            (r.y_a, r.y_g)
        };
        let o = law.step(scen.reference(k as f64 * TS_PAPER), y_a, y_g);
        let (lo, hi) = rig.pwm_range();
        let (u_r, u_l) = if quantize {
            (
                wire::pwm_of_duty(wire::duty(o.out.u_r, lo, hi), lo, hi),
                wire::pwm_of_duty(wire::duty(o.out.u_l, lo, hi), lo, hi),
            )
        } else {
            (o.out.u_r, o.out.u_l)
        };
        rig.command(u_r, u_l).expect("command");
        out.push(r.theta);
    }
    out
}

#[test]
fn paper_steps_over_the_link_match_the_simulated_rig() {
    paper_steps_match_the_simulated_rig(link_path("match").into());
}

#[test]
fn paper_steps_over_the_tcp_link_match_the_simulated_rig() {
    paper_steps_match_the_simulated_rig(tcp_link());
}

fn paper_steps_match_the_simulated_rig(link: Endpoint) {
    let _g = one_at_a_time();
    let n = 700; // 17 s: the first steps of the paper's sequence
    let (emu, link) = emulator_on(link, 11);
    let mut serial = open(&link, test_link());
    let over_link = drive(&mut serial, n, false);
    let stats = serial.stats();
    drop(serial);
    emu.stop();
    let mut sim =
        SimRig::new(RigParams::default(), SensorParams::default(), TS_PAPER, 11).expect("sim");
    let predicted = drive(&mut sim, n, true);
    let mut sim =
        SimRig::new(RigParams::default(), SensorParams::default(), TS_PAPER, 11).expect("sim");
    let plain = drive(&mut sim, n, false);
    // The serial run is the simulated rig plus the wire's quantization, exactly.
    for k in 0..n {
        assert!(
            (over_link[k] - predicted[k]).abs() < 1e-9,
            "period {k}: link {} vs quantized sim {}",
            over_link[k],
            predicted[k]
        );
    }
    // And the quantization changes the response little: accelerometer counts of 1/1000 g
    // (0.057 deg), gyro counts of 0.05 deg/s and PWM duties of 1/65535 against sensor noise of
    // 1.85 deg and 1.1 deg/s rms.
    let max_dev = over_link
        .iter()
        .zip(&plain)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let peak = plain.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(peak > 10.0, "the sequence moved the bar ({peak} deg)");
    assert!(max_dev < 1.0, "quantization moved theta by {max_dev} deg");
    assert!(
        max_dev > 0.0,
        "the quantization had no effect at all: the test is not seeing it"
    );
    assert_eq!(stats.frames_lost, 0);
    assert_eq!(stats.corrupt, 0);
    assert!(
        stats.timing.rtt_p50_us > 0.0 && stats.timing.rtt_p50_us < 20_000.0,
        "{stats:?}"
    );
    eprintln!(
        "serial ({link}) vs sim over {n} periods: max |dtheta| {max_dev:.3} deg (peak {peak:.1} deg); rtt p50 {:.0} us",
        stats.timing.rtt_p50_us
    );
}

/// Drives the armed rig at a short period until `read` or `command` fails (or `within`
/// passes); returns the error and when it came.
fn run_until_fault(rig: &mut SerialRig, within: Duration) -> Option<(RigError, Instant)> {
    let t_end = Instant::now() + within;
    while Instant::now() < t_end {
        let r = rig.read().and_then(|_| rig.command(30.0, 30.0));
        if let Err(e) = r {
            return Some((e, Instant::now()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// Link settings for the tests: the defaults' structure with more room (200 ms reply timeout,
/// 400 ms watchdog), so that a loaded machine does not fake a fault.
fn test_link() -> SerialConfig {
    SerialConfig {
        reply_timeout: Duration::from_millis(REPLY_MS),
        watchdog_ms: WATCHDOG_MS,
        ..Default::default()
    }
}
const REPLY_MS: u64 = 200;
const WATCHDOG_MS: u16 = 400;

/// One test at a time: they time faults, and each runs an emulator thread.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

/// The emulator's outputs once `ok` holds for them, waiting at most 1 s (it publishes them
/// after it has answered the host, so a reply can come first); the last ones otherwise.
fn outputs_when(
    emu: &Emulator,
    ok: impl Fn(&([u16; 2], Option<MotorState>)) -> bool,
) -> ([u16; 2], Option<MotorState>) {
    let t_end = Instant::now() + Duration::from_secs(1);
    loop {
        let o = emu.outputs();
        if ok(&o) || Instant::now() >= t_end {
            return o;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn armed_rig(name: &str) -> (Emulator, SerialRig) {
    armed_rig_on(link_path(name).into())
}

fn armed_rig_on(link: Endpoint) -> (Emulator, SerialRig) {
    let (emu, link) = emulator_on(link, 3);
    let mut rig = open(&link, test_link());
    rig.arm().expect("arm");
    assert!(run_until_fault(&mut rig, Duration::from_millis(200)).is_none());
    let (m, st) = outputs_when(&emu, |o| o.1 == Some(MotorState::Armed) && o.0[0] > 0);
    assert_eq!(st, Some(MotorState::Armed));
    assert!(m[0] > 0, "motors driven before the fault: {m:?}");
    (emu, rig)
}

/// After a fault the host halts (as the loop does); the emulator's motors must then be safe.
fn assert_safe_after(emu: &Emulator, rig: &mut SerialRig, within: Duration) -> Duration {
    let t0 = Instant::now();
    let _ = rig.halt();
    loop {
        let (m, _) = emu.outputs();
        if m == [0, 0] {
            return t0.elapsed();
        }
        assert!(
            t0.elapsed() < within,
            "motors still at {m:?} after {within:?}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn each_injected_fault_is_reported_and_the_motors_go_safe() {
    let _g = one_at_a_time();
    let cases: [(Fault, &str); 5] = [
        (Fault::Corrupt(1), "corrupt frame"),
        (Fault::Drop(1), "timeout"),
        (
            Fault::Delay(Duration::from_millis(REPLY_MS + 150)),
            "timeout",
        ),
        (
            Fault::Silence(Duration::from_millis(2 * REPLY_MS + 200)),
            "timeout",
        ),
        (Fault::Stuck(SensorKind::Gyro), "gyro stuck"),
    ];
    for (f, cause) in cases {
        let (emu, mut rig) = armed_rig(&format!("{f:?}").replace([' ', '(', ')'], ""));
        let t_inject = Instant::now();
        emu.inject(f);
        let (e, t_fault) = run_until_fault(&mut rig, Duration::from_secs(3))
            .unwrap_or_else(|| panic!("{f:?}: no fault reported"));
        let detect = t_fault - t_inject;
        assert!(
            e.to_string().contains(cause),
            "{f:?}: cause '{e}' lacks '{cause}'"
        );
        // Documented: a corrupt frame is reported at once, a missing answer after the reply
        // timeout, a stuck sensor after 25 identical frames; the slack covers the 5 ms test
        // period and scheduling.
        let bound = match f {
            Fault::Stuck(_) => Duration::from_millis(25 * 6 + 300),
            _ => Duration::from_millis(REPLY_MS + 300),
        };
        assert!(detect < bound, "{f:?}: detected after {detect:?}");
        let safe = if matches!(f, Fault::Silence(_) | Fault::Delay(_)) {
            // The MCU still hears the host: the Disarm reaches it.
            assert_safe_after(&emu, &mut rig, Duration::from_millis(500))
        } else {
            assert_safe_after(&emu, &mut rig, Duration::from_millis(200))
        };
        eprintln!("{f:?}: '{e}' after {detect:?}; motors safe {safe:?} after the halt");
        emu.stop();
    }
}

#[test]
fn emulator_watchdog_cuts_the_motors_when_the_host_goes_silent() {
    let _g = one_at_a_time();
    let (emu, mut rig) = armed_rig("watchdog");
    // One last PWM frame, timed here (armed_rig's loop may have slept longer than its 5 ms on
    // a loaded machine); then the host stops sending without a word, as a killed process would.
    rig.read().expect("read");
    rig.command(30.0, 30.0).expect("command");
    let t0 = emu.elapsed();
    let trip = emu
        .wait_event("watchdog: motors safe", Duration::from_secs(2))
        .expect("watchdog event");
    let dt = trip.saturating_sub(t0);
    // The watchdog runs from the last PWM frame, which went out just before t0.
    let w = Duration::from_millis(u64::from(WATCHDOG_MS));
    assert!(
        dt <= w + Duration::from_millis(100),
        "watchdog after {dt:?}"
    );
    assert!(
        dt + Duration::from_millis(10) >= w,
        "watchdog too early: {dt:?}"
    );
    assert_eq!(
        outputs_when(&emu, |o| *o == ([0, 0], Some(MotorState::WatchdogTripped))),
        ([0, 0], Some(MotorState::WatchdogTripped))
    );
    // The host sees it on its next exchange, and only an explicit arm drives again.
    let e = run_until_fault(&mut rig, Duration::from_secs(1)).expect("fault");
    assert!(e.0.to_string().contains("watchdog"), "{}", e.0);
    assert!(run_until_fault(&mut rig, Duration::from_millis(100)).is_none());
    assert_eq!(
        outputs_when(&emu, |o| o.1 == Some(MotorState::WatchdogTripped)).1,
        Some(MotorState::WatchdogTripped)
    );
    rig.arm().expect("arm");
    assert!(run_until_fault(&mut rig, Duration::from_millis(100)).is_none());
    assert_eq!(
        outputs_when(&emu, |o| o.1 == Some(MotorState::Armed)).1,
        Some(MotorState::Armed)
    );
    drop(rig);
    emu.stop();
}

#[test]
fn disconnect_is_a_fault_and_the_link_comes_back_disarmed() {
    disconnect_and_back(link_path("disconnect").into());
}

#[test]
fn a_tcp_link_that_disconnects_comes_back_disarmed() {
    disconnect_and_back(tcp_link());
}

fn disconnect_and_back(link: Endpoint) {
    let _g = one_at_a_time();
    let (emu, mut rig) = armed_rig_on(link);
    emu.inject(Fault::Disconnect(Duration::from_millis(700)));
    let (e, _) = run_until_fault(&mut rig, Duration::from_secs(2)).expect("fault");
    assert!(
        e.to_string().contains("disconnected") || e.to_string().contains("timeout"),
        "{e}"
    );
    // The device is gone: the MCU cannot hear the host, so its watchdog cuts the motors.
    emu.wait_event("watchdog: motors safe", Duration::from_secs(2))
        .unwrap_or_else(|| panic!("no watchdog trip: {:?}", emu.events()));
    // Back after 700 ms: the link reconnects by itself.
    let t_end = Instant::now() + Duration::from_secs(5);
    loop {
        if rig.read().is_ok() {
            break;
        }
        assert!(Instant::now() < t_end, "no reconnection: {:?}", rig.stats());
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = rig.stats();
    assert!(st.connected && st.reconnects == 1, "{st:?}");
    // Reconnected disarmed: PWM is refused until an explicit arm.
    rig.command(30.0, 30.0).expect("command");
    rig.read().expect("read");
    assert_eq!(
        outputs_when(&emu, |o| o.1 == Some(MotorState::Disarmed)),
        ([0, 0], Some(MotorState::Disarmed))
    );
    rig.arm().expect("arm");
    rig.command(30.0, 30.0).expect("command");
    rig.read().expect("read");
    let o = outputs_when(&emu, |o| o.1 == Some(MotorState::Armed) && o.0[0] > 0);
    assert!(o.1 == Some(MotorState::Armed) && o.0[0] > 0, "{o:?}");
    drop(rig);
    emu.stop();
}

#[test]
fn a_missing_device_is_reported_by_name() {
    let p = link_path("absent");
    let mut rig = SerialRig::open(
        &p.clone().into(),
        Calibration::default(),
        SerialConfig::default(),
        Duration::from_millis(200),
    )
    .expect("open starts the link");
    let e = rig.read().expect_err("down");
    assert!(e.to_string().contains(&p.display().to_string()), "{e}");
    assert!(!rig.stats().connected);
}

#[test]
fn identify_recovers_the_motor_model_from_a_thrust_test_over_the_link() {
    use tworotor_core::ident::{IdentConfig, Record, identify};
    let _g = one_at_a_time();
    // An emulated rig whose motors differ from Table 2.
    let d = RigParams::default();
    let truth = RigParams {
        a: d.a * 1.3,
        b: d.b * 0.8,
        ..d
    };
    let link: Endpoint = link_path("thrust").into();
    let emu = Emulator::start(EmulatorConfig {
        link: link.clone(),
        rig: truth,
        seed: 7,
        ..Default::default()
    })
    .expect("emulator");
    let mut rig = open(&link, test_link());
    rig.arm().expect("arm");
    // The server's thrust test: 1 s hold at the base PWM on both motors, then a step on one.
    let (base, step, hold, dur) = (50.0, 24.0, 1.0, 1.0);
    let n = ((hold + dur) / TS_PAPER).round() as usize;
    let mut rec = Record {
        t: Vec::new(),
        pwm_r: Vec::new(),
        pwm_l: Vec::new(),
        theta: Vec::new(),
        gyro: Some(Vec::new()),
        thrust_r: None,
        thrust_l: None,
    };
    for k in 0..n {
        let r = rig.read().expect("read");
        let t = k as f64 * TS_PAPER;
        let pwm_r = if t >= hold - 1e-9 { base + step } else { base };
        // What the MCU applies: the wire's duty, back in PWM.
        let q = |p: f64| wire::pwm_of_duty(wire::duty(p, 0.0, 100.0), 0.0, 100.0);
        rec.t.push(t);
        rec.pwm_r.push(q(pwm_r));
        rec.pwm_l.push(q(base));
        rec.theta.push(r.theta);
        if let Some(g) = rec.gyro.as_mut() {
            g.push(r.y_g);
        }
        rig.command(pwm_r, base).expect("command");
    }
    drop(rig);
    emu.stop();
    let fit = identify(&rec, &IdentConfig::default()).expect("fit");
    let ea = (fit.a - truth.a) / truth.a;
    let eb = (fit.b - truth.b) / truth.b;
    eprintln!(
        "identify over the link: a {:.4} (truth {:.4}, {:+.2} %), b {:.4} (truth {:.4}, {:+.2} %)",
        fit.a,
        truth.a,
        ea * 100.0,
        fit.b,
        truth.b,
        eb * 100.0
    );
    assert!(ea.abs() < 0.02 && eb.abs() < 0.02, "{fit:?}");
}

#[test]
fn an_mcu_reset_behind_an_open_port_is_recovered_by_a_new_handshake() {
    let _g = one_at_a_time();
    let (emu, mut rig) = armed_rig("reset");
    emu.inject(Fault::Reset);
    let (e, _) = run_until_fault(&mut rig, Duration::from_secs(2)).expect("fault");
    assert!(e.to_string().contains("timeout"), "{e}");
    // After REHELLO_AFTER timeouts in a row the host says Hello again, and the link is back,
    // disarmed.
    let t_end = Instant::now() + Duration::from_secs(5);
    loop {
        if rig.read().is_ok() && rig.stats().reconnects == 1 {
            break;
        }
        assert!(
            Instant::now() < t_end,
            "no new handshake: {:?}",
            rig.stats()
        );
        let _ = rig.command(30.0, 30.0);
    }
    assert_eq!(
        outputs_when(&emu, |o| o.1.is_some()),
        ([0, 0], Some(MotorState::Disarmed))
    );
    assert!(
        emu.events()
            .iter()
            .filter(|e| e.what.starts_with("hello"))
            .count()
            == 2,
        "{:?}",
        emu.events()
    );
    drop(rig);
    emu.stop();
}

#[test]
fn inconsistent_link_timing_is_refused() {
    let p = link_path("timing").into();
    for (w, r) in [(40u16, 20u64), (100, 100), (100, 150)] {
        let cfg = SerialConfig {
            watchdog_ms: w,
            reply_timeout: Duration::from_millis(r),
            ..Default::default()
        };
        let e =
            SerialRig::open(&p, Calibration::default(), cfg, Duration::ZERO).expect_err("refused");
        assert!(e.to_string().contains("watchdog"), "{e}");
    }
}

#[test]
fn one_corrupt_frame_counts_once_and_the_next_frame_is_good() {
    let _g = one_at_a_time();
    let (emu, mut rig) = armed_rig("corrupt-once");
    emu.inject(Fault::Corrupt(1));
    let (e, _) = run_until_fault(&mut rig, Duration::from_secs(2)).expect("fault");
    assert!(e.to_string().contains("corrupt frame"), "{e}");
    assert!(!e.to_string().contains("sequence gap"), "{e}");
    // The corrupt frame took its sequence number with it: the next frame is no gap.
    rig.halt().expect("halt");
    for k in 0..20 {
        rig.command(0.0, 0.0).expect("command");
        if let Err(e) = rig.read() {
            panic!("period {k} after the corrupt frame: {e}");
        }
    }
    let st = rig.stats();
    assert_eq!((st.corrupt, st.frames_lost), (1, 0), "{st:?}");
    drop(rig);
    emu.stop();
}

#[test]
fn reading_the_same_frame_again_is_not_a_stuck_sensor() {
    let _g = one_at_a_time();
    let (emu, mut rig) = armed_rig("reread");
    // Without a PWM in between, `read` returns the latest frame again. Its checks ran when it
    // came: repeating it must not count towards the stuck-sensor rule (25 frames in a row).
    for k in 0..60 {
        if let Err(e) = rig.read() {
            panic!("read {k} of the same frame: {e}");
        }
    }
    // Flying on afterwards is unaffected.
    assert!(run_until_fault(&mut rig, Duration::from_millis(200)).is_none());
    drop(rig);
    emu.stop();
}

#[test]
fn a_pwm_the_mcu_did_not_drive_is_a_fault_that_names_not_armed() {
    let _g = one_at_a_time();
    let (emu, link) = emulator("not-armed", 5);
    let mut rig = open(&link, test_link());
    rig.read().expect("the handshake's frame");
    // The Arm frame is lost on the way: the host believes the MCU armed, the MCU is not.
    emu.inject(Fault::Lose(1));
    emu.wait_event("fault injected: Lose", Duration::from_secs(2))
        .expect("injected");
    rig.arm().expect("arm");
    rig.command(30.0, 30.0).expect("command");
    let e = rig.read().expect_err("the MCU ignored the PWM frame");
    let msg = e.to_string();
    assert!(
        msg.contains("NOT_ARMED") && msg.contains("Disarmed"),
        "{msg}"
    );
    assert_eq!(rig.stats().not_armed, 1, "{:?}", rig.stats());
    assert_eq!(
        outputs_when(&emu, |o| o.1 == Some(MotorState::Disarmed)),
        ([0, 0], Some(MotorState::Disarmed))
    );
    // The host no longer believes it armed: its next frames ask for nothing, and are answered.
    rig.command(30.0, 30.0).expect("command");
    rig.read().expect("read");
    assert_eq!(rig.stats().not_armed, 1);
    drop(rig);
    emu.stop();
}

#[test]
fn link_latency_and_jitter_come_from_the_mcu_clock() {
    let _g = one_at_a_time();
    let (emu, link) = emulator("timing", 9);
    let mut rig = open(&link, test_link());
    // The host sends irregularly, sleeping 5, 25 and 45 ms in turn: the MCU's samples follow
    // the host's sends, so the MCU's period is the host's and the link adds little jitter of
    // its own, far less than the host's 40 ms spread.
    let mut sends: Vec<Instant> = Vec::new();
    let exchange = |rig: &mut SerialRig, sends: &mut Vec<Instant>, k: usize| {
        rig.read().expect("read");
        sends.push(Instant::now());
        rig.command(0.0, 0.0).expect("command");
        std::thread::sleep(Duration::from_millis([5, 25, 45][k % 3]));
    };
    for k in 0..30 {
        exchange(&mut rig, &mut sends, k);
    }
    rig.read().expect("read");
    let st = rig.stats();
    eprintln!("timing without delay: {st:?}");
    let mut host: Vec<f64> = sends
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64() * 1e6)
        .collect();
    host.sort_by(f64::total_cmp);
    let host_p50 = host[host.len() / 2];
    // Each MCU interval is within the measured jitter of its host interval, so their medians
    // are too (order statistics of matched pairs); 2 ms more for the test's own send stamps,
    // taken just before the rig's.
    assert!(
        (st.timing.mcu_period_us - host_p50).abs() < 2_000.0 + st.timing.mcu_period_jitter_us,
        "MCU period {} us against the host's {host_p50} us (jitter {} us): {st:?}",
        st.timing.mcu_period_us,
        st.timing.mcu_period_jitter_us
    );
    // The host's own spread (about 40 ms) is not in the jitter: it stays well under half of
    // it, measured in the same run (a loaded machine stretches both).
    let spread = host[host.len() - 1] - host[0];
    assert!(
        st.timing.mcu_period_jitter_us < spread / 2.0,
        "jitter {} us against the host's spread {spread} us: {st:?}",
        st.timing.mcu_period_jitter_us
    );
    assert!(
        st.timing.uplink_us >= 0.0 && st.timing.downlink_us >= 0.0,
        "{st:?}"
    );
    // 30 ms more on the MCU's transmitter: the downlink estimate takes it, the uplink does not
    // (the window's fastest frames are from before the delay).
    emu.inject(Fault::Delay(Duration::from_millis(30)));
    emu.wait_event("fault injected: Delay", Duration::from_secs(2))
        .expect("injected");
    for k in 0..40 {
        exchange(&mut rig, &mut sends, k);
    }
    rig.read().expect("read");
    let d = rig.stats();
    eprintln!("timing with 30 ms downlink delay: {d:?}");
    let (dd, du) = (
        d.timing.downlink_us - st.timing.downlink_us,
        d.timing.uplink_us - st.timing.uplink_us,
    );
    assert!(dd > 25_000.0 && dd < 40_000.0, "downlink +{dd} us: {d:?}");
    assert!(du.abs() < 5_000.0, "uplink moved by {du} us: {d:?}");
    drop(rig);
    emu.stop();
}

#[test]
fn calibrate_level_sets_the_encoder_offset_over_the_link() {
    let _g = one_at_a_time();
    // The emulated encoder reads 250 counts with the bar level (it was reset elsewhere).
    let mut hw = Calibration::default();
    hw.encoder.offset = 250.0;
    let link: Endpoint = link_path("level").into();
    let emu = Emulator::start(EmulatorConfig {
        link: link.clone(),
        hardware: hw,
        seed: 4,
        ..Default::default()
    })
    .expect("emulator");
    let file = std::env::temp_dir().join(format!("tworotor-level-{}.toml", std::process::id()));
    let _ = std::fs::remove_file(&file);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .arg("calibrate")
        .arg("--device")
        .arg(link.to_string())
        .arg("--calibration")
        .arg(&file)
        .args(["--init", "--write", "--level", "--seconds", "0.5"])
        .output()
        .expect("run calibrate");
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(said.contains("encoder offset 0.00 -> 250.00"), "{said}");
    let cal = Calibration::load(&file).expect("written");
    let _ = std::fs::remove_file(&file);
    // At rest with the motors off the emulated bar stays at 0: every frame read 250 counts.
    assert_eq!(cal.encoder.offset, 250.0);
    let mut rig = SerialRig::open(&link, cal, test_link(), Duration::from_secs(3)).expect("open");
    assert_eq!(rig.read().expect("read").theta, 0.0);
    drop(rig);
    let mut nominal = open(&link, test_link());
    let th = nominal.read().expect("read").theta;
    assert!((th - 250.0 * 360.0 / 4096.0).abs() < 1e-9, "{th}");
    drop(nominal);
    emu.stop();
}
