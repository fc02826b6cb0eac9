//! `design` and `analyze`: CRA gains (for a rig model's linear part with `model=`) and the
//! analysis of a gain set, as the dicts of `tworotor design --json` (the core's `DesignSummary`
//! and `AnalysisSummary`; with a model, also its nonlinear terms' shift of the overshoot).

use crate::convert::{config_err, json_to_py};
use pyo3::prelude::*;
use tworotor_core::controller::Gains;
use tworotor_core::cra::{self, AnalysisSummary, DesignSummary, Mode};
use tworotor_core::plant::RigParams;

/// The CRA design for `alpha1` (eq. 17's ratios, or `tau` imposed with alpha_1 and alpha_2).
#[pyfunction]
#[pyo3(signature = (alpha1 = 2.6, tau = None, model = None))]
pub fn design<'py>(
    py: Python<'py>,
    alpha1: f64,
    tau: Option<f64>,
    model: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mode = tau.map_or(Mode::Ratios, Mode::Tau);
    let model = crate::identify::model_arg(model.as_ref())?;
    // Without a model, Table 2's parameters as always; with one, `design --model`.
    let (d, nonlinear) = match model {
        None => (
            py.detach(|| cra::design(&RigParams::default(), alpha1, mode))
                .map_err(config_err)?,
            None,
        ),
        Some(m) => {
            let md = py
                .detach(|| tworotor_core::model_design::design(&m, alpha1, mode))
                .map_err(config_err)?;
            (md.design, Some(md.nonlinear))
        }
    };
    let mut v = serde_json::to_value(DesignSummary::from(&d)).unwrap_or_default();
    if let (Some(o), Some(n)) = (v.as_object_mut(), nonlinear) {
        o.insert(
            "nonlinear".into(),
            serde_json::to_value(n).unwrap_or_default(),
        );
    }
    json_to_py(py, &v)
}

/// The closed loop of the gains kd, kp, ki.
#[pyfunction]
pub fn analyze(py: Python<'_>, kd: f64, kp: f64, ki: f64) -> PyResult<Bound<'_, PyAny>> {
    let g = Gains::new(kd, kp, ki).map_err(config_err)?;
    let a = py.detach(|| cra::analyze(&RigParams::default(), &g));
    json_to_py(
        py,
        &serde_json::to_value(AnalysisSummary::from(&a)).unwrap_or_default(),
    )
}
