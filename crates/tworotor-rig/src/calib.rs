//! The hardware rig's calibration: raw MCU readings to the units the core works in, read from and
//! written back to a TOML file (`tworotor serve --rig serial:DEV --calibration rig.toml`).
//!
//! - Inclination: y_a = atan2((x - offset_x) / scale_x, (z - offset_z) / scale_z), in degrees,
//!   from the two accelerometer axes (x along the bar, z normal to it; scales in counts per g).
//! - Gyro: y_g = (raw - offset) · scale, scale in (deg/s) per count.
//! - Encoder: theta = sign · (counts - offset) · 360 / counts_per_rev, offset being the count with
//!   the bar level.
//! - Motors: the host's PWM range and operating point; the wire carries duties (see `wire`).
//!
//! [`Calibration::standstill`] estimates the offsets from samples taken at rest: the gyro offset
//! is the mean raw rate; the accelerometer offsets are what remains after the encoder angle's
//! ideal reading is taken off each axis. [`Calibration::standstill_level`] does the same with the
//! bar held level, after taking the mean count as the encoder offset.

use super::wire::SensorFrame;
use serde::{Deserialize, Serialize};
use tworotor_core::plant::RigParams;

/// The calibration file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    pub accelerometer: Accel,
    pub gyro: Gyro,
    pub encoder: Encoder,
    pub motors: Motors,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Accel {
    /// Raw counts at 0 g on the axis along the bar.
    pub offset_x: f64,
    /// Raw counts at 0 g on the axis normal to the bar.
    pub offset_z: f64,
    /// Counts per g, axis along the bar.
    pub scale_x: f64,
    /// Counts per g, axis normal to the bar.
    pub scale_z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gyro {
    /// Raw counts at zero rate.
    pub offset: f64,
    /// (deg/s) per count.
    pub scale: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Encoder {
    pub counts_per_rev: u32,
    /// +1 or -1: the direction in which theta grows.
    pub sign: i8,
    /// Counts with the bar level (theta = 0): the encoder counts from wherever the bar was at
    /// MCU reset. 0 (the default, for files without it): the bar was level then.
    #[serde(default)]
    pub offset: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motors {
    /// The host PWM that maps to duty 0 (the safe, off state).
    pub pwm_min: f64,
    /// The host PWM that maps to full duty.
    pub pwm_max: f64,
    /// The operating point u_nom (eq. 2).
    pub u_nom: f64,
}

impl Default for Calibration {
    /// A nominal ADXL202 + ENV-05F + 4096-count encoder rig with the core's PWM range: 12-bit
    /// centred readings, 1000 counts per g, 0.05 (deg/s) per count.
    fn default() -> Self {
        let p = RigParams::default();
        Calibration {
            accelerometer: Accel {
                offset_x: 0.0,
                offset_z: 0.0,
                scale_x: 1000.0,
                scale_z: 1000.0,
            },
            gyro: Gyro {
                offset: 0.0,
                scale: 0.05,
            },
            encoder: Encoder {
                counts_per_rev: 4096,
                sign: 1,
                offset: 0.0,
            },
            motors: Motors {
                pwm_min: p.pwm_min,
                pwm_max: p.pwm_max,
                u_nom: p.u_nom,
            },
        }
    }
}

/// A calibration that cannot be used, or a file that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("calibration {path}: {msg}")]
    Parse { path: String, msg: String },
    #[error("calibration: {0}")]
    Invalid(String),
}

impl Calibration {
    /// Checks every field for a usable value.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        let bad = |what: &str, v: f64, why: &str| {
            Err(CalibrationError::Invalid(format!("{what} = {v}: {why}")))
        };
        let a = &self.accelerometer;
        for (n, v) in [
            ("accelerometer.offset_x", a.offset_x),
            ("accelerometer.offset_z", a.offset_z),
            ("gyro.offset", self.gyro.offset),
        ] {
            if !v.is_finite() || v.abs() > 32767.0 {
                return bad(n, v, "must be finite and within the 16-bit raw range");
            }
        }
        for (n, v) in [
            ("accelerometer.scale_x", a.scale_x),
            ("accelerometer.scale_z", a.scale_z),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return bad(n, v, "must be a positive number of counts per g");
            }
        }
        let g = self.gyro.scale;
        if !g.is_finite() || g == 0.0 {
            return bad("gyro.scale", g, "must be finite and non-zero");
        }
        if self.encoder.counts_per_rev == 0 {
            return Err(CalibrationError::Invalid(
                "encoder.counts_per_rev = 0: must be positive".into(),
            ));
        }
        let o = self.encoder.offset;
        if !o.is_finite() || o.abs() > f64::from(i32::MAX) {
            return bad(
                "encoder.offset",
                o,
                "must be finite and within the 32-bit count range",
            );
        }
        if self.encoder.sign != 1 && self.encoder.sign != -1 {
            return Err(CalibrationError::Invalid(format!(
                "encoder.sign = {}: must be 1 or -1",
                self.encoder.sign
            )));
        }
        let m = &self.motors;
        if !(m.pwm_min.is_finite() && m.pwm_max.is_finite() && m.pwm_max > m.pwm_min) {
            return Err(CalibrationError::Invalid(format!(
                "motors.pwm_min = {}, motors.pwm_max = {}: need finite pwm_min < pwm_max",
                m.pwm_min, m.pwm_max
            )));
        }
        if !(m.u_nom > m.pwm_min && m.u_nom < m.pwm_max) {
            return bad("motors.u_nom", m.u_nom, "must be inside (pwm_min, pwm_max)");
        }
        Ok(())
    }

    /// Parses and validates TOML text (`path` only names the source in errors).
    pub fn from_toml(text: &str, path: &str) -> Result<Self, CalibrationError> {
        let c: Calibration = toml::from_str(text).map_err(|e| CalibrationError::Parse {
            path: path.into(),
            msg: e.message().to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Reads a calibration file.
    pub fn load(path: &std::path::Path) -> Result<Self, CalibrationError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
            path: p.clone(),
            source,
        })?;
        Calibration::from_toml(&text, &p)
    }

    /// The TOML text of this calibration, with a comment saying what each table means.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        format!(
            "# tworotor rig calibration: raw MCU readings to units (see docs/hardware-protocol.md).\n\
             # inclination = atan2((x - offset_x)/scale_x, (z - offset_z)/scale_z); gyro = (raw - offset)*scale deg/s\n\
             # theta = sign*(counts - offset)*360/counts_per_rev deg (encoder offset: the counts with the bar level)\n\n{body}"
        )
    }

    /// Writes the file atomically (a temporary file renamed over it), so a crash never leaves a
    /// half-written calibration.
    pub fn save(&self, path: &std::path::Path) -> Result<(), CalibrationError> {
        let io = |source| CalibrationError::Io {
            path: path.display().to_string(),
            source,
        };
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, self.to_toml()).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Inclination (deg) from the raw accelerometer axes.
    pub fn inclination(&self, x: i16, z: i16) -> f64 {
        let a = &self.accelerometer;
        let gx = (f64::from(x) - a.offset_x) / a.scale_x;
        let gz = (f64::from(z) - a.offset_z) / a.scale_z;
        gx.atan2(gz).to_degrees()
    }

    /// Rate (deg/s) from the raw gyro.
    pub fn rate(&self, raw: i16) -> f64 {
        (f64::from(raw) - self.gyro.offset) * self.gyro.scale
    }

    /// Angle (deg) from encoder counts.
    pub fn angle(&self, counts: i32) -> f64 {
        f64::from(self.encoder.sign) * (f64::from(counts) - self.encoder.offset) * 360.0
            / f64::from(self.encoder.counts_per_rev)
    }

    /// The raw readings an ideal rig with this calibration gives at inclination `y_a` (deg),
    /// rate `y_g` (deg/s) and angle `theta` (deg), rounded and clamped to the raw ranges, with
    /// the `wire::fault` range bits of the readings that hit their range (the firmware
    /// emulator's sensors).
    pub fn raw_of(&self, y_a: f64, y_g: f64, theta: f64) -> (i16, i16, i16, i32, u16) {
        use super::wire::fault;
        let a = &self.accelerometer;
        let r = y_a.to_radians();
        let mut faults = 0;
        let mut clamp16 = |v: f64, bit: u16| {
            if !v.is_finite() || v.abs() >= 32767.0 {
                faults |= bit;
            }
            v.round().clamp(-32767.0, 32767.0) as i16
        };
        let x = clamp16(a.offset_x + a.scale_x * r.sin(), fault::ACCEL_RANGE);
        let z = clamp16(a.offset_z + a.scale_z * r.cos(), fault::ACCEL_RANGE);
        let g = clamp16(self.gyro.offset + y_g / self.gyro.scale, fault::GYRO_RANGE);
        let e = &self.encoder;
        let counts =
            (e.offset + theta * f64::from(e.counts_per_rev) / 360.0 / f64::from(e.sign)).round();
        let counts = if counts.is_finite() {
            counts.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
        } else {
            0
        };
        (x, z, g, counts, faults)
    }

    /// New offsets from sensor frames taken at standstill, keeping the scales. Needs at least 10
    /// frames; refuses a bar that moved (encoder spread over 2 counts). The encoder is taken as
    /// the truth, so its offset must be right (see [`Calibration::standstill_level`]).
    pub fn standstill(&self, frames: &[SensorFrame]) -> Result<Calibration, CalibrationError> {
        check_standstill(frames)?;
        let n = frames.len() as f64;
        let a = &self.accelerometer;
        let mut sx = 0.0;
        let mut sz = 0.0;
        let mut sg = 0.0;
        for f in frames {
            let th = self.angle(f.encoder).to_radians();
            sx += f64::from(f.accel_x) - a.scale_x * th.sin();
            sz += f64::from(f.accel_z) - a.scale_z * th.cos();
            sg += f64::from(f.gyro);
        }
        let mut c = *self;
        c.accelerometer.offset_x = sx / n;
        c.accelerometer.offset_z = sz / n;
        c.gyro.offset = sg / n;
        c.validate()?;
        Ok(c)
    }

    /// [`Calibration::standstill`] with the bar held level: the mean encoder count becomes the
    /// encoder offset (theta = 0 there), then the other offsets are fitted against it.
    pub fn standstill_level(
        &self,
        frames: &[SensorFrame],
    ) -> Result<Calibration, CalibrationError> {
        check_standstill(frames)?;
        let mut c = *self;
        c.encoder.offset =
            frames.iter().map(|f| f64::from(f.encoder)).sum::<f64>() / frames.len() as f64;
        c.standstill(frames)
    }
}

/// Enough frames, and a bar that did not move while they were taken.
fn check_standstill(frames: &[SensorFrame]) -> Result<(), CalibrationError> {
    if frames.len() < 10 {
        return Err(CalibrationError::Invalid(format!(
            "standstill calibration needs at least 10 sensor frames, got {}",
            frames.len()
        )));
    }
    let (lo, hi) = frames.iter().fold((i32::MAX, i32::MIN), |(lo, hi), f| {
        (lo.min(f.encoder), hi.max(f.encoder))
    });
    if hi.saturating_sub(lo) > 2 {
        return Err(CalibrationError::Invalid(format!(
            "the bar moved during the standstill calibration (encoder spread {} counts)",
            hi.saturating_sub(lo)
        )));
    }
    Ok(())
}

/// A standstill calibration in progress: the raw frames of successive periods (motors off),
/// then the fit. The server's control loop and `tworotor calibrate` both collect through it.
#[derive(Debug, Clone)]
pub struct Standstill {
    want: usize,
    frames: Vec<SensorFrame>,
    /// The bar is held level: the fit sets the encoder offset too.
    level: bool,
}

impl Standstill {
    /// Collects `want` frames (at least the 10 that [`Calibration::standstill`] needs).
    pub fn new(want: usize) -> Self {
        let want = want.max(10);
        Standstill {
            want,
            frames: Vec::with_capacity(want),
            level: false,
        }
    }

    /// The bar is held level during this calibration: [`Standstill::finish`] also sets the
    /// encoder offset ([`Calibration::standstill_level`]).
    pub fn level_encoder(mut self) -> Self {
        self.level = true;
        self
    }

    /// Takes this period's raw frame (a rig without raw readings gives none); true once enough
    /// frames are in.
    pub fn push(&mut self, frame: Option<SensorFrame>) -> bool {
        if let Some(f) = frame {
            self.frames.push(f);
        }
        self.done()
    }

    /// Whether enough frames are in.
    pub fn done(&self) -> bool {
        self.frames.len() >= self.want
    }

    /// Frames collected so far.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame is in yet.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The new calibration: `old` with the offsets fitted to the frames.
    pub fn finish(&self, old: &Calibration) -> Result<Calibration, CalibrationError> {
        if self.level {
            old.standstill_level(&self.frames)
        } else {
            old.standstill(&self.frames)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::MotorState;

    #[test]
    fn toml_round_trip_and_errors_name_the_field() {
        let mut c = Calibration::default();
        c.gyro.offset = 12.5;
        c.accelerometer.scale_z = 987.0;
        let back = Calibration::from_toml(&c.to_toml(), "x.toml").expect("parse");
        assert_eq!(back, c);
        let bad = c.to_toml().replace("scale = 0.05", "scale = 0.0");
        let e = Calibration::from_toml(&bad, "x.toml").expect_err("zero scale");
        assert!(e.to_string().contains("gyro.scale"), "{e}");
        let e = Calibration::from_toml("[gyro]\noffset = 1", "y.toml").expect_err("missing");
        assert!(e.to_string().contains("y.toml"), "{e}");
        let typo = c.to_toml().replace("offset_x", "ofset_x");
        assert!(Calibration::from_toml(&typo, "t.toml").is_err());
    }

    #[test]
    fn raw_readings_invert_to_within_a_count() {
        let mut c = Calibration::default();
        c.accelerometer.offset_x = 31.0;
        c.accelerometer.offset_z = -17.0;
        c.gyro.offset = 40.0;
        for &(ya, yg, th) in &[(0.0, 0.0, 0.0), (17.3, -42.0, 16.9), (-35.0, 80.0, -34.2)] {
            let (x, z, g, n, f) = c.raw_of(ya, yg, th);
            assert_eq!(f, 0);
            // Half a count of 1000 per g is at most 0.5/1000 rad of inclination.
            assert!((c.inclination(x, z) - ya).abs() < 0.5e-3_f64.to_degrees() * 1.5);
            assert!((c.rate(g) - yg).abs() <= 0.5 * c.gyro.scale + 1e-12);
            assert!((c.angle(n) - th).abs() <= 0.5 * 360.0 / 4096.0 + 1e-12);
        }
    }

    #[test]
    fn standstill_recovers_the_offsets() {
        // The rig's true offsets differ from the nominal file; at rest at 5 deg.
        let mut truth = Calibration::default();
        truth.accelerometer.offset_x = 55.0;
        truth.accelerometer.offset_z = -23.0;
        truth.gyro.offset = 37.0;
        let mut frames = Vec::new();
        for k in 0..200 {
            // Deterministic dither of +-2 counts stands in for noise.
            let d = f64::from(k * 7 % 5 - 2);
            let (x, z, g, n, _) = truth.raw_of(5.0 + d * 0.05, d * 0.05, 5.0);
            frames.push(SensorFrame {
                ack: 0,
                mcu_time_us: 0,
                accel_x: x,
                accel_z: z,
                gyro: g,
                encoder: n,
                motor_r: 0,
                motor_l: 0,
                state: MotorState::Disarmed,
                faults: 0,
            });
        }
        let c = Calibration::default().standstill(&frames).expect("cal");
        assert!((c.gyro.offset - 37.0).abs() < 0.6, "{}", c.gyro.offset);
        assert!(
            (c.accelerometer.offset_x - 55.0).abs() < 1.5,
            "{}",
            c.accelerometer.offset_x
        );
        assert!(
            (c.accelerometer.offset_z + 23.0).abs() < 1.5,
            "{}",
            c.accelerometer.offset_z
        );
        // Moving bar refused.
        frames[5].encoder += 10;
        assert!(Calibration::default().standstill(&frames).is_err());
        assert!(Calibration::default().standstill(&frames[..3]).is_err());
    }

    #[test]
    fn the_encoder_offset_is_the_level_bar() {
        // A rig file with the encoder's level position at 100 counts, counting the other way.
        let mut c = Calibration::default();
        c.encoder.sign = -1;
        c.encoder.offset = 100.0;
        let text = c.to_toml();
        assert!(text.contains("offset = 100.0"), "{text}");
        let c = Calibration::from_toml(&text, "enc.toml").expect("parse");
        assert_eq!(c.angle(100), 0.0);
        // 1024 counts are a quarter turn: below the offset is +90 deg with sign -1.
        assert_eq!(c.angle(100 - 1024), 90.0);
        assert_eq!(c.angle(100 + 512), -45.0);
        let (_, _, _, n, _) = c.raw_of(0.0, 0.0, -45.0);
        assert_eq!(n, 612);
        // A file without the key (written before it existed) is level at 0 counts, as before.
        let nominal = Calibration::default().to_toml();
        let at = nominal.find("[encoder]").expect("encoder table");
        let without = format!(
            "{}{}",
            &nominal[..at],
            nominal[at..].replacen("offset = 0.0\n", "", 1)
        );
        assert!(!without[at..].contains("offset"), "{without}");
        let old = Calibration::from_toml(&without, "old.toml").expect("old");
        assert_eq!(old.angle(1024), 90.0);
        // Bad values are refused by name.
        for bad in ["nan", "inf", "3e12"] {
            let t = text.replace("offset = 100.0", &format!("offset = {bad}"));
            let e = Calibration::from_toml(&t, "bad.toml").expect_err(bad);
            assert!(e.to_string().contains("encoder.offset"), "{bad}: {e}");
        }
    }

    #[test]
    fn standstill_with_the_bar_level_sets_the_encoder_offset() {
        // The encoder read 357 counts when the bar was level (it was not level at MCU reset).
        let mut truth = Calibration::default();
        truth.encoder.offset = 357.0;
        truth.accelerometer.offset_x = -41.0;
        let frames: Vec<SensorFrame> = (0..50)
            .map(|k| {
                let d = f64::from(k * 7 % 5 - 2);
                let (x, z, g, n, _) = truth.raw_of(d * 0.05, d * 0.05, 0.0);
                SensorFrame {
                    ack: 0,
                    mcu_time_us: 0,
                    accel_x: x,
                    accel_z: z,
                    gyro: g,
                    encoder: n + (k % 2),
                    motor_r: 0,
                    motor_l: 0,
                    state: MotorState::Disarmed,
                    faults: 0,
                }
            })
            .collect();
        let mut run = Standstill::new(50).level_encoder();
        for f in &frames {
            run.push(Some(*f));
        }
        let c = run.finish(&Calibration::default()).expect("cal");
        // The mean of 357 and 358, alternately.
        assert!(
            (c.encoder.offset - 357.5).abs() < 1e-9,
            "{}",
            c.encoder.offset
        );
        assert!((c.accelerometer.offset_x + 41.0).abs() < 1.5, "{c:?}");
        assert!(c.angle(357).abs() < 0.05);
        // Without the flag the encoder keeps its zero, and the bar reads 31 deg.
        let plain = Standstill::new(50);
        let mut plain = plain;
        for f in &frames {
            plain.push(Some(*f));
        }
        let p = plain.finish(&Calibration::default()).expect("cal");
        assert_eq!(p.encoder.offset, 0.0);
        assert!((p.angle(357) - 31.4).abs() < 0.1, "{}", p.angle(357));
    }
}
