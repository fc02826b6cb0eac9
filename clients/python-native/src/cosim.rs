//! `cosim` and `variables`: the native FMI master from Python. `cosim` builds the same
//! `tworotor_fmi::CosimPlan` as `tworotor cosim` (one set of rules for scenario names,
//! connections and parameter values), with the loaded FMUs cached per process so that a sweep
//! unpacks and loads each FMU once.

use crate::convert::fmi_err;
use numpy::PyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;
use tworotor_fmi::cosim::{Reference, System};
use tworotor_fmi::master::{Inputs, RunEnd};
use tworotor_fmi::{CosimError, CosimPlan, FmiError, Fmu};

/// (canonical path, modification time, size): a rewritten file is loaded afresh.
type Key = (PathBuf, Option<SystemTime>, u64);

static CACHE: Mutex<Option<HashMap<Key, Arc<Fmu>>>> = Mutex::new(None);

fn key(path: &Path) -> Result<Key, FmiError> {
    let file = |e: std::io::Error| FmiError::File {
        path: path.into(),
        msg: e.to_string(),
    };
    let canon = std::fs::canonicalize(path).map_err(file)?;
    let meta = std::fs::metadata(&canon).map_err(file)?;
    Ok((canon, meta.modified().ok(), meta.len()))
}

/// The loaded FMU at `path`, unpacked and loaded on first use in this process.
pub(crate) fn load(path: &Path) -> Result<Arc<Fmu>, FmiError> {
    let k = key(path)?;
    if let Some(f) = CACHE
        .lock()
        .map_err(|_| FmiError::Other("the FMU cache lock is poisoned".into()))?
        .get_or_insert_with(HashMap::new)
        .get(&k)
    {
        return Ok(f.clone());
    }
    // Loaded outside the lock; two threads racing on one path keep the second load.
    let f = Fmu::load(path)?;
    if let Ok(mut c) = CACHE.lock() {
        c.get_or_insert_with(HashMap::new).insert(k, f.clone());
    }
    Ok(f)
}

/// Unloads every cached FMU (their unpacked directories are removed); `tworotor` calls it at
/// interpreter exit.
#[pyfunction]
pub fn clear_cache() {
    if let Ok(mut c) = CACHE.lock() {
        *c = None;
    }
}

/// A variable: (name, type, causality, variability, start or None).
type VarRow = (String, String, String, String, Option<String>);

/// The variables of the FMU at `path`.
#[pyfunction]
pub fn variables(py: Python<'_>, path: PathBuf) -> PyResult<Vec<VarRow>> {
    let f = py.detach(|| load(&path)).map_err(fmi_err)?;
    Ok(f.md
        .variables
        .iter()
        .map(|v| {
            (
                v.name.clone(),
                format!("{:?}", v.ty),
                v.causality.clone(),
                v.variability.clone(),
                v.start.clone(),
            )
        })
        .collect())
}

/// The reference: a scenario name or CSV path, or a table (column names after `t`, rows
/// `[t, ...]`).
#[derive(Debug, FromPyObject)]
pub enum ScenarioArg {
    Name(String),
    Table(Vec<String>, Vec<Vec<f64>>),
}

/// A plan error as Python sees it: a malformed argument is a `ValueError`, what the FMUs
/// answer (an unknown name, a failed call) is `tworotor.FmiError`.
fn plan_err(e: CosimError) -> PyErr {
    match e {
        CosimError::Arg(msg) => PyValueError::new_err(msg),
        CosimError::Name(e) | CosimError::Fmi(e) => fmi_err(e),
    }
}

/// One co-simulation from 0 to `stop` in steps of `step`; returns the column names (`time`,
/// then `<instance>.<variable>` of every Real output; the other types are not returned) and the
/// rows (one at t = 0 and one after each communication point), as `tworotor cosim --out`
/// writes those columns. An FMU that ends the simulation early stops the rows there, with a
/// RuntimeWarning naming it.
#[pyfunction]
#[pyo3(signature = (controller = None, plant = None, *, ssp = None, scenario = ScenarioArg::Name("paper-steps".into()),
    stop, step = tworotor_core::TS_PAPER, connect = Vec::new(), set = Vec::new()))]
#[allow(clippy::too_many_arguments)]
pub fn cosim<'py>(
    py: Python<'py>,
    controller: Option<PathBuf>,
    plant: Option<PathBuf>,
    ssp: Option<PathBuf>,
    scenario: ScenarioArg,
    stop: f64,
    step: f64,
    connect: Vec<String>,
    set: Vec<(String, String)>,
) -> PyResult<(Vec<String>, Bound<'py, PyArray2<f64>>)> {
    let system = match (ssp, controller, plant) {
        (Some(sys), None, None) => System::Ssp(sys),
        (None, Some(c), Some(p)) => {
            System::Fmus(vec![("controller".into(), c), ("plant".into(), p)])
        }
        _ => {
            return Err(fmi_err(FmiError::Other(
                "give ssp=, or both controller= and plant=".into(),
            )));
        }
    };
    let n = (stop / step).ceil();
    if n > 1e8 {
        return Err(PyValueError::new_err(format!(
            "stop / step = {n:.3e} communication points: at most 1e8"
        )));
    }
    let reference = match scenario {
        ScenarioArg::Name(s) => Reference::Named(s),
        ScenarioArg::Table(names, rows) => {
            Reference::Inputs(Inputs::table(names, rows).map_err(PyValueError::new_err)?)
        }
    };
    let plan = CosimPlan {
        system,
        connect,
        set,
        reference: Some(reference),
        stop,
        step,
    };
    let (names, width, data, end) = py
        .detach(|| -> Result<_, CosimError> {
            let mut c = plan.build(&load)?;
            let mut names = vec!["time".to_string()];
            names.extend(c.master.output_names());
            let width = names.len();
            let mut data = Vec::with_capacity((c.steps() as usize + 1) * width);
            let end = c.run(
                |t, v, _| {
                    data.push(t);
                    data.extend_from_slice(v);
                    Ok(())
                },
                |_| {},
            )?;
            Ok((names, width, data, end))
        })
        .map_err(plan_err)?;
    if let RunEnd::Terminated { instance, time } = end {
        let msg = format!(
            "instance '{instance}' ended the simulation at t = {time}; the rows stop there"
        )
        .replace('\0', " ");
        let msg = std::ffi::CString::new(msg).unwrap_or_default();
        PyErr::warn(
            py,
            py.get_type::<pyo3::exceptions::PyRuntimeWarning>().as_any(),
            &msg,
            1,
        )?;
    }
    let rows = data.len() / width;
    let a = numpy::ndarray::Array2::from_shape_vec((rows, width), data)
        .map_err(|e| PyValueError::new_err(format!("output shape: {e}")))?;
    Ok((names, PyArray2::from_owned_array(py, a)))
}
