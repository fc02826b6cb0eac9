//! A run: the master's links compiled once into a plan (for each component its Real inputs as
//! one array set in one call, its Real outputs as one range of a flat buffer got in one call,
//! the other types one value at a time), then initialization and every step through the same
//! exchange of values.

use super::grid::Grid;
use super::{Inputs, Master, RunEnd, Source};
use crate::{FmiError, StepEnd, Value, VarType};
use std::ops::Range;

/// Where a Real input's value is taken from.
#[derive(Debug, Clone, Copy)]
enum Feed {
    /// The flat buffer of outputs, at this position.
    Output(usize),
    /// The Real signal of this index.
    Signal(usize),
}

/// One component's part of the plan.
#[derive(Debug)]
struct Stage {
    out_vrs: Vec<u32>,
    /// Its outputs' range in the flat buffer.
    out: Range<usize>,
    in_vrs: Vec<u32>,
    feeds: Vec<Feed>,
    in_buf: Vec<f64>,
    /// Its non-Real inputs: (the master's link index, that signal's table cursor).
    others: Vec<(usize, usize)>,
}

/// The compiled run.
#[derive(Debug)]
struct Plan {
    stages: Vec<Stage>,
    /// Every component's Real outputs as last got.
    flat: Vec<f64>,
    /// The Real signals: names, values at the current time, and the table cursor they share.
    signals: Vec<String>,
    values: Vec<f64>,
    cursor: usize,
    /// The recorded Real columns' positions in `flat`, and the row handed out.
    columns: Vec<usize>,
    row: Vec<f64>,
    texts: Vec<String>,
}

impl Plan {
    /// The Real signals at time t.
    fn take_signals(&mut self, inputs: &Inputs, t: f64) {
        for (v, name) in self.values.iter_mut().zip(&self.signals) {
            if let Some(x) = inputs.signal(name, t, &mut self.cursor) {
                *v = x;
            }
        }
    }

    /// The row of the recorded Real outputs, from the flat buffer.
    fn fill_row(&mut self) {
        for (r, p) in self.row.iter_mut().zip(&self.columns) {
            *r = self.flat[*p];
        }
    }
}

impl Master {
    /// The plan of a run: outputs and inputs per component, in the master's order, Real signals
    /// before connections.
    fn compile(&self) -> Result<Plan, FmiError> {
        let n = self.comps.len();
        let mut stages = Vec::with_capacity(n);
        let mut at = 0;
        for i in 0..n {
            let out_vrs: Vec<u32> = self
                .outputs
                .iter()
                .filter(|c| c.port.comp == i)
                .map(|c| c.port.vr)
                .collect();
            let out = at..at + out_vrs.len();
            at = out.end;
            stages.push(Stage {
                out_vrs,
                out,
                in_vrs: Vec::new(),
                feeds: Vec::new(),
                in_buf: Vec::new(),
                others: Vec::new(),
            });
        }
        let flat_pos = |p: super::Port, stages: &[Stage]| -> Option<usize> {
            let s = &stages[p.comp];
            s.out_vrs
                .iter()
                .position(|v| *v == p.vr)
                .map(|k| s.out.start + k)
        };
        let mut signals = Vec::new();
        for l in &self.links {
            if let (Source::Signal(s), VarType::Real) = (&l.from, l.to.ty) {
                let st = &mut stages[l.to.comp];
                st.in_vrs.push(l.to.vr);
                st.feeds.push(Feed::Signal(signals.len()));
                signals.push(s.clone());
            }
        }
        for (k, l) in self.links.iter().enumerate() {
            match (&l.from, l.to.ty) {
                (Source::Output(p), VarType::Real) if p.ty == VarType::Real => {
                    let pos = flat_pos(*p, &stages).ok_or_else(|| {
                        FmiError::Other(format!(
                            "a connection starts at a variable of '{}' that is not one of its Real outputs",
                            self.comps[p.comp].name()
                        ))
                    })?;
                    let st = &mut stages[l.to.comp];
                    st.in_vrs.push(l.to.vr);
                    st.feeds.push(Feed::Output(pos));
                }
                (Source::Signal(_), VarType::Real) => {}
                _ => stages[l.to.comp].others.push((k, 0)),
            }
        }
        for st in &mut stages {
            st.in_buf = vec![0.0; st.in_vrs.len()];
        }
        let columns = self
            .outputs
            .iter()
            .map(|c| flat_pos(c.port, &stages).unwrap_or(0))
            .collect();
        Ok(Plan {
            stages,
            flat: vec![0.0; at],
            values: vec![0.0; signals.len()],
            signals,
            cursor: 0,
            columns,
            row: vec![0.0; self.outputs.len()],
            texts: vec![String::new(); self.text_outputs.len()],
        })
    }

    /// Sets component i's inputs at time t: its Real inputs in one call (from the flat buffer
    /// and the signals as they are now), then the others one by one. The one exchange that
    /// initialization and every step use.
    fn set_inputs(
        &mut self,
        plan: &mut Plan,
        i: usize,
        inputs: &Inputs,
        t: f64,
    ) -> Result<(), FmiError> {
        let st = &mut plan.stages[i];
        if !st.in_vrs.is_empty() {
            for (b, f) in st.in_buf.iter_mut().zip(&st.feeds) {
                *b = match *f {
                    Feed::Output(p) => plan.flat[p],
                    Feed::Signal(s) => plan.values[s],
                };
            }
            self.comps[i].set_reals(&st.in_vrs, &st.in_buf)?;
        }
        for (k, cursor) in &mut st.others {
            let l = &self.links[*k];
            let v = match &l.from {
                Source::Output(p) => Some(self.comps[p.comp].get_value(p.vr, p.ty)?),
                Source::Signal(name) => inputs.value(name, l.to.ty, t, cursor)?,
            };
            if let Some(v) = v {
                let to = l.to;
                self.comps[to.comp].set_value(to.vr, to.ty, &v)?;
            }
        }
        Ok(())
    }

    /// Gets component i's Real outputs into the flat buffer.
    fn get_outputs(&mut self, plan: &mut Plan, i: usize) -> Result<(), FmiError> {
        let st = &plan.stages[i];
        self.comps[i].get_reals(&st.out_vrs, &mut plan.flat[st.out.clone()])
    }

    /// The current texts of the non-Real outputs.
    fn read_text_outputs(&mut self, texts: &mut [String]) -> Result<(), FmiError> {
        for (k, c) in self.text_outputs.iter().enumerate() {
            let p = c.port;
            texts[k] = match (p.ty, self.comps[p.comp].get_value(p.vr, p.ty)?) {
                // A Float32 in its own shortest form (0.2, not the widened 0.20000000298023224).
                (VarType::Float32, Value::F64(x)) => {
                    zmij::Buffer::new().format(x as f32).to_string()
                }
                (_, v) => v.to_text(),
            };
        }
        Ok(())
    }

    /// Initialization mode at `start`: each component gets its inputs (the signals' and the
    /// connected outputs', in Gauss-Seidel order, as fmpy applies them), so the first row sees
    /// them.
    fn initialize(&mut self, plan: &mut Plan, inputs: &Inputs, start: f64) -> Result<(), FmiError> {
        for c in &mut self.comps {
            c.enter_initialization(start, None)?;
        }
        plan.take_signals(inputs, start);
        for i in 0..self.comps.len() {
            self.get_outputs(plan, i)?;
        }
        for i in 0..self.comps.len() {
            self.set_inputs(plan, i, inputs, start)?;
            self.get_outputs(plan, i)?;
        }
        for c in &mut self.comps {
            c.exit_initialization()?;
        }
        for i in 0..self.comps.len() {
            self.get_outputs(plan, i)?;
        }
        Ok(())
    }

    /// One communication step from t by hk: each component sets its inputs, steps and gets its
    /// outputs. Returns the component that ended the simulation, and when, if one did.
    fn step_all(
        &mut self,
        plan: &mut Plan,
        inputs: &Inputs,
        t: f64,
        hk: f64,
    ) -> Result<Option<(usize, f64)>, FmiError> {
        plan.take_signals(inputs, t);
        for i in 0..self.comps.len() {
            self.set_inputs(plan, i, inputs, t)?;
            let end = self.comps[i].step(t, hk)?;
            self.get_outputs(plan, i)?;
            if let StepEnd::Terminated { time } = end {
                return Ok(Some((i, time)));
            }
        }
        Ok(None)
    }

    /// A last step shorter than h needs every FMU to take a variable step.
    fn check_short_last(&self, grid: &Grid, stop: f64, h: f64) -> Result<(), FmiError> {
        let Some(last) = grid.short_last else {
            return Ok(());
        };
        match self
            .comps
            .iter()
            .find(|c| !c.fmu().md.can_handle_variable_step)
        {
            Some(c) => Err(FmiError::Other(format!(
                "--stop {stop} is not a multiple of --step {h}: the last step would be {last} s, and {} (instance '{}') cannot take a variable communication step (canHandleVariableCommunicationStepSize is not true)",
                c.fmu().path.display(),
                c.name()
            ))),
            None => Ok(()),
        }
    }

    /// Runs from `start` to exactly `stop` by steps of `h` (a shorter last step when `stop` is
    /// not a multiple of `h`, refused up front for an FMU that cannot take one), calling
    /// `row(t, real outputs, texts of the other outputs)` at the start and after each
    /// communication point, and `progress(k)` every 1000 steps.
    ///
    /// Each component is called three times per step: one set of all its inputs, the step, one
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
        self.check_short_last(&grid, stop, h)?;
        let mut plan = self.compile()?;
        self.initialize(&mut plan, inputs, start)?;
        plan.fill_row();
        let mut texts = std::mem::take(&mut plan.texts);
        self.read_text_outputs(&mut texts)?;
        row(start, &plan.row, &texts)?;
        for k in 0..grid.n {
            let (t, hk, t_next) = grid.step(k);
            let ended = self.step_all(&mut plan, inputs, t, hk)?;
            plan.fill_row();
            if !texts.is_empty() {
                self.read_text_outputs(&mut texts)?;
            }
            if let Some((i, time)) = ended {
                row(time, &plan.row, &texts)?;
                return Ok(RunEnd::Terminated {
                    instance: self.comps[i].name().to_string(),
                    time,
                });
            }
            row(t_next, &plan.row, &texts)?;
            if k % 1000 == 0 {
                progress(k);
            }
        }
        Ok(RunEnd::Completed { time: stop })
    }
}
