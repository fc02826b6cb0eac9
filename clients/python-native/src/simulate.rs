//! `simulate`: the closed loop of `tworotor simulate` (the core's `SimOptions`, built from the
//! same names and defaults as the CLI's flags; on a rig model with `model=`, as `--model`), its
//! run columns as arrays and its `--json` summary (`RunSummary`).

use crate::convert::{config_err, json_to_py};
use crate::estimate::filter_config;
use numpy::PyArray1;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tworotor_core::controller::{Gains, Structure};
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::{RunSummary, SimOptions, simulate as run};
use tworotor_io::csv::{RUN_HEADER, run_row};

/// Gains from `None` (the paper's hardware gains), "kd,kp,ki" or a sequence of three numbers.
fn gains(g: Option<&Bound<'_, PyAny>>) -> PyResult<Gains> {
    let Some(g) = g else {
        return Ok(Gains::default());
    };
    if let Ok(s) = g.extract::<String>() {
        return Gains::parse_list(&s).map_err(config_err);
    }
    let b: Vec<f64> = g.extract().map_err(|_| {
        PyTypeError::new_err("gains: expected \"kd,kp,ki\" or a sequence of three numbers")
    })?;
    match b[..] {
        [kd, kp, ki] => Gains::new(kd, kp, ki).map_err(config_err),
        _ => Err(PyValueError::new_err(format!(
            "gains: expected three numbers kd,kp,ki, got {}",
            b.len()
        ))),
    }
}

/// Runs the closed loop; returns (columns as a dict of arrays, the CLI's `--json` summary).
#[pyfunction]
#[pyo3(signature = (scenario = "step:15", *, filter = "cf", a_c = None, q = None, r_a = None,
    r_g = None, q_bias = None, gains = None, structure = "pi-d", nonlinear = false,
    gyro_bias = 0.0, gyro_bias_rw = 0.0, lever_arm = 0.0, noise = true,
    ts = tworotor_core::TS_PAPER, duration = None, seed = 1, model = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    scenario: &str,
    filter: &str,
    a_c: Option<f64>,
    q: Option<f64>,
    r_a: Option<f64>,
    r_g: Option<f64>,
    q_bias: Option<f64>,
    gains: Option<&Bound<'py, PyAny>>,
    structure: &str,
    nonlinear: bool,
    gyro_bias: f64,
    gyro_bias_rw: f64,
    lever_arm: f64,
    noise: bool,
    ts: f64,
    duration: Option<f64>,
    seed: u64,
    model: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyAny>)> {
    let opts = SimOptions {
        scenario: scenario.to_string(),
        filter: filter_config(filter, a_c, q, r_a, r_g, q_bias)?,
        gains: self::gains(gains)?,
        structure: Structure::parse(structure).map_err(config_err)?,
        nonlinear,
        model: crate::identify::model_arg(model.as_ref())?,
        sensors: SensorParams {
            noise,
            gyro_bias,
            gyro_bias_rw,
            lever_arm,
            ..Default::default()
        },
        ts,
        duration,
        seed,
    };
    let cfg = opts.config().map_err(config_err)?;
    let (cols, summary) = py
        .detach(|| -> Result<_, tworotor_core::ConfigError> {
            let s = run(&cfg)?;
            let mut cols: Vec<Vec<f64>> = RUN_HEADER
                .iter()
                .map(|_| Vec::with_capacity(s.len()))
                .collect();
            for x in &s {
                for (c, v) in cols.iter_mut().zip(run_row(x)) {
                    c.push(v);
                }
            }
            Ok((cols, RunSummary::of(&cfg, &s)))
        })
        .map_err(config_err)?;
    let d = PyDict::new(py);
    for (name, c) in RUN_HEADER.iter().zip(cols) {
        d.set_item(name, PyArray1::from_vec(py, c))?;
    }
    let summary = serde_json::to_value(summary).unwrap_or_default();
    Ok((d, json_to_py(py, &summary)?))
}
