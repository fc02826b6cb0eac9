//! `estimate`: one of the core's estimators over arrays of accelerometer angle and gyro rate.

use crate::convert::config_err;
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::borrow::Cow;
use tworotor_core::estimator::{FilterConfig, run_log};

/// A filter configuration from the CLI's options (the core's `FilterConfig::from_options`).
pub fn filter_config(
    filter: &str,
    a_c: Option<f64>,
    q: Option<f64>,
    r_a: Option<f64>,
    r_g: Option<f64>,
    q_bias: Option<f64>,
) -> PyResult<FilterConfig> {
    FilterConfig::from_options(filter, a_c, q, r_a, r_g, q_bias).map_err(config_err)
}

/// The samples of a 1-D float64 array: borrowed when contiguous, copied when strided.
fn samples<'a>(a: &'a PyReadonlyArray1<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().to_vec()),
    }
}

/// theta_hat (deg) of `filter` run over `y_a` (deg) and `y_g` (deg/s) sampled at `ts`.
#[pyfunction]
#[pyo3(signature = (y_a, y_g, filter = "cf", ts = tworotor_core::TS_PAPER, *, a_c = None, q = None, r_a = None, r_g = None, q_bias = None))]
#[allow(clippy::too_many_arguments)]
pub fn estimate<'py>(
    py: Python<'py>,
    y_a: PyReadonlyArray1<'py, f64>,
    y_g: PyReadonlyArray1<'py, f64>,
    filter: &str,
    ts: f64,
    a_c: Option<f64>,
    q: Option<f64>,
    r_a: Option<f64>,
    r_g: Option<f64>,
    q_bias: Option<f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let cfg = filter_config(filter, a_c, q, r_a, r_g, q_bias)?;
    let mut f = cfg.build(ts).map_err(config_err)?;
    let (a, g) = (samples(&y_a), samples(&y_g));
    if a.len() != g.len() {
        return Err(PyValueError::new_err(format!(
            "y_a has {} samples and y_g has {}: they must have the same length",
            a.len(),
            g.len()
        )));
    }
    let theta = py.detach(|| {
        run_log(&mut f, &a, &g)
            .into_iter()
            .map(|e| e.theta)
            .collect::<Vec<f64>>()
    });
    Ok(PyArray1::from_vec(py, theta))
}
