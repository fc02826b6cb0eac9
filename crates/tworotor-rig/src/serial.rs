//! The hardware rig over its serial link (`tworotor serve --rig serial:DEV`, where DEV is a
//! serial device or `tcp:HOST:PORT`, see `link_endpoint`).
//!
//! A reader thread owns the receive side: it opens DEV, says Hello, checks the version, and then
//! decodes frames into the shared [`LinkState`]; when the device goes away it retries every
//! [`RECONNECT_EVERY`] until it is back. The control loop's thread sends (`Arm`, `Disarm`, `Pwm`)
//! and, in `read`, waits for the answer to its last PWM frame for at most
//! `SerialConfig::reply_timeout`. Every fault — a corrupt frame, a sequence gap, a timeout, a
//! disconnect, a stuck sensor, an MCU that is not armed when it should be — comes out of `read`
//! or `command` as `RigError::LinkDown` with its cause, which makes the loop disarm (and
//! `halt`, i.e. send `Disarm`).

use super::calib::Calibration;
use super::link_endpoint::{Endpoint, Port};
use super::link_timing::{LinkTiming, TimingStats};
use super::wire::{self, Deframer, Frame, HostMsg, McuMsg, MotorState, SensorFrame, fault};
use super::{Rig, RigError, RigReading};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How often the reader retries a device that is gone.
pub const RECONNECT_EVERY: Duration = Duration::from_millis(100);
/// Answers missing for this many PWM frames in a row make the host handshake again.
pub const REHELLO_AFTER: u32 = 3;
/// How long the MCU has to answer a Hello.
pub const HELLO_TIMEOUT: Duration = Duration::from_millis(500);

/// The host's settings of the serial link. Built by [`SerialConfig::new`], whose limits
/// `serve --rig serial:DEV`, `calibrate` and [`SerialRig::open`] all check through
/// [`SerialConfig::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SerialConfig {
    /// Controller period (s): rig time advances this much per command.
    pub ts: f64,
    /// How long `read` waits for the answer to the last PWM frame.
    pub reply_timeout: Duration,
    /// The watchdog deadline each PWM frame carries: the MCU cuts the motors this long after the
    /// last PWM frame it received.
    pub watchdog_ms: u16,
    /// Consecutive identical raw gyro (or accelerometer) readings that count as a stuck sensor.
    pub stuck_frames: u32,
    pub baud: u32,
}

impl Default for SerialConfig {
    fn default() -> Self {
        SerialConfig {
            ts: tworotor_core::TS_PAPER,
            reply_timeout: Duration::from_millis(50),
            watchdog_ms: 100,
            stuck_frames: 25,
            baud: 115_200,
        }
    }
}

impl SerialConfig {
    /// The link of a rig run at period `ts` (s) with the flags' watchdog and reply timeout,
    /// checked; the error names the flag and its limit.
    pub fn new(ts: f64, watchdog_ms: u16, reply_timeout_ms: u64) -> Result<Self, String> {
        let cfg = SerialConfig {
            ts,
            reply_timeout: Duration::from_millis(reply_timeout_ms),
            watchdog_ms,
            ..SerialConfig::default()
        };
        cfg.check()?;
        Ok(cfg)
    }

    /// The link's limits: a reply timeout of 1 ms to 10 s, and a watchdog that exceeds two
    /// periods and the reply timeout (the MCU must hear a PWM frame well within its watchdog,
    /// also when an answer is late).
    pub fn check(&self) -> Result<(), String> {
        if !(self.ts.is_finite() && self.ts > 0.0) {
            return Err(format!("Ts = {} s: must be positive", self.ts));
        }
        let reply = self.reply_timeout.as_millis();
        if !(1..=10_000).contains(&reply) {
            return Err(format!("--reply-timeout-ms {reply}: must be in [1, 10000]"));
        }
        let w = f64::from(self.watchdog_ms) * 1e-3;
        if w <= 2.0 * self.ts || self.reply_timeout.as_secs_f64() >= w {
            return Err(format!(
                "--watchdog-ms {}: the watchdog must exceed two periods ({:.1} ms) and the reply timeout ({reply} ms)",
                self.watchdog_ms,
                2e3 * self.ts,
            ));
        }
        Ok(())
    }
}

/// What the link has measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkStats {
    pub connected: bool,
    /// Successful handshakes after the first.
    pub reconnects: u64,
    pub frames_tx: u64,
    pub frames_rx: u64,
    /// Frames the MCU numbered but that never arrived (sequence gaps).
    pub frames_lost: u64,
    /// Frames refused for their CRC, framing or content.
    pub corrupt: u64,
    /// PWM frames whose answer did not come within the reply timeout.
    pub timeouts: u64,
    /// Round trip, one-way latency estimates and the MCU's period and jitter over the last
    /// 256 exchanges of the session (see `link_timing`).
    pub timing: TimingStats,
    /// Sensor frames with `NOT_ARMED`: the MCU ignored a PWM frame with non-zero duties.
    pub not_armed: u64,
    /// The MCU's state in its last sensor frame.
    pub mcu_state: Option<MotorState>,
    /// The firmware's self-description from its Hello.
    pub firmware: String,
    /// Why the link is down, when it is.
    pub down_cause: String,
}

#[derive(Debug, Default)]
struct LinkState {
    port: Option<Box<dyn Port>>,
    /// Increments at each successful handshake.
    epoch: u64,
    tx_seq: u16,
    latest: Option<SensorFrame>,
    /// Faults seen by the reader, reported by the next `read`.
    faults: Vec<String>,
    pending: Option<(u16, Instant)>,
    /// Corrupt frames since the last good one: each took a sequence number with it, so the next
    /// good frame's gap is theirs, not a loss.
    corrupt_unpaired: u64,
    timing: LinkTiming,
    stats: LinkStats,
}

#[derive(Debug, Default)]
struct Shared {
    state: Mutex<LinkState>,
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, LinkState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Marks the link down with its cause and wakes a `read` waiting on it.
    fn down(&self, cause: &str) {
        mark_down(&mut self.lock(), cause);
        self.changed.notify_all();
    }
}

/// The serial hardware rig.
#[derive(Debug)]
pub struct SerialRig {
    path: Endpoint,
    cal: Calibration,
    cfg: SerialConfig,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    reader: Option<std::thread::JoinHandle<()>>,
    /// The epoch this side last saw; a new one means the MCU was reset by a Hello (disarmed).
    epoch: u64,
    armed: bool,
    /// Set by `arm` until the first sensor frame that answers a PWM sent after it.
    arm_seq: Option<u16>,
    k: u64,
    stuck: [(i32, u32); 2],
    timeouts_in_row: u32,
    /// The frame `read` last checked (handshake epoch, ack, MCU time).
    last_checked: Option<(u64, u16, u32)>,
}

impl SerialRig {
    /// Starts the link to `path`; waits up to `wait` for the first handshake (the link keeps
    /// trying in the background either way, and `read` reports it down until it is up).
    pub fn open(
        path: &Endpoint,
        cal: Calibration,
        cfg: SerialConfig,
        wait: Duration,
    ) -> Result<Self, RigError> {
        cal.validate()
            .map_err(|e| RigError::LinkDown(e.to_string()))?;
        cfg.check()
            .map_err(|e| RigError::LinkDown(format!("serial link: {e}")))?;
        let shared = Arc::new(Shared::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (sh, st, p, baud) = (shared.clone(), stop.clone(), path.clone(), cfg.baud);
        let reader = std::thread::Builder::new()
            .name("serial-link".into())
            .spawn(move || reader(&p, baud, &sh, &st))
            .map_err(|e| RigError::LinkDown(format!("serial link: {e}")))?;
        let rig = SerialRig {
            path: path.clone(),
            cal,
            cfg,
            shared,
            stop,
            reader: Some(reader),
            epoch: 0,
            armed: false,
            arm_seq: None,
            k: 0,
            stuck: [(i32::MIN, 0); 2],
            timeouts_in_row: 0,
            last_checked: None,
        };
        let t_end = Instant::now() + wait;
        let mut g = rig.shared.lock();
        while g.epoch == 0 && Instant::now() < t_end {
            g = rig
                .shared
                .changed
                .wait_timeout(g, t_end.saturating_duration_since(Instant::now()))
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
        let epoch = g.epoch;
        drop(g);
        let mut rig = rig;
        rig.epoch = epoch;
        Ok(rig)
    }

    /// What the link has measured so far.
    pub fn stats(&self) -> LinkStats {
        self.shared.lock().stats.clone()
    }

    /// The calibration in use.
    pub fn calibration(&self) -> Calibration {
        self.cal
    }

    /// Replaces the calibration (after `Calibrate`).
    pub fn set_calibration(&mut self, c: Calibration) {
        self.cal = c;
    }

    /// The last raw sensor frame.
    pub fn last_frame(&self) -> Option<SensorFrame> {
        self.shared.lock().latest
    }

    fn send(&mut self, msg: &HostMsg) -> Result<(), RigError> {
        let mut g = self.shared.lock();
        let seq = g.tx_seq;
        let bytes = wire::encode(seq, msg);
        let Some(port) = g.port.as_mut() else {
            let c = g.stats.down_cause.clone();
            return Err(RigError::LinkDown(format!("serial {}: {c}", self.path)));
        };
        // Stamped before the write: the MCU may answer before a preempted host thread gets
        // back from it, and a send time after the MCU's sample would make the one-way latency
        // estimates of `link_timing` negative.
        let sent = Instant::now();
        if let Err(e) = port.write_all(&bytes).and_then(|()| port.flush()) {
            let cause = format!("write failed ({e}): disconnected");
            mark_down(&mut g, &cause);
            drop(g);
            self.shared.changed.notify_all();
            return Err(RigError::LinkDown(format!("serial {}: {cause}", self.path)));
        }
        g.tx_seq = seq.wrapping_add(1);
        g.stats.frames_tx += 1;
        if matches!(msg, HostMsg::Pwm { .. }) {
            g.pending = Some((seq, sent));
        }
        Ok(())
    }

    fn fault(&self, what: String) -> RigError {
        RigError::LinkDown(format!("serial {}: {what}", self.path))
    }

    /// Waits for the answer to the pending PWM frame (or the first frame after a handshake).
    fn wait_frame(&mut self) -> Result<SensorFrame, RigError> {
        let mut g = self.shared.lock();
        loop {
            if !g.faults.is_empty() {
                let f = std::mem::take(&mut g.faults).join("; ");
                return Err(self.fault(f));
            }
            if g.port.is_none() {
                let c = g.stats.down_cause.clone();
                self.armed = false;
                return Err(self.fault(c));
            }
            if g.epoch != self.epoch {
                // A new handshake: the MCU is disarmed; what was pending is gone.
                if self.epoch != 0 && self.cal.encoder.offset != 0.0 {
                    // An incremental encoder counts from where the bar was when the MCU
                    // started: the calibrated offset holds only if that was its rest stop.
                    tracing::warn!(
                        "serial {}: new handshake (the MCU may have restarted): theta uses the calibrated encoder offset of {} counts, right only if the bar was on its rest stop when the MCU started; re-run `tworotor calibrate --level` if not",
                        self.path,
                        self.cal.encoder.offset
                    );
                }
                self.epoch = g.epoch;
                self.armed = false;
                self.arm_seq = None;
                self.stuck = [(i32::MIN, 0); 2];
                g.pending = None;
            }
            let deadline = match g.pending {
                Some((seq, sent)) => {
                    if g.latest.is_some_and(|s| s.ack == seq) {
                        g.pending = None;
                        break;
                    }
                    sent + self.cfg.reply_timeout
                }
                None => match g.latest {
                    Some(_) => break,
                    None => Instant::now() + self.cfg.reply_timeout,
                },
            };
            let now = Instant::now();
            if now >= deadline {
                g.stats.timeouts += 1;
                g.pending = None;
                self.timeouts_in_row += 1;
                let mut what = format!(
                    "timeout: no sensor frame within {} ms of the PWM command",
                    self.cfg.reply_timeout.as_millis()
                );
                if self.timeouts_in_row >= REHELLO_AFTER {
                    // An MCU that reset behind a port that stayed open waits for a Hello.
                    self.timeouts_in_row = 0;
                    mark_down(
                        &mut g,
                        &format!("{what} ({REHELLO_AFTER} in a row): handshaking again"),
                    );
                    what.push_str("; handshaking again");
                }
                return Err(self.fault(what));
            }
            g = self
                .shared
                .changed
                .wait_timeout(g, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
        self.timeouts_in_row = 0;
        g.latest.ok_or_else(|| self.fault("no sensor frame".into()))
    }

    fn check_frame(&mut self, s: &SensorFrame) -> Result<(), RigError> {
        let mut bad = Vec::new();
        if s.faults & fault::RX_CORRUPT != 0 {
            bad.push("the MCU received a corrupt frame from the host".to_string());
        }
        if s.faults & fault::RX_SEQ_GAP != 0 {
            bad.push("the MCU saw a gap in the host's frames".to_string());
        }
        if s.faults & fault::ACCEL_RANGE != 0 {
            bad.push("accelerometer at the end of its range".to_string());
        }
        if s.faults & fault::GYRO_RANGE != 0 {
            bad.push("gyro at the end of its range".to_string());
        }
        // The host sends non-zero duties only while it believes the MCU armed, so a NOT_ARMED
        // frame (the MCU drove nothing of them) always answers a PWM sent after the Arm, and its
        // state is not Armed: it is reported here, by name.
        let answered_after_arm = match self.arm_seq {
            Some(a) => s.ack.wrapping_sub(a) < 0x8000,
            None => true,
        };
        if self.armed && answered_after_arm {
            self.arm_seq = None;
            if s.state != MotorState::Armed {
                self.armed = false;
                bad.push(if s.faults & fault::WATCHDOG != 0 {
                    "the MCU watchdog cut the motors (it heard no PWM frame in time)".into()
                } else if s.faults & fault::NOT_ARMED != 0 {
                    format!(
                        "the MCU is {:?}, not armed: it ignored the PWM frame's duties (NOT_ARMED)",
                        s.state
                    )
                } else {
                    format!("the MCU is {:?}, not armed", s.state)
                });
            }
        }
        // A live sensor never repeats its raw value for long while the rig flies: its ADC noise
        // and the motion move the last bit. (Not checked disarmed: a quiet sensor at rest may
        // repeat, and calibration must not fail on that.)
        if !self.armed {
            self.stuck = [(i32::MIN, 0); 2];
        }
        for (i, (v, name)) in [
            (i32::from(s.gyro), "gyro"),
            (
                i32::from(s.accel_x) << 16 | i32::from(s.accel_z as u16),
                "accelerometer",
            ),
        ]
        .into_iter()
        .enumerate()
        {
            let (last, n) = &mut self.stuck[i];
            if self.armed && *last == v {
                *n += 1;
                if *n + 1 >= self.cfg.stuck_frames {
                    bad.push(format!(
                        "{name} stuck: the same raw reading {} frames in a row",
                        *n + 1
                    ));
                }
            } else {
                *last = v;
                *n = 0;
            }
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(self.fault(bad.join("; ")))
        }
    }
}

impl Drop for SerialRig {
    fn drop(&mut self) {
        let _ = self.send(&HostMsg::Disarm);
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.reader.take() {
            let _ = t.join();
        }
    }
}

impl Rig for SerialRig {
    fn name(&self) -> String {
        format!("serial:{}", self.path)
    }

    fn read(&mut self) -> Result<RigReading, RigError> {
        let s = self.wait_frame()?;
        // Without a PWM in between, the latest frame comes again: its checks (the stuck-sensor
        // count above all) ran when it came, once.
        let id = (self.epoch, s.ack, s.mcu_time_us);
        if self.last_checked != Some(id) {
            self.last_checked = Some(id);
            self.check_frame(&s)?;
        }
        Ok(RigReading {
            t: self.k as f64 * self.cfg.ts,
            y_a: self.cal.inclination(s.accel_x, s.accel_z),
            y_g: self.cal.rate(s.gyro),
            theta: self.cal.angle(s.encoder),
        })
    }

    fn command(&mut self, u_r: f64, u_l: f64) -> Result<(), RigError> {
        let m = self.cal.motors;
        let (right, left) = if self.armed {
            (
                wire::duty(u_r, m.pwm_min, m.pwm_max),
                wire::duty(u_l, m.pwm_min, m.pwm_max),
            )
        } else {
            (0, 0)
        };
        self.k += 1;
        self.send(&HostMsg::Pwm {
            right,
            left,
            watchdog_ms: self.cfg.watchdog_ms,
        })
    }

    fn arm(&mut self) -> Result<(), RigError> {
        let seq = {
            // Arming happens within the current connection (the frame goes out on its port).
            let g = self.shared.lock();
            self.epoch = g.epoch;
            g.tx_seq
        };
        self.send(&HostMsg::Arm)?;
        self.armed = true;
        self.arm_seq = Some(seq);
        Ok(())
    }

    fn halt(&mut self) -> Result<(), RigError> {
        self.armed = false;
        self.arm_seq = None;
        self.send(&HostMsg::Disarm)
    }

    fn safe_pwm(&self) -> f64 {
        self.cal.motors.pwm_min
    }

    fn pwm_range(&self) -> (f64, f64) {
        (self.cal.motors.pwm_min, self.cal.motors.pwm_max)
    }

    fn u_nom(&self) -> f64 {
        self.cal.motors.u_nom
    }

    fn diagnostics(&self) -> crate::Diagnostics {
        let g = self.shared.lock();
        crate::Diagnostics {
            link: Some(g.stats.clone()),
            raw: g.latest,
        }
    }

    fn calibration(&self) -> Option<Calibration> {
        Some(self.cal)
    }

    fn set_calibration(&mut self, c: Calibration) -> Result<(), RigError> {
        c.validate()
            .map_err(|e| RigError::LinkDown(e.to_string()))?;
        self.cal = c;
        Ok(())
    }
}

fn mark_down(g: &mut LinkState, cause: &str) {
    g.port = None;
    g.pending = None;
    g.stats.connected = false;
    g.stats.down_cause = cause.to_string();
}

/// The reader thread: connect, handshake, decode, and reconnect when the device goes.
fn reader(path: &Endpoint, baud: u32, sh: &Shared, stop: &AtomicBool) {
    let mut first = true;
    while !stop.load(Ordering::SeqCst) {
        let mut port = match path.connect(baud) {
            Ok(p) => p,
            Err(e) => {
                sh.down(&e);
                std::thread::sleep(RECONNECT_EVERY);
                continue;
            }
        };
        let writer = match port.try_clone_port() {
            Ok(w) => w,
            Err(e) => {
                sh.down(&format!("cannot clone the port handle: {e}"));
                std::thread::sleep(RECONNECT_EVERY);
                continue;
            }
        };
        let mut deframer = Deframer::new();
        let (firmware, after) = match handshake(&mut *port, &mut deframer, path, stop) {
            Ok(up) => up,
            Err((cause, wait)) => {
                if let Some(c) = cause {
                    sh.down(&c);
                }
                std::thread::sleep(wait);
                continue;
            }
        };
        let mut rx_next = session_up(sh, writer, firmware, after, &mut first);
        receive(&mut *port, &mut deframer, sh, path, stop, &mut rx_next);
        std::thread::sleep(RECONNECT_EVERY);
    }
}

/// Says Hello with sequence 0 and waits for the MCU's: its firmware name and the frames that
/// came after it, or the cause to report (None: the write failed, retry quietly) and how long
/// to wait before the next try.
#[allow(clippy::type_complexity)]
fn handshake(
    port: &mut dyn Port,
    deframer: &mut Deframer,
    path: &Endpoint,
    stop: &AtomicBool,
) -> Result<(String, Vec<Frame<McuMsg>>), (Option<String>, Duration)> {
    let hello = wire::encode(
        0,
        &HostMsg::Hello {
            version: wire::PROTOCOL_VERSION,
        },
    );
    // Two delimiters first flush whatever half-frame the MCU may hold.
    if port
        .write_all(&[0, 0])
        .and_then(|()| port.write_all(&hello))
        .is_err()
    {
        return Err((None, RECONNECT_EVERY));
    }
    let mut buf = [0u8; 512];
    let t_end = Instant::now() + HELLO_TIMEOUT;
    let mut answer: Option<Result<(u16, String), String>> = None;
    let mut after: Vec<Frame<McuMsg>> = Vec::new();
    while answer.is_none() && Instant::now() < t_end && !stop.load(Ordering::SeqCst) {
        match port.read(&mut buf) {
            Ok(n) if n > 0 => deframer.push::<McuMsg>(&buf[..n], |r| match r {
                Ok(Frame {
                    msg: McuMsg::Hello { version, firmware },
                    seq,
                }) if answer.is_none() => {
                    answer = Some(if version == wire::PROTOCOL_VERSION && seq == 0 {
                        Ok((version, firmware.to_string()))
                    } else {
                        Err(format!(
                            "the MCU speaks protocol v{version} (seq {seq}); this host speaks v{}",
                            wire::PROTOCOL_VERSION
                        ))
                    });
                }
                Ok(f) if answer.is_some() => after.push(f),
                _ => {}
            }),
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(_) => break,
        }
    }
    match answer {
        Some(Ok((_, fw))) => Ok((fw, after)),
        Some(Err(e)) => Err((Some(e), RECONNECT_EVERY * 5)),
        None => Err((
            Some(format!(
                "no Hello from the MCU on {path} within {} ms",
                HELLO_TIMEOUT.as_millis()
            )),
            RECONNECT_EVERY,
        )),
    }
}

/// A new link session after a handshake: the shared state reset for it, the frames that came
/// after the Hello applied; returns the next expected sequence number.
fn session_up(
    sh: &Shared,
    writer: Box<dyn Port>,
    firmware: String,
    after: Vec<Frame<McuMsg>>,
    first: &mut bool,
) -> u16 {
    let mut rx_next: u16 = 1;
    {
        let mut g = sh.lock();
        g.port = Some(writer);
        g.tx_seq = 1;
        g.epoch += 1;
        g.latest = None;
        g.pending = None;
        g.faults.clear();
        g.corrupt_unpaired = 0;
        g.timing.new_session();
        g.stats.connected = true;
        g.stats.firmware = firmware;
        g.stats.down_cause.clear();
        if !*first {
            g.stats.reconnects += 1;
        }
        *first = false;
        for f in after {
            on_frame(&mut g, Ok(f), &mut rx_next);
        }
    }
    sh.changed.notify_all();
    rx_next
}

/// Receives frames until the device goes away (or the loop thread asks for a new handshake).
fn receive(
    port: &mut dyn Port,
    deframer: &mut Deframer,
    sh: &Shared,
    path: &Endpoint,
    stop: &AtomicBool,
    rx_next: &mut u16,
) {
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::SeqCst) {
        match port.read(&mut buf) {
            Ok(0) => {
                // EOF on a tty or a TCP link: the other end hung up.
                sh.down("disconnected (end of file)");
                return;
            }
            Ok(n) => {
                let mut g = sh.lock();
                let mut frames = Vec::new();
                deframer.push::<McuMsg>(&buf[..n], |r| frames.push(r));
                for f in frames {
                    on_frame(&mut g, f, rx_next);
                }
                drop(g);
                sh.changed.notify_all();
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                if sh.lock().port.is_none() {
                    return; // the loop thread asked for a new handshake
                }
                // Still there? A vanished device shows up as a failing read soon after.
                if path.vanished() {
                    sh.down(&format!("disconnected ({path} is gone)"));
                    return;
                }
            }
            Err(e) => {
                sh.down(&format!("disconnected ({e})"));
                return;
            }
        }
    }
}

fn on_frame(g: &mut LinkState, f: Result<Frame<McuMsg>, wire::FrameError>, rx_next: &mut u16) {
    match f {
        Err(e) => {
            g.stats.corrupt += 1;
            g.corrupt_unpaired += 1;
            g.faults.push(format!("corrupt frame from the MCU ({e})"));
        }
        Ok(f) => {
            g.stats.frames_rx += 1;
            let gap = u64::from(f.seq.wrapping_sub(*rx_next));
            // The corrupt frames since the last good one had their sequence numbers: a frame
            // is counted once, as corrupt, and only what they leave unexplained is lost.
            let lost = gap.saturating_sub(std::mem::take(&mut g.corrupt_unpaired));
            if lost > 0 {
                g.stats.frames_lost += lost;
                g.faults.push(format!(
                    "sequence gap: expected frame {}, got {} ({lost} lost)",
                    *rx_next, f.seq
                ));
            }
            *rx_next = f.seq.wrapping_add(1);
            match f.msg {
                McuMsg::Hello { .. } => g
                    .faults
                    .push("unexpected Hello from the MCU (did it reset?)".into()),
                McuMsg::Sensor(s) => {
                    if let Some((seq, sent)) = g.pending
                        && s.ack == seq
                    {
                        g.stats.timing = g.timing.record(sent, Instant::now(), s.mcu_time_us);
                    }
                    if s.faults & fault::NOT_ARMED != 0 {
                        g.stats.not_armed += 1;
                    }
                    g.stats.mcu_state = Some(s.state);
                    g.latest = Some(s);
                }
            }
        }
    }
}
