//! Property tests of the serial frame decoder: it never panics on arbitrary bytes, and it never
//! accepts a corrupted frame as anything but the original.

use proptest::prelude::*;
use tworotor_wire::{Deframer, Frame, FrameError, HostMsg, McuMsg, MotorState, SensorFrame, fault};

fn sensor() -> impl Strategy<Value = McuMsg> {
    (
        any::<u16>(),
        any::<u32>(),
        any::<i16>(),
        any::<i16>(),
        any::<i16>(),
        any::<i32>(),
        any::<u16>(),
        any::<u16>(),
        0u8..3,
        0u16..=fault::ALL,
    )
        .prop_map(|(ack, t, x, z, g, e, r, l, st, f)| {
            McuMsg::Sensor(SensorFrame {
                ack,
                mcu_time_us: t,
                accel_x: x,
                accel_z: z,
                gyro: g,
                encoder: e,
                motor_r: r,
                motor_l: l,
                state: [
                    MotorState::Disarmed,
                    MotorState::Armed,
                    MotorState::WatchdogTripped,
                ][st as usize],
                faults: f,
            })
        })
}

#[derive(Debug, Clone)]
enum Corruption {
    Flip(usize, u8),
    Insert(usize, u8),
    Delete(usize),
}

fn corruption() -> impl Strategy<Value = Vec<Corruption>> {
    prop::collection::vec(
        prop_oneof![
            (any::<usize>(), 1u8..=255).prop_map(|(i, m)| Corruption::Flip(i, m)),
            (any::<usize>(), 1u8..=255).prop_map(|(i, b)| Corruption::Insert(i, b)),
            any::<usize>().prop_map(Corruption::Delete),
        ],
        1..4,
    )
}

/// Applies the corruptions to the frame body (delimiter excluded), never writing a zero byte
/// (that would be a delimiter, which splits frames rather than corrupting one).
fn corrupt(body: &[u8], cs: &[Corruption]) -> Vec<u8> {
    let mut v = body.to_vec();
    for c in cs {
        if v.is_empty() {
            break;
        }
        match *c {
            Corruption::Flip(i, m) => {
                let i = i % v.len();
                let b = v[i] ^ m;
                v[i] = if b == 0 { v[i] ^ 0xff } else { b };
                if v[i] == 0 {
                    v[i] = 1;
                }
            }
            Corruption::Insert(i, b) => {
                let i = i % (v.len() + 1);
                v.insert(i, b);
            }
            Corruption::Delete(i) => {
                let i = i % v.len();
                v.remove(i);
            }
        }
    }
    v
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut d = Deframer::new();
        let mut n = 0;
        d.push::<McuMsg>(&bytes, |_| n += 1);
        let mut d = Deframer::new();
        d.push::<HostMsg>(&bytes, |_| n += 1);
        let _ = tworotor_wire::decode::<McuMsg>(&bytes);
        let _ = tworotor_wire::decode::<HostMsg>(&bytes);
        // At most one result per delimiter.
        prop_assert!(n <= 2 * bytes.iter().filter(|&&b| b == 0).count());
    }

    #[test]
    fn a_corrupted_sensor_frame_is_refused(seq in any::<u16>(), m in sensor(), cs in corruption()) {
        let f = tworotor_wire::encode(seq, &m);
        let body = &f[..f.len() - 1];
        let bad = corrupt(body, &cs);
        if bad != body {
            match tworotor_wire::decode::<McuMsg>(&bad) {
                Err(_) => {}
                Ok(got) => prop_assert_eq!(got, Frame { seq, msg: m }, "a corrupted frame was accepted"),
            }
        }
    }

    #[test]
    fn a_corrupted_host_frame_is_refused(
        seq in any::<u16>(),
        r in any::<u16>(),
        l in any::<u16>(),
        w in 1u16..,
        cs in corruption(),
    ) {
        let m = HostMsg::Pwm { right: r, left: l, watchdog_ms: w };
        let f = tworotor_wire::encode(seq, &m);
        let body = &f[..f.len() - 1];
        let bad = corrupt(body, &cs);
        if bad != body {
            match tworotor_wire::decode::<HostMsg>(&bad) {
                Err(_) => {}
                Ok(got) => prop_assert_eq!(got, Frame { seq, msg: m }, "a corrupted frame was accepted"),
            }
        }
    }

    #[test]
    fn frames_survive_any_chunking(
        msgs in prop::collection::vec(sensor(), 1..8),
        cut in 1usize..40,
    ) {
        let mut stream = Vec::new();
        for (i, m) in msgs.iter().enumerate() {
            stream.extend(tworotor_wire::encode(i as u16, m));
        }
        let mut d = Deframer::new();
        let mut got: Vec<Result<Frame<McuMsg>, FrameError>> = Vec::new();
        for c in stream.chunks(cut) {
            d.push::<McuMsg>(c, |r| got.push(r));
        }
        prop_assert_eq!(got.len(), msgs.len());
        for (i, (g, m)) in got.into_iter().zip(msgs).enumerate() {
            prop_assert_eq!(g, Ok(Frame { seq: i as u16, msg: m }));
        }
    }
}
