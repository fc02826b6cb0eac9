//! The rig model (`rig-model.toml`, format 1): eq. (4)'s linear part by its gain and motor pole,
//! with J, l and u_nom, plus the effects a real rig has, each off (zero) unless set or
//! identified; every parameter with its unit. [`PARAMS`] is the one table of the parameters:
//! the file reader and writer (`tworotor-io`), the identification report and the docs' check
//! all go through it.
//!
//! Only `gain` = 2 l b / J and `motor_pole` = a / J shape the angle's response to the PWM, so
//! they are what a flight identifies; J and l are kept as given (they split the gain into the
//! paper's b) and the plant gets a = motor_pole J, b = gain J / (2 l).

use super::plant::{MAX_DELAY, RigParams};
use super::sensors::SensorParams;
use super::{ConfigError, TS_PAPER, check, positive};
use std::collections::BTreeMap;

/// The file format this code reads and writes.
pub const FORMAT: u32 = 1;

/// A rig model: the plant's parameters by the names of the file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigModel {
    /// Loop gain 2 l b / J of eq. (4) (deg/s^3 per % PWM).
    pub gain: f64,
    /// Motor pole a / J (1/s).
    pub motor_pole: f64,
    /// Bar moment of inertia J (kg m^2), as given.
    pub j: f64,
    /// Rotor-to-pivot distance l (m), as given.
    pub l: f64,
    /// Nominal PWM (%).
    pub u_nom: f64,
    /// Viscous damping (1/s).
    pub viscous: f64,
    /// Coulomb friction, smoothed (deg/s^2).
    pub coulomb: f64,
    /// Pendulum term m g d / J of a centre of mass below the pivot (1/s^2).
    pub pendulum: f64,
    /// Imbalance of a centre of mass off the pivot along the bar (deg/s^2).
    pub imbalance: f64,
    /// Thrust curve, quadratic term (1/%).
    pub thrust_quadratic: f64,
    /// Thrust curve, cubic term (1/%^2).
    pub thrust_cubic: f64,
    /// ESC dead band around u_nom (%).
    pub dead_band: f64,
    /// Clamp each motor's PWM to [pwm_min, pwm_max].
    pub saturation: bool,
    /// Lowest PWM a motor accepts (%).
    pub pwm_min: f64,
    /// Highest PWM a motor accepts (%).
    pub pwm_max: f64,
    /// Input delay (periods of `ts`).
    pub delay: u32,
    /// The period the delay counts and the flights were sampled at (s).
    pub ts: f64,
    /// Constant gyro bias (deg/s).
    pub gyro_bias: f64,
    /// Standard errors of the identified parameters, by name (empty for a model not identified).
    #[serde(default)]
    pub se: BTreeMap<String, f64>,
    /// Where the model comes from (free text: "Table 2", the logs it was identified from).
    #[serde(default)]
    pub source: String,
}

/// How a parameter's value is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A real number.
    Real,
    /// A whole number (the delay).
    Count,
    /// true / false (saturation).
    Flag,
}

/// The file's sections.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Section {
    /// The top level, beside `format` (the period).
    Top,
    /// Eq. (4)'s linear part.
    Linear,
    /// The effects beyond it, each off unless set.
    Effects,
    /// Sensor effects.
    Sensors,
}

impl Section {
    /// The TOML table name.
    pub fn name(self) -> &'static str {
        match self {
            Section::Top => "",
            Section::Linear => "linear",
            Section::Effects => "effects",
            Section::Sensors => "sensors",
        }
    }
}

/// One parameter of the file: its name, section, unit, meaning and how to read and write it.
#[derive(Debug, Clone, Copy)]
pub struct ParamSpec {
    /// Key in the file (and in JSON, Python and the report).
    pub name: &'static str,
    /// Its section.
    pub section: Section,
    /// The unit the file must state for it.
    pub unit: &'static str,
    /// What it is.
    pub doc: &'static str,
    /// Value kind.
    pub kind: ParamKind,
    /// Reads the value (flags as 0/1).
    pub get: fn(&RigModel) -> f64,
    /// Sets the value (flags from 0/1; counts rounded by the caller).
    pub set: fn(&mut RigModel, f64),
}

macro_rules! real {
    ($name:ident, $section:ident, $unit:expr, $doc:expr) => {
        ParamSpec {
            name: stringify!($name),
            section: Section::$section,
            unit: $unit,
            doc: $doc,
            kind: ParamKind::Real,
            get: |m| m.$name,
            set: |m, v| m.$name = v,
        }
    };
}

/// Every parameter of the file, in file order (`ts` is a top-level key, beside `format`).
pub const PARAMS: [ParamSpec; 18] = [
    real!(
        ts,
        Top,
        "s",
        "sample period of the flights; the delay counts it"
    ),
    real!(gain, Linear, "deg/s^3/%", "loop gain 2 l b / J of eq. (4)"),
    real!(motor_pole, Linear, "1/s", "motor pole a / J of eq. (4)"),
    real!(
        j,
        Linear,
        "kg m^2",
        "bar moment of inertia J (given, not identified)"
    ),
    real!(
        l,
        Linear,
        "m",
        "rotor-to-pivot distance l (given, not identified)"
    ),
    real!(u_nom, Linear, "%", "nominal PWM of both motors"),
    real!(
        viscous,
        Effects,
        "1/s",
        "viscous damping: theta'' gets -viscous omega"
    ),
    real!(
        coulomb,
        Effects,
        "deg/s^2",
        "Coulomb friction: theta'' gets -coulomb tanh(omega / 0.5 deg/s)"
    ),
    real!(
        pendulum,
        Effects,
        "1/s^2",
        "centre of mass below the pivot: theta'' gets -pendulum sin(theta)"
    ),
    real!(
        imbalance,
        Effects,
        "deg/s^2",
        "centre of mass along the bar: theta'' gets -imbalance cos(theta)"
    ),
    real!(
        thrust_quadratic,
        Effects,
        "1/%",
        "thrust curve: PWM deviation d acts as d + q d^2 + c d^3"
    ),
    real!(thrust_cubic, Effects, "1/%^2", "thrust curve, cubic term c"),
    real!(dead_band, Effects, "%", "ESC dead band around u_nom"),
    ParamSpec {
        name: "saturation",
        section: Section::Effects,
        unit: "",
        doc: "clamp each motor's PWM to [pwm_min, pwm_max]",
        kind: ParamKind::Flag,
        get: |m| f64::from(u8::from(m.saturation)),
        set: |m, v| m.saturation = v != 0.0,
    },
    real!(pwm_min, Effects, "%", "lowest PWM a motor accepts"),
    real!(pwm_max, Effects, "%", "highest PWM a motor accepts"),
    ParamSpec {
        name: "delay",
        section: Section::Effects,
        unit: "periods",
        doc: "input delay in whole periods of ts",
        kind: ParamKind::Count,
        get: |m| f64::from(m.delay),
        set: |m, v| m.delay = v as u32,
    },
    real!(gyro_bias, Sensors, "deg/s", "constant gyro bias"),
];

/// The spec of a parameter by name.
pub fn spec(name: &str) -> Option<&'static ParamSpec> {
    PARAMS.iter().find(|p| p.name == name)
}

impl Default for RigModel {
    /// Table 2 of the paper at Ts = 24.3 ms, every effect off.
    fn default() -> Self {
        RigModel::from_rig(&RigParams::default(), 0.0, TS_PAPER, "Table 2")
    }
}

impl RigModel {
    /// The model of a plant's parameters (and a gyro bias, at period `ts`).
    pub fn from_rig(p: &RigParams, gyro_bias: f64, ts: f64, source: &str) -> Self {
        RigModel {
            gain: p.loop_gain(),
            motor_pole: p.motor_pole(),
            j: p.j,
            l: p.l,
            u_nom: p.u_nom,
            viscous: p.viscous,
            coulomb: p.coulomb,
            pendulum: p.pendulum,
            imbalance: p.imbalance,
            thrust_quadratic: p.thrust_quadratic,
            thrust_cubic: p.thrust_cubic,
            dead_band: p.dead_band,
            saturation: p.saturation,
            pwm_min: p.pwm_min,
            pwm_max: p.pwm_max,
            delay: p.delay,
            ts,
            gyro_bias,
            se: BTreeMap::new(),
            source: source.to_string(),
        }
    }

    /// The plant's parameters: a = motor_pole J, b = gain J / (2 l).
    pub fn rig_params(&self) -> RigParams {
        RigParams {
            a: self.motor_pole * self.j,
            b: self.gain * self.j / (2.0 * self.l),
            l: self.l,
            j: self.j,
            u_nom: self.u_nom,
            pwm_min: self.pwm_min,
            pwm_max: self.pwm_max,
            saturation: self.saturation,
            dead_band: self.dead_band,
            viscous: self.viscous,
            coulomb: self.coulomb,
            pendulum: self.pendulum,
            imbalance: self.imbalance,
            thrust_quadratic: self.thrust_quadratic,
            thrust_cubic: self.thrust_cubic,
            delay: self.delay,
        }
    }

    /// `base` with this model's gyro bias.
    pub fn sensor_params(&self, base: SensorParams) -> SensorParams {
        SensorParams {
            gyro_bias: base.gyro_bias + self.gyro_bias,
            ..base
        }
    }

    /// The linear part CRA designs for: gain, motor pole, viscous damping and the pendulum term
    /// (linearized about theta = 0); friction, imbalance, the thrust curve, the dead band,
    /// saturation and the delay off.
    pub fn linear_part(&self) -> RigModel {
        RigModel {
            coulomb: 0.0,
            imbalance: 0.0,
            thrust_quadratic: 0.0,
            thrust_cubic: 0.0,
            dead_band: 0.0,
            saturation: false,
            delay: 0,
            gyro_bias: 0.0,
            ..self.clone()
        }
    }

    /// True when a term beyond the linear part is on.
    pub fn has_nonlinear_terms(&self) -> bool {
        *self
            != RigModel {
                se: self.se.clone(),
                source: self.source.clone(),
                ..self.linear_part()
            }
    }

    /// Rejects non-finite or out-of-range values, naming the parameter and its limit.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            "ts",
            self.ts,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1] s",
        )?;
        positive("gain", self.gain)?;
        positive("motor_pole", self.motor_pole)?;
        check(
            "gyro_bias",
            self.gyro_bias,
            |v| v.abs() <= 1e4,
            "|gyro_bias| <= 1e4 deg/s",
        )?;
        check(
            "delay",
            f64::from(self.delay),
            |v| v <= f64::from(MAX_DELAY),
            &format!("must be at most {MAX_DELAY} periods"),
        )?;
        self.rig_params().validate()
    }

    /// Checks that the model can drive a loop at period `ts`: its delay counts periods of its
    /// own `ts`, so a delayed model at another period is refused.
    pub fn check_period(&self, ts: f64) -> Result<(), ConfigError> {
        if self.delay > 0 && (ts - self.ts).abs() > 1e-9 * self.ts {
            return Err(ConfigError::Invalid(format!(
                "the model's delay of {} periods counts periods of ts = {} s; the loop runs at Ts = {ts} s",
                self.delay, self.ts
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table2_round_trips_through_gain_and_pole() {
        let m = RigModel::default();
        assert!((m.gain - 2.0 * 0.25 * 10.0 / 0.0219).abs() < 1e-12);
        assert!((m.motor_pole - 0.3129 / 0.0219).abs() < 1e-12);
        let p = m.rig_params();
        let d = RigParams::default();
        assert!((p.a - d.a).abs() < 1e-15 && (p.b - d.b).abs() < 1e-12);
        assert!(!m.has_nonlinear_terms());
        m.validate().expect("Table 2");
    }

    #[test]
    fn every_field_is_in_the_table_once() {
        let v = serde_json::to_value(RigModel::default()).expect("json");
        let keys: Vec<&String> = v
            .as_object()
            .expect("object")
            .keys()
            .filter(|k| *k != "se" && *k != "source")
            .collect();
        assert_eq!(keys.len(), PARAMS.len());
        for k in keys {
            assert!(spec(k).is_some(), "{k} is not in PARAMS");
        }
        let mut m = RigModel::default();
        for (i, p) in PARAMS.iter().enumerate() {
            (p.set)(&mut m, 1.0 + i as f64);
            let want = match p.kind {
                ParamKind::Flag => 1.0,
                _ => 1.0 + i as f64,
            };
            assert_eq!((p.get)(&m), want, "{}", p.name);
        }
    }

    #[test]
    fn bad_values_are_named() {
        let m = RigModel {
            motor_pole: -1.0,
            ..Default::default()
        };
        assert!(
            m.validate()
                .unwrap_err()
                .to_string()
                .starts_with("motor_pole")
        );
        let m = RigModel {
            delay: 2,
            ..Default::default()
        };
        assert!(
            m.check_period(0.01)
                .unwrap_err()
                .to_string()
                .contains("delay")
        );
        assert!(m.check_period(TS_PAPER).is_ok());
        let m = RigModel {
            coulomb: 2.0,
            ..Default::default()
        };
        assert!(m.has_nonlinear_terms());
        assert_eq!(m.linear_part().coulomb, 0.0);
    }
}
