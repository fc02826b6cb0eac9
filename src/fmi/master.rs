//! A fixed-step co-simulation master over native FMU instances.
//!
//! Coupling is Gauss-Seidel in the components' order: at each communication point t_k, each
//! component in turn gets its inputs (from the scenario, and from the connected outputs as they
//! are at that moment, so a later component sees the outputs an earlier one produced for this
//! step) and then steps from t_k to t_k + h. With the controller listed before the plant this is
//! the loop of `tworotor simulate`: the controller reads the sensors at t_k, the plant then holds
//! the command over [t_k, t_k+1). A row of outputs is written after each communication point's
//! steps (and one at the start).

use super::{FmiError, Fmu, Instance, VarType};
use crate::core::scenario::Scenario;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// A connection: (component index, output vr) -> (component index, input vr).
#[derive(Debug, Clone, Copy)]
struct Link {
    from: usize,
    from_vr: u32,
    to: usize,
    to_vr: u32,
}

/// The reference signal of a run.
#[derive(Debug, Clone)]
pub enum Inputs {
    /// A core scenario (`step:X`, `paper-steps`): its reference drives every `theta_ref` input
    /// that is not connected (and every SSP system input of that name).
    Scenario(Scenario),
    /// A CSV table: column `t`, then columns named `<instance>.<variable>` or `<variable>`,
    /// held (sample-and-hold) between rows.
    Table {
        names: Vec<String>,
        rows: Vec<Vec<f64>>,
    },
}

/// A co-simulation of several components.
#[derive(Debug)]
pub struct Master {
    comps: Vec<Instance>,
    links: Vec<Link>,
    /// (component, input vr, input name) driven by the inputs.
    driven: Vec<(usize, u32, String)>,
    outputs: Vec<(usize, u32, String)>,
}

impl Master {
    /// Components in Gauss-Seidel order; nothing connected yet.
    pub fn new(comps: Vec<Instance>) -> Self {
        let mut outputs = Vec::new();
        for (i, c) in comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("output") {
                if v.ty == VarType::Real {
                    outputs.push((i, v.vr, format!("{}.{}", c.name(), v.name)));
                }
            }
        }
        Master {
            comps,
            links: Vec::new(),
            driven: Vec::new(),
            outputs,
        }
    }

    fn index(&self, name: &str) -> Result<usize, FmiError> {
        self.comps
            .iter()
            .position(|c| c.name() == name)
            .ok_or_else(|| FmiError::Other(format!("no component named '{name}'")))
    }

    /// Connects `from.output` to `to.input` (names `instance.variable`).
    pub fn connect(&mut self, from: &str, to: &str) -> Result<(), FmiError> {
        let split = |s: &str| -> Result<(String, String), FmiError> {
            s.split_once('.')
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .ok_or_else(|| {
                    FmiError::Other(format!("'{s}' is not of the form instance.variable"))
                })
        };
        let (fi, fv) = split(from)?;
        let (ti, tv) = split(to)?;
        let (fi, ti) = (self.index(&fi)?, self.index(&ti)?);
        let from_vr = self.comps[fi].var(&fv, VarType::Real)?;
        let to_vr = self.comps[ti].var(&tv, VarType::Real)?;
        let cz = self.comps[ti]
            .fmu()
            .md
            .variable(&tv)
            .map(|v| v.causality.clone())
            .unwrap_or_default();
        if cz != "input" {
            return Err(FmiError::Other(format!("{to} is a {cz}, not an input")));
        }
        self.links.push(Link {
            from: fi,
            from_vr,
            to: ti,
            to_vr,
        });
        Ok(())
    }

    /// Connects every Real output to the inputs of the same name in the other components.
    pub fn connect_by_name(&mut self) -> Result<usize, FmiError> {
        let mut pairs = Vec::new();
        for (i, a) in self.comps.iter().enumerate() {
            for out in a.fmu().md.with_causality("output") {
                for (j, b) in self.comps.iter().enumerate() {
                    if i != j
                        && b.fmu()
                            .md
                            .with_causality("input")
                            .any(|v| v.name == out.name)
                    {
                        pairs.push((
                            format!("{}.{}", a.name(), out.name),
                            format!("{}.{}", b.name(), out.name),
                        ));
                    }
                }
            }
        }
        for (f, t) in &pairs {
            self.connect(f, t)?;
        }
        Ok(pairs.len())
    }

    /// Drives `instance.input` from the run's inputs under the name `signal` (a scenario drives
    /// `theta_ref`).
    pub fn drive(&mut self, target: &str, signal: &str) -> Result<(), FmiError> {
        let (inst, var) = target
            .split_once('.')
            .ok_or_else(|| FmiError::Other(format!("'{target}' is not instance.variable")))?;
        let i = self.index(inst)?;
        let vr = self.comps[i].var(var, VarType::Real)?;
        self.driven.push((i, vr, signal.to_string()));
        Ok(())
    }

    /// Drives every unconnected input named like a signal of `inputs` (for a scenario:
    /// `theta_ref`).
    pub fn drive_unconnected(&mut self, inputs: &Inputs) -> Result<(), FmiError> {
        let signals: Vec<String> = match inputs {
            Inputs::Scenario(_) => vec!["theta_ref".into()],
            Inputs::Table { names, .. } => names.clone(),
        };
        let mut todo = Vec::new();
        for (i, c) in self.comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("input") {
                let full = format!("{}.{}", c.name(), v.name);
                let connected = self.links.iter().any(|l| l.to == i && l.to_vr == v.vr);
                if connected {
                    continue;
                }
                if let Some(s) = signals.iter().find(|s| **s == full || **s == v.name) {
                    todo.push((full, s.clone()));
                }
            }
        }
        for (t, s) in todo {
            self.drive(&t, &s)?;
        }
        Ok(())
    }

    /// A component, for setting parameters before the run.
    pub fn component_mut(&mut self, name: &str) -> Result<&mut Instance, FmiError> {
        let i = self.index(name)?;
        Ok(&mut self.comps[i])
    }

    /// The output column names.
    pub fn output_names(&self) -> Vec<String> {
        self.outputs.iter().map(|o| o.2.clone()).collect()
    }

    fn signal(inputs: &Inputs, name: &str, t: f64, cursor: &mut usize) -> Option<f64> {
        match inputs {
            Inputs::Scenario(s) => (name == "theta_ref").then(|| s.reference(t)),
            Inputs::Table { names, rows } => {
                let col = names.iter().position(|n| n == name)?;
                while *cursor + 1 < rows.len() && rows[*cursor + 1][0] <= t + 1e-12 {
                    *cursor += 1;
                }
                rows.get(*cursor).map(|r| r[col + 1])
            }
        }
    }

    /// Runs from `start` for `n` steps of `h`, calling `row(t, outputs)` at the start and after
    /// each communication point, and `progress(k)` every 1000 steps.
    pub fn run(
        &mut self,
        inputs: &Inputs,
        start: f64,
        h: f64,
        n: u64,
        mut row: impl FnMut(f64, &[f64]) -> Result<(), FmiError>,
        mut progress: impl FnMut(u64),
    ) -> Result<(), FmiError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(FmiError::Other(format!("step = {h}: must be positive")));
        }
        for c in &mut self.comps {
            c.enter_initialization(start, None)?;
        }
        for c in &mut self.comps {
            c.exit_initialization()?;
        }
        let mut out = vec![0.0; self.outputs.len()];
        let mut cursor = 0usize;
        let collect = |comps: &mut [Instance],
                       outs: &[(usize, u32, String)],
                       out: &mut [f64]|
         -> Result<(), FmiError> {
            for (k, (i, vr, _)) in outs.iter().enumerate() {
                let mut v = [0.0];
                comps[*i].get_reals(&[*vr], &mut v)?;
                out[k] = v[0];
            }
            Ok(())
        };
        collect(&mut self.comps, &self.outputs, &mut out)?;
        row(start, &out)?;
        let mut buf = [0.0];
        for k in 0..n {
            let t = start + k as f64 * h;
            for i in 0..self.comps.len() {
                for d in 0..self.driven.len() {
                    let (ci, vr) = (self.driven[d].0, self.driven[d].1);
                    if ci == i
                        && let Some(v) = Self::signal(inputs, &self.driven[d].2, t, &mut cursor)
                    {
                        self.comps[i].set_reals(&[vr], &[v])?;
                    }
                }
                for l in 0..self.links.len() {
                    let link = self.links[l];
                    if link.to == i {
                        self.comps[link.from].get_reals(&[link.from_vr], &mut buf)?;
                        self.comps[i].set_reals(&[link.to_vr], &buf)?;
                    }
                }
                self.comps[i].do_step(t, h)?;
            }
            collect(&mut self.comps, &self.outputs, &mut out)?;
            row(start + (k + 1) as f64 * h, &out)?;
            if k % 1000 == 0 {
                progress(k);
            }
        }
        Ok(())
    }
}

/// A system read from an SSP: its components (in document order), connections, and the
/// system-level inputs (connections whose start is the system).
#[derive(Debug)]
pub struct SspSystem {
    pub master: Master,
    /// (system input name, instance.variable it drives).
    pub inputs: Vec<(String, String)>,
    /// The FMUs (each unpacked in its own directory, removed when it drops).
    pub fmus: Vec<Arc<Fmu>>,
}

/// Loads an SSP (`SystemStructure.ssd` and the FMUs it names under `resources/`).
pub fn load_ssp(path: &Path) -> Result<SspSystem, FmiError> {
    use quick_xml::events::Event;
    let dir = super::unzip(path)?;
    let bad = |msg: String| FmiError::File {
        path: path.to_path_buf(),
        msg,
    };
    let ssd = std::fs::read_to_string(dir.join("SystemStructure.ssd"))
        .map_err(|e| bad(format!("no SystemStructure.ssd: {e}")))?;
    let mut r = quick_xml::Reader::from_str(&ssd);
    let mut comps: Vec<(String, String)> = Vec::new();
    let mut conns: Vec<(String, String, String, String)> = Vec::new();
    loop {
        match r
            .read_event()
            .map_err(|e| bad(format!("SystemStructure.ssd: malformed XML: {e}")))?
        {
            Event::Start(e) | Event::Empty(e) => {
                let a = super::attrs(&e);
                match e.local_name().as_ref() {
                    "Component" => {
                        let name = a
                            .get("name")
                            .cloned()
                            .ok_or_else(|| bad("a Component has no name".into()))?;
                        let src = a
                            .get("source")
                            .cloned()
                            .ok_or_else(|| bad(format!("Component {name} has no source")))?;
                        comps.push((name, src));
                    }
                    "Connection" => conns.push((
                        a.get("startElement").cloned().unwrap_or_default(),
                        a.get("startConnector").cloned().unwrap_or_default(),
                        a.get("endElement").cloned().unwrap_or_default(),
                        a.get("endConnector").cloned().unwrap_or_default(),
                    )),
                    _ => {}
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if comps.is_empty() {
        return Err(bad("SystemStructure.ssd has no components".into()));
    }
    let mut fmus = Vec::new();
    let mut insts = Vec::new();
    for (name, src) in &comps {
        let f = Fmu::load(&dir.join(src))?;
        insts.push(Instance::new(&f, name)?);
        fmus.push(f);
    }
    let mut master = Master::new(insts);
    let mut inputs = Vec::new();
    for (se, sc, ee, ec) in conns {
        if se.is_empty() {
            inputs.push((sc.clone(), format!("{ee}.{ec}")));
            master.drive(&format!("{ee}.{ec}"), &sc)?;
        } else if ee.is_empty() {
            // A system output: recorded through the component's own output column.
        } else {
            master.connect(&format!("{se}.{sc}"), &format!("{ee}.{ec}"))?;
        }
    }
    // Every FMU was unpacked again on its own; the SSP's directory is no longer needed.
    let _ = std::fs::remove_dir_all(&dir);
    Ok(SspSystem {
        master,
        inputs,
        fmus,
    })
}

/// Writes the CSV header and returns a row writer.
pub fn csv_writer(
    path: &Path,
    names: &[String],
) -> Result<impl FnMut(f64, &[f64]) -> Result<(), FmiError> + use<>, FmiError> {
    let err = |e: std::io::Error| FmiError::File {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    let f = std::fs::File::create(path).map_err(err)?;
    let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
    write!(w, "time").map_err(err)?;
    for n in names {
        write!(w, ",{n}").map_err(err)?;
    }
    writeln!(w).map_err(err)?;
    let p = path.to_path_buf();
    Ok(move |t: f64, vals: &[f64]| {
        let e = |e: std::io::Error| FmiError::File {
            path: p.clone(),
            msg: e.to_string(),
        };
        write!(w, "{t}").map_err(e)?;
        for v in vals {
            write!(w, ",{v}").map_err(e)?;
        }
        writeln!(w).map_err(e)?;
        Ok(())
    })
}
