//! The status LED: one blink pattern per link state, as a pure function of the state and the
//! time, so a board only writes the level it returns.
//!
//! | state | pattern (period 1 s) |
//! |---|---|
//! | no session (waiting for the host's Hello) | 50 ms flash each second |
//! | session, disarmed | on 500 ms, off 500 ms |
//! | armed | on |
//! | watchdog tripped (latched) | 100 ms on, 100 ms off (5 Hz) |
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
    /// The state to show: a sensor fault first, then no session, then the motor state.
    pub fn of(in_session: bool, state: MotorState, sensor_fault: bool) -> LedState {
        if sensor_fault {
            LedState::SensorFault
        } else if !in_session {
            LedState::NoSession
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
        assert_eq!(LedState::of(false, Disarmed, false), LedState::NoSession);
        assert_eq!(LedState::of(true, Disarmed, false), LedState::Disarmed);
        assert_eq!(LedState::of(true, Armed, false), LedState::Armed);
        assert_eq!(
            LedState::of(true, WatchdogTripped, false),
            LedState::WatchdogTripped
        );
        assert_eq!(LedState::of(true, Armed, true), LedState::SensorFault);
    }
}
