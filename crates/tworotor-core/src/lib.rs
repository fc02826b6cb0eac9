//! The pure core: plant, sensors, estimators, controller, CRA design, metrics and simulation.
//!
//! Architecture Invariant: nothing below this module does I/O, reads a clock, spawns a thread or
//! uses `unsafe`. Time and the sample period are always passed in. `step`/`update` functions never
//! fail; `Result` is for building validated configurations.

#![forbid(unsafe_code)]

/// The paper's numbers (Table 2, Ts, the sensor variances, the step sequence), written once.
pub use tworotor_paper as paper;

pub mod control;
pub mod controller;
pub mod cra;
pub mod estimator;
pub mod flight;
pub mod ident;
pub mod linalg;
pub mod metrics;
pub mod model_design;
pub mod names;
pub mod oe_fit;
pub mod oe_sim;
pub mod plant;
pub mod predict;
pub mod rig_model;
pub mod rng;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod spread;

/// The paper's controller period, Ts = 24.3 ms.
pub const TS_PAPER: f64 = tworotor_paper::TS;

/// A number as messages print it: the shortest decimal that reads back as the same `f64`, with
/// an exponent where plain digits would run long (`1e300`, `2.5e-7`), as written otherwise
/// (`-1`, `0.38`, `NaN`). Rust's `{}` alone prints 1e300 as 301 digits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shortest(pub f64);

impl std::fmt::Display for Shortest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        // Both forms are the shortest round trip; only where the exponent goes differs.
        if v.is_finite() && v != 0.0 && !(1e-5..1e16).contains(&v.abs()) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

/// A configuration value was rejected. The message names the parameter and the limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{name} must be a finite number, got {value}")]
    NonFinite { name: &'static str, value: f64 },
    #[error("{name} = {} is out of range: {limit}", Shortest(*.value))]
    OutOfRange {
        name: &'static str,
        value: f64,
        limit: String,
    },
    #[error("{0}")]
    Invalid(String),
}

/// Checks that `value` is finite and satisfies `ok`; `limit` describes the allowed range.
pub fn check(
    name: &'static str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    limit: &str,
) -> Result<f64, ConfigError> {
    if !value.is_finite() {
        return Err(ConfigError::NonFinite { name, value });
    }
    if !ok(value) {
        return Err(ConfigError::OutOfRange {
            name,
            value,
            limit: limit.to_string(),
        });
    }
    Ok(value)
}

/// `check` for a strictly positive finite value.
pub fn positive(name: &'static str, value: f64) -> Result<f64, ConfigError> {
    check(name, value, |v| v > 0.0, "must be > 0")
}

/// `check` for a finite value that is zero or more.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, ConfigError> {
    check(name, value, |v| v >= 0.0, "must be >= 0")
}

/// `check` for a sample period: 0 < Ts <= 1 s.
pub(crate) fn sample_period(value: f64) -> Result<f64, ConfigError> {
    check("Ts", value, |v| v > 0.0 && v <= 1.0, "must be in (0, 1] s")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_names_the_parameter() {
        let e = positive("a_c", -1.0).unwrap_err();
        assert_eq!(e.to_string(), "a_c = -1 is out of range: must be > 0");
        let e = positive("a_c", f64::NAN).unwrap_err();
        assert_eq!(e.to_string(), "a_c must be a finite number, got NaN");
        assert_eq!(positive("a_c", 2.0), Ok(2.0));
        let e = positive("kp", -1e300).unwrap_err();
        assert_eq!(e.to_string(), "kp = -1e300 is out of range: must be > 0");
    }

    #[test]
    fn shortest_reads_back_as_the_same_number_and_stays_short() {
        for (v, want) in [
            (1e300, "1e300"),
            (-1e300, "-1e300"),
            (f64::MAX, "1.7976931348623157e308"),
            (5e-324, "5e-324"),
            (2.5e-7, "2.5e-7"),
            (1e-5, "0.00001"),
            (-1.0, "-1"),
            (0.0, "0"),
            (0.38, "0.38"),
            (0.1 + 0.2, "0.30000000000000004"),
            (1e15, "1000000000000000"),
            (1e16, "1e16"),
            (f64::NAN, "NaN"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(Shortest(v).to_string(), want);
        }
        // Round trip over magnitudes from subnormal to huge, with awkward mantissas.
        let mut x = 5e-324_f64;
        while x.is_finite() {
            for v in [x, -x * 1.000_000_1, x * 2.718_281_9] {
                let s = Shortest(v).to_string();
                assert_eq!(s.parse::<f64>(), Ok(v), "{s}");
                assert!(s.len() <= 24, "{s}");
            }
            x *= 7.3;
        }
    }
}
