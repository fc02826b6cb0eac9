//! Crash-safe recording of every loop sample to MCAP (protobuf-encoded `TelemetrySample`s on
//! topic `/telemetry`), and `tworotor log export --csv`.
//!
//! The recorder thread appends and flushes a chunk at least every `FLUSH` (so a SIGKILL loses at
//! most that much); readers recover a file without a summary by reading up to the last flushed
//! chunk.

use super::control_loop::Sample;
use super::convert::sample_pb;
use super::pb;
use prost::Message;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Longest time between two flushes.
pub const FLUSH: Duration = Duration::from_millis(200);

/// What `start` hands back: the loop's sender, the file, and the writer thread.
pub type Recorder = (
    mpsc::Sender<Sample>,
    PathBuf,
    std::thread::JoinHandle<Result<u64, String>>,
);

/// Starts the recorder: returns the sender the loop feeds and the thread, which ends (and
/// finishes the file) when the sender is dropped.
pub fn start(dir: &Path) -> Result<Recorder, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    let path = dir.join(format!("tworotor-{stamp}.mcap"));
    let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (tx, rx) = mpsc::channel::<Sample>();
    let p = path.clone();
    let h = std::thread::Builder::new()
        .name("tworotor-recorder".into())
        .spawn(move || write_loop(file, &p, rx))
        .map_err(|e| format!("cannot start the recorder: {e}"))?;
    Ok((tx, path, h))
}

fn write_loop(file: std::fs::File, path: &Path, rx: mpsc::Receiver<Sample>) -> Result<u64, String> {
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
    let mut n = 0u64;
    let mut last_flush = Instant::now();
    let mut buf = Vec::with_capacity(256);
    loop {
        match rx.recv_timeout(FLUSH) {
            Ok(s) => {
                buf.clear();
                sample_pb(&s, 0).encode(&mut buf).map_err(|e| err(&e))?;
                let t = (s.t * 1e9) as u64;
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: ch,
                        sequence: s.seq as u32,
                        log_time: t,
                        publish_time: t,
                    },
                    &buf,
                )
                .map_err(|e| err(&e))?;
                n += 1;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= FLUSH {
            w.flush().map_err(|e| err(&e))?;
            last_flush = Instant::now();
        }
    }
    w.finish().map_err(|e| err(&e))?;
    Ok(n)
}

/// Reads the samples of a recording, up to the last complete chunk of a file cut short by a
/// crash. Returns the samples and whether the file was complete.
pub fn read(path: &Path) -> Result<(Vec<pb::TelemetrySample>, bool), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?;
    let mut out = Vec::new();
    let mut complete = true;
    for m in stream {
        match m {
            Ok(m) => {
                if m.channel.topic == "/telemetry" {
                    let s = pb::TelemetrySample::decode(&m.data[..])
                        .map_err(|e| format!("{}: message {}: {e}", path.display(), out.len()))?;
                    out.push(s);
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

/// `tworotor log export --csv`: writes the samples as CSV.
pub fn export_csv(input: &Path, output: &Path) -> Result<(usize, bool), String> {
    let (samples, complete) = read(input)?;
    let f = std::fs::File::create(output).map_err(|e| format!("{}: {e}", output.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e: std::io::Error| format!("{}: {e}", output.display());
    writeln!(w, "t,seq,theta_ref,theta,theta_hat,y_a,y_g,u,u_R,u_L,bias_hat,filter,safety,loop_work_us,loop_late_us").map_err(io)?;
    for s in &samples {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t_s,
            s.seq,
            s.theta_ref_deg,
            s.theta_deg,
            s.theta_hat_deg,
            s.y_a_deg,
            s.y_g_dps,
            s.u,
            s.u_r,
            s.u_l,
            s.bias_hat_dps,
            s.filter,
            s.safety,
            s.loop_work_us,
            s.loop_late_us
        )
        .map_err(io)?;
    }
    w.flush().map_err(io)?;
    Ok((samples.len(), complete))
}
