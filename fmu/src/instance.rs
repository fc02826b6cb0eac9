//! An FMU instance independent of the FMI version: the state machine of the standard, typed and
//! checked get/set by value reference, the step, snapshots, and logging.
//!
//! Architecture Invariant: a refused call (bad state, bad value, unknown reference) changes
//! nothing in the instance and is logged with a message that names the problem.

use crate::model::{Model, start_values};
use crate::vars::{Causality, Kind, LOG_CATEGORIES, Ty, Var, Variability};

/// Where the instance is in the standard's state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Phase {
    /// After instantiate (or reset).
    Instantiated,
    /// Between enter and exit initialization mode.
    Initialization,
    /// Stepping (FMI 2 slaveInitialized, FMI 3 step mode).
    Step,
    /// After terminate.
    Terminated,
}

/// Message severity, mapped to the FMI status of the same name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// fmi2OK / fmi3OK.
    Ok,
    /// fmi2Warning / fmi3Warning.
    Warning,
    /// fmi2Error / fmi3Error.
    Error,
}

/// The host's logger.
pub type LogFn = Box<dyn Fn(Severity, &str, &str)>;

/// A refused call: the message for the log.
pub type Refused = String;

/// The saved state of an instance (FMU state).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Snapshot {
    kind: Kind,
    phase: Phase,
    vals: Vec<f64>,
    model: Option<Model>,
    time: f64,
    start: f64,
    stop: Option<f64>,
}

const MAGIC: &[u8; 8] = b"TWOROT01";

impl Snapshot {
    /// The model this state belongs to.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Bytes for fmi*SerializeFMUstate: a magic tag, then postcard.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = MAGIC.to_vec();
        v.extend(postcard::to_allocvec(self).unwrap_or_default());
        v
    }

    /// Parses bytes written by [`Snapshot::to_bytes`].
    pub fn from_bytes(b: &[u8]) -> Result<Snapshot, Refused> {
        let body = b
            .strip_prefix(MAGIC.as_slice())
            .ok_or("serialized state does not start with this FMU's tag")?;
        let mut s: Snapshot =
            postcard::from_bytes(body).map_err(|e| format!("serialized state is corrupt: {e}"))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks a state from outside (deserialized): consistent with its model's variable table,
    /// finite, and with a model `Model::build` would accept.
    fn validate(&mut self) -> Result<(), Refused> {
        let vars = self.kind.vars();
        if self.vals.len() != vars.len() {
            return Err(format!(
                "serialized state refused: {} values for {} variables",
                self.vals.len(),
                vars.len()
            ));
        }
        if let Some((v, x)) = vars.iter().zip(&self.vals).find(|(_, x)| !x.is_finite()) {
            return Err(format!("serialized state refused: {} = {x}", v.name));
        }
        if !self.time.is_finite()
            || !self.start.is_finite()
            || self.stop.is_some_and(|s| !s.is_finite() || s < self.start)
        {
            return Err("serialized state refused: bad start, stop or current time".into());
        }
        match (&mut self.model, self.kind) {
            (None, _) => Ok(()),
            (Some(m @ Model::Controller(_)), Kind::Controller)
            | (Some(m @ Model::Plant(_)), Kind::Plant) => m.validate_restored(),
            _ => Err("serialized state refused: its model is of the other FMU".into()),
        }
    }
}

/// One instance.
pub struct ModelInstance {
    /// Instance name given by the host.
    pub name: String,
    s: Snapshot,
    log: LogFn,
    logging_on: bool,
    categories: [bool; 3],
    /// A communication step longer than the controller's Ts has been warned about.
    long_step_warned: bool,
}

impl std::fmt::Debug for ModelInstance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelInstance")
            .field("name", &self.name)
            .field("phase", &self.s.phase)
            .finish()
    }
}

#[inline]
fn check_value(var: &Var, v: f64) -> Result<(), Refused> {
    // The usual value passes with three compares; the message is built out of line.
    if v.is_finite() && var.min.is_none_or(|m| v >= m) && var.max.is_none_or(|m| v <= m) {
        Ok(())
    } else {
        Err(value_refused(var, v))
    }
}

/// Why `check_value` refused `v` (cold: only a wrong value gets here).
#[cold]
#[inline(never)]
fn value_refused(var: &Var, v: f64) -> Refused {
    if !v.is_finite() {
        return format!("{} = {v} refused: values must be finite", var.name);
    }
    match (var.min, var.max) {
        (Some(m), _) if v < m => format!("{} = {v} refused: below its minimum {m}", var.name),
        (_, Some(m)) => format!("{} = {v} refused: above its maximum {m}", var.name),
        _ => unreachable!("value_refused called for an accepted value"),
    }
}

impl ModelInstance {
    /// A new instance in the Instantiated state with start values.
    pub fn new(name: &str, kind: Kind, log: LogFn, logging_on: bool) -> Self {
        ModelInstance {
            name: name.to_string(),
            s: Snapshot {
                kind,
                phase: Phase::Instantiated,
                vals: start_values(kind),
                model: None,
                time: 0.0,
                start: 0.0,
                stop: None,
            },
            log,
            logging_on,
            categories: [true; 3],
            long_step_warned: false,
        }
    }

    /// The model kind.
    pub fn kind(&self) -> Kind {
        self.s.kind
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.s.phase
    }

    /// Current time.
    pub fn time(&self) -> f64 {
        self.s.time
    }

    /// Logs an error (always: a host must learn why a call was refused).
    pub fn log_error(&self, func: &str, msg: &str) {
        if self.categories[0] {
            (self.log)(
                Severity::Error,
                LOG_CATEGORIES[0].0,
                &format!("{func}: {msg}"),
            );
        }
    }

    /// Logs a warning (like errors, even with debug logging off).
    pub fn log_warning(&self, msg: &str) {
        if self.categories[1] {
            (self.log)(Severity::Warning, LOG_CATEGORIES[1].0, msg);
        }
    }

    /// Logs an event message when logging is on.
    pub fn log_event(&self, msg: &str) {
        if self.logging_on && self.categories[2] {
            (self.log)(Severity::Ok, LOG_CATEGORIES[2].0, msg);
        }
    }

    /// fmi*SetDebugLogging.
    pub fn set_debug_logging(&mut self, on: bool, cats: &[&str]) -> Result<(), Refused> {
        let mut mask = [false; 3];
        if cats.is_empty() {
            mask = [true; 3];
        }
        for c in cats {
            let i = LOG_CATEGORIES
                .iter()
                .position(|(n, _)| n == c)
                .ok_or_else(|| {
                    format!(
                        "unknown log category '{c}' (known: logStatusError, logStatusWarning, logEvents)"
                    )
                })?;
            mask[i] = true;
        }
        self.logging_on = on;
        for (i, m) in mask.iter().enumerate() {
            if *m {
                // Errors stay logged even with logging off; only an explicit category list
                // with loggingOn = false silences them.
                self.categories[i] = on || (i == 0 && cats.is_empty());
            }
        }
        Ok(())
    }

    #[inline]
    fn require(&self, allowed: &[Phase], what: &str) -> Result<(), Refused> {
        if allowed.contains(&self.s.phase) {
            Ok(())
        } else {
            Err(self.not_allowed(what))
        }
    }

    #[cold]
    #[inline(never)]
    fn not_allowed(&self, what: &str) -> Refused {
        format!("{what} is not allowed in state {:?}", self.s.phase)
    }

    /// fmi2SetupExperiment (FMI 3 passes the same to enter initialization mode).
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<(), Refused> {
        self.require(&[Phase::Instantiated], "setting up the experiment")?;
        if !start.is_finite() {
            return Err(format!("startTime = {start} must be finite"));
        }
        if let Some(s) = stop
            && (!s.is_finite() || s < start)
        {
            return Err(format!(
                "stopTime = {s} must be finite and >= startTime = {start}"
            ));
        }
        self.s.start = start;
        self.s.time = start;
        self.s.stop = stop;
        Ok(())
    }

    /// Enter initialization mode.
    pub fn enter_initialization(&mut self) -> Result<(), Refused> {
        self.require(&[Phase::Instantiated], "entering initialization mode")?;
        self.s.phase = Phase::Initialization;
        Ok(())
    }

    /// Exit initialization mode: builds the model from the parameters.
    pub fn exit_initialization(&mut self) -> Result<(), Refused> {
        self.require(&[Phase::Initialization], "exiting initialization mode")?;
        let m = Model::build(self.s.kind, &self.s.vals, self.s.start)?;
        m.write_outputs(&mut self.s.vals);
        self.s.model = Some(m);
        self.s.phase = Phase::Step;
        self.log_event("initialized");
        Ok(())
    }

    /// Terminate.
    pub fn terminate(&mut self) -> Result<(), Refused> {
        self.require(&[Phase::Step, Phase::Initialization], "terminate")?;
        self.s.phase = Phase::Terminated;
        Ok(())
    }

    /// Reset to the state after instantiation.
    pub fn reset(&mut self) {
        let kind = self.s.kind;
        self.s = Snapshot {
            kind,
            phase: Phase::Instantiated,
            vals: start_values(kind),
            model: None,
            time: 0.0,
            start: 0.0,
            stop: None,
        };
        self.log_event("reset");
    }

    /// The table index and entry of `vr`, which must be a variable of type `ty`: on every get
    /// and set of every step, so the lookup is inline and the message out of line.
    #[inline]
    fn var(&self, vr: u32, ty: Ty) -> Result<(usize, &'static Var), Refused> {
        match self.s.kind.index_of(vr) {
            Some(i) if self.s.kind.vars()[i].ty == ty => Ok((i, &self.s.kind.vars()[i])),
            _ => Err(self.var_refused(vr, ty)),
        }
    }

    #[cold]
    #[inline(never)]
    fn var_refused(&self, vr: u32, ty: Ty) -> Refused {
        match self.s.kind.index_of(vr) {
            None => format!("unknown value reference {vr} for {}", self.s.kind.id()),
            Some(i) => {
                let v = &self.s.kind.vars()[i];
                format!(
                    "{} (vr {vr}) is of type {}, not {}",
                    v.name,
                    v.ty.name(crate::vars::BUILT_FMI),
                    ty.name(crate::vars::BUILT_FMI)
                )
            }
        }
    }

    /// Reads values of type `ty`.
    pub fn get(&mut self, vrs: &[u32], ty: Ty, out: &mut [f64]) -> Result<(), Refused> {
        self.require(
            &[Phase::Initialization, Phase::Step, Phase::Terminated],
            "reading variables",
        )?;
        if self.s.phase == Phase::Initialization {
            // Outputs in initialization mode follow from the parameters set so far.
            let m = Model::build(self.s.kind, &self.s.vals, self.s.start)?;
            m.write_outputs(&mut self.s.vals);
        }
        for (k, &vr) in vrs.iter().enumerate() {
            let (i, v) = self.var(vr, ty)?;
            out[k] = if v.causality == Causality::Independent {
                self.s.time
            } else {
                self.s.vals[i]
            };
        }
        Ok(())
    }

    /// Writes values of type `ty`; all or nothing.
    pub fn set(&mut self, vrs: &[u32], ty: Ty, vals: &[f64]) -> Result<(), Refused> {
        let phase = self.s.phase;
        // First check everything (nothing is written if one value is refused), keeping the
        // indices (on the stack for the usual few values) ...
        let mut tuned = false;
        let mut small = [0usize; 16];
        let mut large = Vec::new();
        if vrs.len() > small.len() {
            large.reserve(vrs.len());
        }
        for (k, (&vr, &x)) in vrs.iter().zip(vals).enumerate() {
            let (i, v) = self.var(vr, ty)?;
            let ok = match (v.causality, v.variability, phase) {
                (
                    Causality::Input,
                    _,
                    Phase::Instantiated | Phase::Initialization | Phase::Step,
                ) => true,
                (Causality::Parameter, _, Phase::Instantiated | Phase::Initialization) => true,
                (Causality::Parameter, Variability::Tunable, Phase::Step) => {
                    tuned = true;
                    true
                }
                _ => false,
            };
            if !ok {
                return Err(format!(
                    "{} ({:?}, {:?}) cannot be set in state {phase:?}",
                    v.name, v.causality, v.variability
                ));
            }
            check_value(v, x)?;
            if k < small.len() && vrs.len() <= small.len() {
                small[k] = i;
            } else {
                large.push(i);
            }
        }
        let n = vrs.len().min(vals.len());
        let idx: &[usize] = if vrs.len() <= small.len() {
            &small[..n]
        } else {
            &large
        };
        // ... then write: in place for inputs, through a checked copy when a tunable parameter
        // must be re-applied to the model.
        if tuned {
            let mut next = self.s.vals.clone();
            for (&i, &x) in idx.iter().zip(vals) {
                next[i] = x;
            }
            if let Some(m) = &mut self.s.model {
                m.retune(&next)?;
                self.log_event("tunable parameters applied");
            }
            self.s.vals = next;
        } else {
            for (&i, &x) in idx.iter().zip(vals) {
                self.s.vals[i] = x;
            }
        }
        Ok(())
    }

    /// One communication step from `t` by `h`.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), Refused> {
        self.require(&[Phase::Step], "doStep")?;
        if !h.is_finite() || h <= 0.0 {
            return Err(format!(
                "communicationStepSize = {h} must be positive and finite"
            ));
        }
        let now = self.s.time;
        let tol = 1e-9 * now.abs().max(1.0) + 1e-6 * h;
        if !t.is_finite() || (t - now).abs() > tol {
            return Err(format!(
                "currentCommunicationPoint = {t} does not follow on from the last one ({now})"
            ));
        }
        if let Some(stop) = self.s.stop
            && t + h > stop + tol
        {
            return Err(format!("step to {} goes past stopTime = {stop}", t + h));
        }
        let Some(m) = &mut self.s.model else {
            return Err("no model: exit initialization mode first".into());
        };
        let n = m.samples_in(h);
        if n > Model::MAX_SAMPLES_PER_STEP {
            return Err(format!(
                "communicationStepSize = {h} covers {n:.3e} controller samples; at most {:.0e} per doStep",
                Model::MAX_SAMPLES_PER_STEP
            ));
        }
        // The controller samples every Ts inside a longer step, on measurements held over
        // it: a loop closed through a master at that step is not the sampled loop and may
        // diverge (fmpy's simulate_ssp steps stop/100 by default). Said once per instance.
        let long = matches!(m, Model::Controller(_)) && n > 1.0 + 1e-9;
        m.do_step(&mut self.s.vals, t, h);
        self.s.time = t + h;
        if long && !self.long_step_warned {
            // Ts only for the message: not worked out on every step.
            let ts = 1.0 / m.samples_in(1.0);
            self.long_step_warned = true;
            self.log_warning(&format!(
                "doStep: communicationStepSize = {h} s is longer than the controller's sample period Ts = {ts} s; it samples {n:.1} times on measurements held over the step, so a closed loop at this step is not the sampled loop and may diverge: use a step of at most Ts"
            ));
        }
        Ok(())
    }

    /// The FMU state.
    pub fn snapshot(&self) -> Snapshot {
        self.s.clone()
    }

    /// Restores an FMU state of the same model.
    pub fn restore(&mut self, s: &Snapshot) -> Result<(), Refused> {
        if s.kind != self.s.kind {
            return Err(format!(
                "the state is of {}, this instance is {}",
                s.kind.id(),
                self.s.kind.id()
            ));
        }
        self.s = s.clone();
        Ok(())
    }
}
