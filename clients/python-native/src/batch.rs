//! `SweepPlan`: the points of a parameter sweep, run by the native master in one call per
//! batch with the GIL released.
//!
//! A plan is the controller and plant FMUs, the swept parameter names resolved to their
//! variables once, and a pool of closed loops (two instances and a `Master` connected by name,
//! `theta_ref` driven by the scenario). A point takes a loop from the pool, resets its
//! instances (fmi2Reset / fmi3Reset: every variable back to its start value), sets its
//! parameters and runs `Master::run_until`; the loop goes back to the pool after the batch, so a
//! sweep instantiates each FMU once per worker thread, not once per point. Only the rows the
//! metrics need are kept.

use crate::cosim::load;
use crate::params::{GridValue, Target, point_values, resolve};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tworotor_core::scenario::Scenario;
use tworotor_fmi::master::{Inputs, Master, RunEnd};
use tworotor_fmi::{FmiError, Fmu, Value};

/// The instance names, in Gauss-Seidel order (the controller reads the plant at t_k first).
const INSTANCES: [&str; 2] = ["controller", "plant"];

/// Positions of the recorded outputs in the master's row of Real outputs.
#[derive(Debug, Clone, Copy)]
struct Columns {
    theta: usize,
    theta_hat: usize,
    u: usize,
    u_r: usize,
    u_l: usize,
}

/// The rows of one run: after initialization, then after each communication step.
#[derive(Debug, Default)]
struct Trace {
    t: Vec<f64>,
    theta: Vec<f64>,
    theta_hat: Vec<f64>,
    u: Vec<f64>,
    u_r: Vec<f64>,
    u_l: Vec<f64>,
}

impl Trace {
    fn clear(&mut self) {
        for v in [
            &mut self.t,
            &mut self.theta,
            &mut self.theta_hat,
            &mut self.u,
            &mut self.u_r,
            &mut self.u_l,
        ] {
            v.clear();
        }
    }
}

/// One closed loop of the two FMUs; `used` once it has run (its next run resets it first).
#[derive(Debug)]
struct Loop {
    master: Master,
    used: bool,
}

impl Loop {
    fn new(fmus: &[Arc<Fmu>; 2]) -> Result<Loop, FmiError> {
        let comps = vec![
            tworotor_fmi::Instance::new(&fmus[0], INSTANCES[0])?,
            tworotor_fmi::Instance::new(&fmus[1], INSTANCES[1])?,
        ];
        let mut master = Master::new(comps)?;
        master.connect_by_name()?;
        // Any reference scenario drives the same input (theta_ref); each run passes its own.
        master.drive_unconnected(&Inputs::Scenario(Scenario::paper_steps()))?;
        Ok(Loop {
            master,
            used: false,
        })
    }
}

/// A point's communication step and number of steps.
#[derive(Debug, Clone, Copy)]
struct Grid {
    ts: f64,
    n: usize,
}

/// The sweep of two FMUs over the parameters `names`.
#[pyclass(frozen, module = "tworotor._native")]
#[derive(Debug)]
pub struct SweepPlan {
    fmus: [Arc<Fmu>; 2],
    names: Vec<String>,
    targets: Vec<Target>,
    /// The controller's Ts start value, and the target that sets it (if swept).
    ts: f64,
    ts_target: Option<usize>,
    cols: Columns,
    pool: Mutex<Vec<Loop>>,
    /// Loops instantiated so far (each is two FMU instances).
    made: AtomicUsize,
}

fn other(msg: String) -> FmiError {
    FmiError::Other(msg)
}

/// A point's values as `name = value, ...` for an error message.
fn describe(names: &[String], point: &[GridValue]) -> String {
    names
        .iter()
        .zip(point)
        .map(|(n, v)| match v {
            GridValue::Bool(b) => format!("{n} = {b}"),
            GridValue::Int(i) => format!("{n} = {i}"),
            GridValue::Float(x) => format!("{n} = {x}"),
            GridValue::Text(s) => format!("{n} = '{s}'"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl SweepPlan {
    /// The communication step (the point's `controller.Ts`, or its start value) and the number
    /// of whole steps in `stop`.
    fn grid(&self, values: &[Value], stop: f64) -> Result<Grid, String> {
        let ts = match self.ts_target.map(|k| &values[k]) {
            Some(Value::F64(x)) => *x,
            _ => self.ts,
        };
        if !(ts.is_finite() && ts > 0.0) {
            return Err(format!("Ts = {ts}: must be positive"));
        }
        let n = (stop / ts).round();
        if n.is_nan() || n < 1.0 {
            return Err(format!(
                "stop = {stop} s is shorter than one step of {ts} s"
            ));
        }
        if n > 1e8 {
            return Err(format!(
                "stop = {stop} s is {n:e} steps of {ts} s: at most 1e8"
            ));
        }
        Ok(Grid { ts, n: n as usize })
    }

    /// The scenario and the stop time (its natural length when not given).
    fn scenario(name: &str, stop: Option<f64>) -> PyResult<(Scenario, f64)> {
        let sc = crate::scenario::parse(name)?;
        let stop = stop.unwrap_or_else(|| sc.default_duration());
        if !(stop.is_finite() && stop > 0.0) {
            return Err(PyValueError::new_err(format!(
                "stop = {stop}: must be positive"
            )));
        }
        Ok((sc, stop))
    }

    /// Typed values and the grid of every point, or a `ValueError` naming the point and the
    /// problem: all checked before anything runs.
    fn typed(
        &self,
        points: &[Vec<GridValue>],
        stop: f64,
    ) -> PyResult<(Vec<Vec<Value>>, Vec<Grid>)> {
        let fmus = [&*self.fmus[0], &*self.fmus[1]];
        let mut values = Vec::with_capacity(points.len());
        let mut grids = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            let named = |msg: String| {
                PyValueError::new_err(format!("point {i} ({}): {msg}", describe(&self.names, p)))
            };
            let v = point_values(&self.names, &self.targets, &fmus, p).map_err(named)?;
            grids.push(self.grid(&v, stop).map_err(named)?);
            values.push(v);
        }
        Ok((values, grids))
    }

    /// A loop from the pool, or a new one.
    fn take(&self) -> Result<Loop, FmiError> {
        let pooled = self
            .pool
            .lock()
            .map_err(|_| other("the sweep's loop pool lock is poisoned".into()))?
            .pop();
        match pooled {
            Some(lp) => Ok(lp),
            None => {
                self.made.fetch_add(1, Ordering::Relaxed);
                Loop::new(&self.fmus)
            }
        }
    }

    fn give_back(&self, lp: Loop) {
        if let Ok(mut p) = self.pool.lock() {
            p.push(lp);
        }
    }

    /// Runs one point on `lp` into `trace`: reset (if `lp` ran before), set, run.
    fn run_point(
        &self,
        lp: &mut Loop,
        inputs: &Inputs,
        grid: Grid,
        values: &[Value],
        trace: &mut Trace,
    ) -> Result<(), FmiError> {
        if lp.used {
            for name in INSTANCES {
                lp.master.component_mut(name)?.reset()?;
            }
        }
        lp.used = true;
        for (t, v) in self.targets.iter().zip(values) {
            lp.master
                .component_mut(INSTANCES[t.comp])?
                .set_value(t.vr, t.ty, v)?;
        }
        trace.clear();
        let c = self.cols;
        let end = lp.master.run_until(
            inputs,
            0.0,
            grid.n as f64 * grid.ts,
            grid.ts,
            |t, v, _| {
                trace.t.push(t);
                trace.theta.push(v[c.theta]);
                trace.theta_hat.push(v[c.theta_hat]);
                trace.u.push(v[c.u]);
                trace.u_r.push(v[c.u_r]);
                trace.u_l.push(v[c.u_l]);
                Ok(())
            },
            |_| {},
        )?;
        match end {
            RunEnd::Terminated { instance, time } if trace.t.len() < grid.n + 1 => {
                Err(other(format!(
                    "instance '{instance}' ended the simulation at t = {time}, before the point's stop time"
                )))
            }
            _ => Ok(()),
        }
    }

    /// Runs `points` on one loop; a failed point drops the loop (its instances may be in an
    /// error state) and names the point.
    fn run_all(
        &self,
        sc: &Scenario,
        points: &[Vec<GridValue>],
        values: &[Vec<Value>],
        grids: &[Grid],
    ) -> Result<Vec<f64>, FmiError> {
        let inputs = Inputs::Scenario(sc.clone());
        let mut lp = self.take()?;
        let mut trace = Trace::default();
        let mut out = Vec::with_capacity(values.len() * crate::metrics::NAMES.len());
        for (i, (v, &grid)) in values.iter().zip(grids).enumerate() {
            self.run_point(&mut lp, &inputs, grid, v, &mut trace)
                .map_err(|e| {
                    other(format!(
                        "point {i} ({}): {e}",
                        describe(&self.names, &points[i])
                    ))
                })?;
            let n = grid.n;
            out.extend(crate::metrics::of_run(
                sc,
                &trace.t[..n],
                &trace.theta[..n],
                &trace.theta_hat[1..=n],
            ));
        }
        self.give_back(lp);
        Ok(out)
    }
}

/// (instance, variable, value reference, FMI type name, value) of one typed target.
type SetRow = (String, String, u32, String, Py<PyAny>);

/// (instance, unpacked directory, token, model identifier, FMI version, value references).
type ModelRow = (
    String,
    PathBuf,
    String,
    String,
    String,
    HashMap<String, u32>,
);

fn value_to_py(py: Python<'_>, v: &Value) -> PyResult<Py<PyAny>> {
    Ok(match v {
        Value::F64(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::I64(i) => i.into_pyobject(py)?.into_any().unbind(),
        Value::U64(u) => u.into_pyobject(py)?.into_any().unbind(),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Value::Str(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Bin(b) => PyBytes::new(py, b).into_any().unbind(),
    })
}

#[pymethods]
impl SweepPlan {
    /// Loads (or takes from the module's cache) the two FMUs, resolves `params` to their
    /// variables and builds the first loop, so that a bad name or an FMU that does not close
    /// the loop fails here.
    #[new]
    fn new(
        py: Python<'_>,
        controller: PathBuf,
        plant: PathBuf,
        params: Vec<String>,
    ) -> PyResult<Self> {
        let fmus = py
            .detach(|| -> Result<_, FmiError> { Ok([load(&controller)?, load(&plant)?]) })
            .map_err(crate::convert::fmi_err)?;
        let comps = [(INSTANCES[0], &*fmus[0]), (INSTANCES[1], &*fmus[1])];
        let targets = resolve(&params, &comps).map_err(PyValueError::new_err)?;
        let ts = fmus[0]
            .md
            .variable("Ts")
            .and_then(|v| v.start.as_deref())
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(tworotor_core::TS_PAPER);
        let ts_target = targets
            .iter()
            .position(|t| t.comp == 0 && t.variable == "Ts");
        let lp = py
            .detach(|| Loop::new(&fmus))
            .map_err(crate::convert::fmi_err)?;
        let names = lp.master.output_names();
        let col = |n: &str| {
            names.iter().position(|x| x == n).ok_or_else(|| {
                crate::FmiError::new_err(format!(
                    "the loop has no Real output {n} (its outputs: {})",
                    names.join(", ")
                ))
            })
        };
        let cols = Columns {
            theta: col("plant.theta")?,
            theta_hat: col("controller.theta_hat")?,
            u: col("controller.u")?,
            u_r: col("controller.u_R")?,
            u_l: col("controller.u_L")?,
        };
        Ok(SweepPlan {
            fmus,
            names: params,
            targets,
            ts,
            ts_target,
            cols,
            pool: Mutex::new(vec![lp]),
            made: AtomicUsize::new(1),
        })
    }

    /// The metrics (overshoot, settling, iae, P; `tworotor._native.METRICS`) of every point
    /// of `points` (one value per parameter each), one row per point in order, as a float64
    /// array of shape (points, 4). Runs with the GIL released.
    #[pyo3(signature = (scenario, stop, points))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        scenario: &str,
        stop: Option<f64>,
        points: Vec<Vec<GridValue>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (sc, stop) = Self::scenario(scenario, stop)?;
        let (values, grids) = self.typed(&points, stop)?;
        let out = py
            .detach(|| self.run_all(&sc, &points, &values, &grids))
            .map_err(crate::convert::fmi_err)?;
        let width = crate::metrics::NAMES.len();
        let a = numpy::ndarray::Array2::from_shape_vec((points.len(), width), out)
            .map_err(|e| PyValueError::new_err(format!("metrics shape: {e}")))?;
        Ok(PyArray2::from_owned_array(py, a))
    }

    /// One point's samples at t_k = k Ts, k = 0 .. n-1: `t`, `theta_ref`, `theta` (the plant
    /// at t_k), `theta_hat`, `u`, `u_R`, `u_L` (the controller's, computed at t_k), and
    /// `t_end`, `theta_end` (the plant at t_n).
    #[pyo3(signature = (scenario, stop, point))]
    fn trajectory<'py>(
        &self,
        py: Python<'py>,
        scenario: &str,
        stop: Option<f64>,
        point: Vec<GridValue>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (sc, stop) = Self::scenario(scenario, stop)?;
        let (values, grids) = self.typed(std::slice::from_ref(&point), stop)?;
        let (values, grid) = (&values[0], grids[0]);
        let inputs = Inputs::Scenario(sc.clone());
        let trace = py
            .detach(|| -> Result<Trace, FmiError> {
                let mut lp = self.take()?;
                let mut trace = Trace::default();
                self.run_point(&mut lp, &inputs, grid, values, &mut trace)?;
                self.give_back(lp);
                Ok(trace)
            })
            .map_err(crate::convert::fmi_err)?;
        let n = grid.n;
        let d = PyDict::new(py);
        let arr = |v: &[f64]| PyArray1::from_slice(py, v);
        d.set_item("t", arr(&trace.t[..n]))?;
        let reference: Vec<f64> = trace.t[..n].iter().map(|&t| sc.reference(t)).collect();
        d.set_item("theta_ref", PyArray1::from_vec(py, reference))?;
        d.set_item("theta", arr(&trace.theta[..n]))?;
        d.set_item("theta_hat", arr(&trace.theta_hat[1..=n]))?;
        d.set_item("u", arr(&trace.u[1..=n]))?;
        d.set_item("u_R", arr(&trace.u_r[1..=n]))?;
        d.set_item("u_L", arr(&trace.u_l[1..=n]))?;
        d.set_item("t_end", trace.t[n])?;
        d.set_item("theta_end", trace.theta[n])?;
        Ok(d)
    }

    /// What another master needs to run `point` as this plan does: `ts` and `n` (the
    /// communication step and the number of steps) and `sets`, the typed parameter values as
    /// (instance, variable, value reference, FMI type, value).
    #[pyo3(signature = (scenario, stop, point))]
    fn point<'py>(
        &self,
        py: Python<'py>,
        scenario: &str,
        stop: Option<f64>,
        point: Vec<GridValue>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (_, stop) = Self::scenario(scenario, stop)?;
        let (values, grids) = self.typed(std::slice::from_ref(&point), stop)?;
        let (values, grid) = (&values[0], grids[0]);
        let sets = self
            .targets
            .iter()
            .zip(values)
            .map(|(t, v)| -> PyResult<SetRow> {
                let version = self.fmus[t.comp].md.version;
                Ok((
                    INSTANCES[t.comp].to_string(),
                    t.variable.clone(),
                    t.vr,
                    t.ty.fmi_name(version).to_string(),
                    value_to_py(py, v)?,
                ))
            })
            .collect::<PyResult<Vec<_>>>()?;
        let d = PyDict::new(py);
        d.set_item("ts", grid.ts)?;
        d.set_item("n", grid.n)?;
        d.set_item("sets", sets)?;
        Ok(d)
    }

    /// How many loops (pairs of FMU instances) this plan has instantiated: one per thread that
    /// ran points at the same time, however many points they ran.
    #[getter]
    fn loops_made(&self) -> usize {
        self.made.load(Ordering::Relaxed)
    }

    /// The swept parameter names, in the order of a point's values.
    #[getter]
    fn params(&self) -> Vec<String> {
        self.names.clone()
    }

    /// The FMUs' files as loaded (controller, plant).
    #[getter]
    fn paths(&self) -> (PathBuf, PathBuf) {
        (self.fmus[0].path.clone(), self.fmus[1].path.clone())
    }

    /// The two FMUs as another importer loads them from the directories this module unpacked
    /// them into: (instance, unpacked directory, GUID or instantiation token, model identifier,
    /// FMI version, {variable: value reference}), controller first.
    #[getter]
    fn models(&self) -> Vec<ModelRow> {
        INSTANCES
            .iter()
            .zip(&self.fmus)
            .map(|(inst, f)| {
                (
                    inst.to_string(),
                    f.dir().to_path_buf(),
                    f.md.token.clone(),
                    f.md.model_identifier.clone(),
                    match f.md.version {
                        tworotor_fmi::Version::V2 => "2.0".to_string(),
                        tworotor_fmi::Version::V3 => "3.0".to_string(),
                    },
                    f.md.variables
                        .iter()
                        .map(|v| (v.name.clone(), v.vr))
                        .collect(),
                )
            })
            .collect()
    }
}
