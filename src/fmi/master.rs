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
            return Err(FmiError::Other(format!(
                "{to} is not an input (its causality is '{cz}')"
            )));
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
    ///
    /// Each component is called three times per step: one set of all its inputs, the step, one
    /// get of all its outputs (which feed the later components and the row).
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
        for c in &mut self.comps {
            c.enter_initialization(start, None)?;
        }
        for c in &mut self.comps {
            c.exit_initialization()?;
        }
        let total = out_range.last().map_or(0, |r| r.end);
        let mut flat = vec![0.0; total];
        let mut rowbuf = vec![0.0; self.outputs.len()];
        for i in 0..nc {
            self.comps[i].get_reals(&out_vrs[i], &mut flat[out_range[i].clone()])?;
        }
        for (k, p) in flat_pos.iter().enumerate() {
            rowbuf[k] = flat[*p];
        }
        row(start, &rowbuf)?;
        let mut cursor = 0usize;
        let mut sig = vec![0.0; signals.len()];
        for k in 0..n {
            let t = start + k as f64 * h;
            for (s, name) in signals.iter().enumerate() {
                if let Some(v) = Self::signal(inputs, name, t, &mut cursor) {
                    sig[s] = v;
                }
            }
            for i in 0..nc {
                if !in_vrs[i].is_empty() {
                    for (b, src) in in_buf[i].iter_mut().zip(&srcs[i]) {
                        *b = match src {
                            Src::Out(p) => flat[*p],
                            Src::Signal(s) => sig[*s],
                        };
                    }
                    self.comps[i].set_reals(&in_vrs[i], &in_buf[i])?;
                }
                self.comps[i].do_step(t, h)?;
                self.comps[i].get_reals(&out_vrs[i], &mut flat[out_range[i].clone()])?;
            }
            for (j, p) in flat_pos.iter().enumerate() {
                rowbuf[j] = flat[*p];
            }
            row(start + (k + 1) as f64 * h, &rowbuf)?;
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
    Ok(SspSystem {
        master,
        inputs,
        fmus,
    })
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
    tx: Option<std::sync::mpsc::SyncSender<Vec<f64>>>,
    back: std::sync::mpsc::Receiver<Vec<f64>>,
    chunk: Vec<f64>,
    width: usize,
    writer: Option<std::thread::JoinHandle<Result<(), FmiError>>>,
    path: std::path::PathBuf,
}

impl CsvOut {
    /// Creates the file, writes the header and starts the writer thread.
    pub fn create(path: &Path, names: &[String]) -> Result<Self, FmiError> {
        let err = |e: std::io::Error| FmiError::File {
            path: path.to_path_buf(),
            msg: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(err)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        let mut h = String::from("time");
        for n in names {
            h.push(',');
            h.push_str(n);
        }
        h.push('\n');
        w.write_all(h.as_bytes()).map_err(err)?;
        let width = names.len() + 1;
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<f64>>(4);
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
                for chunk in rx {
                    text.clear();
                    for row in chunk.chunks_exact(width) {
                        for (j, v) in row.iter().enumerate() {
                            if j > 0 {
                                text.push(b',');
                            }
                            text.extend_from_slice(b.format(*v).as_bytes());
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
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(full).is_ok());
        if sent {
            Ok(())
        } else {
            Err(self.writer_error())
        }
    }

    /// Appends one row.
    pub fn row(&mut self, t: f64, vals: &[f64]) -> Result<(), FmiError> {
        if vals.len() + 1 != self.width {
            return Err(FmiError::Other(format!(
                "CSV row of {} values for {} columns",
                vals.len() + 1,
                self.width
            )));
        }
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
        // Not finished (an error elsewhere): let the writer write what it has and stop.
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
