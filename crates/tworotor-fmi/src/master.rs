//! A fixed-step co-simulation master over native FMU instances.
//!
//! Coupling is Gauss-Seidel in the components' order: at each communication point t_k, each
//! component in turn gets its inputs (from the scenario, and from the connected outputs as they
//! are at that moment, so a later component sees the outputs an earlier one produced for this
//! step) and then steps from t_k to t_k + h. With the controller listed before the plant this is
//! the loop of `tworotor simulate`: the controller reads the sensors at t_k, the plant then holds
//! the command over [t_k, t_k+1). A row of outputs is written after each communication point's
//! steps (and one at the start).

use super::{FmiError, Fmu, Instance, StepEnd, Value, VarType};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use tworotor_core::scenario::Scenario;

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
    /// A CSV table with cells that are not numbers (String or Binary inputs): as `Table`, each
    /// cell parsed by the type of the input it drives.
    Text {
        names: Vec<String>,
        times: Vec<f64>,
        rows: Vec<Vec<String>>,
    },
}

/// A connection or a driven input whose types are not both Real: moved one value at a time.
#[derive(Debug, Clone)]
struct ExtraLink {
    /// Component and output (None: driven by the signal of this index in `driven_extra`).
    from: Option<(usize, u32, VarType)>,
    to: usize,
    to_vr: u32,
    to_ty: VarType,
}

/// A co-simulation of several components.
#[derive(Debug)]
pub struct Master {
    comps: Vec<Instance>,
    links: Vec<Link>,
    /// (component, input vr, input name) driven by the inputs.
    driven: Vec<(usize, u32, String)>,
    outputs: Vec<(usize, u32, String)>,
    /// Outputs of the other types (one text column each, after the Real ones).
    extra_outputs: Vec<(usize, u32, VarType, String)>,
    /// Connections and driven inputs of the other types; a driven one names its signal.
    extra_links: Vec<(ExtraLink, Option<String>)>,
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
        let (mut outputs, mut extra_outputs, mut clocks) = (Vec::new(), Vec::new(), Vec::new());
        for (i, c) in comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("output") {
                let col = format!("{}.{}", c.name(), v.name);
                match v.ty {
                    VarType::Real => outputs.push((i, v.vr, col)),
                    VarType::Clock | VarType::Other => clocks.push(col),
                    ty => extra_outputs.push((i, v.vr, ty, col)),
                }
            }
        }
        Ok(Master {
            comps,
            links: Vec::new(),
            driven: Vec::new(),
            outputs,
            extra_outputs,
            extra_links: Vec::new(),
            clocks,
        })
    }

    /// `instance.variable` of component `i`'s variable `vr` of type `ty`.
    fn full_name(&self, i: usize, vr: u32, ty: Option<VarType>) -> String {
        let c = &self.comps[i];
        let v = c
            .fmu()
            .md
            .variables
            .iter()
            .find(|v| v.vr == vr && ty.is_none_or(|t| t == v.ty));
        format!(
            "{}.{}",
            c.name(),
            v.map_or_else(|| format!("valueReference {vr}"), |v| v.name.clone())
        )
    }

    /// The output connected to input `vr` of component `i`, if one is.
    fn source_of(&self, i: usize, vr: u32) -> Option<String> {
        self.links
            .iter()
            .find(|l| l.to == i && l.to_vr == vr)
            .map(|l| self.full_name(l.from, l.from_vr, Some(VarType::Real)))
            .or_else(|| {
                self.extra_links.iter().find_map(|(l, _)| match l.from {
                    Some((c, fvr, ty)) if l.to == i && l.to_vr == vr => {
                        Some(self.full_name(c, fvr, Some(ty)))
                    }
                    _ => None,
                })
            })
    }

    /// Inputs (`instance.variable`, start value) that nothing drives: neither connected nor
    /// driven by a signal that `inputs` has (with `None`: by any signal). They stay at their
    /// start values unless set.
    pub fn free_inputs(&self, inputs: Option<&Inputs>) -> Vec<(String, String)> {
        let names = inputs.map(signal_names);
        let has = |sig: &str| names.as_ref().is_none_or(|n| n.iter().any(|x| x == sig));
        let mut free = Vec::new();
        for (i, c) in self.comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("input") {
                let used = self.links.iter().any(|l| l.to == i && l.to_vr == v.vr)
                    || self
                        .driven
                        .iter()
                        .any(|d| d.0 == i && d.1 == v.vr && has(d.2.as_str()))
                    || self.extra_links.iter().any(|(l, sig)| {
                        l.to == i && l.to_vr == v.vr && sig.as_deref().is_none_or(has)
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

    /// Connects `from.output` to `to.input` (names `instance.variable`); an input takes one
    /// connection.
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
        let (from_vr, from_ty) = self.recordable(fi, &fv)?;
        let (to_vr, to_ty) = self.recordable(ti, &tv)?;
        let cz = self.comps[ti]
            .fmu()
            .md
            .variable(&tv)
            .map(|v| v.causality.clone())
            .unwrap_or_default();
        if cz != "input" {
            return Err(FmiError::Other(format!(
                "{to} is not an input (its causality is '{cz}')"
            )));
        }
        let fz = self.comps[fi]
            .fmu()
            .md
            .variable(&fv)
            .map(|v| v.causality.clone())
            .unwrap_or_default();
        if fz != "output" {
            return Err(FmiError::Other(format!(
                "connection {from}={to}: {from} is not an output (its causality is '{fz}')"
            )));
        }
        if let Some(other) = self.source_of(ti, to_vr) {
            return Err(FmiError::Other(format!(
                "connection {from}={to}: {to} is already connected to {other}; an input takes one connection"
            )));
        }
        if from_ty == VarType::Real && to_ty == VarType::Real {
            self.links.push(Link {
                from: fi,
                from_vr,
                to: ti,
                to_vr,
            });
        } else {
            self.extra_links.push((
                ExtraLink {
                    from: Some((fi, from_vr, from_ty)),
                    to: ti,
                    to_vr,
                    to_ty,
                },
                None,
            ));
        }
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
        let (inst, var) = target
            .split_once('.')
            .ok_or_else(|| FmiError::Other(format!("'{target}' is not instance.variable")))?;
        let i = self.index(inst)?;
        let (vr, ty) = self.recordable(i, var)?;
        if ty == VarType::Real {
            self.driven.push((i, vr, signal.to_string()));
        } else {
            self.extra_links.push((
                ExtraLink {
                    from: None,
                    to: i,
                    to_vr: vr,
                    to_ty: ty,
                },
                Some(signal.to_string()),
            ));
        }
        Ok(())
    }

    /// Drives every unconnected input named like a signal of `inputs` (for a scenario:
    /// `theta_ref`).
    pub fn drive_unconnected(&mut self, inputs: &Inputs) -> Result<(), FmiError> {
        let signals = signal_names(inputs);
        let mut todo = Vec::new();
        let mut free = Vec::new();
        let mut matched: Vec<String> = Vec::new();
        // (system signal, the column that drives it under its component-qualified name).
        let mut aliases: Vec<(String, String)> = Vec::new();
        for (i, c) in self.comps.iter().enumerate() {
            for v in c.fmu().md.with_causality("input") {
                let full = format!("{}.{}", c.name(), v.name);
                let connected = self.links.iter().any(|l| l.to == i && l.to_vr == v.vr)
                    || self
                        .extra_links
                        .iter()
                        .any(|(l, s)| s.is_none() && l.to == i && l.to_vr == v.vr);
                if connected {
                    continue;
                }
                // The signal already driving this input (an SSP system input), if any.
                let by = self
                    .driven
                    .iter()
                    .find(|d| d.0 == i && d.1 == v.vr)
                    .map(|d| d.2.clone())
                    .or_else(|| {
                        self.extra_links
                            .iter()
                            .find(|(l, _)| l.to == i && l.to_vr == v.vr)
                            .and_then(|(_, s)| s.clone())
                    });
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
            for d in self.driven.iter_mut().filter(|d| d.2 == sig) {
                d.2 = col.clone();
            }
            for (_, s) in self.extra_links.iter_mut() {
                if s.as_deref() == Some(sig.as_str()) {
                    *s = Some(col.clone());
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
        self.driven
            .iter()
            .map(|d| d.2.as_str())
            .chain(self.extra_links.iter().filter_map(|(_, s)| s.as_deref()))
    }

    /// A component, for setting parameters before the run.
    pub fn component_mut(&mut self, name: &str) -> Result<&mut Instance, FmiError> {
        let i = self.index(name)?;
        Ok(&mut self.comps[i])
    }

    /// The Real output column names (the numbers `run` hands to its row callback).
    pub fn output_names(&self) -> Vec<String> {
        self.outputs.iter().map(|o| o.2.clone()).collect()
    }

    /// The column names of the outputs of every other type, after the Real ones (the texts
    /// `run_until` hands to its row callback).
    pub fn text_output_names(&self) -> Vec<String> {
        self.extra_outputs.iter().map(|o| o.3.clone()).collect()
    }

    /// Clock outputs, which are not recorded.
    pub fn skipped_outputs(&self) -> &[String] {
        &self.clocks
    }

    /// The row of a table at time t (sample and hold), advancing `cursor`.
    fn row_at(times: impl Fn(usize) -> f64, len: usize, t: f64, cursor: &mut usize) -> usize {
        while *cursor + 1 < len && times(*cursor + 1) <= t + 1e-12 {
            *cursor += 1;
        }
        *cursor
    }

    fn signal(inputs: &Inputs, name: &str, t: f64, cursor: &mut usize) -> Option<f64> {
        match inputs {
            Inputs::Scenario(s) => (name == "theta_ref").then(|| s.reference(t)),
            Inputs::Table { names, rows } => {
                let col = names.iter().position(|n| n == name)?;
                let r = Self::row_at(|k| rows[k][0], rows.len(), t, cursor);
                rows.get(r).map(|r| r[col + 1])
            }
            Inputs::Text { names, times, rows } => {
                let col = names.iter().position(|n| n == name)?;
                let r = Self::row_at(|k| times[k], times.len(), t, cursor);
                rows.get(r).and_then(|r| r[col].trim().parse().ok())
            }
        }
    }

    /// A signal as a value of type `ty`, or an error naming the signal and the time.
    fn signal_value(
        inputs: &Inputs,
        name: &str,
        ty: VarType,
        t: f64,
        cursor: &mut usize,
    ) -> Result<Option<Value>, FmiError> {
        let bad = |msg: String| FmiError::Other(format!("scenario '{name}' at t = {t}: {msg}"));
        match inputs {
            Inputs::Text { names, times, rows } => {
                let Some(col) = names.iter().position(|n| n == name) else {
                    return Ok(None);
                };
                let r = Self::row_at(|k| times[k], times.len(), t, cursor);
                match rows.get(r) {
                    Some(row) => Value::parse(ty, &row[col]).map(Some).map_err(bad),
                    None => Ok(None),
                }
            }
            _ => match Self::signal(inputs, name, t, cursor) {
                Some(v) => Value::from_f64(ty, v).map(Some).map_err(bad),
                None => Ok(None),
            },
        }
    }

    /// Moves the values of component `i`'s non-Real inputs (connections and signals) at t.
    fn set_extra_inputs(
        &mut self,
        i: usize,
        inputs: &Inputs,
        t: f64,
        cursors: &mut [usize],
    ) -> Result<(), FmiError> {
        for ((l, sig), cursor) in self.extra_links.iter().zip(cursors.iter_mut()) {
            if l.to != i {
                continue;
            }
            let (to_vr, to_ty) = (l.to_vr, l.to_ty);
            let v = match (l.from, sig) {
                (Some((c, vr, ty)), _) => Some(self.comps[c].get_value(vr, ty)?),
                (None, Some(name)) => Self::signal_value(inputs, name, to_ty, t, cursor)?,
                (None, None) => None,
            };
            if let Some(v) = v {
                self.comps[i].set_value(to_vr, to_ty, &v)?;
            }
        }
        Ok(())
    }

    /// Checks that every cell of a text table parses as the type of each input its column
    /// drives (numbers for Real inputs), naming the column, the data row and the cell.
    pub fn check_inputs(&self, inputs: &Inputs) -> Result<(), String> {
        let Inputs::Text { names, rows, .. } = inputs else {
            return Ok(());
        };
        let reals = self.driven.iter().map(|d| (d.2.as_str(), VarType::Real));
        let extras = self
            .extra_links
            .iter()
            .filter_map(|(l, s)| s.as_deref().map(|s| (s, l.to_ty)));
        for (sig, ty) in reals.chain(extras) {
            let Some(col) = names.iter().position(|n| n == sig) else {
                continue;
            };
            for (k, r) in rows.iter().enumerate() {
                let ok = match ty {
                    VarType::Real => r[col].trim().parse::<f64>().is_ok_and(f64::is_finite),
                    _ => Value::parse(ty, &r[col]).is_ok(),
                };
                if !ok {
                    return Err(format!(
                        "column '{sig}', data row {}: '{}' is not a valid {ty:?}",
                        k + 1,
                        r[col]
                    ));
                }
            }
        }
        Ok(())
    }

    /// The current texts of the non-Real outputs.
    fn read_extra_outputs(&mut self, texts: &mut [String]) -> Result<(), FmiError> {
        for (k, (c, vr, ty, _)) in self.extra_outputs.iter().enumerate() {
            texts[k] = match (*ty, self.comps[*c].get_value(*vr, *ty)?) {
                // A Float32 in its own shortest form (0.2, not the widened 0.20000000298023224).
                (VarType::Float32, Value::F64(x)) => {
                    zmij::Buffer::new().format(x as f32).to_string()
                }
                (_, v) => v.to_text(),
            };
        }
        Ok(())
    }

    /// Runs from `start` for `n` steps of `h` (see [`Master::run_until`]).
    pub fn run(
        &mut self,
        inputs: &Inputs,
        start: f64,
        h: f64,
        n: u64,
        mut row: impl FnMut(f64, &[f64]) -> Result<(), FmiError>,
        progress: impl FnMut(u64),
    ) -> Result<RunEnd, FmiError> {
        self.run_until(
            inputs,
            start,
            start + n as f64 * h,
            h,
            |t, v, _| row(t, v),
            progress,
        )
    }

    /// Runs from `start` to exactly `stop` by steps of `h` (a shorter last step when `stop` is
    /// not a multiple of `h`, refused up front for an FMU that cannot take one), calling
    /// `row(t, real outputs, texts of the other outputs)` at the start and after each
    /// communication point, and `progress(k)` every 1000 steps.
    ///
    /// In initialization mode each component gets its inputs at `start` (the scenario's and
    /// the connected outputs', in Gauss-Seidel order), so the first row sees them. Each
    /// component is then called three times per step: one set of all its inputs, the step, one
    /// get of all its outputs (which feed the later components and the row). A component that
    /// ends the simulation stops the run normally: the last row is at its end time, with the
    /// outputs as they are then (the components after it in the order have not taken that
    /// step).
    pub fn run_until(
        &mut self,
        inputs: &Inputs,
        start: f64,
        stop: f64,
        h: f64,
        mut row: impl FnMut(f64, &[f64], &[String]) -> Result<(), FmiError>,
        mut progress: impl FnMut(u64),
    ) -> Result<RunEnd, FmiError> {
        let grid = Grid::new(start, stop, h)?;
        self.check_inputs(inputs)
            .map_err(|msg| FmiError::Other(format!("scenario: {msg}")))?;
        let has_extra = !self.extra_outputs.is_empty() || !self.extra_links.is_empty();
        let mut texts = vec![String::new(); self.extra_outputs.len()];
        let mut extra_cursors = vec![0usize; self.extra_links.len()];
        if let Some(last) = grid.short_last {
            if let Some(c) = self
                .comps
                .iter()
                .find(|c| !c.fmu().md.can_handle_variable_step)
            {
                return Err(FmiError::Other(format!(
                    "--stop {stop} is not a multiple of --step {h}: the last step would be {last} s, and {} (instance '{}') cannot take a variable communication step (canHandleVariableCommunicationStepSize is not true)",
                    c.fmu().path.display(),
                    c.name()
                )));
            }
        }
        enum Src {
            Out(usize),
            Signal(usize),
        }
        let nc = self.comps.len();
        // Outputs: one flat buffer, component i owning out_range[i].
        let mut out_vrs: Vec<Vec<u32>> = vec![Vec::new(); nc];
        let mut out_range = vec![0..0; nc];
        let mut flat_pos = Vec::with_capacity(self.outputs.len());
        {
            let mut at = 0;
            for (i, r) in out_range.iter_mut().enumerate() {
                let start_at = at;
                for (c, vr, _) in &self.outputs {
                    if *c == i {
                        out_vrs[i].push(*vr);
                        at += 1;
                    }
                }
                *r = start_at..at;
            }
            for (c, vr, _) in &self.outputs {
                let k = out_vrs[*c].iter().position(|v| v == vr).unwrap_or(0);
                flat_pos.push(out_range[*c].start + k);
            }
        }
        let signals: Vec<String> = self.driven.iter().map(|d| d.2.clone()).collect();
        let mut in_vrs: Vec<Vec<u32>> = vec![Vec::new(); nc];
        let mut srcs: Vec<Vec<Src>> = (0..nc).map(|_| Vec::new()).collect();
        for (k, d) in self.driven.iter().enumerate() {
            in_vrs[d.0].push(d.1);
            srcs[d.0].push(Src::Signal(k));
        }
        for l in &self.links {
            let p = out_vrs[l.from].iter().position(|v| *v == l.from_vr).ok_or_else(|| {
                FmiError::Other(format!(
                    "a connection starts at a variable of '{}' that is not one of its Real outputs",
                    self.comps[l.from].name()
                ))
            })?;
            in_vrs[l.to].push(l.to_vr);
            srcs[l.to].push(Src::Out(out_range[l.from].start + p));
        }
        let mut in_buf: Vec<Vec<f64>> = in_vrs.iter().map(|v| vec![0.0; v.len()]).collect();
        let total = out_range.last().map_or(0, |r| r.end);
        let mut flat = vec![0.0; total];
        let mut rowbuf = vec![0.0; self.outputs.len()];
        let mut cursor = 0usize;
        let mut sig = vec![0.0; signals.len()];
        let take_signals = |t: f64, cursor: &mut usize, sig: &mut [f64]| {
            for (s, name) in signals.iter().enumerate() {
                if let Some(v) = Self::signal(inputs, name, t, cursor) {
                    sig[s] = v;
                }
            }
        };
        let fill = |buf: &mut [f64], srcs: &[Src], flat: &[f64], sig: &[f64]| {
            for (b, src) in buf.iter_mut().zip(srcs) {
                *b = match src {
                    Src::Out(p) => flat[*p],
                    Src::Signal(s) => sig[*s],
                };
            }
        };
        for c in &mut self.comps {
            c.enter_initialization(start, None)?;
        }
        // The inputs at the start time, in initialization mode (as fmpy applies them).
        take_signals(start, &mut cursor, &mut sig);
        for i in 0..nc {
            self.comps[i].get_reals(&out_vrs[i], &mut flat[out_range[i].clone()])?;
        }
        for i in 0..nc {
            if !in_vrs[i].is_empty() {
                fill(&mut in_buf[i], &srcs[i], &flat, &sig);
                self.comps[i].set_reals(&in_vrs[i], &in_buf[i])?;
            }
            if has_extra {
                self.set_extra_inputs(i, inputs, start, &mut extra_cursors)?;
            }
            self.comps[i].get_reals(&out_vrs[i], &mut flat[out_range[i].clone()])?;
        }
        for c in &mut self.comps {
            c.exit_initialization()?;
        }
        for i in 0..nc {
            self.comps[i].get_reals(&out_vrs[i], &mut flat[out_range[i].clone()])?;
        }
        for (k, p) in flat_pos.iter().enumerate() {
            rowbuf[k] = flat[*p];
        }
        self.read_extra_outputs(&mut texts)?;
        row(start, &rowbuf, &texts)?;
        for k in 0..grid.n {
            let (t, hk, t_next) = grid.step(k);
            take_signals(t, &mut cursor, &mut sig);
            let mut ended = None;
            for i in 0..nc {
                if !in_vrs[i].is_empty() {
                    fill(&mut in_buf[i], &srcs[i], &flat, &sig);
                    self.comps[i].set_reals(&in_vrs[i], &in_buf[i])?;
                }
                if has_extra {
                    self.set_extra_inputs(i, inputs, t, &mut extra_cursors)?;
                }
                let end = self.comps[i].step(t, hk)?;
                self.comps[i].get_reals(&out_vrs[i], &mut flat[out_range[i].clone()])?;
                if let StepEnd::Terminated { time } = end {
                    ended = Some((i, time));
                    break;
                }
            }
            for (j, p) in flat_pos.iter().enumerate() {
                rowbuf[j] = flat[*p];
            }
            if !texts.is_empty() {
                self.read_extra_outputs(&mut texts)?;
            }
            if let Some((i, time)) = ended {
                row(time, &rowbuf, &texts)?;
                return Ok(RunEnd::Terminated {
                    instance: self.comps[i].name().to_string(),
                    time,
                });
            }
            row(t_next, &rowbuf, &texts)?;
            if k % 1000 == 0 {
                progress(k);
            }
        }
        Ok(RunEnd::Completed { time: stop })
    }
}

/// The signals a run's inputs have: `theta_ref` for a scenario, a table's columns.
fn signal_names(inputs: &Inputs) -> Vec<String> {
    match inputs {
        Inputs::Scenario(_) => vec!["theta_ref".into()],
        Inputs::Table { names, .. } | Inputs::Text { names, .. } => names.clone(),
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    /// At the stop time.
    Completed { time: f64 },
    /// A component ended the simulation at `time`.
    Terminated { instance: String, time: f64 },
}

/// The communication points from `start` to `stop` by `h`: start + k h while that is before
/// `stop`, then `stop` (a point within 1e-9 relative of `stop` counts as it, as in fmpy's
/// `math.isclose`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Grid {
    start: f64,
    stop: f64,
    h: f64,
    /// Steps.
    n: u64,
    /// The last step's size when it is shorter than h.
    short_last: Option<f64>,
}

fn isclose(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

impl Grid {
    fn new(start: f64, stop: f64, h: f64) -> Result<Grid, FmiError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(FmiError::Other(format!("step = {h}: must be positive")));
        }
        if !(start.is_finite() && stop.is_finite() && stop > start) {
            return Err(FmiError::Other(format!(
                "stop = {stop}: must be finite and after the start time {start}"
            )));
        }
        let span = (stop - start) / h;
        if span > 1e12 {
            return Err(FmiError::Other(format!(
                "stop = {stop} with step = {h} is {span:e} steps: more than 10^12"
            )));
        }
        let at = |k: u64| start + k as f64 * h;
        let mut m = span.floor() as u64;
        while m > 0 && at(m) > stop && !isclose(at(m), stop) {
            m -= 1;
        }
        while at(m + 1) < stop || isclose(at(m + 1), stop) {
            m += 1;
        }
        // Now at(m) <= stop (or close to it) and at(m + 1) is past it.
        Ok(if m > 0 && isclose(at(m), stop) {
            Grid {
                start,
                stop,
                h,
                n: m,
                short_last: None,
            }
        } else {
            Grid {
                start,
                stop,
                h,
                n: m + 1,
                short_last: Some(stop - at(m)),
            }
        })
    }

    /// Step k: (t_k, its size, the next communication point).
    fn step(&self, k: u64) -> (f64, f64, f64) {
        let t = self.start + k as f64 * self.h;
        if k + 1 == self.n && self.short_last.is_some() {
            (t, self.stop - t, self.stop)
        } else {
            (t, self.h, self.start + (k + 1) as f64 * self.h)
        }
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
    let dir = super::unzip(path)?;
    // Every FMU is unpacked again on its own, so the SSP's directory goes in every case.
    let r = load_ssp_from(path, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    r
}

fn load_ssp_from(path: &Path, dir: &Path) -> Result<SspSystem, FmiError> {
    use quick_xml::events::Event;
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
    let mut master = Master::new(insts).map_err(|e| bad(e.to_string()))?;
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
    Ok(SspSystem {
        master,
        inputs,
        fmus,
    })
}

/// A CSV field: as is, or quoted (RFC 4180) when it holds a comma, a quote or a line break.
fn csv_cell(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

/// Rows per chunk handed to the formatting thread.
const CSV_CHUNK_ROWS: usize = 2048;

/// A CSV of the run: `time` and one column per output, numbers in shortest round-trip form.
///
/// The stepping thread only copies each row's numbers into a chunk; a second thread formats the
/// chunks (zmij: shortest round trip, like ryu but faster) and writes them, so formatting overlaps the stepping. A write error stops the
/// writer and is returned by the next `row` or by `finish`; nothing is dropped silently.
#[derive(Debug)]
pub struct CsvOut {
    tx: Option<std::sync::mpsc::SyncSender<(Vec<f64>, Vec<String>)>>,
    back: std::sync::mpsc::Receiver<Vec<f64>>,
    chunk: Vec<f64>,
    /// The text cells of the chunk's rows, `n_text` per row.
    texts: Vec<String>,
    n_text: usize,
    width: usize,
    writer: Option<std::thread::JoinHandle<Result<(), FmiError>>>,
    path: std::path::PathBuf,
}

impl CsvOut {
    /// Creates the file, writes the header and starts the writer thread.
    pub fn create(path: &Path, names: &[String]) -> Result<Self, FmiError> {
        Self::create_with_text(path, names, &[])
    }

    /// As `create`, with text columns after the numeric ones (CSV-quoted where needed).
    pub fn create_with_text(
        path: &Path,
        names: &[String],
        text_names: &[String],
    ) -> Result<Self, FmiError> {
        let err = |e: std::io::Error| FmiError::File {
            path: path.to_path_buf(),
            msg: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(err)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        let mut h = String::from("time");
        for n in names.iter().chain(text_names) {
            h.push(',');
            h.push_str(&csv_cell(n));
        }
        h.push('\n');
        w.write_all(h.as_bytes()).map_err(err)?;
        let width = names.len() + 1;
        let n_text = text_names.len();
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<f64>, Vec<String>)>(4);
        let (back_tx, back) = std::sync::mpsc::sync_channel::<Vec<f64>>(6);
        let p = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("csv-writer".into())
            .spawn(move || {
                let err = |e: std::io::Error| FmiError::File {
                    path: p.clone(),
                    msg: e.to_string(),
                };
                let mut text: Vec<u8> = Vec::with_capacity(CSV_CHUNK_ROWS * width * 20);
                let mut b = zmij::Buffer::new();
                for (chunk, cells) in rx {
                    text.clear();
                    for (k, row) in chunk.chunks_exact(width).enumerate() {
                        for (j, v) in row.iter().enumerate() {
                            if j > 0 {
                                text.push(b',');
                            }
                            text.extend_from_slice(b.format(*v).as_bytes());
                        }
                        for c in cells.iter().skip(k * n_text).take(n_text) {
                            text.push(b',');
                            text.extend_from_slice(csv_cell(c).as_bytes());
                        }
                        text.push(b'\n');
                    }
                    w.write_all(&text).map_err(err)?;
                    let _ = back_tx.try_send(chunk);
                }
                // Flushed and closed, not fsynced: a full disk shows at write time (the file
                // system reserves the space then), and an OS crash is not this file's concern.
                w.flush().map_err(err)
            })
            .map_err(|e| FmiError::Other(format!("cannot start the CSV writer: {e}")))?;
        Ok(CsvOut {
            tx: Some(tx),
            back,
            chunk: Vec::with_capacity(CSV_CHUNK_ROWS * width),
            texts: Vec::new(),
            n_text,
            width,
            writer: Some(writer),
            path: path.to_path_buf(),
        })
    }

    /// The writer's error after it stopped (or a generic one if it panicked).
    fn writer_error(&mut self) -> FmiError {
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(Err(e))) => e,
            _ => FmiError::File {
                path: self.path.clone(),
                msg: "the CSV writer stopped".into(),
            },
        }
    }

    fn send(&mut self) -> Result<(), FmiError> {
        let next = self
            .back
            .try_recv()
            .map(|mut v| {
                v.clear();
                v
            })
            .unwrap_or_else(|_| Vec::with_capacity(CSV_CHUNK_ROWS * self.width));
        let full = std::mem::replace(&mut self.chunk, next);
        let cells = std::mem::take(&mut self.texts);
        let sent = self
            .tx
            .as_ref()
            .is_some_and(|tx| tx.send((full, cells)).is_ok());
        if sent {
            Ok(())
        } else {
            Err(self.writer_error())
        }
    }

    /// Appends one row.
    pub fn row(&mut self, t: f64, vals: &[f64]) -> Result<(), FmiError> {
        self.row_with_text(t, vals, &[])
    }

    /// Appends one row with its text cells.
    pub fn row_with_text(
        &mut self,
        t: f64,
        vals: &[f64],
        cells: &[String],
    ) -> Result<(), FmiError> {
        if vals.len() + 1 != self.width || cells.len() != self.n_text {
            return Err(FmiError::Other(format!(
                "CSV row of {} values and {} texts for {} numeric and {} text columns",
                vals.len() + 1,
                cells.len(),
                self.width,
                self.n_text
            )));
        }
        self.texts.extend_from_slice(cells);
        self.chunk.push(t);
        self.chunk.extend_from_slice(vals);
        if self.chunk.len() >= CSV_CHUNK_ROWS * self.width {
            self.send()?;
        }
        Ok(())
    }

    /// Writes what is left and flushes the file; a failure here (a full disk) is an error, not
    /// silently dropped.
    pub fn finish(mut self) -> Result<(), FmiError> {
        if !self.chunk.is_empty() {
            self.send()?;
        }
        self.tx = None;
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(r)) => r,
            _ => Err(FmiError::File {
                path: self.path.clone(),
                msg: "the CSV writer panicked".into(),
            }),
        }
    }
}

impl Drop for CsvOut {
    fn drop(&mut self) {
        // Not finished (an error elsewhere): the rows of the last, partial chunk go to the
        // writer too, which writes everything it has and stops.
        if !self.chunk.is_empty() {
            let last = (
                std::mem::take(&mut self.chunk),
                std::mem::take(&mut self.texts),
            );
            if let Some(tx) = &self.tx {
                let _ = tx.send(last);
            }
        }
        self.tx = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod csv_tests {
    use super::*;

    #[test]
    fn rows_are_written_in_order_with_shortest_round_trip_numbers() {
        let p = std::env::temp_dir().join(format!("tworotor-csvout-{}.csv", std::process::id()));
        let names = vec!["a.x".to_string(), "b.y".to_string()];
        let mut c = CsvOut::create(&p, &names).expect("create");
        let n = 3 * CSV_CHUNK_ROWS + 17;
        for k in 0..n {
            let t = k as f64 * 0.0243;
            c.row(t, &[t.sin(), -1.0 / (k as f64 + 1.0)]).expect("row");
        }
        c.finish().expect("finish");
        let text = std::fs::read_to_string(&p).expect("read");
        let _ = std::fs::remove_file(&p);
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("time,a.x,b.y"));
        let mut count = 0;
        for (k, l) in lines.enumerate() {
            let v: Vec<f64> = l.split(',').map(|s| s.parse().expect("number")).collect();
            let t = k as f64 * 0.0243;
            assert_eq!(v, vec![t, t.sin(), -1.0 / (k as f64 + 1.0)], "row {k}");
            count += 1;
        }
        assert_eq!(count, n);
    }

    #[test]
    fn a_dropped_writer_keeps_every_row_of_its_last_chunk() {
        // An error elsewhere drops the CsvOut unfinished: the partial chunk is written too.
        let p = std::env::temp_dir().join(format!("tworotor-csvdrop-{}.csv", std::process::id()));
        let n = CSV_CHUNK_ROWS + 123;
        {
            let mut c = CsvOut::create(&p, &["x".to_string()]).expect("create");
            for k in 0..n {
                c.row(k as f64, &[2.0 * k as f64]).expect("row");
            }
        }
        let text = std::fs::read_to_string(&p).expect("read");
        let _ = std::fs::remove_file(&p);
        let rows: Vec<&str> = text.lines().skip(1).collect();
        assert_eq!(rows.len(), n);
        let last: Vec<f64> = rows[n - 1]
            .split(',')
            .map(|x| x.parse().expect("number"))
            .collect();
        assert_eq!(last, [(n - 1) as f64, 2.0 * (n - 1) as f64]);
    }

    #[test]
    fn the_grid_ends_exactly_at_stop() {
        let check = |start: f64, stop: f64, h: f64, n: u64, last: Option<f64>| {
            let g = Grid::new(start, stop, h).expect("grid");
            assert_eq!(
                (g.n, g.short_last.is_some()),
                (n, last.is_some()),
                "{start} {stop} {h}"
            );
            if let Some(l) = last {
                assert!((g.short_last.unwrap_or(0.0) - l).abs() < 1e-12, "{g:?}");
            }
            assert_eq!(
                g.step(n - 1).2,
                if last.is_some() {
                    stop
                } else {
                    start + n as f64 * h
                }
            );
        };
        check(0.0, 0.25, 0.1, 3, Some(0.05));
        check(0.0, 1.005, 0.01, 101, Some(0.005));
        check(0.0, 1.0, 0.1, 10, None);
        check(0.0, 0.3, 0.1, 3, None); // 3 * 0.1 = 0.30000000000000004: close to 0.3
        check(0.0, 20.0, 0.0243, 824, Some(20.0 - 823.0 * 0.0243));
        check(0.0, 0.01, 0.1, 1, Some(0.01));
        assert!(Grid::new(0.0, 1.0, 0.0).is_err());
        assert!(Grid::new(1.0, 1.0, 0.1).is_err());
        assert!(Grid::new(0.0, f64::NAN, 0.1).is_err());
    }

    #[test]
    fn a_full_disk_is_an_error_naming_the_file() {
        let p = Path::new("/dev/full");
        if !p.exists() {
            return;
        }
        let mut c = match CsvOut::create(p, &["x".to_string()]) {
            Ok(c) => c,
            Err(e) => {
                assert!(e.to_string().contains("/dev/full"), "{e}");
                return;
            }
        };
        let mut failed = None;
        for k in 0..20 * CSV_CHUNK_ROWS {
            if let Err(e) = c.row(k as f64, &[1.5]) {
                failed = Some(e);
                break;
            }
        }
        let e = match failed {
            Some(e) => e,
            None => c.finish().expect_err("a full disk fails"),
        };
        assert!(e.to_string().contains("/dev/full"), "{e}");
    }

    #[test]
    fn a_row_of_the_wrong_width_is_refused() {
        let p = std::env::temp_dir().join(format!("tworotor-csvw-{}.csv", std::process::id()));
        let mut c = CsvOut::create(&p, &["x".to_string()]).expect("create");
        assert!(c.row(0.0, &[1.0, 2.0]).is_err());
        drop(c);
        let _ = std::fs::remove_file(&p);
    }
}
