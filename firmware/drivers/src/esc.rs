//! The ESC outputs: servo pulses at a fixed rate (400 Hz by default), 1000 µs = motors off to
//! 2000 µs = full, on any embedded-hal 1.0 `SetDutyCycle` channel; and the RP2040 PWM slice
//! settings (8.4 fixed-point divider, TOP) that give that rate from the system clock with the
//! finest tick that fits the 16-bit counter.

use embedded_hal::pwm::SetDutyCycle;

/// The pulse train an ESC wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EscConfig {
    /// Pulses per second (400 for most multirotor ESCs; 50 for a classic servo input).
    pub freq_hz: u32,
    /// The pulse width of duty 0: motors off (µs).
    pub min_us: u32,
    /// The pulse width of duty 65535: full throttle (µs).
    pub max_us: u32,
}

impl Default for EscConfig {
    fn default() -> EscConfig {
        EscConfig {
            freq_hz: 400,
            min_us: 1000,
            max_us: 2000,
        }
    }
}

/// A setting the output stage cannot make.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EscError {
    /// freq_hz outside 20..=500.
    Frequency(u32),
    /// min_us >= max_us, or min_us below 500 µs.
    Range { min_us: u32, max_us: u32 },
    /// max_us does not leave at least 100 µs low time in the period.
    PulseTooLong { max_us: u32, period_us: u32 },
    /// No divider in 1..=255 15/16 gives this rate from this clock.
    NoDivider { sys_hz: u32, freq_hz: u32 },
    /// The period's ticks do not match the channel's maximum.
    Ticks { ticks: u32, max: u32 },
}

impl core::fmt::Display for EscError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EscError::Frequency(hz) => write!(f, "ESC rate {hz} Hz is not in 20..=500 Hz"),
            EscError::Range { min_us, max_us } => write!(
                f,
                "ESC pulse range {min_us}..{max_us} us: need 500 <= min < max"
            ),
            EscError::PulseTooLong { max_us, period_us } => write!(
                f,
                "ESC pulse {max_us} us leaves less than 100 us low in a {period_us} us period"
            ),
            EscError::NoDivider { sys_hz, freq_hz } => write!(
                f,
                "no RP2040 PWM divider makes {freq_hz} Hz from a {sys_hz} Hz clock"
            ),
            EscError::Ticks { ticks, max } => write!(
                f,
                "a period of {ticks} ticks does not fit a PWM channel whose maximum is {max}"
            ),
        }
    }
}

impl EscConfig {
    pub fn validate(&self) -> Result<(), EscError> {
        if !(20..=500).contains(&self.freq_hz) {
            return Err(EscError::Frequency(self.freq_hz));
        }
        if self.min_us < 500 || self.min_us >= self.max_us {
            return Err(EscError::Range {
                min_us: self.min_us,
                max_us: self.max_us,
            });
        }
        let period_us = self.period_ns() / 1000;
        if self.max_us + 100 > period_us {
            return Err(EscError::PulseTooLong {
                max_us: self.max_us,
                period_us,
            });
        }
        Ok(())
    }

    /// The pulse period (ns).
    pub fn period_ns(&self) -> u32 {
        1_000_000_000 / self.freq_hz
    }

    /// The pulse width for a protocol duty (0 = off, 65535 = full), linear, rounded to the ns:
    /// `min + (max - min) · duty / 65535`.
    pub fn pulse_ns(&self, duty: u16) -> u32 {
        let span = u64::from(self.max_us - self.min_us) * 1000;
        let extra = (span * u64::from(duty) + 32767) / 65535;
        self.min_us * 1000 + extra as u32
    }
}

/// One RP2040 PWM slice's settings: the counter counts 0..=top at sys_hz / (div_int + div_frac/16)
/// and wraps, so one period is (top + 1) ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PwmSlice {
    pub div_int: u8,
    pub div_frac: u8,
    pub top: u16,
}

impl PwmSlice {
    /// The settings for `freq_hz` from `sys_hz` with the smallest divider (the finest tick)
    /// whose period still fits the 16-bit counter.
    pub fn for_rate(sys_hz: u32, freq_hz: u32) -> Result<PwmSlice, EscError> {
        let no = EscError::NoDivider { sys_hz, freq_hz };
        if freq_hz == 0 {
            return Err(no);
        }
        // In sixteenths: period ticks = sys·16 / (div16 · freq) <= 65536.
        let num = u64::from(sys_hz) * 16;
        let div16 = num.div_ceil(u64::from(freq_hz) * 65536).max(16);
        if div16 > 255 * 16 + 15 {
            return Err(no);
        }
        let den = div16 * u64::from(freq_hz);
        let ticks = (num + den / 2) / den;
        if !(2..=65536).contains(&ticks) {
            return Err(no);
        }
        Ok(PwmSlice {
            div_int: (div16 / 16) as u8,
            div_frac: (div16 % 16) as u8,
            top: (ticks - 1) as u16,
        })
    }

    /// The divider in sixteenths.
    pub fn div16(&self) -> u32 {
        u32::from(self.div_int) * 16 + u32::from(self.div_frac)
    }

    /// Ticks per period.
    pub fn ticks(&self) -> u32 {
        u32::from(self.top) + 1
    }

    /// The rate this gives (Hz).
    pub fn freq_hz(&self, sys_hz: u32) -> f64 {
        f64::from(sys_hz) * 16.0 / (f64::from(self.div16()) * f64::from(self.ticks()))
    }

    /// One tick (ns): the resolution of the pulse width.
    pub fn tick_ns(&self, sys_hz: u32) -> f64 {
        f64::from(self.div16()) * 1e9 / (16.0 * f64::from(sys_hz))
    }
}

/// One ESC on a PWM channel, with the number of counter ticks in one period: `top + 1` on the
/// RP2040, whose `max_duty_cycle` (embassy-rp) is `top`, one less than a period.
#[derive(Debug)]
pub struct Esc<P> {
    pwm: P,
    cfg: EscConfig,
    ticks: u32,
    max: u32,
    duty: u16,
}

impl<P: SetDutyCycle> Esc<P> {
    /// Takes the channel and sets it to the motors-off pulse at once. `ticks` must be the
    /// channel's `max_duty_cycle` or one more (the two conventions of "one period").
    pub fn new(pwm: P, cfg: EscConfig, ticks: u32) -> Result<Esc<P>, EscError> {
        cfg.validate()?;
        let max = u32::from(pwm.max_duty_cycle());
        if ticks != max && ticks != max + 1 {
            return Err(EscError::Ticks { ticks, max });
        }
        let mut esc = Esc {
            pwm,
            cfg,
            ticks,
            max,
            duty: 0,
        };
        esc.set(0);
        Ok(esc)
    }

    /// The channel level for a duty: the pulse width in counts of a period, rounded.
    pub fn level(&self, duty: u16) -> u16 {
        let p = u64::from(self.cfg.period_ns());
        let l = (u64::from(self.cfg.pulse_ns(duty)) * u64::from(self.ticks) + p / 2) / p;
        l.min(u64::from(self.max)) as u16
    }

    /// Outputs the pulse for `duty`. A channel that refuses the level (it cannot, since the level
    /// never exceeds its maximum) gets the motors-off level instead.
    pub fn set(&mut self, duty: u16) {
        if self.pwm.set_duty_cycle(self.level(duty)).is_err() {
            let _ = self.pwm.set_duty_cycle(self.level(0));
            self.duty = 0;
        } else {
            self.duty = duty;
        }
    }

    /// The duty being output.
    pub fn duty(&self) -> u16 {
        self.duty
    }

    pub fn config(&self) -> EscConfig {
        self.cfg
    }

    /// The channel, to read back.
    pub fn channel(&self) -> &P {
        &self.pwm
    }
}

#[cfg(test)]
pub(crate) mod fake {
    //! A PWM channel that keeps its level, like a compare register.
    use embedded_hal::pwm::{ErrorKind, ErrorType, SetDutyCycle};

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct TooHigh;

    impl embedded_hal::pwm::Error for TooHigh {
        fn kind(&self) -> ErrorKind {
            ErrorKind::Other
        }
    }

    #[derive(Debug)]
    pub struct FakePwm {
        pub max: u16,
        pub level: u16,
        pub sets: u32,
    }

    impl FakePwm {
        pub fn new(max: u16) -> FakePwm {
            FakePwm {
                max,
                level: u16::MAX,
                sets: 0,
            }
        }
    }

    impl ErrorType for FakePwm {
        type Error = TooHigh;
    }

    impl SetDutyCycle for FakePwm {
        fn max_duty_cycle(&self) -> u16 {
            self.max
        }
        fn set_duty_cycle(&mut self, duty: u16) -> Result<(), TooHigh> {
            if duty > self.max {
                return Err(TooHigh);
            }
            self.level = duty;
            self.sets += 1;
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fake::FakePwm;
    use super::*;

    #[test]
    fn duty_maps_linearly_onto_1000_to_2000_us() {
        let c = EscConfig::default();
        assert_eq!(c.period_ns(), 2_500_000, "400 Hz is a 2.5 ms period");
        assert_eq!(c.pulse_ns(0), 1_000_000);
        assert_eq!(c.pulse_ns(65535), 2_000_000);
        // 32768/65535 of 1000 µs = 500.0076 µs
        assert_eq!(c.pulse_ns(32768), 1_500_008);
        assert_eq!(c.pulse_ns(16384), 1_250_004);
        let wide = EscConfig {
            freq_hz: 50,
            min_us: 900,
            max_us: 2100,
        };
        wide.validate().expect("valid");
        assert_eq!(wide.pulse_ns(65535), 2_100_000);
    }

    #[test]
    fn the_rp2040_slice_gives_400_hz_from_125_mhz() {
        let s = PwmSlice::for_rate(125_000_000, 400).expect("slice");
        // 125e6·16 / (400·65536) = 76.29 → divider 77/16 = 4.8125, 2e9 / (77·400) = 64935 ticks.
        assert_eq!((s.div_int, s.div_frac, s.top), (4, 13, 64934));
        let f = s.freq_hz(125_000_000);
        assert!((f - 400.0).abs() < 0.4, "400 Hz ± 0.1 %: {f}");
        // 2e9 / (77 · 64935) = 400.0004 Hz
        assert!((f - 400.0004).abs() < 1e-4, "{f}");
        let tick = s.tick_ns(125_000_000);
        assert!((tick - 38.5).abs() < 1e-9, "{tick}");
        assert!(tick <= 1000.0, "at least 1 µs resolution");
        // 50 Hz needs a larger divider: 125e6·16/(50·65536) = 610.4 → 611/16 = 38.1875.
        let s50 = PwmSlice::for_rate(125_000_000, 50).expect("slice");
        assert_eq!((s50.div_int, s50.div_frac), (38, 3));
        assert!((s50.freq_hz(125_000_000) - 50.0).abs() < 0.05);
        // A rate no divider reaches: 125 MHz / (255.94 · 65536) = 7.45 Hz is the slowest.
        assert_eq!(
            PwmSlice::for_rate(125_000_000, 7),
            Err(EscError::NoDivider {
                sys_hz: 125_000_000,
                freq_hz: 7
            })
        );
    }

    #[test]
    fn levels_give_the_pulse_widths_on_the_slice() {
        let sys = 125_000_000;
        let s = PwmSlice::for_rate(sys, 400).expect("slice");
        let mut esc = Esc::new(FakePwm::new(s.top), EscConfig::default(), s.ticks()).expect("esc");
        let us = |level: u16| f64::from(level) * s.tick_ns(sys) / 1000.0;
        assert_eq!(esc.level(0), 25974, "1000 µs of a 64935-count period");
        let off = us(esc.level(0));
        let half = us(esc.level(32768));
        let full = us(esc.level(65535));
        // Within half a tick (19.25 ns), plus the 0.0004 % the rate is off.
        assert!((off - 1000.0).abs() < 0.02, "{off}");
        assert!((half - 1500.0).abs() < 0.02, "{half}");
        assert!((full - 2000.0).abs() < 0.02, "{full}");
        esc.set(65535);
        assert_eq!(esc.duty(), 65535);
        assert_eq!(esc.level(65535), 51948);
    }

    #[test]
    fn a_new_esc_starts_at_the_off_pulse() {
        let esc = Esc::new(FakePwm::new(2499), EscConfig::default(), 2500).expect("esc");
        assert_eq!(esc.pwm.level, 1000, "1 µs ticks: 1000 µs");
        assert_eq!(esc.pwm.sets, 1);
        assert_eq!(esc.duty(), 0);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let p = || FakePwm::new(2499);
        let e = |freq_hz, min_us, max_us| {
            Esc::new(
                p(),
                EscConfig {
                    freq_hz,
                    min_us,
                    max_us,
                },
                2500,
            )
            .map(|_| ())
        };
        assert_eq!(e(1000, 1000, 2000), Err(EscError::Frequency(1000)));
        assert_eq!(
            e(400, 2000, 1000),
            Err(EscError::Range {
                min_us: 2000,
                max_us: 1000
            })
        );
        assert_eq!(
            e(490, 1000, 2000),
            Err(EscError::PulseTooLong {
                max_us: 2000,
                period_us: 2040
            })
        );
        assert_eq!(e(400, 1000, 2000), Ok(()));
        assert_eq!(
            Esc::new(p(), EscConfig::default(), 2501).map(|_| ()),
            Err(EscError::Ticks {
                ticks: 2501,
                max: 2499
            })
        );
    }
}
