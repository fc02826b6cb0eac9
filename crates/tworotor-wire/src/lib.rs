//! The host–MCU wire protocol of the hardware rig (docs/hardware-protocol.md is the reference a
//! firmware author reads; this crate is the one implementation of it), `no_std` and without
//! alloc, so the host rig, the firmware emulator, the fuzz targets and the firmware share it.
//!
//! A frame is `COBS(seq:u16 LE ‖ postcard(message) ‖ CRC-32/ISO-HDLC(seq ‖ payload) LE)` followed
//! by one 0x00 delimiter. Each direction numbers its frames from 0 after a `Hello`, wrapping at
//! 65535. Nothing here does I/O: [`Deframer`] turns bytes into checked frames, [`encode`] turns
//! a message into bytes.
#![no_std]

use core::ops::Deref;
use serde::{Deserialize, Serialize};

/// The protocol version both sides announce in `Hello`; a mismatch refuses the link.
pub const PROTOCOL_VERSION: u16 = 1;
/// The largest encoded frame (before COBS) a receiver accepts, in bytes.
pub const MAX_FRAME: usize = 128;
/// The longest frame on the wire: COBS adds one byte per started 254, plus the delimiter.
pub const MAX_WIRE: usize = MAX_FRAME + MAX_FRAME / 254 + 2;
/// The longest firmware description in `McuMsg::Hello`.
pub const MAX_FIRMWARE_LEN: usize = 32;

/// Bits of [`SensorFrame::faults`].
pub mod fault {
    /// The MCU watchdog cut the motors (no valid PWM frame within its deadline); latched until
    /// the next `Arm`.
    pub const WATCHDOG: u16 = 1 << 0;
    /// The accelerometer reading is at the end of its range.
    pub const ACCEL_RANGE: u16 = 1 << 1;
    /// The gyro reading is at the end of its range.
    pub const GYRO_RANGE: u16 = 1 << 2;
    /// The MCU received a host frame with a bad CRC or framing since its last sensor frame.
    pub const RX_CORRUPT: u16 = 1 << 3;
    /// The MCU saw a gap in the host's sequence numbers since its last sensor frame.
    pub const RX_SEQ_GAP: u16 = 1 << 4;
    /// A PWM frame arrived while the motors were not armed (it was ignored).
    pub const NOT_ARMED: u16 = 1 << 5;
    /// A PWM frame asked for more than the firmware's configured maximum duty (it was clamped).
    pub const DUTY_CLAMPED: u16 = 1 << 6;
    /// Every defined bit.
    pub const ALL: u16 = 0x7f;
}

/// Host to MCU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HostMsg {
    /// Opens the link: the MCU resets its sequence numbers, disarms, and answers `McuMsg::Hello`.
    Hello { version: u16 },
    /// Arms the motors and clears a latched watchdog trip. The MCU then accepts PWM frames.
    Arm,
    /// Disarms: outputs to safe at once.
    Disarm,
    /// Motor duties (0 = safe/off, 65535 = full) held until the next frame or until
    /// `watchdog_ms` after this frame arrived, whichever comes first. Answered by one
    /// `McuMsg::Sensor` sampled after the duties were applied.
    Pwm {
        right: u16,
        left: u16,
        watchdog_ms: u16,
    },
}

/// A firmware description of at most [`MAX_FIRMWARE_LEN`] bytes of UTF-8, stored inline (on the
/// wire a postcard string: varint length, then the bytes).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct FirmwareName {
    len: u8,
    bytes: [u8; MAX_FIRMWARE_LEN],
}

impl FirmwareName {
    /// The name, or `None` if it is longer than [`MAX_FIRMWARE_LEN`] bytes.
    pub fn new(s: &str) -> Option<FirmwareName> {
        if s.len() > MAX_FIRMWARE_LEN {
            return None;
        }
        let mut bytes = [0; MAX_FIRMWARE_LEN];
        bytes[..s.len()].copy_from_slice(s.as_bytes());
        Some(FirmwareName {
            len: s.len() as u8,
            bytes,
        })
    }

    /// The name, cut at a character boundary to [`MAX_FIRMWARE_LEN`] bytes if longer.
    pub fn truncated(s: &str) -> FirmwareName {
        let mut end = s.len().min(MAX_FIRMWARE_LEN);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        FirmwareName::new(&s[..end]).unwrap_or(FirmwareName {
            len: 0,
            bytes: [0; MAX_FIRMWARE_LEN],
        })
    }

    pub fn as_str(&self) -> &str {
        // Only ever filled from a &str cut at a character boundary.
        core::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }
}

impl Deref for FirmwareName {
    type Target = str;
    fn deref(&self) -> &str {
        self.as_str()
    }
}

impl core::fmt::Debug for FirmwareName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(self.as_str(), f)
    }
}

impl core::fmt::Display for FirmwareName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for FirmwareName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for FirmwareName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = FirmwareName;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "a string of at most {MAX_FIRMWARE_LEN} bytes")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<FirmwareName, E> {
                FirmwareName::new(v).ok_or_else(|| E::invalid_length(v.len(), &self))
            }
        }
        d.deserialize_str(V)
    }
}

/// MCU to host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum McuMsg {
    /// The answer to `HostMsg::Hello`.
    Hello {
        version: u16,
        firmware: FirmwareName,
    },
    /// One sample of the sensors and the motor outputs.
    Sensor(SensorFrame),
}

/// The MCU's motor state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MotorState {
    Disarmed,
    Armed,
    /// The watchdog cut the motors; an `Arm` is needed to drive them again.
    WatchdogTripped,
}

/// A sensor sample, raw as the MCU reads it (calibration is the host's business).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorFrame {
    /// The sequence number of the host frame this answers (the PWM frame), so the host can
    /// match replies and measure the round trip.
    pub ack: u16,
    /// MCU clock, microseconds since reset (wraps after about 71.6 minutes).
    pub mcu_time_us: u32,
    /// Accelerometer, axis along the bar (raw counts).
    pub accel_x: i16,
    /// Accelerometer, axis normal to the bar (raw counts).
    pub accel_z: i16,
    /// Rate gyro (raw ADC counts).
    pub gyro: i16,
    /// Encoder position (counts, signed, since reset).
    pub encoder: i32,
    /// Duties the MCU is outputting now.
    pub motor_r: u16,
    pub motor_l: u16,
    pub state: MotorState,
    /// [`fault`] bits.
    pub faults: u16,
}

/// A checked frame: its sequence number and message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame<M> {
    pub seq: u16,
    pub msg: M,
}

/// Why a payload is not a valid message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    #[error("{0}")]
    Postcard(postcard::Error),
    #[error("{0} trailing bytes after the message")]
    Trailing(usize),
    #[error("PWM frame with a zero watchdog")]
    ZeroWatchdog,
    #[error("undefined fault bits {0:#06x}")]
    FaultBits(u16),
}

/// Why a received frame was refused. Every refusal is a link fault for the host.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("frame longer than {MAX_FRAME} bytes")]
    TooLong,
    #[error("bad COBS framing")]
    Cobs,
    #[error("frame of {0} bytes is too short for a sequence number and a CRC")]
    TooShort(usize),
    #[error("CRC mismatch (frame says {sent:#010x}, bytes give {computed:#010x})")]
    Crc { sent: u32, computed: u32 },
    #[error("the payload is not a valid message: {0}")]
    Payload(PayloadError),
}

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// One encoded frame, delimiter included, in a fixed buffer; derefs to its bytes.
#[derive(Clone, Copy)]
pub struct Encoded {
    len: usize,
    buf: [u8; MAX_WIRE],
}

impl Deref for Encoded {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

impl core::ops::DerefMut for Encoded {
    fn deref_mut(&mut self) -> &mut [u8] {
        &mut self.buf[..self.len]
    }
}

impl core::fmt::Debug for Encoded {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:02x?}", &**self)
    }
}

impl<'a> IntoIterator for &'a Encoded {
    type Item = &'a u8;
    type IntoIter = core::slice::Iter<'a, u8>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl IntoIterator for Encoded {
    type Item = u8;
    type IntoIter = core::iter::Take<core::array::IntoIter<u8, MAX_WIRE>>;
    fn into_iter(self) -> Self::IntoIter {
        self.buf.into_iter().take(self.len)
    }
}

/// Encodes one message as a complete frame, delimiter included. Every message of this protocol
/// fits in [`MAX_FRAME`]; a (hypothetical) larger one would come out as an empty frame.
pub fn encode<M: Serialize>(seq: u16, msg: &M) -> Encoded {
    let mut raw = [0u8; MAX_FRAME];
    let mut out = Encoded {
        len: 0,
        buf: [0; MAX_WIRE],
    };
    raw[..2].copy_from_slice(&seq.to_le_bytes());
    let Ok(payload) = postcard::to_slice(msg, &mut raw[2..MAX_FRAME - 4]) else {
        return out;
    };
    let n = 2 + payload.len();
    let crc = CRC.checksum(&raw[..n]);
    raw[n..n + 4].copy_from_slice(&crc.to_le_bytes());
    let len = cobs::encode(&raw[..n + 4], &mut out.buf);
    out.buf[len] = 0;
    out.len = len + 1;
    out
}

/// Checks and decodes the bytes between two delimiters (COBS-encoded, delimiter excluded).
pub fn decode<M: for<'de> Deserialize<'de> + Validate>(
    encoded: &[u8],
) -> Result<Frame<M>, FrameError> {
    if encoded.len() > MAX_WIRE {
        return Err(FrameError::TooLong);
    }
    let mut raw = [0u8; MAX_WIRE];
    let n = cobs::decode(encoded, &mut raw)
        .map_err(|_| FrameError::Cobs)?
        .frame_size();
    let raw = &raw[..n];
    if raw.len() > MAX_FRAME {
        return Err(FrameError::TooLong);
    }
    if raw.len() < 2 + 1 + 4 {
        return Err(FrameError::TooShort(raw.len()));
    }
    let (body, tail) = raw.split_at(raw.len() - 4);
    let sent = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let computed = CRC.checksum(body);
    if sent != computed {
        return Err(FrameError::Crc { sent, computed });
    }
    let seq = u16::from_le_bytes([body[0], body[1]]);
    let (msg, rest) = postcard::take_from_bytes::<M>(&body[2..])
        .map_err(|e| FrameError::Payload(PayloadError::Postcard(e)))?;
    if !rest.is_empty() {
        return Err(FrameError::Payload(PayloadError::Trailing(rest.len())));
    }
    msg.validate().map_err(FrameError::Payload)?;
    Ok(Frame { seq, msg })
}

/// Field checks beyond what the encoding guarantees.
pub trait Validate {
    fn validate(&self) -> Result<(), PayloadError>;
}

impl Validate for HostMsg {
    fn validate(&self) -> Result<(), PayloadError> {
        match self {
            HostMsg::Pwm { watchdog_ms: 0, .. } => Err(PayloadError::ZeroWatchdog),
            _ => Ok(()),
        }
    }
}

impl Validate for McuMsg {
    fn validate(&self) -> Result<(), PayloadError> {
        match self {
            McuMsg::Sensor(s) if s.faults & !fault::ALL != 0 => {
                Err(PayloadError::FaultBits(s.faults & !fault::ALL))
            }
            _ => Ok(()),
        }
    }
}

/// How many encoded bytes the [`Deframer`] holds before it gives up on a frame.
pub const DEFRAMER_CAPACITY: usize = 2 * MAX_FRAME;

/// Splits a byte stream into frames. After an oversize frame it discards bytes up to the next
/// delimiter, so one bad frame costs only itself.
#[derive(Debug)]
pub struct Deframer {
    buf: [u8; DEFRAMER_CAPACITY],
    len: usize,
    overflow: bool,
}

impl Default for Deframer {
    fn default() -> Self {
        Deframer {
            buf: [0; DEFRAMER_CAPACITY],
            len: 0,
            overflow: false,
        }
    }
}

impl Deframer {
    pub fn new() -> Self {
        Deframer::default()
    }

    /// Feeds bytes; calls `out` once per complete frame (checked) in order. Empty frames (two
    /// delimiters in a row, which a sender may use to flush a receiver) are skipped.
    pub fn push<M: for<'de> Deserialize<'de> + Validate>(
        &mut self,
        bytes: &[u8],
        mut out: impl FnMut(Result<Frame<M>, FrameError>),
    ) {
        for &b in bytes {
            if b == 0 {
                if self.overflow {
                    out(Err(FrameError::TooLong));
                } else if self.len > 0 {
                    out(decode(&self.buf[..self.len]));
                }
                self.len = 0;
                self.overflow = false;
            } else if !self.overflow {
                if self.len >= DEFRAMER_CAPACITY {
                    self.overflow = true;
                    self.len = 0;
                } else {
                    self.buf[self.len] = b;
                    self.len += 1;
                }
            }
        }
    }
}

/// The PWM duty on the wire for `pwm` in the host's range `[lo, hi]` (clamped).
pub fn duty(pwm: f64, lo: f64, hi: f64) -> u16 {
    if !pwm.is_finite() || hi <= lo {
        return 0;
    }
    // round() is std-only: add one half and truncate (the value is non-negative).
    (((pwm - lo) / (hi - lo)).clamp(0.0, 1.0) * 65535.0 + 0.5) as u16
}

/// The host's PWM for a wire duty.
pub fn pwm_of_duty(d: u16, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * f64::from(d) / 65535.0
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    fn sensor() -> SensorFrame {
        SensorFrame {
            ack: 7,
            mcu_time_us: 123_456,
            accel_x: -12,
            accel_z: 1000,
            gyro: 2048,
            encoder: -300,
            motor_r: 40000,
            motor_l: 0,
            state: MotorState::Armed,
            faults: fault::NOT_ARMED,
        }
    }

    #[test]
    fn round_trip_every_message() {
        let host = [
            HostMsg::Hello { version: 1 },
            HostMsg::Arm,
            HostMsg::Disarm,
            HostMsg::Pwm {
                right: 65535,
                left: 1,
                watchdog_ms: 100,
            },
        ];
        for (i, m) in host.iter().enumerate() {
            let f = encode(i as u16 * 1000, m);
            assert_eq!(*f.last().expect("byte"), 0);
            assert!(!f[..f.len() - 1].contains(&0), "COBS leaves no zero inside");
            let d: Frame<HostMsg> = decode(&f[..f.len() - 1]).expect("decode");
            assert_eq!(d.seq, i as u16 * 1000);
            assert_eq!(&d.msg, m);
        }
        let m = McuMsg::Sensor(sensor());
        let f = encode(65535, &m);
        let d: Frame<McuMsg> = decode(&f[..f.len() - 1]).expect("decode");
        assert_eq!(d, Frame { seq: 65535, msg: m });
    }

    #[test]
    fn crc_is_the_standard_crc32() {
        // The check value of CRC-32/ISO-HDLC (the zlib/Ethernet CRC) is 0xCBF43926.
        assert_eq!(CRC.checksum(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn every_single_bit_flip_is_refused() {
        let f = encode(3, &McuMsg::Sensor(sensor()));
        let body = &f[..f.len() - 1];
        for i in 0..body.len() {
            for bit in 0..8 {
                let mut g = body.to_vec();
                g[i] ^= 1 << bit;
                if g[i] == 0 {
                    continue; // a new delimiter: the deframer splits there (tested below)
                }
                assert!(
                    decode::<McuMsg>(&g).is_err(),
                    "flip of bit {bit} in byte {i} accepted"
                );
            }
        }
    }

    #[test]
    fn deframer_resynchronizes_after_garbage_and_oversize() {
        let mut d = Deframer::new();
        let mut got = Vec::new();
        let mut bytes = vec![1u8, 2, 3, 0];
        bytes.extend(std::iter::repeat_n(5u8, 3 * MAX_FRAME));
        bytes.push(0);
        bytes.extend(encode(9, &HostMsg::Arm));
        bytes.extend([0, 0]);
        // Fed in awkward pieces.
        for chunk in bytes.chunks(7) {
            d.push::<HostMsg>(chunk, |r| got.push(r));
        }
        assert_eq!(got.len(), 3, "{got:?}");
        assert!(got[0].is_err());
        assert_eq!(got[1], Err(FrameError::TooLong));
        assert_eq!(
            got[2],
            Ok(Frame {
                seq: 9,
                msg: HostMsg::Arm
            })
        );
    }

    #[test]
    fn validation_refuses_zero_watchdog_and_unknown_fault_bits() {
        let f = encode(
            0,
            &HostMsg::Pwm {
                right: 0,
                left: 0,
                watchdog_ms: 0,
            },
        );
        assert!(matches!(
            decode::<HostMsg>(&f[..f.len() - 1]),
            Err(FrameError::Payload(_))
        ));
        let mut s = sensor();
        s.faults = 0x8000;
        let f = encode(0, &McuMsg::Sensor(s));
        assert!(matches!(
            decode::<McuMsg>(&f[..f.len() - 1]),
            Err(FrameError::Payload(_))
        ));
    }

    #[test]
    fn duty_maps_the_range_and_clamps() {
        assert_eq!(duty(0.0, 0.0, 100.0), 0);
        assert_eq!(duty(100.0, 0.0, 100.0), 65535);
        assert_eq!(duty(150.0, 0.0, 100.0), 65535);
        assert_eq!(duty(f64::NAN, 0.0, 100.0), 0);
        let d = duty(37.3, 0.0, 100.0);
        assert!((pwm_of_duty(d, 0.0, 100.0) - 37.3).abs() <= 100.0 / 65535.0 / 2.0 + 1e-12);
    }

    #[test]
    fn the_documented_frames_byte_for_byte() {
        // docs/hardware-protocol.md §3, computed there with zlib.crc32 and a hand COBS encoder.
        let pwm = HostMsg::Pwm {
            right: 32768,
            left: 0,
            watchdog_ms: 100,
        };
        let cases: [(u16, HostMsg, &[u8]); 4] = [
            (
                5,
                pwm,
                &[
                    0x02, 0x05, 0x05, 0x03, 0x80, 0x80, 0x02, 0x06, 0x64, 0x25, 0xD4, 0xB2, 0xBE,
                    0x00,
                ],
            ),
            (
                0,
                HostMsg::Hello { version: 1 },
                &[0x01, 0x01, 0x01, 0x06, 0x01, 0x8A, 0xEF, 0x43, 0x56, 0x00],
            ),
            (
                1,
                HostMsg::Arm,
                &[0x02, 0x01, 0x06, 0x01, 0xB3, 0x83, 0x84, 0x89, 0x00],
            ),
            (
                2,
                HostMsg::Disarm,
                &[0x02, 0x02, 0x06, 0x02, 0x50, 0x6C, 0xCB, 0x12, 0x00],
            ),
        ];
        for (seq, msg, bytes) in cases {
            assert_eq!(&*encode(seq, &msg), bytes, "{msg:?}");
            let d: Frame<HostMsg> = decode(&bytes[..bytes.len() - 1]).expect("decode");
            assert_eq!(d, Frame { seq, msg });
        }
    }

    #[test]
    fn firmware_names_longer_than_the_limit_are_refused() {
        assert!(FirmwareName::new(&"x".repeat(MAX_FIRMWARE_LEN)).is_some());
        assert!(FirmwareName::new(&"x".repeat(MAX_FIRMWARE_LEN + 1)).is_none());
        assert_eq!(FirmwareName::truncated("ééééééééééééééééé").len(), 32);
        // A Hello whose string is 33 bytes, built by hand: discriminant 0, version 1, length 33.
        let mut raw = vec![0u8, 0, 0, 1, 33];
        raw.extend(std::iter::repeat_n(b'a', 33));
        let crc = CRC.checksum(&raw);
        raw.extend(crc.to_le_bytes());
        let mut wire = [0u8; MAX_WIRE];
        let n = cobs::encode(&raw, &mut wire);
        assert!(matches!(
            decode::<McuMsg>(&wire[..n]),
            Err(FrameError::Payload(PayloadError::Postcard(_)))
        ));
        let ok = McuMsg::Hello {
            version: 1,
            firmware: FirmwareName::new("tworotor-fw 1").expect("short"),
        };
        let f = encode(0, &ok);
        assert_eq!(
            decode::<McuMsg>(&f[..f.len() - 1]),
            Ok(Frame { seq: 0, msg: ok })
        );
    }
}
