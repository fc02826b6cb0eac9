//! The metrics of a sweep point (overshoot, 2 % settling time, IAE, the estimation index P),
//! from the core's `metrics.rs`, and the core's step metrics for Python.
//!
//! A point's step metrics are those of its scenario's FIRST step (0 -> -15 deg at 10 s for
//! `paper-steps`), over that step's window: until the next step, or to the end of the run; P
//! is over the whole run. Both engines of the sweep compute their metrics here.

use numpy::PyReadonlyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tworotor_core::metrics::{StepMetrics, performance_index, step_metrics as core_step_metrics};
use tworotor_core::scenario::Scenario;

/// The metric names, in the order [`of_run`] returns them.
pub const NAMES: [&str; 4] = ["overshoot", "settling", "iae", "P"];

/// (overshoot %, settling s or NaN, IAE deg s) of one step; all NaN without a step.
fn step_row(m: Option<StepMetrics>) -> [f64; 3] {
    m.map_or([f64::NAN; 3], |m| {
        [m.overshoot_pct, m.settling_time.unwrap_or(f64::NAN), m.iae]
    })
}

/// The metrics of one run: samples at the times `t`, the plant's `theta` and the estimator's
/// `theta_hat` at those times, in [`NAMES`] order.
pub fn of_run(sc: &Scenario, t: &[f64], theta: &[f64], theta_hat: &[f64]) -> [f64; 4] {
    let steps = sc.steps();
    let first = steps.first().and_then(|&(t0, from, to)| {
        // The first step's window ends at the next step, or just after the last sample.
        let end = steps
            .get(1)
            .map_or_else(|| t.last().map_or(t0, |l| l + 1e-9), |s| s.0);
        core_step_metrics(t, theta, t0, end, from, to)
    });
    let [overshoot, settling, iae] = step_row(first);
    [
        overshoot,
        settling,
        iae,
        performance_index(theta_hat, theta),
    ]
}

fn same_length(a: &[f64], b: &[f64], what: &str) -> PyResult<()> {
    if a.len() == b.len() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{what}: {} and {} samples; they must have the same length",
            a.len(),
            b.len()
        )))
    }
}

/// The metrics of one run of the scenario `name` (see the module's doc), as a dict.
#[pyfunction]
pub fn sweep_metrics<'py>(
    py: Python<'py>,
    name: &str,
    t: PyReadonlyArray1<'py, f64>,
    theta: PyReadonlyArray1<'py, f64>,
    theta_hat: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = crate::scenario::parse(name)?;
    let (t, y, yh) = (
        t.as_array().to_vec(),
        theta.as_array().to_vec(),
        theta_hat.as_array().to_vec(),
    );
    same_length(&t, &y, "t and theta")?;
    same_length(&y, &yh, "theta and theta_hat")?;
    let d = PyDict::new(py);
    for (k, v) in NAMES.iter().zip(of_run(&sc, &t, &y, &yh)) {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// The core's step metrics of the samples `y` at times `t` in the window [t_step, t_end) for a
/// step `from` -> `to`: a dict of overshoot (%), settling (s, NaN if not settled) and iae
/// (deg s), all NaN for a zero step or an empty window.
#[pyfunction]
#[pyo3(name = "step_metrics")]
pub fn step_metrics_py<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    t_step: f64,
    t_end: f64,
    from: f64,
    to: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (t, y) = (t.as_array().to_vec(), y.as_array().to_vec());
    same_length(&t, &y, "t and y")?;
    let d = PyDict::new(py);
    let row = step_row(core_step_metrics(&t, &y, t_step, t_end, from, to));
    for (k, v) in NAMES.iter().zip(row) {
        d.set_item(k, v)?;
    }
    Ok(d)
}
