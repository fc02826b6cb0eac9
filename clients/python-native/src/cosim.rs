//! `cosim` and `variables`: the native FMI master (`tworotor cosim`'s entry points: `Fmu::load`,
//! `Instance::new`, `master::Master`, `master::load_ssp`) from Python, with the loaded FMUs
//! cached per process so that a sweep unpacks and loads each FMU once.

use crate::convert::fmi_err;
use numpy::PyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;
use tworotor_core::scenario::Scenario;
use tworotor_fmi::master::{self, Inputs, Master};
use tworotor_fmi::{FmiError, Fmu, Instance};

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

/// The reference: a scenario name, or a table (column names after `t`, rows `[t, ...]`).
#[derive(Debug, FromPyObject)]
pub enum Reference {
    Name(String),
    Table(Vec<String>, Vec<Vec<f64>>),
}

fn inputs(r: Reference) -> PyResult<Inputs> {
    match r {
        Reference::Name(s) if crate::scenario::is_reference(&s) => Scenario::parse(&s, 1)
            .map(Inputs::Scenario)
            .map_err(crate::convert::config_err),
        Reference::Name(s) => Err(PyValueError::new_err(format!(
            "scenario '{s}': expected step:X, paper-steps or a table (a DataFrame or CSV path with column t)"
        ))),
        Reference::Table(names, rows) => {
            if let Some((i, r)) = rows
                .iter()
                .enumerate()
                .find(|(_, r)| r.len() != names.len() + 1 || r.iter().any(|v| !v.is_finite()))
            {
                return Err(PyValueError::new_err(format!(
                    "scenario table row {i}: {} values, expected {} finite numbers (t and {})",
                    r.len(),
                    names.len() + 1,
                    names.join(", ")
                )));
            }
            Ok(Inputs::Table { names, rows })
        }
    }
}

/// Builds the master as `tworotor cosim` does: an SSP, or controller and plant connected by
/// name (or by `connect` only, when given).
fn build(
    controller: Option<PathBuf>,
    plant: Option<PathBuf>,
    ssp: Option<PathBuf>,
    connect: &[(String, String)],
) -> Result<(Master, Vec<Arc<Fmu>>), FmiError> {
    let (mut m, fmus) = match (ssp, controller, plant) {
        (Some(sys), None, None) => {
            let s = master::load_ssp(&sys)?;
            (s.master, s.fmus)
        }
        (None, Some(c), Some(p)) => {
            let (cf, pf) = (load(&c)?, load(&p)?);
            let comps = vec![
                Instance::new(&cf, "controller")?,
                Instance::new(&pf, "plant")?,
            ];
            let mut m = Master::new(comps)?;
            if connect.is_empty() {
                m.connect_by_name()?;
            }
            (m, vec![cf, pf])
        }
        _ => {
            return Err(FmiError::Other(
                "give ssp=, or both controller= and plant=".into(),
            ));
        }
    };
    for (f, t) in connect {
        m.connect(f, t)?;
    }
    Ok((m, fmus))
}

/// One co-simulation from 0 to `stop` in steps of `step`; returns the column names (`time`,
/// then `<instance>.<variable>` of every Real output; the other types are not returned) and the
/// rows (one at t = 0 and one after each communication point), as `tworotor cosim --out`
/// writes those columns. An FMU that ends the simulation early stops the rows there, with a
/// RuntimeWarning naming it.
#[pyfunction]
#[pyo3(signature = (controller = None, plant = None, *, ssp = None, scenario = Reference::Name("paper-steps".into()),
    stop, step = tworotor_core::TS_PAPER, connect = Vec::new(), set = Vec::new()))]
#[allow(clippy::too_many_arguments)]
pub fn cosim<'py>(
    py: Python<'py>,
    controller: Option<PathBuf>,
    plant: Option<PathBuf>,
    ssp: Option<PathBuf>,
    scenario: Reference,
    stop: f64,
    step: f64,
    connect: Vec<(String, String)>,
    set: Vec<(String, String)>,
) -> PyResult<(Vec<String>, Bound<'py, PyArray2<f64>>)> {
    if !(stop.is_finite() && stop > 0.0 && step.is_finite() && step > 0.0) {
        return Err(PyValueError::new_err(format!(
            "stop = {stop} and step = {step}: both must be positive"
        )));
    }
    let n = (stop / step).ceil();
    if n > 1e8 {
        return Err(PyValueError::new_err(format!(
            "stop / step = {n:.3e} communication points: at most 1e8"
        )));
    }
    let inputs = inputs(scenario)?;
    let (names, width, data, end) = py
        .detach(|| -> Result<_, FmiError> {
            let (mut m, _fmus) = build(controller, plant, ssp, &connect)?;
            m.drive_unconnected(&inputs)?;
            for (lhs, v) in &set {
                let (inst, var) = lhs.split_once('.').ok_or_else(|| {
                    FmiError::Other(format!("set {lhs}: expected instance.variable"))
                })?;
                m.component_mut(inst)?.set_from_str(var, v)?;
            }
            let mut names = vec!["time".to_string()];
            names.extend(m.output_names());
            let width = names.len();
            let mut data = Vec::with_capacity((n as usize + 1) * width);
            // Exactly to `stop` (a shorter last step off the grid), as `tworotor cosim` runs.
            let end = m.run_until(
                &inputs,
                0.0,
                stop,
                step,
                |t, v, _| {
                    data.push(t);
                    data.extend_from_slice(v);
                    Ok(())
                },
                |_| {},
            )?;
            Ok((names, width, data, end))
        })
        .map_err(fmi_err)?;
    if let master::RunEnd::Terminated { instance, time } = end {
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
