//! `tworotor._native`: the core (estimators, CRA design, closed-loop simulation) and the native
//! FMI master as a Python extension module; `python/tworotor/__init__.py` is its public face.
//!
//! Every function validates its arguments through the core's constructors (a bad value is a
//! `ValueError` naming the parameter and its limit, as the CLI prints it), runs the core with
//! the GIL released, and hands back numpy arrays that own the result (no copy back). A panic
//! never unwinds into the interpreter: PyO3 turns it into an exception at the boundary.

mod batch;
mod convert;
mod cosim;
mod design;
mod estimate;
mod identify;
mod metrics;
mod params;
mod scenario;
mod simulate;

use pyo3::prelude::*;

pyo3::create_exception!(
    tworotor,
    FmiError,
    pyo3::exceptions::PyRuntimeError,
    "An FMU could not be loaded or a co-simulation call failed (the message names the file, function or instance)."
);

#[pymodule]
#[pyo3(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FmiError", m.py().get_type::<FmiError>())?;
    m.add("TS_PAPER", tworotor_core::TS_PAPER)?;
    m.add("RUN_COLUMNS", tworotor_io::csv::RUN_HEADER.to_vec())?;
    m.add_function(wrap_pyfunction!(estimate::estimate, m)?)?;
    m.add_function(wrap_pyfunction!(design::design, m)?)?;
    m.add_function(wrap_pyfunction!(design::analyze, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identify, m)?)?;
    m.add_function(wrap_pyfunction!(cosim::cosim, m)?)?;
    m.add_function(wrap_pyfunction!(cosim::variables, m)?)?;
    m.add_function(wrap_pyfunction!(cosim::clear_cache, m)?)?;
    m.add("METRICS", metrics::NAMES.to_vec())?;
    m.add_function(wrap_pyfunction!(scenario::scenario, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::reference, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::sweep_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::step_metrics_py, m)?)?;
    m.add_class::<batch::SweepPlan>()?;
    Ok(())
}
