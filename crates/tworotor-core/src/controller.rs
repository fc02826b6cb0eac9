//! The digital attitude controller at period Ts, in the paper's Fig. 4 structure or in I-PD.
//!
//! Gains are kd, kp, ki, C(s) = (kd s^2 + kp s + ki)/s, in every interface (the paper's own
//! names for them are mapped once, in ARCHITECTURE.md, "How we read the paper").
//! - **Fig. 4 ("pi-d")**: u = kp e + ki integral(e) - kd rate, with e = theta_ref - theta_hat and
//!   `rate` the gyro (bias-corrected when the estimator knows the bias). Ignoring the filter the
//!   loop has the PID denominator but the numerator zero s = -ki/kp.
//! - **I-PD ("i-pd")**: u = ki integral(e) - kp theta_hat - kd rate: only the integral sees the
//!   reference, so the linear closed loop is the all-pole polynomial that CRA designs.
//!
//! The integral is held as its contribution to u (i_k = i_{k-1} + ki Ts e_k, backward Euler).
//! A change of gains or structure is bumpless: the integral absorbs the change of the P and D
//! terms at the last inputs (within the output range). Output limits come from the per-motor PWM range: u_R = u_nom + u
//! and u_L = u_nom - u must both lie in [u_min, u_max]. Anti-windup is conditional integration:
//! while u is saturated the integral does not grow in the saturating direction, and it is itself
//! kept within the output range.

use super::{ConfigError, TS_PAPER, check, sample_period};

/// Controller gains, validated: finite and non-negative.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gains {
    /// Proportional gain (PWM per deg).
    pub kp: f64,
    /// Integral gain (PWM per deg s).
    pub ki: f64,
    /// Derivative (gyro) gain (PWM per deg/s).
    pub kd: f64,
}

impl Gains {
    /// The paper's hardware-tuned gains: kd = 0.86, kp = 0.38, ki = 0.3.
    pub const PAPER_HARDWARE: Gains = Gains {
        kp: 0.38,
        ki: 0.3,
        kd: 0.86,
    };

    /// The paper's printed CRA gains (18): kd = 0.2714, kp = 0.94, ki = 1.
    pub const PAPER_CRA_PRINTED: Gains = Gains {
        kp: 0.94,
        ki: 1.0,
        kd: 0.2714,
    };

    /// Gains (kd, kp, ki), the order the CLI, the Python module and `--gains` take them in,
    /// validated.
    pub fn new(kd: f64, kp: f64, ki: f64) -> Result<Self, ConfigError> {
        let g = Gains { kp, ki, kd };
        g.validate()?;
        Ok(g)
    }

    /// Parses "kd,kp,ki", the form the CLI and the Python module take.
    pub fn parse_list(s: &str) -> Result<Self, ConfigError> {
        let v: Vec<&str> = s.split(',').map(str::trim).collect();
        if v.len() != 3 {
            return Err(ConfigError::Invalid(format!(
                "gains '{s}': expected three numbers kd,kp,ki"
            )));
        }
        let mut b = [0.0; 3];
        for (i, x) in v.iter().enumerate() {
            b[i] = x
                .parse()
                .map_err(|_| ConfigError::Invalid(format!("gains '{s}': '{x}' is not a number")))?;
        }
        Gains::new(b[0], b[1], b[2])
    }

    /// Rejects non-finite, negative or absurd gains.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let ok = |v: f64| (0.0..=1e6).contains(&v);
        check("kp", self.kp, ok, "must be in [0, 1e6]")?;
        check("ki", self.ki, ok, "must be in [0, 1e6]")?;
        check("kd", self.kd, ok, "must be in [0, 1e6]")?;
        Ok(())
    }
}

impl Default for Gains {
    fn default() -> Self {
        Gains::PAPER_HARDWARE
    }
}

/// Where the proportional term acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Structure {
    /// The paper's Fig. 4: PI on the error, D on the gyro.
    PiD,
    /// I on the error, P and D on the measurement.
    IPd,
}

impl Structure {
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Structure::PiD => "pi-d",
            Structure::IPd => "i-pd",
        }
    }

    /// Parses a name of [`crate::names::STRUCTURE_NAMES`].
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        crate::names::lookup(&crate::names::STRUCTURE_NAMES, s).ok_or_else(|| {
            ConfigError::Invalid(format!(
                "unknown structure '{s}': expected pi-d (Fig. 4) or i-pd"
            ))
        })
    }

    /// From the FMU's integer code (0 Fig. 4, 1 I-PD).
    pub fn from_code(c: i32) -> Result<Self, ConfigError> {
        match c {
            0 => Ok(Structure::PiD),
            1 => Ok(Structure::IPd),
            _ => Err(ConfigError::Invalid(format!(
                "structure = {c} is out of range: must be 0 (Fig. 4) or 1 (I-PD)"
            ))),
        }
    }
}

/// PWM operating point and range of the motors.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Limits {
    /// Nominal PWM (percent).
    pub u_nom: f64,
    /// Lowest PWM per motor.
    pub u_min: f64,
    /// Highest PWM per motor.
    pub u_max: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            u_nom: 50.0,
            u_min: 0.0,
            u_max: 100.0,
        }
    }
}

impl Limits {
    /// Rejects an empty range or a u_nom outside it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("u_min", self.u_min, |_| true, "")?;
        let lo = self.u_min;
        check(
            "u_max",
            self.u_max,
            |v| v > lo,
            &format!("must be > u_min = {lo}"),
        )?;
        let hi = self.u_max;
        check(
            "u_nom",
            self.u_nom,
            |v| v > lo && v < hi,
            &format!("must be inside (u_min, u_max) = ({lo}, {hi})"),
        )?;
        Ok(())
    }

    /// The range of the differential command u that keeps both motors inside [u_min, u_max].
    pub fn u_range(&self) -> (f64, f64) {
        let hi = (self.u_max - self.u_nom).min(self.u_nom - self.u_min);
        (-hi, hi)
    }
}

/// A validated controller configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControllerConfig {
    /// Gains.
    pub gains: Gains,
    /// Structure.
    pub structure: Structure,
    /// PWM limits.
    pub limits: Limits,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            gains: Gains::PAPER_HARDWARE,
            structure: Structure::PiD,
            limits: Limits::default(),
        }
    }
}

/// One controller output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// Differential command u (PWM).
    pub u: f64,
    /// Right motor PWM u_nom + u.
    pub u_r: f64,
    /// Left motor PWM u_nom - u.
    pub u_l: f64,
    /// The unsaturated command exceeded the limits.
    pub saturated: bool,
    /// An input was not finite (the previous reference or zero error was used).
    pub rejected: bool,
}

/// The controller and its state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Controller {
    cfg: ControllerConfig,
    ts: f64,
    i_term: f64,
    last_ref: f64,
    last_y: f64,
    last_rate: f64,
}

impl Controller {
    /// A controller at period `ts` with a zero integral.
    pub fn new(cfg: ControllerConfig, ts: f64) -> Result<Self, ConfigError> {
        cfg.gains.validate()?;
        cfg.limits.validate()?;
        sample_period(ts)?;
        Ok(Controller {
            cfg,
            ts,
            i_term: 0.0,
            last_ref: 0.0,
            last_y: 0.0,
            last_rate: 0.0,
        })
    }

    /// A controller with the paper's configuration at the paper's Ts.
    pub fn paper() -> Self {
        Controller {
            cfg: ControllerConfig::default(),
            ts: TS_PAPER,
            i_term: 0.0,
            last_ref: 0.0,
            last_y: 0.0,
            last_rate: 0.0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The P and D terms of `cfg` at the last inputs.
    fn pd(&self, cfg: &ControllerConfig) -> f64 {
        let g = &cfg.gains;
        let p = match cfg.structure {
            Structure::PiD => g.kp * (self.last_ref - self.last_y),
            Structure::IPd => -g.kp * self.last_y,
        };
        p - g.kd * self.last_rate
    }

    /// Changes gains, structure or limits without a bump: the integral takes over the change of
    /// the P and D terms at the last inputs, so the next command continues from the last one.
    pub fn set_config(&mut self, cfg: ControllerConfig) -> Result<(), ConfigError> {
        cfg.gains.validate()?;
        cfg.limits.validate()?;
        let shift = self.pd(&self.cfg) - self.pd(&cfg);
        self.cfg = cfg;
        let (lo, hi) = cfg.limits.u_range();
        self.i_term = (self.i_term + shift).clamp(lo, hi);
        Ok(())
    }

    /// The integral's contribution to u.
    pub fn integral(&self) -> f64 {
        self.i_term
    }

    /// Sets the integral's contribution to u (snapshots, bumpless transfer).
    pub fn set_integral(&mut self, i: f64) {
        if i.is_finite() {
            let (lo, hi) = self.cfg.limits.u_range();
            self.i_term = i.clamp(lo, hi);
        }
    }

    /// Clears the integral.
    pub fn reset(&mut self) {
        self.i_term = 0.0;
    }

    /// One control period: reference `theta_ref` (deg), estimate `theta_hat` (deg) and rate
    /// (deg/s). Never fails; a non-finite input is replaced by its last finite value and flagged.
    #[inline]
    pub fn step(&mut self, theta_ref: f64, theta_hat: f64, rate: f64) -> ControlOutput {
        let mut rejected = false;
        let r = if theta_ref.is_finite() {
            self.last_ref = theta_ref;
            theta_ref
        } else {
            rejected = true;
            self.last_ref
        };
        let (y, rate) = if theta_hat.is_finite() && rate.is_finite() {
            self.last_y = theta_hat;
            self.last_rate = rate;
            (theta_hat, rate)
        } else {
            rejected = true;
            (self.last_y, self.last_rate)
        };
        let g = &self.cfg.gains;
        let e = r - y;
        let p = match self.cfg.structure {
            Structure::PiD => g.kp * e,
            Structure::IPd => -g.kp * y,
        };
        let d = -g.kd * rate;
        let (lo, hi) = self.cfg.limits.u_range();
        let i_new = self.i_term + g.ki * self.ts * e;
        let unsat = p + i_new + d;
        // Conditional integration: do not integrate further into a saturated output.
        let winds_up = (unsat > hi && e > 0.0) || (unsat < lo && e < 0.0);
        if !winds_up {
            self.i_term = i_new.clamp(lo, hi);
        }
        let v = p + self.i_term + d;
        let u = v.clamp(lo, hi);
        let lim = &self.cfg.limits;
        ControlOutput {
            u,
            u_r: lim.u_nom + u,
            u_l: lim.u_nom - u,
            saturated: v != u,
            rejected,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pi_d_law_on_the_first_step() {
        let mut c = Controller::paper();
        let out = c.step(10.0, 2.0, 5.0);
        // e = 8: u = 0.38*8 + 0.3*0.0243*8 - 0.86*5
        let want = 0.38 * 8.0 + 0.3 * 0.0243 * 8.0 - 0.86 * 5.0;
        assert!((out.u - want).abs() < 1e-12);
        assert_eq!(out.u_r, 50.0 + want);
        assert_eq!(out.u_l, 50.0 - want);
    }

    #[test]
    fn i_pd_keeps_the_reference_out_of_p() {
        let cfg = ControllerConfig {
            structure: Structure::IPd,
            ..Default::default()
        };
        let mut c = Controller::new(cfg, 0.01).expect("controller");
        let out = c.step(10.0, 2.0, 0.0);
        let want = 0.3 * 0.01 * 8.0 - 0.38 * 2.0;
        assert!((out.u - want).abs() < 1e-12);
    }

    #[test]
    fn output_saturates_and_integral_does_not_wind_up() {
        let mut c = Controller::paper();
        for _ in 0..10_000 {
            let out = c.step(1000.0, 0.0, 0.0);
            assert_eq!(out.u, 50.0);
            assert!(out.saturated);
        }
        // Integral stopped growing once the P term alone saturated: it stays at 0.
        assert_eq!(c.integral(), 0.0);
        // Small error: recovers at once.
        let out = c.step(0.0, 0.0, 0.0);
        assert_eq!(out.u, 0.0);
    }

    #[test]
    fn gain_and_structure_changes_are_bumpless() {
        let mut c = Controller::paper();
        let mut last = 0.0;
        for _ in 0..50 {
            last = c.step(5.0, 1.0, 2.0).u;
        }
        // Change every gain, then the structure: with the same inputs the next command moves
        // only by the new integral increment ki Ts e, not by the P or D difference.
        let mut cfg = *c.config();
        cfg.gains = Gains {
            kp: 1.5,
            ki: 0.8,
            kd: 0.3,
        };
        c.set_config(cfg).expect("config");
        let u = c.step(5.0, 1.0, 2.0).u;
        assert!(
            (u - last - 0.8 * 0.0243 * 4.0).abs() < 1e-12,
            "{last} -> {u}"
        );
        cfg.structure = Structure::IPd;
        c.set_config(cfg).expect("config");
        let u2 = c.step(5.0, 1.0, 2.0).u;
        assert!((u2 - u - 0.8 * 0.0243 * 4.0).abs() < 1e-12, "{u} -> {u2}");
    }

    #[test]
    fn bad_values_are_refused_or_flagged() {
        assert!(
            Gains::new(f64::NAN, 1.0, 1.0)
                .unwrap_err()
                .to_string()
                .contains("kd")
        );
        assert!(
            Gains::new(1.0, -1.0, 1.0)
                .unwrap_err()
                .to_string()
                .contains("kp")
        );
        let lim = Limits {
            u_nom: 0.0,
            ..Default::default()
        };
        assert!(lim.validate().unwrap_err().to_string().contains("u_nom"));
        let mut c = Controller::paper();
        let first = c.step(3.0, 1.0, 0.5);
        let out = c.step(f64::NAN, f64::NAN, 0.0);
        assert!(out.rejected && out.u.is_finite());
        // The last good inputs are held: only the integral advances.
        assert!((out.u - first.u - 0.3 * 0.0243 * 2.0).abs() < 1e-12);
    }
}
