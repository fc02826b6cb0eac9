//! A fixed-step co-simulation master over native FMU instances.
//!
//! Coupling is Gauss-Seidel in the components' order: at each communication point t_k, each
//! component in turn gets its inputs (from the scenario, and from the connected outputs as they
//! are at that moment, so a later component sees the outputs an earlier one produced for this
//! step) and then steps from t_k to t_k + h. With the controller listed before the plant this is
//! the loop of `tworotor simulate`: the controller reads the sensors at t_k, the plant then holds
//! the command over [t_k, t_k+1). A row of outputs is written after each communication point's
//! steps (and one at the start).
//!
//! One job per file: this one holds the components and what drives each input ([`Link`]s);
//! `run` compiles them into a plan and steps it; `inputs` samples the run's signals; `grid`
//! the communication points; `ssp` reads a system; `csv_out` writes the rows.

mod csv_out;
mod grid;
mod inputs;
mod run;
mod ssp;

pub use csv_out::CsvOut;
pub use inputs::{Inputs, is_scenario_name};
pub(crate) use ssp::load_all;
pub use ssp::load_ssp;

use super::{FmiError, Instance, VarType};

/// A variable of one component: the component's index, its value reference and its type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Port {
    comp: usize,
    vr: u32,
    ty: VarType,
}

/// Where an input's value comes from.
#[derive(Debug, Clone, PartialEq)]
enum Source {
    /// Another component's output.
    Output(Port),
    /// A signal of the run's inputs, by name (a scenario's `theta_ref`, a table's column, an
    /// SSP's system input).
    Signal(String),
}

/// What drives one input.
#[derive(Debug, Clone)]
struct Link {
    from: Source,
    to: Port,
}

/// A recorded output: its port and its column name, `instance.variable`.
#[derive(Debug, Clone)]
struct Column {
    port: Port,
    name: String,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    /// At the stop time.
    Completed { time: f64 },
    /// A component ended the simulation at `time`.
    Terminated { instance: String, time: f64 },
}

/// A co-simulation of several components.
#[derive(Debug)]
pub struct Master {
    comps: Vec<Instance>,
    /// What drives each driven input: connections and signals, at most one per input.
    links: Vec<Link>,
    /// Real outputs, one number column each.
    outputs: Vec<Column>,
    /// Outputs of the other types, one text column each, after the Real ones.
    text_outputs: Vec<Column>,
    /// Clock outputs, not recorded.
    clocks: Vec<String>,
}

impl Master {
    /// Components in Gauss-Seidel order; nothing connected yet. Instance names must differ (they
    /// name the CSV columns and the targets of `--set` and `--connect`).
    pub fn new(comps: Vec<Instance>) -> Result<Self, FmiError> {
        for (i, c) in comps.iter().enumerate() {
            if comps[..i].iter().any(|d| d.name() == c.name()) {
                return Err(FmiError::Other(format!(
                    "two instances are named '{}': give each its own name, as --fmu NAME=PATH",
                    c.name()
                )));
            }
        }
        let (mut outputs, mut text_outputs, mut clocks) = (Vec::new(), Vec::new(), Vec::new());
        for (comp, c) in comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("output") {
                let name = format!("{}.{}", c.name(), v.name);
                let port = Port {
                    comp,
                    vr: v.vr,
                    ty: v.ty,
                };
                match v.ty {
                    VarType::Real => outputs.push(Column { port, name }),
                    VarType::Clock | VarType::Other => clocks.push(name),
                    _ => text_outputs.push(Column { port, name }),
                }
            }
        }
        Ok(Master {
            comps,
            links: Vec::new(),
            outputs,
            text_outputs,
            clocks,
        })
    }

    /// `instance.variable` of a port.
    fn port_name(&self, p: Port) -> String {
        let c = &self.comps[p.comp];
        let v = c
            .fmu()
            .md
            .variables
            .iter()
            .find(|v| v.vr == p.vr && v.ty == p.ty);
        format!(
            "{}.{}",
            c.name(),
            v.map_or_else(|| format!("valueReference {}", p.vr), |v| v.name.clone())
        )
    }

    /// The links that drive input `vr` of component `comp`.
    fn links_to(&self, comp: usize, vr: u32) -> impl Iterator<Item = &Link> {
        self.links
            .iter()
            .filter(move |l| l.to.comp == comp && l.to.vr == vr)
    }

    /// The output connected to input `vr` of component `comp`, if one is.
    fn connection_to(&self, comp: usize, vr: u32) -> Option<Port> {
        self.links_to(comp, vr).find_map(|l| match l.from {
            Source::Output(p) => Some(p),
            Source::Signal(_) => None,
        })
    }

    /// The signal driving input `vr` of component `comp` (an SSP system input), if one does.
    fn signal_to(&self, comp: usize, vr: u32) -> Option<&str> {
        self.links_to(comp, vr).find_map(|l| match &l.from {
            Source::Signal(s) => Some(s.as_str()),
            Source::Output(_) => None,
        })
    }

    /// Inputs (`instance.variable`, start value) that nothing drives: neither connected nor
    /// driven by a signal that `inputs` has (with `None`: by any signal). They stay at their
    /// start values unless set.
    pub fn free_inputs(&self, inputs: Option<&Inputs>) -> Vec<(String, String)> {
        let names = inputs.map(Inputs::signal_names);
        let has = |sig: &str| names.as_ref().is_none_or(|n| n.iter().any(|x| x == sig));
        let mut free = Vec::new();
        for (i, c) in self.comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("input") {
                let used = self.links_to(i, v.vr).any(|l| match &l.from {
                    Source::Output(_) => true,
                    Source::Signal(s) => has(s),
                });
                if !used {
                    free.push((
                        format!("{}.{}", c.name(), v.name),
                        v.start.clone().unwrap_or_else(|| "0".into()),
                    ));
                }
            }
        }
        free
    }

    fn index(&self, name: &str) -> Result<usize, FmiError> {
        self.comps
            .iter()
            .position(|c| c.name() == name)
            .ok_or_else(|| FmiError::Other(format!("no component named '{name}'")))
    }

    /// The port of `instance.variable`, refusing Clocks.
    fn port(&self, target: &str) -> Result<Port, FmiError> {
        let (inst, var) = target.split_once('.').ok_or_else(|| {
            FmiError::Other(format!("'{target}' is not of the form instance.variable"))
        })?;
        let comp = self.index(inst)?;
        let (vr, ty) = self.recordable(comp, var)?;
        Ok(Port { comp, vr, ty })
    }

    /// The causality of a port's variable.
    fn causality(&self, p: Port) -> String {
        self.comps[p.comp]
            .fmu()
            .md
            .variables
            .iter()
            .find(|v| v.vr == p.vr && v.ty == p.ty)
            .map(|v| v.causality.clone())
            .unwrap_or_default()
    }

    /// Connects `from.output` to `to.input` (names `instance.variable`); an input takes one
    /// connection.
    pub fn connect(&mut self, from: &str, to: &str) -> Result<(), FmiError> {
        let f = self.port(from)?;
        let t = self.port(to)?;
        let cz = self.causality(t);
        if cz != "input" {
            return Err(FmiError::Other(format!(
                "{to} is not an input (its causality is '{cz}')"
            )));
        }
        let fz = self.causality(f);
        if fz != "output" {
            return Err(FmiError::Other(format!(
                "connection {from}={to}: {from} is not an output (its causality is '{fz}')"
            )));
        }
        if let Some(other) = self.connection_to(t.comp, t.vr) {
            return Err(FmiError::Other(format!(
                "connection {from}={to}: {to} is already connected to {}; an input takes one connection",
                self.port_name(other)
            )));
        }
        self.links.push(Link {
            from: Source::Output(f),
            to: t,
        });
        Ok(())
    }

    /// The value reference and type of `var` of component `i`, refusing Clocks.
    fn recordable(&self, i: usize, var: &str) -> Result<(u32, VarType), FmiError> {
        let c = &self.comps[i];
        let v = c.fmu().md.variable(var).ok_or_else(|| {
            let names: Vec<&str> = c
                .fmu()
                .md
                .variables
                .iter()
                .map(|v| v.name.as_str())
                .take(30)
                .collect();
            FmiError::UnknownVariable {
                instance: c.name().into(),
                name: var.into(),
                hint: format!(" (it has: {})", names.join(", ")),
            }
        })?;
        if matches!(v.ty, VarType::Clock | VarType::Other) {
            return Err(FmiError::Other(format!(
                "{}.{var}: {} variables are out of scope for this master",
                c.name(),
                v.ty.fmi_name(c.fmu().md.version)
            )));
        }
        Ok((v.vr, v.ty))
    }

    /// Connects every output to the inputs of the same name in the other components.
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
        let to = self.port(target)?;
        self.links.push(Link {
            from: Source::Signal(signal.to_string()),
            to,
        });
        Ok(())
    }

    /// Drives every unconnected input named like a signal of `inputs` (for a scenario:
    /// `theta_ref`).
    pub fn drive_unconnected(&mut self, inputs: &Inputs) -> Result<(), FmiError> {
        let signals = inputs.signal_names();
        let mut todo = Vec::new();
        let mut free = Vec::new();
        let mut matched: Vec<String> = Vec::new();
        // (system signal, the column that drives it under its component-qualified name).
        let mut aliases: Vec<(String, String)> = Vec::new();
        for (i, c) in self.comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("input") {
                if self.connection_to(i, v.vr).is_some() {
                    continue;
                }
                let full = format!("{}.{}", c.name(), v.name);
                // The signal already driving this input (an SSP system input), if any.
                let by = self.signal_to(i, v.vr).map(str::to_string);
                match by {
                    // Driven by its own signal, which the inputs have.
                    Some(sig) if signals.contains(&sig) => matched.push(sig),
                    Some(sig) => {
                        // The component-qualified name is an alias of the system signal.
                        if let Some(s) = signals.iter().find(|s| **s == full) {
                            matched.push(s.clone());
                            aliases.push((sig, s.clone()));
                        }
                    }
                    None => {
                        if let Some(s) = signals.iter().find(|s| **s == full || **s == v.name) {
                            matched.push(s.clone());
                            todo.push((full.clone(), s.clone()));
                        }
                    }
                }
                free.push(full);
            }
        }
        if let Inputs::Table { names, .. } | Inputs::Text { names, .. } = inputs {
            if let Some(col) = names.iter().find(|n| !matched.contains(n)) {
                return Err(FmiError::Other(format!(
                    "scenario column '{col}' matches no unconnected input (they are: {})",
                    if free.is_empty() {
                        "none".to_string()
                    } else {
                        free.join(", ")
                    }
                )));
            }
        }
        if let Inputs::Scenario(_) = inputs {
            if matched.is_empty() {
                return Err(FmiError::Other(format!(
                    "the scenario drives theta_ref, and no FMU has an unconnected input named theta_ref (the unconnected inputs are: {})",
                    if free.is_empty() {
                        "none".to_string()
                    } else {
                        free.join(", ")
                    }
                )));
            }
        }
        for (sig, col) in aliases {
            for l in &mut self.links {
                if l.from == Source::Signal(sig.clone()) {
                    l.from = Source::Signal(col.clone());
                }
            }
        }
        for (t, s) in todo {
            self.drive(&t, &s)?;
        }
        Ok(())
    }

    /// The names of the signals that drive inputs (an SSP's system inputs, the scenario's).
    pub fn driven_signals(&self) -> impl Iterator<Item = &str> {
        self.links.iter().filter_map(|l| match &l.from {
            Source::Signal(s) => Some(s.as_str()),
            Source::Output(_) => None,
        })
    }

    /// A component, for setting parameters before the run.
    pub fn component_mut(&mut self, name: &str) -> Result<&mut Instance, FmiError> {
        let i = self.index(name)?;
        Ok(&mut self.comps[i])
    }

    /// The Real output column names (the numbers `run_until` hands to its row callback).
    pub fn output_names(&self) -> Vec<String> {
        self.outputs.iter().map(|o| o.name.clone()).collect()
    }

    /// The column names of the outputs of every other type, after the Real ones (the texts
    /// `run_until` hands to its row callback).
    pub fn text_output_names(&self) -> Vec<String> {
        self.text_outputs.iter().map(|o| o.name.clone()).collect()
    }

    /// Clock outputs, which are not recorded.
    pub fn skipped_outputs(&self) -> &[String] {
        &self.clocks
    }

    /// Checks that every cell of a text table parses as the type of each input its column
    /// drives (numbers for Real inputs), naming the column, the data row and the cell.
    pub fn check_inputs(&self, inputs: &Inputs) -> Result<(), String> {
        for l in &self.links {
            if let Source::Signal(sig) = &l.from {
                inputs.check_column(sig, l.to.ty)?;
            }
        }
        Ok(())
    }
}
