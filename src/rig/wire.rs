//! The host–MCU wire protocol of the hardware rig (docs/hardware-protocol.md is the reference a
//! firmware author reads; this module is the one implementation of it).
//!
//! A frame is `COBS(seq:u16 LE ‖ postcard(message) ‖ CRC-32/ISO-HDLC(seq ‖ payload) LE)` followed
//! by one 0x00 delimiter. Each direction numbers its frames from 0 after a `Hello`, wrapping at
//! 65535. Nothing here does I/O: [`Deframer`] turns bytes into checked frames, [`encode`] turns
//! a message into bytes, so the serial rig, the firmware emulator and the fuzz targets share it.

use serde::{Deserialize, Serialize};

/// The protocol version both sides announce in `Hello`; a mismatch refuses the link.
pub const PROTOCOL_VERSION: u16 = 1;
/// The largest encoded frame (before COBS) a receiver accepts, in bytes.
pub const MAX_FRAME: usize = 128;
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
    /// Every defined bit.
    pub const ALL: u16 = 0x3f;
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

/// MCU to host.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum McuMsg {
    /// The answer to `HostMsg::Hello`.
    Hello { version: u16, firmware: String },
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
    Payload(String),
}

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Encodes one message as a complete frame, delimiter included.
pub fn encode<M: Serialize>(seq: u16, msg: &M) -> Vec<u8> {
    let mut raw = Vec::with_capacity(32);
    raw.extend_from_slice(&seq.to_le_bytes());
    // Serializing these plain enums into a Vec cannot fail.
    let payload = postcard::to_stdvec(msg).unwrap_or_default();
    raw.extend_from_slice(&payload);
    let crc = CRC.checksum(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut out = cobs::encode_vec(&raw);
    out.push(0);
    out
}

/// Checks and decodes the bytes between two delimiters (COBS-encoded, delimiter excluded).
pub fn decode<M: for<'de> Deserialize<'de> + Validate>(
    encoded: &[u8],
) -> Result<Frame<M>, FrameError> {
    if encoded.len() > MAX_FRAME + MAX_FRAME / 254 + 2 {
        return Err(FrameError::TooLong);
    }
    let raw = cobs::decode_vec(encoded).map_err(|_| FrameError::Cobs)?;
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
        .map_err(|e| FrameError::Payload(e.to_string()))?;
    if !rest.is_empty() {
        return Err(FrameError::Payload(format!(
            "{} trailing bytes after the message",
            rest.len()
        )));
    }
    msg.validate().map_err(FrameError::Payload)?;
    Ok(Frame { seq, msg })
}

/// Field checks beyond what the encoding guarantees.
pub trait Validate {
    fn validate(&self) -> Result<(), String>;
}

impl Validate for HostMsg {
    fn validate(&self) -> Result<(), String> {
        match self {
            HostMsg::Pwm { watchdog_ms: 0, .. } => Err("PWM frame with a zero watchdog".into()),
            _ => Ok(()),
        }
    }
}

impl Validate for McuMsg {
    fn validate(&self) -> Result<(), String> {
        match self {
            McuMsg::Hello { firmware, .. } if firmware.len() > MAX_FIRMWARE_LEN => Err(format!(
                "firmware description of {} bytes (at most {MAX_FIRMWARE_LEN})",
                firmware.len()
            )),
            McuMsg::Sensor(s) if s.faults & !fault::ALL != 0 => Err(format!(
                "undefined fault bits {:#06x}",
                s.faults & !fault::ALL
            )),
            _ => Ok(()),
        }
    }
}

/// Splits a byte stream into frames. After an oversize frame it discards bytes up to the next
/// delimiter, so one bad frame costs only itself.
#[derive(Debug, Default)]
pub struct Deframer {
    buf: Vec<u8>,
    overflow: bool,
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
                } else if !self.buf.is_empty() {
                    out(decode(&self.buf));
                }
                self.buf.clear();
                self.overflow = false;
            } else if !self.overflow {
                if self.buf.len() >= 2 * MAX_FRAME {
                    self.overflow = true;
                    self.buf.clear();
                } else {
                    self.buf.push(b);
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
    (((pwm - lo) / (hi - lo)).clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// The host's PWM for a wire duty.
pub fn pwm_of_duty(d: u16, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * f64::from(d) / 65535.0
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
