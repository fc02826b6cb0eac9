//! The link state machine of docs/hardware-protocol.md §4–§8, as the MCU runs it: Hello and the
//! version, Arm, Disarm, Pwm with its watchdog deadline and one Sensor reply per Pwm, the watchdog
//! that cuts both motors and latches until the next Arm, and the fault bits.
//!
//! It never trusts the host: a corrupt frame is dropped and counted (and flagged `RX_CORRUPT`);
//! a frame behind the expected seq (stale or duplicated) is dropped, counted and flagged
//! `RX_SEQ_GAP`, and a frame ahead of it (frames lost on the way) is applied, counted and flagged
//! `RX_SEQ_GAP`; a Pwm while not armed or after its deadline drives nothing; a duty above the
//! configured maximum, or a `watchdog_ms` above `max_watchdog_ms`, is clamped and flagged
//! `DUTY_CLAMPED`; and a silent host trips the watchdog (checked by [`Link::poll`], and again
//! before every frame is applied, so a late frame cannot revive an expired deadline).

use crate::hw::{Hardware, LinkEvent, Outgoing};
use tworotor_wire::{
    Deframer, FirmwareName, Frame, FrameError, HostMsg, McuMsg, MotorState, PROTOCOL_VERSION,
    SensorFrame, fault,
};

/// The watchdog after an `Arm`, until the first Pwm brings its own deadline (µs), or
/// `max_watchdog_ms` if that is shorter.
pub const ARM_WATCHDOG_US: u64 = 500_000;

/// The longest watchdog deadline a board accepts from the host unless it sets its own (ms): a
/// buggy host that asks for 65 s and dies leaves the motors running at most this long.
pub const DEFAULT_MAX_WATCHDOG_MS: u16 = 1000;

/// A board's link settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkConfig {
    /// The firmware's self-description in its Hello.
    pub firmware: FirmwareName,
    /// The largest duty the firmware outputs; larger commanded duties are clamped and flagged.
    pub max_duty: u16,
    /// The longest watchdog deadline the firmware takes from a Pwm (ms); a longer `watchdog_ms`
    /// is clamped to it and flagged `DUTY_CLAMPED` (e.g. [`DEFAULT_MAX_WATCHDOG_MS`]).
    pub max_watchdog_ms: u16,
}

/// What the firmware counted since reset (a Hello does not clear them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Valid host frames.
    pub frames: u32,
    /// Host frames refused as corrupt (COBS, length, CRC, payload, field checks).
    pub corrupt: u32,
    /// Valid host frames ahead of the expected seq (frames lost on the way): applied.
    pub seq_gaps: u32,
    /// Valid host frames behind the expected seq (stale or duplicated): dropped.
    pub stale: u32,
    /// Pwm frames with a non-zero duty while not armed (nothing driven).
    pub not_armed: u32,
    /// Pwm frames with a duty clamped to `max_duty`.
    pub clamped: u32,
    /// Pwm frames with a `watchdog_ms` clamped to `max_watchdog_ms`.
    pub watchdog_clamped: u32,
    /// Watchdog trips.
    pub watchdog_trips: u32,
    /// Frames ignored before the first Hello.
    pub before_hello: u32,
}

/// The MCU side of the link.
#[derive(Debug)]
pub struct Link {
    cfg: LinkConfig,
    deframer: Deframer,
    session: bool,
    tx_seq: u16,
    rx_expected: u16,
    state: MotorState,
    motors: [u16; 2],
    /// The watchdog deadline while armed, and when it was set (µs).
    deadline: Option<(u64, u64)>,
    watchdog_latched: bool,
    pending: u16,
    counters: Counters,
}

impl Link {
    /// The firmware at power-up: disarmed, outputs off, deaf until a Hello. Call
    /// [`Link::power_up`] once the hardware is there to set the outputs off.
    pub fn new(cfg: LinkConfig) -> Link {
        Link {
            cfg,
            deframer: Deframer::new(),
            session: false,
            tx_seq: 0,
            rx_expected: 0,
            state: MotorState::Disarmed,
            motors: [0; 2],
            deadline: None,
            watchdog_latched: false,
            pending: 0,
            counters: Counters::default(),
        }
    }

    /// Sets the outputs off: the first thing a board does after reset.
    pub fn power_up<H: Hardware>(&mut self, hw: &mut H) {
        self.motors = [0; 2];
        hw.set_motors(0, 0);
    }

    /// An MCU reset behind an open port: back to power-up (the counters survive, for tests).
    pub fn reset<H: Hardware>(&mut self, hw: &mut H) {
        let counters = self.counters;
        *self = Link::new(self.cfg);
        self.counters = counters;
        self.power_up(hw);
    }

    pub fn state(&self) -> MotorState {
        self.state
    }

    /// Whether a Hello has opened a session since reset.
    pub fn in_session(&self) -> bool {
        self.session
    }

    /// Whether a watchdog trip is latched (`WATCHDOG` in every sensor frame): from the trip until
    /// the next Arm or Hello, through a Disarm too.
    pub fn watchdog_latched(&self) -> bool {
        self.watchdog_latched
    }

    pub fn motors(&self) -> [u16; 2] {
        self.motors
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Forgets a half-received frame (the transport went away mid-frame).
    pub fn drop_partial_frame(&mut self) {
        self.deframer = Deframer::new();
    }

    /// Feeds bytes from the host; answers through `hw.send`.
    pub fn on_bytes<H: Hardware>(&mut self, bytes: &[u8], hw: &mut H) {
        let mut deframer = core::mem::take(&mut self.deframer);
        deframer.push::<HostMsg>(bytes, |f| self.on_frame(f, hw));
        self.deframer = deframer;
    }

    /// The watchdog: call it often (every loop turn, or from a timer).
    pub fn poll<H: Hardware>(&mut self, hw: &mut H) {
        let now = hw.now_us();
        if self.state == MotorState::Armed
            && let Some((at, set)) = self.deadline
            && now >= at
        {
            self.motors = [0; 2];
            hw.set_motors(0, 0);
            self.state = MotorState::WatchdogTripped;
            self.watchdog_latched = true;
            self.deadline = None;
            self.counters.watchdog_trips += 1;
            hw.event(LinkEvent::WatchdogTripped {
                since_us: now - set,
                deadline_us: at - set,
            });
        }
    }

    fn on_frame<H: Hardware>(&mut self, f: Result<Frame<HostMsg>, FrameError>, hw: &mut H) {
        self.poll(hw);
        let f = match f {
            Ok(f) => f,
            Err(e) => {
                self.counters.corrupt += 1;
                self.pending |= fault::RX_CORRUPT;
                hw.event(LinkEvent::Refused(e));
                return;
            }
        };
        if let HostMsg::Hello { version } = f.msg {
            self.counters.frames += 1;
            self.hello(f.seq, version, hw);
            return;
        }
        if !self.session {
            self.counters.before_hello += 1;
            return;
        }
        self.counters.frames += 1;
        let ahead = f.seq.wrapping_sub(self.rx_expected);
        if ahead != 0 {
            self.pending |= fault::RX_SEQ_GAP;
            hw.event(LinkEvent::SeqGap(self.rx_expected, f.seq));
            if ahead >= 0x8000 {
                // Behind the expected seq: a stale or duplicated frame. Dropped (not applied, not
                // answered, the expected seq kept), except a Disarm: disarming is never unsafe.
                self.counters.stale += 1;
                if f.msg == HostMsg::Disarm {
                    self.host_disarm(hw);
                }
                return;
            }
            // Ahead: frames were lost on the way. Applied, and the expected seq resyncs.
            self.counters.seq_gaps += 1;
        }
        self.rx_expected = f.seq.wrapping_add(1);
        match f.msg {
            HostMsg::Hello { .. } => {}
            HostMsg::Arm => {
                self.state = MotorState::Armed;
                self.watchdog_latched = false;
                let now = hw.now_us();
                let max_us = u64::from(self.cfg.max_watchdog_ms) * 1000;
                self.deadline = Some((now + ARM_WATCHDOG_US.min(max_us), now));
                hw.event(LinkEvent::Armed);
            }
            HostMsg::Disarm => self.host_disarm(hw),
            HostMsg::Pwm {
                right,
                left,
                watchdog_ms,
            } => {
                if self.state == MotorState::Armed {
                    let max = self.cfg.max_duty;
                    if right > max || left > max {
                        self.counters.clamped += 1;
                        self.pending |= fault::DUTY_CLAMPED;
                        hw.event(LinkEvent::Clamped);
                    }
                    let max_w = self.cfg.max_watchdog_ms;
                    if watchdog_ms > max_w {
                        self.counters.watchdog_clamped += 1;
                        self.pending |= fault::DUTY_CLAMPED;
                        hw.event(LinkEvent::Clamped);
                    }
                    self.motors = [right.min(max), left.min(max)];
                    hw.set_motors(self.motors[0], self.motors[1]);
                    let now = hw.now_us();
                    let w = watchdog_ms.min(max_w);
                    self.deadline = Some((now + u64::from(w) * 1000, now));
                } else if right != 0 || left != 0 {
                    self.counters.not_armed += 1;
                    self.pending |= fault::NOT_ARMED;
                }
                hw.period(self.motors[0], self.motors[1]);
                self.send_sensor(f.seq, hw);
            }
        }
    }

    fn hello<H: Hardware>(&mut self, seq: u16, version: u16, hw: &mut H) {
        self.session = true;
        self.tx_seq = 0;
        self.rx_expected = seq.wrapping_add(1);
        self.pending = 0;
        self.watchdog_latched = false;
        self.disarm(hw);
        hw.event(LinkEvent::Hello(version));
        let hello = McuMsg::Hello {
            version: PROTOCOL_VERSION,
            firmware: self.cfg.firmware,
        };
        self.send(&hello, Outgoing::Hello, hw);
        self.send_sensor(seq, hw);
    }

    /// The host's Disarm (the latch, if any, stays).
    fn host_disarm<H: Hardware>(&mut self, hw: &mut H) {
        if self.state != MotorState::Disarmed {
            hw.event(LinkEvent::Disarmed);
        }
        self.disarm(hw);
    }

    fn disarm<H: Hardware>(&mut self, hw: &mut H) {
        self.motors = [0; 2];
        hw.set_motors(0, 0);
        self.state = MotorState::Disarmed;
        self.deadline = None;
    }

    fn send_sensor<H: Hardware>(&mut self, ack: u16, hw: &mut H) {
        let raw = hw.sample();
        let mut faults = raw.range_faults() | self.pending;
        if self.watchdog_latched {
            faults |= fault::WATCHDOG;
        }
        self.pending = 0;
        let s = SensorFrame {
            ack,
            // The wire carries the low 32 bits (it wraps after 71.6 min, as documented).
            mcu_time_us: hw.now_us() as u32,
            accel_x: raw.accel_x,
            accel_z: raw.accel_z,
            gyro: raw.gyro,
            encoder: raw.encoder,
            motor_r: self.motors[0],
            motor_l: self.motors[1],
            state: self.state,
            faults,
        };
        self.send(&McuMsg::Sensor(s), Outgoing::Sensor, hw);
    }

    fn send<H: Hardware>(&mut self, m: &McuMsg, what: Outgoing, hw: &mut H) {
        let frame = tworotor_wire::encode(self.tx_seq, m);
        self.tx_seq = self.tx_seq.wrapping_add(1);
        hw.send(&frame, what);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hw::RawSample;
    extern crate std;
    use std::vec::Vec;

    #[derive(Default)]
    struct Mock {
        now: u64,
        motors: [u16; 2],
        sets: u32,
        periods: u32,
        sent: Vec<Frame<McuMsg>>,
        events: Vec<LinkEvent>,
    }

    impl Hardware for Mock {
        fn now_us(&mut self) -> u64 {
            self.now
        }
        fn set_motors(&mut self, r: u16, l: u16) {
            self.motors = [r, l];
            self.sets += 1;
        }
        fn sample(&mut self) -> RawSample {
            RawSample {
                accel_x: 1,
                accel_z: 1000,
                gyro: -3,
                encoder: 7,
            }
        }
        fn send(&mut self, frame: &[u8], _what: Outgoing) {
            let f = tworotor_wire::decode(&frame[..frame.len() - 1]).expect("own frame decodes");
            self.sent.push(f);
        }
        fn period(&mut self, _r: u16, _l: u16) {
            self.periods += 1;
        }
        fn event(&mut self, e: LinkEvent) {
            self.events.push(e);
        }
    }

    fn link(max_duty: u16) -> (Link, Mock) {
        let mut hw = Mock::default();
        let mut l = Link::new(LinkConfig {
            firmware: FirmwareName::truncated("test-fw"),
            max_duty,
            max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
        });
        l.power_up(&mut hw);
        (l, hw)
    }

    fn host(l: &mut Link, hw: &mut Mock, seq: u16, m: HostMsg) {
        l.on_bytes(&tworotor_wire::encode(seq, &m), hw);
    }

    fn pwm(right: u16, left: u16, watchdog_ms: u16) -> HostMsg {
        HostMsg::Pwm {
            right,
            left,
            watchdog_ms,
        }
    }

    fn last_sensor(hw: &Mock) -> SensorFrame {
        match hw.sent.last().map(|f| &f.msg) {
            Some(McuMsg::Sensor(s)) => *s,
            other => panic!("no sensor frame: {other:?}"),
        }
    }

    /// A session opened and armed at t = 1 s; the next host seq is 2.
    fn armed() -> (Link, Mock) {
        let (mut l, mut hw) = link(u16::MAX);
        hw.now = 1_000_000;
        host(&mut l, &mut hw, 0, HostMsg::Hello { version: 1 });
        host(&mut l, &mut hw, 1, HostMsg::Arm);
        (l, hw)
    }

    #[test]
    fn deaf_until_hello_then_hello_and_one_sensor_frame() {
        let (mut l, mut hw) = link(u16::MAX);
        host(&mut l, &mut hw, 0, HostMsg::Arm);
        host(&mut l, &mut hw, 1, pwm(100, 100, 100));
        assert!(hw.sent.is_empty());
        assert_eq!(l.counters().before_hello, 2);
        assert_eq!(hw.motors, [0, 0]);
        host(&mut l, &mut hw, 0, HostMsg::Hello { version: 9 });
        assert_eq!(hw.sent.len(), 2);
        assert_eq!(
            hw.sent[0],
            Frame {
                seq: 0,
                msg: McuMsg::Hello {
                    version: PROTOCOL_VERSION,
                    firmware: FirmwareName::truncated("test-fw"),
                },
            }
        );
        assert_eq!(hw.sent[1].seq, 1);
        let s = last_sensor(&hw);
        assert_eq!((s.ack, s.state, s.faults), (0, MotorState::Disarmed, 0));
        assert_eq!((s.accel_x, s.accel_z, s.gyro, s.encoder), (1, 1000, -3, 7));
        assert_eq!(hw.events, [LinkEvent::Hello(9)]);
    }

    #[test]
    fn pwm_while_disarmed_drives_nothing_and_is_answered() {
        let (mut l, mut hw) = link(u16::MAX);
        host(&mut l, &mut hw, 0, HostMsg::Hello { version: 1 });
        let sets = hw.sets;
        host(&mut l, &mut hw, 1, pwm(30000, 0, 100));
        let s = last_sensor(&hw);
        assert_eq!((s.ack, s.motor_r, s.faults), (1, 0, fault::NOT_ARMED));
        assert_eq!(hw.motors, [0, 0]);
        assert_eq!(hw.sets, sets, "the outputs were not touched");
        // The flag reports one frame only; a zero duty is not flagged.
        host(&mut l, &mut hw, 2, pwm(0, 0, 100));
        assert_eq!(last_sensor(&hw).faults, 0);
        assert_eq!(l.counters().not_armed, 1);
    }

    #[test]
    fn armed_pwm_is_applied_then_one_sensor_frame_per_pwm() {
        let (mut l, mut hw) = armed();
        assert_eq!(hw.events.last(), Some(&LinkEvent::Armed));
        let n = hw.sent.len();
        host(&mut l, &mut hw, 2, pwm(40000, 20000, 100));
        host(&mut l, &mut hw, 3, pwm(41000, 21000, 100));
        assert_eq!(hw.sent.len(), n + 2);
        assert_eq!(hw.periods, 2);
        let s = last_sensor(&hw);
        assert_eq!(
            (s.ack, s.motor_r, s.motor_l, s.state, s.faults),
            (3, 41000, 21000, MotorState::Armed, 0)
        );
        assert_eq!(hw.motors, [41000, 21000]);
        assert_eq!(hw.sent.last().map(|f| f.seq), Some(3));
    }

    #[test]
    fn watchdog_cuts_at_its_deadline_and_latches_until_arm() {
        let (mut l, mut hw) = armed();
        host(&mut l, &mut hw, 2, pwm(40000, 40000, 100));
        let t0 = hw.now;
        hw.now = t0 + 99_999;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::Armed);
        assert_eq!(hw.motors, [40000, 40000]);
        hw.now = t0 + 100_000;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::WatchdogTripped);
        assert_eq!(hw.motors, [0, 0]);
        assert_eq!(
            hw.events.last(),
            Some(&LinkEvent::WatchdogTripped {
                since_us: 100_000,
                deadline_us: 100_000
            })
        );
        // Later Pwm frames drive nothing; WATCHDOG stays set, through a Disarm too.
        host(&mut l, &mut hw, 3, pwm(40000, 40000, 100));
        assert_eq!(hw.motors, [0, 0]);
        let s = last_sensor(&hw);
        assert_eq!(s.faults, fault::WATCHDOG | fault::NOT_ARMED);
        host(&mut l, &mut hw, 4, HostMsg::Disarm);
        host(&mut l, &mut hw, 5, pwm(0, 0, 100));
        assert_eq!(last_sensor(&hw).faults, fault::WATCHDOG);
        assert_eq!(last_sensor(&hw).state, MotorState::Disarmed);
        // The latch is there for a board to show (the LED), though the state says Disarmed.
        assert!(l.watchdog_latched());
        host(&mut l, &mut hw, 6, HostMsg::Arm);
        assert!(!l.watchdog_latched());
        host(&mut l, &mut hw, 7, pwm(1, 1, 100));
        let s = last_sensor(&hw);
        assert_eq!((s.faults, s.state, s.motor_r), (0, MotorState::Armed, 1));
        assert_eq!(l.counters().watchdog_trips, 1);
    }

    #[test]
    fn a_long_watchdog_is_clamped_to_the_maximum_and_flagged() {
        let (mut l, mut hw) = armed();
        // A buggy host asks for 60 s, then falls silent.
        host(&mut l, &mut hw, 2, pwm(40000, 40000, 60_000));
        let s = last_sensor(&hw);
        assert_eq!((s.motor_r, s.faults), (40000, fault::DUTY_CLAMPED));
        assert_eq!(l.counters().watchdog_clamped, 1);
        assert_eq!(l.counters().clamped, 0, "the duties were in range");
        let t0 = hw.now;
        let max_us = u64::from(DEFAULT_MAX_WATCHDOG_MS) * 1000;
        hw.now = t0 + max_us - 1;
        l.poll(&mut hw);
        assert_eq!((l.state(), hw.motors), (MotorState::Armed, [40000, 40000]));
        hw.now = t0 + max_us;
        l.poll(&mut hw);
        assert_eq!(
            (l.state(), hw.motors),
            (MotorState::WatchdogTripped, [0, 0])
        );
        assert_eq!(
            hw.events.last(),
            Some(&LinkEvent::WatchdogTripped {
                since_us: 1_000_000,
                deadline_us: 1_000_000
            })
        );
        // The maximum itself is taken as it is, and not flagged.
        let (mut l, mut hw) = armed();
        host(&mut l, &mut hw, 2, pwm(1, 1, DEFAULT_MAX_WATCHDOG_MS));
        assert_eq!(last_sensor(&hw).faults, 0);
        hw.now += max_us - 1;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::Armed);
    }

    #[test]
    fn the_arm_watchdog_is_capped_by_a_shorter_maximum() {
        let mut hw = Mock::default();
        let mut l = Link::new(LinkConfig {
            firmware: FirmwareName::truncated("test-fw"),
            max_duty: u16::MAX,
            max_watchdog_ms: 200,
        });
        host(&mut l, &mut hw, 0, HostMsg::Hello { version: 1 });
        host(&mut l, &mut hw, 1, HostMsg::Arm);
        hw.now += 199_999;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::Armed);
        hw.now += 1;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::WatchdogTripped);
    }

    #[test]
    fn stale_frames_are_dropped_and_forward_gaps_resync() {
        let (mut l, mut hw) = armed();
        host(&mut l, &mut hw, 2, pwm(40000, 20000, 100));
        host(&mut l, &mut hw, 3, pwm(41000, 21000, 100));
        let n = hw.sent.len();
        // Seq 2 again (a duplicate) and 0x8004 (0x8000 behind the expected 4, the farthest a u16
        // difference reaches): dropped.
        host(&mut l, &mut hw, 2, pwm(60000, 60000, 100));
        host(
            &mut l,
            &mut hw,
            4u16.wrapping_sub(0x8000),
            pwm(60000, 60000, 100),
        );
        assert_eq!(hw.sent.len(), n, "a stale frame is not answered");
        assert_eq!(hw.motors, [41000, 21000], "nor applied");
        assert_eq!((l.counters().stale, l.counters().seq_gaps), (2, 0));
        assert_eq!(hw.events.last(), Some(&LinkEvent::SeqGap(4, 0x8004)));
        // The expected seq stayed 4: it is applied, and reports the stale frames.
        host(&mut l, &mut hw, 4, pwm(42000, 22000, 100));
        let s = last_sensor(&hw);
        assert_eq!((s.ack, s.motor_r, s.faults), (4, 42000, fault::RX_SEQ_GAP));
        // 0x7FFF ahead of the expected 5 (frames lost on the way): applied, and resynced.
        let far = 5u16.wrapping_add(0x7fff);
        host(&mut l, &mut hw, far, pwm(43000, 23000, 100));
        let s = last_sensor(&hw);
        assert_eq!(
            (s.ack, s.motor_r, s.faults),
            (far, 43000, fault::RX_SEQ_GAP)
        );
        assert_eq!(l.counters().seq_gaps, 1);
        // Across the wrap from 0xFFFF to 0: in order, no flag.
        let (mut l, mut hw) = link(u16::MAX);
        host(&mut l, &mut hw, 0xfffe, HostMsg::Hello { version: 1 });
        host(&mut l, &mut hw, 0xffff, HostMsg::Arm);
        host(&mut l, &mut hw, 0, pwm(2, 2, 100));
        let s = last_sensor(&hw);
        assert_eq!(
            (s.ack, s.motor_r, s.state, s.faults),
            (0, 2, MotorState::Armed, 0)
        );
        assert_eq!((l.counters().stale, l.counters().seq_gaps), (0, 0));
        // A stale Disarm still disarms: disarming is never unsafe.
        host(&mut l, &mut hw, 0xfffe, HostMsg::Disarm);
        assert_eq!((l.state(), hw.motors), (MotorState::Disarmed, [0, 0]));
        assert_eq!(l.counters().stale, 1);
    }

    #[test]
    fn the_arm_watchdog_runs_until_the_first_pwm() {
        let (mut l, mut hw) = armed();
        hw.now += ARM_WATCHDOG_US - 1;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::Armed);
        hw.now += 1;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::WatchdogTripped);
    }

    #[test]
    fn a_pwm_after_an_expired_deadline_drives_nothing_even_without_a_poll() {
        let (mut l, mut hw) = armed();
        host(&mut l, &mut hw, 2, pwm(40000, 40000, 50));
        hw.now += 50_001;
        // No poll in between: the frame itself must find the deadline passed.
        host(&mut l, &mut hw, 3, pwm(50000, 50000, 50));
        assert_eq!(hw.motors, [0, 0]);
        let s = last_sensor(&hw);
        assert_eq!(s.state, MotorState::WatchdogTripped);
        assert_eq!(
            (s.motor_r, s.faults),
            (0, fault::WATCHDOG | fault::NOT_ARMED)
        );
    }

    #[test]
    fn corrupt_frames_are_dropped_counted_and_flagged_once() {
        let (mut l, mut hw) = armed();
        let n = hw.sent.len();
        let mut bad = tworotor_wire::encode(2, &pwm(65535, 65535, 100));
        let i = bad.len() / 2;
        bad[i] ^= 0x01;
        l.on_bytes(&bad, &mut hw);
        // Garbage, an oversize run and a zero watchdog, all refused.
        l.on_bytes(&[7, 7, 7, 0], &mut hw);
        l.on_bytes(&tworotor_wire::encode(2, &pwm(1, 1, 0)), &mut hw);
        assert_eq!(hw.sent.len(), n, "nothing answered");
        assert_eq!(hw.motors, [0, 0], "nothing applied");
        assert_eq!(l.counters().corrupt, 3);
        assert!(matches!(
            hw.events.last(),
            Some(LinkEvent::Refused(FrameError::Payload(_)))
        ));
        // The host's seq moved on past the refused frame: the next one is a gap too.
        host(&mut l, &mut hw, 3, pwm(100, 200, 100));
        let s = last_sensor(&hw);
        assert_eq!(s.faults, fault::RX_CORRUPT | fault::RX_SEQ_GAP);
        assert_eq!((s.motor_r, s.motor_l), (100, 200));
        host(&mut l, &mut hw, 4, pwm(100, 200, 100));
        assert_eq!(last_sensor(&hw).faults, 0);
        assert_eq!(l.counters().seq_gaps, 1);
    }

    #[test]
    fn duties_above_the_maximum_are_clamped_and_flagged() {
        let (mut l, mut hw) = link(50_000);
        host(&mut l, &mut hw, 0, HostMsg::Hello { version: 1 });
        host(&mut l, &mut hw, 1, HostMsg::Arm);
        host(&mut l, &mut hw, 2, pwm(60_000, 10_000, 100));
        assert_eq!(hw.motors, [50_000, 10_000]);
        let s = last_sensor(&hw);
        assert_eq!((s.motor_r, s.faults), (50_000, fault::DUTY_CLAMPED));
        assert_eq!(l.counters().clamped, 1);
    }

    #[test]
    fn hello_disarms_resets_the_sequence_and_clears_the_latch() {
        let (mut l, mut hw) = armed();
        host(&mut l, &mut hw, 2, pwm(40000, 40000, 10));
        hw.now += 20_000;
        l.poll(&mut hw);
        assert_eq!(l.state(), MotorState::WatchdogTripped);
        host(&mut l, &mut hw, 0, HostMsg::Hello { version: 1 });
        assert_eq!(hw.sent[hw.sent.len() - 2].seq, 0);
        let s = last_sensor(&hw);
        assert_eq!((s.state, s.faults), (MotorState::Disarmed, 0));
        // An MCU reset makes it deaf again.
        l.reset(&mut hw);
        let n = hw.sent.len();
        host(&mut l, &mut hw, 1, pwm(0, 0, 100));
        assert_eq!(hw.sent.len(), n);
    }

    #[test]
    fn range_faults_at_the_ends_of_an_i16() {
        let r = |x, z, g| {
            RawSample {
                accel_x: x,
                accel_z: z,
                gyro: g,
                encoder: 0,
            }
            .range_faults()
        };
        assert_eq!(r(32766, -32766, 0), 0);
        assert_eq!(r(32767, 0, 0), fault::ACCEL_RANGE);
        assert_eq!(r(0, i16::MIN, 0), fault::ACCEL_RANGE);
        assert_eq!(r(0, 0, -32767), fault::GYRO_RANGE);
    }
}
