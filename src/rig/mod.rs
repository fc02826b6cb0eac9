//! The rig interface that the server's control loop drives, and the built-in simulated rig.
//!
//! A rig is read once per period (sensors at t_k) and then commanded (the PWM pair held until the
//! next period). Later rigs (a plant FMU, the serial hardware link) implement the same trait.

use crate::core::plant::RigParams;
use crate::core::sensors::SensorParams;
use crate::core::{ConfigError, sim};

/// One period's sensor readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigReading {
    /// Rig time (s).
    pub t: f64,
    /// Accelerometer inclination (deg).
    pub y_a: f64,
    /// Gyro (deg/s).
    pub y_g: f64,
    /// Encoder angle (deg).
    pub theta: f64,
}

/// A rig failure: the link is down or the data cannot be trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigError {
    #[error("rig link down: {0}")]
    LinkDown(String),
}

/// What the control loop needs from a rig.
pub trait Rig: Send {
    /// A short description ("sim", "fmu:PATH", "serial:DEV").
    fn name(&self) -> String;
    /// Sensor readings at the current instant.
    fn read(&mut self) -> Result<RigReading, RigError>;
    /// Holds this PWM pair over the next period.
    fn command(&mut self, u_r: f64, u_l: f64) -> Result<(), RigError>;
    /// The PWM of a motor in its safe state (off).
    fn safe_pwm(&self) -> f64;
    /// The PWM range a motor accepts.
    fn pwm_range(&self) -> (f64, f64);
    /// The operating point u_nom.
    fn u_nom(&self) -> f64;
}

/// The core's plant and sensors as a rig, advanced one period per command.
#[derive(Debug)]
pub struct SimRig {
    inner: sim::SimRig,
    params: RigParams,
    k: u64,
    ts: f64,
}

impl SimRig {
    /// A simulated rig at rest at theta = 0, with the paper's sensor noise.
    pub fn new(
        params: RigParams,
        sensors: SensorParams,
        ts: f64,
        seed: u64,
    ) -> Result<Self, ConfigError> {
        Ok(SimRig {
            inner: sim::SimRig::new(params, sensors, ts, seed)?,
            params,
            k: 0,
            ts,
        })
    }
}

impl Rig for SimRig {
    fn name(&self) -> String {
        "sim".into()
    }

    fn read(&mut self) -> Result<RigReading, RigError> {
        let r = self.inner.read();
        Ok(RigReading {
            t: self.k as f64 * self.ts,
            y_a: r.y_a,
            y_g: r.y_g,
            theta: r.theta_enc,
        })
    }

    fn command(&mut self, u_r: f64, u_l: f64) -> Result<(), RigError> {
        self.inner.apply(u_r, u_l);
        self.k += 1;
        Ok(())
    }

    fn safe_pwm(&self) -> f64 {
        self.params.pwm_min
    }

    fn pwm_range(&self) -> (f64, f64) {
        (self.params.pwm_min, self.params.pwm_max)
    }

    fn u_nom(&self) -> f64 {
        self.params.u_nom
    }
}
