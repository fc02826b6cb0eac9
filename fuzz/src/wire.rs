//! Fuzz target `wire_decoder`: the host–MCU wire protocol (crate `tworotor-wire`).
//!
//! Each input is used twice:
//! 1. as raw bytes from the serial line: fed to a [`Deframer`] for either direction's messages
//!    (whole and in two pieces, which must give the same frames) and to [`wire::decode`]. None
//!    of it may panic.
//! 2. as a recipe: a message and sequence number built from the input are encoded with
//!    [`wire::encode`], which must decode to exactly that frame; then a few corruptions chosen
//!    by the input (bit flips, inserted and deleted bytes, never a delimiter) are applied, and
//!    the corrupted frame must be refused or decode to the original message and sequence
//!    number: a corrupted frame is never accepted as a different one. (Only a CRC-32 collision
//!    could break this, with odds of 2^-32 for a random corruption.)

use crate::bytes::Bytes;
use tworotor_wire::{
    self as wire, Deframer, Frame, FrameError, HostMsg, MAX_FRAME, McuMsg, MotorState, SensorFrame,
    Validate, fault,
};

/// Most corruptions applied to one frame.
const MAX_CORRUPTIONS: usize = 8;

pub fn run(data: &[u8]) {
    raw_bytes::<McuMsg>(data);
    raw_bytes::<HostMsg>(data);
    let mut b = Bytes::new(data);
    match b.below(2) {
        0 => recipe(&mut b, host_msg),
        _ => recipe(&mut b, mcu_msg),
    }
}

/// Every result a deframer gives for `bytes`, fed in one piece and in two.
fn raw_bytes<M>(bytes: &[u8])
where
    M: for<'de> serde::Deserialize<'de> + Validate + PartialEq + std::fmt::Debug,
{
    let mut whole = Vec::new();
    Deframer::new().push::<M>(bytes, |r| whole.push(r));
    let cut = bytes
        .first()
        .map_or(0, |&c| usize::from(c) % (bytes.len() + 1));
    let mut split = Vec::new();
    let mut d = Deframer::new();
    d.push::<M>(&bytes[..cut], |r| split.push(r));
    d.push::<M>(&bytes[cut..], |r| split.push(r));
    assert_eq!(whole, split, "the frames depend on how the bytes were cut");
    let delimiters = bytes.iter().filter(|&&c| c == 0).count();
    assert!(whole.len() <= delimiters, "more frames than delimiters");
    let _ = wire::decode::<M>(bytes);
}

fn host_msg(b: &mut Bytes) -> HostMsg {
    match b.below(4) {
        0 => HostMsg::Hello { version: b.u16() },
        1 => HostMsg::Arm,
        2 => HostMsg::Disarm,
        _ => HostMsg::Pwm {
            right: b.u16(),
            left: b.u16(),
            watchdog_ms: b.u16(),
        },
    }
}

fn mcu_msg(b: &mut Bytes) -> McuMsg {
    match b.below(2) {
        0 => {
            let version = b.u16();
            // Up to the longest allowed description (a longer one cannot be built: the unit
            // test `firmware_names_longer_than_the_limit_are_refused` sends one by hand).
            let n = b.below(wire::MAX_FIRMWARE_LEN + 1);
            let firmware = wire::FirmwareName::truncated(&String::from_utf8_lossy(b.take(n)));
            McuMsg::Hello { version, firmware }
        }
        _ => {
            let mut s = SensorFrame {
                ack: b.u16(),
                mcu_time_us: b.u32(),
                accel_x: b.u16() as i16,
                accel_z: b.u16() as i16,
                gyro: b.u16() as i16,
                encoder: b.u32() as i32,
                motor_r: b.u16(),
                motor_l: b.u16(),
                state: b.pick(&[
                    MotorState::Disarmed,
                    MotorState::Armed,
                    MotorState::WatchdogTripped,
                ]),
                faults: b.u16(),
            };
            // Mostly defined fault bits only, which the receiver accepts.
            if b.below(4) != 0 {
                s.faults &= fault::ALL;
            }
            McuMsg::Sensor(s)
        }
    }
}

/// Encodes a message built from the input, checks the round trip, corrupts it and checks that
/// the corrupted frame is refused or still the original.
fn recipe<M>(b: &mut Bytes, make: fn(&mut Bytes) -> M)
where
    M: serde::Serialize
        + for<'de> serde::Deserialize<'de>
        + Validate
        + PartialEq
        + Clone
        + std::fmt::Debug,
{
    let seq = b.u16();
    let msg = make(b);
    let original = Frame {
        seq,
        msg: msg.clone(),
    };
    let frame = wire::encode(seq, &msg);
    let (delim, body) = frame.split_last().expect("a frame ends with its delimiter");
    assert_eq!(*delim, 0, "a frame ends with a 0x00 delimiter");
    assert!(!body.contains(&0), "COBS leaves no 0x00 inside a frame");
    let decoded = wire::decode::<M>(body);
    match (&decoded, msg.validate()) {
        (Ok(f), Ok(())) => assert_eq!(*f, original, "round trip"),
        (Err(FrameError::Payload(_)), Err(_)) => {}
        // (COBS only lengthens a frame, so a frame too long before it is longer after it.)
        (Err(FrameError::TooLong), _) if body.len() > MAX_FRAME => {}
        (r, v) => panic!("{original:?} encoded as {body:02x?} decodes as {r:?} (validation {v:?})"),
    }

    let mut bad = body.to_vec();
    let mut log = Vec::new();
    for _ in 0..b.below(MAX_CORRUPTIONS + 1) {
        let at = b.u16() as usize;
        match b.below(3) {
            0 if !bad.is_empty() => {
                let i = at % bad.len();
                let flipped = bad[i] ^ (1 << b.below(8));
                // A new delimiter would split the frame in two; that is the deframer's case.
                if flipped != 0 {
                    bad[i] = flipped;
                    log.push(format!("flip byte {i} to {flipped:#04x}"));
                }
            }
            1 => {
                let i = at % (bad.len() + 1);
                let v = b.u8().max(1);
                bad.insert(i, v);
                log.push(format!("insert {v:#04x} at {i}"));
            }
            _ if !bad.is_empty() => {
                let i = at % bad.len();
                bad.remove(i);
                log.push(format!("delete byte {i}"));
            }
            _ => {}
        }
    }
    let accepted_as_other = |r: &Result<Frame<M>, FrameError>| match r {
        Ok(f) => *f != original,
        Err(_) => false,
    };
    let r = wire::decode::<M>(&bad);
    assert!(
        !accepted_as_other(&r),
        "corrupted frame accepted as a different message:\n  original {original:?}\n  \
         corruptions {log:?}\n  decoded {r:?}"
    );
    if bad == body {
        assert_eq!(r, decoded, "the same bytes decode the same way");
    }

    // The same corrupted frame on a line, after whatever the rest of the input holds, ended by
    // a delimiter: exactly one frame comes out of it, with the same verdict.
    let mut d = Deframer::new();
    let mut noise = b.rest().to_vec();
    noise.push(0);
    d.push::<M>(&noise, |_| {});
    let mut out = Vec::new();
    bad.push(0);
    d.push::<M>(&bad, |r| out.push(r));
    if bad.len() > 1 {
        assert_eq!(out.len(), 1, "one frame between two delimiters: {out:?}");
        assert!(
            !accepted_as_other(&out[0]),
            "deframer accepted {:?}",
            out[0]
        );
    } else {
        assert!(out.is_empty(), "an empty frame is skipped");
    }
}

/// Inputs that build well-formed frames of every message, for the corpus and the stable run.
pub fn seeds() -> Vec<Vec<u8>> {
    let mut v = Vec::new();
    // Recipes: direction, seq, message choice and fields, corruptions.
    for (dir, kind) in [(0u8, 0u8), (0, 1), (0, 2), (0, 3), (1, 0), (1, 1)] {
        let mut s = vec![dir, 7, 1, kind];
        s.extend_from_slice(&[
            1, 0, 2, 0, 100, 0, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
        ]);
        v.push(s.clone());
        // The same with two corruptions.
        s.extend_from_slice(&[2, 3, 0, 0, 5, 9, 0, 2]);
        v.push(s);
    }
    // Raw streams: frames of both directions back to back, with garbage between them.
    let mut line = vec![0x11, 0x22, 0];
    line.extend(wire::encode(3, &HostMsg::Arm));
    line.extend(wire::encode(
        4,
        &HostMsg::Pwm {
            right: 30000,
            left: 31000,
            watchdog_ms: 100,
        },
    ));
    line.extend(wire::encode(
        0,
        &McuMsg::Hello {
            version: wire::PROTOCOL_VERSION,
            firmware: wire::FirmwareName::truncated("tworotor-fw 1.0"),
        },
    ));
    line.extend(wire::encode(
        9,
        &McuMsg::Sensor(SensorFrame {
            ack: 4,
            mcu_time_us: 123_456,
            accel_x: -12,
            accel_z: 1000,
            gyro: 2048,
            encoder: -300,
            motor_r: 30000,
            motor_l: 31000,
            state: MotorState::Armed,
            faults: fault::RX_SEQ_GAP,
        }),
    ));
    v.push(line);
    v
}
