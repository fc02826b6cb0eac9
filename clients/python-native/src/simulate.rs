//! `simulate`: the closed loop of `tworotor simulate` (plant, sensors, estimator, controller at
//! Ts; on a rig model with `model=`, as `--model`), its run columns as arrays and its `--json`
//! metrics.

use crate::convert::{config_err, json_to_py};
use crate::estimate::filter_config;
use numpy::PyArray1;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains, Limits, Structure};
use tworotor_core::metrics::{performance_index, rms};
use tworotor_core::plant::RigParams;
use tworotor_core::scenario::Scenario;
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::{SimConfig, scenario_metrics, simulate as run};

/// The run columns, in the CLI's CSV order.
pub const COLUMNS: [&str; 9] = [
    "t",
    "theta_ref",
    "theta",
    "theta_hat",
    "y_a",
    "y_g",
    "u",
    "u_R",
    "u_L",
];

/// Gains from `None` (the paper's hardware gains), "b2,b1,b0" or a sequence of three numbers.
fn gains(g: Option<&Bound<'_, PyAny>>) -> PyResult<Gains> {
    let Some(g) = g else {
        return Ok(Gains::default());
    };
    if let Ok(s) = g.extract::<String>() {
        return Gains::parse_list(&s).map_err(config_err);
    }
    let b: Vec<f64> = g.extract().map_err(|_| {
        PyTypeError::new_err("gains: expected \"b2,b1,b0\" or a sequence of three numbers")
    })?;
    match b[..] {
        [b2, b1, b0] => Gains::from_b(b2, b1, b0).map_err(config_err),
        _ => Err(PyValueError::new_err(format!(
            "gains: expected three numbers b2,b1,b0, got {}",
            b.len()
        ))),
    }
}

/// Runs the closed loop; returns (columns as a dict of arrays, the CLI's `--json` metrics).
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
    let mut rig = RigParams::default();
    if nonlinear {
        rig = rig.with_nonlinear_effects();
    }
    let mut sensors = SensorParams {
        noise,
        gyro_bias,
        gyro_bias_rw,
        lever_arm,
        ..Default::default()
    };
    let mut limits = Limits::default();
    if let Some(m) = crate::identify::model_arg(model.as_ref())? {
        if nonlinear {
            return Err(PyValueError::new_err(
                "nonlinear and model: the model says which effects are on",
            ));
        }
        m.check_period(ts).map_err(config_err)?;
        rig = m.rig_params();
        sensors = m.sensor_params(sensors);
        limits.u_nom = m.u_nom;
    }
    let cfg = SimConfig {
        rig,
        sensors,
        law: LawConfig {
            filter: filter_config(filter, a_c, q, r_a, r_g, q_bias)?,
            controller: ControllerConfig {
                gains: self::gains(gains)?,
                structure: Structure::parse(structure).map_err(config_err)?,
                limits,
            },
            ts,
        },
        scenario: Scenario::parse(scenario, seed).map_err(config_err)?,
        duration,
        seed,
    };
    let (cols, summary) = py
        .detach(|| -> Result<_, tworotor_core::ConfigError> {
            let s = run(&cfg)?;
            let mut cols: Vec<Vec<f64>> = COLUMNS
                .iter()
                .map(|_| Vec::with_capacity(s.len()))
                .collect();
            for x in &s {
                let row = [
                    x.t,
                    x.theta_ref,
                    x.theta,
                    x.theta_hat,
                    x.y_a,
                    x.y_g,
                    x.u,
                    x.u_r,
                    x.u_l,
                ];
                for (c, v) in cols.iter_mut().zip(row) {
                    c.push(v);
                }
            }
            let (th, tr) = (&cols[3], &cols[2]);
            let max_u = s.iter().map(|x| x.u.abs()).fold(0.0, f64::max);
            let summary = serde_json::json!({
                "n": s.len(), "ts": ts, "steps": scenario_metrics(&cfg.scenario, &s),
                "estimation": { "P": performance_index(th, tr), "rms": rms(th, tr) },
                "max_abs_u": max_u,
            });
            Ok((cols, summary))
        })
        .map_err(config_err)?;
    let d = PyDict::new(py);
    for (name, c) in COLUMNS.iter().zip(cols) {
        d.set_item(name, PyArray1::from_vec(py, c))?;
    }
    Ok((d, json_to_py(py, &summary)?))
}
