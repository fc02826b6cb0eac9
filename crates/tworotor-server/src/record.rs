//! Crash-safe recording of every loop sample to MCAP (protobuf-encoded `TelemetrySample`s on
//! topic `/telemetry`) and of the audit trail (JSON records on `/audit`, see `audit`), and
//! `tworotor log export --csv` / `--audit`.
//!
//! The recorder thread appends and flushes a chunk at least every `FLUSH` (so a SIGKILL loses at
//! most that much); readers recover a file without a summary by reading up to the last flushed
//! chunk.

use super::audit;
use super::control_loop::LoopSample;
use super::convert::sample_pb;
use super::pb;
use prost::Message;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Longest time between two flushes.
pub const FLUSH: Duration = Duration::from_millis(200);

/// What `start` hands back.
#[derive(Debug)]
pub struct Recorder {
    /// What the loop feeds.
    pub samples: mpsc::Sender<LoopSample>,
    /// What the audit trail feeds.
    pub audit: mpsc::Sender<audit::AuditRecord>,
    pub path: PathBuf,
    /// The writer; it ends (and finishes the file) when `samples` is dropped.
    pub thread: std::thread::JoinHandle<Result<u64, String>>,
}

/// Starts the recorder.
pub fn start(dir: &Path) -> Result<Recorder, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    let path = dir.join(format!("tworotor-{stamp}.mcap"));
    let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (tx, rx) = mpsc::channel::<LoopSample>();
    let (atx, arx) = mpsc::channel::<audit::AuditRecord>();
    let p = path.clone();
    let thread = std::thread::Builder::new()
        .name("tworotor-recorder".into())
        .spawn(move || write_loop(file, &p, rx, arx))
        .map_err(|e| format!("cannot start the recorder: {e}"))?;
    Ok(Recorder {
        samples: tx,
        audit: atx,
        path,
        thread,
    })
}

fn write_loop(
    file: std::fs::File,
    path: &Path,
    rx: mpsc::Receiver<LoopSample>,
    audit_rx: mpsc::Receiver<audit::AuditRecord>,
) -> Result<u64, String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(std::io::BufWriter::new(file))
        .map_err(|e| err(&e))?;
    let schema = w
        .add_schema("tworotor.v1.TelemetrySample", "protobuf", pb::DESCRIPTOR)
        .map_err(|e| err(&e))?;
    let ch = w
        .add_channel(schema, "/telemetry", "protobuf", &Default::default())
        .map_err(|e| err(&e))?;
    let audit_schema = w
        .add_schema(
            "tworotor.AuditRecord",
            "jsonschema",
            audit::JSON_SCHEMA.as_bytes(),
        )
        .map_err(|e| err(&e))?;
    let audit_ch = w
        .add_channel(audit_schema, audit::TOPIC, "json", &Default::default())
        .map_err(|e| err(&e))?;
    let mut audit_seq = 0u32;
    let mut done = false;
    let mut n = 0u64;
    let mut last_flush = Instant::now();
    let mut buf = Vec::with_capacity(256);
    loop {
        match rx.recv_timeout(FLUSH) {
            Ok(s) => {
                buf.clear();
                sample_pb(&s, 0).encode(&mut buf).map_err(|e| err(&e))?;
                // Wall-clock time, so that a viewer places the recording when it happened; rig
                // time stays in the message (t_s).
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: ch,
                        sequence: s.seq as u32,
                        log_time: s.wall_ns,
                        publish_time: s.wall_ns,
                    },
                    &buf,
                )
                .map_err(|e| err(&e))?;
                n += 1;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => done = true,
        }
        // Audit records ride along: the loop's samples wake this thread every period, and the
        // timeout every FLUSH.
        while let Ok(a) = audit_rx.try_recv() {
            let json = serde_json::to_vec(&a).map_err(|e| err(&e))?;
            audit_seq = audit_seq.wrapping_add(1);
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: audit_ch,
                    sequence: audit_seq,
                    log_time: a.wall_time_unix_ns,
                    publish_time: a.wall_time_unix_ns,
                },
                &json,
            )
            .map_err(|e| err(&e))?;
        }
        if done {
            break;
        }
        if last_flush.elapsed() >= FLUSH {
            w.flush().map_err(|e| err(&e))?;
            last_flush = Instant::now();
        }
    }
    w.finish().map_err(|e| err(&e))?;
    Ok(n)
}

/// The messages of one topic of a recording, up to the last complete chunk of a file cut
/// short by a crash, each decoded by `decode` (given its index among them). Returns them and
/// whether the file was complete.
fn read_topic<T>(
    path: &Path,
    topic: &str,
    decode: impl Fn(&[u8]) -> Result<T, String>,
) -> Result<(Vec<T>, bool), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?;
    let mut out = Vec::new();
    let mut complete = true;
    for m in stream {
        match m {
            Ok(m) => {
                if m.channel.topic == topic {
                    let v = decode(&m.data[..]).map_err(|e| {
                        format!("{}: {topic} message {}: {e}", path.display(), out.len())
                    })?;
                    out.push(v);
                }
            }
            Err(_) => {
                complete = false;
                break;
            }
        }
    }
    Ok((out, complete))
}

/// Reads the samples of a recording (see [`read_topic`]).
pub fn read(path: &Path) -> Result<(Vec<pb::TelemetrySample>, bool), String> {
    read_topic(path, "/telemetry", |b| {
        pb::TelemetrySample::decode(b).map_err(|e| e.to_string())
    })
}

/// Reads the audit trail of a recording (see [`read_topic`]).
pub fn read_audit(path: &Path) -> Result<(Vec<audit::AuditRecord>, bool), String> {
    read_topic(path, audit::TOPIC, |b| {
        serde_json::from_slice(b).map_err(|e| e.to_string())
    })
}

/// `tworotor log export --audit`: writes the audit trail as JSON Lines (one record a line, in
/// the order the server answered).
pub fn export_audit(input: &Path, output: &Path) -> Result<(usize, bool), String> {
    let (records, complete) = read_audit(input)?;
    let f = std::fs::File::create(output).map_err(|e| format!("{}: {e}", output.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e: std::io::Error| format!("{}: {e}", output.display());
    for r in &records {
        let line = serde_json::to_string(r).map_err(|e| e.to_string())?;
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)?;
    Ok((records.len(), complete))
}

/// One CSV cell of a sample.
type Cell = fn(&pb::TelemetrySample) -> String;

/// An enum value by its proto name (its number if unknown).
fn enum_name<E: TryFrom<i32>>(v: i32, name: fn(&E) -> &'static str) -> String {
    E::try_from(v).map_or_else(|_| v.to_string(), |k| name(&k).to_string())
}

/// The columns of `tworotor log export --csv`, each with how its cell is written: every field of
/// `TelemetrySample` by its proto name. This is the one table of the telemetry CSV's columns:
/// the repository's `tests/generated.rs` generates the Python client's
/// (`tworotor_client/_columns.py`, its `telemetry --out`) and the web console's
/// (`web/src/gen_columns.ts`, its CSV download) from it, and a client test compares the
/// client's file with this export. Values: floats
/// shortest round-trip without exponent (Rust's `Display`: `0`, `1.5`), bools `true`/`false`,
/// enums by their proto names. The client writes the same forms.
const COLUMNS: [(&str, Cell); 20] = [
    ("t_s", |s| s.t_s.to_string()),
    ("seq", |s| s.seq.to_string()),
    ("theta_ref_deg", |s| s.theta_ref_deg.to_string()),
    ("theta_deg", |s| s.theta_deg.to_string()),
    ("theta_hat_deg", |s| s.theta_hat_deg.to_string()),
    ("y_a_deg", |s| s.y_a_deg.to_string()),
    ("y_g_dps", |s| s.y_g_dps.to_string()),
    ("u", |s| s.u.to_string()),
    ("u_r", |s| s.u_r.to_string()),
    ("u_l", |s| s.u_l.to_string()),
    ("filter", |s| {
        enum_name(s.filter, pb::FilterKind::as_str_name)
    }),
    ("safety", |s| {
        enum_name(s.safety, pb::SafetyState::as_str_name)
    }),
    ("bias_hat_dps", |s| s.bias_hat_dps.to_string()),
    ("loop_work_us", |s| s.loop_work_us.to_string()),
    ("loop_late_us", |s| s.loop_late_us.to_string()),
    ("dropped", |s| s.dropped.to_string()),
    ("wall_time_unix_ns", |s| s.wall_time_unix_ns.to_string()),
    ("rig_healthy", |s| s.rig_healthy.to_string()),
    ("link_rtt_us", |s| s.link_rtt_us.to_string()),
    ("late_periods", |s| s.late_periods.to_string()),
];

/// The header of `tworotor log export --csv` (derived from [`COLUMNS`]).
pub const CSV_COLUMNS: [&str; COLUMNS.len()] = {
    let mut out = [""; COLUMNS.len()];
    let mut i = 0;
    while i < COLUMNS.len() {
        out[i] = COLUMNS[i].0;
        i += 1;
    }
    out
};

/// One CSV row in [`CSV_COLUMNS`] order.
fn csv_row(s: &pb::TelemetrySample) -> String {
    COLUMNS
        .iter()
        .map(|(_, cell)| cell(s))
        .collect::<Vec<_>>()
        .join(",")
}

/// `tworotor log export --csv`: writes the samples as CSV.
pub fn export_csv(input: &Path, output: &Path) -> Result<(usize, bool), String> {
    let (samples, complete) = read(input)?;
    let f = std::fs::File::create(output).map_err(|e| format!("{}: {e}", output.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e: std::io::Error| format!("{}: {e}", output.display());
    writeln!(w, "{}", CSV_COLUMNS.join(",")).map_err(io)?;
    for s in &samples {
        writeln!(w, "{}", csv_row(s)).map_err(io)?;
    }
    w.flush().map_err(io)?;
    Ok((samples.len(), complete))
}
