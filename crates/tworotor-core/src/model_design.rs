//! CRA design on a rig model: the gains for the model's linear part (`cra::design` on
//! [`RigModel::linear_part`]), and how far the terms beyond it move the step, found by flying
//! the design in the sampled closed loop twice, on the linear part and on the whole model.

use super::controller::{Gains, Structure};
use super::cra::{self, Design, Mode};
use super::predict::noise_free;
use super::rig_model::RigModel;
use super::scenario::Scenario;
use super::sim::{scenario_metrics, simulate};
use super::{ConfigError, TS_PAPER};

/// The step the comparison flies (deg).
pub const STEP_DEG: f64 = 15.0;

/// The step's overshoot in the sampled loop (noise off), on the linear part and on the model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Shift {
    /// The structure flown.
    pub structure: &'static str,
    /// Overshoot on the linear part (%).
    pub linear_pct: f64,
    /// Overshoot on the whole model (%).
    pub model_pct: f64,
    /// model_pct - linear_pct (percentage points).
    pub shift_pts: f64,
}

/// A design on a model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModelDesign {
    /// The CRA design for the linear part.
    pub design: Design,
    /// For each structure, what the nonlinear terms do to the step (empty when the model has
    /// none).
    pub nonlinear: Vec<Shift>,
}

/// The overshoot of a `STEP_DEG` step with gains `g` in `structure` on `model`, flown at the
/// model's period with noise-free sensors (the encoder still quantizes, the gyro keeps the
/// model's bias).
pub fn step_overshoot(
    model: &RigModel,
    g: Gains,
    structure: Structure,
) -> Result<f64, ConfigError> {
    let ts = if model.delay > 0 { model.ts } else { TS_PAPER };
    let scenario = Scenario::Step {
        amplitude: STEP_DEG,
        t_step: 1.0,
    };
    let cfg = noise_free(model, g, structure, ts, scenario, 16.0);
    let s = simulate(&cfg)?;
    Ok(scenario_metrics(&cfg.scenario, &s)
        .first()
        .map_or(f64::NAN, |m| m.overshoot_pct))
}

/// CRA design for the model's linear part at `alpha1`, with the nonlinear terms' shift of the
/// overshoot when the model has any.
pub fn design(model: &RigModel, alpha1: f64, mode: Mode) -> Result<ModelDesign, ConfigError> {
    model.validate()?;
    let lin = model.linear_part();
    let design = cra::design(&lin.rig_params(), alpha1, mode)?;
    let mut nonlinear = Vec::new();
    if model.has_nonlinear_terms() {
        for (name, s) in [("pi-d", Structure::PiD), ("i-pd", Structure::IPd)] {
            let g = design.analysis.gains;
            let linear_pct = step_overshoot(&lin, g, s)?;
            let model_pct = step_overshoot(model, g, s)?;
            nonlinear.push(Shift {
                structure: name,
                linear_pct,
                model_pct,
                shift_pts: model_pct - linear_pct,
            });
        }
    }
    Ok(ModelDesign { design, nonlinear })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table2_has_no_shift_and_its_design_is_the_default() {
        let d = design(&RigModel::default(), 2.6, Mode::Ratios).expect("design");
        let plain =
            cra::design(&crate::plant::RigParams::default(), 2.6, Mode::Ratios).expect("cra");
        let (a, b) = (d.design.analysis.gains, plain.analysis.gains);
        assert!(
            (a.kd - b.kd).abs() < 1e-9 && (a.kp - b.kp).abs() < 1e-9 && (a.ki - b.ki).abs() < 1e-9
        );
        assert!(d.nonlinear.is_empty());
    }

    #[test]
    fn friction_lowers_the_overshoot() {
        let m = RigModel {
            coulomb: 20.0,
            ..Default::default()
        };
        let d = design(&m, 2.6, Mode::Ratios).expect("design");
        let s = d.nonlinear[0];
        assert!(s.shift_pts < -1.0, "{s:?}");
        assert!((s.model_pct - s.linear_pct - s.shift_pts).abs() < 1e-12);
    }
}
