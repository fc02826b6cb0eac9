//! An SSP (System Structure and Parameterization) archive as a master: `SystemStructure.ssd`
//! read in place, each FMU it names loaded from its entry under `resources/` (held in memory,
//! so only what the FMU loader unpacks reaches the disk), connected as the SSD says.

use super::Master;
use crate::{FmiError, Fmu, Instance};
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

/// A connection of the SSD: (startElement, startConnector, endElement, endConnector); an empty
/// element is the system itself.
type SsdConnection = (String, String, String, String);

/// Loads an SSP: its components (in document order, instance names from the SSD), their
/// connections, and its system inputs (connections from the system), each driven by the run's
/// signal of the same name. A system output is recorded through the component's own column.
pub fn load_ssp(path: &Path) -> Result<Master, FmiError> {
    let bad = |msg: String| FmiError::File {
        path: path.to_path_buf(),
        msg,
    };
    let f = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
    let mut z = zip::ZipArchive::new(std::io::BufReader::new(f))
        .map_err(|e| bad(format!("not a valid zip archive: {e}")))?;
    let mut ssd = String::new();
    z.by_name("SystemStructure.ssd")
        .map_err(|e| bad(format!("no SystemStructure.ssd: {e}")))?
        .read_to_string(&mut ssd)
        .map_err(|e| bad(format!("no SystemStructure.ssd: {e}")))?;
    let (comps, conns) = parse_ssd(&ssd).map_err(bad)?;
    // Each FMU's archive from the SSP, then all of them loaded at once (unpacking and loading
    // is most of a run's start-up).
    let mut archives = Vec::new();
    for (name, src) in &comps {
        let entry = src.trim_start_matches("./");
        let mut bytes = Vec::new();
        z.by_name(entry)
            .map_err(|e| bad(format!("component {name}: no {entry} in the archive: {e}")))?
            .read_to_end(&mut bytes)
            .map_err(|e| bad(format!("component {name}: cannot read {entry}: {e}")))?;
        archives.push((path.join(entry), bytes));
    }
    let fmus = load_all(
        archives
            .iter()
            .map(|(p, b)| move || Fmu::load_archive(p, std::io::Cursor::new(b.as_slice()))),
    )?;
    let mut insts = Vec::new();
    for ((name, _), f) in comps.iter().zip(&fmus) {
        insts.push(Instance::new(f, name)?);
    }
    let mut master = Master::new(insts).map_err(|e| bad(e.to_string()))?;
    for (se, sc, ee, ec) in conns {
        if se.is_empty() {
            master.drive(&format!("{ee}.{ec}"), &sc)?;
        } else if !ee.is_empty() {
            master.connect(&format!("{se}.{sc}"), &format!("{ee}.{ec}"))?;
        }
    }
    Ok(master)
}

/// Runs the loads on scoped threads, one per FMU, and returns the FMUs in order (the first
/// error if any failed).
pub(crate) fn load_all<F>(loads: impl Iterator<Item = F>) -> Result<Vec<Arc<Fmu>>, FmiError>
where
    F: FnOnce() -> Result<Arc<Fmu>, FmiError> + Send,
{
    std::thread::scope(|s| {
        let hs: Vec<_> = loads.map(|f| s.spawn(f)).collect();
        hs.into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(FmiError::Other("loading an FMU panicked".into())))
            })
            .collect()
    })
}

/// The components of the SSD: (name, source).
type SsdComponents = Vec<(String, String)>;

/// The components and connections of SystemStructure.ssd.
fn parse_ssd(ssd: &str) -> Result<(SsdComponents, Vec<SsdConnection>), String> {
    use quick_xml::events::Event;
    let mut r = quick_xml::Reader::from_str(ssd);
    let mut comps: Vec<(String, String)> = Vec::new();
    let mut conns: Vec<SsdConnection> = Vec::new();
    loop {
        match r
            .read_event()
            .map_err(|e| format!("SystemStructure.ssd: malformed XML: {e}"))?
        {
            Event::Start(e) | Event::Empty(e) => {
                let a = crate::attrs(&e);
                let get = |k: &str| a.get(k).cloned().unwrap_or_default();
                match e.local_name().as_ref() {
                    "Component" => {
                        let name = a
                            .get("name")
                            .cloned()
                            .ok_or_else(|| "a Component has no name".to_string())?;
                        let src = a
                            .get("source")
                            .cloned()
                            .ok_or_else(|| format!("Component {name} has no source"))?;
                        comps.push((name, src));
                    }
                    "Connection" => conns.push((
                        get("startElement"),
                        get("startConnector"),
                        get("endElement"),
                        get("endConnector"),
                    )),
                    _ => {}
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if comps.is_empty() {
        return Err("SystemStructure.ssd has no components".into());
    }
    Ok((comps, conns))
}
