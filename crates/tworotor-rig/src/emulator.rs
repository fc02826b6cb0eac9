//! The firmware emulator (`tworotor firmware-emulator --link PATH|tcp:HOST:PORT`): the firmware
//! core (firmware/core, `tworotor_firmware::Link`: link state machine, watchdog, fault bits) on
//! a pseudo-terminal or a TCP listener (`emulator_link`), with simulated peripherals behind its
//! `Hardware` trait (the core's plant and sensor models, made into raw counts with the emulated
//! hardware's calibration), plus fault injection on the transport.
//!
//! The emulated plant advances one Ts per PWM frame the firmware answers, so a run is
//! reproducible for a seed whatever the host's timing; the watchdog runs on the wall clock, as on
//! the MCU.

use super::calib::Calibration;
use super::emulator_link::Uart;
use super::link_endpoint::Endpoint;
use super::wire::{self, FirmwareName, MotorState};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tworotor_core::plant::RigParams;
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim;
use tworotor_firmware::{Hardware, Link, LinkConfig, LinkEvent, Outgoing, RawSample};

/// The watchdog after an `Arm`, until the first PWM frame sets its own (docs/hardware-protocol.md).
pub const ARM_WATCHDOG: Duration = Duration::from_micros(tworotor_firmware::ARM_WATCHDOG_US);
/// The firmware description the emulator announces.
pub const FIRMWARE: &str = "tworotor-fw-core (emulator)";

/// The emulator's configuration.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// The link the host opens: a path, where the symlink to the emulator's pty goes (Unix), or
    /// a TCP address to listen on (`tcp:127.0.0.1:PORT`; port 0 picks a free one, which
    /// [`Emulator::endpoint`] and the first event name).
    pub link: Endpoint,
    /// Plant period per PWM frame (s).
    pub ts: f64,
    pub rig: RigParams,
    pub sensors: SensorParams,
    pub seed: u64,
    /// The emulated hardware's true constants (the raw readings are made with these).
    pub hardware: Calibration,
    /// Faults applied at emulator times (s since start).
    pub schedule: Vec<(f64, Fault)>,
    /// A file of fault commands, one per line, read as lines are appended (see [`Fault::parse`]).
    pub control: Option<PathBuf>,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            link: Endpoint::Serial(PathBuf::from("tworotor-rig")),
            ts: tworotor_core::TS_PAPER,
            rig: RigParams::default(),
            sensors: SensorParams::default(),
            seed: 1,
            hardware: Calibration::default(),
            schedule: Vec::new(),
            control: None,
        }
    }
}

/// The sensor a `Stuck` fault freezes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorKind {
    Gyro,
    Accel,
}

/// An injected fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The next n frames to the host get a corrupted byte (their CRC fails).
    Corrupt(u32),
    /// The next n sensor frames are not sent (the sequence numbers still advance: a gap).
    Drop(u32),
    /// The next n frames from the host are lost on the way: the firmware never sees them
    /// (counted by their delimiters; injected while the host is between frames).
    Lose(u32),
    /// Every frame to the host is held this long before it is sent (0 clears).
    Delay(Duration),
    /// The transmitter sends nothing for this long (the MCU keeps running, watchdog included).
    Silence(Duration),
    /// The device disappears (pty closed and link removed, or the TCP listener and its host
    /// connection closed) and comes back after this long.
    Disconnect(Duration),
    /// A sensor repeats its last raw reading until `Unstick`.
    Stuck(SensorKind),
    Unstick,
    /// The MCU resets behind a port that stays open: it disarms and ignores everything until
    /// the next Hello.
    Reset,
}

impl Fault {
    /// Parses one command: `corrupt N`, `drop N`, `lose N`, `delay MS`, `silence MS`, `disconnect MS`,
    /// `stuck gyro|accel`, `unstick`, `reset`.
    pub fn parse(s: &str) -> Result<Fault, String> {
        let mut w = s.split_whitespace();
        let cmd = w.next().unwrap_or("");
        let arg = w.next();
        let num = |what: &str| -> Result<u64, String> {
            arg.ok_or_else(|| format!("fault '{s}': {cmd} needs {what}"))?
                .parse::<u64>()
                .map_err(|_| format!("fault '{s}': {what} must be a non-negative integer"))
        };
        let f = match cmd {
            "corrupt" => Fault::Corrupt(num("a frame count")?.min(u64::from(u32::MAX)) as u32),
            "drop" => Fault::Drop(num("a frame count")?.min(u64::from(u32::MAX)) as u32),
            "lose" => Fault::Lose(num("a frame count")?.min(u64::from(u32::MAX)) as u32),
            "delay" => Fault::Delay(Duration::from_millis(num("milliseconds")?)),
            "silence" => Fault::Silence(Duration::from_millis(num("milliseconds")?)),
            "disconnect" => Fault::Disconnect(Duration::from_millis(num("milliseconds")?)),
            "stuck" => match arg {
                Some("gyro") => Fault::Stuck(SensorKind::Gyro),
                Some("accel") => Fault::Stuck(SensorKind::Accel),
                _ => return Err(format!("fault '{s}': stuck needs gyro or accel")),
            },
            "unstick" => Fault::Unstick,
            "reset" => Fault::Reset,
            _ => {
                return Err(format!(
                    "fault '{s}': unknown (corrupt N, drop N, lose N, delay MS, silence MS, disconnect MS, stuck gyro|accel, unstick, reset)"
                ));
            }
        };
        if w.next().is_some() {
            return Err(format!("fault '{s}': too many words"));
        }
        Ok(f)
    }

    /// Parses `COMMAND@SECONDS` (a scheduled fault).
    pub fn parse_scheduled(s: &str) -> Result<(f64, Fault), String> {
        let (c, t) = s
            .rsplit_once('@')
            .ok_or_else(|| format!("fault '{s}': expected COMMAND@SECONDS"))?;
        let t: f64 = t
            .trim()
            .parse()
            .map_err(|_| format!("fault '{s}': time must be a number of seconds"))?;
        if !(t.is_finite() && t >= 0.0) {
            return Err(format!("fault '{s}': time must be >= 0"));
        }
        Ok((t, Fault::parse(c)?))
    }
}

/// Something the emulator did, with its time since start.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub t: Duration,
    pub what: String,
}

#[derive(Debug, Default)]
struct Shared {
    events: Mutex<Vec<Event>>,
    inject: Mutex<VecDeque<Fault>>,
    /// Motor duties being output, and the state.
    outputs: Mutex<([u16; 2], Option<MotorState>)>,
}

/// A running emulator; stops (and removes its link) on drop.
#[derive(Debug)]
pub struct Emulator {
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    start: Instant,
    endpoint: Endpoint,
}

impl Emulator {
    /// Opens the link (a pty linked from `cfg.link`, or a TCP listener) and starts answering.
    pub fn start(mut cfg: EmulatorConfig) -> Result<Emulator, String> {
        let rig = sim::SimulatedRig::new(cfg.rig, cfg.sensors, cfg.ts, cfg.seed)
            .map_err(|e| format!("firmware emulator: {e}"))?;
        cfg.hardware
            .validate()
            .map_err(|e| format!("firmware emulator: {e}"))?;
        let uart = Uart::open(&cfg.link).map_err(|e| format!("firmware emulator: {e}"))?;
        // A reconnection opens the same endpoint again (a TCP port 0 is now the one it got).
        cfg.link = uart.endpoint();
        let endpoint = cfg.link.clone();
        let shared = Arc::new(Shared::default());
        let stop = Arc::new(AtomicBool::new(false));
        let start = Instant::now();
        let describe = uart.describe();
        let mut m = Mcu::new(cfg, rig, uart, shared.clone(), start);
        m.p.log(describe);
        let st = stop.clone();
        let thread = std::thread::Builder::new()
            .name("firmware-emulator".into())
            .spawn(move || {
                // Its watchdog and its waits for the host's bytes keep time to the millisecond.
                let _timer = crate::realtime::TimerResolution::one_ms();
                m.run(&st)
            })
            .map_err(|e| format!("firmware emulator: {e}"))?;
        Ok(Emulator {
            shared,
            stop,
            thread: Some(thread),
            start,
            endpoint,
        })
    }

    /// The endpoint the host opens (for a TCP link on port 0, with the port it got).
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// Queues a fault to apply now.
    pub fn inject(&self, f: Fault) {
        if let Ok(mut q) = self.shared.inject.lock() {
            q.push_back(f);
        }
    }

    /// Events so far.
    pub fn events(&self) -> Vec<Event> {
        self.shared
            .events
            .lock()
            .map(|e| e.clone())
            .unwrap_or_default()
    }

    /// Waits up to `timeout` for an event containing `what`; its time since start.
    pub fn wait_event(&self, what: &str, timeout: Duration) -> Option<Duration> {
        let t_end = Instant::now() + timeout;
        loop {
            if let Some(e) = self.events().iter().find(|e| e.what.contains(what)) {
                return Some(e.t);
            }
            if Instant::now() > t_end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Motor duties being output and the motor state (None before the first Hello).
    pub fn outputs(&self) -> ([u16; 2], Option<MotorState>) {
        self.shared
            .outputs
            .lock()
            .map(|o| *o)
            .unwrap_or(([0; 2], None))
    }

    /// Time since the emulator started.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// Stops the emulator thread and removes the link.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The emulated MCU: the firmware core and its simulated peripherals.
struct Mcu {
    cfg: EmulatorConfig,
    link: Link,
    p: Periph,
    gone_until: Option<Instant>,
    control_off: u64,
    control_checked: Instant,
    schedule: Vec<(f64, Fault)>,
}

/// The peripherals the firmware core drives: the simulated rig and sensors, the motor outputs,
/// and the link as its UART (None while disconnected), with the injected transport faults.
struct Periph {
    rig: sim::SimulatedRig,
    hardware: Calibration,
    uart: Option<Uart>,
    shared: Arc<Shared>,
    start: Instant,
    motors: [u16; 2],
    stuck: Option<SensorKind>,
    last_raw: Option<(i16, i16, i16)>,
    corrupt: u32,
    drop: u32,
    /// Host frames still to lose (`Fault::Lose`).
    lose: u32,
    delay: Duration,
    silent_until: Option<Instant>,
    outbox: VecDeque<(Instant, Vec<u8>)>,
}

impl Mcu {
    fn new(
        cfg: EmulatorConfig,
        rig: sim::SimulatedRig,
        uart: Uart,
        shared: Arc<Shared>,
        start: Instant,
    ) -> Mcu {
        let mut schedule = cfg.schedule.clone();
        schedule.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut p = Periph {
            rig,
            hardware: cfg.hardware,
            uart: Some(uart),
            shared,
            start,
            motors: [0; 2],
            stuck: None,
            last_raw: None,
            corrupt: 0,
            drop: 0,
            lose: 0,
            delay: Duration::ZERO,
            silent_until: None,
            outbox: VecDeque::new(),
        };
        let mut link = Link::new(LinkConfig {
            firmware: FirmwareName::truncated(FIRMWARE),
            max_duty: u16::MAX,
            max_watchdog_ms: tworotor_firmware::DEFAULT_MAX_WATCHDOG_MS,
        });
        link.power_up(&mut p);
        Mcu {
            cfg,
            link,
            p,
            gone_until: None,
            control_off: 0,
            control_checked: start,
            schedule,
        }
    }

    /// Publishes the outputs and the state for [`Emulator::outputs`].
    fn publish(&self) {
        if let Ok(mut o) = self.p.shared.outputs.lock() {
            *o = (
                self.p.motors,
                self.link.in_session().then_some(self.link.state()),
            );
        }
    }

    fn run(&mut self, stop: &AtomicBool) {
        let mut buf = [0u8; 512];
        while !stop.load(Ordering::SeqCst) {
            let now = Instant::now();
            self.take_faults(now);
            self.link.poll(&mut self.p);
            self.publish();
            if let Some(until) = self.gone_until {
                if now < until {
                    std::thread::sleep((until - now).min(Duration::from_millis(5)));
                    continue;
                }
                self.gone_until = None;
                match Uart::open(&self.cfg.link) {
                    Ok(u) => {
                        self.p.log(format!("reconnected: {}", u.describe()));
                        self.p.uart = Some(u);
                    }
                    Err(e) => {
                        self.p.log(format!("reconnect failed: {e}"));
                        self.gone_until = Some(now + Duration::from_millis(100));
                    }
                }
                continue;
            }
            self.p.flush_outbox(now);
            let n = match self.p.uart.as_mut().map(|u| u.read(&mut buf, 1)) {
                Some(Ok(n)) => n,
                Some(Err(e)) => {
                    self.p.log(format!("link read failed: {e}"));
                    std::thread::sleep(Duration::from_millis(5));
                    0
                }
                None => 0,
            };
            if let Some(note) = self.p.uart.as_mut().and_then(Uart::take_note) {
                self.p.log(note);
            }
            if n > 0 {
                let kept = self.p.lose_host_frames(&buf[..n]);
                self.link.on_bytes(&kept, &mut self.p);
                self.publish();
            }
        }
        self.p.uart = None; // a pty's link goes with it
        self.p.log("stopped".into());
    }

    fn take_faults(&mut self, now: Instant) {
        let mut new = Vec::new();
        if let Ok(mut q) = self.p.shared.inject.lock() {
            new.extend(q.drain(..));
        }
        let t = self.p.start.elapsed().as_secs_f64();
        while let Some(&(at, f)) = self.schedule.first() {
            if at > t {
                break;
            }
            new.push(f);
            self.schedule.remove(0);
        }
        if now.duration_since(self.control_checked) >= Duration::from_millis(20) {
            self.control_checked = now;
            new.extend(self.read_control());
        }
        for f in new {
            self.apply_fault(f, now);
        }
    }

    /// New complete lines of the control file since the last look.
    fn read_control(&mut self) -> Vec<Fault> {
        use std::io::{Read, Seek, SeekFrom};
        let Some(path) = self.cfg.control.clone() else {
            return Vec::new();
        };
        let Ok(mut f) = std::fs::File::open(&path) else {
            return Vec::new();
        };
        let mut text = String::new();
        if f.seek(SeekFrom::Start(self.control_off)).is_err()
            || f.read_to_string(&mut text).is_err()
        {
            return Vec::new();
        }
        let Some(end) = text.rfind('\n') else {
            return Vec::new();
        };
        self.control_off += end as u64 + 1;
        let mut out = Vec::new();
        for line in text[..end].lines() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            match Fault::parse(line) {
                Ok(f) => out.push(f),
                Err(e) => self.p.log(format!("control file: {e}")),
            }
        }
        out
    }

    fn apply_fault(&mut self, f: Fault, now: Instant) {
        self.p.log(format!("fault injected: {f:?}"));
        let p = &mut self.p;
        match f {
            Fault::Corrupt(n) => p.corrupt += n,
            Fault::Drop(n) => p.drop += n,
            Fault::Lose(n) => p.lose += n,
            Fault::Delay(d) => p.delay = d,
            Fault::Silence(d) => p.silent_until = Some(now + d),
            Fault::Disconnect(d) => {
                p.uart = None; // a pty's link goes with it
                p.outbox.clear();
                self.link.drop_partial_frame();
                self.gone_until = Some(now + d);
                self.p.log("disconnected".into());
            }
            Fault::Stuck(s) => p.stuck = Some(s),
            Fault::Unstick => p.stuck = None,
            Fault::Reset => {
                self.link.reset(&mut self.p);
                self.p.log("reset".into());
            }
        }
        self.publish();
    }
}

impl Periph {
    fn log(&self, what: String) {
        if let Ok(mut e) = self.shared.events.lock() {
            e.push(Event {
                t: self.start.elapsed(),
                what,
            });
        }
    }

    /// The bytes from the host that survive a `Fault::Lose`: whole frames, up to and including
    /// their delimiter, are taken out while frames are still to lose.
    fn lose_host_frames(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut kept = Vec::with_capacity(bytes.len());
        for &b in bytes {
            if self.lose == 0 {
                kept.push(b);
            } else if b == 0 {
                self.lose -= 1;
                self.log("host frame lost on the way".into());
            }
        }
        kept
    }

    fn flush_outbox(&mut self, now: Instant) {
        while let Some((due, _)) = self.outbox.front() {
            if *due > now {
                break;
            }
            let Some((_, bytes)) = self.outbox.pop_front() else {
                break;
            };
            if let Some(u) = self.uart.as_mut() {
                match u.write_frame(&bytes) {
                    Ok(true) => {}
                    Ok(false) => {} // nobody is reading: the frame is lost, as on a real UART
                    Err(e) => self.log(format!("link write failed: {e}")),
                }
            }
        }
    }
}

impl Hardware for Periph {
    fn now_us(&mut self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    fn set_motors(&mut self, right: u16, left: u16) {
        self.motors = [right, left];
    }

    fn sample(&mut self) -> RawSample {
        let r = self.rig.read();
        // The range bits come from the raw counts, in the firmware core.
        let (mut x, mut z, mut g, encoder, _) = self.hardware.raw_of(r.y_a, r.y_g, r.theta_enc);
        if let (Some(s), Some((lx, lz, lg))) = (self.stuck, self.last_raw) {
            match s {
                SensorKind::Gyro => g = lg,
                SensorKind::Accel => (x, z) = (lx, lz),
            }
        }
        self.last_raw = Some((x, z, g));
        RawSample {
            accel_x: x,
            accel_z: z,
            gyro: g,
            encoder,
        }
    }

    fn period(&mut self, right: u16, left: u16) {
        let m = &self.hardware.motors;
        let (lo, hi) = (m.pwm_min, m.pwm_max);
        self.rig.apply(
            wire::pwm_of_duty(right, lo, hi),
            wire::pwm_of_duty(left, lo, hi),
        );
    }

    fn send(&mut self, frame: &[u8], what: Outgoing) {
        if what == Outgoing::Sensor && self.drop > 0 {
            self.drop -= 1;
            return; // the firmware's seq advanced: the host sees a gap
        }
        let mut bytes = frame.to_vec();
        if self.corrupt > 0 {
            self.corrupt -= 1;
            let i = bytes.len() / 2;
            // Always a different, non-zero byte (a zero would split the frame instead).
            bytes[i] = if bytes[i] == 0x10 {
                0x20
            } else {
                bytes[i] ^ 0x10
            };
        }
        let now = Instant::now();
        if self.silent_until.is_some_and(|u| now < u) {
            return;
        }
        self.outbox.push_back((now + self.delay, bytes));
        self.flush_outbox(now);
    }

    fn event(&mut self, e: LinkEvent) {
        self.log(
            match e {
                LinkEvent::Hello(v) => format!("hello (host protocol v{v})"),
                LinkEvent::Armed => "armed".into(),
                LinkEvent::Disarmed => "disarmed".into(),
                LinkEvent::WatchdogTripped {
                    since_us,
                    deadline_us,
                } => format!(
                    "watchdog: motors safe ({since_us} us after the last command, deadline {deadline_us} us)"
                ),
                LinkEvent::Refused(e) => format!("host frame refused: {e}"),
                LinkEvent::SeqGap(want, got) => {
                    format!("host seq gap: expected {want}, got {got}")
                }
                LinkEvent::Clamped => "duty clamped to the maximum".into(),
            },
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_commands_parse_and_errors_name_the_command() {
        assert_eq!(Fault::parse("lose 2"), Ok(Fault::Lose(2)));
        assert_eq!(Fault::parse("corrupt 1"), Ok(Fault::Corrupt(1)));
        assert_eq!(
            Fault::parse_scheduled("lose 1@0.5"),
            Ok((0.5, Fault::Lose(1)))
        );
        let e = Fault::parse("lose").expect_err("no count");
        assert!(e.contains("lose needs a frame count"), "{e}");
        let e = Fault::parse("lose -1").expect_err("negative");
        assert!(e.contains("non-negative"), "{e}");
        let e = Fault::parse("misplace 1").expect_err("unknown");
        assert!(e.contains("lose N"), "{e}");
    }
}
