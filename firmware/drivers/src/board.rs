//! A real rig as the firmware core's `Hardware`: the two ESCs, the MPU-6050 with its axes mapped
//! onto the protocol's (along the bar, normal to it, about the pivot), the encoder counter, a
//! monotonic clock, and a transmit buffer the board's transport drains (the core's `send` is
//! synchronous; a USB or UART writer empties the buffer after each call into the core).
//!
//! A failed IMU read is reported to the host as readings at the end of their range, which sets
//! `ACCEL_RANGE` and `GYRO_RANGE` in that sensor frame: the host treats both as a link fault and
//! disarms (docs/hardware-protocol.md §8 has no other bit for it). The board counts the failures.
//! An IMU that failed its `init` (or a read) is initialized again before the next sample, so a
//! part that was unplugged or browned out comes back configured, never asleep.

use crate::encoder::EncoderCounter;
use crate::esc::Esc;
use crate::mpu6050::{self, Mpu6050, Reading};
use embedded_hal::i2c::I2c;
use embedded_hal::pwm::SetDutyCycle;
use tworotor_firmware::{Hardware, Outgoing, RawSample};

/// Microseconds since reset, monotonic.
pub trait Monotonic {
    fn now_us(&mut self) -> u64;
}

/// An IMU axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

/// An IMU axis and whether to negate it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignedAxis {
    pub axis: Axis,
    pub negate: bool,
}

impl SignedAxis {
    pub const fn plus(axis: Axis) -> SignedAxis {
        SignedAxis {
            axis,
            negate: false,
        }
    }

    pub const fn minus(axis: Axis) -> SignedAxis {
        SignedAxis { axis, negate: true }
    }

    fn pick(self, v: [i16; 3]) -> i16 {
        let x = v[self.axis as usize];
        // -(-32768) saturates to 32767: still the end of the range, still flagged.
        if self.negate { x.saturating_neg() } else { x }
    }
}

/// How the MPU-6050 sits on the bar (docs/hardware-protocol.md §7.6: `accel_x` grows with θ,
/// `accel_z` reads +1 g level; the gyro's sign can also be fixed in the calibration).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Axes {
    /// The accelerometer axis along the bar (the protocol's `accel_x`).
    pub bar: SignedAxis,
    /// The accelerometer axis normal to the bar, up at level (`accel_z`).
    pub normal: SignedAxis,
    /// The gyro axis of the pivot (`gyro`).
    pub pivot: SignedAxis,
}

impl Default for Axes {
    /// The breakout flat on the bar, X along it, Z up: the pivot is Y.
    fn default() -> Axes {
        Axes {
            bar: SignedAxis::plus(Axis::X),
            normal: SignedAxis::plus(Axis::Z),
            pivot: SignedAxis::plus(Axis::Y),
        }
    }
}

impl Axes {
    /// The protocol's (accel_x, accel_z, gyro) of a reading.
    pub fn map(&self, r: &Reading) -> (i16, i16, i16) {
        (
            self.bar.pick(r.accel),
            self.normal.pick(r.accel),
            self.pivot.pick(r.gyro),
        )
    }
}

/// Room for the frames of one call into the core (a Hello and a Sensor frame: 84 bytes).
pub const TX_CAPACITY: usize = 256;

/// What the board counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BoardCounters {
    /// Failed IMU reads (each reported as a range fault).
    pub imu_errors: u32,
    /// Frames dropped because the transport had not drained the buffer.
    pub tx_overflows: u32,
}

/// The rig's hardware.
#[derive(Debug)]
pub struct RigBoard<I, P, E, C> {
    imu: Mpu6050<I>,
    esc: [Esc<P>; 2],
    encoder: E,
    clock: C,
    axes: Axes,
    tx: [u8; TX_CAPACITY],
    tx_len: usize,
    counters: BoardCounters,
    last_imu_error: Option<mpu6050::Error>,
    imu_ready: bool,
}

impl<I: I2c, P: SetDutyCycle, E: EncoderCounter, C: Monotonic> RigBoard<I, P, E, C> {
    /// The ESCs (right, left) must already be at their off pulse (`Esc::new` does that). The IMU
    /// is initialized here; if that fails, `imu_error` says why and the first sample retries.
    pub fn new(imu: Mpu6050<I>, esc: [Esc<P>; 2], encoder: E, clock: C, axes: Axes) -> Self {
        let mut b = RigBoard {
            imu,
            esc,
            encoder,
            clock,
            axes,
            tx: [0; TX_CAPACITY],
            tx_len: 0,
            counters: BoardCounters::default(),
            last_imu_error: None,
            imu_ready: false,
        };
        b.init_imu();
        b
    }

    fn init_imu(&mut self) {
        match self.imu.init() {
            Ok(()) => self.imu_ready = true,
            Err(e) => {
                self.imu_ready = false;
                self.last_imu_error = Some(e);
            }
        }
    }

    fn read_imu(&mut self) -> Result<Reading, mpu6050::Error> {
        if !self.imu_ready {
            self.imu.init()?;
            self.imu_ready = true;
        }
        self.imu.read().inspect_err(|_| self.imu_ready = false)
    }

    /// Moves up to `out.len()` pending bytes to `out`; returns how many.
    pub fn drain_tx(&mut self, out: &mut [u8]) -> usize {
        let n = self.tx_len.min(out.len());
        out[..n].copy_from_slice(&self.tx[..n]);
        self.tx.copy_within(n..self.tx_len, 0);
        self.tx_len -= n;
        n
    }

    /// Bytes waiting for the transport.
    pub fn pending_tx(&self) -> usize {
        self.tx_len
    }

    /// Drops the pending bytes (the transport could not send them; the host sees a gap).
    pub fn clear_tx(&mut self) {
        self.tx_len = 0;
    }

    pub fn counters(&self) -> BoardCounters {
        self.counters
    }

    /// The last IMU read's error, `None` once a read succeeds again.
    pub fn imu_error(&self) -> Option<mpu6050::Error> {
        self.last_imu_error
    }

    /// The duties the ESCs output (right, left).
    pub fn duties(&self) -> [u16; 2] {
        [self.esc[0].duty(), self.esc[1].duty()]
    }

    pub fn encoder(&self) -> &E {
        &self.encoder
    }
}

impl<I: I2c, P: SetDutyCycle, E: EncoderCounter, C: Monotonic> Hardware for RigBoard<I, P, E, C> {
    fn now_us(&mut self) -> u64 {
        self.clock.now_us()
    }

    fn set_motors(&mut self, right: u16, left: u16) {
        self.esc[0].set(right);
        self.esc[1].set(left);
    }

    fn sample(&mut self) -> RawSample {
        let encoder = self.encoder.count();
        match self.read_imu() {
            Ok(r) => {
                self.last_imu_error = None;
                let (accel_x, accel_z, gyro) = self.axes.map(&r);
                RawSample {
                    accel_x,
                    accel_z,
                    gyro,
                    encoder,
                }
            }
            Err(e) => {
                self.counters.imu_errors = self.counters.imu_errors.saturating_add(1);
                self.last_imu_error = Some(e);
                RawSample {
                    accel_x: i16::MAX,
                    accel_z: i16::MAX,
                    gyro: i16::MAX,
                    encoder,
                }
            }
        }
    }

    fn send(&mut self, frame: &[u8], _what: Outgoing) {
        let end = self.tx_len + frame.len();
        if end > TX_CAPACITY {
            // The whole frame or nothing: the host sees a sequence gap, never half a frame.
            self.counters.tx_overflows = self.counters.tx_overflows.saturating_add(1);
            return;
        }
        self.tx[self.tx_len..end].copy_from_slice(frame);
        self.tx_len = end;
    }
}

impl<T: EncoderCounter> EncoderCounter for &T {
    fn count(&self) -> i32 {
        (**self).count()
    }
    fn errors(&self) -> u32 {
        (**self).errors()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoder::Quadrature;
    use crate::esc::EscConfig;
    use crate::esc::fake::FakePwm;
    use crate::mpu6050::Config;
    use crate::mpu6050::fake::FakeMpu;
    use embedded_hal::i2c::ErrorKind;
    extern crate std;
    use std::vec::Vec;
    use tworotor_firmware::wire::{
        self, FirmwareName, Frame, HostMsg, McuMsg, MotorState, SensorFrame, fault,
    };
    use tworotor_firmware::{DEFAULT_MAX_WATCHDOG_MS, Link, LinkConfig};

    struct Clock(u64);
    impl Monotonic for Clock {
        fn now_us(&mut self) -> u64 {
            self.0
        }
    }

    type Board = RigBoard<FakeMpu, FakePwm, Quadrature, Clock>;

    /// 1 µs PWM ticks (max 2499 of a 2.5 ms period), accel (x, y, z) = (120, -7, 16000),
    /// gyro (x, y, z) = (5, -300, 9).
    fn board() -> Board {
        let mut bus = FakeMpu::new(0x68);
        let burst = [
            0x00, 0x78, 0xff, 0xf9, 0x3e, 0x80, 0x00, 0x00, 0x00, 0x05, 0xfe, 0xd4, 0x00, 0x09,
        ];
        bus.regs[0x3b..0x49].copy_from_slice(&burst);
        let imu = Mpu6050::new(bus, Config::default());
        let esc = || Esc::new(FakePwm::new(2499), EscConfig::default(), 2500).expect("esc");
        let mut enc = Quadrature::new(false, false);
        for (a, b) in [(true, false), (true, true), (false, true)] {
            enc.update(a, b);
        }
        RigBoard::new(imu, [esc(), esc()], enc, Clock(1_000_000), Axes::default())
    }

    fn frames(b: &mut Board) -> Vec<Frame<McuMsg>> {
        let mut buf = [0u8; TX_CAPACITY];
        let n = b.drain_tx(&mut buf);
        buf[..n]
            .split(|&x| x == 0)
            .filter(|f| !f.is_empty())
            .map(|f| wire::decode::<McuMsg>(f).expect("own frame"))
            .collect()
    }

    fn sensor(f: &Frame<McuMsg>) -> SensorFrame {
        match f.msg {
            McuMsg::Sensor(s) => s,
            ref m => panic!("not a sensor frame: {m:?}"),
        }
    }

    fn host(l: &mut Link, b: &mut Board, seq: u16, m: HostMsg) {
        l.on_bytes(&wire::encode(seq, &m), b);
    }

    #[test]
    fn the_core_flies_the_drivers() {
        let mut b = board();
        let mut l = Link::new(LinkConfig {
            firmware: FirmwareName::truncated("tworotor-fw rp2040"),
            max_duty: u16::MAX,
            max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
        });
        l.power_up(&mut b);
        host(&mut l, &mut b, 0, HostMsg::Hello { version: 1 });
        let f = frames(&mut b);
        assert_eq!(f.len(), 2, "Hello and one Sensor frame");
        let s = sensor(&f[1]);
        // X along the bar, Z normal, gyro Y; the encoder moved 3 counts forward.
        assert_eq!(
            (s.accel_x, s.accel_z, s.gyro, s.encoder),
            (120, 16000, -300, 3)
        );
        assert_eq!(s.mcu_time_us, 1_000_000);
        host(&mut l, &mut b, 1, HostMsg::Arm);
        host(
            &mut l,
            &mut b,
            2,
            HostMsg::Pwm {
                right: 32768,
                left: 65535,
                watchdog_ms: 100,
            },
        );
        // 1500 µs and 2000 µs in 1 µs ticks.
        assert_eq!(
            (b.esc[0].channel().level, b.esc[1].channel().level),
            (1500, 2000)
        );
        let s = sensor(&frames(&mut b)[0]);
        assert_eq!(
            (s.state, s.motor_r, s.motor_l, s.faults),
            (MotorState::Armed, 32768, 65535, 0)
        );
        // The watchdog puts both back on the 1000 µs pulse.
        b.clock.0 += 100_000;
        l.poll(&mut b);
        assert_eq!(
            (b.esc[0].channel().level, b.esc[1].channel().level),
            (1000, 1000)
        );
        assert_eq!(b.duties(), [0, 0]);
    }

    #[test]
    fn a_failed_imu_read_is_a_range_fault_on_the_wire() {
        let mut b = board();
        let mut l = Link::new(LinkConfig {
            firmware: FirmwareName::truncated("t"),
            max_duty: u16::MAX,
            max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
        });
        host(&mut l, &mut b, 0, HostMsg::Hello { version: 1 });
        let _ = frames(&mut b);
        b.imu.bus_mut().fail = Some(ErrorKind::ArbitrationLoss);
        host(
            &mut l,
            &mut b,
            1,
            HostMsg::Pwm {
                right: 0,
                left: 0,
                watchdog_ms: 100,
            },
        );
        let s = sensor(&frames(&mut b)[0]);
        assert_eq!(s.faults, fault::ACCEL_RANGE | fault::GYRO_RANGE);
        assert_eq!(s.encoder, 3, "the encoder still reads");
        assert_eq!(b.counters().imu_errors, 1);
        assert!(b.imu_error().is_some());
        // The next read works again.
        host(
            &mut l,
            &mut b,
            2,
            HostMsg::Pwm {
                right: 0,
                left: 0,
                watchdog_ms: 100,
            },
        );
        assert_eq!(sensor(&frames(&mut b)[0]).faults, 0);
        assert_eq!(b.imu_error(), None);
        // It was initialized again before that read: WHO_AM_I and the four writes once more.
        assert_eq!(b.imu.bus_mut().writes.len(), 8);
    }

    #[test]
    fn an_imu_that_fails_init_is_a_range_fault_until_it_answers() {
        let mut bus = FakeMpu::new(0x68);
        bus.regs[0x75] = 0x00;
        let esc = || Esc::new(FakePwm::new(2499), EscConfig::default(), 2500).expect("esc");
        let mut b: Board = RigBoard::new(
            Mpu6050::new(bus, Config::default()),
            [esc(), esc()],
            Quadrature::new(false, false),
            Clock(0),
            Axes::default(),
        );
        assert_eq!(
            b.imu_error(),
            Some(mpu6050::Error::WrongWhoAmI {
                address: 0x68,
                got: 0
            })
        );
        let s = b.sample();
        assert_eq!(s.range_faults(), fault::ACCEL_RANGE | fault::GYRO_RANGE);
        assert!(
            b.imu.bus_mut().writes.is_empty(),
            "a foreign part is not written"
        );
        // The part answers now: the next sample configures it, then reads it.
        b.imu.bus_mut().regs[0x75] = 0x68;
        b.imu.bus_mut().regs[0x3b + 4] = 0x40;
        let s = b.sample();
        assert_eq!((s.accel_z, s.range_faults()), (16384, 0));
        assert_eq!(b.imu.bus_mut().regs[0x6b], 0x01, "awake");
        assert_eq!(b.counters().imu_errors, 1);
    }

    #[test]
    fn a_full_buffer_drops_whole_frames() {
        let mut b = board();
        for _ in 0..10 {
            b.send(&[1u8; 39], Outgoing::Sensor);
        }
        // 6 · 39 = 234 fit, the 7th would not.
        assert_eq!(b.counters().tx_overflows, 4);
        let mut out = [0u8; 100];
        assert_eq!(b.drain_tx(&mut out), 100);
        assert_eq!(b.drain_tx(&mut out), 100);
        assert_eq!(b.pending_tx(), 34);
        assert_eq!(b.drain_tx(&mut out), 34);
        assert_eq!(b.drain_tx(&mut out), 0);
        b.send(&[2u8; 39], Outgoing::Sensor);
        b.clear_tx();
        assert_eq!(b.drain_tx(&mut out), 0);
    }

    #[test]
    fn axes_map_and_negate_with_saturation() {
        let r = Reading {
            accel: [1, i16::MIN, 3],
            temp: 0,
            gyro: [4, 5, -6],
        };
        let a = Axes {
            bar: SignedAxis::minus(Axis::Y),
            normal: SignedAxis::plus(Axis::X),
            pivot: SignedAxis::minus(Axis::Z),
        };
        assert_eq!(a.map(&r), (i16::MAX, 1, 6));
        assert_eq!(Axes::default().map(&r), (1, 3, 5));
    }
}
