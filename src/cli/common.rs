//! The flag groups that several subcommands flatten (`--filter` and its parameters, the sensor
//! flags), and `print_json`.

use clap::Args;
use tworotor_core::ConfigError;
use tworotor_core::estimator::FilterConfig;
use tworotor_core::sensors::SensorParams;

/// Prints a JSON value, pretty, on stdout.
pub fn print_json(v: &impl serde::Serialize) {
    say!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

#[derive(Debug, Args, Clone)]
pub struct FilterArgs {
    /// Estimator: cf (complementary), kf (Kalman), ikf (indirect Kalman), bkf (bias Kalman).
    #[arg(long, default_value = "cf")]
    filter: String,
    /// Complementary filter corner a_c (rad/s).
    #[arg(long = "a-c")]
    a_c: Option<f64>,
    /// Kalman filter process noise Q ((deg/s^2)^2 s).
    #[arg(long)]
    q: Option<f64>,
    /// Accelerometer noise variance R_a (deg^2).
    #[arg(long = "r-a")]
    r_a: Option<f64>,
    /// Gyro noise variance R_g ((deg/s)^2).
    #[arg(long = "r-g")]
    r_g: Option<f64>,
    /// Bias random-walk intensity of the bias filter ((deg/s)^2/s).
    #[arg(long = "q-bias")]
    q_bias: Option<f64>,
}

impl FilterArgs {
    pub fn config(&self) -> Result<FilterConfig, ConfigError> {
        FilterConfig::from_options(
            &self.filter,
            self.a_c,
            self.q,
            self.r_a,
            self.r_g,
            self.q_bias,
        )
    }
}

#[derive(Debug, Args, Clone)]
pub struct SensorArgs {
    /// Constant gyro bias (deg/s).
    #[arg(long, default_value_t = 0.0)]
    gyro_bias: f64,
    /// Gyro bias random-walk intensity ((deg/s)^2/s).
    #[arg(long, default_value_t = 0.0)]
    gyro_bias_rw: f64,
    /// Accelerometer lever arm from the pivot (m).
    #[arg(long, default_value_t = 0.0)]
    lever_arm: f64,
    /// Switch off sensor noise.
    #[arg(long)]
    no_noise: bool,
}

impl SensorArgs {
    pub fn params(&self) -> SensorParams {
        SensorParams {
            noise: !self.no_noise,
            gyro_bias: self.gyro_bias,
            gyro_bias_rw: self.gyro_bias_rw,
            lever_arm: self.lever_arm,
            ..Default::default()
        }
    }
}
