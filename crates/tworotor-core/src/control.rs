//! The control law of Fig. 4 as one unit: estimator then controller, once per period Ts. This is
//! what the controller FMU, the server's loop and the simulator all run.

use super::controller::{ControlOutput, Controller, ControllerConfig};
use super::estimator::{Estimate, Estimator, Filter, FilterConfig, FilterKind};
use super::{ConfigError, TS_PAPER, sample_period};

/// The full configuration of the control law.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LawConfig {
    /// Estimator.
    pub filter: FilterConfig,
    /// Controller.
    pub controller: ControllerConfig,
    /// Period (s).
    pub ts: f64,
}

impl Default for LawConfig {
    /// The paper's experiment: complementary filter at a_c = 5.3, hardware gains in Fig. 4,
    /// Ts = 24.3 ms.
    fn default() -> Self {
        LawConfig {
            filter: FilterConfig::default_for(FilterKind::Cf),
            controller: ControllerConfig::default(),
            ts: TS_PAPER,
        }
    }
}

/// One period's result.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawOutput {
    /// The estimate after this sample.
    pub est: Estimate,
    /// The command for the next period.
    pub out: ControlOutput,
}

/// Estimator plus controller.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControlLaw {
    cfg: LawConfig,
    filter: Filter,
    controller: Controller,
}

impl ControlLaw {
    /// Builds a validated control law, at rest at zero.
    pub fn new(cfg: LawConfig) -> Result<Self, ConfigError> {
        sample_period(cfg.ts)?;
        Ok(ControlLaw {
            cfg,
            filter: cfg.filter.build(cfg.ts)?,
            controller: Controller::new(cfg.controller, cfg.ts)?,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &LawConfig {
        &self.cfg
    }

    /// The estimator.
    pub fn filter(&self) -> &Filter {
        &self.filter
    }

    /// The estimator, mutably (snapshots, bumpless starts).
    pub fn filter_mut(&mut self) -> &mut Filter {
        &mut self.filter
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller, mutably.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// Switches the estimator bumplessly; a bad configuration leaves everything as it was.
    pub fn set_filter(&mut self, f: FilterConfig) -> Result<(), ConfigError> {
        self.filter.switch_to(f, self.cfg.ts)?;
        self.cfg.filter = f;
        Ok(())
    }

    /// Changes gains, structure or limits bumplessly.
    pub fn set_controller(&mut self, c: ControllerConfig) -> Result<(), ConfigError> {
        self.controller.set_config(c)?;
        self.cfg.controller = c;
        Ok(())
    }

    /// One period: fold in the sensors, then compute the motor command.
    #[inline]
    pub fn step(&mut self, theta_ref: f64, y_a: f64, y_g: f64) -> LawOutput {
        let est = self.filter.update(y_a, y_g);
        let out = self.controller.step(theta_ref, est.theta, est.rate);
        LawOutput { est, out }
    }
}
