//! What the link state machine needs from a board: a monotonic clock, the two motor outputs, the
//! sensors as raw counts, the transmitter and an event log. A board implements [`Hardware`] once
//! over its peripherals (embedded-hal drivers on the RP2040, the simulated plant under QEMU and in
//! the host's emulator).

use tworotor_wire::{FrameError, fault};

/// One raw sensor sample, in the counts the protocol carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawSample {
    pub accel_x: i16,
    pub accel_z: i16,
    pub gyro: i16,
    pub encoder: i32,
}

impl RawSample {
    /// The range fault bits of this sample: a reading at the end of an i16 sensor's range
    /// (|v| >= 32767, where the MPU-6050 and the emulator saturate) sets its bit.
    pub fn range_faults(&self) -> u16 {
        let at_end = |v: i16| v.unsigned_abs() >= 32767;
        let mut f = 0;
        if at_end(self.accel_x) || at_end(self.accel_z) {
            f |= fault::ACCEL_RANGE;
        }
        if at_end(self.gyro) {
            f |= fault::GYRO_RANGE;
        }
        f
    }
}

/// What a frame to the host is, so a transport (the emulator's fault injection) can tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outgoing {
    Hello,
    Sensor,
}

/// Something the link did, for a board's log (the emulator's events, the QEMU console).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkEvent {
    /// A Hello opened a session; the host's protocol version.
    Hello(u16),
    Armed,
    /// The motors were disarmed by the host (not sent when already disarmed).
    Disarmed,
    /// The watchdog cut the motors: microseconds since the last valid Pwm (or the Arm), and the
    /// deadline it had (µs).
    WatchdogTripped {
        since_us: u64,
        deadline_us: u64,
    },
    /// A host frame was refused (not applied, not answered).
    Refused(FrameError),
    /// A valid host frame out of sequence: expected, got.
    SeqGap(u16, u16),
    /// A Pwm duty above the configured maximum was clamped.
    Clamped,
}

/// A board, as the link state machine sees it.
pub trait Hardware {
    /// Microseconds since reset, monotonic (it must not wrap within the firmware's life).
    fn now_us(&mut self) -> u64;
    /// Sets both motor outputs (0 = off, 65535 = full).
    fn set_motors(&mut self, right: u16, left: u16);
    /// Reads the sensors.
    fn sample(&mut self) -> RawSample;
    /// Sends one encoded frame (delimiter included) to the host.
    fn send(&mut self, frame: &[u8], what: Outgoing);
    /// One control period passed with these outputs (a valid Pwm was applied): a simulated plant
    /// advances here; real hardware ignores it.
    fn period(&mut self, _right: u16, _left: u16) {}
    /// Logs an event.
    fn event(&mut self, _e: LinkEvent) {}
}
