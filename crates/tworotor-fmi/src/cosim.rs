//! `CosimPlan`: a co-simulation as its callers describe it (a system, connections, parameter
//! values, a reference, stop and step), checked and built into a runnable [`Cosim`]. The
//! `tworotor cosim` command and the Python module's `tworotor.cosim` both build and run one, so
//! the rules (which scenario names are built in, connect by name unless connections are given,
//! `instance.variable=value`, paper-steps where a free `theta_ref` is) are written here once.

use crate::master::{self, Inputs, Master, RunEnd};
use crate::{FmiError, Fmu, Instance};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What to co-simulate.
#[derive(Debug, Clone)]
pub enum System {
    /// An SSP archive (its components, connections and system inputs).
    Ssp(PathBuf),
    /// FMUs by instance name, in Gauss-Seidel order.
    Fmus(Vec<(String, PathBuf)>),
}

impl System {
    /// An FMU argument `[NAME=]PATH`: instance NAME, or the file stem of PATH.
    pub fn fmu_arg(arg: &str) -> (String, PathBuf) {
        match arg.split_once('=') {
            Some((n, p)) if !n.is_empty() && !n.contains('/') => (n.to_string(), PathBuf::from(p)),
            _ => {
                let p = PathBuf::from(arg);
                let n = p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| arg.to_string());
                (n, p)
            }
        }
    }
}

/// The reference of a run.
#[derive(Debug, Clone)]
pub enum Reference {
    /// `step:X`, `paper-steps`, or the path of a CSV table.
    Named(String),
    /// A table or scenario built by the caller.
    Inputs(Inputs),
}

/// A co-simulation as described by its caller, before anything is loaded.
#[derive(Debug, Clone)]
pub struct CosimPlan {
    pub system: System,
    /// Connections `FROM=TO` (output `instance.variable` to input `instance.variable`). With
    /// FMUs they replace the default connections (every output to the inputs of the same name);
    /// with an SSP they add to its own.
    pub connect: Vec<String>,
    /// Values set before the run: (`instance.variable`, value as text).
    pub set: Vec<(String, String)>,
    /// None: `paper-steps` when an unconnected `theta_ref` input is there to drive.
    pub reference: Option<Reference>,
    pub stop: f64,
    pub step: f64,
}

/// Why a plan could not be built.
#[derive(Debug, thiserror::Error)]
pub enum CosimError {
    /// A malformed argument, found before anything is loaded (a value out of range, a
    /// `FROM=TO` without `=`).
    #[error("{0}")]
    Arg(String),
    /// An argument that names what the system does not have (an instance, a variable, a
    /// connection, a scenario column).
    #[error("{0}")]
    Name(FmiError),
    /// An FMU, the SSP or a file failed.
    #[error("{0}")]
    Fmi(#[from] FmiError),
}

impl CosimError {
    /// A bad argument (`Arg`, `Name`), as opposed to a failed FMU or file.
    pub fn is_usage(&self) -> bool {
        matches!(self, CosimError::Arg(_) | CosimError::Name(_))
    }
}

/// An error of an argument the FMUs answer (an unknown name, a refused value) is the caller's;
/// what an FMU or a file reports is not.
fn named(e: FmiError) -> CosimError {
    match e {
        FmiError::Other(_) | FmiError::UnknownVariable { .. } => CosimError::Name(e),
        e => CosimError::Fmi(e),
    }
}

/// Splits `--connect FROM=TO`.
pub fn parse_connect(c: &str) -> Result<(String, String), CosimError> {
    c.split_once('=')
        .map(|(f, t)| (f.trim().to_string(), t.trim().to_string()))
        .ok_or_else(|| CosimError::Arg(format!("--connect {c}: expected FROM=TO")))
}

/// Splits `--set INSTANCE.VARIABLE=VALUE` into (`instance.variable`, value).
pub fn parse_set(s: &str) -> Result<(String, String), CosimError> {
    s.split_once('=')
        .map(|(l, v)| (l.to_string(), v.to_string()))
        .ok_or_else(|| CosimError::Arg(format!("--set {s}: expected instance.variable=value")))
}

/// A built co-simulation, ready to run.
#[derive(Debug)]
pub struct Cosim {
    pub master: Master,
    pub inputs: Inputs,
    stop: f64,
    step: f64,
    /// The inputs given a value by `set` (not warned about as unconnected).
    set: Vec<String>,
}

impl CosimPlan {
    /// Checks the plan, loads the system (each FMU through `load`, all at once) and connects,
    /// drives and sets it.
    pub fn build(
        &self,
        load: &(dyn Fn(&Path) -> Result<Arc<Fmu>, FmiError> + Sync),
    ) -> Result<Cosim, CosimError> {
        if !(self.stop.is_finite() && self.stop > 0.0 && self.step.is_finite() && self.step > 0.0) {
            return Err(CosimError::Arg(format!(
                "--stop {} and --step {} must be positive",
                self.stop, self.step
            )));
        }
        let connect = self
            .connect
            .iter()
            .map(|c| parse_connect(c))
            .collect::<Result<Vec<_>, _>>()?;
        let mut m = self.load_system(load, connect.is_empty())?;
        for (f, t) in &connect {
            m.connect(f, t).map_err(named)?;
        }
        let (inputs, label) = self.inputs(&m)?;
        m.drive_unconnected(&inputs)
            .map_err(|e| CosimError::Name(FmiError::Other(format!("--scenario {label}: {e}"))))?;
        m.check_inputs(&inputs).map_err(|msg| FmiError::File {
            path: label.clone().into(),
            msg,
        })?;
        let mut set = Vec::new();
        for (lhs, v) in &self.set {
            let (inst, var) = lhs.split_once('.').ok_or_else(|| {
                CosimError::Arg(format!("--set {lhs}={v}: expected instance.variable=value"))
            })?;
            m.component_mut(inst)
                .map_err(named)?
                .set_from_str(var, v)
                .map_err(named)?;
            set.push(lhs.clone());
        }
        Ok(Cosim {
            master: m,
            inputs,
            stop: self.stop,
            step: self.step,
            set,
        })
    }

    /// The master of the system: an SSP as it is, or the FMUs loaded at once, connected by
    /// name when `by_name`.
    fn load_system(
        &self,
        load: &(dyn Fn(&Path) -> Result<Arc<Fmu>, FmiError> + Sync),
        by_name: bool,
    ) -> Result<Master, CosimError> {
        let named_fmus = match &self.system {
            System::Ssp(p) => return Ok(master::load_ssp(p)?),
            System::Fmus(v) => v,
        };
        let fmus = master::load_all(named_fmus.iter().map(|(_, p)| move || load(p)))?;
        let mut comps = Vec::new();
        for ((name, _), f) in named_fmus.iter().zip(&fmus) {
            comps.push(Instance::new(f, name)?);
        }
        let mut m = Master::new(comps).map_err(named)?;
        if by_name {
            m.connect_by_name()?;
        }
        Ok(m)
    }

    /// The run's inputs and how to name them in messages. Without a reference, paper-steps
    /// drives theta_ref where there is one to drive.
    fn inputs(&self, m: &Master) -> Result<(Inputs, String), CosimError> {
        let name = match &self.reference {
            Some(Reference::Inputs(i)) => return Ok((i.clone(), "table".into())),
            Some(Reference::Named(s)) => s.clone(),
            None => {
                let has_ref = m
                    .free_inputs(None)
                    .iter()
                    .any(|(n, _)| n.rsplit('.').next() == Some("theta_ref"))
                    || m.driven_signals().any(|s| s == "theta_ref");
                if !has_ref {
                    return Ok((Inputs::none(), String::new()));
                }
                "paper-steps".to_string()
            }
        };
        let inputs = Inputs::named(&name).map_err(|e| match e {
            FmiError::Other(msg) => CosimError::Arg(msg),
            e => CosimError::Fmi(e),
        })?;
        Ok((inputs, name))
    }
}

impl Cosim {
    /// The warnings of the run before it starts: inputs that nothing drives (one line each, or
    /// one line per instance listing them when it has more than three: inputs that are really
    /// parameters), and Clock outputs, which are not recorded.
    pub fn warnings(&self) -> Vec<String> {
        let mut free: Vec<(String, Vec<(String, String)>)> = Vec::new();
        for (input, start) in self.master.free_inputs(Some(&self.inputs)) {
            if self.set.contains(&input) {
                continue;
            }
            let inst = input.split_once('.').map_or("", |(i, _)| i).to_string();
            match free.iter_mut().find(|(i, _)| *i == inst) {
                Some((_, v)) => v.push((input, start)),
                None => free.push((inst, vec![(input, start)])),
            }
        }
        let mut lines = Vec::new();
        for (inst, v) in free {
            if v.len() <= 3 {
                for (input, start) in v {
                    lines.push(format!(
                        "warning: input {input} is connected to nothing: it stays at its start value {start}"
                    ));
                }
            } else {
                let list: Vec<String> = v.iter().map(|(i, s)| format!("{i}={s}")).collect();
                lines.push(format!(
                    "warning: {} inputs of {inst} are connected to nothing and stay at their start values: {}",
                    v.len(),
                    list.join(", ")
                ));
            }
        }
        for c in self.master.skipped_outputs() {
            lines.push(format!(
                "{c} is a Clock; Clocks are out of scope for this master, not recorded"
            ));
        }
        lines
    }

    /// Communication points after the start.
    pub fn steps(&self) -> u64 {
        (self.stop / self.step).ceil() as u64
    }

    /// Runs from 0 to exactly the stop time (see [`Master::run_until`]).
    pub fn run(
        &mut self,
        row: impl FnMut(f64, &[f64], &[String]) -> Result<(), FmiError>,
        progress: impl FnMut(u64),
    ) -> Result<RunEnd, FmiError> {
        self.master
            .run_until(&self.inputs, 0.0, self.stop, self.step, row, progress)
    }
}
