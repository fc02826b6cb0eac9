//! `identify`: the rig model fitted to closed-loop flights (`tworotor identify --log`), and the
//! rig model argument that `simulate` and `design` take (a file path or the model dict).

use crate::convert::json_to_py;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tworotor_core::flight::Flight;
use tworotor_core::oe_fit::{self, FitOptions};
use tworotor_core::rig_model::RigModel;

/// A rig model from a path (str or os.PathLike) of a rig-model.toml, or the `model` dict of an
/// identification. `None`: no model.
pub fn model_arg(m: Option<&Bound<'_, PyAny>>) -> PyResult<Option<RigModel>> {
    let Some(m) = m else { return Ok(None) };
    if m.is_none() {
        return Ok(None);
    }
    if let Ok(d) = m.cast::<PyDict>() {
        let json: String = m
            .py()
            .import("json")?
            .call_method1("dumps", (d,))?
            .extract()?;
        let model: RigModel = serde_json::from_str(&json)
            .map_err(|e| PyValueError::new_err(format!("model: not a rig model dict: {e}")))?;
        model
            .validate()
            .map_err(|e| PyValueError::new_err(format!("model: {e}")))?;
        return Ok(Some(model));
    }
    let path: std::path::PathBuf = m.extract().map_err(|_| {
        PyTypeError::new_err("model: expected the path of a rig-model.toml or a model dict")
    })?;
    tworotor_io::rig_model::read(&path)
        .map(Some)
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

fn column(d: &Bound<'_, PyDict>, name: &str, names: &[&str], required: bool) -> PyResult<Vec<f64>> {
    for n in names {
        if let Some(v) = d.get_item(n)? {
            return v.extract::<Vec<f64>>().map_err(|_| {
                PyTypeError::new_err(format!("flight {name}: column '{n}' is not numbers"))
            });
        }
    }
    if required {
        return Err(PyValueError::new_err(format!(
            "flight {name}: no column '{}' (a flight needs t, theta, y_g, u_R, u_L)",
            names[0]
        )));
    }
    Ok(Vec::new())
}

/// The flights of one argument: a path (read as `identify --log` reads it, armed stretches of
/// a recording export), or a (name, dict of columns) pair.
fn flights_of(item: &Bound<'_, PyAny>) -> PyResult<Vec<Flight>> {
    if let Ok((name, cols)) = item.extract::<(String, Bound<'_, PyDict>)>() {
        let f = Flight {
            t: column(&cols, &name, &["t", "t_s"], true)?,
            theta_ref: column(&cols, &name, &["theta_ref", "theta_ref_deg"], false)?,
            theta: column(&cols, &name, &["theta", "theta_deg"], true)?,
            y_g: column(&cols, &name, &["y_g", "y_g_dps"], true)?,
            u_r: column(&cols, &name, &["u_R", "u_r"], true)?,
            u_l: column(&cols, &name, &["u_L", "u_l"], true)?,
            lines: Vec::new(),
            name,
        };
        return Ok(vec![f]);
    }
    let path: std::path::PathBuf = item.extract().map_err(|_| {
        PyTypeError::new_err("identify: each flight is a path or a DataFrame/mapping of columns")
    })?;
    let log = tworotor_io::flight::read(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
    log.flights()
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Identifies the rig model; returns the identification as a dict (the `--json` object plus
/// the traces and the model file's text).
#[pyfunction]
#[pyo3(signature = (flights, validate = Vec::new(), *, start = None, window = 5.0,
    max_delay = 3, significance = 2.0, effects = None))]
#[allow(clippy::too_many_arguments)]
pub fn identify<'py>(
    py: Python<'py>,
    flights: Vec<Bound<'py, PyAny>>,
    validate: Vec<Bound<'py, PyAny>>,
    start: Option<Bound<'py, PyAny>>,
    window: f64,
    max_delay: u32,
    significance: f64,
    effects: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut fit = Vec::new();
    for f in &flights {
        fit.extend(flights_of(f)?);
    }
    let mut held = Vec::new();
    for f in &validate {
        held.extend(flights_of(f)?);
    }
    let mut opts = FitOptions {
        window_s: window,
        max_delay,
        significance,
        spread: tworotor_io::threads::spread,
        ..FitOptions::default()
    };
    if let Some(m) = model_arg(start.as_ref())? {
        opts.start = m;
    }
    if let Some(e) = effects {
        opts.effects = e;
    }
    let id = py
        .detach(|| oe_fit::identify(&fit, &held, &opts))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let v = serde_json::json!({
        "model": id.model,
        "toml": tworotor_io::rig_model::to_toml(&id.model),
        "parameters": id.estimates,
        "correlations": id.correlations,
        "flights": id.flights,
        "traces": id.traces,
        "starts": id.starts,
        "delays": id.delays,
        "log": id.log,
        "ts": id.ts,
        "window_s": id.window_s,
        "windows": id.windows,
    });
    json_to_py(py, &v)
}
