//! The core's reference scenarios (`step:X`, the paper's steps) for Python: what a scenario is
//! (its steps and natural length) and its reference at given times, so that no client types
//! the paper's step list again.

use crate::convert::config_err;
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tworotor_core::scenario::Scenario;

/// Whether `name` names a reference scenario (the others, `handshake`, move the bar by hand and
/// drive no `theta_ref`).
pub fn is_reference(name: &str) -> bool {
    name == "paper-steps" || name.starts_with("step:")
}

/// The reference scenario `name`, or a `ValueError` naming what is expected.
pub fn parse(name: &str) -> PyResult<Scenario> {
    if !is_reference(name.trim()) {
        return Err(PyValueError::new_err(format!(
            "unknown scenario '{name}': expected step:X or paper-steps"
        )));
    }
    Scenario::parse(name.trim(), 1).map_err(config_err)
}

/// A reference scenario: `name`, `duration` (its natural length, s) and `steps`, each change of
/// the reference as (time s, from deg, to deg).
#[pyfunction]
pub fn scenario<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let s = parse(name)?;
    let d = PyDict::new(py);
    d.set_item("name", name.trim())?;
    d.set_item("duration", s.default_duration())?;
    d.set_item("steps", s.steps())?;
    Ok(d)
}

/// theta_ref (deg) of the scenario `name` at the times `t` (s).
#[pyfunction]
pub fn reference<'py>(
    py: Python<'py>,
    name: &str,
    t: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let s = parse(name)?;
    let out: Vec<f64> = t.as_array().iter().map(|&t| s.reference(t)).collect();
    Ok(PyArray1::from_vec(py, out))
}
