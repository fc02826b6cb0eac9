//! The bar's sensors: the accelerometer used as an inclinometer, the rate gyro and the encoder.
//!
//! - Accelerometer: y_a = asin(clamp(f / g)) + v_a, where the specific force along the sensor's
//!   tangential axis is f = g sin(theta) + r theta'' for a sensor a lever arm r (m) from the pivot
//!   (theta'' in rad/s^2). v_a ~ N(0, R_a).
//! - Gyro: y_g = theta' + bias + v_g, v_g ~ N(0, R_g); the bias is a constant plus an optional
//!   random walk of intensity `gyro_bias_rw` ((deg/s)^2 per second).
//! - Encoder: the truth, quantized to `encoder_counts` counts per revolution (default 4096, i.e.
//!   a 12-bit encoder, 0.088 deg); 0 turns quantization off.
//!
//! Noise comes from the seeded [`Rng`], so a seed always gives the same readings.

use super::plant::PlantState;
use super::rng::Rng;
use super::{ConfigError, check, non_negative};

const DEG: f64 = 180.0 / std::f64::consts::PI;

/// Standard gravity (m/s^2).
pub const G: f64 = 9.80665;

/// Sensor model parameters. Defaults: the paper's measured noise, no bias, no lever arm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SensorParams {
    /// Add measurement noise at all.
    pub noise: bool,
    /// Accelerometer inclination noise variance R_a (deg^2).
    pub r_a: f64,
    /// Gyro noise variance R_g ((deg/s)^2).
    pub r_g: f64,
    /// Sensor offset from the pivot along the bar (m).
    pub lever_arm: f64,
    /// Constant gyro bias (deg/s).
    pub gyro_bias: f64,
    /// Gyro bias random-walk intensity ((deg/s)^2/s); 0 for a constant bias. The walk is random,
    /// so it is frozen (the bias stays constant) when `noise` is off.
    pub gyro_bias_rw: f64,
    /// Encoder counts per revolution; 0 for an unquantized encoder.
    pub encoder_counts: u32,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams {
            noise: true,
            r_a: crate::paper::R_A,
            r_g: crate::paper::R_G,
            lever_arm: 0.0,
            gyro_bias: 0.0,
            gyro_bias_rw: 0.0,
            encoder_counts: 4096,
        }
    }
}

impl SensorParams {
    /// Noise-free, bias-free, unquantized sensors: y_a = theta, y_g = theta'.
    pub fn ideal() -> Self {
        SensorParams {
            noise: false,
            encoder_counts: 0,
            ..Default::default()
        }
    }

    /// Rejects non-finite or out-of-range values, naming the parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative("r_a", self.r_a)?;
        non_negative("r_g", self.r_g)?;
        check(
            "lever_arm",
            self.lever_arm,
            |v| v.abs() <= 10.0,
            "|lever_arm| <= 10 m",
        )?;
        check(
            "gyro_bias",
            self.gyro_bias,
            |v| v.abs() <= 1e4,
            "|gyro_bias| <= 1e4 deg/s",
        )?;
        non_negative("gyro_bias_rw", self.gyro_bias_rw)?;
        Ok(())
    }
}

/// One sample of the sensors.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Readings {
    /// Accelerometer inclination (deg).
    pub y_a: f64,
    /// Gyro rate (deg/s).
    pub y_g: f64,
    /// Encoder angle (deg), quantized.
    pub theta_enc: f64,
    /// The gyro bias at this sample (deg/s), for reference.
    pub bias: f64,
}

/// The sensor set with its noise generator and bias state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sensors {
    p: SensorParams,
    rng: Rng,
    bias: f64,
    sd_a: f64,
    sd_g: f64,
}

impl Sensors {
    /// Sensors whose noise stream is fixed by `seed`.
    pub fn new(p: SensorParams, seed: u64) -> Result<Self, ConfigError> {
        p.validate()?;
        Ok(Sensors {
            p,
            rng: Rng::new(seed),
            bias: p.gyro_bias,
            sd_a: p.r_a.sqrt(),
            sd_g: p.r_g.sqrt(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SensorParams {
        &self.p
    }

    /// The noise generator, for snapshots.
    pub fn rng(&self) -> &Rng {
        &self.rng
    }

    /// The current gyro bias (deg/s).
    pub fn bias(&self) -> f64 {
        self.bias
    }

    /// Restores the generator and bias, e.g. from an FMU snapshot.
    pub fn restore(&mut self, rng: Rng, bias: f64) {
        self.rng = rng;
        self.bias = bias;
    }

    /// The noiseless accelerometer inclination (deg) for angle `theta` (deg) and angular
    /// acceleration `alpha` (deg/s^2).
    pub fn inclination(&self, theta: f64, alpha: f64) -> f64 {
        let f = (theta / DEG).sin() + self.p.lever_arm * (alpha / DEG) / G;
        f.clamp(-1.0, 1.0).asin() * DEG
    }

    /// Encoder reading of `theta`.
    pub fn quantize(&self, theta: f64) -> f64 {
        if self.p.encoder_counts == 0 {
            theta
        } else {
            let q = 360.0 / self.p.encoder_counts as f64;
            (theta / q).round() * q
        }
    }

    /// Samples the sensors at the plant state `s`; `dt` is the time since the previous sample
    /// (it drives the bias random walk).
    pub fn sample(&mut self, s: &PlantState, dt: f64) -> Readings {
        if self.p.gyro_bias_rw > 0.0 && self.p.noise {
            self.bias += (self.p.gyro_bias_rw * dt).sqrt() * self.rng.gaussian();
        }
        let mut y_a = self.inclination(s.theta, s.alpha);
        let mut y_g = s.omega + self.bias;
        if self.p.noise {
            y_a += self.sd_a * self.rng.gaussian();
            y_g += self.sd_g * self.rng.gaussian();
        }
        Readings {
            y_a,
            y_g,
            theta_enc: self.quantize(s.theta),
            bias: self.bias,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(theta: f64, omega: f64, alpha: f64) -> PlantState {
        PlantState {
            theta,
            omega,
            alpha,
            ..Default::default()
        }
    }

    #[test]
    fn ideal_sensors_read_the_truth() {
        let mut s = Sensors::new(SensorParams::ideal(), 0).expect("sensors");
        let r = s.sample(&at(12.5, -3.0, 100.0), 0.01);
        assert!((r.y_a - 12.5).abs() < 1e-12);
        assert_eq!(r.y_g, -3.0);
        assert_eq!(r.theta_enc, 12.5);
    }

    #[test]
    fn lever_arm_corrupts_inclination_as_asin_of_specific_force() {
        let p = SensorParams {
            lever_arm: 0.1,
            ..SensorParams::ideal()
        };
        let s = Sensors::new(p, 0).expect("sensors");
        // theta = 30 deg, alpha = 5 rad/s^2: f/g = 0.5 + 0.1*5/g
        let want = (0.5 + 0.5 / G).asin() * DEG;
        let got = s.inclination(30.0, 5.0 * DEG);
        assert!((got - want).abs() < 1e-12, "{got} {want}");
        // Clamped beyond 1 g: asin(1) = 90 deg, never NaN.
        assert_eq!(s.inclination(89.0, 1e6), 90.0);
    }

    #[test]
    fn encoder_quantizes_to_counts_per_revolution() {
        let s = Sensors::new(SensorParams::default(), 0).expect("sensors");
        let q: f64 = 360.0 / 4096.0;
        assert_eq!(s.quantize(10.0), (10.0 / q).round() * q);
        assert!((s.quantize(10.0) - 10.0).abs() <= q / 2.0);
    }

    #[test]
    fn noise_has_the_configured_variance() {
        let mut s = Sensors::new(SensorParams::default(), 42).expect("sensors");
        let n = 100_000;
        let (mut sa, mut sg) = (0.0, 0.0);
        for _ in 0..n {
            let r = s.sample(&at(0.0, 0.0, 0.0), 0.01);
            sa += r.y_a * r.y_a;
            sg += r.y_g * r.y_g;
        }
        let (va, vg) = (sa / n as f64, sg / n as f64);
        // Relative standard error of a variance estimate: sqrt(2/n) = 0.45 %.
        assert!((va / 3.42 - 1.0).abs() < 0.02, "R_a {va}");
        assert!((vg / 1.22 - 1.0).abs() < 0.02, "R_g {vg}");
    }

    #[test]
    fn bias_random_walk_grows_like_sqrt_time() {
        let p = SensorParams {
            gyro_bias_rw: 0.5,
            r_g: 0.0,
            r_a: 0.0,
            ..Default::default()
        };
        // Over 100 s the bias variance is 0.5 * 100 = 50; average over 400 independent walks.
        let mut acc = 0.0;
        for seed in 0..400 {
            let mut s = Sensors::new(p, seed).expect("sensors");
            for _ in 0..1000 {
                s.sample(&at(0.0, 0.0, 0.0), 0.1);
            }
            acc += s.bias() * s.bias();
        }
        let var = acc / 400.0;
        assert!((var / 50.0 - 1.0).abs() < 0.2, "bias variance {var}");
    }
}
