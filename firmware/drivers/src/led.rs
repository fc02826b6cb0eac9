//! The status LED: one blink pattern per link state, as a pure function of the state and the
//! time, so a board only writes the level it returns.
//!
//! | state | pattern (period 1 s) |
//! |---|---|
//! | no session (waiting for the host's Hello) | 50 ms flash each second |
//! | session, disarmed | on 500 ms, off 500 ms |
//! | armed | on |
//! | watchdog trip latched (until the next Arm or Hello, through a Disarm too) | 100 ms on, 100 ms off (5 Hz) |
//! | sensor fault (the IMU did not answer) | two 100 ms flashes each second |

use tworotor_firmware::wire::MotorState;

/// What the LED shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LedState {
    NoSession,
    Disarmed,
    Armed,
    WatchdogTripped,
    SensorFault,
}

impl LedState {
    /// The state to show: a sensor fault first, then no session, then a latched watchdog trip
    /// (`Link::watchdog_latched`: the state says `Disarmed` after the host's Disarm, but the
    /// latch holds until the next Arm), then the motor state.
    pub fn of(
        in_session: bool,
        state: MotorState,
        watchdog_latched: bool,
        sensor_fault: bool,
    ) -> LedState {
        if sensor_fault {
            LedState::SensorFault
        } else if !in_session {
            LedState::NoSession
        } else if watchdog_latched {
            LedState::WatchdogTripped
        } else {
            match state {
                MotorState::Disarmed => LedState::Disarmed,
                MotorState::Armed => LedState::Armed,
                MotorState::WatchdogTripped => LedState::WatchdogTripped,
            }
        }
    }

    /// Whether the LED is lit at `t_us` (µs since reset).
    pub fn lit(self, t_us: u64) -> bool {
        let ms = (t_us / 1000) % 1000;
        match self {
            LedState::NoSession => ms < 50,
            LedState::Disarmed => ms < 500,
            LedState::Armed => true,
            LedState::WatchdogTripped => (ms / 100) % 2 == 0,
            LedState::SensorFault => ms < 100 || (200..300).contains(&ms),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Milliseconds lit in one second, sampled each ms.
    fn duty(s: LedState) -> u32 {
        (0..1000u64)
            .filter(|&ms| s.lit(5_000_000 + ms * 1000))
            .count() as u32
    }

    #[test]
    fn each_state_has_its_own_duty() {
        assert_eq!(duty(LedState::NoSession), 50);
        assert_eq!(duty(LedState::Disarmed), 500);
        assert_eq!(duty(LedState::Armed), 1000);
        assert_eq!(duty(LedState::WatchdogTripped), 500);
        assert_eq!(duty(LedState::SensorFault), 200);
        // Disarmed and tripped have the same duty but not the same rate: 1 vs 5 rising edges.
        let edges = |s: LedState| {
            (1..1000u64)
                .filter(|&ms| s.lit(ms * 1000) && !s.lit((ms - 1) * 1000))
                .count()
        };
        assert_eq!(edges(LedState::Disarmed), 0, "lit from 0 to 499 ms");
        assert_eq!(edges(LedState::WatchdogTripped), 4, "and at 0");
    }

    #[test]
    fn the_state_shown_follows_the_link() {
        use MotorState::*;
        assert_eq!(
            LedState::of(false, Disarmed, false, false),
            LedState::NoSession
        );
        assert_eq!(
            LedState::of(true, Disarmed, false, false),
            LedState::Disarmed
        );
        assert_eq!(LedState::of(true, Armed, false, false), LedState::Armed);
        assert_eq!(
            LedState::of(true, WatchdogTripped, true, false),
            LedState::WatchdogTripped
        );
        assert_eq!(
            LedState::of(true, Armed, false, true),
            LedState::SensorFault
        );
    }

    #[test]
    fn a_latched_trip_shows_through_the_hosts_disarm() {
        use tworotor_firmware::wire::{self, HostMsg};
        use tworotor_firmware::{DEFAULT_MAX_WATCHDOG_MS, Hardware, Link, LinkConfig, RawSample};
        struct Hw(u64);
        impl Hardware for Hw {
            fn now_us(&mut self) -> u64 {
                self.0
            }
            fn set_motors(&mut self, _: u16, _: u16) {}
            fn sample(&mut self) -> RawSample {
                RawSample::default()
            }
            fn send(&mut self, _: &[u8], _: tworotor_firmware::Outgoing) {}
        }
        let mut hw = Hw(0);
        let mut l = Link::new(LinkConfig {
            firmware: wire::FirmwareName::truncated("t"),
            max_duty: u16::MAX,
            max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
        });
        let shown = |l: &Link| LedState::of(l.in_session(), l.state(), l.watchdog_latched(), false);
        for (seq, m) in [
            HostMsg::Hello { version: 1 },
            HostMsg::Arm,
            HostMsg::Pwm {
                right: 1,
                left: 1,
                watchdog_ms: 100,
            },
        ]
        .into_iter()
        .enumerate()
        {
            l.on_bytes(&wire::encode(seq as u16, &m), &mut hw);
        }
        assert_eq!(shown(&l), LedState::Armed);
        hw.0 = 100_000;
        l.poll(&mut hw);
        assert_eq!(shown(&l), LedState::WatchdogTripped);
        // The host notices and disarms: the state is Disarmed, the latch holds, the LED says so.
        l.on_bytes(&wire::encode(3, &HostMsg::Disarm), &mut hw);
        assert_eq!(l.state(), MotorState::Disarmed);
        assert_eq!(shown(&l), LedState::WatchdogTripped);
        // The next Arm clears it.
        l.on_bytes(&wire::encode(4, &HostMsg::Arm), &mut hw);
        assert_eq!(shown(&l), LedState::Armed);
    }
}
